"""The paper's simulated table (Table I): every method on every task, k/25
successes, beside the paper's numbers; ``adaptmpc table``. With ``--suite
new``, its physical-robot tables (II and III) simulated: the tasks modelled
on the robot's (``NEW_TASKS``), beside the robot's k/5.

The episodes are ``evaluate``'s: one JSON line per finished episode in
``OUT/episodes.jsonl`` (so a rerun resumes where it stopped), and the table
is always rendered from those lines: ``OUT/table.md`` in the paper's layout
(one row per method, the four tasks and the total) and ``OUT/table.png``.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterable, Mapping
from pathlib import Path

from adaptmpc.envs.specs import NEW_TASKS, TASKS
from adaptmpc.experiments.media import plot_successes
from adaptmpc.experiments.methods import GROUPS, Method, aliases_of, canonical, known_methods
from adaptmpc.experiments.records import Tally, read_records, tally


def _label(method: str) -> str:
    """A table row's label: the method's label with its id beside it."""
    known = known_methods()
    name = canonical(method)
    return f"{known[name].label} (`{name}`)" if name in known else f"`{method}`"


def _paper(method: str) -> tuple[int, int, int, int] | None:
    found = known_methods().get(canonical(method))
    return None if found is None else found.paper


def format_successes(counts: Tally, methods: Iterable[str], width: int = 12) -> str:
    """A plain-text k/n table (tasks as rows, methods as columns, a total row)
    for benchmark scripts."""
    methods = list(methods)
    lines = [f"{'task':16s}" + "".join(f"{m:>{width}s}" for m in methods)]

    def cell(k: int, n: int) -> str:
        return f"{k:>{width - 4}d}/{n:<3d}"

    for t in TASKS:
        lines.append(f"{t:16s}" + "".join(cell(*counts.get(m, {}).get(t, [0, 0])) for m in methods))
    totals = [[sum(c[i] for c in counts.get(m, {}).values()) for i in (0, 1)] for m in methods]
    lines.append(f"{'total':16s}" + "".join(cell(k, n) for k, n in totals))
    return "\n".join(lines)


# The paper's physical-robot results (Fu, Levine & Abbeel 2016, Tables II and
# III; successes of 5 trials) for the simulated tasks modelled on them: the
# full method (adaptation + network #2) and network #2 alone. Table III has
# only the full method; its airplane and car assemblies are both modelled by
# two-pin-part.
ROBOT_PAPER: dict[str, dict[str, str]] = {
    "adaptation + network #2 (full method)": {
        "nail-bench": "5/5", "nail-bench-friction": "4/5", "ring-peg": "4/5", "block-stack": "4/5",
        "gear-shaft": "4/5", "two-pin-part": "3/5 (airplane), 3/5 (car)"},
    "network #2 alone": {"nail-bench": "3/5", "nail-bench-friction": "3/5", "ring-peg": "4/5"},
}
# The methods of ``adaptmpc table --suite new``: our best adaptive method and
# its non-adaptive twin, the paper's full method and its twin, the oracle.
NEW_SUITE_METHODS = ("ours-adapt-nn2", "ours-nn2-only", "adapt-nn2", "nn2-only", "oracle")


def render_robot_markdown(counts: Tally, methods: Iterable[str], note: str = "",
                          tasks: tuple[str, ...] = NEW_TASKS) -> str:
    """The new suite's table: ours as k/n per task, then the paper's robot
    rows (k/5, "—" where the paper has no such figure)."""
    head = "| method | " + " | ".join(tasks) + " | total |"
    lines = [head, "|" + "---|" * (len(tasks) + 2)]
    for m in methods:
        row = counts.get(m, {})
        per = [row.get(t, [0, 0]) for t in tasks]
        lines.append(f"| {_label(m)} | " + " | ".join(f"{k}/{n}" for k, n in per)
                     + f" | {sum(c[0] for c in per)}/{sum(c[1] for c in per)} |")
    for label, figures in ROBOT_PAPER.items():
        lines.append(f"| paper, physical robot: {label} | " + " | ".join(figures.get(t, "—") for t in tasks) + " | |")
    text = "\n".join(lines) + "\n"
    return text + (f"\n{note}\n" if note else "")


def render_markdown(counts: Tally, methods: Iterable[str], note: str = "") -> str:
    """The table in the paper's layout: ours as k/n, the paper's beside it."""
    tasks = TASKS
    head = "| method | " + " | ".join(tasks) + " | total | paper (per task; total /100) |"
    lines = [head, "|" + "---|" * (len(tasks) + 3)]
    for m in methods:
        row = counts.get(m, {})
        cells, k_all, n_all = [], 0, 0
        for t in tasks:
            k, n = row.get(t, [0, 0])
            cells.append(f"{k}/{n}")
            k_all, n_all = k_all + k, n_all + n
        paper = _paper(m)
        ptxt = "—" if paper is None else f"{' / '.join(map(str, paper))}; {sum(paper)}"
        lines.append(f"| {_label(m)} | " + " | ".join(cells) + f" | {k_all}/{n_all} | {ptxt} |")
    text = "\n".join(lines) + "\n"
    return text + (f"\n{note}\n" if note else "")


def write_table(out: Path, methods: list[str], seeds: list[int], note: str = "", suite: str = "paper",
                held: Mapping[str, str] | None = None) -> Tally:
    """Renders, from OUT/episodes.jsonl, the table of ``suite``: "paper"
    (the four tasks: OUT/table.md, OUT/table.png, OUT/rates.json) or "new"
    (``NEW_TASKS``: OUT/table-new.md and OUT/rates-new.json). ``held`` maps a
    suite's task to the name its records hold, where a robot file's task
    options renamed it (insert-cylinder to insert-cylinder-approach); the
    table shows the suite's names, the rates file the records'."""
    if suite not in SUITES:
        raise ValueError(f"suite must be one of {', '.join(SUITES)}, got {suite!r}")
    held = {t: t for t in SUITES[suite]} | dict(held or {})
    tasks = SUITES[suite]
    records = tally(read_records(out / "episodes.jsonl"), seeds, renamed=aliases_of(known_methods()))
    counts = {m: {t: row[held[t]] for t in tasks if held[t] in row} for m, row in records.items()}
    suffix = "" if suite == "paper" else f"-{suite}"
    if suite == "paper":
        (out / "table.md").write_text(render_markdown(counts, methods, note))
        ours = [100.0 * sum(c[0] for c in counts.get(m, {}).values())
                / max(1, sum(c[1] for c in counts.get(m, {}).values())) for m in methods]
        paper = [None if (p := _paper(m)) is None else float(sum(p)) for m in methods]
        plot_successes(methods, ours, paper, out / "table.png")
    else:
        (out / f"table{suffix}.md").write_text(render_robot_markdown(counts, methods, note, tasks))
    rates = {"seeds": list(seeds),
             "successes": {m: {held[t]: list(counts[m][t]) for t in counts.get(m, {})} for m in methods
                           if m in counts}}
    (out / f"rates{suffix}.json").write_text(json.dumps(rates, indent=1) + "\n")
    return counts


# The task sets of ``adaptmpc table --suite``.
SUITES: dict[str, tuple[str, ...]] = {"paper": TASKS, "new": NEW_TASKS}


# The success rates the demo prints beside its outcome, written by
# ``adaptmpc results render`` from the published tables' summaries
# (results/arm-table.csv, arm-new-tasks.csv and the robots' tables).
MEASURED_RATES = Path(__file__).with_name("measured_rates.json")
MEASURED_RATES_NEW = Path(__file__).with_name("measured_rates_new.json")
# A robot's rates, by its fingerprint (from its published table).
MEASURED_RATES_ROBOTS = Path(__file__).with_name("measured_rates_robots")


def robot_rates(digest: str) -> Path:
    """The shipped rates file of the robot with fingerprint ``digest`` (which
    may not exist: rates are shipped for the published robots only)."""
    if not isinstance(digest, str):
        raise TypeError(f"digest must be a robot's fingerprint (a str), got {type(digest).__name__}")
    if re.fullmatch(r"[0-9a-f]{16}", digest) is None:
        raise ValueError(f"digest must be a robot's fingerprint (16 hexadecimal digits), got {digest!r}")
    return MEASURED_RATES_ROBOTS / f"{digest}.json"


def measured_on(method: str, task: str, path: Path = MEASURED_RATES) -> tuple[str, str]:
    """The task's fingerprint and the prior's with which the shipped rate of
    ``method`` on ``task`` was measured ("" where the file does not say)."""
    try:
        rates = json.loads(path.read_text()) if path.is_file() else {}
        names = [method, canonical(method), *(a for a, n in aliases_of(known_methods()).items() if n == canonical(method))]
        pair = next((row[task] for n in names if task in (row := rates.get("measured_on", {}).get(n, {}))), None)
    except (ValueError, KeyError, TypeError, AttributeError, RecursionError) as err:
        raise ValueError(f"{path}: not a rates file of 'adaptmpc table' ({err!r})") from None
    if isinstance(pair, list) and len(pair) == 2 and all(isinstance(v, str) for v in pair):
        return pair[0], pair[1]
    return "", ""


def measured_rate(method: str, task: str, path: Path = MEASURED_RATES) -> tuple[int, int, str] | None:
    """(successes, trials, seeds) of ``method`` on ``task`` in the shipped
    measurements, or None when they have none."""
    if not path.is_file():
        return None
    try:
        rates = json.loads(path.read_text())
        # the rates may name the method by an old id
        names = [method, canonical(method), *(a for a, n in aliases_of(known_methods()).items() if n == canonical(method))]
        k_n = next((row[task] for n in names if task in (row := rates["successes"].get(n, {}))), None)
        seeds = [int(v) for v in rates["seeds"]]
    except (ValueError, KeyError, TypeError, AttributeError, RecursionError) as err:
        raise ValueError(f"{path}: not a rates file of 'adaptmpc table' ({err!r})") from None
    if k_n is None:
        return None
    if not (isinstance(k_n, list) and len(k_n) == 2 and all(isinstance(v, int) for v in k_n)
            and 0 <= k_n[0] <= k_n[1] and k_n[1] >= 1):
        raise ValueError(f"{path}: the rate of {method} on {task} must be [successes, trials] with trials >= 1, "
                         f"got {k_n!r}")
    contiguous = bool(seeds) and seeds == list(range(seeds[0], seeds[0] + len(seeds)))
    text = f"{seeds[0]}-{seeds[-1]}" if contiguous else ",".join(map(str, seeds))
    return int(k_n[0]), int(k_n[1]), text


def render_methods(methods: dict[str, Method] | None = None) -> str:
    """The methods (default: the registry) as a markdown table, by group
    (docs/evaluation.md shows the registry's)."""
    methods = known_methods() if methods is None else methods
    lines = ["| method | prior | adapts online | prior fitted to `--data` | paper, Table I (of 25 per task) |",
             "|---|---|---|---|---|"]
    for group in GROUPS:
        for m in (m for m in methods.values() if m.group == group):
            paper = "—" if m.paper is None else " / ".join(map(str, m.paper)) + f" = {sum(m.paper)}"
            adapts = "—" if m.prior is None else ("yes" if m.adapt else "no")
            old = f" (was {', '.join(f'`{a}`' for a in m.aliases)})" if m.aliases else ""
            lines.append(f"| `{m.name}`{old}: {m.label} | {m.prior or '—'} | {adapts} | "
                         f"{'yes' if m.needs_data else 'no'} | {paper} |")
    return "\n".join(lines) + "\n"


def render_method_groups(methods: dict[str, Method]) -> str:
    """``adaptmpc methods``: the methods by group, one line each."""
    lines: list[str] = []
    for group, title in GROUPS.items():
        members = [m for m in methods.values() if m.group == group]
        if not members:
            continue
        lines.append(f"{title}:")
        width = max(len(m.name) for m in members)
        for m in members:
            old = f" (was {', '.join(m.aliases)})" if m.aliases else ""
            lines.append(f"  {m.name:{width}s}  {m.label}{old}")
    return "\n".join(lines) + "\n"


def render_robustness(counts_by_offset: dict[float, Tally], methods: Iterable[str],
                      note: str = "") -> str:
    """Successes per method (rows) and target error (columns), summed over
    the tasks, with the per-task counts in brackets (in the order of TASKS)."""
    offsets = sorted(counts_by_offset)
    lines = ["| method | " + " | ".join(f"{100 * e:.1f} cm" for e in offsets) + " |",
             "|" + "---|" * (len(offsets) + 1)]
    for m in methods:
        cells = []
        for e in offsets:
            row = counts_by_offset[e].get(m, {})
            per = [row.get(t, [0, 0]) for t in TASKS]
            cells.append(f"{sum(c[0] for c in per)}/{sum(c[1] for c in per)} ({', '.join(str(c[0]) for c in per)})")
        lines.append(f"| {_label(m)} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n" + (f"\n{note}\n" if note else "")


__all__ = ["MEASURED_RATES", "MEASURED_RATES_NEW", "MEASURED_RATES_ROBOTS", "NEW_SUITE_METHODS", "ROBOT_PAPER", "SUITES", "format_successes",
           "measured_on", "measured_rate", "render_markdown", "render_method_groups", "render_methods", "render_robot_markdown", "render_robustness",
           "robot_rates", "write_table"]

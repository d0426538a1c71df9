"""The published results: one line per episode behind every table the
documentation shows, and the tables rendered from those lines.

An evaluation's records (``OUT/episodes.jsonl``) hold everything about an
episode, per-step traces included: tens of megabytes for a table. What a
table needs of them is one line per episode, which ``adaptmpc results
summarize`` writes as CSV under ``results/`` of the repository:

    method,task,seed,success,final_distance,time_to_success,task_spec,prior,robot,target_error,adaptmpc

(``final_distance`` in metres, ``time_to_success`` in seconds or empty,
``task_spec``/``prior``/``robot`` the records' fingerprints, empty where a
record has none: the package's arm has no robot fingerprint). ``adaptmpc
results render`` rewrites every table of the README and of ``docs/`` between
its markers, ``<!-- results:NAME -->`` and ``<!-- /results:NAME -->``, and
the rates files the demo prints (``measured_rates*.json``) from those files
alone; ``--check`` changes nothing and fails when a file differs from what
the summaries give (the test suite runs it). A figure of a table therefore
lives in one place, its summary, and the command that made the episodes is
printed with the table.

Every file these commands write (a summary, a page, a rates file) is
written under its lock (the one an evaluation's records take:
:func:`~adaptmpc.experiments.records.locked`), to a temporary file beside
it, then renamed over it: two commands at once wait for each other, and one
cut short leaves the old file. A summarize reads its runs under the
summary's lock, so a published summary given among them is read as the last
writer left it. Nothing is read or written through a link out of the
repository's root. Every field is validated where it is read, and summarize
validates what it writes the same way: what it writes, it reads back. CSV
files are read a line at a time, a line of at most :data:`MAX_LINE` bytes.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
import re
import statistics
import unicodedata
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from adaptmpc._files import write_atomically
from adaptmpc.envs.specs import NEW_TASKS, TASKS
from adaptmpc.experiments.records import (FINGERPRINT, PRIOR_DIGEST, VERSION, Record, Tally, check_regular,
                                          iter_records, locked, numbered_lines, records_path)

COLUMNS = ("method", "task", "seed", "success", "final_distance", "time_to_success", "task_spec", "prior",
           "robot", "target_error", "adaptmpc")
# The longest line of a summary (bytes; a published one's are under 140),
# and the most episodes one holds (the largest table shows 1500).
MAX_LINE = 4096
MAX_EPISODES = 100_000
# A method's id or a task's name: a letter or a digit, then letters, digits
# and "_.+-" (never a spreadsheet's formula, a comma or a quote).
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.+-]{0,127}")


@dataclass(frozen=True)
class Episode:
    """One line of a summary: what a table needs of an episode's record."""

    method: str
    task: str
    seed: int
    success: bool
    final_distance: float
    time_to_success: float | None
    task_spec: str = ""
    prior: str = ""
    robot: str = ""
    target_error: float = 0.0
    adaptmpc: str = ""

    def row(self) -> list[str]:
        return [self.method, self.task, str(self.seed), str(int(self.success)), f"{self.final_distance:.6f}",
                "" if self.time_to_success is None else f"{self.time_to_success:.2f}", self.task_spec,
                self.prior, self.robot, f"{self.target_error:g}", self.adaptmpc]


def episode_of(record: Record) -> Episode:
    """The summary line of one (already validated) record."""
    tts = record.get("time_to_success")
    return Episode(
        method=str(record["method"]), task=str(record["task"]), seed=int(record["seed"]),
        success=bool(record["success"]), final_distance=float(record["final_distance"]),
        time_to_success=None if tts is None else float(tts),
        task_spec=str(record.get("task_spec") or ""), prior=str(record.get("prior") or ""),
        robot=str(record.get("robot") or ""), target_error=float(record.get("target_error") or 0.0),
        adaptmpc=str((record.get("versions") or {}).get("adaptmpc", "")))


def _finite(v: object) -> bool:
    """A finite number >= 0 (not a bool)."""
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v >= 0


# What each field of a summary's line must be (empty, for a fingerprint or a
# version: the record had none).
_EPISODE_CHECKS: tuple[tuple[str, Callable[[Episode], object], Callable[[object], bool], str], ...] = (
    ("method", lambda e: e.method, lambda v: _NAME.fullmatch(str(v)) is not None,
     "a method's id (a letter or digit, then letters, digits and _.+-)"),
    ("task", lambda e: e.task, lambda v: _NAME.fullmatch(str(v)) is not None,
     "a task's name (a letter or digit, then letters, digits and _.+-)"),
    ("seed", lambda e: e.seed, lambda v: isinstance(v, int) and not isinstance(v, bool) and v >= 0,
     "an integer >= 0"),
    ("final_distance", lambda e: e.final_distance, _finite,
     "a finite distance >= 0 (m)"),
    ("time_to_success", lambda e: e.time_to_success, lambda v: v is None or _finite(v),
     "empty or a finite time >= 0 (s)"),
    ("task_spec", lambda e: e.task_spec, lambda v: v == "" or FINGERPRINT.fullmatch(str(v)) is not None,
     "empty or a task's fingerprint (1 to 64 hex digits, 0-9a-f)"),
    ("prior", lambda e: e.prior, lambda v: v == "" or PRIOR_DIGEST.fullmatch(str(v)) is not None,
     "empty or a prior's digest (KIND:HEX)"),
    ("robot", lambda e: e.robot, lambda v: v == "" or FINGERPRINT.fullmatch(str(v)) is not None,
     "empty or a robot's fingerprint (1 to 64 hex digits, 0-9a-f)"),
    ("target_error", lambda e: e.target_error, _finite,
     "a finite target error >= 0 (m)"),
    ("adaptmpc", lambda e: e.adaptmpc, lambda v: v == "" or VERSION.fullmatch(str(v)) is not None,
     "empty or a version (the record's versions.adaptmpc: a digit, then letters, digits and .+_-)"),
)


def episode_problem(e: Episode) -> str | None:
    """What is wrong with ``e`` as a line of a summary (the first field that
    is not of its form), or None: what :func:`write_summary` writes and
    :func:`read_summary` reads back."""
    for name, get, ok, what in _EPISODE_CHECKS:
        value = get(e)
        if not ok(value):
            return f"{name} must be {what}, got {value!r:.80}"
    return None


def write_summary(episodes: Iterable[Episode], path: Path) -> int:
    """Writes the episodes as CSV, sorted by (method, task, target error,
    seed), in one step (a temporary file renamed over ``path``); returns how
    many. An episode that is not of its form (:func:`episode_problem`) is
    refused (a ``ValueError``; nothing written): what is written reads back."""
    rows = sorted(episodes, key=lambda e: (e.method, e.task, e.target_error, e.seed))
    for e in rows:
        problem = episode_problem(e)
        if problem is not None:
            raise ValueError(f"not a valid episode ({e.method!r:.40} on {e.task!r:.40}, seed {e.seed}): {problem}; "
                             "nothing written")
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(COLUMNS)
    writer.writerows(e.row() for e in rows)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomically(path, buffer.getvalue())
    return len(rows)


def _summary_rows(path: Path) -> Iterator[tuple[int, list[str]]]:
    """(number, fields) for each line of a summary, read one line at a time
    (a line longer than :data:`MAX_LINE` bytes, not UTF-8 or not CSV is
    refused naming it)."""
    for number, line in numbered_lines(path, MAX_LINE, blanks=True):
        if line is None:
            raise ValueError(f"{path}: not a results summary (line {number} is longer than {MAX_LINE} bytes)")
        try:
            yield number, next(csv.reader([line.decode("utf-8")]), [])
        except UnicodeDecodeError:
            raise ValueError(f"{path}: not a results summary (line {number} is not UTF-8 text)") from None
        except csv.Error as err:
            raise ValueError(f"{path}: not a results summary (line {number}: {err})") from None


def iter_summary(path: Path) -> Iterator[Episode]:
    """The episodes of a summary file, read one line at a time. A file that
    is not one (another header, a line too long or of the wrong length, a
    value that does not parse or is not of its form, an episode listed twice,
    more than :data:`MAX_EPISODES`) is refused with a ``ValueError`` naming
    the file, the line and the field."""
    path = Path(path)
    if not check_regular(path, "a summary"):
        raise FileNotFoundError(f"no summary {path}")
    rows = _summary_rows(path)
    header = next(rows, None)
    if header is None or tuple(header[1]) != COLUMNS:
        raise ValueError(f"{path}: not a results summary (the first line must be {','.join(COLUMNS)})")
    seen: set[tuple[str, str, float, int]] = set()
    for number, cells in rows:
        where = f"{path}, line {number}"
        if len(seen) >= MAX_EPISODES:
            raise ValueError(f"{where}: more than {MAX_EPISODES} episodes: not the summary of a table")
        if len(cells) != len(COLUMNS):
            raise ValueError(f"{where}: {len(cells)} fields, expected {len(COLUMNS)}")
        method, task, seed, success, dist, tts, spec, prior, robot, error, version = cells
        try:
            ep = Episode(method=method, task=task, seed=int(seed), success={"0": False, "1": True}[success],
                         final_distance=float(dist), time_to_success=None if tts == "" else float(tts),
                         task_spec=spec, prior=prior, robot=robot, target_error=float(error), adaptmpc=version)
        except (KeyError, ValueError):
            raise ValueError(f"{where}: a field does not parse (seed an integer, success 0 or 1, "
                             f"distances and times numbers): {','.join(cells)!r:.200}") from None
        # (a failed episode may have a time to success: within the threshold once, then out again)
        problem = (episode_problem(ep) if seed.isascii() and seed.isdigit() else
                   f"seed must be an integer >= 0 (digits only), got {seed!r:.40}")
        if problem is not None:
            raise ValueError(f"{where}: not a valid episode: {problem}")
        key = (method, task, ep.target_error, ep.seed)
        if key in seen:
            raise ValueError(f"{where}: the episode {method} / {task} / seed {ep.seed} is listed twice")
        seen.add(key)
        yield ep


def read_summary(path: Path) -> list[Episode]:
    """Every episode of a summary file (see :func:`iter_summary`)."""
    return list(iter_summary(path))


def counts_of(episodes: Iterable[Episode]) -> Tally:
    """{method: {task: [successes, episodes]}}."""
    out: Tally = {}
    for e in episodes:
        cell = out.setdefault(e.method, {}).setdefault(e.task, [0, 0])
        cell[0] += int(e.success)
        cell[1] += 1
    return out


# --- the published tables ---------------------------------------------------


@dataclass(frozen=True)
class PublishedTable:
    """A table of the documentation: which episodes it shows (its summary
    file, methods, tasks and seeds), how it is rendered, and the command that
    made its episodes.

    ``seeds`` applies to every method but those in ``seeds_of`` (the oracle
    of a slow robot may run fewer). ``robot`` keeps only one robot's
    episodes ("" the package's arm). ``rates``, if set, is the rates file of
    the demo (relative to ``adaptmpc/experiments/``) that the render writes
    from the same episodes; tables that name the same file (a robot's plain
    and approach tasks) share it, by task. ``kind`` is how it is rendered:
    "paper" (the paper's Table I beside ours), "new" (the six new tasks),
    "tasks" (methods by task), "robustness" (by target error) or "shifts"
    (methods by ``rows``, each a shift of the dynamics: successes and the
    median time to success)."""

    name: str
    source: str
    kind: str
    methods: tuple[str, ...]
    tasks: tuple[str, ...]
    command: str
    seeds: tuple[int, ...] = tuple(range(25))
    seeds_of: Mapping[str, tuple[int, ...]] = field(default_factory=dict)
    robot: str = ""
    target_errors: tuple[float, ...] = (0.0,)
    rates: str | None = None
    # A shifts table's rows: (label, the task names' pattern, "{task}" the
    # paper's task), under the header ``shift``.
    rows: tuple[tuple[str, str], ...] = ()
    shift: str = ""

    def seeds_for(self, method: str) -> tuple[int, ...]:
        return self.seeds_of.get(method, self.seeds)

    def selects(self, e: Episode) -> bool:
        return (e.method in self.methods and e.task in self.tasks and e.seed in self.seeds_for(e.method)
                and e.robot == self.robot and e.target_error in self.target_errors)


# The rows of Table I as published: the registry's table methods and the
# project's variants of them (bench/research/variants.toml), in this order.
ARM_TABLE_METHODS = ("adapt-linear", "adapt-gmm", "nn2-only", "adapt-nn1", "adapt-nn2", "adapt-nn2-honest",
                     "adapt-nn2-honest-along-plan", "ours-adapt-nn2", "ours-nn2-only", "nn2s-only",
                     "adapt-nn2s-honest-along-plan", "gp-only", "adapt-gp", "adapt-gp-honest", "oracle")
UR5E = "8b42ec852b8fbcaa"  # examples/robots/ur5e.toml's fingerprint
PANDA = "4bac7953ce62d0ec"  # examples/robots/panda.toml's
UR5E_METHODS = ("ours-adapt-nn2", "ours-nn2-only", "offset-free", "adapt-nn2", "oracle")
SHIFT_METHODS = ("ours-adapt-nn2", "ours-nn2-only", "offset-free", "oracle")
ROBUSTNESS_METHODS = ("nn2-only", "adapt-nn2", "ours-nn2-only", "ours-adapt-nn2")
ROBUSTNESS_OFFSETS = (0.005, 0.01, 0.015)
PAYLOAD_MASSES = ("0", "1", "2", "3")


def _payload_rows(suffix: str = "") -> tuple[tuple[str, str], ...]:
    return tuple((f"{m} kg", ("{task}" if m == "0" else f"{{task}}-{m}kg") + suffix) for m in PAYLOAD_MASSES)


def _row_tasks(rows: tuple[tuple[str, str], ...]) -> tuple[str, ...]:
    return tuple(pattern.format(task=t) for _, pattern in rows for t in TASKS)


UR5E_PAYLOAD_APPROACH = _payload_rows("-approach")
UR5E_PAYLOAD = _payload_rows()
CABLE_TENSIONS = ("30", "60", "90")
UR5E_CABLE_APPROACH = (("0 N", "{task}-approach"),) + tuple((f"{t} N", f"{{task}}-cable-{t}N-approach")
                                                            for t in CABLE_TENSIONS)

TABLES: dict[str, PublishedTable] = {t.name: t for t in (
    PublishedTable(
        "arm-table", "arm-table.csv", "paper", ARM_TABLE_METHODS, TASKS,
        "adaptmpc table --seeds 0-24 --out runs/table --workers 2 --variants bench/research/variants.toml "
        "--methods " + ",".join(ARM_TABLE_METHODS),
        rates="measured_rates.json"),
    PublishedTable(
        "arm-new-tasks", "arm-new-tasks.csv", "new", ("ours-adapt-nn2", "ours-nn2-only", "adapt-nn2", "nn2-only",
                                                       "oracle"), NEW_TASKS,
        "adaptmpc table --suite new --seeds 0-24 --out runs/table-new --workers 2",
        rates="measured_rates_new.json"),
    PublishedTable(
        "arm-robustness", "arm-robustness.csv", "robustness", ROBUSTNESS_METHODS, TASKS,
        "adaptmpc robustness --offsets 0.005,0.01,0.015 --seeds 0-24 --out runs/robust --workers 2",
        target_errors=ROBUSTNESS_OFFSETS),
    PublishedTable(
        "arm-payload", "arm-payload.csv", "tasks", SHIFT_METHODS, tuple(f"{t}-1.5kg" for t in TASKS),
        "adaptmpc eval --method M --task $(ls examples/tasks/payload/*-1.5kg.toml | paste -sd,) --seeds 0-24 "
        "--out runs/payload-1.5kg --workers 2  # for each method M"),
    PublishedTable(
        "ur5e-table", "ur5e-table.csv", "tasks", UR5E_METHODS, TASKS,
        "adaptmpc eval --robot examples/robots/ur5e.toml --no-task-defaults --method M --task all --seeds 0-24 "
        "--out runs/ur5e --workers 2  # for each method M",
        robot=UR5E, rates=f"measured_rates_robots/{UR5E}.json"),
    PublishedTable(
        "ur5e-approach", "ur5e-approach.csv", "tasks", UR5E_METHODS, tuple(f"{t}-approach" for t in TASKS),
        "adaptmpc eval --robot examples/robots/ur5e.toml --method M --task $(ls examples/tasks/approach/*.toml | "
        "paste -sd,) --seeds 0-24 --out runs/ur5e-approach --workers 2  # for each method M",
        robot=UR5E, rates=f"measured_rates_robots/{UR5E}.json"),
    PublishedTable(
        "ur5e-payload-approach", "ur5e-payload-approach.csv", "shifts", SHIFT_METHODS,
        _row_tasks(UR5E_PAYLOAD_APPROACH),
        "python bench/bench_shifts.py --approach --robot examples/robots/ur5e.toml "
        "--out runs/ur5e-approach --seeds 0-24 --oracle-seeds 0-4 --workers 2",
        seeds_of={"oracle": tuple(range(5))}, robot=UR5E, rows=UR5E_PAYLOAD_APPROACH, shift="payload"),
    PublishedTable(
        "ur5e-payload", "ur5e-payload.csv", "shifts", SHIFT_METHODS, _row_tasks(UR5E_PAYLOAD),
        "python bench/bench_shifts.py --robot examples/robots/ur5e.toml "
        "--out runs/ur5e-shifts --seeds 0-24 --oracle-seeds 0-4 --workers 2",
        seeds_of={"oracle": tuple(range(5))}, robot=UR5E, rows=UR5E_PAYLOAD, shift="payload"),
    PublishedTable(
        "ur5e-new-approach", "ur5e-new-approach.csv", "tasks", SHIFT_METHODS,
        tuple(f"{t}-approach" for t in NEW_TASKS),
        "adaptmpc eval --robot examples/robots/ur5e.toml --method M --task $(ls examples/tasks/approach-new/*.toml | "
        "paste -sd,) --seeds 0-24 --out runs/ur5e-approach-new --workers 2  # for each method M but the oracle, "
        "which runs --seeds 0-4",
        seeds_of={"oracle": tuple(range(5))}, robot=UR5E),
    PublishedTable(
        "ur5e-cable-approach", "ur5e-cable-approach.csv", "shifts", SHIFT_METHODS, _row_tasks(UR5E_CABLE_APPROACH),
        "python bench/bench_shifts.py --approach --masses 0 --cables " + ",".join(CABLE_TENSIONS)
        + " --robot examples/robots/ur5e.toml --out runs/ur5e-approach --seeds 0-24 "
        "--oracle-seeds 0-4 --workers 2",
        seeds_of={"oracle": tuple(range(5))}, robot=UR5E, rows=UR5E_CABLE_APPROACH, shift="cable"),
    PublishedTable(
        "panda-approach", "panda-approach.csv", "tasks", UR5E_METHODS, tuple(f"{t}-approach" for t in TASKS),
        "adaptmpc eval --robot examples/robots/panda.toml --method M --task all --seeds 0-24 --out runs/panda "
        "--workers 2  # for each method M (the approach tasks: the robot file sets them)",
        robot=PANDA, rates=f"measured_rates_robots/{PANDA}.json"),
    PublishedTable(
        "panda-payload-approach", "panda-payload-approach.csv", "shifts", SHIFT_METHODS,
        _row_tasks(UR5E_PAYLOAD_APPROACH),
        "python bench/bench_shifts.py --approach --robot examples/robots/panda.toml --out runs/panda --seeds 0-24 "
        "--oracle-seeds 0-4 --workers 2",
        seeds_of={"oracle": tuple(range(5))}, robot=PANDA, rows=UR5E_PAYLOAD_APPROACH, shift="payload"),
)}


def _median_time(episodes: Sequence[Episode]) -> str:
    times = [e.time_to_success for e in episodes if e.success and e.time_to_success is not None]
    return f", {statistics.median(times):.1f} s" if times else ""


def _tasks_table(counts: Tally, methods: Sequence[str], tasks: Sequence[str], label: Callable[[str], str]) -> str:
    lines = ["| method | " + " | ".join(tasks) + " | total |", "|" + "---|" * (len(tasks) + 2)]
    for m in methods:
        per = [counts.get(m, {}).get(t, [0, 0]) for t in tasks]
        lines.append(f"| {label(m)} | " + " | ".join(f"{k}/{n}" for k, n in per)
                     + f" | {sum(c[0] for c in per)}/{sum(c[1] for c in per)} |")
    return "\n".join(lines) + "\n"


def _shifts_table(table: PublishedTable, episodes: Sequence[Episode]) -> str:
    lines = [f"| {table.shift} | " + " | ".join(f"`{m}`" for m in table.methods) + " |",
             "|---|" + "---|" * len(table.methods)]
    for label, pattern in table.rows:
        names = {pattern.format(task=t) for t in TASKS}
        cells = []
        for m in table.methods:
            mine = [e for e in episodes if e.method == m and e.task in names]
            cells.append(f"{sum(e.success for e in mine)}/{len(mine)}{_median_time(mine)}")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _headline(arm: Sequence[Episode], payload: Sequence[Episode], robot: Sequence[Episode],
              approach: Sequence[Episode]) -> str:
    """The README's first table: the paper's method, the shipped variant,
    its twin, offset-free MPC and the oracle on the package's arm (beside
    the paper's Table I), on the arm holding a payload, and on the UR5e
    (without and with a pre-insertion pose)."""
    from adaptmpc.experiments.table import _paper

    rows = (("the paper's method", "adapt-nn2"), ("shipped variant", "ours-adapt-nn2"),
            ("its twin, without adaptation", "ours-nn2-only"), ("offset-free MPC", "offset-free"),
            ("oracle (the simulator's model)", "oracle"))
    counts = [counts_of(arm), counts_of(payload), counts_of(robot), counts_of(approach)]

    def total(c: Tally, m: str) -> str:
        k, n = (sum(v[i] for v in c.get(m, {}).values()) for i in (0, 1))
        return f"{k}/{n}" if n else "—"

    lines = ["| method | paper, Table I | the package's arm | the arm, 1.5 kg payload | Menagerie's UR5e | the UR5e, "
             "approaching from above |", "|---|---|---|---|---|---|"]
    for what, m in rows:
        paper = _paper(m)
        lines.append(f"| {what} (`{m}`) | {'—' if paper is None else f'{sum(paper)}/100'} | "
                     + " | ".join(total(c, m) for c in counts) + " |")
    sources = [TABLES[n] for n in ("arm-table", "arm-payload", "ur5e-table", "ur5e-approach")]
    methods = ",".join(m for _, m in rows if m != "offset-free")
    return ("\n".join(lines) + "\n\n<sub>From " + ", ".join(f"`results/{t.source}`" for t in sources)
            + f" (the tables of docs/results.md): `adaptmpc table --seeds 0-24 --methods {methods} --out runs/table "
            f"--workers 2`; " + "; ".join(f"`{t.command}`" for t in sources[1:]) + ".</sub>\n")


def render_table(table: PublishedTable, episodes: Sequence[Episode]) -> str:
    """The markdown of one table (its rows, then the line that says where its
    episodes come from)."""
    from adaptmpc.experiments.table import _label, render_markdown, render_robot_markdown

    chosen = [e for e in episodes if table.selects(e)]
    if not chosen:
        raise ValueError(f"results/{table.source} holds no episode of the table {table.name}")
    counts = counts_of(chosen)
    if table.kind == "paper":
        body = render_markdown(counts, table.methods)
    elif table.kind == "new":
        body = render_robot_markdown(counts, table.methods, tasks=table.tasks)
    elif table.kind == "tasks":
        body = _tasks_table(counts, table.methods, table.tasks, _label)
    elif table.kind == "robustness":
        from adaptmpc.experiments.table import render_robustness

        by_offset = {err: counts_of(e for e in chosen if e.target_error == err) for err in table.target_errors}
        body = render_robustness(by_offset, table.methods)
    elif table.kind == "shifts":
        body = _shifts_table(table, chosen)
    else:
        raise ValueError(f"table {table.name}: unknown kind {table.kind!r}")
    return body + f"\n<sub>{len(chosen)} episodes, `results/{table.source}`; made by `{table.command}`</sub>\n"


def rates_of(tables: Sequence[tuple[PublishedTable, Sequence[Episode]]]) -> str:
    """The demo's rates file of one or more tables of the same seeds (the
    format of ``adaptmpc table``'s rates.json: successes by method, then by
    task, over every table given; a method run on fewer seeds is left out,
    since the file states one set of seeds)."""
    if len({t.seeds for t, _ in tables}) != 1:
        raise ValueError(f"one rates file takes tables of the same seeds, got {', '.join(t.name for t, _ in tables)}")
    successes: dict[str, dict[str, list[int]]] = {}
    # What each rate was measured on: the task's fingerprint and the method's
    # prior there (when one across the episodes), so that the demo quotes a
    # rate only for the same task and priors.
    made: dict[str, dict[str, list[str]]] = {}
    for table, episodes in tables:
        chosen = [e for e in episodes if table.selects(e)]
        counts = counts_of(chosen)
        for m in (m for m in table.methods if table.seeds_for(m) == table.seeds):
            for t in table.tasks:
                if t in counts.get(m, {}):
                    successes.setdefault(m, {})[t] = counts[m][t]
                    specs = {e.task_spec for e in chosen if e.method == m and e.task == t}
                    priors = {e.prior for e in chosen if e.method == m and e.task == t}
                    made.setdefault(m, {})[t] = [specs.pop() if len(specs) == 1 else MIXED,
                                                 priors.pop() if len(priors) == 1 else MIXED]
    return json.dumps({"seeds": list(tables[0][0].seeds), "successes": successes, "measured_on": made},
                      indent=1) + "\n"


MIXED = "mixed"  # a rate measured over episodes of several task or prior fingerprints


_MARKER = re.compile(r"(<!-- results:([a-z0-9-]+) -->\n)(.*?)(<!-- /results:\2 -->)", re.S)


_ANY_MARKER = re.compile(r"<!--\s*(/?)\s*results:([^\s>]*)\s*-->")


_CONTROL_NAMES = {"\t": "CHARACTER TABULATION", "\n": "LINE FEED", "\r": "CARRIAGE RETURN"}


def _describe(c: str) -> str:
    """A character as a message shows it: its repr, code point and name."""
    return f"{c!r} (U+{ord(c):04X} {unicodedata.name(c, _CONTROL_NAMES.get(c, 'a control character'))})"


def _first_difference(expected: str, got: str) -> tuple[int, str]:
    """Where ``got`` first differs from ``expected`` (0-based) and how."""
    i = next((i for i, (a, b) in enumerate(zip(expected, got)) if a != b), min(len(expected), len(got)))
    if i == len(got):
        return i, f"the marker ends where {_describe(expected[i])} belongs"
    if i == len(expected):
        return i, f"{_describe(got[i])} is one character too many"
    return i, f"{_describe(got[i])} where {_describe(expected[i])} belongs"


def _check_markers(path: Path, text: str) -> None:
    """Every marker opens and closes once, in that order, one table at a
    time, written exactly as ``<!-- results:NAME -->`` on its own line. A
    marker that is not says where (the line and the column) and what differs
    (the character, its code point and name: a no-break space or a
    trailing blank looks like the right one)."""
    open_name: str | None = None
    for m in _ANY_MARKER.finditer(text):
        closing, name = m.group(1) == "/", m.group(2)
        line = text.count("\n", 0, m.start()) + 1
        column = m.start() - (text.rfind("\n", 0, m.start()) + 1) + 1  # the marker's first character's
        slash = "/" if closing else ""
        exact, got = f"<!-- {slash}results:{name} -->", m.group(0)
        bad = next((i for i, c in enumerate(name) if not re.fullmatch(r"[a-z0-9-]", c)), None)
        if bad is not None or not name:
            where = (f"column {m.start(2) - m.start() + column + bad}: {_describe(name[bad])} in the name"
                     if bad is not None else "the name is empty")
            raise ValueError(f"{path}, line {line}: a table's marker must read '<!-- {slash}results:NAME -->', NAME "
                             f"of lowercase letters, digits and '-', got {got!r}; {where}")
        if got != exact:
            i, how = _first_difference(exact, got)
            raise ValueError(f"{path}, line {line}: a table's marker must read {exact!r}, got {got!r}; "
                             f"column {column + i}: {how}")
        if not closing and not text.startswith(exact + "\n", m.start()):
            after = m.end()
            follows = "the file ends" if after == len(text) else f"{_describe(text[after])} follows it"
            raise ValueError(f"{path}, line {line}: {exact} must end its line; column {column + len(got)}: {follows}")
        if not closing and open_name is not None:
            raise ValueError(f"{path}, line {line}: {exact} inside the table {open_name!r} (close it first)")
        if closing and open_name != name:
            raise ValueError(f"{path}, line {line}: {exact} closes no open table"
                             + ("" if open_name is None else f" ({open_name!r} is open)"))
        open_name = None if closing else name
    if open_name is not None:
        raise ValueError(f"{path}: the table {open_name!r} is never closed (<!-- /results:{open_name} -->)")


def _documents(root: Path) -> list[Path]:
    files = [root / "README.md"] if (root / "README.md").is_file() else []
    return files + sorted((root / "docs").rglob("*.md"))


def inside_root(root: Path, path: Path, what: str) -> Path:
    """``path`` resolved (its links followed), which must lie inside
    ``root``: else a ``ValueError`` naming it (a link out of the repository
    is never read or written through)."""
    real, top = Path(path).resolve(), Path(root).resolve()
    if not real.is_relative_to(top):
        raise ValueError(f"{path}: {what} resolves to {real}, outside the repository's root {top}: refused "
                         "(adaptmpc results reads and writes nothing outside --root; replace the link by a file)")
    return real


def summary_path(root: Path, table: PublishedTable) -> Path:
    """Where the summary of ``table`` lies: ``root/results/SOURCE``,
    resolved, inside ``root``."""
    return inside_root(root, Path(root) / "results" / table.source, "the table's summary")


def render_all(root: Path) -> dict[Path, str]:
    """{file: its text with every table rendered}, for the documents with a
    marker and the rates files, from ``root/results/*.csv``."""
    from adaptmpc.experiments.variants import use_variants

    results = root / "results"
    cache: dict[str, list[Episode]] = {}

    if not (root / "python" / "adaptmpc" / "experiments").is_dir():
        raise ValueError(f"{root} is not the repository's root (no python/adaptmpc/experiments/ beside results/)")

    def episodes(source: str) -> list[Episode]:
        if source not in cache:
            path = results / source
            if not path.is_file():
                table = next(t for t in TABLES.values() if t.source == source)
                raise ValueError(f"{path} is missing: make its episodes ({table.command}), then "
                                 f"'adaptmpc results summarize --table {table.name} --run FOLDER'")
            cache[source] = read_summary(path)
        return cache[source]

    variants = root / "bench" / "research" / "variants.toml"
    use_variants(variants if variants.is_file() else None)  # the labels of the project's variants
    try:
        blocks = {name: render_table(t, episodes(t.source)) for name, t in TABLES.items()}
        chosen = {n: [e for e in episodes(TABLES[n].source) if TABLES[n].selects(e)]
                  for n in ("arm-table", "arm-payload", "ur5e-table", "ur5e-approach")}
        blocks["headline"] = _headline(chosen["arm-table"], chosen["arm-payload"], chosen["ur5e-table"],
                                       chosen["ur5e-approach"])
    finally:
        use_variants(None)
    out: dict[Path, str] = {}
    for path in _documents(root):
        text = inside_root(root, path, "a page").read_text(encoding="utf-8")
        _check_markers(path, text)

        def fill(match: re.Match[str], where: Path = path) -> str:
            if match.group(2) not in blocks:
                raise ValueError(f"{where}: unknown table {match.group(2)!r} (known: {', '.join(sorted(blocks))})")
            return match.group(1) + blocks[match.group(2)] + match.group(4)

        new = _MARKER.sub(fill, text)
        if new != text or _MARKER.search(text):
            out[path] = new
    package = root / "python" / "adaptmpc" / "experiments"
    for rates in dict.fromkeys(t.rates for t in TABLES.values() if t.rates is not None):
        inside_root(root, package / rates, "a rates file")
        out[package / rates] = rates_of([(t, episodes(t.source)) for t in TABLES.values() if t.rates == rates])
    return out


def _differs(path: Path, text: str) -> bool:
    return not path.is_file() or path.read_text(encoding="utf-8") != text


def stale_files(root: Path) -> list[Path]:
    """The files whose tables differ from what ``root/results`` gives."""
    return [p for p, text in render_all(root).items() if _differs(p, text)]


def write_all(root: Path) -> list[Path]:
    """Renders every table into its files; returns the files changed. Each
    is compared and rewritten under its lock, in one step (a temporary file
    renamed over it: a write cut short leaves it as it was); a link (inside
    the root) is left a link, the file it names rewritten."""
    changed = []
    for path, text in render_all(root).items():
        real = inside_root(root, path, "a rendered file")
        real.parent.mkdir(parents=True, exist_ok=True)
        with locked(real):
            if _differs(real, text):
                write_atomically(real, text)
                changed.append(path)
    return changed


def episodes_of_runs(runs: Iterable[Path]) -> Iterator[Episode]:
    """The episodes of each run, read one line at a time and validated as
    read: a summary (``.csv``, :func:`iter_summary`) or an evaluation's
    records (its folder or its ``episodes.jsonl``: every line that is an
    episode's record must be a valid one, see
    :func:`~adaptmpc.experiments.records.iter_records`). A records file
    that holds no record at all is refused."""
    for run in runs:
        if Path(run).suffix == ".csv":
            yield from iter_summary(Path(run))
            continue
        path, count = records_path(Path(run)), 0
        for rec in iter_records(path, strict=True):
            count += 1
            yield episode_of(rec)
        if not count and path.stat().st_size > 0:
            raise ValueError(f"--run: {path} holds no episode records (its lines are not the records "
                             "'adaptmpc eval' writes)")


def summarize(table: PublishedTable, records: Iterable[Record | Episode], out: Path,
              renamed: Mapping[str, str] | None = None, *, replace: bool = False) -> int:
    """Writes the summary of the records (or episodes of other summaries)
    ``table`` shows (each episode once; ``renamed`` maps a method's old ids
    to its id) to ``out``; returns how many. A summary already at ``out``
    with episodes the records do not hold is refused (a ``ValueError``
    saying how many: give it among the records to keep them) unless
    ``replace``: a run of one method does not drop the others' published
    episodes.

    The whole of it holds ``out``'s lock (another summarize of the same
    file waits for it): give ``records`` as an iterator (as
    :func:`episodes_of_runs`) for the runs to be read under it, so that
    ``out`` given among them is read as the last writer left it. An episode
    that is not of its form is refused (:func:`write_summary`); the summary
    is replaced in one step."""
    real = Path(out).resolve()  # a link: the file it names, its lock beside it
    real.parent.mkdir(parents=True, exist_ok=True)
    with locked(real):
        return _summarize(table, records, out, real, renamed or {}, replace)


def _summarize(table: PublishedTable, records: Iterable[Record | Episode], out: Path, real: Path,
               renamed: Mapping[str, str], replace: bool) -> int:
    chosen: dict[tuple[str, str, float, int], Episode] = {}
    for r in records:
        e = r if isinstance(r, Episode) else episode_of(r)
        e = dataclasses.replace(e, method=renamed.get(e.method, e.method))
        if not table.selects(e):
            continue
        key = (e.method, e.task, e.target_error, e.seed)
        first = chosen.setdefault(key, e)
        if first.row() != e.row():  # as a summary holds it: a record and a summary of one episode agree
            raise ValueError(f"two records of {e.method} on {e.task}, seed {e.seed}, differ ({first} against {e}): "
                             "give the runs of one set-up")
    if not chosen:
        raise ValueError(f"no episode of the table {table.name} in the records given (its methods "
                         f"{', '.join(table.methods)}; its robot {table.robot or 'the package arm'}): nothing written")
    if real.is_file() and not replace:
        published = [dataclasses.replace(e, method=renamed.get(e.method, e.method)) for e in iter_summary(real)]
        dropped = [e for e in published if (e.method, e.task, e.target_error, e.seed) not in chosen]
        if dropped:
            methods = sorted({e.method for e in dropped})
            unshown = sum(not table.selects(e) for e in dropped)
            advice = (f"give {out} as a --run too to keep them, or --replace to drop them" if not unshown else
                      f"{unshown} of them the table no longer shows: --replace to drop them")
            raise ValueError(f"{out} holds {len(dropped)} episodes the runs given do not (of {', '.join(methods)}): "
                             f"{advice}; nothing written")
    return write_summary(chosen.values(), real)


__all__ = ["COLUMNS", "MAX_EPISODES", "MAX_LINE", "MIXED", "TABLES", "Episode", "PublishedTable", "counts_of",
           "episode_of", "episode_problem", "episodes_of_runs", "inside_root", "iter_summary", "read_summary",
           "render_all", "render_table", "rates_of", "stale_files", "summarize", "summary_path", "write_all",
           "write_summary"]

"""The paper's simulated table (Table I): every method on every task, k/25
successes, beside the paper's numbers; ``adaptmpc table``.

The episodes are ``evaluate``'s: one JSON line per finished episode in
``OUT/episodes.jsonl`` (so a rerun resumes where it stopped), and the table
is always rendered from those lines: ``OUT/table.md`` in the paper's layout
(one row per method, the four tasks and the total) and ``OUT/table.png``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Iterable

from adaptmpc.methods import TASK_NAMES

# Paper, Table I (simulated; successes out of 25 per task, in our task order:
# cylinder insertion, cross insertion, cylinder stacking, square stacking).
PAPER: dict[str, tuple[int, int, int, int]] = {
    "adapt-linear": (10, 5, 18, 10),
    "adapt-gmm": (10, 6, 25, 18),
    "nn2-only": (8, 1, 19, 12),
    "adapt-nn1": (14, 8, 20, 14),
    "adapt-nn2": (19, 11, 25, 20),
}
LABELS = {
    "oracle": "oracle (simulator's own model; ours only)",
    "adapt-linear": "adaptation + linear prior (\"regularization\")",
    "adapt-gmm": "adaptation + GMM prior",
    "nn2-only": "network #2 without adaptation",
    "adapt-nn1": "adaptation + network #1",
    "adapt-nn2": "adaptation + network #2 (full method)",
    "gp-only": "GP without adaptation (paper: robot only, 0/15)",
    "adapt-gp": "adaptation + GP prior (paper: robot only, 1/15)",
}
TABLE_METHODS = ("adapt-linear", "adapt-gmm", "nn2-only", "adapt-nn1", "adapt-nn2", "gp-only", "adapt-gp", "oracle")


def load_records(path: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in Path(path).read_text().splitlines() if line.strip()]


def tally(records: Iterable[dict[str, Any]], seeds: Iterable[int] | None = None) -> dict[str, dict[str, list[int]]]:
    """{method: {task: [successes, trials]}} over the records (of ``seeds`` only, if given)."""
    keep = None if seeds is None else set(seeds)
    out: dict[str, dict[str, list[int]]] = {}
    for r in records:
        if keep is not None and int(r["seed"]) not in keep:
            continue
        cell = out.setdefault(r["method"], {}).setdefault(r["task"], [0, 0])
        cell[0] += int(bool(r["success"]))
        cell[1] += 1
    return out


def format_successes(counts: dict[str, dict[str, list[int]]], methods: Iterable[str], width: int = 12) -> str:
    """A plain-text k/n table (tasks as rows, methods as columns, a total row)
    for benchmark scripts."""
    methods = list(methods)
    lines = [f"{'task':16s}" + "".join(f"{m:>{width}s}" for m in methods)]
    cell = lambda k, n: f"{k:>{width - 4}d}/{n:<3d}"  # noqa: E731
    for t in TASK_NAMES:
        lines.append(f"{t:16s}" + "".join(cell(*counts.get(m, {}).get(t, [0, 0])) for m in methods))
    totals = [[sum(c[i] for c in counts.get(m, {}).values()) for i in (0, 1)] for m in methods]
    lines.append(f"{'total':16s}" + "".join(cell(k, n) for k, n in totals))
    return "\n".join(lines)


def render_markdown(counts: dict[str, dict[str, list[int]]], methods: Iterable[str], note: str = "") -> str:
    """The table in the paper's layout: ours as k/n, the paper's beside it."""
    tasks = TASK_NAMES
    head = "| method | " + " | ".join(tasks) + " | total | paper (per task; total /100) |"
    lines = [head, "|" + "---|" * (len(tasks) + 3)]
    for m in methods:
        row = counts.get(m, {})
        cells, k_all, n_all = [], 0, 0
        for t in tasks:
            k, n = row.get(t, [0, 0])
            cells.append(f"{k}/{n}")
            k_all, n_all = k_all + k, n_all + n
        paper = PAPER.get(m)
        ptxt = "—" if paper is None else f"{' / '.join(map(str, paper))}; {sum(paper)}"
        lines.append(f"| {LABELS.get(m, m)} | " + " | ".join(cells) + f" | {k_all}/{n_all} | {ptxt} |")
    text = "\n".join(lines) + "\n"
    return text + (f"\n{note}\n" if note else "")


def plot_table(counts: dict[str, dict[str, list[int]]], methods: list[str], path: Path) -> Path:
    """Total successes per method, ours beside the paper's, as a bar chart."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    ours = [100.0 * sum(c[0] for c in counts.get(m, {}).values()) / max(1, sum(c[1] for c in counts.get(m, {}).values()))
            for m in methods]
    paper = [float(sum(PAPER[m])) if m in PAPER else np.nan for m in methods]
    x = np.arange(len(methods))
    fig, ax = plt.subplots(figsize=(8, 3.6), dpi=110)
    ax.bar(x - 0.2, ours, 0.4, label="ours (% of trials)")
    ax.bar(x + 0.2, paper, 0.4, label="paper (of 100)")
    ax.set_xticks(x, methods, rotation=15)
    ax.set_ylabel("successes (%)")
    ax.set_ylim(0, 100)
    ax.legend()
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def write_table(out: Path, methods: list[str], seeds: list[int], note: str = "") -> dict[str, dict[str, list[int]]]:
    """Renders OUT/table.md and OUT/table.png from OUT/episodes.jsonl."""
    counts = tally(load_records(out / "episodes.jsonl"), seeds)
    (out / "table.md").write_text(render_markdown(counts, methods, note))
    plot_table(counts, methods, out / "table.png")
    return counts


def render_robustness(counts_by_offset: dict[float, dict[str, dict[str, list[int]]]], methods: Iterable[str],
                      note: str = "") -> str:
    """Successes per method (rows) and target error (columns), summed over
    the tasks, with the per-task counts in brackets (task order as TASK_NAMES)."""
    offsets = sorted(counts_by_offset)
    lines = ["| method | " + " | ".join(f"{100 * e:.1f} cm" for e in offsets) + " |",
             "|" + "---|" * (len(offsets) + 1)]
    for m in methods:
        cells = []
        for e in offsets:
            row = counts_by_offset[e].get(m, {})
            per = [row.get(t, [0, 0]) for t in TASK_NAMES]
            cells.append(f"{sum(c[0] for c in per)}/{sum(c[1] for c in per)} ({', '.join(str(c[0]) for c in per)})")
        lines.append(f"| {LABELS.get(m, m)} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n" + (f"\n{note}\n" if note else "")


__all__ = ["PAPER", "format_successes", "render_robustness", "TABLE_METHODS", "load_records", "plot_table", "render_markdown", "tally", "write_table"]

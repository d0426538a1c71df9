"""Plots of recorded episodes (matplotlib, written as PNG files)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any


def load_episode(path: Path, task: str, method: str, seed: int) -> dict[str, Any]:
    """The record of one episode from an ``episodes.jsonl`` file."""
    for line in Path(path).read_text().splitlines():
        rec = json.loads(line)
        if rec["task"] == task and rec["method"] == method and int(rec["seed"]) == seed:
            return rec
    raise KeyError(f"no episode ({task}, {method}, seed {seed}) in {path}")


def plot_episode(record: dict[str, Any], out: Path) -> Path:
    """Distance to the target and, for adaptive controllers, beta, N and rho
    over time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    diag = record.get("diagnostics") or {}
    panels = [("distance (m)", record["distances"], "linear")]
    for name, label, scale in (("beta", "β", "linear"), ("N", "N", "log"), ("rho", "ρ", "log")):
        if name in diag:
            panels.append((label, diag[name], scale))
    fig, axes = plt.subplots(len(panels), 1, figsize=(7, 1.8 * len(panels)), sharex=True, squeeze=False)
    t = [0.05 * (i + 1) for i in range(len(record["distances"]))]
    for ax, (label, values, scale) in zip(axes[:, 0], panels):
        ax.plot(t[: len(values)], values, lw=1.2)
        ax.set_ylabel(label)
        ax.set_yscale(scale)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("time (s)")
    outcome = "success" if record["success"] else "failure"
    axes[0, 0].set_title(f"{record['method']} on {record['task']}, seed {record['seed']}: {outcome}, "
                         f"final distance {100 * record['final_distance']:.1f} cm")
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out

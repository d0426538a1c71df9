"""Media written by the experiments: animated GIFs of episodes, and PNG plots
(matplotlib, Agg backend) of an episode's record, of training losses and of
success counts beside the paper's. Pillow and matplotlib are imported when a
file is written.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np


def _pyplot() -> Any:
    """matplotlib.pyplot on the non-interactive Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def write_gif(frames: list[Any], path: Path, frame_ms: int = 100) -> Path:
    """Frames (H, W, 3 uint8 arrays) as an animated GIF."""
    from PIL import Image

    if not frames:
        raise ValueError("no frames to write")
    path.parent.mkdir(parents=True, exist_ok=True)
    images = [Image.fromarray(f) for f in frames]
    images[0].save(path, save_all=True, append_images=images[1:], duration=frame_ms, loop=0, optimize=True)
    return path


def plot_episode(record: dict[str, Any], out: Path) -> Path:
    """Distance to the target and, for adaptive controllers, beta, N and rho
    over time; the steps in which the object touches the fixture or the
    table are shaded."""
    plt = _pyplot()
    diag = record.get("diagnostics") or {}
    panels = [("distance (m)", record["distances"], "linear")]
    for name, label, scale in (("beta", "β", "linear"), ("N", "N", "log"), ("rho", "ρ", "log")):
        if name in diag:
            panels.append((label, diag[name], scale))
    fig, axes = plt.subplots(len(panels), 1, figsize=(7, 1.8 * len(panels)), sharex=True, squeeze=False)
    dt = float(record.get("dt", 0.05))
    t = [dt * (i + 1) for i in range(len(record["distances"]))]
    contacts = record.get("contacts") or []
    for ax, (label, values, scale) in zip(axes[:, 0], panels):
        ax.plot(t[: len(values)], values, lw=1.2)
        ax.set_ylabel(label)
        ax.set_yscale(scale)
        ax.grid(alpha=0.3)
        for k, touching in enumerate(contacts):  # shade the steps in contact
            if touching and k < len(t):
                ax.axvspan(t[k] - dt, t[k], color="tab:orange", alpha=0.15, lw=0)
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


def plot_losses(train: list[float], val: list[float], best: int, title: str, path: Path) -> Path:
    """Training and validation loss per epoch, with the kept (best) epoch marked."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5, 3.2), dpi=100)
    ax.semilogy(np.arange(1, len(train) + 1), train, label="training")
    ax.semilogy(np.arange(1, len(val) + 1), val, label="validation")
    ax.axvline(best + 1, color="0.6", ls="--", lw=1, label=f"kept (epoch {best + 1})")
    ax.set_xlabel("epoch")
    ax.set_ylabel("normalised next-state MSE")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def plot_successes(methods: list[str], ours: list[float], paper: list[float | None], path: Path) -> Path:
    """Successes per method, ours (% of trials) beside the paper's (of 100), as a bar chart."""
    plt = _pyplot()
    x = np.arange(len(methods))
    fig, ax = plt.subplots(figsize=(8, 3.6), dpi=110)
    ax.bar(x - 0.2, ours, 0.4, label="ours (% of trials)")
    ax.bar(x + 0.2, [np.nan if p is None else p for p in paper], 0.4, label="paper (of 100)")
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


__all__ = ["plot_episode", "plot_losses", "plot_successes", "write_gif"]

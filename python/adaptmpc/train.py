"""Training the network priors hold-one-out: ``adaptmpc train-prior``.

``train_prior(data, arch, exclude, out)`` trains network ``arch`` on every
transition of ``data`` except those of task ``exclude`` and writes, in
``out``: ``ARCH-without-TASK.pt`` (TorchScript), ``ARCH-without-TASK.json``
(manifest) and ``ARCH-without-TASK.png`` (the loss curves). The shipped
priors (``adaptmpc/shipped_priors``) are made by ``make priors``: the
standard data collection followed by this for both networks and all four
tasks.
"""

from __future__ import annotations

import platform
from pathlib import Path
from typing import Any

import numpy as np

from adaptmpc.data import TransitionDataset
from adaptmpc.priors import tuple_gaussian

SHIPPED = Path(__file__).parent / "shipped_priors"


def prior_name(arch: str, exclude: str) -> str:
    return f"{arch}-without-{exclude}"


def shipped_prior(arch: str, task: str, folder: Path | None = None) -> Path:
    """The file of network ``arch`` trained without ``task`` (in ``folder``,
    default the priors shipped with the package)."""
    path = (SHIPPED if folder is None else Path(folder)) / f"{prior_name(arch, task)}.pt"
    if not path.is_file():
        raise FileNotFoundError(f"no network prior {path}; make it with "
                                f"'adaptmpc train-prior --arch {arch} --exclude {task} --data DATA --out {path.parent}'")
    return path


def plot_losses(train: list[float], val: list[float], best: int, title: str, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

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


def train_prior(data: Path | TransitionDataset, arch: str, exclude: str, out: Path, *, seed: int = 0,
                progress: bool = True, **options: Any) -> Path:
    """Trains, checks the split and writes the three files; returns the .pt path."""
    import torch

    from adaptmpc.networks import train_network
    from adaptmpc.serialization import data_hash, save_network

    full = data if isinstance(data, TransitionDataset) else TransitionDataset.load(Path(data))
    if exclude not in full.tasks:
        raise ValueError(f"exclude must be one of the data's tasks {full.tasks}, got {exclude!r}")
    split = full.excluding(exclude)
    if exclude in set(split.task.tolist()):
        raise AssertionError("the hold-one-out split contains the held-out task")
    result = train_network(split, arch, seed=seed, progress=progress, **options)
    mean, cov = tuple_gaussian(split.tuples())
    out = Path(out)
    name = prior_name(arch, exclude)
    manifest = {
        "arch": arch, "excluded_task": exclude, "trained_on": split.tasks,
        "data_hash": data_hash(split.x, split.u, split.x_next, split.task),
        "dx": int(split.x.shape[1]), "du": int(split.u.shape[1]), "dt": result.model.dt,
        "n_train": result.n_train, "n_val": result.n_val, "epochs": len(result.val_loss),
        "best_epoch": result.best_epoch + 1, "val_rmse_normalised": result.val_rmse,
        "seconds": round(result.seconds, 1), "seed": seed, "torch": torch.__version__,
        "python": platform.python_version(),
    }
    path = save_network(result.model, out / f"{name}.pt", manifest, mean, cov, result.residual_cov)
    plot_losses(result.train_loss, result.val_loss, result.best_epoch,
                f"{arch} without {exclude}: validation RMSE {result.val_rmse:.3f}", out / f"{name}.png")
    return path


__all__ = ["SHIPPED", "plot_losses", "prior_name", "shipped_prior", "train_prior"]

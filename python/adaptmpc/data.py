"""Transition datasets: the prior experience (x, u, x') of other tasks.

On disk a dataset is a folder of ``.npz`` shards, each with the arrays
``x`` (n, dX), ``u`` (n, dU), ``x_next`` (n, dX), ``task`` (n,) task labels
and ``episode`` (n,) episode ids, plus a ``meta`` JSON string. Shards are
written whole by ``save`` (to a temporary name, then renamed), so an
interrupted collection never leaves a torn shard.
"""

from __future__ import annotations

import json
import os
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

# The standard prior data (``adaptmpc collect``'s defaults): episodes of
# 200 steps per task and of free motion, 960 000 transitions in all.
EPISODES_PER_TASK = 600
FREE_MOTION_EPISODES = 2400


@dataclass(frozen=True)
class TransitionDataset:
    x: np.ndarray
    u: np.ndarray
    x_next: np.ndarray
    task: np.ndarray
    episode: np.ndarray

    def __post_init__(self) -> None:
        n = self.x.shape[0]
        if self.x.ndim != 2 or self.u.ndim != 2 or self.x_next.shape != self.x.shape:
            raise ValueError(f"x and x_next must be (n, dX) and u (n, dU); got {self.x.shape}, {self.x_next.shape}, {self.u.shape}")
        for name in ("u", "task", "episode"):
            if getattr(self, name).shape[0] != n:
                raise ValueError(f"{name} must have {n} rows, got {getattr(self, name).shape[0]}")
        for name in ("x", "u", "x_next"):
            if not np.all(np.isfinite(getattr(self, name))):
                raise ValueError(f"{name} contains NaN or inf")

    def __len__(self) -> int:
        return int(self.x.shape[0])

    @property
    def tasks(self) -> list[str]:
        return sorted(set(self.task.tolist()))

    def tuples(self) -> np.ndarray:
        """The (n, 2 dX + dU) tuples [x; u; x'] the priors are fitted to."""
        return np.hstack([self.x, self.u, self.x_next])

    def previous(self) -> tuple[np.ndarray, np.ndarray]:
        """(x_{t-1}, u_{t-1}) of every tuple: the row before it when that row
        is the previous step of the same episode (same task and episode id,
        and its x' is this x); otherwise, at an episode's first step, (x_t, 0):
        the arm at rest before it starts, as the controller sees its first step."""
        x_prev, u_prev = self.x.copy(), np.zeros_like(self.u)
        if len(self) > 1:
            same = (self.task[1:] == self.task[:-1]) & (self.episode[1:] == self.episode[:-1])
            same &= np.all(np.abs(self.x_next[:-1] - self.x[1:]) <= 1e-9 * (1 + np.abs(self.x[1:])), axis=1)
            idx = np.flatnonzero(same) + 1
            x_prev[idx], u_prev[idx] = self.x[idx - 1], self.u[idx - 1]
        return x_prev, u_prev

    def excluding(self, task: str) -> TransitionDataset:
        """The hold-one-out split: every transition not labelled ``task``."""
        keep = self.task != task
        return self.select(keep)

    def select(self, mask: np.ndarray) -> TransitionDataset:
        return TransitionDataset(self.x[mask], self.u[mask], self.x_next[mask], self.task[mask], self.episode[mask])

    @staticmethod
    def concatenate(parts: list[TransitionDataset]) -> TransitionDataset:
        if not parts:
            raise ValueError("nothing to concatenate")
        return TransitionDataset(*(np.concatenate([getattr(p, f) for p in parts]) for f in ("x", "u", "x_next", "task", "episode")))

    def save(self, path: Path, meta: dict[str, Any] | None = None) -> Path:
        """Writes one shard atomically."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp.npz")
        np.savez_compressed(tmp, x=self.x, u=self.u, x_next=self.x_next, task=self.task.astype(str),
                            episode=self.episode, meta=json.dumps(meta or {}))
        os.replace(tmp, path)
        return path

    @staticmethod
    def load(path: Path) -> TransitionDataset:
        """A shard, or every shard below a folder (sorted by path). A folder
        that holds several collections (folders below it with a collection
        record of their own) is refused: their data would be mixed, twice
        where one is a copy of another."""
        path = Path(path)
        if path.is_dir():
            nested = sorted(str(m.parent.relative_to(path)) for m in path.rglob("collection.json"))
            if len(nested) > 1:
                raise ValueError(f"{path} holds several collections ({', '.join(nested)}): give one of them")
        files = sorted(path.rglob("*.npz")) if path.is_dir() else [path]
        files = [f for f in files if not f.name.endswith(".tmp.npz")
                 and ".priors" not in (f.relative_to(path).parts if path.is_dir() else ())]
        if not files:
            raise FileNotFoundError(f"no dataset shards in {path}")
        parts = []
        for f in files:
            try:
                # Our own handle: np.load leaks its file when the zip is corrupt.
                with open(f, "rb") as fh, np.load(fh, allow_pickle=False) as z:
                    parts.append(TransitionDataset(z["x"], z["u"], z["x_next"], z["task"], z["episode"]))
            except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as err:
                raise ValueError(f"cannot read the dataset shard {f}: {err}") from None
        return TransitionDataset.concatenate(parts)

"""Training the network priors hold-one-out: ``adaptmpc train-prior``.

``train_prior(data, arch, exclude, out)`` trains network ``arch`` on every
transition of ``data`` except those of task ``exclude`` and writes, in
``out``: ``ARCH-without-TASK.safetensors`` (the weights, as data),
``ARCH-without-TASK.json`` (manifest), ``ARCH-without-TASK.pt`` (the same
network as TorchScript, for use elsewhere) and ``ARCH-without-TASK.png``
(the loss curves). With
``exclude = "none"`` it trains on every transition and writes ``ARCH-all.*``
(the prior for tasks that no hold-one-out prior lists). The shipped priors
(``adaptmpc/priors/shipped``) are made by ``make priors``: the standard data
collection followed by this for the three networks (nn1, nn2, nn2s) and all
four tasks, and nn1 and nn2 on every task.
"""

from __future__ import annotations

import math
import platform
from pathlib import Path
from types import EllipsisType
from typing import Any

from adaptmpc._checks import boolean
from adaptmpc.data import TransitionDataset
from adaptmpc.priors.base import tuple_gaussian
from adaptmpc.priors.serialization import EVERY_TASK, prior_name


def data_physics(folder: Path) -> dict[str, Any]:
    """The training options a data folder's collection record implies: a
    robot's control step and substeps, and, for position servos, decoupled
    networks (a servo changes a joint's acceleration within a step: each
    state row its own); nothing for the package's arm (the defaults)."""
    record = data_record(Path(folder)) or {}
    options: dict[str, Any] = {key: record[key] for key in ("dt", "substeps") if key in record}
    if record.get("actuation") == "position":
        options["decoupled"] = True
    return options


def data_robot(folder: Path) -> str | None | EllipsisType:
    """The fingerprint of the robot whose data ``folder`` holds, from its
    collection record (None: the package's arm; ``...``: no record says,
    as for shards copied elsewhere or data of one's own)."""
    record = data_record(Path(folder))
    if record is None:
        return ...
    robot = record.get("robot")
    return None if robot is None else str(robot)


def data_record(folder: Path) -> dict[str, object] | None:
    """The collection record of a data folder: its own, or that of the one
    collection below it (a folder of several is refused when loaded); None
    for data without one."""
    from adaptmpc.experiments.collect import POLICY_RECORD, collection_record

    record = collection_record(folder)
    if record is None and folder.is_dir():
        nested = sorted(folder.rglob(POLICY_RECORD))
        record = collection_record(nested[0].parent) if len(nested) == 1 else None
    return record


def _check_overwrite(path: Path, robot: str | None) -> None:
    """Refuses to replace a network trained on another robot's data (a
    folder of priors serves one robot); the same robot's is retrained."""
    if not path.is_file():
        return
    from adaptmpc.envs.robot import describe_robot
    from adaptmpc.experiments.prior_cache import network_robot
    from adaptmpc.priors.serialization import LEGACY_FORMAT, FORMAT, load_manifest

    try:
        meta = load_manifest(path, formats=(FORMAT, LEGACY_FORMAT))
    except (OSError, ValueError):
        return  # not a readable network: it is replaced
    if "robot" in meta and network_robot(meta) != robot:
        theirs = network_robot(meta)
        raise ValueError(f"out: {path} was trained on the data of {describe_robot(theirs)}; this data is of "
                         f"{describe_robot(robot)}: give another --out (a folder of priors serves one robot)")


def train_prior(data: Path | TransitionDataset, arch: str, exclude: str, out: Path, *, seed: int = 0,
                progress: bool = True, robot: str | None | EllipsisType = ..., **options: Any) -> Path:
    """Trains, checks the split and writes the four files; returns the
    weights file's path. ``exclude`` is one of the data's tasks, or
    ``"none"``. Given a data folder, the options its collection record
    implies (:func:`data_physics`) come first; for a loaded dataset, pass
    them. ``robot``: the fingerprint of the robot whose data these are
    (None: the package's arm), which the manifest records; by default the
    data folder's (:func:`data_robot`); data without a collection record
    (and a loaded dataset) must name it. A network of another robot's data
    at the same place is not replaced."""
    boolean("progress", progress)
    import torch

    from adaptmpc.experiments.media import plot_losses
    from adaptmpc.priors.dynamics_net import train_network
    from adaptmpc.priors.serialization import data_hash, save_network

    out = Path(out)
    name = prior_name(arch, exclude)
    if robot is ... and not isinstance(data, TransitionDataset):
        robot = data_robot(Path(data))
    if robot is ...:
        raise ValueError("robot: these data do not say which robot they are of (no collection record): name it "
                         "(the robot's fingerprint, or None for the package's arm)")
    _check_overwrite(out / f"{name}.json", robot)
    full = data if isinstance(data, TransitionDataset) else TransitionDataset.load(Path(data))
    every = exclude == EVERY_TASK
    if exclude not in full.tasks and not every:
        raise ValueError(f"exclude must be one of the data's tasks {full.tasks} or {EVERY_TASK!r}, got {exclude!r}")
    split = full if every else full.excluding(exclude)
    if not every and exclude in set(split.task.tolist()):
        raise AssertionError("the hold-one-out split contains the held-out task")
    if not isinstance(data, TransitionDataset):  # a robot's data: its control step and substeps
        options = {**data_physics(Path(data)), **options}
    result = train_network(split, arch, seed=seed, progress=progress, **options)
    mean, cov = tuple_gaussian(split.tuples())
    manifest = {
        "arch": arch, "excluded_task": None if every else exclude, "trained_on": split.tasks,
        "data_hash": data_hash(split.x, split.u, split.x_next, split.task),
        "dx": int(split.x.shape[1]), "du": int(split.u.shape[1]), "dt": result.model.dt,
        "hidden": [int(result.model.l1.out_features), int(result.model.l2.out_features)],
        "activation": result.model.activation, "decoupled": result.model.decoupled,
        "n_train": result.n_train, "n_val": result.n_val, "epochs": len(result.val_loss),
        "best_epoch": result.best_epoch + 1, "val_rmse_normalised": result.val_rmse,
        "weight_decay": result.weight_decay,
        "seconds": round(result.seconds, 1), "seed": seed, "torch": torch.__version__,
        "training": {k: (v if not isinstance(v, float) or math.isfinite(v) else None) for k, v in options.items()},
        "python": platform.python_version(),
    }
    manifest["robot"] = robot  # whose data (None: the package's arm)
    path = save_network(result.model, out / name, manifest, mean, cov, result.residual_cov)
    plot_losses(result.train_loss, result.val_loss, result.best_epoch,
                f"{arch} {'on every task' if every else f'without {exclude}'}: validation RMSE {result.val_rmse:.3f}", out / f"{name}.png")
    return path


__all__ = ["data_physics", "data_record", "data_robot", "train_prior"]

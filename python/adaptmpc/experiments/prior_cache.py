"""The priors of the evaluated methods, each never having seen the task it is
used on (one-shot, hold-one-out): a prior fitted to the prior data without
that task, cached on disk beside the data, or the network trained without
it (shipped with the package, or from a folder). Each prior is loaded once
per process.

The fitted kinds are ``FITTED_PRIORS`` (linear, GMM, GP); the network kinds
``NETWORK_PRIORS`` (nn1, nn2, nn2s).

The disk cache holds no pickle: data folders and their caches are files
people share, and unpickling runs code. A fitted prior is its arrays in an
``.npz`` read with ``allow_pickle=False`` and a JSON manifest beside it
(kind, task, the fitting code's version, the SHA-256 of the shards it was
fitted to and of the ``.npz`` itself). The entry's name is a hash of the
shards' contents, so a shard rewritten in place refits; an entry that
cannot be read or does not match its manifest is refitted with a warning.
"""

from __future__ import annotations

import hashlib
import io
import json
import logging
import os
import zipfile
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from adaptmpc.data import TransitionDataset
from adaptmpc.priors.base import FIT_VERSION, DynamicsPrior, FittedPrior
from adaptmpc.priors.network import NetworkPrior

if TYPE_CHECKING:
    from adaptmpc.envs.robot import RobotInfo
    from adaptmpc.envs.specs import TaskSpec

log = logging.getLogger(__name__)
CACHE_FORMAT = 1


def _fit_linear(data: TransitionDataset) -> FittedPrior:
    from adaptmpc.priors.gaussian import LinearPrior

    return LinearPrior.fit(data)


def _fit_gmm(data: TransitionDataset) -> FittedPrior:
    from adaptmpc.priors.gaussian import GMMPrior

    return GMMPrior.fit(data, seed=0)


def _fit_gp(data: TransitionDataset) -> FittedPrior:
    from adaptmpc.priors.gp import GPPrior

    return GPPrior.fit(data, seed=0)


FITTED_PRIORS: dict[str, Callable[[TransitionDataset], FittedPrior]] = {
    "linear": _fit_linear, "gmm": _fit_gmm, "gp": _fit_gp,
}
NETWORK_PRIORS = ("nn1", "nn2", "nn2s")
PRIOR_KINDS = (*FITTED_PRIORS, *NETWORK_PRIORS)
# The optional extras each kind needs beyond the core (pyproject.toml).
PRIOR_EXTRAS: dict[str, tuple[str, ...]] = {"linear": (), "gmm": ("learn",), "gp": ("learn",), "nn1": ("learn",),
                                            "nn2": ("learn",), "nn2s": ("learn",)}


def _prior_class(kind: str) -> Any:
    from adaptmpc.priors.gaussian import GMMPrior, LinearPrior
    from adaptmpc.priors.gp import GPPrior

    return {"linear": LinearPrior, "gmm": GMMPrior, "gp": GPPrior}[kind]


_LOADED: dict[tuple[str, str, str], DynamicsPrior] = {}
_DATA_HASHES: dict[tuple[str, tuple[tuple[str, int, int], ...]], str] = {}


def clear_loaded() -> None:
    """Forgets the priors loaded in this process (the disk cache stays)."""
    _LOADED.clear()
    _DATA_HASHES.clear()


def _shards(data: Path) -> list[Path]:
    return sorted(p for p in data.rglob("*.npz")
                  if ".priors" not in p.relative_to(data).parts and not p.name.endswith(".tmp.npz"))


def data_sha256(data: Path) -> str:
    """SHA-256 of the prior data's shards: their paths below ``data`` and
    their bytes (computed once per process while the listing, with sizes
    and modification times, stays the same)."""
    data = Path(data)
    shards = _shards(data)
    listing = tuple((str(p.relative_to(data)), p.stat().st_size, p.stat().st_mtime_ns) for p in shards)
    key = (str(data.resolve()), listing)
    if key not in _DATA_HASHES:
        h = hashlib.sha256()
        for p in shards:
            h.update(str(p.relative_to(data)).encode() + b"\0")
            h.update(hashlib.sha256(p.read_bytes()).digest())
        _DATA_HASHES[key] = h.hexdigest()
    return _DATA_HASHES[key]


def cache_file(kind: str, task: str, data: Path) -> Path:
    """Where the fitted prior ``kind`` without ``task`` is cached:
    ``DATA/.priors/KIND-TASK-DIGEST.npz`` (and ``.json``), the digest over the
    shards' contents and the fitting code's version, so a prior is refitted
    exactly when the data or the way priors are fitted change."""
    digest = hashlib.sha256(f"fit={FIT_VERSION};data={data_sha256(Path(data))}".encode()).hexdigest()[:16]
    return Path(data) / ".priors" / f"{kind}-{task}-{digest}.npz"


def _write_atomically(path: Path, write: Callable[[Path], None]) -> None:
    tmp = path.with_name(path.name + f".{os.getpid()}.tmp")
    write(tmp)
    os.replace(tmp, path)


def _save(prior: FittedPrior, kind: str, task: str, data: Path, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    buffer = io.BytesIO()
    np.savez(buffer, allow_pickle=False, **prior.to_arrays())
    raw = buffer.getvalue()  # the manifest describes exactly these bytes

    def write_arrays(tmp: Path) -> None:
        tmp.write_bytes(raw)

    _write_atomically(path, write_arrays)
    manifest = {"format": CACHE_FORMAT, "kind": kind, "task": task, "fit_version": FIT_VERSION,
                "data_sha256": data_sha256(data), "arrays_sha256": hashlib.sha256(raw).hexdigest()}

    def write_manifest(tmp: Path) -> None:
        tmp.write_text(json.dumps(manifest, indent=1))

    _write_atomically(path.with_suffix(".json"), write_manifest)


def _load(kind: str, task: str, data: Path, path: Path) -> DynamicsPrior:
    """The cached prior at ``path``; ValueError (naming the file) when it
    is unreadable, does not match its manifest, or is not a usable prior
    (see :func:`_check_prior`)."""
    manifest_file = path.with_suffix(".json")
    try:
        manifest = json.loads(manifest_file.read_text())
        raw = path.read_bytes()
    except (OSError, json.JSONDecodeError, UnicodeDecodeError, RecursionError) as err:
        raise ValueError(f"cannot read the cached prior {manifest_file}: {err}") from None
    want = {"format": CACHE_FORMAT, "kind": kind, "task": task, "fit_version": FIT_VERSION,
            "data_sha256": data_sha256(data), "arrays_sha256": hashlib.sha256(raw).hexdigest()}
    if not isinstance(manifest, dict) or any(manifest.get(k) != v for k, v in want.items()):
        raise ValueError(f"the cached prior {path} does not match its manifest {manifest_file}")
    try:
        with np.load(io.BytesIO(raw), allow_pickle=False) as z:  # the bytes hashed above, not a second read
            arrays = {k: z[k] for k in z.files}
        bad = [k for k, a in arrays.items() if a.dtype.kind not in "fiub" or not np.all(np.isfinite(a))]
        if bad:
            raise ValueError(f"arrays {', '.join(bad)} are not finite numbers")
        prior: DynamicsPrior = _prior_class(kind).from_arrays(arrays)
        _check_prior(prior, _data_dims(data))
    except (OSError, ValueError, TypeError, KeyError, IndexError, EOFError, zipfile.BadZipFile) as err:
        raise ValueError(f"cannot read the cached prior {path}: {err}") from None
    return prior


def _data_dims(data: Path) -> tuple[int, int]:
    """(dX, dU) of the prior data, from its first shard's headers."""
    with open(_shards(data)[0], "rb") as fh, np.load(fh, allow_pickle=False) as z:
        return int(z["x"].shape[1]), int(z["u"].shape[1])


def _check_prior(prior: DynamicsPrior, dims: tuple[int, int]) -> None:
    """Refuses (ValueError) a prior that cannot serve the data's tasks: a
    dimension other than 2 dX + dU, or initial moments that are not a finite
    mean and a positive semi-definite covariance. Every prior is checked
    after fitting (nothing unusable is cached) and after loading (the cache
    guards against corruption and against code execution; anyone who can
    write the data folder can still plant a different, valid prior: delete
    ``DATA/.priors`` to refit everything)."""
    dx, du = dims
    if prior.dim != 2 * dx + du:
        raise ValueError(f"the prior is over {prior.dim} numbers, the data's tuples over 2 dX + dU = {2 * dx + du}")
    mean, cov = (np.asarray(a, float) for a in prior.moments())
    if mean.shape != (prior.dim,) or cov.shape != (prior.dim, prior.dim):
        raise ValueError(f"the prior's moments have shapes {mean.shape} and {cov.shape}")
    if not (np.all(np.isfinite(mean)) and np.all(np.isfinite(cov))):
        raise ValueError("the prior's moments are not finite")
    scale = max(1.0, float(np.max(np.abs(cov))))
    if np.max(np.abs(cov - cov.T)) > 1e-8 * scale or np.linalg.eigvalsh(0.5 * cov + 0.5 * cov.T)[0] < -1e-9 * scale:
        raise ValueError("the prior's covariance is not symmetric positive semi-definite")


def hold_one_out_prior(kind: str, task: str, data: Path) -> DynamicsPrior:
    """The prior ``kind`` (one of ``FITTED_PRIORS``) fitted to every
    transition in ``data`` except those of ``task``."""
    if kind not in FITTED_PRIORS:
        raise ValueError(f"kind must be one of {', '.join(FITTED_PRIORS)}, got {kind!r}")
    data = Path(data)
    if not _shards(data):
        raise FileNotFoundError(f"no dataset shards in {data} (collect prior data with 'adaptmpc collect')")
    key = (kind, task, data_sha256(data))  # the content: a folder rewritten in this process refits
    if key in _LOADED:
        return _LOADED[key]
    cache = cache_file(kind, task, data)
    prior: DynamicsPrior | None = None
    if cache.exists() or cache.with_suffix(".json").exists():
        try:
            prior = _load(kind, task, data, cache)
        except ValueError as err:
            log.warning("%s; fitting it again", err)
    if prior is None:
        everything = TransitionDataset.load(data)
        if task not in set(everything.task.tolist()):
            log.warning("%s has no transitions of task %r: the %s prior is fitted to all of it", data, task, kind)
        split = everything.excluding(task)
        if task in set(split.task.tolist()):
            raise AssertionError("hold-one-out split contains the held-out task")
        if len(split.x) == 0:
            raise ValueError(f"{data} holds transitions of {task} only: nothing to fit a prior that never saw it to")
        fitted = FITTED_PRIORS[kind](split)
        try:
            _check_prior(fitted, (split.x.shape[1], split.u.shape[1]))
        except ValueError as err:
            raise ValueError(f"the {kind} prior fitted to {data} without {task} is unusable ({err}); "
                             "it is not cached") from None
        _save(fitted, kind, task, data, cache)
        prior = fitted
    _LOADED[key] = prior
    return prior


def _network_file(arch: str, task: str, priors: Path | None) -> tuple[Path, bool]:
    """The file of the network ``arch`` that serves ``task`` and whether it
    is the one trained without it (see :func:`network_prior`)."""
    from adaptmpc.envs.specs import TASKS
    from adaptmpc.priors.serialization import EVERY_TASK, SHIPPED, prior_file, prior_name, shipped_prior

    if arch not in NETWORK_PRIORS:
        raise ValueError(f"arch must be one of {', '.join(NETWORK_PRIORS)}, got {arch!r}")
    folder = SHIPPED if priors is None else Path(priors)
    held_out = task in TASKS or prior_file(folder, prior_name(arch, task)) is not None
    return shipped_prior(arch, task if held_out else EVERY_TASK, priors), held_out


def prior_digest(kind: str, task: str, data: Path | None = None, priors: Path | None = None) -> str:
    """What identifies the prior ``kind`` that :func:`load_prior` gives for
    ``task`` (the records of an evaluation carry it, so that episodes made
    under other priors are never resumed as this run's): for a network, the
    SHA-256 of its weights file and of its manifest, as loading read them
    (:func:`~adaptmpc.priors.serialization.network_digest`; a network is
    loaded, once a process); for a fitted prior, of the fitting code's
    version and the prior data's shards (:func:`data_sha256`), fitting
    nothing."""
    if kind in NETWORK_PRIORS:
        return network_prior(kind, task, priors).digest  # of the files as the prior read them
    if kind not in FITTED_PRIORS:
        raise ValueError(f"unknown prior {kind!r}; known: {', '.join(PRIOR_KINDS)}")
    if data is None:
        raise ValueError(f"the {kind} prior is fitted to prior data: give the data folder (--data)")
    digest = hashlib.sha256(f"fitted {kind};fit={FIT_VERSION};data={data_sha256(Path(data))}".encode())
    return f"{kind}:{digest.hexdigest()[:16]}"


def network_prior(arch: str, task: str, priors: Path | None = None) -> NetworkPrior:
    """The network prior ``arch`` for ``task``, from ``priors`` (default the
    priors shipped with the package): the one trained without ``task``
    (hold-one-out) when there is one or when ``task`` is one of the suite's
    four, else the one trained on every task (``ARCH-all``, see
    :func:`prior_note`). Refuses a file whose manifest shows that it saw
    ``task`` (so a new task named like a task the prior was trained on is
    refused too)."""
    path, held_out = _network_file(arch, task, priors)
    key = (arch, task, str(path.resolve()))
    if key not in _LOADED:
        prior = NetworkPrior(path)
        if prior.arch != arch:
            raise ValueError(f"{path} is a network {prior.arch} (its manifest's arch), not {arch}")
        trained_on = prior.manifest.get("trained_on", [])
        expected = task if held_out else None
        if prior.excluded_task != expected or task in trained_on:
            raise ValueError(f"{path} was not trained without {task} (manifest: excluded {prior.excluded_task!r}, "
                             f"trained on {trained_on})")
        _LOADED[key] = prior
    loaded = _LOADED[key]
    assert isinstance(loaded, NetworkPrior)
    return loaded


def network_robot(manifest: Mapping[str, object]) -> str | None:
    """The fingerprint of the robot whose data trained a network (None: the
    package's arm), as its manifest states (every manifest of this version
    does: :func:`~adaptmpc.priors.serialization.load_manifest`)."""
    robot = manifest["robot"]
    return None if robot is None else str(robot)


def check_priors_folder(priors: Path | None) -> None:
    """Refuses (a ValueError) ``--priors`` given a file: it names a folder."""
    if priors is not None and Path(priors).is_file():
        raise ValueError(f"priors must be a folder of network priors (what 'adaptmpc train-prior --out' writes), "
                         f"got the file {priors}")


def check_network_fits(prior: NetworkPrior, robot: RobotInfo | None) -> None:
    """Refuses (a ValueError naming the file) a network prior that was not
    trained for ``robot`` (None: the package's arm): another state or action
    size, or data of another robot where the file says whose data it saw."""
    from adaptmpc.envs import arm
    from adaptmpc.envs.robot import POINT_COORDINATES, describe_robot

    n = len(arm.JOINTS) if robot is None else robot.dof
    dx, du = 2 * n + POINT_COORDINATES, n
    digest = None if robot is None else robot.digest
    machine = describe_robot(digest, None if robot is None else robot.name)
    if (prior.dx, prior.du) != (dx, du):
        raise ValueError(f"priors: {prior.path} is a network of {prior.dx} states and {prior.du} actions; "
                         f"{machine} has {dx} and {du}: give priors trained on its own data (--priors)")
    theirs = network_robot(prior.manifest)
    if theirs != digest:
        raise ValueError(f"priors: {prior.path} was trained on the data of {describe_robot(theirs)}, not of "
                         f"{machine}: give priors trained on its own data (--priors); a changed robot file (any "
                         "field, a cost weight too) is another robot")


def prior_note(kind: str, tasks: str | Sequence[str], priors: Path | None = None) -> str | None:
    """A line to show when, for some of ``tasks``, the network prior ``kind``
    is not a hold-one-out prior but the one trained on every task (no prior
    lists those tasks); None when every task has its hold-one-out prior or
    ``kind`` is not a network."""
    if kind not in NETWORK_PRIORS:
        return None
    names = [tasks] if isinstance(tasks, str) else list(dict.fromkeys(tasks))
    unlisted = [t for t in names if network_prior(kind, t, priors).excluded_task is None]
    if not unlisted:
        return None
    prior = network_prior(kind, unlisted[0], priors)
    them = "it" if len(unlisted) == 1 else "them"
    return (f"{', '.join(unlisted)}: no {kind} prior was trained without {them}, so the one trained on every task "
            f"is used: {Path(prior.path).name} (trained on {', '.join(prior.manifest.get('trained_on', []))}; "
            f"never on {them})")


def prior_task(task: str | TaskSpec) -> str:
    """The task whose hold-one-out priors serve ``task``: a registered
    task's own name; for any other task with the object and fixture shapes
    of one of the paper's four (a variant of it: a renamed copy, another
    clearance, threshold or payload), that task's, since a prior trained on
    it has seen the same parts; else the task's own name (a task of its own,
    served by the priors trained on every task)."""
    from adaptmpc.envs.specs import TASKS, TASKS_SPECS, TaskSpec

    if not isinstance(task, TaskSpec) or TASKS_SPECS.get(task.name) == task:
        return task if isinstance(task, str) else task.name
    for name in TASKS:
        listed = TASKS_SPECS[name]
        if (listed.object_shape, listed.fixture_shape) == (task.object_shape, task.fixture_shape):
            return name
    return task.name


def load_prior(kind: str, task: str, data: Path | None = None, priors: Path | None = None) -> DynamicsPrior:
    """The prior ``kind`` for ``task``: fitted to ``data`` without it, or the
    network trained without it (from ``priors``, default the shipped ones)."""
    if kind in NETWORK_PRIORS:
        return network_prior(kind, task, priors)
    if kind not in FITTED_PRIORS:
        raise ValueError(f"unknown prior {kind!r}; known: {', '.join(PRIOR_KINDS)}")
    if data is None:
        raise ValueError(f"the {kind} prior is fitted to prior data: give the data folder (--data)")
    return hold_one_out_prior(kind, task, Path(data))


__all__ = ["FITTED_PRIORS", "NETWORK_PRIORS", "PRIOR_EXTRAS", "PRIOR_KINDS", "cache_file",
           "check_network_fits", "check_priors_folder", "clear_loaded", "hold_one_out_prior", "load_prior", "network_prior", "network_robot",
           "prior_digest", "prior_note", "prior_task"]

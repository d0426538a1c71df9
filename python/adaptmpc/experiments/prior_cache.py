"""The priors of the evaluated methods, each never having seen the task it is
used on (one-shot, hold-one-out): a prior fitted to the prior data without
that task, cached on disk beside the data, or the network trained without
it (shipped with the package, or from a folder). Each prior is loaded once
per process.

The fitted kinds are ``FITTED_PRIORS`` (linear, GMM, GP); the network kinds
``NETWORK_PRIORS`` (nn1, nn2).
"""

from __future__ import annotations

import hashlib
import pickle
from collections.abc import Callable
from pathlib import Path

from adaptmpc.data import TransitionDataset
from adaptmpc.priors.base import FIT_VERSION, DynamicsPrior
from adaptmpc.priors.network import NetworkPrior


def _fit_linear(data: TransitionDataset) -> DynamicsPrior:
    from adaptmpc.priors.gaussian import LinearPrior

    return LinearPrior.fit(data)


def _fit_gmm(data: TransitionDataset) -> DynamicsPrior:
    from adaptmpc.priors.gaussian import GMMPrior

    return GMMPrior.fit(data, seed=0)


def _fit_gp(data: TransitionDataset) -> DynamicsPrior:
    from adaptmpc.priors.gp import GPPrior

    return GPPrior.fit(data, seed=0)


FITTED_PRIORS: dict[str, Callable[[TransitionDataset], DynamicsPrior]] = {
    "linear": _fit_linear, "gmm": _fit_gmm, "gp": _fit_gp,
}
NETWORK_PRIORS = ("nn1", "nn2")
PRIOR_KINDS = (*FITTED_PRIORS, *NETWORK_PRIORS)

_LOADED: dict[tuple[str, str, str], DynamicsPrior] = {}


def clear_loaded() -> None:
    """Forgets the priors loaded in this process (the disk cache stays)."""
    _LOADED.clear()


def cache_file(kind: str, task: str, data: Path) -> Path:
    """Where the fitted prior ``kind`` without ``task`` is cached:
    ``DATA/.priors/KIND-TASK-DIGEST.pkl``, the digest over the shards' names
    and sizes and the fitting code's version, so a prior is refitted exactly
    when the data or the way priors are fitted change."""
    data = Path(data)
    shards = sorted(p for p in data.rglob("*.npz") if ".priors" not in p.parts)
    key_text = f"fit={FIT_VERSION};" + "".join(f"{p.relative_to(data)}:{p.stat().st_size};" for p in shards)
    digest = hashlib.sha256(key_text.encode()).hexdigest()[:16]
    return data / ".priors" / f"{kind}-{task}-{digest}.pkl"


def hold_one_out_prior(kind: str, task: str, data: Path) -> DynamicsPrior:
    """The prior ``kind`` (one of ``FITTED_PRIORS``) fitted to every
    transition in ``data`` except those of ``task``."""
    if kind not in FITTED_PRIORS:
        raise ValueError(f"kind must be one of {', '.join(FITTED_PRIORS)}, got {kind!r}")
    key = (kind, task, str(Path(data).resolve()))
    if key in _LOADED:
        return _LOADED[key]
    cache = cache_file(kind, task, data)
    if cache.exists():
        prior: DynamicsPrior = pickle.loads(cache.read_bytes())
    else:
        split = TransitionDataset.load(data).excluding(task)
        if task in set(split.task.tolist()):
            raise AssertionError("hold-one-out split contains the held-out task")
        prior = FITTED_PRIORS[kind](split)
        cache.parent.mkdir(parents=True, exist_ok=True)
        tmp = cache.with_suffix(".tmp")
        tmp.write_bytes(pickle.dumps(prior))
        tmp.replace(cache)
    _LOADED[key] = prior
    return prior


def network_prior(arch: str, task: str, priors: Path | None = None) -> NetworkPrior:
    """The network prior ``arch`` trained without ``task`` (from ``priors``,
    default the priors shipped with the package); refuses a file whose
    manifest shows that it saw the task."""
    from adaptmpc.priors.serialization import shipped_prior

    if arch not in NETWORK_PRIORS:
        raise ValueError(f"arch must be one of {', '.join(NETWORK_PRIORS)}, got {arch!r}")
    path = shipped_prior(arch, task, priors)
    key = (arch, task, str(path.resolve()))
    if key not in _LOADED:
        prior = NetworkPrior(path)
        if prior.excluded_task != task or task in prior.manifest["trained_on"]:
            raise ValueError(f"{path} was not trained without {task} (manifest: excluded {prior.excluded_task!r}, "
                             f"trained on {prior.manifest['trained_on']})")
        _LOADED[key] = prior
    loaded = _LOADED[key]
    assert isinstance(loaded, NetworkPrior)
    return loaded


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


__all__ = ["FITTED_PRIORS", "NETWORK_PRIORS", "PRIOR_KINDS", "cache_file", "clear_loaded", "hold_one_out_prior",
           "load_prior", "network_prior"]

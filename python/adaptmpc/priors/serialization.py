"""Saving, loading and finding network priors: the only module that touches
the serialisation format, so that moving from TorchScript to ``torch.export``
is a change here alone. The priors shipped with the package are in
``adaptmpc/priors/shipped/`` (:func:`shipped_prior` finds one).

A network prior is two files side by side:

* ``NAME.pt``: the TorchScript module (``torch.jit.script``, float64), with
  its ``forward(inputs)`` and ``linearize(x_prev, u_prev, x, u)`` methods and
  three extra buffers: ``tuple_mean`` and ``tuple_cov`` (one Gaussian fitted
  to the training tuples [x; u; x'], the adaptive controller's initial
  moments) and ``residual_cov`` (S', the covariance of the network's
  next-state residuals on its training data). It loads by path with plain
  ``torch.jit.load``, without any class of this package.
* ``NAME.json``: the manifest (format, architecture, excluded task, the tasks
  trained on, a hash of the training data, sizes, validation error, S').

torch 2.13 marks ``torch.jit.script``, ``save`` and ``load`` deprecated and
warns on every call. The warning is expected and carries no information for
our users, so it is silenced here, and only here, for exactly those three
calls (``_torchscript_calls``); any other warning still shows.
"""

from __future__ import annotations

import contextlib
import copy
import hashlib
import json
import os
import warnings
from pathlib import Path
from typing import Any, Iterator

import numpy as np

FORMAT = 1
SHIPPED = Path(__file__).parent / "shipped"
_DEPRECATED = r"`torch\.jit\.(script|save|load)` is deprecated"


@contextlib.contextmanager
def _torchscript_calls() -> Iterator[None]:
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=_DEPRECATED, category=DeprecationWarning)
        yield


def data_hash(x: np.ndarray, u: np.ndarray, x_next: np.ndarray, task: np.ndarray) -> str:
    """SHA-256 (first 16 hex digits) of a dataset's arrays and labels."""
    h = hashlib.sha256()
    for a in (x, u, x_next):
        h.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
    h.update("\n".join(task.astype(str).tolist()).encode())
    return h.hexdigest()[:16]


def save_network(model: Any, path: Path, manifest: dict[str, Any], tuple_mean: np.ndarray, tuple_cov: np.ndarray,
                 residual_cov: np.ndarray) -> Path:
    """Scripts ``model`` (a :class:`~adaptmpc.priors.networks.DynamicsNet`) in
    float64 with the prior's buffers, writes ``path`` and the manifest beside
    it (each to a temporary name first, then renamed); returns ``path``."""
    import torch

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    model = copy.deepcopy(model).double().eval()
    model.rebuild_integration()
    for param in model.parameters():  # no autograd bookkeeping at every call
        param.requires_grad_(False)
    model.register_buffer("tuple_mean", torch.as_tensor(tuple_mean, dtype=torch.float64))
    model.register_buffer("tuple_cov", torch.as_tensor(tuple_cov, dtype=torch.float64))
    model.register_buffer("residual_cov", torch.as_tensor(residual_cov, dtype=torch.float64))
    tmp = path.with_name(path.name + ".tmp")
    with _torchscript_calls():
        scripted = torch.jit.script(model)
        torch.jit.save(scripted, str(tmp))
    os.replace(tmp, path)
    meta = {"format": FORMAT, **manifest, "residual_cov": np.asarray(residual_cov).tolist()}
    mtmp = manifest_path(path).with_name(manifest_path(path).name + ".tmp")
    mtmp.write_text(json.dumps(meta, indent=1))
    os.replace(mtmp, manifest_path(path))
    return path


def prior_name(arch: str, exclude: str) -> str:
    """The file stem of network ``arch`` trained without task ``exclude``."""
    return f"{arch}-without-{exclude}"


def shipped_prior(arch: str, task: str, folder: Path | None = None) -> Path:
    """The file of network ``arch`` trained without ``task`` (in ``folder``,
    default the priors shipped with the package)."""
    path = (SHIPPED if folder is None else Path(folder)) / f"{prior_name(arch, task)}.pt"
    if not path.is_file():
        raise FileNotFoundError(f"no network prior {path}; make it with "
                                f"'adaptmpc train-prior --arch {arch} --exclude {task} --data DATA --out {path.parent}'")
    return path


def manifest_path(path: Path) -> Path:
    return Path(path).with_suffix(".json")


def load_manifest(path: Path) -> dict[str, Any]:
    mp = manifest_path(path)
    if not mp.is_file():
        raise FileNotFoundError(f"no manifest {mp} beside {path}")
    meta: dict[str, Any] = json.loads(mp.read_text())
    if meta.get("format") != FORMAT:
        raise ValueError(f"{mp}: manifest format {meta.get('format')!r}, this version reads {FORMAT}")
    return meta


def load_network(path: str | Path) -> tuple[Any, dict[str, Any]]:
    """(scripted module, manifest) of the network prior at ``path``."""
    import torch

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no network prior at {path}")
    meta = load_manifest(path)
    with _torchscript_calls():
        module = torch.jit.load(str(path), map_location="cpu")  # type: ignore[no-untyped-call]
    module.eval()
    return module, meta


__all__ = ["FORMAT", "SHIPPED", "data_hash", "load_manifest", "load_network", "manifest_path", "prior_name",
           "save_network", "shipped_prior"]

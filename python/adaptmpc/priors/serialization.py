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
* ``NAME.json``: the manifest (format, the SHA-256 of ``NAME.pt``,
  architecture, excluded task, the tasks trained on, a hash of the training
  data, sizes, validation error, S').

Loading checks the file against its manifest before TorchScript reads it
(the SHA-256: a changed or corrupted file is refused, naming it), and the
loaded module against the manifest after (architecture, sizes, buffers).
The manifest itself is trusted: it says which task the network never saw,
and whoever can rewrite both files can relabel a prior.

torch 2.13 marks ``torch.jit.script``, ``save`` and ``load`` deprecated and
warns on every call. The warning is expected and carries no information for
our users, so it is silenced here, and only here, for exactly those three
calls (``_torchscript_calls``); any other warning still shows.
"""

from __future__ import annotations

import contextlib
import copy
import hashlib
import io
import json
import os
import warnings
from pathlib import Path
from typing import Any, Iterator

import numpy as np

FORMAT = 2  # 2: the manifest carries the .pt file's SHA-256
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


def file_sha256(path: Path) -> str:
    """SHA-256 (hex) of a file's bytes, read in 1 MiB blocks."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def save_network(model: Any, path: Path, manifest: dict[str, Any], tuple_mean: np.ndarray, tuple_cov: np.ndarray,
                 residual_cov: np.ndarray) -> Path:
    """Scripts ``model`` (a :class:`~adaptmpc.priors.dynamics_net.DynamicsNet`) in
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
    meta = {"format": FORMAT, "sha256": file_sha256(tmp), **manifest,
            "residual_cov": np.asarray(residual_cov).tolist()}
    os.replace(tmp, path)
    mtmp = manifest_path(path).with_name(manifest_path(path).name + ".tmp")
    mtmp.write_text(json.dumps(meta, indent=1))
    os.replace(mtmp, manifest_path(path))
    return path


# The ``exclude`` of a network trained on every task of its data.
EVERY_TASK = "none"


def prior_name(arch: str, exclude: str) -> str:
    """The file stem of network ``arch`` trained without task ``exclude``
    (``ARCH-all`` for ``exclude`` = ``EVERY_TASK``: trained on every task)."""
    return f"{arch}-all" if exclude == EVERY_TASK else f"{arch}-without-{exclude}"


def shipped_prior(arch: str, task: str, folder: Path | None = None) -> Path:
    """The file of network ``arch`` trained without ``task`` (in ``folder``,
    default the priors shipped with the package)."""
    path = (SHIPPED if folder is None else Path(folder)) / f"{prior_name(arch, task)}.pt"
    if not path.is_file():
        raise FileNotFoundError(f"no network prior {path}; make it with "
                                f"'adaptmpc train-prior --arch {arch} --exclude {task} --data DATA --out {path.parent}'")
    return path


# Network priors shipped for robots of robot files (examples/robots/), one
# folder per robot's fingerprint (adaptmpc.envs.robot.RobotInfo.digest).
SHIPPED_ROBOTS = SHIPPED / "robots"


def shipped_robot_priors(digest: str) -> Path | None:
    """The folder of the network priors shipped for the robot of fingerprint
    ``digest`` (trained on that robot's data, as docs/robot.md makes them),
    or None: a robot file of your own (or a changed one) has none."""
    folder = SHIPPED_ROBOTS / str(digest)
    return folder if folder.is_dir() else None


def manifest_path(path: Path) -> Path:
    return Path(path).with_suffix(".json")


# Fields that loading relies on (required), and ones checked when present.
_MANIFEST_FIELDS = {"sha256": str, "arch": str, "dx": int, "du": int}
_OPTIONAL_FIELDS = {"excluded_task": str, "trained_on": list, "activation": str, "robot": str}


def load_manifest(path: Path) -> dict[str, Any]:
    """The manifest beside network prior ``path``, its format and the fields
    that loading relies on checked."""
    mp = manifest_path(path)
    if not mp.is_file():
        raise FileNotFoundError(f"no manifest {mp} beside {path}")
    try:
        meta = json.loads(mp.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError) as err:
        raise ValueError(f"{mp}: unreadable manifest ({err})") from err
    if not isinstance(meta, dict):
        raise ValueError(f"{mp}: a manifest is a JSON object, got {type(meta).__name__}")
    if meta.get("format") != FORMAT:
        hint = (" (written before manifests carried the file's SHA-256; train the prior again with "
                "'adaptmpc train-prior')" if meta.get("format") == 1 else "")
        raise ValueError(f"{mp}: manifest format {meta.get('format')!r}, this version reads {FORMAT}{hint}")
    fields = {**_MANIFEST_FIELDS, **{k: v for k, v in _OPTIONAL_FIELDS.items() if meta.get(k) is not None}}
    for name, kind in fields.items():
        if not isinstance(meta.get(name), kind) or isinstance(meta.get(name), bool):
            raise ValueError(f"{mp}: field {name!r} must be a {kind.__name__}, got {meta.get(name)!r}")
    return meta


def _check_module(module: Any, meta: dict[str, Any], path: Path) -> None:
    """Refuses a module that is not the network its manifest describes."""
    from adaptmpc.priors.dynamics_net import ARCH_SPECS, ARCHS

    arch, dx, du = meta["arch"], meta["dx"], meta["du"]
    if arch not in ARCHS:
        raise ValueError(f"{path}: manifest arch {arch!r} is not one of {', '.join(ARCHS)}")
    spec = ARCH_SPECS[arch]
    try:
        found = {"context": bool(module.context), "dx": int(module.dx), "du": int(module.du),
                 "n_in": int(module.n_in),
                 # networks saved before the activation option are ReLU networks
                 "activation": str(getattr(module, "activation", "relu"))}
        buffers = {name: tuple(getattr(module, name).shape) for name in ("tuple_mean", "tuple_cov", "residual_cov")}
        residual = np.asarray(module.residual_cov.numpy(), float)
        has_linearize = callable(getattr(module, "linearize", None))
    except (AttributeError, RuntimeError) as err:
        raise ValueError(f"{path}: not a network prior module ({err})") from err
    d = 2 * dx + du
    expected = {"context": spec.context, "dx": dx, "du": du, "n_in": (2 if spec.context else 1) * (dx + du),
                "activation": meta.get("activation", spec.activation)}
    wrong = [f"{k} {found[k]!r} (manifest: {expected[k]!r})" for k in expected if found[k] != expected[k]]
    want = {"tuple_mean": (d,), "tuple_cov": (d, d), "residual_cov": (dx, dx)}
    wrong += [f"{k} of shape {buffers[k]} (expected {want[k]})" for k in want if buffers[k] != want[k]]
    if not has_linearize:
        wrong.append("no linearize method")
    elif "residual_cov" in meta and not np.array_equal(residual, np.asarray(meta["residual_cov"], float)):
        wrong.append("residual_cov differs from the manifest's")
    if wrong:
        raise ValueError(f"{path}: the module does not match its manifest ({arch}): " + "; ".join(wrong))


def load_network(path: str | Path) -> tuple[Any, dict[str, Any]]:
    """(scripted module, manifest) of the network prior at ``path``, checked
    against its manifest: the file's SHA-256 before it is read, the module's
    architecture, sizes and buffers after."""
    import torch

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no network prior at {path}")
    meta = load_manifest(path)
    raw = path.read_bytes()  # hashed and loaded from the same bytes
    digest = hashlib.sha256(raw).hexdigest()
    if digest != meta["sha256"]:
        raise ValueError(f"{path}: SHA-256 {digest[:16]}... does not match its manifest's {meta['sha256'][:16]}...; "
                         "the file was changed or corrupted since it was written")
    try:
        with _torchscript_calls():
            module = torch.jit.load(io.BytesIO(raw), map_location="cpu")  # type: ignore[no-untyped-call]
    except RuntimeError as err:
        raise ValueError(f"{path}: not a TorchScript file ({str(err).splitlines()[0]})") from err
    _check_module(module, meta, path)
    module.eval()
    return module, meta


__all__ = ["FORMAT", "SHIPPED", "data_hash", "file_sha256", "load_manifest", "load_network", "manifest_path", "prior_name",
           "save_network", "shipped_prior", "shipped_robot_priors", "SHIPPED_ROBOTS"]

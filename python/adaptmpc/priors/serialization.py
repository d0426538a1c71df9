"""Saving, loading and finding network priors: the only module that touches
their files. The priors shipped with the package are in
``adaptmpc/priors/shipped/`` (:func:`shipped_prior` finds one).

A network prior is data, never code. Its files, side by side:

* ``NAME.safetensors``: the weights, the normalisation, the integration
  buffers (``base``, ``gain``), the state layout (``pos_index``,
  ``vel_index``) and three extra tensors: ``tuple_mean`` and ``tuple_cov``
  (one Gaussian fitted to the training tuples [x; u; x'], the adaptive
  controller's initial moments) and ``residual_cov`` (S', the covariance of
  the network's next-state residuals on its training data). safetensors
  holds named arrays and a JSON header, nothing that runs.
* ``NAME.json``: the manifest (format, the SHA-256 of the weights file, the
  architecture and sizes the network is built from, the robot whose data
  trained it, the excluded task, the tasks trained on, a hash of the
  training data, the validation error, S').
* ``NAME.pt``: the same network as a TorchScript module (``forward`` and
  ``linearize``), for use outside this package; written beside the data,
  checked at saving to compute the same function, and never loaded by the
  package.

Loading (:func:`load_network`) reads the manifest (at most
:data:`MAX_MANIFEST_BYTES`; every file is read only if it is a regular
file, never blocking on a FIFO), checks the weights file's SHA-256 against
it, builds the network with the package's own code
(:class:`~adaptmpc.priors.dynamics_net.DynamicsNet`) from the manifest's
architecture and loads the arrays into it, each checked for its name,
dtype, shape and finite values; the integration buffers must be those the
manifest's control step and substeps give, the covariances symmetric and
positive semi-definite. The manifest is trusted for what
it says (which task the network never saw, whose data trained it): whoever
can rewrite both files can relabel a prior, but never make it run code.

Priors written before this format (format 2) hold only the TorchScript
file. Reading one runs the code it holds (``torch.jit.load`` calls a
scripted module's ``__setstate__``), so it is refused unless the file's
SHA-256 is one the package ships or the caller says ``trust_code=True``
(``adaptmpc priors upgrade FOLDER --trust-code``, which converts a folder to
this format once).

torch 2.13 marks ``torch.jit.script``, ``save`` and ``load`` deprecated and
warns on every call. The warning is expected and carries no information for
our users, so it is silenced here, and only here, for exactly those calls
(``_torchscript_calls``); any other warning still shows.
"""

from __future__ import annotations

import contextlib
import copy
import hashlib
import io
import json
import math
import os
import stat
import warnings
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from types import EllipsisType
from typing import TYPE_CHECKING, Any, Callable, Iterator, Mapping

import numpy as np

from adaptmpc._files import write_atomically

if TYPE_CHECKING:
    from adaptmpc.priors.dynamics_net import DynamicsNet

FORMAT = 3  # 3: the weights as data (safetensors); 2: TorchScript only
LEGACY_FORMAT = 2
WEIGHTS_SUFFIX = ".safetensors"
TORCHSCRIPT_SUFFIX = ".pt"
MAX_MANIFEST_BYTES = 4 << 20  # a manifest is a few tens of kB
MAX_WEIGHTS_BYTES = 256 << 20  # the shipped networks are 30-300 kB
SHIPPED = Path(__file__).parent / "shipped"
_DEPRECATED = r"`torch\.jit\.(script|save|load)` is deprecated"
# The prior's own tensors, beside the network's weights and buffers.
PRIOR_TENSORS = ("tuple_mean", "tuple_cov", "residual_cov")
# The weights file's header repeats the manifest's description of the
# network (network_description), so that a manifest edited to describe
# another network is refused instead of building it around these weights.
DESCRIPTION_KEY = "adaptmpc.network"
DESCRIBED = ("activation", "context", "decoupled", "dt", "du", "dx", "hidden", "substeps")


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


def _read_file(path: Path, limit: int, what: str) -> bytes:
    """The bytes of ``path``, a regular file of at most ``limit`` bytes
    (opened without blocking and checked by the descriptor: a FIFO or a
    device is refused, not waited on); FileNotFoundError naming ``what``
    where there is none."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except FileNotFoundError:
        raise FileNotFoundError(f"no {what} {path}") from None
    except OSError as err:
        raise ValueError(f"{path}: the {what} cannot be read ({err.strerror or err})") from None
    with os.fdopen(fd, "rb") as f:
        info = os.fstat(f.fileno())
        if not stat.S_ISREG(info.st_mode):
            raise ValueError(f"{path}: the {what} is not a regular file")
        if info.st_size > limit:
            raise ValueError(f"{path}: {info.st_size} bytes; a {what} is at most {limit} bytes")
        raw = f.read(limit + 1)
    if len(raw) > limit:
        raise ValueError(f"{path}: a {what} is at most {limit} bytes")
    return raw


def _parse_json(raw: bytes, path: Path, what: str) -> Any:
    try:
        return json.loads(raw.decode())
    except (UnicodeDecodeError, ValueError, RecursionError) as err:  # ValueError: JSON, and overlong integers
        raise ValueError(f"{path}: unreadable {what} ({str(err)[:200]})") from None


def network_description(model: DynamicsNet) -> dict[str, Any]:
    """The manifest fields that the network is built from (its class's
    arguments other than the state layout, which the weights file holds)."""
    return {"dx": int(model.dx), "du": int(model.du), "context": bool(model.context), "dt": float(model.dt),
            "substeps": int(model.substeps),
            "hidden": [int(model.l1.out_features), int(model.l2.out_features)],
            "activation": str(model.activation), "decoupled": bool(model.decoupled)}


def _weights_bytes(arrays: Mapping[str, Any], meta: Mapping[str, Any]) -> bytes:
    """The safetensors bytes of ``arrays`` (NumPy), the header describing
    the network as ``meta`` does."""
    from safetensors.numpy import save

    header = {DESCRIPTION_KEY: json.dumps({k: meta.get(k) for k in DESCRIBED}, sort_keys=True)}
    return save({k: np.ascontiguousarray(v) for k, v in arrays.items()}, metadata=header)


def _manifest_text(meta: Mapping[str, Any], path: Path) -> str:
    """The manifest as written: standard JSON (a NaN or inf is refused) of at
    most :data:`MAX_MANIFEST_BYTES`, so that what is written can be read."""
    try:
        text = json.dumps(meta, indent=1, allow_nan=False)
    except ValueError as err:
        raise ValueError(f"{path}: the manifest holds a number that is not finite ({err})") from None
    if len(text.encode()) > MAX_MANIFEST_BYTES:
        raise ValueError(f"{path}: the manifest would be {len(text.encode())} bytes; at most {MAX_MANIFEST_BYTES}")
    return text


def save_network(model: Any, path: Path, manifest: Mapping[str, Any], tuple_mean: np.ndarray, tuple_cov: np.ndarray,
                 residual_cov: np.ndarray) -> Path:
    """Writes network ``model`` (a :class:`~adaptmpc.priors.dynamics_net.DynamicsNet`)
    in float64 with the prior's tensors: ``NAME.safetensors`` (the data the
    package loads), ``NAME.pt`` (TorchScript, for use elsewhere) and, last,
    the manifest ``NAME.json``, each in one step
    (:func:`~adaptmpc._files.write_atomically`). Before anything is written,
    the network the package will build from those bytes must compute
    ``model``'s function, and so must the TorchScript module. ``path`` is
    any of the three names; ``manifest`` must say whose data trained the
    network (``robot``: a robot's fingerprint, or None for the package's
    arm). Returns the weights file's path."""
    import torch

    if "robot" not in manifest or not (manifest["robot"] is None or isinstance(manifest["robot"], str)):
        raise ValueError("manifest must state 'robot': the fingerprint of the robot whose data trained the network "
                         "(None: the package's arm)")
    weights = weights_path(path)
    model = copy.deepcopy(model).double().eval()
    model.rebuild_integration()
    for param in model.parameters():  # no autograd bookkeeping at every call
        param.requires_grad_(False)
    for name, value in zip(PRIOR_TENSORS, (tuple_mean, tuple_cov, residual_cov)):
        model.register_buffer(name, torch.as_tensor(np.asarray(value, dtype=np.float64)))
    arrays = {k: v.detach().numpy() for k, v in model.state_dict().items()}
    meta = {**dict(manifest), "format": FORMAT, **network_description(model),
            "residual_cov": np.asarray(residual_cov, dtype=np.float64).tolist()}
    data = _weights_bytes(arrays, meta)
    meta["sha256"] = hashlib.sha256(data).hexdigest()
    built = build_network(_parse_weights(data, weights), meta, weights)  # what loading it will give
    _check_same_function(model, built, weights, "the network built from the weights")
    buffer = io.BytesIO()
    with _torchscript_calls():
        torch.jit.save(torch.jit.script(model), buffer)
        buffer.seek(0)
        scripted = torch.jit.load(buffer, map_location="cpu")  # type: ignore[no-untyped-call]  # our own bytes
    script_path = torchscript_path(weights)
    _check_same_function(built, scripted, script_path, "the TorchScript module")
    script = buffer.getvalue()
    meta["torchscript"] = {"file": script_path.name, "sha256": hashlib.sha256(script).hexdigest()}
    text = _manifest_text(meta, manifest_path(weights))
    weights.parent.mkdir(parents=True, exist_ok=True)
    write_atomically(weights, data)
    write_atomically(script_path, script)
    write_atomically(manifest_path(weights), text)  # last: it makes the prior
    return weights


def _check_same_function(model: Any, other: Any, path: Path, what: str) -> None:
    """Refuses ``other`` (naming ``what`` at ``path``) where its ``forward``
    or ``linearize`` differ from ``model``'s on random inputs (beyond 1e-12
    relative)."""
    import torch

    gen = torch.Generator().manual_seed(0)
    dx, du = int(model.dx), int(model.du)
    with torch.no_grad():
        inputs = torch.randn(8, int(model.n_in), generator=gen, dtype=torch.float64)
        pairs = [(model(inputs), other(inputs))]
        for _ in range(4):
            args = [torch.randn(n, generator=gen, dtype=torch.float64) for n in (dx, du, dx, du)]
            pairs += list(zip(model.linearize(*args), other.linearize(*args)))
    for ours, theirs in pairs:
        if ours.shape != theirs.shape or not torch.allclose(ours, theirs, rtol=1e-12, atol=1e-12):
            raise ValueError(f"{path}: {what} does not compute the network's function")


# The ``exclude`` of a network trained on every task of its data.
EVERY_TASK = "none"


def prior_name(arch: str, exclude: str) -> str:
    """The file stem of network ``arch`` trained without task ``exclude``
    (``ARCH-all`` for ``exclude`` = ``EVERY_TASK``: trained on every task)."""
    return f"{arch}-all" if exclude == EVERY_TASK else f"{arch}-without-{exclude}"


def _stem(path: str | Path) -> Path:
    """A prior's path without the suffix of any of its files (a stem with
    dots of its own keeps them)."""
    path = Path(path)
    return path.with_suffix("") if path.suffix in (WEIGHTS_SUFFIX, TORCHSCRIPT_SUFFIX, ".json") else path


def _sibling(path: str | Path, suffix: str) -> Path:
    stem = _stem(path)
    return stem.with_name(stem.name + suffix)


def weights_path(path: str | Path) -> Path:
    """The weights file of the prior at ``path`` (any of its files)."""
    return _sibling(path, WEIGHTS_SUFFIX)


def manifest_path(path: str | Path) -> Path:
    """The manifest of the prior at ``path`` (any of its files)."""
    return _sibling(path, ".json")


def torchscript_path(path: str | Path) -> Path:
    """The TorchScript file of the prior at ``path`` (any of its files)."""
    return _sibling(path, TORCHSCRIPT_SUFFIX)


def prior_file(folder: str | Path, name: str) -> Path | None:
    """The file that stands for prior ``name`` in ``folder``: its weights
    file, or (a folder of an earlier version) its TorchScript file; None when
    it has neither."""
    for suffix in (WEIGHTS_SUFFIX, TORCHSCRIPT_SUFFIX):
        path = Path(folder) / f"{name}{suffix}"
        if path.is_file():
            return path
    return None


def shipped_prior(arch: str, task: str, folder: Path | None = None) -> Path:
    """The file of network ``arch`` trained without ``task`` (in ``folder``,
    default the priors shipped with the package)."""
    folder = SHIPPED if folder is None else Path(folder)
    path = prior_file(folder, prior_name(arch, task))
    if path is None:
        raise FileNotFoundError(f"no network prior {folder / prior_name(arch, task)}{WEIGHTS_SUFFIX}; make it with "
                                f"'adaptmpc train-prior --arch {arch} --exclude {task} --data DATA --out {folder}'")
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


# The fields that loading relies on, by format (NoneType: JSON null), and
# those checked when present.
_LEGACY_FIELDS: dict[str, tuple[type, ...]] = {"sha256": (str,), "arch": (str,), "dx": (int,), "du": (int,)}
_FIELDS: dict[str, tuple[type, ...]] = {
    **_LEGACY_FIELDS, "dt": (float, int), "substeps": (int,), "context": (bool,), "hidden": (list,),
    "activation": (str,), "decoupled": (bool,), "robot": (str, type(None))}
_OPTIONAL_FIELDS: dict[str, tuple[type, ...]] = {"excluded_task": (str,), "trained_on": (list,), "robot": (str,),
                                                 "torchscript": (dict,), "residual_cov": (list,)}


def _kind_names(kinds: tuple[type, ...]) -> str:
    names = {bool: "true or false", int: "an integer", float: "a number", str: "a string", list: "a list",
             dict: "an object", type(None): "null"}
    return " or ".join(names.get(k, k.__name__) for k in kinds)


def load_manifest(path: str | Path, *, formats: tuple[int, ...] = (FORMAT,)) -> dict[str, Any]:
    """The manifest of the network prior at ``path`` (any of its files), its
    format (one of ``formats``) and the fields that loading relies on
    checked. The returned dict also holds ``manifest_sha256``, the SHA-256
    of the bytes read."""
    path = Path(path)
    mp = manifest_path(path)
    try:
        raw = _read_file(mp, MAX_MANIFEST_BYTES, "manifest")
    except FileNotFoundError:
        raise FileNotFoundError(f"no network prior {_stem(path)} (no manifest {mp})") from None
    meta = _parse_json(raw, mp, "manifest")
    if not isinstance(meta, dict):
        raise ValueError(f"{mp}: a manifest is a JSON object, got {type(meta).__name__}")
    found = meta.get("format")
    if type(found) is not int or found not in formats:
        if found == LEGACY_FORMAT and type(found) is int:
            raise ValueError(f"{mp}: a network prior of an earlier version (format 2: TorchScript only, and loading "
                             "TorchScript runs the code it holds); if you trust its author, convert its folder once "
                             f"with 'adaptmpc priors upgrade {mp.parent} --trust-code'")
        raise ValueError(f"{mp}: manifest format {found!r}, this version reads {FORMAT}")
    required = _FIELDS if found == FORMAT else _LEGACY_FIELDS
    fields = {**required, **{k: v for k, v in _OPTIONAL_FIELDS.items() if k not in required and meta.get(k) is not None}}
    for name, kinds in fields.items():
        value = meta.get(name, ...)
        if value is ... and name == "robot":
            raise ValueError(f"{mp}: the manifest does not say whose data trained the network ('robot')")
        if not isinstance(value, kinds) or (isinstance(value, bool) and bool not in kinds):
            raise ValueError(f"{mp}: field {name!r} must be {_kind_names(kinds)}, got {str(value)[:80]!r}")
    if not all(isinstance(t, str) for t in meta.get("trained_on") or []):
        raise ValueError(f"{mp}: field 'trained_on' must be a list of task names")
    if "residual_cov" in meta:
        dx = meta["dx"]
        try:
            residual = np.asarray(meta["residual_cov"], dtype=np.float64)
        except (TypeError, ValueError):
            residual = np.zeros(0)
        if residual.shape != (dx, dx):
            raise ValueError(f"{mp}: field 'residual_cov' must be a {dx} x {dx} matrix of numbers")
    meta["manifest_sha256"] = hashlib.sha256(raw).hexdigest()
    return meta


@dataclass(frozen=True)
class _Shapes:
    """The tensors a network of the manifest's architecture holds, by name:
    (dtype, shape)."""

    tensors: dict[str, tuple[str, tuple[int, ...]]]

    @classmethod
    def of(cls, meta: Mapping[str, Any]) -> _Shapes:
        dx, du = int(meta["dx"]), int(meta["du"])
        h1, h2 = (int(h) for h in meta["hidden"])
        n_in = (2 if meta["context"] else 1) * (dx + du)
        n_joint = dx // 2
        n_acc = (2 if meta["decoupled"] else 1) * n_joint
        d = 2 * dx + du
        f = "float64"
        return cls({"l1.weight": (f, (h1, n_in)), "l1.bias": (f, (h1,)), "l2.weight": (f, (h2, h1)),
                    "l2.bias": (f, (h2,)), "l3.weight": (f, (n_acc, h2)), "l3.bias": (f, (n_acc,)),
                    "pos_index": ("int64", (n_joint,)), "vel_index": ("int64", (n_joint,)),
                    "in_mean": (f, (n_in,)), "in_std": (f, (n_in,)), "acc_mean": (f, (n_acc,)),
                    "acc_std": (f, (n_acc,)), "base": (f, (dx, dx + du)), "gain": (f, (dx, n_acc)),
                    "tuple_mean": (f, (d,)), "tuple_cov": (f, (d, d)), "residual_cov": (f, (dx, dx))})


def _check_description(meta: Mapping[str, Any], mp: Path) -> None:
    """Refuses an architecture the package cannot build."""
    from adaptmpc.priors.dynamics_net import ACTIVATIONS, ARCH_SPECS, ARCHS

    arch = meta["arch"]
    if arch not in ARCHS:
        raise ValueError(f"{mp}: manifest arch {arch!r} is not one of {', '.join(ARCHS)}")
    wrong = []
    if not (1 <= meta["dx"] <= 4096 and meta["dx"] % 2 == 0):
        wrong.append(f"dx {meta['dx']!r} (an even number of states, at most 4096)")
    if not 1 <= meta["du"] <= 4096:
        wrong.append(f"du {meta['du']!r} (1 to 4096)")
    hidden = meta["hidden"]
    if len(hidden) != 2 or not all(isinstance(h, int) and not isinstance(h, bool) and 1 <= h <= 4096 for h in hidden):
        wrong.append(f"hidden {hidden!r} (two widths of 1 to 4096)")
    if not (isinstance(meta["dt"], (int, float)) and math.isfinite(meta["dt"]) and meta["dt"] > 0):
        wrong.append(f"dt {meta['dt']!r} (a control step > 0 s)")
    if not 1 <= meta["substeps"] <= 10_000:
        wrong.append(f"substeps {meta['substeps']!r} (1 to 10000)")
    if meta["activation"] not in ACTIVATIONS:
        wrong.append(f"activation {meta['activation']!r} (one of {', '.join(ACTIVATIONS)})")
    if meta["context"] != ARCH_SPECS[arch].context:
        wrong.append(f"context {meta['context']!r} ({arch} {'reads' if ARCH_SPECS[arch].context else 'does not read'} "
                     "the previous step)")
    if wrong:
        raise ValueError(f"{mp}: the manifest's network cannot be built: " + "; ".join(wrong))


def _parse_weights(raw: bytes, path: Path) -> dict[str, np.ndarray]:
    """The arrays of safetensors bytes, with the description in its header
    as ``__description__`` (a JSON text, or None)."""
    from safetensors import SafetensorError
    from safetensors.numpy import load

    try:
        arrays = load(raw)
        header = _header(raw).get("__metadata__") or {}
        described = header.get(DESCRIPTION_KEY) if isinstance(header, dict) else None
    except (SafetensorError, ValueError, TypeError, KeyError, AttributeError, RecursionError) as err:
        raise ValueError(f"{path}: not a safetensors file ({str(err).splitlines()[0][:200] if str(err) else err!r})") \
            from None
    arrays["__description__"] = np.array(described if isinstance(described, str) else "")
    return arrays


def _read_weights(path: Path, meta: Mapping[str, Any]) -> dict[str, np.ndarray]:
    """The weights file's arrays, its SHA-256 checked against the manifest's
    before it is parsed (and its header's description of the network after)."""
    raw = _read_file(path, MAX_WEIGHTS_BYTES, "network weights file")  # hashed and parsed from the same bytes
    if hashlib.sha256(raw).hexdigest() != meta["sha256"]:
        raise ValueError(f"{path}: SHA-256 of its bytes does not match its manifest's; the file was "
                         "changed or corrupted since it was written")
    return _parse_weights(raw, path)


def _header(raw: bytes) -> dict[str, Any]:
    """The JSON header of safetensors bytes (8 bytes of its length, then
    the header; safetensors itself has checked both)."""
    n = int.from_bytes(raw[:8], "little")
    header = json.loads(raw[8:8 + n].decode())
    if not isinstance(header, dict):
        raise ValueError("the header is not a JSON object")
    return header


def _check_arrays(arrays: Mapping[str, np.ndarray], meta: Mapping[str, Any], path: Path) -> None:
    """Refuses arrays that are not the network the manifest describes."""
    if "__description__" in arrays:  # read from a weights file: its header must describe the manifest's network
        try:
            stated = json.loads(str(arrays["__description__"])) if str(arrays["__description__"]) else None
        except (ValueError, RecursionError):
            stated = None
        described = {k: meta.get(k) for k in DESCRIBED}
        if stated != described:
            differ = ", ".join(k for k in DESCRIBED if not isinstance(stated, dict) or stated.get(k) != described[k])
            raise ValueError(f"{path}: the manifest describes another network than its weights were saved as "
                             f"({differ})")
    want = _Shapes.of(meta).tensors
    wrong = [f"no {name}" for name in want if name not in arrays]
    wrong += [f"an unknown array {name!r}" for name in arrays if name not in want and name != "__description__"]
    for name, (dtype, shape) in want.items():
        a = arrays.get(name)
        if a is None:
            continue
        if str(a.dtype) != dtype or tuple(a.shape) != shape:
            wrong.append(f"{name} of {a.dtype} {tuple(a.shape)} (expected {dtype} {shape})")
        elif dtype == "float64" and not np.isfinite(a).all():
            wrong.append(f"{name} not finite")
        elif name in ("in_std", "acc_std") and not (a > 0).all():
            wrong.append(f"{name} not positive")
        elif name in ("tuple_cov", "residual_cov") and not _is_covariance(a):
            wrong.append(f"{name} not a covariance (symmetric, positive semi-definite)")
    if not wrong and "residual_cov" in meta \
            and not np.array_equal(arrays["residual_cov"], np.asarray(meta["residual_cov"], dtype=np.float64)):
        wrong.append("residual_cov differs from the manifest's")
    if wrong:
        raise ValueError(f"{path}: the weights do not match the manifest's network ({meta['arch']}): " + "; ".join(wrong))


def _is_covariance(a: np.ndarray) -> bool:
    """Symmetric (to rounding) with no eigenvalue below -1e-9 of the largest."""
    scale = float(np.abs(a).max(initial=0.0))
    if not np.allclose(a, a.T, rtol=0.0, atol=1e-12 * max(scale, 1e-300)):
        return False
    eigenvalues = np.linalg.eigvalsh(0.5 * (a + a.T))
    return bool(eigenvalues.min(initial=0.0) >= -1e-9 * max(float(eigenvalues.max(initial=0.0)), 1e-300))


def build_network(arrays: Mapping[str, np.ndarray], meta: Mapping[str, Any], path: Path) -> DynamicsNet:
    """The network the manifest describes, built by the package's own class
    in float64 with ``arrays`` (checked: :func:`_check_arrays`) loaded into
    it; the integration buffers must be what its control step and substeps
    give."""
    import torch

    from adaptmpc.priors.dynamics_net import DynamicsNet

    _check_description(meta, manifest_path(path))
    _check_arrays(arrays, meta, path)
    pos, vel = arrays["pos_index"].tolist(), arrays["vel_index"].tolist()
    try:
        net = DynamicsNet(int(meta["dx"]), int(meta["du"]), bool(meta["context"]), pos, vel, dt=float(meta["dt"]),
                          substeps=int(meta["substeps"]), hidden=(int(meta["hidden"][0]), int(meta["hidden"][1])),
                          activation=str(meta["activation"]), decoupled=bool(meta["decoupled"]))
    except ValueError as err:
        raise ValueError(f"{path}: the manifest's network cannot be built ({err})") from err
    net = net.double().eval()
    net.rebuild_integration()
    integration = {"base": net.base.clone(), "gain": net.gain.clone()}
    for name in PRIOR_TENSORS:
        net.register_buffer(name, torch.zeros(arrays[name].shape, dtype=torch.float64))
    net.load_state_dict({k: torch.from_numpy(np.array(v)) for k, v in arrays.items() if k != "__description__"},
                        strict=True)
    for name, expected in integration.items():
        if not torch.equal(getattr(net, name), expected):
            raise ValueError(f"{path}: {name} is not the integration of the manifest's control step "
                             f"({meta['dt']} s) and {meta['substeps']} substeps")
    for param in net.parameters():
        param.requires_grad_(False)
    return net


@lru_cache(maxsize=1)
def shipped_torchscript() -> frozenset[str]:
    """The SHA-256 digests of the TorchScript files the package ships (read
    from the shipped manifests): the only ones :func:`load_network` reads
    without ``trust_code``."""
    digests = set()
    for mp in SHIPPED.rglob("*.json"):
        meta = _parse_json(_read_file(mp, MAX_MANIFEST_BYTES, "manifest"), mp, "manifest")
        script = meta.get("torchscript") if isinstance(meta, dict) else None
        if isinstance(script, dict) and isinstance(script.get("sha256"), str):
            digests.add(script["sha256"])
    return frozenset(digests)


def _legacy_module(path: str | Path, meta: Mapping[str, Any], trust_code: bool) -> tuple[Any, dict[str, np.ndarray],
                                                                                           dict[str, Any]]:
    """(module, arrays, manifest fields) of a format-2 prior's TorchScript
    file. Its SHA-256 is checked against the manifest's, and it is refused,
    before anything reads it as TorchScript, unless the digest is one the
    package ships (:func:`shipped_torchscript`) or ``trust_code`` is True:
    reading it runs the code it holds."""
    import torch

    from adaptmpc._checks import boolean

    boolean("trust_code", trust_code)
    script = torchscript_path(path)
    raw = _read_file(script, MAX_WEIGHTS_BYTES, "TorchScript file")
    digest = hashlib.sha256(raw).hexdigest()
    if digest != meta["sha256"]:
        raise ValueError(f"{script}: SHA-256 of its bytes does not match its manifest's; the file was "
                         "changed or corrupted since it was written")
    if not trust_code and digest not in shipped_torchscript():
        raise ValueError(f"{script}: a network prior of an earlier version (TorchScript only), not one the package "
                         "ships; loading TorchScript runs the code the file holds: if you trust its author, convert "
                         f"its folder once with 'adaptmpc priors upgrade {script.parent} --trust-code'")
    try:
        with _torchscript_calls():
            module = torch.jit.load(io.BytesIO(raw), map_location="cpu")  # type: ignore[no-untyped-call]
        arrays = {k: np.array(v.detach().numpy()) for k, v in module.state_dict().items()}
        c = float(module.c)
        fields: dict[str, Any] = {"context": bool(module.context), "dt": float(module.dt),
                                  "activation": str(getattr(module, "activation", "relu")),  # before the option: ReLU
                                  "decoupled": bool(getattr(module, "decoupled", False)),
                                  "hidden": [int(module.l1.out_features), int(module.l2.out_features)]}
    except (AttributeError, RuntimeError, KeyError, TypeError, ValueError) as err:
        first = str(err).splitlines()[0][:200] if str(err) else type(err).__name__
        raise ValueError(f"{script}: not a network prior module ({first})") from None
    # c = (n + 1) / (2 n): n = 1 / (2 c - 1)
    substeps = round(1.0 / (2.0 * c - 1.0)) if 0.5 < c <= 1.0 else 0
    if substeps < 1 or (substeps + 1) / (2.0 * substeps) != c:
        raise ValueError(f"{script}: its integration constant {c} is not (n + 1) / (2 n) for a whole n")
    fields["substeps"] = substeps
    return module, arrays, fields


def _from_module(module: Any, arrays: Mapping[str, np.ndarray], meta: Mapping[str, Any],
                 script: Path) -> DynamicsNet:
    """The package's network built from a TorchScript module's arrays, held
    to compute the module's function (a module whose code computes anything
    else is refused, not relabelled)."""
    net = build_network(arrays, meta, script)
    try:
        _check_same_function(net, module, script, "the TorchScript module")
    except (RuntimeError, TypeError, AttributeError) as err:
        raise ValueError(f"{script}: not a network prior module ({str(err).splitlines()[0][:200]})") from None
    return net


def read_torchscript(path: str | Path, *, trust_code: bool = False) -> tuple[DynamicsNet, dict[str, Any]]:
    """(network, manifest) of the format-2 (TorchScript only) network prior
    at ``path``, the manifest completed with the module's architecture.
    Reading TorchScript runs the code the file holds, so it is refused,
    before the file is read, unless its SHA-256 is one the package ships or
    ``trust_code`` is True. The network is the package's own, built from the
    module's arrays and held to compute the module's function."""
    meta = load_manifest(path, formats=(LEGACY_FORMAT,))
    module, arrays, fields = _legacy_module(path, meta, trust_code)
    full = {**meta, **fields}
    return _from_module(module, arrays, full, torchscript_path(path)), full


def load_network(path: str | Path, *, trust_code: bool = False) -> tuple[DynamicsNet, dict[str, Any]]:
    """(network, manifest) of the network prior at ``path`` (any of its
    files): the network built from its weights file by the package's code,
    checked against the manifest (see the module docstring). A prior of an
    earlier version (format 2, TorchScript only) is read by
    :func:`read_torchscript`, and its manifest must say whose data trained
    it. The manifest returned holds ``manifest_sha256``, the SHA-256 of the
    manifest's bytes as read (with ``sha256``, of the weights', what
    identifies the prior: :func:`network_digest`)."""
    meta = load_manifest(path, formats=(FORMAT, LEGACY_FORMAT))
    if meta["format"] == LEGACY_FORMAT:
        if "robot" not in meta:
            raise ValueError(f"{manifest_path(path)}: the manifest does not say whose data trained the network "
                             f"('robot'); convert its folder naming the robot: 'adaptmpc priors upgrade "
                             f"{manifest_path(path).parent} --robot FILE' (or --arm)")
        return read_torchscript(path, trust_code=trust_code)
    source = weights_path(path)
    arrays = _read_weights(source, meta)
    return build_network(arrays, meta, source), meta


def network_digest(manifest: Mapping[str, Any]) -> str:
    """What identifies a loaded network prior (a records file carries it):
    ``ARCH:`` and 16 hex digits of the SHA-256 over the SHA-256 digests of
    its weights (or, format 2, TorchScript) file and of its manifest, as
    :func:`load_network` read them."""
    h = hashlib.sha256(f"network {manifest['arch']};".encode())
    for digest in (manifest["sha256"], manifest["manifest_sha256"]):
        h.update(bytes.fromhex(str(digest)))
    return f"{manifest['arch']}:{h.hexdigest()[:16]}"


def upgrade_folder(folder: str | Path, *, robot: str | None | EllipsisType = ..., trust_code: bool = False,
                   written: Callable[[Path], None] | None = None) -> list[Path]:
    """Converts every format-2 network prior in ``folder`` to this format in
    place (the weights file written beside the TorchScript file, which is
    kept; the manifest rewritten last, each in one step); returns the
    weights files written, and calls ``written`` with each as it is.
    ``robot``: the fingerprint of the robot whose data trained them (None:
    the package's arm), needed where a manifest does not say; one that says
    otherwise is refused. Every prior is read and checked before any is
    written; a JSON file that is not a manifest of format 2 is left alone."""
    folder = Path(folder)
    if not folder.is_dir():
        raise ValueError(f"folder: {folder} is not a folder of network priors")
    if not (robot is ... or robot is None or isinstance(robot, str)):
        raise TypeError(f"robot must be a robot's fingerprint or None, got {type(robot).__name__}")
    plans = []
    for mp in sorted(folder.glob("*.json")):
        try:
            meta = _parse_json(_read_file(mp, MAX_MANIFEST_BYTES, "manifest"), mp, "manifest")
        except ValueError:
            meta = None
        if not isinstance(meta, dict) or meta.get("format") != LEGACY_FORMAT or not torchscript_path(mp).is_file():
            continue
        theirs = meta.get("robot", ...)
        if theirs is ... and robot is ...:
            raise ValueError(f"{mp}: the manifest does not say whose data trained the network; name the robot "
                             "(--robot FILE, or --arm for the package's arm)")
        if theirs is not ... and robot is not ... and theirs != robot:
            raise ValueError(f"{mp}: the manifest says the network was trained on the data of robot {theirs!r}, "
                             f"not {robot!r}")
        net, full = read_torchscript(mp, trust_code=trust_code)
        new = {k: v for k, v in full.items() if k != "manifest_sha256"}
        new.update(format=FORMAT, robot=robot if theirs is ... else theirs,
                   residual_cov=net.get_buffer("residual_cov").numpy().tolist(),
                   torchscript={"file": torchscript_path(mp).name, "sha256": meta["sha256"]})
        arrays = {k: v.detach().numpy() for k, v in net.state_dict().items()}
        data = _weights_bytes(arrays, new)
        new["sha256"] = hashlib.sha256(data).hexdigest()
        plans.append((mp, data, _manifest_text(new, mp)))
    if not plans:
        raise ValueError(f"folder: {folder} holds no network prior of an earlier version (format 2)")
    done = []
    for mp, data, text in plans:
        write_atomically(weights_path(mp), data)
        write_atomically(mp, text)
        done.append(weights_path(mp))
        if written is not None:
            written(weights_path(mp))
    return done


__all__ = ["FORMAT", "LEGACY_FORMAT", "MAX_MANIFEST_BYTES", "MAX_WEIGHTS_BYTES", "SHIPPED", "SHIPPED_ROBOTS",
           "build_network", "data_hash", "file_sha256", "load_manifest", "load_network", "manifest_path",
           "network_digest", "prior_file", "prior_name", "read_torchscript", "save_network", "shipped_prior",
           "shipped_robot_priors", "shipped_torchscript", "torchscript_path", "upgrade_folder", "weights_path"]

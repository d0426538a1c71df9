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
:data:`MAX_MANIFEST_BYTES`), checks the weights file's SHA-256 against it,
builds the network with the package's own code
(:class:`~adaptmpc.priors.dynamics_net.DynamicsNet`) from the manifest's
architecture and loads the arrays into it, each checked for its name,
dtype, shape and finite values; the integration buffers must be those the
manifest's control step and substeps give. The manifest is trusted for what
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
import warnings
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterator, Mapping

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


def network_description(model: DynamicsNet) -> dict[str, Any]:
    """The manifest fields that the network is built from (its class's
    arguments other than the state layout, which the weights file holds)."""
    return {"dx": int(model.dx), "du": int(model.du), "context": bool(model.context), "dt": float(model.dt),
            "substeps": int(model.substeps),
            "hidden": [int(model.l1.out_features), int(model.l2.out_features)],
            "activation": str(model.activation), "decoupled": bool(model.decoupled)}


def save_network(model: Any, path: Path, manifest: Mapping[str, Any], tuple_mean: np.ndarray, tuple_cov: np.ndarray,
                 residual_cov: np.ndarray) -> Path:
    """Writes network ``model`` (a :class:`~adaptmpc.priors.dynamics_net.DynamicsNet`)
    in float64 with the prior's tensors: ``NAME.safetensors`` (the data the
    package loads), ``NAME.pt`` (TorchScript, for use elsewhere; checked to
    compute the same function) and, last, the manifest ``NAME.json``, each to
    a temporary name first, then renamed. ``path`` is any of the three
    names; ``manifest`` must say whose data trained the network (``robot``:
    a robot's fingerprint, or None for the package's arm). Returns the
    weights file's path."""
    import torch
    from safetensors.torch import save

    if "robot" not in manifest or not (manifest["robot"] is None or isinstance(manifest["robot"], str)):
        raise ValueError("manifest must state 'robot': the fingerprint of the robot whose data trained the network "
                         "(None: the package's arm)")
    weights = weights_path(path)
    weights.parent.mkdir(parents=True, exist_ok=True)
    model = copy.deepcopy(model).double().eval()
    model.rebuild_integration()
    for param in model.parameters():  # no autograd bookkeeping at every call
        param.requires_grad_(False)
    for name, value in zip(PRIOR_TENSORS, (tuple_mean, tuple_cov, residual_cov)):
        model.register_buffer(name, torch.as_tensor(np.asarray(value, dtype=np.float64)))
    tensors = {k: v.detach().contiguous() for k, v in model.state_dict().items()}
    header = {DESCRIPTION_KEY: json.dumps(network_description(model), sort_keys=True)}
    data = save(tensors, metadata=header)
    scripted_path = weights.with_suffix(TORCHSCRIPT_SUFFIX)
    buffer = io.BytesIO()
    with _torchscript_calls():
        torch.jit.save(torch.jit.script(model), buffer)
        buffer.seek(0)
        _check_same_function(model, torch.jit.load(buffer, map_location="cpu"),  # type: ignore[no-untyped-call]
                             scripted_path)
    script = buffer.getvalue()
    meta = {**dict(manifest), "format": FORMAT, "sha256": hashlib.sha256(data).hexdigest(),
            "torchscript": {"file": scripted_path.name, "sha256": hashlib.sha256(script).hexdigest()},
            **network_description(model), "residual_cov": np.asarray(residual_cov).tolist()}
    write_atomically(weights, data)
    write_atomically(scripted_path, script)
    write_atomically(manifest_path(weights), json.dumps(meta, indent=1))  # last: it makes the prior
    return weights


def _check_same_function(model: Any, scripted: Any, path: Path) -> None:
    """Refuses a TorchScript copy whose ``forward`` or ``linearize`` differ
    from the network's on random inputs (beyond 1e-12 relative)."""
    import torch

    gen = torch.Generator().manual_seed(0)
    dx, du = int(model.dx), int(model.du)
    with torch.no_grad():
        inputs = torch.randn(8, int(model.n_in), generator=gen, dtype=torch.float64)
        pairs = [(model(inputs), scripted(inputs))]
        args = [torch.randn(n, generator=gen, dtype=torch.float64) for n in (dx, du, dx, du)]
        pairs += list(zip(model.linearize(*args), scripted.linearize(*args)))
    for ours, theirs in pairs:
        if not torch.allclose(ours, theirs, rtol=1e-12, atol=1e-12):
            raise RuntimeError(f"{path}: the TorchScript module does not compute the network's function")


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


def weights_path(path: str | Path) -> Path:
    """The weights file of the prior at ``path`` (any of its files)."""
    stem = _stem(path)
    return stem.with_name(stem.name + WEIGHTS_SUFFIX)


def manifest_path(path: str | Path) -> Path:
    """The manifest of the prior at ``path`` (any of its files)."""
    stem = _stem(path)
    return stem.with_name(stem.name + ".json")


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


# Fields that loading relies on, by format (None: JSON null allowed), and
# ones checked when present.
_LEGACY_FIELDS: dict[str, tuple[type, ...]] = {"sha256": (str,), "arch": (str,), "dx": (int,), "du": (int,)}
_FIELDS: dict[str, tuple[type, ...]] = {
    **_LEGACY_FIELDS, "dt": (float, int), "substeps": (int,), "context": (bool,), "hidden": (list,),
    "activation": (str,), "decoupled": (bool,), "robot": (str, type(None))}
_OPTIONAL_FIELDS: dict[str, tuple[type, ...]] = {"excluded_task": (str,), "trained_on": (list,), "activation": (str,),
                                                 "robot": (str,), "torchscript": (dict,)}


def _read_json(path: Path, what: str) -> Any:
    """A JSON file of at most :data:`MAX_MANIFEST_BYTES`, parsed."""
    if not path.is_file():
        raise FileNotFoundError(f"no {what} {path}")
    size = path.stat().st_size
    if size > MAX_MANIFEST_BYTES:
        raise ValueError(f"{path}: {size} bytes; a {what} is at most {MAX_MANIFEST_BYTES} bytes")
    try:
        with open(path, "rb") as f:
            raw = f.read(MAX_MANIFEST_BYTES + 1)
        if len(raw) > MAX_MANIFEST_BYTES:
            raise ValueError(f"{path}: a {what} is at most {MAX_MANIFEST_BYTES} bytes")
        return json.loads(raw.decode())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError) as err:
        raise ValueError(f"{path}: unreadable {what} ({err})") from err


def load_manifest(path: str | Path, *, formats: tuple[int, ...] = (FORMAT,)) -> dict[str, Any]:
    """The manifest of the network prior at ``path`` (any of its files), its
    format (one of ``formats``) and the fields that loading relies on
    checked."""
    path = Path(path)
    mp = manifest_path(path)
    if not mp.is_file():
        raise FileNotFoundError(f"no network prior {_stem(path)} (no manifest {mp})")
    meta = _read_json(mp, "manifest")
    if not isinstance(meta, dict):
        raise ValueError(f"{mp}: a manifest is a JSON object, got {type(meta).__name__}")
    found = meta.get("format")
    if found not in formats:
        if found == LEGACY_FORMAT:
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
            want = " or ".join("null" if k is type(None) else k.__name__ for k in kinds)
            raise ValueError(f"{mp}: field {name!r} must be a {want}, got {value!r}")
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


def _read_weights(path: Path, meta: Mapping[str, Any]) -> dict[str, np.ndarray]:
    """The weights file's arrays, its SHA-256 checked against the manifest's
    before it is parsed, each array's name, dtype, shape and values after."""
    from safetensors import SafetensorError
    from safetensors.numpy import load

    if not path.is_file():
        raise FileNotFoundError(f"no network weights {path}")
    size = path.stat().st_size
    if size > MAX_WEIGHTS_BYTES:
        raise ValueError(f"{path}: {size} bytes; a network's weights file is at most {MAX_WEIGHTS_BYTES} bytes")
    with open(path, "rb") as f:
        raw = f.read(MAX_WEIGHTS_BYTES + 1)  # hashed and parsed from the same bytes
    digest = hashlib.sha256(raw).hexdigest()
    if digest != meta["sha256"]:
        raise ValueError(f"{path}: SHA-256 {digest[:16]}... does not match its manifest's {str(meta['sha256'])[:16]}...; "
                         "the file was changed or corrupted since it was written")
    try:
        arrays = load(raw)
        stated = json.loads(_header(raw).get("__metadata__", {}).get(DESCRIPTION_KEY, "null"))
    except (SafetensorError, ValueError, TypeError, KeyError, AttributeError) as err:
        raise ValueError(f"{path}: not a safetensors file ({str(err).splitlines()[0] if str(err) else err!r})") from err
    described = {k: meta.get(k) for k in DESCRIBED}
    if stated != described:
        differ = ", ".join(k for k in DESCRIBED if not isinstance(stated, dict) or stated.get(k) != described[k])
        raise ValueError(f"{path}: the manifest describes another network than its weights were saved as ({differ})")
    return arrays


DESCRIBED = ("activation", "context", "decoupled", "dt", "du", "dx", "hidden", "substeps")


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
    want = _Shapes.of(meta).tensors
    wrong = [f"no {name}" for name in want if name not in arrays]
    wrong += [f"an unknown array {name!r}" for name in arrays if name not in want]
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
    if not wrong and "residual_cov" in meta \
            and not np.array_equal(arrays["residual_cov"], np.asarray(meta["residual_cov"], dtype=np.float64)):
        wrong.append("residual_cov differs from the manifest's")
    if wrong:
        raise ValueError(f"{path}: the weights do not match the manifest's network ({meta['arch']}): " + "; ".join(wrong))


def build_network(arrays: Mapping[str, np.ndarray], meta: Mapping[str, Any], path: Path) -> DynamicsNet:
    """The network the manifest describes, built by the package's own class
    in float64 with ``arrays`` (checked: :func:`_check_arrays`) loaded into
    it; the integration buffers must be what its control step and substeps
    give."""
    import torch

    from adaptmpc.priors.dynamics_net import DynamicsNet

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
    net.load_state_dict({k: torch.from_numpy(np.array(v)) for k, v in arrays.items()}, strict=True)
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
        meta = _read_json(mp, "manifest")
        script = meta.get("torchscript") if isinstance(meta, dict) else None
        if isinstance(script, dict) and isinstance(script.get("sha256"), str):
            digests.add(script["sha256"])
    return frozenset(digests)


def _legacy_script(path: str | Path, meta: Mapping[str, Any], trust_code: bool) -> bytes:
    """The bytes of a format-2 prior's TorchScript file, its SHA-256 checked
    against the manifest's; refused, before anything reads them, unless the
    digest is one the package ships (:func:`shipped_torchscript`) or
    ``trust_code`` is True."""
    from adaptmpc._checks import boolean

    boolean("trust_code", trust_code)
    script = _stem(path).with_name(_stem(path).name + TORCHSCRIPT_SUFFIX)
    if not script.is_file():
        raise FileNotFoundError(f"no TorchScript file {script}")
    if script.stat().st_size > MAX_WEIGHTS_BYTES:
        raise ValueError(f"{script}: over {MAX_WEIGHTS_BYTES} bytes")
    raw = script.read_bytes()
    digest = hashlib.sha256(raw).hexdigest()
    if digest != meta["sha256"]:
        raise ValueError(f"{script}: SHA-256 {digest[:16]}... does not match its manifest's {str(meta['sha256'])[:16]}...; "
                         "the file was changed or corrupted since it was written")
    if not trust_code and digest not in shipped_torchscript():
        raise ValueError(f"{script}: a network prior of an earlier version (TorchScript only), not one the package "
                         "ships; loading TorchScript runs the code the file holds: if you trust its author, convert "
                         f"its folder once with 'adaptmpc priors upgrade {script.parent} --trust-code'")
    return raw


def _module_arrays(raw: bytes, script: Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """(arrays, manifest fields) of a TorchScript network prior's bytes
    (this runs its code: see :func:`_legacy_script`)."""
    import torch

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
        first = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise ValueError(f"{script}: not a network prior module ({first})") from err
    # c = (n + 1) / (2 n): n = 1 / (2 c - 1)
    substeps = round(1.0 / (2.0 * c - 1.0)) if 0.5 < c <= 1.0 else 0
    if substeps < 1 or (substeps + 1) / (2.0 * substeps) != c:
        raise ValueError(f"{script}: its integration constant {c} is not (n + 1) / (2 n) for a whole n")
    fields["substeps"] = substeps
    return arrays, fields


def read_torchscript(path: str | Path, *, trust_code: bool = False) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """(arrays, manifest) of the format-2 (TorchScript only) network prior
    at ``path``, the manifest completed with the module's architecture:
    what :func:`build_network` takes. Reading TorchScript runs the code the
    file holds, so it is refused, before the file is read, unless its
    SHA-256 is one the package ships or ``trust_code`` is True."""
    meta = load_manifest(path, formats=(LEGACY_FORMAT,))
    script = _stem(path).with_name(_stem(path).name + TORCHSCRIPT_SUFFIX)
    arrays, fields = _module_arrays(_legacy_script(path, meta, trust_code), script)
    return arrays, {**meta, **fields}


def load_network(path: str | Path, *, trust_code: bool = False) -> tuple[DynamicsNet, dict[str, Any]]:
    """(network, manifest) of the network prior at ``path`` (any of its
    files): the network built from its weights file by the package's code,
    checked against the manifest (see the module docstring). A prior of an
    earlier version (format 2, TorchScript only) is refused unless its file
    ships with the package or ``trust_code`` (its code runs), and its
    manifest must say whose data trained it."""
    path = Path(path)
    mp = manifest_path(path)
    meta = load_manifest(path, formats=(FORMAT, LEGACY_FORMAT))
    if meta["format"] == LEGACY_FORMAT:
        raw = _legacy_script(path, meta, trust_code)
        if "robot" not in meta:
            raise ValueError(f"{mp}: the manifest does not say whose data trained the network ('robot'); convert its "
                             f"folder naming the robot: 'adaptmpc priors upgrade {mp.parent} --robot FILE' "
                             "(or --arm)")
        source = _stem(path).with_name(_stem(path).name + TORCHSCRIPT_SUFFIX)
        arrays, fields = _module_arrays(raw, source)
        meta = {**meta, **fields}
    else:
        source = weights_path(path)
        arrays = _read_weights(source, meta)
    _check_description(meta, mp)
    return build_network(arrays, meta, source), meta


def upgrade_folder(folder: str | Path, *, robot: str | None | Any = ..., trust_code: bool = False) -> list[Path]:
    """Converts every format-2 network prior in ``folder`` to this format in
    place (the weights file written beside the TorchScript file, which is
    kept; the manifest rewritten last, atomically); returns the weights
    files written. ``robot``: the fingerprint of the robot whose data
    trained them (None: the package's arm), needed where a manifest does
    not say; one that says otherwise is refused. Every file is checked
    before any is written."""
    folder = Path(folder)
    if not folder.is_dir():
        raise ValueError(f"folder: {folder} is not a folder of network priors")
    if not (robot is ... or robot is None or isinstance(robot, str)):
        raise TypeError(f"robot must be a robot's fingerprint or None, got {type(robot).__name__}")
    plans = []
    for mp in sorted(folder.glob("*.json")):
        meta = _read_json(mp, "manifest")
        if not isinstance(meta, dict) or meta.get("format") != LEGACY_FORMAT:
            continue
        theirs = meta.get("robot", ...)
        if theirs is ... and robot is ...:
            raise ValueError(f"{mp}: the manifest does not say whose data trained the network; name the robot "
                             "(--robot FILE, or --arm for the package's arm)")
        if theirs is not ... and robot is not ... and theirs != robot:
            raise ValueError(f"{mp}: the manifest says the network was trained on the data of robot {theirs!r}, "
                             f"not {robot!r}")
        arrays, full = read_torchscript(mp, trust_code=trust_code)
        new = {**full, "format": FORMAT, "robot": robot if theirs is ... else theirs,
               "torchscript": {"file": mp.with_suffix(TORCHSCRIPT_SUFFIX).name, "sha256": meta["sha256"]}}
        _check_description(new, mp)
        build_network(arrays, new, mp)  # the same checks as loading
        plans.append((mp, new, arrays))
    if not plans:
        raise ValueError(f"folder: {folder} holds no network prior of an earlier version (format 2)")
    written = []
    from safetensors.numpy import save

    for mp, new, arrays in plans:
        weights = weights_path(mp)
        header = {DESCRIPTION_KEY: json.dumps({k: new.get(k) for k in DESCRIBED}, sort_keys=True)}
        data = save({k: np.ascontiguousarray(v) for k, v in arrays.items()}, metadata=header)
        new["sha256"] = hashlib.sha256(data).hexdigest()
        write_atomically(weights, data)
        write_atomically(mp, json.dumps(new, indent=1))
        written.append(weights)
    return written


__all__ = ["FORMAT", "LEGACY_FORMAT", "MAX_MANIFEST_BYTES", "MAX_WEIGHTS_BYTES", "SHIPPED", "SHIPPED_ROBOTS",
           "build_network", "data_hash", "file_sha256", "load_manifest", "load_network", "manifest_path", "prior_file",
           "prior_name", "read_torchscript", "save_network", "shipped_prior", "shipped_robot_priors",
           "shipped_torchscript", "upgrade_folder", "weights_path"]

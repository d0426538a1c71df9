"""The files of a network prior (adaptmpc.priors.serialization): data, never
code. The weights are read from safetensors into the package's own network;
TorchScript is written beside them for use elsewhere and never read, except
an earlier version's file that ships with the package or that the caller
trusts. A saved network loads as the same function; a flipped bit, a network
under another architecture's manifest and a manifest that does not describe
its file are refused."""

from __future__ import annotations

from extras import requires

requires("sim", "learn")

import copy
import hashlib
import json
import os
import shutil
import subprocess
import sys
import types
import warnings
from pathlib import Path
from typing import Tuple

import numpy as np
import pytest
import torch

from adaptmpc.priors import NetworkPrior
from adaptmpc.priors.dynamics_net import DynamicsNet, arm_layout
from adaptmpc.priors.serialization import (FORMAT, LEGACY_FORMAT, MAX_MANIFEST_BYTES, SHIPPED, file_sha256,
                                           load_manifest, load_network, save_network, shipped_torchscript,
                                           upgrade_folder, weights_path)

from networks import random_inputs, random_net

ROOT = Path(__file__).resolve().parents[2]


PAYLOAD = b"EVIL"


class _Evil(torch.nn.Module):
    """A scripted module whose __setstate__ writes a file when it is loaded
    (what torch.jit.load runs before anything can check the module)."""

    def __init__(self, target: str) -> None:
        super().__init__()
        self.target = target

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x

    @torch.jit.export
    def __getstate__(self) -> Tuple[str, bool]:
        return (self.target, self.training)

    @torch.jit.export
    def __setstate__(self, state: Tuple[str, bool]) -> None:
        self.target = state[0]
        written = torch.from_file(self.target, shared=True, size=4, dtype=torch.uint8)
        written.copy_(torch.tensor([69, 86, 73, 76], dtype=torch.uint8))
        self.training = state[1] and bool(written.sum() > 0)  # used, so that the script keeps the write


def _script(module: torch.nn.Module, path: Path) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.jit.save(torch.jit.script(module), str(path))


def _legacy_manifest(pt: Path, **fields: object) -> None:
    """A format-2 manifest beside ``pt`` (its SHA-256, an nn2 of the arm's sizes)."""
    meta = {"format": LEGACY_FORMAT, "sha256": file_sha256(pt), "arch": "nn2", "dx": 32, "du": 7,
            "excluded_task": "insert-cylinder", "trained_on": ["free", "insert-cross", "stack-cylinder", "stack-square"],
            **fields}
    pt.with_suffix(".json").write_text(json.dumps(meta))


@pytest.fixture
def evil(tmp_path):
    """(priors folder, the file its .pt writes when loaded)."""
    folder, target = tmp_path / "EVIL", tmp_path / "written-by-the-prior"
    folder.mkdir()
    pt = folder / "nn2-without-insert-cylinder.pt"
    _script(_Evil(str(target)), pt)
    _legacy_manifest(pt, robot=None)
    return folder, target


def test_the_hostile_module_writes_its_file_when_trusted(evil):
    # The payload works: loading with trust_code runs it (and the module is then refused).
    folder, target = evil
    with pytest.raises(ValueError, match="not a network prior module"):
        load_network(folder / "nn2-without-insert-cylinder.pt", trust_code=True)
    assert target.read_bytes() == PAYLOAD


def test_a_hostile_priors_folder_writes_nothing_and_names_trust_code(evil, tmp_path):
    folder, target = evil
    with pytest.raises(ValueError, match=r"runs the code.*--trust-code"):
        NetworkPrior(folder / "nn2-without-insert-cylinder.pt")
    with pytest.raises(ValueError, match="--trust-code"):
        upgrade_folder(folder, robot=None)
    assert not target.exists()
    assert not list(folder.glob("*.safetensors"))
    out = tmp_path / "runs" / "evil"
    result = subprocess.run([sys.executable, "-m", "adaptmpc", "eval", "--method", "ours-nn2-only", "--task",
                             "insert-cylinder", "--seeds", "0", "--priors", str(folder), "--out", str(out)],
                            capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert result.returncode != 0
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "--trust-code" in lines[0], result.stderr
    assert not target.exists()
    upgrade = subprocess.run([sys.executable, "-m", "adaptmpc", "priors", "upgrade", str(folder), "--arm"],
                             capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert upgrade.returncode == 2 and len(upgrade.stderr.strip().splitlines()) == 1
    assert "--trust-code" in upgrade.stderr and not target.exists()


def test_a_hostile_torchscript_beside_the_weights_is_never_read(tmp_path):
    folder, target = tmp_path / "priors", tmp_path / "written"
    shutil.copytree(SHIPPED, folder, ignore=shutil.ignore_patterns("robots", "*.png"))
    _script(_Evil(str(target)), folder / "nn2-without-insert-cylinder.pt")
    prior = NetworkPrior(folder / "nn2-without-insert-cylinder.pt")  # any of its files names the prior
    assert prior.arch == "nn2" and not target.exists()


def test_shipped_priors_load_without_torchscript(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("torch.jit.load called")

    monkeypatch.setattr(torch.jit, "load", refuse)
    manifests = sorted(SHIPPED.rglob("*.json"))
    assert len(manifests) == 24  # the arm's 14, the UR5e's 5, the Panda's 5
    for mp in manifests:
        net, meta = load_network(weights_path(mp))
        assert meta["format"] == FORMAT and "robot" in meta
        assert isinstance(net, DynamicsNet)
        expected_robot = mp.parent.name if mp.parent.parent.name == "robots" else None
        assert meta["robot"] == expected_robot


@pytest.mark.parametrize("stem", ["nn2-without-insert-cylinder", "nn1-all", "nn2s-without-stack-square",
                                  "robots/8b42ec852b8fbcaa/nn2-without-insert-cross",
                                  "robots/4bac7953ce62d0ec/nn2-all"])
def test_shipped_weights_are_the_torchscript_modules_bitwise(stem):
    # The agreement that keeps results/ where it is: the arrays the core
    # receives are the TorchScript modules' own, bit for bit.
    net, meta = load_network(SHIPPED / f"{stem}.safetensors")
    pt = SHIPPED / f"{stem}.pt"
    assert file_sha256(pt) == meta["torchscript"]["sha256"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        module = torch.jit.load(str(pt))
    ours, theirs = net.state_dict(), module.state_dict()
    assert set(ours) == set(theirs)
    for name in ours:
        assert ours[name].dtype == theirs[name].dtype and torch.equal(ours[name], theirs[name]), name
    g = torch.Generator().manual_seed(3)
    args = [torch.randn(n, generator=g, dtype=torch.float64) for n in (net.dx, net.du, net.dx, net.du)]
    for a, b in zip(net.linearize(*args), module.linearize(*args)):
        assert torch.equal(a, b)


def _legacy_copy(tmp_path: Path, stem: str = "nn2-without-insert-cylinder", **fields: object) -> Path:
    """A shipped prior as an earlier version wrote it: its TorchScript file
    and a format-2 manifest."""
    folder = tmp_path / "legacy"
    folder.mkdir(exist_ok=True)
    shutil.copy(SHIPPED / f"{stem}.pt", folder / f"{stem}.pt")
    meta = json.loads((SHIPPED / f"{stem}.json").read_text())
    keep = {k: meta[k] for k in ("arch", "excluded_task", "trained_on", "dx", "du", "dt", "hidden", "activation",
                                 "residual_cov")}
    (folder / f"{stem}.json").write_text(json.dumps({"format": LEGACY_FORMAT, "sha256": meta["torchscript"]["sha256"],
                                                     **keep, **fields}))
    return folder / f"{stem}.pt"


def test_a_shipped_torchscript_of_an_earlier_version_loads_without_trust(tmp_path):
    assert len(shipped_torchscript()) == 24
    pt = _legacy_copy(tmp_path, robot=None)
    net, meta = load_network(pt)
    shipped, _ = load_network(SHIPPED / "nn2-without-insert-cylinder.safetensors")
    for name, value in shipped.state_dict().items():
        assert torch.equal(net.state_dict()[name], value)
    assert meta["format"] == LEGACY_FORMAT and meta["substeps"] == 5


def test_upgrade_names_the_robot_and_converts_a_folder(tmp_path):
    pt = _legacy_copy(tmp_path)  # no 'robot' in its manifest
    with pytest.raises(ValueError, match=r"does not say whose data.*--robot FILE"):
        load_network(pt)
    with pytest.raises(ValueError, match="name the robot"):
        upgrade_folder(pt.parent)
    result = subprocess.run([sys.executable, "-m", "adaptmpc", "priors", "upgrade", str(pt.parent), "--arm"],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    meta = load_manifest(pt)
    assert meta["format"] == FORMAT and meta["robot"] is None and meta["torchscript"]["sha256"] == file_sha256(pt)
    net, _ = load_network(pt)
    shipped, _ = load_network(SHIPPED / "nn2-without-insert-cylinder.safetensors")
    assert all(torch.equal(net.state_dict()[k], v) for k, v in shipped.state_dict().items())
    with pytest.raises(ValueError, match="holds no network prior of an earlier version"):
        upgrade_folder(pt.parent, robot=None)


def test_upgrade_refuses_a_robot_other_than_the_manifests(tmp_path):
    pt = _legacy_copy(tmp_path, robot="0123456789abcdef")
    with pytest.raises(ValueError, match="0123456789abcdef"):
        upgrade_folder(pt.parent, robot=None)
    assert not weights_path(pt).exists()


def test_a_module_that_is_not_a_network_is_one_line(tmp_path):
    # Trusted, but without the network's layers: a ValueError, not a traceback of AttributeErrors.
    folder = tmp_path / "odd"
    folder.mkdir()
    pt = folder / "nn2-without-insert-cylinder.pt"
    _script(torch.nn.Identity(), pt)
    _legacy_manifest(pt, robot=None)
    with pytest.raises(ValueError, match=r"not a network prior module \(") as info:
        load_network(pt, trust_code=True)
    assert "\n" not in str(info.value)


def _saved(tmp_path: Path, robot: object = None) -> Path:
    torch.manual_seed(0)
    pos, vel = arm_layout()
    net = DynamicsNet(32, 7, True, pos, vel, substeps=5)
    return save_network(net, tmp_path / "net", {"arch": "nn2", "robot": robot, "excluded_task": None},
                        np.zeros(71), np.eye(71), 0.01 * np.eye(32))


def test_save_writes_data_torchscript_and_manifest_that_agree(tmp_path):
    path = _saved(tmp_path)
    assert path.name == "net.safetensors" and (tmp_path / "net.pt").is_file() and (tmp_path / "net.json").is_file()
    assert oct(path.stat().st_mode & 0o777) == oct(0o666 & ~_umask())  # not safetensors' own 0600
    assert not list(tmp_path.glob("*.tmp"))
    net, meta = load_network(tmp_path / "net.json")
    assert meta["sha256"] == file_sha256(path) and meta["torchscript"]["sha256"] == file_sha256(tmp_path / "net.pt")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        scripted = torch.jit.load(str(tmp_path / "net.pt"))
    g = torch.Generator().manual_seed(1)
    args = [torch.randn(n, generator=g, dtype=torch.float64) for n in (32, 7, 32, 7)]
    for a, b in zip(net.linearize(*args), scripted.linearize(*args)):
        torch.testing.assert_close(a, b, rtol=1e-12, atol=1e-12)
    with pytest.raises(ValueError, match="must state 'robot'"):
        save_network(net, tmp_path / "other", {"arch": "nn2"}, np.zeros(71), np.eye(71), np.eye(32))


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _rewrite_weights(path: Path, change) -> None:
    """The weights file with ``change(arrays)`` applied, its manifest's
    SHA-256 made to match (what a hostile or careless editor would do)."""
    from safetensors import safe_open
    from safetensors.numpy import load_file, save_file

    with safe_open(str(path), framework="np") as f:
        header = f.metadata()
    arrays = dict(load_file(str(path)))
    change(arrays)
    save_file(arrays, str(path), metadata=header)
    mp = path.with_suffix(".json")
    meta = json.loads(mp.read_text())
    meta["sha256"] = file_sha256(path)
    mp.write_text(json.dumps(meta))


@pytest.mark.parametrize("change, message", [
    (lambda a: a.update({"l1.weight": a["l1.weight"][:, :-1].copy()}), r"l1\.weight of float64 \(60, 77\)"),
    (lambda a: a.pop("acc_std"), "no acc_std"),
    (lambda a: a.update({"extra": np.zeros(3)}), "an unknown array 'extra'"),
    (lambda a: a.update({"in_std": a["in_std"].astype(np.float32)}), "in_std of float32"),
    (lambda a: a["l2.bias"].__setitem__(0, np.nan), "l2.bias not finite"),
    (lambda a: a["in_std"].__setitem__(3, 0.0), "in_std not positive"),
    (lambda a: a["gain"].__setitem__((0, 0), 1.0), "gain is not the integration"),
    (lambda a: a["residual_cov"].__setitem__((0, 0), 2.0), "residual_cov differs from the manifest's"),
    (lambda a: a.update({"pos_index": a["vel_index"].copy()}), "cannot be built"),
])
def test_weights_that_are_not_the_manifests_network_are_refused(tmp_path, change, message):
    path = _saved(tmp_path)
    _rewrite_weights(path, change)
    with pytest.raises(ValueError, match=message):
        load_network(path)


def test_changed_weights_and_oversize_or_incomplete_manifests_are_refused(tmp_path):
    path = _saved(tmp_path)
    raw = bytearray(path.read_bytes())
    raw[-1] ^= 1
    path.write_bytes(bytes(raw))
    with pytest.raises(ValueError, match="does not match its manifest"):
        load_network(path)
    path = _saved(tmp_path / "b")
    mp = path.with_suffix(".json")
    meta = json.loads(mp.read_text())
    del meta["robot"]
    mp.write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=r"does not say whose data trained the network \('robot'\)"):
        load_network(path)
    meta["robot"], meta["padding"] = None, "x" * MAX_MANIFEST_BYTES
    mp.write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=f"a manifest is at most {MAX_MANIFEST_BYTES} bytes"):
        load_network(path)
    meta = {**json.loads(json.dumps(meta)), "padding": None, "hidden": [60, 0]}
    mp.write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=r"the manifest's network cannot be built: hidden \[60, 0\]"):
        load_network(path)
    meta["hidden"], meta["arch"] = [60, 40], "nn9"
    mp.write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="manifest arch 'nn9' is not one of"):
        load_network(path)


def test_copied_shipped_robot_priors_still_say_whose_they_are(tmp_path):
    # They used to be inferred from the folder they shipped in; copied, they
    # passed for any robot.
    from adaptmpc.experiments.prior_cache import check_network_fits

    folder = tmp_path / "copy"
    shutil.copytree(SHIPPED / "robots" / "8b42ec852b8fbcaa", folder)
    prior = NetworkPrior(folder / "nn2-all.safetensors")
    other = types.SimpleNamespace(dof=6, digest="0123456789abcdef", name="ur5e")
    with pytest.raises(ValueError, match="was trained on the data of"):
        check_network_fits(prior, other)  # type: ignore[arg-type]
    check_network_fits(prior, types.SimpleNamespace(dof=6, digest="8b42ec852b8fbcaa", name="ur5e"))  # type: ignore[arg-type]


def test_a_prior_pickles_by_its_path_and_loads_again(tmp_path):
    import pickle

    prior = NetworkPrior(SHIPPED / "nn2-all.safetensors")
    copy = pickle.loads(pickle.dumps(prior))
    assert copy.path == prior.path and np.array_equal(copy.S_res, prior.S_res)
    assert hashlib.sha256(pickle.dumps(prior)).hexdigest()  # small: a path and four numbers


# ---------------------------------------------------------------- a saved network, and files that do not describe it


@pytest.mark.parametrize("activation", ["relu", "silu"])
def test_a_saved_network_loads_as_the_same_function(tmp_path, activation):
    net = random_net(True, 3, activation=activation)
    manifest = {"arch": "nn2", "robot": None}
    path = save_network(net, tmp_path / "net", manifest, np.zeros(71), np.eye(71), np.eye(32) * 1e-3)
    module, meta = load_network(path)
    assert meta["arch"] == "nn2" and np.allclose(meta["residual_cov"], np.eye(32) * 1e-3)
    assert type(module) is DynamicsNet  # built by the package from data, not unpickled
    xp, up, x, u = random_inputs(3)
    f0, J0 = net.linearize(xp, up, x, u)
    f1, J1 = module.linearize(xp, up, x, u)
    assert torch.equal(f0, f1) and torch.equal(J0, J1)
    batch = torch.randn(5, 78, dtype=torch.float64)
    assert torch.equal(net(batch), module(batch))
    torch.testing.assert_close(module.residual_cov, torch.eye(32, dtype=torch.float64) * 1e-3)


def test_a_flipped_bit_in_a_network_file_is_refused(net_copy):
    from adaptmpc.priors.serialization import load_network

    load_network(net_copy / "nn2.safetensors")  # intact: loads
    raw = bytearray((net_copy / "nn2.safetensors").read_bytes())
    raw[len(raw) // 2] ^= 0x04
    (net_copy / "nn2.safetensors").write_bytes(bytes(raw))
    with pytest.raises(ValueError, match=r"nn2\.safetensors: SHA-256 .* does not match its manifest"):
        load_network(net_copy / "nn2.safetensors")


def test_a_network_under_another_architectures_manifest_is_refused(net_copy):
    from adaptmpc.priors.serialization import file_sha256, load_network

    shutil.copy(net_copy / "nn1.safetensors", net_copy / "nn2.safetensors")  # nn1 weights, nn2 manifest...
    meta = json.loads((net_copy / "nn2.json").read_text())
    meta["sha256"] = file_sha256(net_copy / "nn2.safetensors")  # ...with a matching checksum
    (net_copy / "nn2.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=r"describes another network than its weights were saved as \(context\)"):
        load_network(net_copy / "nn2.safetensors")


@pytest.mark.parametrize("edit, message", [
    (lambda m: m.update(format=1), "manifest format 1, this version reads 3"),
    (lambda m: m.pop("sha256"), "field 'sha256' must be a str"),
    (lambda m: m.update(dx=31), r"field 'residual_cov' must be a 31 x 31 matrix"),
    (lambda m: m.update(residual_cov=np.eye(32).tolist()), "residual_cov differs from the manifest's"),
])
def test_a_manifest_that_does_not_describe_the_file_is_refused(net_copy, edit, message):
    from adaptmpc.priors.serialization import load_network

    meta = json.loads((net_copy / "nn1.json").read_text())
    edit(meta)
    (net_copy / "nn1.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=message):
        load_network(net_copy / "nn1.safetensors")


class _Shifted(DynamicsNet):
    """A network whose code computes another function than its weights say
    (a bias on every acceleration): what a TorchScript module can carry."""

    def accelerations(self, inputs: torch.Tensor) -> torch.Tensor:
        z = (inputs - self.in_mean) / self.in_std
        h = self.act(self.l2(self.act(self.l1(z))))
        a: torch.Tensor = self.l3(h) * self.acc_std + self.acc_mean + 100.0
        return a


def test_a_network_whose_code_computes_another_function_is_refused_at_saving_and_upgrade(tmp_path):
    torch.manual_seed(0)
    pos, vel = arm_layout()
    shifted = _Shifted(32, 7, True, pos, vel, substeps=5)
    with pytest.raises(ValueError, match="the network built from the weights does not compute the network's function"):
        save_network(shifted, tmp_path / "x", {"arch": "nn2", "robot": None}, np.zeros(71), np.eye(71), np.eye(32))
    assert not list(tmp_path.iterdir())
    # Scripted by someone else and given a format-2 manifest: the upgrade holds the module to the arrays.
    folder = tmp_path / "legacy"
    folder.mkdir()
    pt = folder / "nn2-without-insert-cylinder.pt"
    model = copy.deepcopy(shifted).double().eval()
    model.rebuild_integration()
    for name, value in (("tuple_mean", np.zeros(71)), ("tuple_cov", np.eye(71)), ("residual_cov", np.eye(32))):
        model.register_buffer(name, torch.as_tensor(value))
    _script(model, pt)
    _legacy_manifest(pt, robot=None, residual_cov=np.eye(32).tolist())
    with pytest.raises(ValueError, match="the TorchScript module does not compute the network's function"):
        upgrade_folder(folder, trust_code=True)
    assert not weights_path(pt).exists()


def test_a_network_is_the_architecture_it_is_asked_for(tmp_path):
    from adaptmpc.experiments.prior_cache import clear_loaded, network_prior

    for suffix in (".safetensors", ".json"):
        shutil.copy(SHIPPED / f"nn1-without-insert-cylinder{suffix}", tmp_path / f"nn2-without-insert-cylinder{suffix}")
    clear_loaded()
    with pytest.raises(ValueError, match=r"is a network nn1 \(its manifest's arch\), not nn2"):
        network_prior("nn2", "insert-cylinder", tmp_path)


@pytest.mark.parametrize("edit, message", [
    (lambda m: m.update(residual_cov={"a": 1}), "field 'residual_cov' must be a list"),
    (lambda m: m.update(residual_cov=[[1.0, "x"]]), r"'residual_cov' must be a 32 x 32 matrix"),
    (lambda m: m.update(trained_on=[1, 2]), "'trained_on' must be a list of task names"),
    (lambda m: m.update(format=3.0), "manifest format 3.0"),
    (lambda m: m.update(dx=31.0), "field 'dx' must be an integer"),
])
def test_malformed_manifest_values_are_one_error_naming_the_manifest(tmp_path, edit, message):
    path = _saved(tmp_path)
    mp = path.with_suffix(".json")
    meta = json.loads(mp.read_text())
    edit(meta)
    mp.write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=message) as info:
        load_network(path)
    assert str(mp) in str(info.value)


def test_json_a_parser_refuses_and_fifos_are_one_error_naming_the_file(tmp_path):
    path = _saved(tmp_path)
    mp = path.with_suffix(".json")
    text = mp.read_text()
    mp.write_text(text.rstrip().rstrip("}") + ', "n": ' + "9" * 5000 + "}")  # beyond Python's integer digits
    with pytest.raises(ValueError, match="unreadable manifest"):
        load_network(path)
    mp.write_text(text)
    path.unlink()
    os.mkfifo(path)  # a FIFO as the weights: refused, never waited on
    with pytest.raises(ValueError, match="not a regular file"):
        load_network(path)
    mp.unlink()
    os.mkfifo(mp)
    with pytest.raises(ValueError, match="the manifest is not a regular file"):
        load_network(path)


def test_covariances_that_are_not_are_refused_at_load(tmp_path):
    path = _saved(tmp_path)

    def negative(a):
        a["tuple_cov"] = -np.eye(71)

    _rewrite_weights(path, negative)
    with pytest.raises(ValueError, match="tuple_cov not a covariance"):
        load_network(path)


def test_a_manifest_that_could_not_be_read_back_is_never_written(tmp_path):
    torch.manual_seed(0)
    pos, vel = arm_layout()
    net = DynamicsNet(32, 7, True, pos, vel, substeps=5)
    with pytest.raises(ValueError, match="not finite"):
        save_network(net, tmp_path / "x", {"arch": "nn2", "robot": None, "val_rmse": float("inf")},
                     np.zeros(71), np.eye(71), np.eye(32))
    assert not list(tmp_path.iterdir())


def test_a_copy_of_a_prior_refuses_files_changed_since(tmp_path):
    import pickle

    for suffix in (".safetensors", ".json"):
        shutil.copy(SHIPPED / f"nn2-without-insert-cylinder{suffix}", tmp_path / f"nn2-without-insert-cylinder{suffix}")
    prior = NetworkPrior(tmp_path / "nn2-without-insert-cylinder.safetensors")
    state = pickle.dumps(prior)
    for suffix in (".safetensors", ".json"):
        shutil.copy(SHIPPED / f"nn1-without-stack-square{suffix}", tmp_path / f"nn2-without-insert-cylinder{suffix}")
    with pytest.raises(ValueError, match="changed since it was first loaded"):
        pickle.loads(state)


def test_the_digest_of_a_prior_is_of_the_files_it_read():
    from adaptmpc.experiments.prior_cache import prior_digest

    published = {line.split(",")[7] for line in (ROOT / "results" / "arm-table.csv").read_text().splitlines()[1:]
                 if line.startswith("ours-adapt-nn2,insert-cylinder,")}
    assert published == {prior_digest("nn2", "insert-cylinder")}
    assert NetworkPrior(SHIPPED / "nn2-without-insert-cylinder.safetensors").digest == prior_digest("nn2", "insert-cylinder")


def test_upgrade_prints_each_prior_as_it_is_written_and_leaves_other_json_alone(tmp_path):
    pt = _legacy_copy(tmp_path, robot=None)
    (pt.parent / "notes.json").write_text("{not json")
    result = subprocess.run([sys.executable, "-m", "adaptmpc", "priors", "upgrade", str(pt.parent)],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == f"wrote {weights_path(pt)}"
    assert (pt.parent / "notes.json").read_text() == "{not json"

"""Training a prior (adaptmpc.experiments.training.train_prior): one task
held out and its files written, the smooth network (nn2s) with its manifest
checked, each architecture's weight decay unless told otherwise, the robot
of data without a collection record named, and a folder of several
collections refused while one below it is read with its record."""

from __future__ import annotations

from extras import requires

requires("sim", "learn")

import json
import shutil

import numpy as np
import pytest
import torch

from adaptmpc.data import TransitionDataset
from adaptmpc.experiments.training import train_prior
from adaptmpc.priors import NetworkPrior
from adaptmpc.priors.dynamics_net import train_network
from adaptmpc.priors.serialization import data_hash, load_manifest

from networks import synthetic_dataset


def test_train_prior_holds_one_task_out_and_writes_its_files(tmp_path):
    rng = np.random.default_rng(2)
    parts = [synthetic_dataset(3, 20, rng, t) for t in ("a", "b", "c")]
    data = TransitionDataset.concatenate(parts)
    # train_prior uses the arm layout, so pad the toy state to the arm's 32 / 7
    pad = lambda d: TransitionDataset(np.hstack([d.x, np.zeros((len(d), 28))]), np.hstack([d.u, np.zeros((len(d), 5))]),  # noqa: E731
                                      np.hstack([d.x_next, np.zeros((len(d), 28))]), d.task, d.episode)
    data = pad(data)
    path = train_prior(data, "nn1", "b", tmp_path, max_epochs=2, progress=False, robot=None)
    meta = json.loads(path.with_suffix(".json").read_text())
    split = data.excluding("b")
    assert meta["excluded_task"] == "b" and meta["trained_on"] == ["a", "c"]
    assert meta["data_hash"] == data_hash(split.x, split.u, split.x_next, split.task)
    assert meta["data_hash"] != data_hash(data.x, data.u, data.x_next, data.task)
    assert path.with_suffix(".png").read_bytes()[:4] == b"\x89PNG"
    with pytest.raises(ValueError, match="exclude must be one of"):
        train_prior(data, "nn1", "zzz", tmp_path, progress=False, robot=None)


def test_the_smooth_network_is_network_two_with_silu_layers_and_its_manifest_is_checked(tmp_path):
    rng = np.random.default_rng(3)
    parts = [synthetic_dataset(3, 20, rng, t) for t in ("a", "b")]
    d = TransitionDataset.concatenate(parts)
    data = TransitionDataset(np.hstack([d.x, np.zeros((len(d), 28))]), np.hstack([d.u, np.zeros((len(d), 5))]),
                             np.hstack([d.x_next, np.zeros((len(d), 28))]), d.task, d.episode)
    path = train_prior(data, "nn2s", "b", tmp_path, max_epochs=1, progress=False, robot=None)
    assert path.name == "nn2s-without-b.safetensors"
    assert {p.suffix for p in tmp_path.glob("nn2s-without-b.*")} == {".safetensors", ".json", ".pt", ".png"}
    prior = NetworkPrior(path)
    assert prior.arch == "nn2s" and bool(prior.module.context) and prior.module.activation == "silu"
    assert tuple(prior.module.l1.weight.shape) == (128, 78) and tuple(prior.module.l2.weight.shape) == (128, 128)
    meta = json.loads(path.with_suffix(".json").read_text())
    assert meta["hidden"] == [128, 128] and meta["activation"] == "silu"
    meta["activation"] = "relu"  # a manifest that says another network
    path.with_suffix(".json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=r"describes another network than its weights were saved as \(activation\)"):
        NetworkPrior(path)


def test_each_architecture_trains_with_its_own_weight_decay_unless_told_otherwise(tmp_path):
    """Every architecture trains with AdamW's weight decay 1.0 by default; an
    explicit weight_decay overrides it (0: Adam without decay), and the
    manifest records the one used."""
    rng = np.random.default_rng(4)
    d = TransitionDataset.concatenate([synthetic_dataset(3, 20, rng, t) for t in ("a", "b")])
    data = TransitionDataset(np.hstack([d.x, np.zeros((len(d), 28))]), np.hstack([d.u, np.zeros((len(d), 5))]),
                             np.hstack([d.x_next, np.zeros((len(d), 28))]), d.task, d.episode)

    def trained(arch: str, folder: str, **options):
        path = train_prior(data, arch, "b", tmp_path / folder, max_epochs=2, progress=False, robot=None, **options)
        meta = json.loads(path.with_suffix(".json").read_text())
        return NetworkPrior(path).module.l1.weight.detach().clone(), meta["weight_decay"]

    default, wd_default = trained("nn2s", "default")
    none, wd_none = trained("nn2s", "none", weight_decay=0.0)
    strong, wd_strong = trained("nn2s", "strong", weight_decay=1.0)
    assert (wd_default, wd_none, wd_strong) == (1.0, 0.0, 1.0)
    assert torch.equal(default, strong) and not torch.equal(default, none)
    assert trained("nn2", "paper")[1] == trained("nn1", "paper-1")[1] == 1.0
    assert trained("nn1", "paper-0", weight_decay=0.0)[1] == 0.0
    for bad in (-1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="weight_decay must be finite and >= 0"):
            train_network(data, "nn2s", weight_decay=bad, max_epochs=1, progress=False)
    with pytest.raises(ValueError, match="weight_decay must be finite and >= 0"):
        train_network(data, "nn2s", weight_decay=True, max_epochs=1, progress=False)  # type: ignore[arg-type]


def test_train_prior_names_the_robot_of_data_without_a_collection_record(data, tmp_path, capsys):
    from adaptmpc.experiments.cli import main
    from adaptmpc.experiments.collect import POLICY_RECORD

    (data / POLICY_RECORD).unlink()
    base = ["train-prior", "--arch", "nn1", "--exclude", "stack-square", "--data", str(data), "--out",
            str(tmp_path / "nets"), "--epochs", "1", "--quiet"]
    with pytest.raises(SystemExit) as exit_info:
        main(base)
    assert exit_info.value.code == 2 and "--arm for the package's arm" in capsys.readouterr().err
    assert not (tmp_path / "nets").exists()
    assert main([*base, "--arm"]) == 0
    assert load_manifest(tmp_path / "nets" / "nn1-without-stack-square.json")["robot"] is None


def test_a_folder_of_several_collections_is_refused_and_one_below_is_read(tmp_path):
    """Training on a folder above the data: one collection below it is read
    with its record (a servo robot's networks stay decoupled); several would
    be mixed (twice, for a copy), so they are refused."""
    import json

    from adaptmpc.data import TransitionDataset
    from adaptmpc.experiments.training import data_physics, data_robot

    record = {"policy": 1, "robot": "8b42ec852b8fbcaa", "robot_name": "ur5e", "dt": 0.05, "substeps": 25,
              "actuation": "position"}
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "collection.json").write_text(json.dumps(record))
    assert data_physics(tmp_path) == {"dt": 0.05, "substeps": 25, "decoupled": True}
    assert data_robot(tmp_path) == "8b42ec852b8fbcaa"
    shutil.copytree(tmp_path / "a", tmp_path / "b")
    with pytest.raises(ValueError, match="holds several collections"):
        TransitionDataset.load(tmp_path)
    (tmp_path / "mine").mkdir()  # data of one's own, no record: whose they are is not said, nor recorded
    assert data_robot(tmp_path / "mine") is ...

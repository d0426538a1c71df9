"""The hold-one-out priors and their cache (adaptmpc.experiments.prior_cache):
a planted pickle is never unpickled, a shard rewritten in place refits, a
corrupt entry or one that is not a usable prior is named and refitted, a
new fitting version refits, a split without other tasks is refused and
nothing is cached; a network trained with the task is refused; a new task
gets the prior trained on every task, a listed one its hold-one-out prior,
and a variant of a paper task that task's."""

from __future__ import annotations

from extras import requires

requires("sim", "learn")

import json
import logging
import os
import pickle
import shutil

import numpy as np
import pytest

from adaptmpc.envs import TASKS, TASKS_SPECS, make
from adaptmpc.priors.serialization import SHIPPED


class _Payload:
    """Unpickling this creates ``marker``: proof that code ran."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return open, (self.marker, "w")


def test_a_planted_pickle_in_the_cache_is_never_unpickled(data, tmp_path, caplog):
    import hashlib

    from adaptmpc.experiments import prior_cache

    marker = tmp_path / "code-ran"
    cache = prior_cache.cache_file("linear", "stack-square", data)
    cache.parent.mkdir()
    # The old cache's file name, and an .npz with an object array whose manifest
    # matches it exactly (anyone can compute both): neither may run code.
    cache.with_suffix(".pkl").write_bytes(pickle.dumps(_Payload(marker)))
    with cache.open("wb") as fh:
        np.savez(fh, mu=np.array([_Payload(marker)], dtype=object))
    manifest = {"format": prior_cache.CACHE_FORMAT, "kind": "linear", "task": "stack-square",
                "fit_version": prior_cache.FIT_VERSION, "data_sha256": prior_cache.data_sha256(data),
                "arrays_sha256": hashlib.sha256(cache.read_bytes()).hexdigest()}
    cache.with_suffix(".json").write_text(json.dumps(manifest))
    with caplog.at_level(logging.WARNING):
        prior = prior_cache.hold_one_out_prior("linear", "stack-square", data)
    assert not marker.exists()
    assert prior.dim == 71 and "fitting it again" in caplog.text and str(cache) in caplog.text


def test_a_shard_rewritten_in_place_with_the_same_size_refits(data):
    from adaptmpc.data import TransitionDataset
    from adaptmpc.experiments.prior_cache import cache_file, clear_loaded, hold_one_out_prior

    def write(shard, ds, shift=0.0):  # uncompressed: the same arrays, the same size
        np.savez(shard, x=ds.x + shift, u=ds.u, x_next=ds.x_next, task=ds.task, episode=ds.episode)

    shard = min(data.rglob("*.npz"))
    write(shard, TransitionDataset.load(shard))
    before = hold_one_out_prior("linear", "stack-square", data).moments()[0]
    key = cache_file("linear", "stack-square", data)
    stat = shard.stat()
    write(shard, TransitionDataset.load(shard), shift=0.25)
    os.utime(shard, ns=(stat.st_atime_ns, stat.st_mtime_ns))  # same size, same time: only the content differs
    assert shard.stat().st_size == stat.st_size and shard.stat().st_mtime_ns == stat.st_mtime_ns
    clear_loaded()  # as a new process would start
    after = hold_one_out_prior("linear", "stack-square", data).moments()[0]
    assert cache_file("linear", "stack-square", data) != key
    assert not np.allclose(before, after)


@pytest.mark.parametrize("damage", ["truncate", "garbage", "manifest"])
def test_a_corrupt_cache_entry_is_named_and_refitted(data, caplog, damage):
    from adaptmpc.experiments.prior_cache import cache_file, clear_loaded, hold_one_out_prior

    good = hold_one_out_prior("linear", "stack-square", data).moments()[0]
    cache = cache_file("linear", "stack-square", data)
    if damage == "truncate":
        cache.write_bytes(cache.read_bytes()[:100])
    elif damage == "garbage":
        cache.write_bytes(b"\x00" * cache.stat().st_size)
    else:
        cache.with_suffix(".json").write_text("{not json")
    clear_loaded()
    with caplog.at_level(logging.WARNING):
        again = hold_one_out_prior("linear", "stack-square", data).moments()[0]
    np.testing.assert_allclose(again, good)
    assert "fitting it again" in caplog.text and cache.stem in caplog.text


@pytest.mark.parametrize("plant", ["nan-mean", "indefinite-cov", "wrong-dim", "bad-n0"])
def test_a_cache_entry_that_is_not_a_usable_prior_is_refitted(data, caplog, plant):
    """Its manifest matches (anyone can compute one): the contents are checked too."""
    import hashlib
    import io

    from adaptmpc.experiments import prior_cache

    good = prior_cache.hold_one_out_prior("linear", "stack-square", data).moments()[0]
    cache = prior_cache.cache_file("linear", "stack-square", data)
    arrays = {"mean": np.zeros(71), "cov": np.eye(71), "n0": np.array(1.0), "m": np.array(1.0)}
    arrays.update({"nan-mean": {"mean": np.full(71, np.nan)}, "indefinite-cov": {"cov": -np.eye(71)},
                   "wrong-dim": {"mean": np.zeros(3), "cov": np.eye(3)}, "bad-n0": {"n0": np.ones(2)}}[plant])
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    cache.write_bytes(buffer.getvalue())
    manifest = json.loads(cache.with_suffix(".json").read_text())
    manifest["arrays_sha256"] = hashlib.sha256(buffer.getvalue()).hexdigest()
    cache.with_suffix(".json").write_text(json.dumps(manifest))
    prior_cache.clear_loaded()
    with caplog.at_level(logging.WARNING):
        again = prior_cache.hold_one_out_prior("linear", "stack-square", data).moments()[0]
    np.testing.assert_allclose(again, good)
    assert "fitting it again" in caplog.text


def test_a_new_prior_fitting_version_refits_instead_of_loading(tiny_data, monkeypatch):
    from adaptmpc.experiments import prior_cache
    from adaptmpc.experiments.prior_cache import clear_loaded, hold_one_out_prior

    hold_one_out_prior("linear", "stack-square", tiny_data)
    before = set((tiny_data / ".priors").glob("linear-stack-square-*.npz"))
    clear_loaded()
    monkeypatch.setattr(prior_cache, "FIT_VERSION", prior_cache.FIT_VERSION + 1)
    hold_one_out_prior("linear", "stack-square", tiny_data)
    after = set((tiny_data / ".priors").glob("linear-stack-square-*.npz"))
    assert len(before) == 1 and len(after) == 2  # a second file under the new key
    clear_loaded()


def test_a_split_without_other_tasks_is_refused_and_nothing_is_cached(data):
    from adaptmpc.experiments.prior_cache import hold_one_out_prior

    for folder in data.iterdir():
        if folder.is_dir() and folder.name != "stack-square":
            shutil.rmtree(folder)
    with pytest.raises(ValueError, match="holds transitions of stack-square only"):
        hold_one_out_prior("linear", "stack-square", data)
    assert not list(data.glob(".priors/*.npz"))


# ---------------------------------------------------------------- which prior a task gets


def test_a_prior_trained_with_the_task_is_refused(tmp_path):
    import shutil

    from adaptmpc.envs import make
    from adaptmpc.experiments.methods import make_controller

    # a copy of the insert-cylinder network filed under another task's name
    for ext in (".safetensors", ".json"):
        shutil.copy(SHIPPED / f"nn2-without-insert-cylinder{ext}", tmp_path / f"nn2-without-stack-square{ext}")
    with pytest.raises(ValueError, match="was not trained without stack-square"):
        make_controller("adapt-nn2", make("stack-square"), priors=tmp_path)


def test_a_new_task_gets_the_all_task_prior_and_a_listed_one_its_hold_one_out_prior():
    from adaptmpc.experiments.prior_cache import network_prior, prior_note

    assert network_prior("nn2", "gear-shaft").excluded_task is None
    assert prior_note("nn2", ["insert-cross", "gear-shaft", "ring-peg"]) == (
        "gear-shaft, ring-peg: no nn2 prior was trained without them, so the one trained on every task is used: "
        "nn2-all.safetensors (trained on free, insert-cross, insert-cylinder, stack-cylinder, stack-square; never on them)")
    for task in TASKS:
        assert network_prior("nn2", task).excluded_task == task
        assert prior_note("nn2", task) is None
    assert prior_note("linear", "gear-shaft") is None


def test_an_unlisted_task_named_like_a_task_the_prior_saw_is_refused(tmp_path):
    from adaptmpc.experiments.prior_cache import clear_loaded, network_prior
    from adaptmpc.priors.serialization import SHIPPED

    for suffix in (".safetensors", ".json"):
        shutil.copy(SHIPPED / f"nn2-all{suffix}", tmp_path / f"nn2-all{suffix}")
    meta = json.loads((tmp_path / "nn2-all.json").read_text())
    meta["trained_on"].append("my-task")
    (tmp_path / "nn2-all.json").write_text(json.dumps(meta))
    clear_loaded()
    with pytest.raises(ValueError, match="was not trained without my-task"):
        network_prior("nn2", "my-task", tmp_path)
    assert network_prior("nn2", "other-task", tmp_path).excluded_task is None
    with pytest.raises(FileNotFoundError, match="--exclude insert-cross"):
        network_prior("nn2", "insert-cross", tmp_path)  # a listed task never falls back to the all-task prior
    clear_loaded()


def test_a_variant_of_a_paper_task_gets_that_task_s_hold_one_out_priors():
    """A renamed copy, or the same parts with another clearance, threshold
    or payload: a prior trained on the paper's task has seen those parts."""
    from adaptmpc.experiments.methods import make_controller
    from adaptmpc.experiments.prior_cache import prior_task

    copy = TASKS_SPECS["insert-cylinder"].replace(name="cyl-copy")
    for variant in (copy, copy.replace(clearance=0.002), copy.replace(success_threshold=0.0101),
                    copy.replace(object_mass=1.0, target_xy=(0.45, -0.2))):
        assert prior_task(variant) == "insert-cylinder"
    assert prior_task(TASKS_SPECS["stack-square"].replace(name="sq", fixture_shape="rounded_peg")) == "sq"
    assert prior_task(TASKS_SPECS["gear-shaft"].replace(name="my-gear", clearance=0.002)) == "my-gear"
    assert prior_task("insert-cross") == "insert-cross" and prior_task(TASKS_SPECS["ring-peg"]) == "ring-peg"
    controller = make_controller("nn2-only", make(copy.replace(clearance=0.002)))
    assert controller.mpc.prior.excluded_task == "insert-cylinder"

"""The shipped network priors (adaptmpc/priors/shipped): each hold-one-out
prior was trained without its task on the standard data, and the all-task
priors list every task."""

from __future__ import annotations

from extras import requires

requires("learn")

import json

import pytest

from adaptmpc.envs import TASKS
from adaptmpc.priors.dynamics_net import ARCH_SPECS
from adaptmpc.priors.serialization import SHIPPED


@pytest.mark.parametrize("arch", ["nn1", "nn2", "nn2s"])
@pytest.mark.parametrize("task", TASKS)
def test_each_shipped_prior_was_trained_without_its_task(arch, task):
    path = SHIPPED / f"{arch}-without-{task}.safetensors"
    assert path.stat().st_size <= 1024 * 1024  # the bound
    meta = json.loads(path.with_suffix(".json").read_text())
    assert meta["arch"] == arch and meta["excluded_task"] == task
    assert task not in meta["trained_on"] and set(meta["trained_on"]) == ({"free", *TASKS} - {task})
    # the standard data of collection policy 2 without one task's 120 000 transitions
    assert meta["n_train"] + meta["n_val"] == 840_000
    assert meta["training"] == {"max_epochs": 30, "patience": 100, "schedule": "cosine", "time_limit": None}
    assert meta["weight_decay"] == ARCH_SPECS[arch].weight_decay == 1.0


def test_the_all_task_priors_list_every_task():
    from adaptmpc.priors.serialization import SHIPPED, load_manifest

    for arch in ("nn1", "nn2"):
        path = SHIPPED / f"{arch}-all.safetensors"
        meta = load_manifest(path)
        assert meta["excluded_task"] is None
        assert sorted(meta["trained_on"]) == sorted(["free", *TASKS])
        assert path.stat().st_size <= 1_000_000

"""Fixtures shared by the tests of several folders, and Hypothesis's
profiles (where Hypothesis is installed: the 'test' extra)."""

from __future__ import annotations

import importlib.util
import os
import shutil

import numpy as np
import pytest

if importlib.util.find_spec("hypothesis") is not None:
    from hypothesis import HealthCheck, settings

    settings.register_profile(
        "default",
        max_examples=40,
        deadline=None,
        suppress_health_check=[HealthCheck.too_slow],
        derandomize=True,
    )
    settings.register_profile("thorough", max_examples=400, deadline=None)
    settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture(scope="session")
def tiny_data(tmp_path_factory):
    """A few seconds of prior data (one short episode per task, two of free
    motion), shared by the tests that read it; copy it to change it. (Needs
    the 'sim' extra: a module that uses it calls requires("sim").)"""
    from adaptmpc.experiments.collect import collect

    out = tmp_path_factory.mktemp("data")
    collect(out, episodes_per_task=1, free_motion=2, max_steps=40, progress=False)
    return out


@pytest.fixture
def data(tiny_data, tmp_path):
    """A private copy of the tiny prior data, without cached priors (the
    tests that change it or fit priors to it)."""
    from adaptmpc.experiments.prior_cache import clear_loaded

    clear_loaded()
    out = tmp_path / "data"
    shutil.copytree(tiny_data, out, ignore=shutil.ignore_patterns(".priors"))
    yield out
    clear_loaded()


@pytest.fixture
def net_copy(tmp_path):
    """Copies of the shipped nn1 and nn2 priors without stack-square, as
    nn1.* and nn2.* in tmp_path (the tests that damage network files)."""
    from adaptmpc.priors.serialization import SHIPPED

    for arch in ("nn1", "nn2"):
        for ext in (".safetensors", ".json"):
            shutil.copy(SHIPPED / f"{arch}-without-stack-square{ext}", tmp_path / f"{arch}{ext}")
    return tmp_path

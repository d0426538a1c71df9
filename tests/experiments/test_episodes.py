"""Episodes (adaptmpc.experiments.episodes.run_episode): the record of an
episode, contact steps, the adaptive controller's diagnostics (and its
prior cached), and exploration reproducible per episode and independent
across episodes."""

from __future__ import annotations

from extras import requires

requires("sim")

import gc
import json

import numpy as np
import pytest

from adaptmpc.envs import make
from adaptmpc.controllers import ZeroController
from adaptmpc.experiments.episodes import run_episode


def test_episode_record_of_a_zero_controller():
    env = make("stack-cylinder")
    res = run_episode(env, ZeroController(), seed=3, method="zero")
    assert len(res.distances) == len(res.costs) == len(res.actions) == 200
    assert not res.success and res.first_success_step is None
    assert res.final_distance == pytest.approx(res.distances[-1])
    assert np.allclose(res.distances, res.distances[0])  # no torque, no gravity: nothing moves
    assert res.contacts == [False] * 200  # the object hangs above the fixture
    assert len(res.step_times) == 200 and all(t > 0 for t in res.step_times)
    latency = res.step_latency()
    assert latency.steps == 200 and latency.max == pytest.approx(res.step_time_max)
    assert gc.get_freeze_count() == 0  # the loop's frozen heap is thawed again
    json.dumps(res.to_json())
    again = run_episode(env, ZeroController(), seed=3, method="zero")
    assert again.distances == res.distances


def test_contact_steps_are_recorded():
    from adaptmpc.controllers.oracle import OracleMPC

    env = make("stack-cylinder")
    res = run_episode(env, OracleMPC(env, linearize="current"), seed=3, method="oracle")
    assert len(res.contacts) == 200 and any(res.contacts) and not res.contacts[0]  # it meets the fixture


def test_adaptive_episode_records_diagnostics_and_the_prior_is_cached(tiny_data, tmp_path):
    from adaptmpc.experiments.methods import make_controller
    from adaptmpc.experiments.prior_cache import clear_loaded, hold_one_out_prior

    env = make("insert-cylinder")
    controller = make_controller("adapt-linear", env, tiny_data)
    res = run_episode(env, controller, seed=0, method="adapt-linear")
    for name in ("beta", "N", "rho", "estimator_s", "prior_s", "planner_s"):
        assert len(res.diagnostics[name]) == 200
    assert all(0.1 <= b <= 0.99 for b in res.diagnostics["beta"])
    cached = list((tiny_data / ".priors").glob("linear-insert-cylinder-*.npz"))
    assert len(cached) == 1
    mtime = cached[0].stat().st_mtime_ns
    clear_loaded()
    prior = hold_one_out_prior("linear", "insert-cylinder", tiny_data)
    assert cached[0].stat().st_mtime_ns == mtime  # loaded, not refitted
    assert prior.dim == 71


def test_adaptive_exploration_is_reproducible_per_episode_and_independent_across(tiny_data):
    from adaptmpc.controllers import DEFAULT_EXPLORE_SCALE
    from adaptmpc.experiments.episodes import controller_seed
    from adaptmpc.experiments.methods import make_controller

    env = make("stack-cylinder", max_steps=15)
    controller = make_controller("adapt-linear", env, tiny_data)
    assert controller.mpc.options.planner.explore_scale == DEFAULT_EXPLORE_SCALE > 0
    first = run_episode(env, controller, seed=4).actions
    again = run_episode(env, controller, seed=4).actions
    other = run_episode(env, controller, seed=5)
    assert first == again and other.actions != first
    # the controller's seed follows the episode's seed
    x4, _ = env.reset(seed=4)
    s4 = controller_seed(env)
    env.reset(seed=5)
    assert controller_seed(env) != s4
    env.reset(seed=4)
    assert controller_seed(env) == s4

    # from one state, the same noise seed gives the same action and another seed another one
    def first_action(seed):
        controller.reset(x4, seed=seed)
        return controller.act(x4)

    a, b, c = first_action(s4), first_action(s4 + 1), first_action(s4)
    np.testing.assert_array_equal(a, c)
    assert not np.array_equal(a, b)

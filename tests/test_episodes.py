"""Episodes and evaluation: the record of an episode, one JSON line per
finished episode, resuming after an interruption, and the eval command."""

from __future__ import annotations

import gc
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from adaptmpc.envs import make
from adaptmpc.controllers import ZeroController
from adaptmpc.experiments.episodes import run_episode
from adaptmpc.experiments.evaluate import evaluate
from adaptmpc.experiments.records import RecordLog, summarise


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


def test_evaluation_resumes_without_loss_or_repetition(tmp_path):
    records = list(evaluate(["insert-cylinder"], ["zero"], [0, 1], tmp_path, progress=False))
    assert [r["seed"] for r in records] == [0, 1]
    path = tmp_path / "episodes.jsonl"
    with path.open("a") as fh:  # a run killed in the middle of a write
        fh.write('{"task": "insert-cylinder", "meth')
    with RecordLog(path) as record_log:
        assert record_log.completed == {("insert-cylinder", "zero", 0), ("insert-cylinder", "zero", 1)}
        assert record_log.rejected == 1  # the torn line, set aside
    assert (tmp_path / "episodes.rejected.jsonl").read_text() == '{"task": "insert-cylinder", "meth\n'
    more = list(evaluate(["insert-cylinder"], ["zero"], [0, 1, 2, 3], tmp_path, progress=False))
    assert sorted(r["seed"] for r in more) == [2, 3]
    lines = path.read_text().splitlines()
    seeds = [json.loads(line)["seed"] for line in lines]
    assert sorted(seeds) == [0, 1, 2, 3]
    assert summarise(path) == {("insert-cylinder", "zero"): (0, 4)}


def test_parallel_workers_give_the_same_records(tmp_path):
    a = sorted((r["seed"], r["final_distance"]) for r in evaluate(["insert-cross"], ["zero"], [5, 6, 7], tmp_path / "a", progress=False))
    b = sorted((r["seed"], r["final_distance"]) for r in evaluate(["insert-cross"], ["zero"], [5, 6, 7], tmp_path / "b", workers=2, progress=False))
    assert a == b


def test_eval_command_prints_the_success_count_and_writes_a_video(tmp_path):
    env = dict(os.environ, MUJOCO_GL="egl")
    result = subprocess.run(
        [sys.executable, "-m", "adaptmpc", "eval", "--method", "zero", "--task", "stack-square", "--trials", "2",
         "--out", str(tmp_path), "--video", "--quiet"],
        capture_output=True, text=True, check=False, env=env,
    )
    assert result.returncode == 0, result.stderr
    assert "zero on stack-square: 0/2 successes" in result.stdout
    mp4 = tmp_path / "videos" / "stack-square-zero-seed0.mp4"  # the video extra is part of the test set-up
    assert mp4.is_file() and mp4.stat().st_size > 1_000 and mp4.read_bytes()[4:8] == b"ftyp"
    assert f"wrote {mp4}" in result.stdout
    assert len((tmp_path / "episodes.jsonl").read_text().splitlines()) == 2


def test_eval_command_rejects_unknown_tasks(tmp_path):
    result = subprocess.run([sys.executable, "-m", "adaptmpc", "eval", "--method", "zero", "--task", "nope",
                             "--out", str(tmp_path)], capture_output=True, text=True, check=False)
    assert result.returncode != 0 and "unknown task 'nope'" in result.stderr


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


def test_plot_episode_writes_a_png(tiny_data, tmp_path):
    records = list(evaluate(["stack-cylinder"], ["adapt-linear"], [1], tmp_path, progress=False, data=tiny_data))
    assert records and records[0]["diagnostics"]["N"]
    result = subprocess.run([sys.executable, "-m", "adaptmpc", "plot-episode", "--run", str(tmp_path), "--task",
                             "stack-cylinder", "--method", "adapt-linear", "--seed", "1"],
                            capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stderr
    png = tmp_path / "plots" / "stack-cylinder-adapt-linear-seed1.png"
    assert png.is_file() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

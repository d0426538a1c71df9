"""The oracle MPC (adaptmpc.controllers.oracle): its finite-difference model
predicts the simulator, under it the arm approaches the target, its
exploration is seeded, and it checks its input."""

from __future__ import annotations

from extras import requires

requires("sim")

import numpy as np
import pytest

from adaptmpc.envs import make
from adaptmpc.controllers import MPCOptions
from adaptmpc.controllers.oracle import OracleMPC


def test_linearisation_predicts_a_small_step():
    env = make("insert-cylinder")
    x, _ = env.reset(seed=0)
    ctl = OracleMPC(env)
    u = np.full(7, 0.5)
    F, f = ctl.linearize(x, u)
    dx = np.zeros(32)
    dx[:14] = 1e-4 * np.random.default_rng(0).normal(size=14)
    du = 1e-3 * np.ones(7)
    pred = F @ np.concatenate([x + dx, u + du]) + f
    # the point coordinates of the perturbed state must be consistent with its joints
    x_pert = env.set_joint_state(x[:7] + dx[:7], x[7:14] + dx[7:14])
    true = ctl.transitions(x_pert[None, :14], (u + du)[None])[0]
    assert np.abs(pred - true).max() < 1e-5


def test_batched_transitions_match_the_environment():
    env = make("insert-cross")
    x, _ = env.reset(seed=1)
    ctl = OracleMPC(env)
    U = np.random.default_rng(1).uniform(-1, 1, size=(15, 7)) * 5
    X = ctl.nominal(x, U)
    for t in range(15):
        x, *_ = env.step(U[t])
        np.testing.assert_allclose(X[t + 1], x, rtol=1e-6, atol=1e-6)


def test_oracle_brings_the_peg_towards_the_hole():
    env = make("insert-cylinder")
    x, info = env.reset(seed=2)
    start = info["distance"]
    ctl = OracleMPC(env)
    ctl.reset(x)
    for _ in range(25):
        x, _, _, _, info = env.step(ctl.act(x))
    assert np.all(np.isfinite(x))
    assert info["distance"] < 0.5 * start


def test_exploration_noise_is_seeded_and_within_limits():
    env = make("stack-square")
    x, _ = env.reset(seed=0)

    def first_actions(seed):
        ctl = OracleMPC(env, options=MPCOptions(explore_scale=1e-3), seed=seed)
        ctl.reset(x)
        return np.array([ctl.act(x) for _ in range(3)])

    a, b, c = first_actions(1), first_actions(1), first_actions(2)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
    assert np.all(np.abs(a) <= env.torque_limits)
    deterministic = OracleMPC(env)
    deterministic.reset(x)
    assert not np.allclose(a[0], deterministic.act(x))


def test_the_oracle_checks_its_input():
    from adaptmpc.controllers.oracle import OracleMPC
    from adaptmpc.envs import make

    env = make("stack-square", seed=0)
    oracle = OracleMPC(env, linearize="current")
    x = env.state()
    oracle.reset(x, seed=0)
    for bad, error, message in ((np.full_like(x, np.nan), ValueError, "x contains NaN or inf"),
                                (x[:-1], ValueError, r"x must have shape \(32,\)"),
                                (x.astype(complex), TypeError, "x must be a real array"),
                                (np.r_[x[:7], np.full(7, 1e300), x[14:]], ValueError, "cannot integrate a step")):
        with pytest.raises(error, match=message):
            oracle.act(bad)
    u = oracle.act(x)  # still in working order
    assert u.shape == (7,) and np.all(np.isfinite(u))


def _episode_start(oracle: OracleMPC, env, seed: int, steps: int) -> tuple[np.ndarray, list[bool]]:
    x, _ = env.reset(seed=seed)
    oracle.reset(x, seed=0)
    actions, free = [], []
    for _ in range(steps):
        u = oracle.act(x)
        actions.append(u)
        free.append(bool(oracle._free is not None and oracle._free.any()))
        x = env.step(u)[0]
    return np.array(actions), free


def test_skipping_collisions_where_the_plan_meets_none_changes_no_bit():
    """The plan's contact-free steps differenced without collision detection
    give the same actions, to the bit, as every simulation with it; over
    steps where some of the plan's steps are free and (by the end, the peg
    in the hole) some are not."""
    env = make("insert-cylinder")
    fast, free = _episode_start(OracleMPC(env), env, 3, 40)
    full, _ = _episode_start(OracleMPC(env, skip_free_collisions=False), env, 3, 40)
    np.testing.assert_array_equal(fast, full)
    assert any(free) and not all(free)


def test_threads_split_the_rollouts_and_change_no_bit():
    env = make("insert-cylinder")
    one, _ = _episode_start(OracleMPC(env), env, 3, 8)
    two, _ = _episode_start(OracleMPC(env, threads=2), env, 3, 8)
    np.testing.assert_array_equal(one, two)


@pytest.mark.parametrize("kwargs, error, message", [
    ({"skip_free_collisions": 1}, TypeError, "skip_free_collisions must be True or False"),
    ({"threads": 0}, ValueError, r"threads must be an integer in \[1, 256\]"),
    ({"threads": 2.0}, ValueError, "threads must be an integer"),
    ({"linearize": "nowhere"}, ValueError, "linearize must be"),
])
def test_the_oracle_checks_its_options(kwargs, error, message):
    with pytest.raises(error, match=message):
        OracleMPC(make("stack-square"), **kwargs)

"""The iLQR solver: agreement with its twin, optimality of converged plans
(finite-difference gradients, KKT at the torque limits), the LQR limit of a
quadratic cost, warm starts, determinism and input checking."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from hypothesis import given
from hypothesis import strategies as st

from adaptmpc import _reference as ref
from adaptmpc.core import ILQR, EndEffectorCost, ILQRStatus, lqr_backward

from problems import stable_dynamics
from tolerances import assert_twin, cost_sharpness, solve_tol


def problem(rng, T=8, dx=9, du=3, limit=None, drift=0.05):
    F, f = stable_dynamics(rng, T, dx, du, drift=drift)
    points = [0, 3]
    targets = rng.normal(size=(2, 3)) * 0.3
    R = np.diag(rng.uniform(0.01, 0.1, du))
    kw = dict(w=1.0, v=0.01, alpha=1e-5, terminal_weight=1.0)
    cost = EndEffectorCost(dx, du, points, targets, R, **kw)
    twin = ref.EndEffectorCost(dx, du, points, targets, R, **kw)
    bounds = {} if limit is None else dict(u_min=-limit * np.ones(du), u_max=limit * np.ones(du))
    x0 = rng.normal(size=dx) * 0.3
    return F, f, cost, twin, bounds, x0


def total_cost(cost, F, f, x0, U, gamma, bounds):
    x = x0.copy()
    J = 0.0
    for t in range(U.shape[0]):
        u = U[t] if not bounds else np.clip(U[t], bounds["u_min"], bounds["u_max"])
        J += gamma**t * cost.stage(x, u)
        x = F[t] @ np.concatenate([x, u]) + f[t]
    return J + gamma ** U.shape[0] * cost.terminal(x)


@given(
    seed=st.integers(0, 2**32 - 1),
    limit=st.sampled_from([None, 0.3, 2.0]),
    gamma=st.sampled_from([1.0, 0.95]),
    T=st.integers(1, 10),
)
def test_matches_reference(seed, limit, gamma, T):
    rng = np.random.default_rng(seed)
    F, f, cost, twin, bounds, x0 = problem(rng, T=T, limit=limit)
    U0 = rng.normal(size=(T, 3)) * 0.1
    got = ILQR(T, 9, 3, gamma=gamma, max_iter=15, **bounds).solve(x0, F, f, cost, U0)
    want = ref.ilqr(x0, F, f, twin, U0, gamma=gamma, max_iter=15, **bounds)
    assert int(got.status) == want.status
    assert got.iterations == want.iterations
    # every iteration solves against its Quu_t at the cost's derivatives along a nominal it computed
    tol = solve_tol(want.Quu, steps=T * (want.iterations + 1)) * cost_sharpness(twin, want.x)
    for name in ("costs", "u", "x", "K", "Quu"):
        assert_twin(getattr(got, name), getattr(want, name), tol, err_msg=name)
    assert_twin(got.k, want.k, tol, scale=float(np.abs(want.u).max()), err_msg="k")  # to the controls' size


@pytest.mark.parametrize("gamma", [1.0, 0.95])
def test_converged_unconstrained_plan_has_zero_gradient(rng, gamma):
    F, f, cost, _, _, x0 = problem(rng, T=10)
    res = ILQR(10, 9, 3, gamma=gamma, max_iter=100, tol=1e-12).solve(x0, F, f, cost)
    assert res.converged
    J = lambda U: total_cost(cost, F, f, x0, U.reshape(10, 3), gamma, {})  # noqa: E731
    grad = np.array([(J(res.u.ravel() + e) - J(res.u.ravel() - e)) / 2e-6 for e in 1e-6 * np.eye(30)])
    assert np.abs(grad).max() < 1e-5
    assert res.cost == pytest.approx(J(res.u.ravel()), rel=1e-12)
    # the nominal states are the rollout of the nominal controls
    x = x0.copy()
    for t in range(10):
        np.testing.assert_allclose(res.x[t], x, atol=1e-12)
        x = F[t] @ np.concatenate([x, res.u[t]]) + f[t]
    np.testing.assert_allclose(res.x[10], x, atol=1e-12)


def test_converged_plan_at_the_limits_satisfies_kkt(rng):
    F, f, cost, _, bounds, x0 = problem(rng, T=10, limit=0.15, drift=0.2)
    res = ILQR(10, 9, 3, gamma=0.95, max_iter=200, tol=1e-13, **bounds).solve(x0, F, f, cost)
    assert res.status in (ILQRStatus.CONVERGED, ILQRStatus.MAX_ITERATIONS)
    assert np.all(res.u >= -0.15) and np.all(res.u <= 0.15)
    at_limit = np.isclose(np.abs(res.u), 0.15)
    assert at_limit.any(), "the test should exercise the limits"
    J = lambda U: total_cost(cost, F, f, x0, U.reshape(10, 3), 0.95, {})  # noqa: E731
    u = res.u.ravel()
    grad = np.array([(J(u + e) - J(u - e)) / 2e-7 for e in 1e-7 * np.eye(30)]).reshape(10, 3)
    free = ~at_limit
    assert np.abs(grad[free]).max() < 1e-4
    # at a limit the gradient pushes outwards (or vanishes)
    assert np.all(grad[at_limit] * np.sign(res.u[at_limit]) <= 1e-4)
    # the solver ends on a clamped plan whose saturated rows have no feedback
    assert np.all(res.K[at_limit & (np.abs(grad) > 1e-3)] == 0.0)


def test_quadratic_cost_reduces_to_lqr(rng):
    """With w = v = 0 the cost is quadratic and iLQR must land on the LQR policy."""
    T, dx, du, gamma = 12, 9, 3, 0.9
    F, f = stable_dynamics(rng, T, dx, du, drift=0.3)
    M = rng.normal(size=(dx, dx))
    Q = M @ M.T / dx
    x_ref = rng.normal(size=dx)
    R = np.diag(rng.uniform(0.1, 1.0, du))
    cost = EndEffectorCost(dx, du, [0], np.zeros((1, 3)), R, w=0.0, v=0.0, Q=Q, x_ref=x_ref, terminal_weight=0.0)
    x0 = rng.normal(size=dx)
    res = ILQR(T, dx, du, gamma=gamma, max_iter=5, tol=1e-14).solve(x0, F, f, cost)
    C = np.repeat(scipy.linalg.block_diag(Q, R)[None], T, axis=0)
    c = np.repeat(np.concatenate([-Q @ x_ref, np.zeros(du)])[None], T, axis=0)
    lqr = lqr_backward(F, f, C, c, gamma=gamma)
    x = x0.copy()
    for t in range(T):
        u = lqr.K[t] @ x + lqr.k[t]
        np.testing.assert_allclose(res.u[t], u, rtol=1e-8, atol=1e-9)
        x = F[t] @ np.concatenate([x, u]) + f[t]
    # one Newton step solves a quadratic problem exactly
    assert res.costs.size == 2
    np.testing.assert_allclose(res.K, lqr.K, rtol=1e-8, atol=1e-10)


def test_warm_start_from_the_solution_stops_at_once(rng):
    F, f, cost, _, bounds, x0 = problem(rng, T=10, limit=0.5)
    solver = ILQR(10, 9, 3, gamma=0.95, **bounds)
    first = solver.solve(x0, F, f, cost)
    again = solver.solve(x0, F, f, cost, first.u)
    assert again.iterations <= 1
    assert again.cost <= first.cost + 1e-12


def test_deterministic_across_calls_and_objects(rng):
    F, f, cost, _, bounds, x0 = problem(rng, T=10, limit=0.3)
    a = ILQR(10, 9, 3, **bounds).solve(x0, F, f, cost)
    solver = ILQR(10, 9, 3, **bounds)
    solver.solve(x0 + 1.0, F, f, cost)  # a different problem in between
    b = solver.solve(x0, F, f, cost)
    for name in ["x", "u", "K", "k", "Quu", "costs"]:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


def test_exploding_rollout_is_reported_not_crashed(rng):
    F, f, cost, _, _, x0 = problem(rng, T=10)
    F = F * 1e40
    res = ILQR(10, 9, 3).solve(x0, F, f, cost)
    assert res.status == ILQRStatus.NON_FINITE


def test_iteration_cap_is_respected(rng):
    F, f, cost, _, bounds, x0 = problem(rng, T=10, limit=0.3, drift=0.3)
    res = ILQR(10, 9, 3, max_iter=2, tol=0.0, **bounds).solve(x0, F, f, cost)
    assert res.iterations <= 2 and res.status == ILQRStatus.MAX_ITERATIONS
    assert np.all(np.diff(res.costs) < 0)


def test_bad_inputs_are_rejected(rng):
    F, f, cost, _, _, x0 = problem(rng, T=10)
    solver = ILQR(10, 9, 3)
    with pytest.raises(ValueError, match=r"F must have shape \(T, dX, dX\+dU\) = \(10, 9, 12\)"):
        solver.solve(x0, F[:, :, :11], f, cost)
    with pytest.raises(ValueError, match=r"u_init must have shape \(T, dU\) = \(10, 3\)"):
        solver.solve(x0, F, f, cost, np.zeros((9, 3)))
    with pytest.raises(ValueError, match="x0 contains NaN or inf"):
        solver.solve(np.full(9, np.nan), F, f, cost)
    other = EndEffectorCost(8, 3, [0], np.zeros((1, 3)), np.eye(3))
    with pytest.raises(ValueError, match=r"cost has \(dx, du\) = \(8, 3\)"):
        solver.solve(x0, F, f, other)
    with pytest.raises(TypeError, match="cost must be an EndEffectorCost"):
        solver.solve(x0, F, f, object())  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="u_min and u_max must be given together"):
        ILQR(10, 9, 3, u_min=-np.ones(3))
    with pytest.raises(ValueError, match="u_min must be < u_max"):
        ILQR(10, 9, 3, u_min=np.ones(3), u_max=np.ones(3))
    with pytest.raises(ValueError, match=r"gamma must be in \(0, 1\]"):
        ILQR(10, 9, 3, gamma=1.5)
    with pytest.raises(ValueError, match="max_iter must be >= 1"):
        ILQR(10, 9, 3, max_iter=0)

"""The iLQR solver (adaptmpc.core.ilqr): optimality of converged plans
(finite-difference gradients, KKT at the torque limits), warm starts,
determinism, input checking, defined outputs of a solve that overflows,
targets given per solve, threads (one solver per thread; a shared one
refused; a concurrent set_targets never mixed into a solve), the one-step
solve against the full solve's plan, and the exploration draw against its
Cholesky solve. NumPy only; the twin on random problems and the LQR limit
(SciPy) are in test_ilqr_properties.py."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from adaptmpc.core import ILQR, EndEffectorCost, ILQRStatus, exploration_draw

from problems import ilqr_problem as problem
from problems import point_cost as _cost
from problems import stable_dynamics
from threads import run_in_threads
from tolerances import assert_twin, solve_tol

DX, DU = 6, 3


def total_cost(cost, F, f, x0, U, gamma, bounds):
    x = x0.copy()
    J = 0.0
    for t in range(U.shape[0]):
        u = U[t] if not bounds else np.clip(U[t], bounds["u_min"], bounds["u_max"])
        J += gamma**t * cost.stage(x, u)
        x = F[t] @ np.concatenate([x, u]) + f[t]
    return J + gamma ** U.shape[0] * cost.terminal(x)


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


def test_an_overflowing_solve_returns_defined_outputs():
    cost = _cost()
    F = 1e150 * np.hstack([np.eye(DX), np.ones((DX, DU))])
    results = []
    for _ in range(2):  # fresh solvers: nothing left over from an earlier solve
        solver = ILQR(10, DX, DU, u_min=-np.ones(DU), u_max=np.ones(DU))
        results.append(solver.solve(np.ones(DX), F, np.zeros(DX), cost, 0.5 * np.ones((10, DU))))
    for r in results:
        assert r.status is ILQRStatus.NON_FINITE
        np.testing.assert_array_equal(r.Quu, np.broadcast_to(cost.R, r.Quu.shape))  # R + reg_init (0)
        np.testing.assert_array_equal(r.K, 0.0)
        np.testing.assert_array_equal(r.k, 0.0)
        np.testing.assert_array_equal(r.u, 0.5)  # the warm start
    np.testing.assert_array_equal(results[0].Quu, results[1].Quu)


def test_targets_given_to_a_solve_leave_the_cost_alone():
    dx, du, T = 9, 3, 20
    a, b = np.zeros((3, 3)), np.full((3, 3), 0.5)
    cost = EndEffectorCost(dx, du, [0, 3, 6], a, 1e-2 * np.eye(du))
    F = np.hstack([np.eye(dx), 0.1 * np.random.default_rng(0).standard_normal((dx, du))])
    solver, x0 = ILQR(T, dx, du), 0.1 * np.ones(dx)
    at_b = solver.solve(x0, F, np.zeros(dx), cost, targets=b).u
    np.testing.assert_array_equal(cost.targets, a)
    cost.set_targets(b)
    np.testing.assert_array_equal(solver.solve(x0, F, np.zeros(dx), cost).u, at_b)
    with pytest.raises(ValueError, match=r"targets must have shape \(P, 3\)"):
        solver.solve(x0, F, np.zeros(dx), cost, targets=np.zeros((2, 3)))


def test_the_solvers_step_is_its_full_solves_plan() -> None:
    rng = np.random.default_rng(7)
    T, dx, du = 8, 9, 3
    F, f = stable_dynamics(rng, T, dx, du)
    cost = EndEffectorCost(dx, du, [0, 3], rng.normal(size=(2, 3)) * 0.3, np.diag(rng.uniform(0.01, 0.1, du)))
    solver = ILQR(T, dx, du, gamma=0.95, max_iter=6, u_min=-np.ones(du), u_max=np.ones(du))
    x0, U0 = rng.normal(size=dx) * 0.3, rng.normal(size=(T, du)) * 0.1
    full = solver.solve(x0, F, f, cost, U0)
    step = solver.solve_step(x0, F, f, cost, U0)
    np.testing.assert_array_equal(step.u, full.u)
    np.testing.assert_array_equal(step.Quu0, full.Quu[0])
    assert step.status == full.status
    with pytest.raises(TypeError, match="EndEffectorCost"):
        solver.solve_step(x0, F, f, object(), U0)  # type: ignore[arg-type]


# ---------------------------------------------------------------- threads


def test_a_concurrent_set_targets_never_mixes_into_a_solve():
    dx, du, T = 9, 3, 20
    a, b = np.zeros((3, 3)), np.full((3, 3), 0.5)
    cost = EndEffectorCost(dx, du, [0, 3, 6], a, 1e-2 * np.eye(du))
    F = np.hstack([np.eye(dx), 0.1 * np.random.default_rng(0).standard_normal((dx, du))])
    F, f = np.repeat(F[None], T, 0), np.zeros((T, dx))
    solver, x0 = ILQR(T, dx, du), 0.1 * np.ones(dx)
    plan_a = solver.solve(x0, F, f, cost).u
    cost.set_targets(b)
    plan_b = solver.solve(x0, F, f, cost).u
    stop = threading.Event()

    def flip():
        i = 0
        while not stop.is_set():
            cost.set_targets(a if i % 2 else b)
            i += 1

    thread = threading.Thread(target=flip)
    thread.start()
    try:
        plans = [solver.solve(x0, F, f, cost).u for _ in range(200)]
    finally:
        stop.set()
        thread.join()
    assert all(np.array_equal(p, plan_a) or np.array_equal(p, plan_b) for p in plans)


def _long_problem(T: int = 10000):
    dx, du = 32, 7
    rng = np.random.default_rng(1)
    cost = EndEffectorCost(dx, du, [14, 17, 20], 0.1 * np.ones((3, 3)), 1e-2 * np.eye(du))
    F = np.hstack([np.eye(dx), 0.01 * rng.standard_normal((dx, du))])
    return ILQR(T, dx, du, max_iter=3), 0.1 * np.ones(dx), F, np.zeros(dx), cost


def test_solvers_in_threads_give_the_sequential_plans():
    problems = [_long_problem(200) for _ in range(3)]
    want = [s.solve(x0, F, f, c).u for s, x0, F, f, c in problems]
    got: list = [None] * 3

    def work(i):
        s, x0, F, f, c = problems[i]
        for _ in range(5):
            got[i] = s.solve(x0, F, f, c).u

    run_in_threads(work, 3)
    for g, w in zip(got, want):
        np.testing.assert_array_equal(g, w)


def test_one_solver_used_by_two_threads_at_once_is_refused():
    solver, x0, F, f, cost = _long_problem()
    started, errors = threading.Event(), []

    def long_solve():
        started.set()
        solver.solve(x0, F, f, cost)

    thread = threading.Thread(target=long_solve)
    thread.start()
    started.wait()
    import time

    time.sleep(0.02)  # the long solve (about 0.15 s) is under way, without the GIL
    try:
        solver.solve(x0, F, f, cost)
    except RuntimeError as err:
        errors.append(str(err))
    thread.join()
    assert errors and "in use by another thread" in errors[0]
    assert solver.solve(x0, F, f, cost).u.shape == (10000, 7)  # free again afterwards


# ---------------------------------------------------------------- the exploration draw


def test_the_exploration_draw_is_the_cholesky_solve() -> None:
    rng = np.random.default_rng(8)
    A = rng.normal(size=(7, 7))
    Quu, z = A @ A.T + 0.1 * np.eye(7), rng.normal(size=7)
    L = np.linalg.cholesky(Quu)
    assert_twin(exploration_draw(Quu, z, 0.3), np.sqrt(0.3) * np.linalg.solve(L.T, z), solve_tol(Quu), err_msg="draw")
    # its covariance is scale Quu^{-1}
    Z = rng.normal(size=(20000, 7))
    draws = np.array([exploration_draw(Quu, zk, 0.3) for zk in Z])
    np.testing.assert_allclose(np.cov(draws.T), 0.3 * np.linalg.inv(Quu), atol=0.05 * np.abs(0.3 * np.linalg.inv(Quu)).max())
    assert exploration_draw(-Quu, z, 0.3) is None
    with pytest.raises(ValueError, match="z"):
        exploration_draw(Quu, z[:3], 0.3)
    asymmetric = Quu.copy()
    asymmetric[0, 2] += 50.0
    with pytest.raises(ValueError, match="Quu must be symmetric"):
        exploration_draw(asymmetric, z, 0.3)
    # a nearly singular Quu whose draw overflows: None, as for an indefinite one
    assert exploration_draw(np.diag([1.0, 1e-320, 1.0]), z[:3], 1e308) is None

"""The iLQR solver (adaptmpc.core.ilqr) on random problems drawn by
Hypothesis against its NumPy twin, and the LQR limit of a quadratic cost
(its stage cost built with SciPy's block_diag)."""

from __future__ import annotations

from extras import requires

requires("test")

import numpy as np
import scipy.linalg
from hypothesis import given
from hypothesis import strategies as st

from adaptmpc import _reference as ref
from adaptmpc.core import ILQR, EndEffectorCost, lqr_backward

from problems import ilqr_problem as problem
from problems import stable_dynamics
from tolerances import assert_twin, cost_sharpness, solve_tol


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

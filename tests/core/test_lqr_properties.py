"""The LQR backward pass (adaptmpc.core.lqr) on random problems drawn by
Hypothesis against its NumPy twin, and its long-horizon limit against
SciPy's discrete Riccati solution."""

from __future__ import annotations

from extras import requires

requires("test")

import numpy as np
import pytest
import scipy.linalg
from hypothesis import given
from hypothesis import strategies as st

from adaptmpc import _reference as ref
from adaptmpc.core import lqr_backward

from problems import random_lqr
from tolerances import assert_twin, lqr_tolerances


@given(
    T=st.integers(1, 8),
    dx=st.integers(1, 7),
    du=st.integers(1, 4),
    gamma=st.floats(0.3, 1.0),
    reg=st.sampled_from([0.0, 1e-3, 0.5]),
    seed=st.integers(0, 2**32 - 1),
)
def test_matches_reference(T, dx, du, gamma, reg, seed):
    rng = np.random.default_rng(seed)
    F, f, C, c = random_lqr(rng, T, dx, du)
    sol = lqr_backward(F, f, C, c, gamma=gamma, reg=reg)
    K, k, Quu, Vxx, Vx, used = ref.lqr_backward(F, f, C, c, gamma, reg)
    assert sol.reg == used == reg
    tol, sizes = lqr_tolerances(F, f, C, c, gamma, reg, (K, k, Quu, Vxx, Vx))  # from the problem's conditioning
    for name, got, want in [("K", sol.K, K), ("k", sol.k, k), ("Quu", sol.Quu, Quu), ("Vxx", sol.Vxx, Vxx),
                            ("Vx", sol.Vx, Vx)]:
        assert_twin(got, want, tol, scale=sizes[name], err_msg=name)


@pytest.mark.parametrize("gamma", [1.0, 0.9])
def test_long_horizon_reaches_the_discrete_riccati_solution(rng, gamma):
    dx, du, T = 4, 2, 400
    A = rng.normal(size=(dx, dx)) * 0.6
    B = rng.normal(size=(dx, du))
    Qx = np.diag(rng.uniform(0.5, 2.0, dx))
    R = np.diag(rng.uniform(0.5, 2.0, du))
    F = np.repeat(np.hstack([A, B])[None], T, axis=0)
    C = np.repeat(scipy.linalg.block_diag(Qx, R)[None], T, axis=0)
    sol = lqr_backward(F, np.zeros((T, dx)), C, np.zeros((T, dx + du)), gamma=gamma)
    # Discounting by gamma is the undiscounted problem with A, B scaled by sqrt(gamma).
    As, Bs = np.sqrt(gamma) * A, np.sqrt(gamma) * B
    P = scipy.linalg.solve_discrete_are(As, Bs, Qx, R)
    K = -np.linalg.solve(R + Bs.T @ P @ Bs, Bs.T @ P @ As)
    np.testing.assert_allclose(sol.Vxx[0], P, rtol=1e-8)
    np.testing.assert_allclose(sol.K[0], K, rtol=1e-8)  # u = K x: the scaling cancels
    np.testing.assert_allclose(sol.k[0], 0.0, atol=1e-12)

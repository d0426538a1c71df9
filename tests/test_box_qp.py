"""The projected-Newton box-QP used for torque limits in the iLQR backward pass."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.optimize
from hypothesis import given
from hypothesis import strategies as st

from adaptmpc import _reference as ref
from adaptmpc.core import box_qp

from problems import random_spd
from tolerances import assert_twin, solve_tol


def random_box(rng, n):
    H = random_spd(rng, n, floor=0.05)
    g = rng.normal(size=n) * 3
    lo = -rng.uniform(0.1, 1.0, n)
    hi = rng.uniform(0.1, 1.0, n)
    return H, g, lo, hi


@given(n=st.integers(1, 9), seed=st.integers(0, 2**32 - 1))
def test_matches_reference(n, seed):
    rng = np.random.default_rng(seed)
    H, g, lo, hi = random_box(rng, n)
    x0 = rng.normal(size=n)
    got = box_qp(H, g, lo, hi, x0)
    x, status, free, _ = ref.box_qp(H, g, lo, hi, x0)
    assert_twin(got.x, x, solve_tol(H), err_msg="x")  # the free block of H is solved against
    assert got.status == status
    np.testing.assert_array_equal(got.free, free)


@given(n=st.integers(1, 9), seed=st.integers(0, 2**32 - 1))
def test_solution_satisfies_kkt_and_beats_a_general_solver(n, seed):
    rng = np.random.default_rng(seed)
    H, g, lo, hi = random_box(rng, n)
    res = box_qp(H, g, lo, hi)
    x = res.x
    assert np.all(x >= lo) and np.all(x <= hi)
    grad = g + H @ x
    at_lo, at_hi = x <= lo, x >= hi
    inside = ~(at_lo | at_hi)
    assert np.all(np.abs(grad[inside]) < 1e-6)
    assert np.all(grad[at_lo] > -1e-6) and np.all(grad[at_hi] < 1e-6)
    other = scipy.optimize.minimize(
        lambda y: 0.5 * y @ H @ y + g @ y, np.zeros(n), jac=lambda y: H @ y + g,
        bounds=list(zip(lo, hi)), method="L-BFGS-B", options=dict(ftol=1e-15, gtol=1e-12),
    )
    assert 0.5 * x @ H @ x + g @ x <= other.fun + 1e-9


def test_unbounded_problem_is_the_newton_step(rng):
    H, g, _, _ = random_box(rng, 5)
    res = box_qp(H, g, np.full(5, -np.inf), np.full(5, np.inf))
    np.testing.assert_allclose(res.x, -np.linalg.solve(H, g), rtol=1e-10)
    assert res.free.all()


def test_everything_clamped(rng):
    H = np.eye(3)
    res = box_qp(H, np.array([10.0, -10.0, 10.0]), -np.ones(3), np.ones(3))
    np.testing.assert_array_equal(res.x, [-1.0, 1.0, -1.0])
    assert not res.free.any() and res.status == 1


def test_indefinite_free_block_is_reported():
    res = box_qp(np.diag([1.0, -1.0]), np.zeros(2), -np.ones(2), np.ones(2))
    assert res.status == -1


def test_bad_inputs():
    H = np.eye(2)
    with pytest.raises(ValueError, match="lower and upper must be ordered"):
        box_qp(H, np.zeros(2), np.ones(2), -np.ones(2))
    with pytest.raises(ValueError, match="H must be symmetric"):
        box_qp(np.array([[1.0, 2.0], [0.0, 1.0]]), np.zeros(2), -np.ones(2), np.ones(2))
    with pytest.raises(ValueError, match=r"H must have shape \(n, n\) = \(2, 2\)"):
        box_qp(np.eye(3), np.zeros(2), -np.ones(2), np.ones(2))

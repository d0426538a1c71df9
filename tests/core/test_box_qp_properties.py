"""The box-QP (adaptmpc.core.ilqr.box_qp) on random problems drawn by
Hypothesis: agreement with its NumPy twin, and a solution that satisfies the
KKT conditions and is no worse than SciPy's general bounded solver."""

from __future__ import annotations

from extras import requires

requires("test")

import numpy as np
import scipy.optimize
from hypothesis import given
from hypothesis import strategies as st

from adaptmpc import _reference as ref
from adaptmpc.core import box_qp

from problems import random_box
from tolerances import assert_twin, solve_tol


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

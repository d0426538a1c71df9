"""The projected-Newton box-QP (adaptmpc.core.ilqr.box_qp) used for the
torque limits in the iLQR backward pass: the unbounded and fully clamped
cases, an indefinite free block, and its arguments refused before any work
(bounds no x meets: a lower bound of +inf, an upper one of -inf; free sides
and fixed coordinates kept), as its NumPy twin refuses them. NumPy only; the
random-problem and SciPy checks are in test_box_qp_properties.py."""

from __future__ import annotations

import numpy as np
import pytest

from adaptmpc import _core
from adaptmpc import _reference as ref
from adaptmpc.core import box_qp

from problems import random_box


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


# ---------------------------------------------------------------- bounds no x meets


INF = np.inf


H, G = np.eye(2), np.array([1.0, -1.0])


@pytest.mark.parametrize("lower, upper, name", [
    ([-INF, -INF], [-INF, -INF], r"upper must be > -inf .*got upper\[0\] = -inf"),
    ([INF, INF], [INF, INF], r"lower must be < \+inf .*got lower\[0\] = inf"),
    ([0.0, INF], [1.0, INF], r"lower must be < \+inf .*got lower\[1\] = inf"),
    ([-1.0, -INF], [1.0, -INF], r"upper must be > -inf .*got upper\[1\] = -inf"),
    ([INF, 0.0], [1.0, 1.0], r"lower must be < \+inf .*got lower\[0\] = inf"),
], ids=["both -inf", "both +inf", "lower +inf", "upper -inf", "lower +inf above upper"])
def test_box_qp_refuses_bounds_no_x_meets(lower, upper, name):
    with pytest.raises(ValueError, match=name):
        box_qp(H, G, lower, upper)
    with pytest.raises(ValueError, match=name):
        _core.box_qp(H, G, np.array(lower), np.array(upper), np.zeros(2))
    with pytest.raises(ValueError, match=name.split(" .*")[0]):
        ref.box_qp(H, G, np.array(lower), np.array(upper), np.zeros(2))


def test_box_qp_keeps_free_sides_and_fixed_coordinates():
    free = box_qp(H, G, [-INF, -INF], [INF, INF])
    np.testing.assert_allclose(free.x, [-1.0, 1.0])
    fixed = box_qp(H, G, [0.5, -INF], [0.5, INF])  # a finite equal pair fixes the coordinate
    np.testing.assert_allclose(fixed.x, [0.5, 1.0])
    assert np.all(np.isfinite(fixed.x))
    with pytest.raises(ValueError, match="lower and upper must be ordered"):
        box_qp(H, G, [1.0, 0.0], [0.0, 1.0])

"""The core routines' arguments refused before any work, naming the
argument: box_qp's bounds that no x meets (a lower bound of +inf, an upper
one of -inf, equal infinite bounds among them), and a points' layout whose
coordinate count is not three per point; the NumPy twins refuse the same."""

from __future__ import annotations

import numpy as np
import pytest

from adaptmpc import _core
from adaptmpc import _reference as ref
from adaptmpc.core import box_qp, points_rows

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


def points_problem(T: int = 4, dx: int = 10, du: int = 3, nq: int = 2, np_: int = 3):
    rng = np.random.default_rng(0)
    return (rng.normal(size=(T, dx, dx + du)), rng.normal(size=(T, dx)), rng.normal(size=(T, nq)),
            rng.normal(size=(T, np_)), rng.normal(size=(T, np_, nq)))


def test_points_rows_refuses_a_coordinate_count_not_three_per_point():
    F, f, Qn, P, J = points_problem(dx=12, np_=4)
    layout = (0, 2, 2, 4, 8, 4)  # q 0:2, dq 2:4, "3P" = 4 at 4:8, their velocities at 8:12
    with pytest.raises(ValueError, match=r"layout: 3P, the points' coordinates, must be a multiple of 3.*"
                                         r"\(0, 2, 2, 4, 8, 4\)"):
        points_rows(layout, F, f, Qn, P, J)
    with pytest.raises(ValueError, match="layout: 3P, the points' coordinates, must be a multiple of 3"):
        ref.points_rows(layout, F, f, Qn, P, J)


def test_points_rows_takes_whole_points():
    F, f, Qn, P, J = points_problem(dx=16, np_=6)
    layout = (0, 2, 2, 4, 10, 6)  # two points
    for got, want in zip(points_rows(layout, F, f, Qn, P, J), ref.points_rows(layout, F, f, Qn, P, J)):
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-13)

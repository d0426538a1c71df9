"""What a control step does to its local model before planning
(adaptmpc.core.plan): the points' rows refuse a layout whose coordinate
count is not three per point, as their NumPy twin does, and take whole
points. NumPy only; the plan's helpers against their twins on the simulated
arm's layout are in test_plan_mujoco.py."""

from __future__ import annotations

import numpy as np
import pytest

from adaptmpc import _reference as ref
from adaptmpc.core import points_rows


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

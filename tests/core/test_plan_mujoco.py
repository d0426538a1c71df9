"""The plan's helpers (adaptmpc.core.plan: rollout, shift_along,
points_rows) against their NumPy twins, models that overflow refused, and
the simulated arm's layout as the core reads it."""

from __future__ import annotations

from extras import requires

requires("sim")

import numpy as np
import pytest

from adaptmpc import _reference as ref
from adaptmpc.controllers.kinematics import layout_view
from adaptmpc.core import points_rows, rollout, shift_along
from adaptmpc.envs.env import ArmKinematics, make

from problems import stable_dynamics
from tolerances import assert_twin, points_rows_bound, rollout_bound, shift_bound


def test_the_plan_helpers_equal_their_twins() -> None:
    rng = np.random.default_rng(5)
    T, dx, du = 9, 23, 7
    F, f = stable_dynamics(rng, T, dx, du)
    x0, U = rng.normal(size=dx), rng.normal(size=(T, du))
    assert_twin(rollout(x0, F, f, U), ref.rollout(x0, F, f, U), atol=rollout_bound(x0, F, f, U), err_msg="X")
    assert_twin(rollout(x0, F[0], f[0], U), ref.rollout(x0, F[0], f[0], U), atol=rollout_bound(x0, F[0], f[0], U),
                err_msg="X of one model")
    assert rollout(x0, 1e300 * F, f, U) is None and ref.rollout(x0, 1e300 * F, f, U) is None
    X = ref.rollout(x0, F, f, U)[:T]
    fk, J = rng.normal(size=(T, dx)), rng.normal(size=(T, dx, dx + du))
    for got, want, bound in zip(shift_along(F[0], f[0], fk, J, X, U), ref.shift_along(F[0], f[0], fk, J, X, U),
                                shift_bound(F[0], f[0], fk, J, X, U)):
        assert_twin(got, want, atol=bound, err_msg="shift_along")
    layout = (0, 2, 2, 4, 7, 3)  # q 0:2, dq 2:4, 3 point coordinates at 4:7 and their velocities at 7:10
    Qn, P, Jp = rng.normal(size=(T, 2)), rng.normal(size=(T, 3)), rng.normal(size=(T, 3, 2))
    F10, f10 = stable_dynamics(rng, T, 10, 3)
    got, want = points_rows(layout, F10, f10, Qn, P, Jp), ref.points_rows(layout, F10, f10, Qn, P, Jp)
    for g, w, bound in zip(got, want, points_rows_bound(layout, F10, f10, Qn, P, Jp)):
        assert_twin(g, w, atol=bound, err_msg="points_rows")
    for bad in [(0, 2, 2, 4, 9, 3), (0, 2, 2, 4, 4, 3), (0, 2, 2, 0, 7, 3), (0, 3, 2, 2, 7, 3), (-1, 2, 2, 4, 7, 3),
                (1, 2, 2**31 - 1, 4, 7, 3)]:
        with pytest.raises(ValueError, match="layout"):
            points_rows(bad, F10, f10, Qn, P, Jp)
    # models that overflow: None, not inf
    huge = J.copy()
    huge[0], huge[1] = -1e308, 1e308
    assert shift_along(F[0], f[0], fk, huge, X, U) is None
    kin = ArmKinematics(make("insert-cylinder"))
    assert layout_view(kin.layout) == (0, 7, 7, 14, 23, 9)

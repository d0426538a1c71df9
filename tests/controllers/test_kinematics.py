"""The points' rows from the arm's kinematics (adaptmpc.controllers.kinematics):
the rows are exact where the kinematics are linear, they use the Jacobian at
the nominal's next configuration, bad input is refused, and the controller
takes kinematics, refuses what is not, and falls back to the model's rows
when they fail inside the loop."""

from __future__ import annotations

import numpy as np
import pytest
from adaptmpc.controllers.kinematics import (
    KinematicsNotFinite,
    StateLayout,
    kinematic_rows,
)


LAYOUT = StateLayout(q=slice(0, 2), dq=slice(2, 4), points=slice(4, 7), point_velocities=slice(7, 10))


class LinearKinematics:
    """p = A q + b, so J = A everywhere."""

    layout = LAYOUT

    def __init__(self, A: np.ndarray, b: np.ndarray) -> None:
        self.A, self.b = A, b

    def __call__(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.A @ q + self.b, self.A.copy()


def test_with_linear_kinematics_the_rows_predict_the_points_of_the_predicted_joints() -> None:
    rng = np.random.default_rng(1)
    T, dx, du = 4, 10, 2
    kin = LinearKinematics(rng.normal(size=(3, 2)), rng.normal(size=3))
    F, f = rng.normal(size=(T, dx, dx + du)), rng.normal(size=(T, dx))
    X_next = rng.normal(size=(T, dx))
    inputs = (F.copy(), f.copy(), X_next.copy())
    F2, f2 = kinematic_rows(F, f, X_next, kin)
    for a, b in zip(inputs, (F, f, X_next)):
        np.testing.assert_array_equal(a, b)  # the inputs are not changed
    for k in range(T):
        z = rng.normal(size=dx + du)
        y, y2 = F[k] @ z + f[k], F2[k] @ z + f2[k]
        np.testing.assert_allclose(y2[:4], y[:4])  # the joints' rows are the model's
        np.testing.assert_allclose(y2[4:7], kin.A @ y[0:2] + kin.b)
        np.testing.assert_allclose(y2[7:10], kin.A @ y[2:4])
    assert not np.allclose(F2, F)  # and the points' rows changed


def test_the_rows_use_the_jacobian_at_the_nominals_next_configuration() -> None:
    calls: list[np.ndarray] = []

    class Recording(LinearKinematics):
        def __call__(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            calls.append(q.copy())
            return super().__call__(q)

    rng = np.random.default_rng(2)
    X_next = rng.normal(size=(3, 10))
    kinematic_rows(rng.normal(size=(3, 10, 12)), rng.normal(size=(3, 10)), X_next,
                   Recording(np.eye(3, 2), np.zeros(3)))
    np.testing.assert_array_equal(np.array(calls), X_next[:, 0:2])


def test_bad_input_is_refused() -> None:
    rng = np.random.default_rng(3)
    kin = LinearKinematics(np.eye(3, 2), np.zeros(3))
    F, f, X = rng.normal(size=(3, 10, 12)), rng.normal(size=(3, 10)), rng.normal(size=(3, 10))
    with pytest.raises(ValueError, match=r"F must be \(T, dX, dX \+ dU\)"):
        kinematic_rows(F[0], f, X, kin)
    with pytest.raises(ValueError, match="layout's slices"):
        kinematic_rows(rng.normal(size=(3, 9, 11)), rng.normal(size=(3, 9)), rng.normal(size=(3, 9)), kin)

    class Wrong(LinearKinematics):
        def __call__(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            return np.zeros(2), np.zeros((3, 2))

    with pytest.raises(ValueError, match=r"positions \(3,\) and a Jacobian \(3, 2\)"):
        kinematic_rows(F, f, X, Wrong(np.eye(3, 2), np.zeros(3)))
    with pytest.raises(KinematicsNotFinite, match="not finite"):
        kinematic_rows(F, f, X, LinearKinematics(np.full((3, 2), np.nan), np.zeros(3)))
    with pytest.raises(ValueError, match="layout's slices"):
        StateLayout(q=slice(0, 2), dq=slice(2, 5), points=slice(5, 8), point_velocities=slice(8, 11)).check(11)
    with pytest.raises(ValueError, match="must not overlap"):
        StateLayout(q=slice(0, 3), dq=slice(3, 6), points=slice(0, 3), point_velocities=slice(6, 9)).check(9)


def _controller(kinematics: object, **kw: object):  # type: ignore[no-untyped-def]
    from adaptmpc import AdaptiveMPC, LinearPrior
    from adaptmpc.core import EndEffectorCost

    rng = np.random.default_rng(4)
    dx, du = 10, 2
    P = rng.normal(size=(500, 2 * dx + du))
    prior = LinearPrior(P.mean(0), np.cov(P.T))
    cost = EndEffectorCost(dx, du, point_index=[4], targets=np.array([[0.1, 0.0, 0.2]]), R=1e-3 * np.eye(du))
    from adaptmpc.controllers import AdaptiveOptions

    return AdaptiveMPC(prior, cost, AdaptiveOptions(kinematic_rows=True, **kw), kinematics=kinematics,  # type: ignore[arg-type]
                       u_min=-np.ones(du), u_max=np.ones(du))


def test_the_controller_takes_kinematics_and_refuses_what_is_not() -> None:
    with pytest.raises(TypeError, match="kinematics must be None or a PointKinematics"):
        _controller(object())

    class Short(LinearKinematics):
        layout = StateLayout(q=slice(0, 2), dq=slice(2, 4), points=slice(4, 7), point_velocities=slice(7, 12))

    with pytest.raises(ValueError, match="kinematics: the layout's slices"):
        _controller(Short(np.eye(3, 2), np.zeros(3)))

    class WrongShape(LinearKinematics):
        def __call__(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            return np.zeros(3), np.zeros((3, 3))

    with pytest.raises(ValueError, match=r"kinematics must return positions \(3,\) and a Jacobian \(3, 2\)"):
        _controller(WrongShape(np.eye(3, 2), np.zeros(3)))

    calls: list[int] = []

    class Counting(LinearKinematics):
        def __call__(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            calls.append(1)
            return super().__call__(q)

    mpc = _controller(Counting(np.eye(3, 2), np.zeros(3)))
    calls.clear()
    mpc.reset(np.zeros(10), seed=0)
    x, rng = np.zeros(10), np.random.default_rng(5)
    for _ in range(3):
        u = mpc.act(x)
        assert np.all(np.isfinite(u)) and np.all(np.abs(u) <= 1.0)
        x = x + 0.01 * rng.normal(size=10)
    assert len(calls) == 3 * mpc.options.planner.horizon  # the rows were made at every plan step of every step
    assert all(not r.fallback for r in mpc.records)


def test_kinematics_that_fail_inside_the_loop_fall_back_to_the_models_rows() -> None:
    class Failing(LinearKinematics):
        def __init__(self) -> None:
            super().__init__(np.eye(3, 2), np.zeros(3))
            self.calls = 0

        def __call__(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            self.calls += 1
            p, J = super().__call__(q)
            return (p, J) if self.calls == 1 else (p, np.full_like(J, np.nan))  # finite only at construction

    mpc = _controller(Failing())
    mpc.reset(np.zeros(10), seed=0)
    u = mpc.act(np.zeros(10))
    assert np.all(np.isfinite(u))
    assert "no-kinematics" in str(mpc.records[-1].fallback).split("+")

    class Huge(LinearKinematics):
        def __call__(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            return np.zeros(3), np.full((3, 2), 1e308)  # finite, but the rows or the plan overflow

    mpc = _controller(Huge(np.eye(3, 2), np.zeros(3)))
    mpc.reset(np.zeros(10), seed=0)
    for x in (np.zeros(10), 0.5 * np.ones(10)):
        u = mpc.act(x)  # handled: never an exception out of the loop
        assert np.all(np.isfinite(u))
        tags = set(str(mpc.records[-1].fallback).split("+"))
        assert tags & {"no-kinematics", "planner-not-finite"}

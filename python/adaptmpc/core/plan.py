"""What the controller does to its local model before planning, each in one
call of the core: the nominal rolled out under the plan's models
(:func:`rollout`), the prior's linearisation along it turned into a model
per plan step (:func:`shift_along`), and the points' rows of those models
from the arm's kinematics (:func:`points_rows`)."""

from __future__ import annotations

from numpy.typing import ArrayLike

from adaptmpc import _core
from adaptmpc._checks import FloatArray, float64


def rollout(x0: ArrayLike, F: ArrayLike, f: ArrayLike, U: ArrayLike) -> FloatArray | None:
    """X (T+1, dX): X[0] = x0, X[t+1] = F_t [X[t]; U[t]] + f_t, under one
    model (F (dX, dX+dU), f (dX,)) or a stack of T; None when a state is not
    finite (the model overflows along the controls)."""
    X: FloatArray | None = _core.rollout(float64("x0", x0), float64("F", F), float64("f", f), float64("U", U))
    return X


def shift_along(Fxu: ArrayLike, fc: ArrayLike, fk: ArrayLike, J: ArrayLike, X: ArrayLike,
                U: ArrayLike) -> tuple[FloatArray, FloatArray] | None:
    """The plan's models (F (T, dX, dX+dU), f (T, dX)) from one local model
    (Fxu, fc) and the prior's linearisation (fk (T, dX), J (T, dX, dX+dU))
    at the nominal's T contexts (X (T, dX), U (T, dU))::

        F_t = Fxu + (J_t - J_0),   f_t = fc + (c_t - c_0),   c_t = fk_t - J_t [X_t; U_t]

    None when a model is not finite (the terms overflow)."""
    out: tuple[FloatArray, FloatArray] | None = _core.shift_along(
        float64("Fxu", Fxu), float64("fc", fc), float64("fk", fk), float64("J", J), float64("X", X), float64("U", U))
    return out


def points_rows(layout: tuple[int, int, int, int, int, int], F: ArrayLike, f: ArrayLike, Qn: ArrayLike,
                P: ArrayLike, J: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """The stacks (F (T, dX, dX+dU), f (T, dX)), new arrays, with the points'
    rows from the kinematics at the nominal's next configurations Qn
    (T, nq): the points P (T, 3P) and their Jacobians J (T, 3P, nq) there;
    ``layout`` is (q0, dq0, nq, p0, v0, 3P), where q, dq, the points and
    their velocities start in the state (3P, the points' coordinates, a
    multiple of 3; the four slices within the state and apart). See
    :func:`adaptmpc.controllers.kinematics.kinematic_rows`."""
    Fo, fo = _core.kinematic_rows(list(layout), float64("F", F), float64("f", f), float64("Qn", Qn),
                                  float64("P", P), float64("J", J))
    return Fo, fo


__all__ = ["points_rows", "rollout", "shift_along"]

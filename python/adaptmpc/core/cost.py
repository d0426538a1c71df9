"""The paper's end-effector cost (:class:`EndEffectorCost`), its value and
its Gauss-Newton expansion, as the iLQR solver uses it."""

from __future__ import annotations

from collections.abc import Sequence

from numpy.typing import ArrayLike

from adaptmpc import _core
from adaptmpc._checks import FloatArray, float64, integer, real

class EndEffectorCost:
    """The paper's end-effector cost (Sec. VI.A) over 3-D points in the state.

    With the stacked displacement e of the points x[i:i+3] (i in
    ``point_index``) from their ``targets`` and d = |e|::

        s(x)    = w d^2 + v log(d^2 + alpha) + 1/2 (x - x_ref)^T Q (x - x_ref)
        l(x, u) = s(x) + 1/2 u^T R u
        l_T(x)  = terminal_weight * s(x)

    d is the distance of all points jointly (the norm of the stacked error),
    so the log term rewards bringing every point in together. The Hessian
    returned by :meth:`expand` is the exact Hessian with its one possibly
    negative eigenvalue (along e, away from the target) clipped at zero, so it
    is always positive semi-definite and equals the exact Hessian near the
    target.

    Args:
        dx, du: state and control dimensions.
        point_index: start index of each 3-D point slice; slices must not overlap.
        targets: (P, 3) target of each point.
        R: (dU, dU) symmetric positive-definite torque weight.
        w, v, alpha: the paper's 1.0, 0.01 and 1e-5.
        Q: optional (dX, dX) symmetric PSD state weight (e.g. on velocities).
        x_ref: optional (dX,) reference for the Q term (default zero).
        terminal_weight: weight of s(x_T) in the objective (0 disables it).
    """

    __slots__ = ("_impl",)

    def __init__(
        self,
        dx: int,
        du: int,
        point_index: Sequence[int],
        targets: ArrayLike,
        R: ArrayLike,
        *,
        w: float = 1.0,
        v: float = 0.01,
        alpha: float = 1e-5,
        Q: ArrayLike | None = None,
        x_ref: ArrayLike | None = None,
        terminal_weight: float = 1.0,
    ) -> None:
        self._impl = _core.EndEffectorCost(
            integer("dx", dx),
            integer("du", du),
            [integer("point_index", i) for i in point_index],
            float64("targets", targets),
            float64("R", R),
            real("w", w),
            real("v", v),
            real("alpha", alpha),
            None if Q is None else float64("Q", Q),
            None if x_ref is None else float64("x_ref", x_ref),
            real("terminal_weight", terminal_weight),
        )

    dx = property(lambda self: self._impl.dx, doc="State dimension.")
    du = property(lambda self: self._impl.du, doc="Control dimension.")
    point_index = property(lambda self: list(self._impl.point_index), doc="Start index of each point.")
    targets = property(lambda self: self._impl.targets, doc="(P, 3) targets.")
    R = property(lambda self: self._impl.R, doc="Torque weight.")
    Q = property(lambda self: self._impl.Q, doc="State weight (zeros when unused).")
    x_ref = property(lambda self: self._impl.x_ref, doc="Reference of the state term.")
    w = property(lambda self: self._impl.w, doc="Weight of d^2.")
    v = property(lambda self: self._impl.v, doc="Weight of log(d^2 + alpha).")
    alpha = property(lambda self: self._impl.alpha, doc="Offset inside the log.")
    terminal_weight = property(lambda self: self._impl.terminal_weight, doc="Weight of the terminal cost.")

    def set_targets(self, targets: ArrayLike) -> None:
        """Replaces the (P, 3) targets, e.g. when the goal moves. Safe while
        another thread solves with this cost: that solve keeps the targets
        it started with."""
        self._impl.set_targets(float64("targets", targets))

    def distance(self, x: ArrayLike) -> float:
        """d: the distance of the stacked points from their targets."""
        return float(self._impl.distance(float64("x", x)))

    def stage(self, x: ArrayLike, u: ArrayLike) -> float:
        """l(x, u)."""
        return float(self._impl.stage(float64("x", x), float64("u", u)))

    def terminal(self, x: ArrayLike) -> float:
        """l_T(x)."""
        return float(self._impl.terminal(float64("x", x)))

    def expand(self, x: ArrayLike, u: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Gradient (dX+dU,) and PSD Hessian (dX+dU, dX+dU) of l at (x, u)."""
        g, H = self._impl.expand(float64("x", x), float64("u", u))
        return g, H

    def terminal_expand(self, x: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Gradient (dX,) and PSD Hessian (dX, dX) of l_T at x."""
        g, H = self._impl.terminal_expand(float64("x", x))
        return g, H

    def total(self, X: ArrayLike, U: ArrayLike, gamma: float = 1.0) -> float:
        """sum_t gamma^t l(x_t, u_t) + gamma^T l_T(x_T) for X (T+1, dX), U (T, dU)."""
        X = float64("X", X)
        U = float64("U", U)
        if X.ndim != 2 or U.ndim != 2 or X.shape[0] != U.shape[0] + 1:
            raise ValueError(f"X must be (T+1, dX) and U (T, dU), got {X.shape} and {U.shape}")
        T = U.shape[0]
        g = real("gamma", gamma)
        return float(sum(g**t * self.stage(X[t], U[t]) for t in range(T)) + g**T * self.terminal(X[T]))


__all__ = ["EndEffectorCost"]

"""Iterative LQR with box limits on the controls (:class:`ILQR`), and the
projected-Newton box-QP of its backward pass (:func:`box_qp`)."""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from adaptmpc import _core
from adaptmpc._checks import FloatArray, float64, integer, real
from adaptmpc.core.cost import EndEffectorCost

class BoxQPResult(NamedTuple):
    """Result of :func:`box_qp`: the minimiser, the solver's status code
    (negative: the free block of H was not positive definite), and which
    coordinates are free (not held at a bound by the gradient)."""

    x: FloatArray
    status: int
    free: NDArray[np.bool_]


def box_qp(H: ArrayLike, g: ArrayLike, lower: ArrayLike, upper: ArrayLike, x0: ArrayLike | None = None) -> BoxQPResult:
    """Minimises 1/2 x^T H x + g^T x subject to lower <= x <= upper by
    projected Newton (the solver used inside :class:`ILQR`'s backward pass).

    H must be symmetric positive definite; ``x0`` is the warm start (default 0).
    ``lower <= upper`` in every coordinate; -inf (lower) or +inf (upper)
    leaves a side free, and a lower bound of +inf or an upper one of -inf,
    which no x meets, is refused (ValueError naming it) before any work.
    """
    H = float64("H", H)
    g = float64("g", g)
    x0_arr = np.zeros_like(g) if x0 is None else float64("x0", x0)
    x, status, free = _core.box_qp(H, g, float64("lower", lower), float64("upper", upper), x0_arr)
    return BoxQPResult(x=x, status=int(status), free=np.asarray(free, dtype=bool))


class ILQRStatus(enum.IntEnum):
    """Why :meth:`ILQR.solve` stopped."""

    MAX_ITERATIONS = 0
    CONVERGED = 1
    LINE_SEARCH_FAILED = 2
    NOT_POSITIVE_DEFINITE = 3
    NON_FINITE = 4


@dataclass(frozen=True)
class ILQRResult:
    """Result of :meth:`ILQR.solve`.

    The policy around the nominal is u_t = clip(u_hat_t + k_t + K_t (x_t - x_hat_t)).
    K and Quu come from the last backward pass. When the solver stopped after
    an accepted step, that pass was taken around the previous nominal and the
    returned nominal is its rollout, so the same feedback law reads
    u = u_hat + K (x - x_hat) and k is zero; when it stopped because the
    predicted improvement was negligible, k is that (tiny) remaining step.

    Attributes:
        x: nominal states x_hat, (T+1, dX).
        u: nominal controls u_hat, (T, dU), within the limits.
        K: feedback gains, (T, dU, dX), zero on rows clamped at a limit.
        k: feed-forward steps still to take, (T, dU) (see above).
        Quu: control Hessians as factorised (with ``reg``), (T, dU, dU).
            When no backward pass succeeded (status NOT_POSITIVE_DEFINITE or
            NON_FINITE), the cost's own control Hessian plus ``reg_init``
            (R + reg_init for the end-effector cost), with K and k zero and
            u the clipped warm start rolled out.
        costs: total cost of the warm start and after each accepted step.
        iterations: number of backward/forward iterations run.
        status: why the solver stopped.
        reg: the final Levenberg-Marquardt regularisation (on a
            NOT_POSITIVE_DEFINITE stop, the value at which it gave up).
    """

    x: FloatArray
    u: FloatArray
    K: FloatArray
    k: FloatArray
    Quu: FloatArray
    costs: FloatArray
    iterations: int
    status: ILQRStatus
    reg: float

    @property
    def converged(self) -> bool:
        return self.status == ILQRStatus.CONVERGED

    @property
    def cost(self) -> float:
        """Total cost of the returned nominal."""
        return float(self.costs[-1])


class PlanStep(NamedTuple):
    """What a control step reads of a solve (:meth:`ILQR.solve_step`): the
    planned controls (T, dU), the first step's Quu (dU, dU) as factorised,
    and why the solver stopped."""

    u: FloatArray
    Quu0: FloatArray
    status: ILQRStatus


def exploration_draw(Quu: ArrayLike, z: ArrayLike, scale: float) -> FloatArray | None:
    """sqrt(scale) L^{-T} z with Quu = L L^T (symmetric, else ValueError):
    a draw of N(0, scale Quu^{-1}) from z ~ N(0, I); None when Quu is not
    positive definite or the draw overflows (a nearly singular Quu)."""
    noise: FloatArray | None = _core.exploration_draw(float64("Quu", Quu), float64("z", z), real("scale", scale))
    return noise


class ILQR:
    """Iterative LQR for sum_t gamma^t l(x_t, u_t) + gamma^T l_T(x_T) under
    time-varying affine dynamics x_{t+1} = F_t [x_t; u_t] + f_t.

    The solver is sized once for (horizon, dx, du) and reused at every control
    step; a solve allocates nothing inside its loops. Each iteration runs a
    backward pass around the nominal (in deviation coordinates) and a forward
    rollout with step sizes 1, 1/2, ..., 2^-(line_search_steps-1), accepted
    when the cost falls by at least ``armijo`` times the predicted improvement.
    Control limits are enforced in the backward pass by a projected-Newton
    box-QP on the feed-forward step, with the feedback rows of clamped
    controls zeroed, so the plan itself respects the limits. Quu gets
    Levenberg-Marquardt regularisation: raised x10 (from at least 1e-6) on a
    failed factorisation or line search, lowered /10 after an accepted step
    (to 0 below 1e-6). The solver stops when the predicted or achieved
    relative improvement falls below ``tol``, or after ``max_iter`` iterations.

    Numerical trouble is reported in :attr:`ILQRResult.status`, not raised, so a
    control loop can fall back; the plan returned is the best one found.
    One object must not be shared by threads that need their results at the
    same time (calls on one object are serialised by a lock).

    Args:
        horizon: T, the number of controls.
        dx, du: state and control dimensions.
        u_min, u_max: optional (dU,) limits, given together, u_min < u_max.
        gamma: discount in (0, 1].
        max_iter: cap on iterations (>= 1).
        tol: relative improvement that counts as converged.
        reg_init: initial regularisation of Quu.
        line_search_steps: number of step sizes tried.
        armijo: sufficient-decrease fraction in [0, 1).
    """

    __slots__ = ("_impl",)

    def __init__(
        self,
        horizon: int,
        dx: int,
        du: int,
        *,
        u_min: ArrayLike | None = None,
        u_max: ArrayLike | None = None,
        gamma: float = 1.0,
        max_iter: int = 20,
        tol: float = 1e-4,
        reg_init: float = 0.0,
        line_search_steps: int = 10,
        armijo: float = 1e-4,
    ) -> None:
        self._impl = _core.ILQR(
            integer("horizon", horizon),
            integer("dx", dx),
            integer("du", du),
            None if u_min is None else float64("u_min", u_min),
            None if u_max is None else float64("u_max", u_max),
            real("gamma", gamma),
            integer("max_iter", max_iter),
            real("tol", tol),
            real("reg_init", reg_init),
            integer("line_search_steps", line_search_steps),
            real("armijo", armijo),
        )

    horizon = property(lambda self: self._impl.horizon, doc="T, the number of controls.")
    dx = property(lambda self: self._impl.dx, doc="State dimension.")
    du = property(lambda self: self._impl.du, doc="Control dimension.")
    gamma = property(lambda self: self._impl.gamma, doc="Discount.")
    max_iter = property(lambda self: self._impl.max_iter, doc="Iteration cap.")
    tol = property(lambda self: self._impl.tol, doc="Relative-improvement tolerance.")
    u_min = property(lambda self: self._impl.u_min, doc="Lower control limits or None.")
    u_max = property(lambda self: self._impl.u_max, doc="Upper control limits or None.")

    def solve(
        self,
        x0: ArrayLike,
        F: ArrayLike,
        f: ArrayLike,
        cost: EndEffectorCost,
        u_init: ArrayLike | None = None,
        targets: ArrayLike | None = None,
    ) -> ILQRResult:
        """Optimises the controls from x0.

        Args:
            x0: (dX,) initial state.
            F: (T, dX, dX+dU) dynamics matrices, or one (dX, dX+dU) matrix
                for every step (a time-invariant model, used without copies).
            f: (T, dX) dynamics offsets, or one (dX,) offset with a single F.
            cost: the cost, with matching (dx, du).
            u_init: (T, dU) warm start, clipped to the limits (default zeros).
            targets: the (P, 3) targets of this solve (default: the cost's).
                They are copied when the solve starts: a ``set_targets`` on
                the cost from another thread during a solve applies to the
                next one, never half to this one.

        The solve releases the GIL; a solver is one set of buffers, so a
        second solve on the same object while one runs (from another
        thread) raises ``RuntimeError``: give each thread its own solver.
        """
        if not isinstance(cost, EndEffectorCost):
            raise TypeError(f"cost must be an EndEffectorCost, got {type(cost).__name__}")
        if u_init is None:
            u0 = np.zeros((self.horizon, self.du))
        else:
            u0 = float64("u_init", u_init)
        X, U, K, k, Quu, costs, iterations, status, reg = self._impl.solve(
            float64("x0", x0), float64("F", F), float64("f", f), cost._impl, u0,
            None if targets is None else float64("targets", targets),
        )
        return ILQRResult(
            x=X,
            u=U,
            K=K,
            k=k,
            Quu=Quu,
            costs=np.asarray(costs, dtype=np.float64),
            iterations=int(iterations),
            status=ILQRStatus(status),
            reg=float(reg),
        )

    def solve_step(self, x0: ArrayLike, F: ArrayLike, f: ArrayLike, cost: EndEffectorCost,
                   u_init: ArrayLike) -> PlanStep:
        """:meth:`solve` (against the cost's targets) returning only what a
        control step reads: the plan's controls, the first step's Quu and the
        status, without copying the rest out of the solver."""
        if not isinstance(cost, EndEffectorCost):
            raise TypeError(f"cost must be an EndEffectorCost, got {type(cost).__name__}")
        U, Quu0, status = self._impl.solve_step(float64("x0", x0), float64("F", F), float64("f", f), cost._impl,
                                                float64("u_init", u_init))
        return PlanStep(U, Quu0, ILQRStatus(status))


__all__ = ["BoxQPResult", "ILQR", "ILQRResult", "ILQRStatus", "PlanStep", "box_qp", "exploration_draw"]

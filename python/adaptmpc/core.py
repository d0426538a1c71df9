"""The numerical core of the controller: the discounted LQR backward pass, the
box-constrained iLQR solver with the paper's end-effector cost, and the online
normal-inverse-Wishart dynamics estimator (SPEC sections 1-3): its parts
(:class:`OnlineNIW`, :func:`niw_map`, :func:`condition_gaussian`,
:func:`adapt_forgetting`) and the whole step in one C++ call
(:class:`AdaptiveEstimator`), with its settings (:class:`ForgettingOptions`).

Everything here is a typed layer over the C++ extension ``adaptmpc._core``.
Arrays are float64 NumPy arrays (other real dtypes are converted; complex,
boolean or object arrays raise ``TypeError``). Shapes and finiteness are checked
before any work and a ``ValueError`` names the offending argument and the shape
it should have. The C++ routines release the GIL while they compute.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import NamedTuple, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from adaptmpc import _core

FloatArray = NDArray[np.float64]

NotPositiveDefiniteError = _core.NotPositiveDefiniteError
"""Raised (a ``numpy.linalg.LinAlgError``) when Quu cannot be made positive
definite within the regularisation schedule."""

DegenerateCovarianceError = _core.DegenerateCovarianceError
"""Raised (a ``numpy.linalg.LinAlgError``) when a Gaussian model cannot be
used: the covariance over [x; u] (plus the ridge) is not positive definite,
or the conditional covariance is clearly negative. A numerical failure, not
bad input: a control loop catches it and falls back to another model."""

# The regularisation schedule of Quu (the LQR backward pass and iLQR): raised
# to max(REG_MIN, REG_FACTOR * reg) on a failed factorisation, given up past REG_MAX.
REG_MIN: float = _core.REG_MIN
REG_FACTOR: float = _core.REG_FACTOR
REG_MAX: float = _core.REG_MAX
# rho = (e_emp + RHO_GUARD) / (e_prior + RHO_GUARD) in the forgetting rule.
RHO_GUARD: float = _core.RHO_GUARD
# The largest |entry| of a tuple p the moments take (its outer product must be finite).
MAX_TUPLE_MAGNITUDE: float = _core.MAX_TUPLE_MAGNITUDE

__all__ = [
    "AdaptiveEstimator",
    "BoxQPResult",
    "DegenerateCovarianceError",
    "EndEffectorCost",
    "EstimatorStep",
    "FIXED_FORGETTING",
    "FORGETTING_ORDERS",
    "ForgettingOptions",
    "ForgettingUpdate",
    "ILQR",
    "MAX_TUPLE_MAGNITUDE",
    "ILQRResult",
    "ILQRStatus",
    "LQRSolution",
    "LinearGaussianDynamics",
    "NIWPosterior",
    "NotPositiveDefiniteError",
    "OnlineNIW",
    "adapt_forgetting",
    "box_qp",
    "condition_gaussian",
    "lqr_backward",
    "niw_map",
]


_FLOAT64 = np.dtype(np.float64)


def _f64(name: str, value: ArrayLike) -> FloatArray:
    """Returns ``value`` as a float64 array, refusing non-real dtypes."""
    if type(value) is np.ndarray and value.dtype is _FLOAT64:
        return value
    arr = np.asarray(value)
    if arr.dtype.kind not in "fiu":
        raise TypeError(f"{name} must be a real floating-point array, got dtype {arr.dtype}")
    return arr.astype(np.float64, copy=False)


def _real(name: str, value: float) -> float:
    if type(value) is float:
        return value
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__}")
    return float(value)


def _covariance(name: str, value: ArrayLike, dim: int) -> FloatArray:
    """A (dim, dim) symmetric positive semi-definite float64 array, or a
    ValueError naming the argument (checked by its eigenvalues: for the
    start of an episode, not for every step)."""
    cov = _f64(name, value)
    if cov.shape != (dim, dim):
        raise ValueError(f"{name} must have shape (dim, dim) = ({dim}, {dim}), got {cov.shape}")
    if not np.all(np.isfinite(cov)):
        raise ValueError(f"{name} contains NaN or inf")
    scale = max(1.0, float(np.max(np.abs(cov))))
    unit = cov / scale  # entries in [-1, 1]: nothing below can overflow
    if np.max(np.abs(unit - unit.T)) > 1e-8:
        raise ValueError(f"{name} must be symmetric")
    lowest = float(np.linalg.eigvalsh(0.5 * unit + 0.5 * unit.T)[0])
    if lowest < -1e-9:
        raise ValueError(f"{name} must be positive semi-definite, but has the eigenvalue {lowest * scale:.3g}")
    return cov


def _moments_start(mean: FloatArray, cov: FloatArray) -> FloatArray:
    """The second moment cov + mean mean^T, refused (naming mean and cov)
    when it would not be finite."""
    if np.max(np.abs(mean), initial=0.0) > MAX_TUPLE_MAGNITUDE:
        raise ValueError(f"mean has entries beyond {MAX_TUPLE_MAGNITUDE:g} in magnitude: the second moment "
                         "would overflow")
    second = cov + np.outer(mean, mean)
    if not np.all(np.isfinite(second)):
        raise ValueError("cov + mean mean^T overflows: mean or cov too large")
    return second


def _int(name: str, value: int) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be an integer, got {type(value).__name__}")
    return int(value)


# ----------------------------------------------------------------------------- LQR


@dataclass(frozen=True)
class LQRSolution:
    """Result of :func:`lqr_backward`.

    Attributes:
        K: feedback gains, (T, dU, dX); the policy is u_t = K_t x_t + k_t.
        k: feed-forward terms, (T, dU).
        Quu: control Hessians of the Q-function as factorised, i.e. including
            ``reg`` on the diagonal, (T, dU, dU).
        Vxx: value Hessians V_t, (T, dX, dX), symmetric.
        Vx: value gradients, (T, dX).
        reg: the regularisation finally used.
    """

    K: FloatArray
    k: FloatArray
    Quu: FloatArray
    Vxx: FloatArray
    Vx: FloatArray
    reg: float


def lqr_backward(
    F: ArrayLike,
    f: ArrayLike,
    C: ArrayLike,
    c: ArrayLike,
    gamma: float = 1.0,
    reg: float = 0.0,
) -> LQRSolution:
    """Discounted finite-horizon LQR backward pass in absolute coordinates.

    Dynamics x_{t+1} = F_t z_t + f_t with z_t = [x_t; u_t]; stage cost
    1/2 z^T C_t z + z^T c_t; objective sum_t gamma^t cost_t; V_T = 0. The
    recursion (SPEC section 2) is::

        Q_t = C_t + gamma F_t^T Vxx_{t+1} F_t
        q_t = c_t + gamma F_t^T (Vx_{t+1} + Vxx_{t+1} f_t)
        K_t = -Quu^{-1} Qux,  k_t = -Quu^{-1} q_u
        Vxx_t = Qxx + Qux^T K_t,  Vx_t = q_x + Qux^T k_t

    Only the symmetric part of each C_t matters (it is a quadratic form), so
    C_t is used as (C_t + C_t^T)/2. ``reg`` is added to the diagonal of every
    Quu. When a Cholesky factorisation fails, reg becomes
    ``max(REG_MIN, REG_FACTOR * reg)`` (1e-6, x10) and the whole pass restarts;
    past ``REG_MAX`` (1e10) :class:`NotPositiveDefiniteError` is raised.

    Args:
        F: (T, dX, dX+dU) dynamics matrices.
        f: (T, dX) dynamics offsets.
        C: (T, dX+dU, dX+dU) cost Hessians.
        c: (T, dX+dU) cost gradients.
        gamma: discount in (0, 1].
        reg: initial regularisation, >= 0.
    """
    K, k, Quu, Vxx, Vx, used = _core.lqr_backward(
        _f64("F", F), _f64("f", f), _f64("C", C), _f64("c", c), _real("gamma", gamma), _real("reg", reg)
    )
    return LQRSolution(K=K, k=k, Quu=Quu, Vxx=Vxx, Vx=Vx, reg=used)


# ----------------------------------------------------------------------------- cost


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
            _int("dx", dx),
            _int("du", du),
            [_int("point_index", i) for i in point_index],
            _f64("targets", targets),
            _f64("R", R),
            _real("w", w),
            _real("v", v),
            _real("alpha", alpha),
            None if Q is None else _f64("Q", Q),
            None if x_ref is None else _f64("x_ref", x_ref),
            _real("terminal_weight", terminal_weight),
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
        self._impl.set_targets(_f64("targets", targets))

    def distance(self, x: ArrayLike) -> float:
        """d: the distance of the stacked points from their targets."""
        return float(self._impl.distance(_f64("x", x)))

    def stage(self, x: ArrayLike, u: ArrayLike) -> float:
        """l(x, u)."""
        return float(self._impl.stage(_f64("x", x), _f64("u", u)))

    def terminal(self, x: ArrayLike) -> float:
        """l_T(x)."""
        return float(self._impl.terminal(_f64("x", x)))

    def expand(self, x: ArrayLike, u: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Gradient (dX+dU,) and PSD Hessian (dX+dU, dX+dU) of l at (x, u)."""
        g, H = self._impl.expand(_f64("x", x), _f64("u", u))
        return g, H

    def terminal_expand(self, x: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Gradient (dX,) and PSD Hessian (dX, dX) of l_T at x."""
        g, H = self._impl.terminal_expand(_f64("x", x))
        return g, H

    def total(self, X: ArrayLike, U: ArrayLike, gamma: float = 1.0) -> float:
        """sum_t gamma^t l(x_t, u_t) + gamma^T l_T(x_T) for X (T+1, dX), U (T, dU)."""
        X = _f64("X", X)
        U = _f64("U", U)
        if X.ndim != 2 or U.ndim != 2 or X.shape[0] != U.shape[0] + 1:
            raise ValueError(f"X must be (T+1, dX) and U (T, dU), got {X.shape} and {U.shape}")
        T = U.shape[0]
        g = _real("gamma", gamma)
        return float(sum(g**t * self.stage(X[t], U[t]) for t in range(T)) + g**T * self.terminal(X[T]))


# ----------------------------------------------------------------------------- box QP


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
    """
    H = _f64("H", H)
    g = _f64("g", g)
    x0_arr = np.zeros_like(g) if x0 is None else _f64("x0", x0)
    x, status, free = _core.box_qp(H, g, _f64("lower", lower), _f64("upper", upper), x0_arr)
    return BoxQPResult(x=x, status=int(status), free=np.asarray(free, dtype=bool))


# ----------------------------------------------------------------------------- iLQR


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
            _int("horizon", horizon),
            _int("dx", dx),
            _int("du", du),
            None if u_min is None else _f64("u_min", u_min),
            None if u_max is None else _f64("u_max", u_max),
            _real("gamma", gamma),
            _int("max_iter", max_iter),
            _real("tol", tol),
            _real("reg_init", reg_init),
            _int("line_search_steps", line_search_steps),
            _real("armijo", armijo),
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
    ) -> ILQRResult:
        """Optimises the controls from x0.

        Args:
            x0: (dX,) initial state.
            F: (T, dX, dX+dU) dynamics matrices, or one (dX, dX+dU) matrix
                for every step (a time-invariant model, used without copies).
            f: (T, dX) dynamics offsets, or one (dX,) offset with a single F.
            cost: the cost, with matching (dx, du). The solve works on a
                copy taken when it starts: ``set_targets`` from another
                thread during a solve applies to the next one, never half
                to this one.
            u_init: (T, dU) warm start, clipped to the limits (default zeros).
        """
        if not isinstance(cost, EndEffectorCost):
            raise TypeError(f"cost must be an EndEffectorCost, got {type(cost).__name__}")
        if u_init is None:
            u0 = np.zeros((self.horizon, self.du))
        else:
            u0 = _f64("u_init", u_init)
        X, U, K, k, Quu, costs, iterations, status, reg = self._impl.solve(
            _f64("x0", x0), _f64("F", F), _f64("f", f), cost._impl, u0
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


# ----------------------------------------------------------------------------- NIW estimator


class OnlineNIW:
    """Recursive moments of the newest transitions p_t = [x_{t-1}; u_{t-1}; x_t]
    with a forgetting factor beta (the paper's Eqs. 3-4)::

        mu_hat <- beta mu_hat + (1 - beta) p
        D      <- beta D + (1 - beta) p p^T
        S_hat   = D - mu_hat mu_hat^T

    The moments start at zero; :meth:`reset` (or :meth:`from_gaussian`) sets
    them from one Gaussian fitted to the prior data, as the paper does. The
    controller uses :class:`AdaptiveEstimator`, which holds these moments and
    does the rest of the step in the same call.
    """

    __slots__ = ("_impl",)

    def __init__(self, dim: int) -> None:
        self._impl = _core.OnlineNIW(_int("dim", dim))

    @classmethod
    def from_gaussian(cls, mean: ArrayLike, cov: ArrayLike) -> OnlineNIW:
        """An estimator whose moments equal those of N(mean, cov)."""
        mean = _f64("mean", mean)
        if mean.ndim != 1:
            raise ValueError(f"mean must have shape (dim,), got {mean.shape}")
        cov = _covariance("cov", cov, mean.shape[0])
        est = cls(mean.shape[0])
        est.reset(mean, _moments_start(mean, cov))
        return est

    @property
    def dim(self) -> int:
        return int(self._impl.dim)

    def update(self, p: ArrayLike, beta: float) -> None:
        """Folds in the newest tuple p (dim,) with forgetting factor beta in [0, 1]."""
        self._impl.update(_f64("p", p), _real("beta", beta))

    def reset(self, mean: ArrayLike, second_moment: ArrayLike) -> None:
        """Sets mu_hat = mean and D = second_moment (symmetric, dim x dim)."""
        self._impl.reset(_f64("mean", mean), _f64("second_moment", second_moment))

    @property
    def mean(self) -> FloatArray:
        """mu_hat (a copy)."""
        return self._impl.mean

    @property
    def second_moment(self) -> FloatArray:
        """D (a copy)."""
        return self._impl.second_moment

    @property
    def cov(self) -> FloatArray:
        """S_hat = D - mu_hat mu_hat^T (a copy)."""
        return self._impl.cov


class NIWPosterior(NamedTuple):
    mu: FloatArray
    Sigma: FloatArray


def niw_map(
    mu_hat: ArrayLike,
    S_hat: ArrayLike,
    N: float,
    Phi: ArrayLike,
    mu0: ArrayLike,
    m: float,
    n0: float,
) -> NIWPosterior:
    """MAP estimate of a Gaussian under a normal-inverse-Wishart prior (the
    paper's Eq. 1, with the standard posterior mean)::

        Sigma = (Phi + N S_hat + N m/(N + m) (mu_hat - mu0)(mu_hat - mu0)^T) / (N + n0)
        mu    = (m mu0 + N mu_hat) / (m + N)

    The paper prints mu = (m mu0 + n0 mu_hat)/(m + n0), which is not the NIW
    posterior mean (it ignores the data count N); we use the standard form.

    Args:
        mu_hat, S_hat: empirical mean (d,) and symmetric covariance (d, d).
        N: effective number of samples, >= 0 (0 returns the prior's mean and Phi/n0).
        Phi, mu0, m, n0: NIW prior parameters (Phi symmetric, m > 0, n0 > 0).
    """
    mu, Sigma = _core.niw_map(
        _f64("mu_hat", mu_hat),
        _f64("S_hat", S_hat),
        _real("N", N),
        _f64("Phi", Phi),
        _f64("mu0", mu0),
        _real("m", m),
        _real("n0", n0),
    )
    if not (np.all(np.isfinite(Sigma)) and np.all(np.isfinite(mu))):
        raise ValueError("the posterior overflows: mu_hat, mu0, S_hat or Phi too large (|mu_hat - mu0| beyond "
                         "about 1e150, or covariances beyond about 1e300)")
    return NIWPosterior(mu=mu, Sigma=Sigma)


class LinearGaussianDynamics(NamedTuple):
    """p(x' | x, u) = N(Fxu [x; u] + fc, cov): the dynamics matrix Fxu
    (dX, dX+dU), the offset fc (dX,) and the noise covariance cov (dX, dX)."""

    Fxu: FloatArray
    fc: FloatArray
    cov: FloatArray


def condition_gaussian(mu: ArrayLike, Sigma: ArrayLike, n_in: int, ridge: float = 1e-6) -> LinearGaussianDynamics:
    """Conditions the joint Gaussian N(mu, Sigma) over [a; b] on its first
    ``n_in`` entries a (the paper's Eq. 2)::

        Fxu = Sigma_ba (Sigma_aa + ridge I)^{-1},  fc = mu_b - Fxu mu_a
        cov = Sigma_bb - Fxu (Sigma_aa + ridge I) Fxu^T   (symmetric)

    The ridge is added to the diagonal of Sigma_aa only. Raises ``ValueError``
    for a wrong shape, NaN/inf or an asymmetric Sigma, and
    :data:`DegenerateCovarianceError` when Sigma_aa + ridge I is not positive
    definite or cov has a negative diagonal (Sigma not positive semi-definite).
    """
    return LinearGaussianDynamics(
        *_core.condition_gaussian(_f64("mu", mu), _f64("Sigma", Sigma), _int("n_in", n_in), _real("ridge", ridge))
    )


def _bounds(name: str, value: object, lo: float, hi: float) -> tuple[float, float]:
    if not isinstance(value, (tuple, list)) or len(value) != 2:
        raise TypeError(f"{name} must be a pair (low, high), got {value!r}")
    a, b = (_real(name, v) for v in value)
    if not (math.isfinite(a) and math.isfinite(b) and lo <= a <= b <= hi):
        raise ValueError(f"{name} must be (low, high) with {lo:g} <= low <= high <= {hi:g}, got {value!r}")
    return a, b


FORGETTING_ORDERS = ("paper", "predict-first")


@dataclass(frozen=True)
class ForgettingOptions:
    """The online estimator's adaptive forgetting (the paper's Eq. 5) and
    start, validated on construction; the defaults are defined here only.

    At every step the empirical Gaussian N(mu_hat, S_hat) and the prior's
    N(mu0, Phi/n0) predict x_t from [x_{t-1}; u_{t-1}], and with
    rho = (|x_emp - x_t|^2 + g) / (|x_pri - x_t|^2 + g), g = RHO_GUARD (so
    that 0/0, both models exact, gives rho = 1)::

        beta = clip(1 - eta0 rho, *beta_bounds),   N = clip(nu0 / rho, *n_bounds)

    Attributes:
        eta0, nu0: the paper's 8 and 1 (for the paper's order; see
            :data:`FIXED_FORGETTING` for eta0 with honest predictions).
        beta_bounds: the paper gives none; [0.1, 0.99] keeps at least a tenth
            of the old statistics and forgets at least 1 % per step.
        n_bounds: N is the weight of the empirical moments against the
            prior's Phi (with n0 = 1, one "sample" of the prior data's spread,
            far wider than the recent samples' spread), not a count of
            samples. In the paper's order rho is 1e-5..1e-3 where the local
            data predict well, and N = nu0 / rho = 1e3..1e5 lets them
            outweigh Phi; with honest predictions ("predict-first") rho is of
            order 1 and so is N (0.1-16 on the arm, median 0.4-1.1): the
            moments mostly correct the prior's offset. [0.1, 1e4] only guards
            rho -> 0 and rho -> inf (on the arm tasks' development seeds, in
            the paper's order, upper bounds of 200, 1e4 and 1e6 gave
            adapt-linear 19, 23 and 27 successes of 128: within the noise).
        beta_init: beta of the first update of an episode (within beta_bounds;
            with order "predict-first" unused: every update, the first
            included, folds its tuple in with the beta it has just set).
        n_init: N at the first step, before any transition is seen (at most
            n_bounds' upper bound; it may be below the lower one: the rule has
            not spoken yet).
        ridge: added to the diagonal of the [x; u] block whenever a Gaussian
            is conditioned on [x; u] (the two predictions and the posterior).
        order: "paper" (as published: p_t is folded into the moments, then
            both models predict x_t, so the moments predict a transition
            they have just absorbed and rho is biased low: median 1e-3 on the
            arm, N at its upper bound a fifth of the time) or
            "predict-first" (the moments predict x_t as they were before p_t,
            an honest one-step comparison; p_t then joins them with the beta
            just set, so a sudden change is forgotten at once). See
            docs/notebook.md (2026-12-14) for the measurements.
    """

    eta0: float = 8.0
    nu0: float = 1.0
    beta_bounds: tuple[float, float] = (0.1, 0.99)
    n_bounds: tuple[float, float] = (0.1, 1e4)
    beta_init: float = 0.9
    n_init: float = 1.0
    ridge: float = 1e-6
    order: str = "paper"

    def __post_init__(self) -> None:
        # Checked, then stored as plain floats and tuples (NumPy scalars and
        # lists included), so that the options are hashable and exact.
        values: dict[str, object] = {}
        for name in ("eta0", "nu0"):
            v = _real(name, getattr(self, name))
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be finite and > 0, got {getattr(self, name)!r}")
            values[name] = v
        values["beta_bounds"] = beta_lo, beta_hi = _bounds("beta_bounds", self.beta_bounds, 0.0, 1.0)
        values["n_bounds"] = n_lo, n_hi = _bounds("n_bounds", self.n_bounds, 0.0, 1.7976931348623157e308)
        beta_init = _real("beta_init", self.beta_init)
        if not beta_lo <= beta_init <= beta_hi:
            raise ValueError(f"beta_init must be within beta_bounds [{beta_lo:g}, {beta_hi:g}], got {self.beta_init!r}")
        n_init = _real("n_init", self.n_init)
        if not (math.isfinite(n_init) and n_init >= 0):
            raise ValueError(f"n_init must be finite and >= 0, got {self.n_init!r}")
        if n_init > n_hi:
            raise ValueError(f"n_init must not exceed n_bounds' upper bound {n_hi:g}, got {self.n_init!r}")
        ridge = _real("ridge", self.ridge)
        if not (math.isfinite(ridge) and ridge >= 0):
            raise ValueError(f"ridge must be finite and >= 0, got {self.ridge!r}")
        if not isinstance(self.order, str):
            raise TypeError(f"order must be a str, one of {', '.join(FORGETTING_ORDERS)}; got {type(self.order).__name__}")
        if self.order not in FORGETTING_ORDERS:
            raise ValueError(f"order must be one of {', '.join(FORGETTING_ORDERS)}, got {self.order!r}")
        values.update(beta_init=beta_init, n_init=n_init, ridge=ridge, order=self.order)
        for name, value in values.items():
            object.__setattr__(self, name, value)


# The fixed rule of our variants (adapt-nn2-fixed, adapt-nn2-tv, ...): the
# paper's Eq. 5 with nu0 = 1, honest predictions (order "predict-first"),
# beta at least 0.5 and eta0 = 0.25.
# - Order: predicting before p_t is absorbed, the moments of a short window
#   cannot predict out of sample (they need more tuples than the dX + dU
#   inputs), so they lose, beta falls and the window shrinks further: with
#   the floor at 0.1, beta sits there in 98 % of the arm's steps. The floor
#   of 0.5 bounds the window from below (about three tuples). adapt-nn2 on
#   development seeds 100-131 (128 episodes): 27 successes as published, 56
#   with this order and floor.
# - eta0: the paper's 8 was set for its in-sample rho (median 1e-3 on the
#   arm, so 1 - 8 rho is about 0.99). The honest rho is about a thousand
#   times larger, of order 1 (per-task medians 0.8-2.4: the moments of a
#   short window predict about as well as the prior), and with eta0 = 8
#   every rho above 1/16 gives the floor: beta sat at 0.5 in 95-99 % of the
#   steps whatever happened. With eta0 = 0.25, equal accuracy (rho = 1)
#   gives beta = 0.75 (a window of about 7 tuples), a moments' model twice
#   as bad as the prior the floor, one 25 times better the top. Measured
#   with adapt-nn2-tv (bench/research/beta_floor.py, docs/notebook.md
#   2026-12-15): on development seeds 100-131 it scores 103 of 128 with the
#   divergence guard (95 without; 103 with eta0 = 8 and no guard), and on
#   seeds 132-231 323 of 400 (315 with eta0 = 8 and no guard); with
#   eta0 = 0.125 / 0.0625 and no guard 96 / 90 of 128. On the toy switch of
#   the tests the posterior tracks the new dynamics in 17-32 steps (17-20
#   with eta0 = 8, 21-36 with the paper's rule; up to 65 with eta0 = 0.125).
FIXED_FORGETTING = ForgettingOptions(order="predict-first", beta_bounds=(0.5, 0.99), eta0=0.25)


class ForgettingUpdate(NamedTuple):
    """beta and N for the next step, the ratio rho, and the squared prediction
    errors of the empirical model and the prior."""

    beta: float
    N: float
    rho: float
    err_emp: float
    err_prior: float


def adapt_forgetting(
    mu_hat: ArrayLike,
    S_hat: ArrayLike,
    mu0: ArrayLike,
    Phi: ArrayLike,
    n0: float,
    xu_prev: ArrayLike,
    x: ArrayLike,
    options: ForgettingOptions = ForgettingOptions(),
) -> ForgettingUpdate:
    """The paper's adaptive forgetting rule (Eq. 5; see :class:`ForgettingOptions`).

    Conditions the empirical Gaussian N(mu_hat, S_hat) and the prior Gaussian
    N(mu0, Phi/n0) on xu_prev = [x_{t-1}; u_{t-1}] to predict x_t and returns
    beta and N for the next step with rho and both squared errors. Raises
    :data:`DegenerateCovarianceError` when either Gaussian cannot predict
    (its [x; u] block plus the ridge is not positive definite).
    """
    if not isinstance(options, ForgettingOptions):
        raise TypeError(f"options must be ForgettingOptions, got {type(options).__name__}")
    return ForgettingUpdate(
        *_core.adapt_forgetting(
            _f64("mu_hat", mu_hat),
            _f64("S_hat", S_hat),
            _f64("mu0", mu0),
            _f64("Phi", Phi),
            _real("n0", n0),
            _f64("xu_prev", xu_prev),
            _f64("x", x),
            options.eta0,
            options.nu0,
            options.beta_bounds,
            options.n_bounds,
            options.ridge,
        )
    )


class EstimatorStep(NamedTuple):
    """What :meth:`AdaptiveEstimator.step` returns: the local dynamics, the
    forgetting rule's output (beta and N now in force; rho and both squared
    prediction errors, NaN where nothing was predicted) and whether the rule
    fell back (it could not predict; beta and N at their lower bounds)."""

    dynamics: LinearGaussianDynamics
    forgetting: ForgettingUpdate
    fell_back: bool


def _estimator_step(out: tuple[FloatArray, FloatArray, FloatArray, tuple[float, float, float, float, float, bool]],
                    ) -> EstimatorStep:
    # tuple.__new__ builds the named tuples without their Python-level
    # __new__: this runs at every control step.
    Fxu, fc, cov, forgetting = out
    return tuple.__new__(EstimatorStep, (tuple.__new__(LinearGaussianDynamics, (Fxu, fc, cov)),
                                         tuple.__new__(ForgettingUpdate, forgetting[:5]), forgetting[5]))


class AdaptiveEstimator:
    """The online dynamics estimator of one episode (SPEC section 1 steps 2,
    4, 5 and 6), one call per control step, in C++ without allocation.

    It owns the moments (mu_hat, D) of the tuples p = [x_{t-1}; u_{t-1}; x_t],
    the forgetting factor beta and the weight N of the moments against the
    prior. :meth:`step` with the newest tuple and the prior's NIW parameters
    (Phi, mu0, m, n0):

    1. folds p into the moments with the current beta (:class:`OnlineNIW`);
    2. the forgetting rule (paper Eq. 5, :class:`ForgettingOptions`) predicts
       x_t from [x_{t-1}; u_{t-1}] with the moments and with the prior and
       sets beta (for the next step) and N; when it cannot predict (a
       degenerate empirical covariance), beta and N fall to their lower
       bounds (forget fast, lean on the prior);

    (with ``options.order == "predict-first"``, 2 comes before 1: the
    moments predict x_t before they have seen it, and p joins them with the
    beta just set;)
    3. the NIW MAP posterior (:func:`niw_map`) with N is conditioned on
       [x; u] (:func:`condition_gaussian`) into the local dynamics.

    :meth:`posterior` is step 3 alone, for the first step of an episode.
    Both raise :data:`DegenerateCovarianceError` when the posterior cannot be
    conditioned (the moments, beta and N are updated all the same). The
    results equal those of the separate functions on the same inputs.

    Args:
        dx, du: state and control dimensions (the tuples have 2 dX + dU entries).
        options: the forgetting rule, its bounds, the start and the ridge.
    """

    __slots__ = ("_impl", "options")

    def __init__(self, dx: int, du: int, options: ForgettingOptions = ForgettingOptions()) -> None:
        if not isinstance(options, ForgettingOptions):
            raise TypeError(f"options must be ForgettingOptions, got {type(options).__name__}")
        self.options = options
        self._impl = _core.AdaptiveEstimator(
            _int("dx", dx), _int("du", du), options.eta0, options.nu0, options.beta_bounds, options.n_bounds,
            options.ridge, options.beta_init, options.n_init, options.order == "predict-first",
        )

    dx = property(lambda self: self._impl.dx, doc="State dimension.")
    du = property(lambda self: self._impl.du, doc="Control dimension.")
    dim = property(lambda self: self._impl.dim, doc="2 dX + dU, the size of a tuple.")
    beta = property(lambda self: self._impl.beta,
                    doc="The forgetting factor the rule set last (the paper's order: that of the next update).")
    N = property(lambda self: self._impl.N, doc="The weight of the moments against the prior.")
    mean = property(lambda self: self._impl.mean, doc="mu_hat (a copy).")
    second_moment = property(lambda self: self._impl.second_moment, doc="D (a copy).")
    cov = property(lambda self: self._impl.cov, doc="S_hat = D - mu_hat mu_hat^T (a copy).")

    @property
    def last_forgetting(self) -> tuple[ForgettingUpdate, bool]:
        """The forgetting rule's output at the last step (as in
        :attr:`EstimatorStep.forgetting`) and whether it fell back; kept when
        the step then raised :data:`DegenerateCovarianceError`."""
        beta, N, rho, err_emp, err_prior, fell_back = self._impl.forgetting
        return ForgettingUpdate(beta, N, rho, err_emp, err_prior), bool(fell_back)

    def reset(self, mean: ArrayLike, cov: ArrayLike) -> None:
        """A new episode: the moments of N(mean, cov) (the paper initialises
        them from one Gaussian of all prior data), beta and N at their initial values."""
        mean = _f64("mean", mean)
        d = self.dim
        if mean.shape != (d,):
            raise ValueError(f"mean must have shape (dim,) = ({d},), got {mean.shape}")
        cov = _covariance("cov", cov, d)
        self._impl.reset(mean, _moments_start(mean, cov))

    def step(self, p: ArrayLike, Phi: ArrayLike, mu0: ArrayLike, m: float, n0: float) -> EstimatorStep:
        """One control step with the newest tuple p (dim,) under the prior
        (Phi (dim, dim) symmetric, mu0 (dim,), m > 0, n0 > 0)."""
        return _estimator_step(self._impl.step(_f64("p", p), _f64("Phi", Phi), _f64("mu0", mu0), _real("m", m),
                                               _real("n0", n0)))

    def posterior(self, Phi: ArrayLike, mu0: ArrayLike, m: float, n0: float) -> EstimatorStep:
        """The local dynamics of the current moments under the prior with the
        current N, without a new tuple (the first step of an episode)."""
        return _estimator_step(self._impl.posterior(_f64("Phi", Phi), _f64("mu0", mu0), _real("m", m),
                                                    _real("n0", n0)))

"""The online estimator of one episode in one call per control step
(:class:`AdaptiveEstimator`), its adaptive forgetting rule (the paper's
Eq. 5: :class:`ForgettingOptions`, :func:`adapt_forgetting`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from numpy.typing import ArrayLike

from adaptmpc import _core
from adaptmpc._checks import FloatArray, bounds, float64, integer, real
from adaptmpc.core.niw import LinearGaussianDynamics, _covariance, _moments_start

# rho = (e_emp + RHO_GUARD) / (e_prior + RHO_GUARD) in the forgetting rule.
RHO_GUARD: float = _core.RHO_GUARD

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
            :data:`~adaptmpc.experiments.methods.HONEST_FORGETTING` for
            eta0 with honest predictions).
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
            v = real(name, getattr(self, name))
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be finite and > 0, got {getattr(self, name)!r}")
            values[name] = v
        values["beta_bounds"] = beta_lo, beta_hi = bounds("beta_bounds", self.beta_bounds, 0.0, 1.0)
        values["n_bounds"] = n_lo, n_hi = bounds("n_bounds", self.n_bounds, 0.0, 1.7976931348623157e308)
        beta_init = real("beta_init", self.beta_init)
        if not beta_lo <= beta_init <= beta_hi:
            raise ValueError(f"beta_init must be within beta_bounds [{beta_lo:g}, {beta_hi:g}], got {self.beta_init!r}")
        n_init = real("n_init", self.n_init)
        if not (math.isfinite(n_init) and n_init >= 0):
            raise ValueError(f"n_init must be finite and >= 0, got {self.n_init!r}")
        if n_init > n_hi:
            raise ValueError(f"n_init must not exceed n_bounds' upper bound {n_hi:g}, got {self.n_init!r}")
        ridge = real("ridge", self.ridge)
        if not (math.isfinite(ridge) and ridge >= 0):
            raise ValueError(f"ridge must be finite and >= 0, got {self.ridge!r}")
        if not isinstance(self.order, str):
            raise TypeError(f"order must be a str, one of {', '.join(FORGETTING_ORDERS)}; got {type(self.order).__name__}")
        if self.order not in FORGETTING_ORDERS:
            raise ValueError(f"order must be one of {', '.join(FORGETTING_ORDERS)}, got {self.order!r}")
        values.update(beta_init=beta_init, n_init=n_init, ridge=ridge, order=self.order)
        for name, value in values.items():
            object.__setattr__(self, name, value)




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
            float64("mu_hat", mu_hat),
            float64("S_hat", S_hat),
            float64("mu0", mu0),
            float64("Phi", Phi),
            real("n0", n0),
            float64("xu_prev", xu_prev),
            float64("x", x),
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
    """The online dynamics estimator of one episode (steps 3-6 of the control
    loop in docs/method.md), one call per control step, in C++ without
    allocation.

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
            integer("dx", dx), integer("du", du), options.eta0, options.nu0, options.beta_bounds, options.n_bounds,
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
        mean = float64("mean", mean)
        d = self.dim
        if mean.shape != (d,):
            raise ValueError(f"mean must have shape (dim,) = ({d},), got {mean.shape}")
        cov = _covariance("cov", cov, d)
        self._impl.reset(mean, _moments_start(mean, cov))

    def step(self, p: ArrayLike, Phi: ArrayLike, mu0: ArrayLike, m: float, n0: float) -> EstimatorStep:
        """One control step with the newest tuple p (dim,) under the prior
        (Phi (dim, dim) symmetric, mu0 (dim,), m > 0, n0 > 0)."""
        return _estimator_step(self._impl.step(float64("p", p), float64("Phi", Phi), float64("mu0", mu0), real("m", m),
                                               real("n0", n0)))

    def step_linearized(self, p: ArrayLike, x: ArrayLike, u: ArrayLike, f: ArrayLike, J: ArrayLike, alpha: float,
                        S: ArrayLike, m: float, n0: float) -> EstimatorStep | None:
        """:meth:`step` under the NIW parameters of a model linearised at
        (x, u), f its prediction and J its Jacobian (dX, dX+dU), S the
        covariance of its residuals (dX, dX) and alpha its spread::

            mu0 = [x; u; f],   Phi = n0 [[alpha I, alpha J^T], [alpha J, alpha J J^T + S]]

        (what :func:`adaptmpc.priors.base.niw_from_linearization` gives),
        built in the core without the (dim, dim) array crossing the boundary.
        None, the estimator untouched, when those parameters overflow."""
        out = self._impl.step_linearized(float64("p", p), float64("x", x), float64("u", u), float64("f", f),
                                         float64("J", J), real("alpha", alpha), float64("S", S), real("m", m),
                                         real("n0", n0))
        return None if out is None else _estimator_step(out)

    def posterior_linearized(self, x: ArrayLike, u: ArrayLike, f: ArrayLike, J: ArrayLike, alpha: float,
                             S: ArrayLike, m: float, n0: float) -> EstimatorStep | None:
        """:meth:`posterior` under a linearised model's NIW parameters (see
        :meth:`step_linearized`)."""
        out = self._impl.posterior_linearized(float64("x", x), float64("u", u), float64("f", f), float64("J", J),
                                              real("alpha", alpha), float64("S", S), real("m", m), real("n0", n0))
        return None if out is None else _estimator_step(out)

    def posterior(self, Phi: ArrayLike, mu0: ArrayLike, m: float, n0: float) -> EstimatorStep:
        """The local dynamics of the current moments under the prior with the
        current N, without a new tuple (the first step of an episode)."""
        return _estimator_step(self._impl.posterior(float64("Phi", Phi), float64("mu0", mu0), real("m", m),
                                                    real("n0", n0)))


__all__ = ["FORGETTING_ORDERS", "RHO_GUARD", "AdaptiveEstimator", "EstimatorStep", "ForgettingOptions",
           "ForgettingUpdate", "adapt_forgetting"]

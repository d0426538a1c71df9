"""Online dynamics adaptation (the paper's Algorithm 1, SPEC section 1):
iLQR model-predictive control under a local linear model re-fitted at every
control step from the newest transitions, under a normal-inverse-Wishart
prior evaluated from a global model of other tasks.

The horizon's dynamics: the one current local model (Fxu, fc) is used for
every step of the horizon. This is what the paper describes (one local
model, refitted at every step) and costs one conditioning per step; it is
tested to be exact when the true dynamics are linear.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from adaptmpc.controllers.mpc import MPCOptions, RecedingHorizon
from adaptmpc.core import (
    AdaptiveEstimator,
    DegenerateCovarianceError,
    EndEffectorCost,
    FloatArray,
    ForgettingOptions,
    ForgettingUpdate,
    LinearGaussianDynamics,
    condition_gaussian,
)
from adaptmpc.priors.base import DynamicsPrior, NIWParams, PriorContext

log = logging.getLogger(__name__)


@dataclass
class StepRecord:
    """What one control step did, for plots and diagnosis (the episode
    runner records every field, one list per field).

    Attributes:
        beta, N, rho: the forgetting rule's output (NaN without adaptation,
            rho and the errors NaN at the first step).
        err_emp, err_prior: squared errors of the empirical model's and the
            prior's predictions of the newest state.
        estimator_s, prior_s, planner_s: seconds spent in the estimator, the
            prior and the planner (with the exploration draw).
        cost: stage cost of the state and the action taken.
        status: the iLQR status name.
        fallback: "" or which fallback the step used: "forgetting" (the rule
            could not predict: beta and N at their lower bounds),
            "prior-only" (the posterior could not be conditioned),
            "previous-model" (neither could the prior's Gaussian).
    """

    beta: float
    N: float
    rho: float
    err_emp: float
    err_prior: float
    estimator_s: float
    prior_s: float
    planner_s: float
    cost: float
    status: str
    fallback: str = ""


class AdaptiveMPC:
    """iLQR MPC under online-adapted local dynamics.

    Each ``act(x)``: (1) forms p = [x_{t-1}; u_{t-1}; x_t]; (2) evaluates the
    prior; then, in one call of the C++ :class:`~adaptmpc.core.AdaptiveEstimator`,
    (3) folds p into the moments with the current beta, (4) sets beta (for the
    next update) and N from the two models' prediction errors (paper Eq. 5),
    (5) forms the NIW MAP posterior and (6) conditions it into
    x' = Fxu [x; u] + fc; (7) runs iLQR warm-started from the previous plan
    shifted by one; (8) returns u ~ N(u_plan, s Quu^{-1}) clipped to the limits.

    A numerical failure inside a step (a degenerate covariance) is handled:
    the step falls back to the prior's own model, then to the previous local
    model, logs it and records it in ``records[-1].fallback``. Bad
    configuration raises at construction.

    Args:
        prior: a :class:`~adaptmpc.priors.DynamicsPrior` over [x; u; x'].
        cost: the task cost (its dx, du fix the sizes); ``reset`` may give it
            new targets.
        options: horizon, discount, iLQR iterations and exploration.
        forgetting: the forgetting rule, its bounds and the estimator's start.
        u_min, u_max: torque limits (both or neither).
        seed: seed of the exploration noise for every ``reset`` that gives none.
        adapt: False gives the non-adaptive twin: MPC directly under the
            prior's own model at every step (the prior's Gaussian conditioned
            on [x; u]; for a network prior, its linearisation), with no
            online estimator (steps 2, 4 and 5 skipped; beta, N and rho are
            recorded as NaN).
    """

    def __init__(self, prior: DynamicsPrior, cost: EndEffectorCost, *, options: MPCOptions = MPCOptions(),
                 forgetting: ForgettingOptions = ForgettingOptions(), u_min: ArrayLike | None = None,
                 u_max: ArrayLike | None = None, seed: int | None = None, adapt: bool = True) -> None:
        if not isinstance(forgetting, ForgettingOptions):
            raise TypeError(f"forgetting must be ForgettingOptions, got {type(forgetting).__name__}")
        self.planner = RecedingHorizon(cost, options, u_min, u_max)
        self.dx, self.du = cost.dx, cost.du
        if prior.dim != 2 * self.dx + self.du:
            raise ValueError(f"prior.dim must be 2 dX + dU = {2 * self.dx + self.du}, got {prior.dim}")
        self.prior, self.forgetting = prior, forgetting
        self.seed, self.adapt = seed, bool(adapt)
        self.estimator = AdaptiveEstimator(self.dx, self.du, forgetting)
        self.reset(np.zeros(self.dx))

    @property
    def cost(self) -> EndEffectorCost:
        return self.planner.cost

    @property
    def options(self) -> MPCOptions:
        return self.planner.options

    def reset(self, x0: ArrayLike, *, seed: int | None = None, targets: ArrayLike | None = None) -> None:
        """Starts an episode from scratch: nothing of an earlier one is kept.

        Args:
            x0: the first state.
            seed: seed of this episode's exploration noise (default: the
                constructor's ``seed``).
            targets: new (P, 3) targets of the cost for this episode.
        """
        if targets is not None:
            self.planner.cost.set_targets(targets)
        self.estimator.reset(*self.prior.moments())
        self.planner.restart(self.seed if seed is None else seed)
        self.x_prev: FloatArray | None = None
        self.u_prev: FloatArray | None = None
        self.model: LinearGaussianDynamics | None = None
        self.records: list[StepRecord] = []

    def _prior_model(self, params: NIWParams, tag: str = "") -> tuple[LinearGaussianDynamics, str]:
        """The prior's own Gaussian conditioned on [x; u] (the non-adaptive
        model, and the adaptive one's fallback); the previous local model if
        even that is degenerate."""
        try:
            return condition_gaussian(params.mu0, params.Phi / params.n0, self.dx + self.du,
                                      self.forgetting.ridge), tag
        except DegenerateCovarianceError as err:
            if self.model is None:
                raise
            log.warning("prior conditioning failed (%s); keeping the previous local model", err)
            return self.model, "previous-model"

    def _adapted_model(self, params: NIWParams,
                       p: FloatArray | None) -> tuple[LinearGaussianDynamics, str, ForgettingUpdate]:
        """The estimator's step (or, without a transition yet, its posterior):
        the local model, the fallback used and the forgetting rule's output."""
        try:
            if p is None:
                out = self.estimator.posterior(params.Phi, params.mu0, params.m, params.n0)
            else:
                out = self.estimator.step(p, params.Phi, params.mu0, params.m, params.n0)
        except DegenerateCovarianceError as err:
            log.warning("posterior conditioning failed (%s); using the prior alone", err)
            forgetting, fell_back = self.estimator.forgetting
            model, used = self._prior_model(params, "prior-only")
            return model, "forgetting" if fell_back else used, forgetting
        if out.fell_back:
            log.warning("forgetting update failed (a degenerate empirical covariance); beta and N at their "
                        "lower bounds")
        return out.dynamics, "forgetting" if out.fell_back else "", out.forgetting

    def act(self, x: ArrayLike) -> FloatArray:
        """The action for state x (see the class docstring)."""
        x = np.asarray(x, dtype=float)
        if x.shape != (self.dx,):
            raise ValueError(f"x must have shape ({self.dx},), got {x.shape}")
        if not np.all(np.isfinite(x)):
            raise ValueError("x contains NaN or inf")
        t0 = time.perf_counter()
        params = self.prior.evaluate(PriorContext(x=x, u=self.planner.U[0], x_prev=self.x_prev, u_prev=self.u_prev))
        t1 = time.perf_counter()
        if self.adapt:
            p = None if self.x_prev is None or self.u_prev is None else np.concatenate([self.x_prev, self.u_prev, x])
            model, fallback, forgetting = self._adapted_model(params, p)
            beta, N = forgetting.beta, forgetting.N
            rho, err_emp, err_prior = forgetting.rho, forgetting.err_emp, forgetting.err_prior
        else:
            model, fallback = self._prior_model(params)
            beta = N = rho = err_emp = err_prior = float("nan")
        self.model = model
        t2 = time.perf_counter()
        plan, u = self.planner.plan(x, model.Fxu, model.fc)  # one model for the whole horizon
        t3 = time.perf_counter()
        self.x_prev, self.u_prev = x, u
        self.records.append(StepRecord(
            beta=float(beta), N=float(N), rho=float(rho), err_emp=float(err_emp), err_prior=float(err_prior),
            estimator_s=t2 - t1, prior_s=t1 - t0, planner_s=t3 - t2, cost=self.cost.stage(x, u),
            status=plan.status.name, fallback=fallback,
        ))
        return u


__all__ = ["AdaptiveMPC", "StepRecord"]

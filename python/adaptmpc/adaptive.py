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

from adaptmpc.core import (
    ILQR,
    EndEffectorCost,
    LinearGaussianDynamics,
    OnlineNIW,
    adapt_forgetting,
    condition_gaussian,
)
from adaptmpc.exploration import exploration_noise
from adaptmpc.priors import DynamicsPrior, PriorContext

log = logging.getLogger(__name__)

# s of u ~ N(u_plan, s Quu^{-1}). The paper samples every action from this
# distribution ("a small amount of Gaussian noise", so that a jammed object is
# wiggled and the data excite the dynamics); the scale of Quu^{-1} follows
# the cost. On the arm tasks' development seeds (100..131, never the
# evaluation seeds), each episode with its own noise, adapt-linear succeeded
# on 21, 18, 23, 20 of 128 with s = 0, 1e-3, 3e-3, 1e-2: the noise neither
# helps nor hurts much there, so the default keeps the paper's method with
# the best of these. (One noise sequence shared by all episodes gave 40 to
# 69 of 128 depending on the sequence: the first steps, where the model is
# still the prior, decide much of an episode.)
DEFAULT_EXPLORE_SCALE = 3e-3


@dataclass
class StepRecord:
    """What one control step did, for plots and diagnosis."""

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

    Each ``act(x)``: (1) forms p = [x_{t-1}; u_{t-1}; x_t]; (2) folds it into
    the moments with the current beta; (3) evaluates the prior; (4) sets beta
    (for the next update) and N from the two models' prediction errors
    (paper Eq. 5); (5) the NIW MAP posterior; (6) conditions it into
    x' = Fxu [x; u] + fc; (7) runs iLQR warm-started from the previous plan
    shifted by one; (8) returns u ~ N(u_plan, s Quu^{-1}) clipped to the limits.

    Args:
        prior: a :class:`~adaptmpc.priors.DynamicsPrior` over [x; u; x'].
        cost: the task cost (its dx, du fix the sizes).
        horizon, gamma: MPC horizon and discount (15, 0.95).
        eta0, nu0: forgetting hyperparameters (8, 1, the paper's values).
        explore_scale: s of the exploration noise (``DEFAULT_EXPLORE_SCALE``,
            chosen for the arm tasks; 0 gives the deterministic controller).
        seed: seed of the exploration noise, re-applied at every ``reset``.
        u_min, u_max: torque limits.
        max_iter: iLQR iterations per step.
        beta_bounds, n_bounds: clamps of beta and N (see ``adapt_forgetting``).
        beta_init: forgetting factor of the first update.
        n_init: N at the first step, before any transition is seen.
        ridge: added to the diagonal of Sigma_xu,xu when conditioning.
        adapt: False gives the non-adaptive twin: MPC directly under the
            prior's own model at every step (the prior's Gaussian conditioned
            on [x; u]; for a network prior, its linearisation), with no
            online estimator (steps 2, 4 and 5 skipped; beta, N and rho are
            recorded as NaN).
    """

    def __init__(self, prior: DynamicsPrior, cost: EndEffectorCost, *, horizon: int = 15, gamma: float = 0.95,
                 eta0: float = 8.0, nu0: float = 1.0, explore_scale: float = DEFAULT_EXPLORE_SCALE, seed: int | None = None,
                 u_min: np.ndarray | None = None, u_max: np.ndarray | None = None, max_iter: int = 3,
                 beta_bounds: tuple[float, float] = (0.1, 0.99), n_bounds: tuple[float, float] = (0.1, 1e4),
                 beta_init: float = 0.9, n_init: float = 1.0, ridge: float = 1e-6, adapt: bool = True) -> None:
        self.dx, self.du = cost.dx, cost.du
        if prior.dim != 2 * self.dx + self.du:
            raise ValueError(f"prior.dim must be 2 dX + dU = {2 * self.dx + self.du}, got {prior.dim}")
        if not (np.isfinite(explore_scale) and explore_scale >= 0):
            raise ValueError(f"explore_scale must be finite and >= 0, got {explore_scale}")
        if not 0.0 <= beta_init <= 1.0:
            raise ValueError(f"beta_init must be in [0, 1], got {beta_init}")
        if not (np.isfinite(n_init) and n_init >= 0):
            raise ValueError(f"n_init must be finite and >= 0, got {n_init}")
        self.prior, self.cost = prior, cost
        self.horizon, self.eta0, self.nu0 = horizon, eta0, nu0
        self.explore_scale, self.seed = float(explore_scale), seed
        self.beta_bounds, self.n_bounds = beta_bounds, n_bounds
        self.beta_init, self.n_init, self.ridge = beta_init, n_init, ridge
        self.adapt = bool(adapt)
        self.u_min = None if u_min is None else np.asarray(u_min, float)
        self.u_max = None if u_max is None else np.asarray(u_max, float)
        self.solver = ILQR(horizon, self.dx, self.du, u_min=self.u_min, u_max=self.u_max, gamma=gamma, max_iter=max_iter)
        self.reset(np.zeros(self.dx))

    def reset(self, x0: np.ndarray) -> None:
        """Starts an episode from scratch: nothing of an earlier one is kept."""
        mean, cov = self.prior.moments()
        self.estimator = OnlineNIW.from_gaussian(mean, cov)
        self.beta, self.N = self.beta_init, self.n_init
        self.U = np.zeros((self.horizon, self.du))
        self.x_prev: np.ndarray | None = None
        self.u_prev: np.ndarray | None = None
        self.model: LinearGaussianDynamics | None = None
        self.records: list[StepRecord] = []
        self.rng = np.random.default_rng(self.seed)

    def _local_model(self, params, N: float) -> tuple[LinearGaussianDynamics, str]:
        n_in = self.dx + self.du
        try:
            return self.estimator.dynamics(params.Phi, params.mu0, params.m, params.n0, N, n_in, self.ridge), ""
        except ValueError as err:
            log.warning("posterior conditioning failed (%s); using the prior alone", err)
        return self._prior_model(params, "prior-only")

    def _prior_model(self, params, tag: str = "") -> tuple[LinearGaussianDynamics, str]:
        n_in = self.dx + self.du
        try:
            return condition_gaussian(params.mu0, params.Phi / params.n0, n_in, self.ridge), tag
        except ValueError as err:
            if self.model is None:
                raise
            log.warning("prior conditioning failed (%s); keeping the previous local model", err)
            return self.model, "previous-model"

    def act(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if x.shape != (self.dx,):
            raise ValueError(f"x must have shape ({self.dx},), got {x.shape}")
        if not np.all(np.isfinite(x)):
            raise ValueError("x contains NaN or inf")
        t0 = time.perf_counter()
        has_transition = self.adapt and self.x_prev is not None and self.u_prev is not None
        if has_transition:
            self.estimator.update(np.concatenate([self.x_prev, self.u_prev, x]), self.beta)
        t1 = time.perf_counter()
        params = self.prior.evaluate(PriorContext(x=x, u=self.U[0], x_prev=self.x_prev, u_prev=self.u_prev))
        t2 = time.perf_counter()
        rho = err_emp = err_prior = float("nan")
        fallback = ""
        if has_transition:
            try:
                fr = adapt_forgetting(self.estimator.mean, self.estimator.cov, params.mu0, params.Phi, params.n0,
                                      np.concatenate([self.x_prev, self.u_prev]), x, eta0=self.eta0, nu0=self.nu0,
                                      beta_bounds=self.beta_bounds, n_bounds=self.n_bounds, ridge=self.ridge)
                self.beta, self.N, rho, err_emp, err_prior = fr
            except ValueError as err:
                # A degenerate empirical covariance: forget fast and lean on the prior.
                log.warning("forgetting update failed (%s)", err)
                self.beta, self.N, fallback = self.beta_bounds[0], self.n_bounds[0], "forgetting"
        if self.adapt:
            model, used = self._local_model(params, self.N)
        else:
            model, used = self._prior_model(params)
        self.model = model
        fallback = fallback or used
        t3 = time.perf_counter()
        F = np.repeat(model.Fxu[None], self.horizon, axis=0)
        f = np.repeat(model.fc[None], self.horizon, axis=0)
        plan = self.solver.solve(x, F, f, self.cost, self.U)
        u = plan.u[0].copy()
        if self.explore_scale > 0:
            u = u + exploration_noise(plan.Quu[0], self.explore_scale, self.rng)
            if self.u_min is not None:
                u = np.clip(u, self.u_min, self.u_max)
        t4 = time.perf_counter()
        self.U = np.vstack([plan.u[1:], plan.u[-1:]])
        self.x_prev, self.u_prev = x, u
        self.records.append(StepRecord(
            beta=float(self.beta) if self.adapt else float("nan"), N=float(self.N) if self.adapt else float("nan"),
            rho=float(rho), err_emp=float(err_emp), err_prior=float(err_prior),
            estimator_s=t1 - t0 + (t3 - t2), prior_s=t2 - t1, planner_s=t4 - t3, cost=self.cost.stage(x, u),
            status=plan.status.name, fallback=fallback,
        ))
        return u

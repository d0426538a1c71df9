"""Online dynamics adaptation (the paper's Algorithm 1, SPEC section 1):
iLQR model-predictive control under a local linear model re-fitted at every
control step from the newest transitions, under a normal-inverse-Wishart
prior evaluated from a global model of other tasks.

The horizon's dynamics: as published, the one current local model
(Fxu, fc) is used for every step of the horizon (one local model, refitted
at every step; exact when the true dynamics are linear). Our variant
(``time_varying=True``, the method adapt-nn2-tv) plans under a model per
step of the horizon: the prior linearised along the nominal trajectory (the
warm start rolled out from x_t under the current local model), each step's
model shifted by what the posterior has learned at the current step:

    Fxu_k = Fxu + (J_k - J_0),   fc_k = fc + (c_k - c_0),

with J_k, c_k = f_k - J_k [x_k; u_k] the prior's linearisation at step k of
the nominal and J_0, c_0 at the current step. The posterior's correction
(Fxu - J_0, fc - c_0: what the recent data say the prior gets wrong here) is
carried along the plan; the prior supplies how the dynamics change along it.
With a prior whose Jacobian does not vary (a linear model) this is the
single model exactly (tested).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from adaptmpc.controllers.kinematics import KinematicsNotFinite, PointKinematics, StateLayout, kinematic_rows
from adaptmpc._checks import seed as checked_seed
from adaptmpc.controllers.mpc import MPCOptions, RecedingHorizon
from adaptmpc.core import (
    AdaptiveEstimator,
    DegenerateCovarianceError,
    EndEffectorCost,
    FloatArray,
    ForgettingOptions,
    ForgettingUpdate,
    MAX_TUPLE_MAGNITUDE,
    RHO_GUARD,
    LinearGaussianDynamics,
    condition_gaussian,
)
from adaptmpc.priors.base import DynamicsPrior, NIWParams, PriorContext

log = logging.getLogger(__name__)

# The largest |entry| of a state the controller takes: its square must stay
# finite inside the estimator's moments (larger values are a sensor fault,
# not a state).
MAX_MAGNITUDE = MAX_TUPLE_MAGNITUDE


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
        status: the iLQR status name ("NO_MODEL" when nothing was planned).
        fallback: "" or the fallbacks the step used, joined by "+":
            "forgetting" (the rule could not predict: beta and N at their
            lower bounds), "prior-only" (the posterior could not be
            conditioned), "previous-model" (neither could the prior's
            Gaussian), "prior-not-finite" (the prior gave NaN or inf, or a
            Phi / n0 that overflows),
            "guard" (the divergence guard: planned under the prior's model),
            "single-model" (the time-varying variant fell back to one model),
            "no-kinematics" (the nominal, the kinematics along it or the
            derived rows were not finite: the points' rows stay the
            model's),
            "model-not-finite", "no-model" (nothing to plan under: the
            previous plan's next action, or zero torque), "planner-not-finite"
            (the plan overflowed: the same hold), "planner-indefinite" (iLQR
            found no positive-definite Quu: the warm start, without
            exploration).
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
        time_varying: plan under a model per horizon step (see the module
            docstring); the prior must be linearisable along a trajectory
            (a network or GP prior: ``linearize_along``).
        guard: None (as published) or a ratio r > 0: when the local model
            planned under at the previous step predicted the newest state
            more than r times worse (squared error) than the prior did, the
            adapted model is not trusted for this plan: the step plans under
            the prior's own model and records the fallback "guard" (RHO_GUARD
            is added to the prior's error, so an exact prior does not make
            every rounding error a divergence; the guard does not act at a
            step whose forgetting rule fell back, which has no prior error).
        kinematics: None (as published) or the arm's kinematics
            (:class:`~adaptmpc.controllers.kinematics.PointKinematics`, its
            ``layout`` fitting the state): the points' rows of every plan
            step's model are then derived from its joints' rows
            (:func:`~adaptmpc.controllers.kinematics.kinematic_rows`, along
            the nominal rolled out under the plan's models); called once at
            construction (at q = 0) to check what it returns.
    """

    def __init__(self, prior: DynamicsPrior, cost: EndEffectorCost, *, options: MPCOptions = MPCOptions(),
                 forgetting: ForgettingOptions = ForgettingOptions(), u_min: ArrayLike | None = None,
                 u_max: ArrayLike | None = None, seed: int | None = None, adapt: bool = True,
                 time_varying: bool = False, guard: float | None = None,
                 kinematics: PointKinematics | None = None) -> None:
        if not isinstance(forgetting, ForgettingOptions):
            raise TypeError(f"forgetting must be ForgettingOptions, got {type(forgetting).__name__}")
        self.planner = RecedingHorizon(cost, options, u_min, u_max)
        self.dx, self.du = cost.dx, cost.du
        if prior.dim != 2 * self.dx + self.du:
            raise ValueError(f"prior.dim must be 2 dX + dU = {2 * self.dx + self.du}, got {prior.dim}")
        self.prior, self.forgetting = prior, forgetting
        self.seed, self.adapt = checked_seed("seed", seed), bool(adapt)
        if not isinstance(time_varying, bool):
            raise TypeError(f"time_varying must be a bool, got {type(time_varying).__name__}")
        if time_varying and not callable(getattr(prior, "linearize_along", None)):
            raise TypeError(f"time_varying needs a prior that can be linearised along a trajectory "
                            f"(linearize_along: a network or GP prior), got {type(prior).__name__}")
        if guard is not None:
            if isinstance(guard, bool) or not isinstance(guard, (int, float, np.integer, np.floating)) \
                    or not (math.isfinite(guard) and guard > 0):
                raise ValueError(f"guard must be None or a finite number > 0, got {guard!r}")
            guard = float(guard)
            if not self.adapt:
                raise ValueError("guard needs adapt=True: without adaptation the plan is always under the prior's "
                                 "model")
        self.time_varying, self.guard = time_varying, guard
        if kinematics is not None:
            layout = getattr(kinematics, "layout", None)
            if not callable(kinematics) or not isinstance(layout, StateLayout):
                raise TypeError(f"kinematics must be None or a PointKinematics (callable, with a StateLayout "
                                f"'layout'), got {type(kinematics).__name__}")
            try:
                nq, npt = layout.check(self.dx)
                p, J = kinematics(np.zeros(nq))
            except ValueError as err:
                raise ValueError(f"kinematics: {err}") from err
            if np.shape(p) != (npt,) or np.shape(J) != (npt, nq):
                raise ValueError(f"kinematics must return positions ({npt},) and a Jacobian ({npt}, {nq}); got "
                                 f"{np.shape(p)} and {np.shape(J)} at q = 0")
        self.kinematics = kinematics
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
        self.planner.restart(self.seed if seed is None else checked_seed("seed", seed))
        self.x_prev: FloatArray | None = None
        self.u_prev: FloatArray | None = None
        self.model: LinearGaussianDynamics | None = None
        self.records: list[StepRecord] = []

    def _prior_model(self, params: NIWParams, tag: str = "") -> tuple[LinearGaussianDynamics | None, str]:
        """The prior's own Gaussian conditioned on [x; u] (the non-adaptive
        model, and the adaptive one's fallback); the previous local model if
        even that is degenerate; None if there is none."""
        try:
            return condition_gaussian(params.mu0, params.Phi / params.n0, self.dx + self.du,
                                      self.forgetting.ridge), tag
        except DegenerateCovarianceError as err:
            if self.model is None:
                log.warning("prior conditioning failed (%s); there is no earlier local model", err)
                return None, ""
            log.warning("prior conditioning failed (%s); keeping the previous local model", err)
            return self.model, "previous-model"

    def _adapted_model(self, params: NIWParams,
                       p: FloatArray | None) -> tuple[LinearGaussianDynamics | None, str, ForgettingUpdate]:
        """The estimator's step (or, without a transition yet, its posterior):
        the local model, the fallback used and the forgetting rule's output."""
        try:
            if p is None:
                out = self.estimator.posterior(params.Phi, params.mu0, params.m, params.n0)
            else:
                out = self.estimator.step(p, params.Phi, params.mu0, params.m, params.n0)
        except DegenerateCovarianceError as err:
            log.warning("posterior conditioning failed (%s); using the prior alone", err)
            forgetting, fell_back = self.estimator.last_forgetting
            model, used = self._prior_model(params, "prior-only")
            return model, "+".join(t for t in ("forgetting" if fell_back else "", used) if t), forgetting
        if out.fell_back:
            log.warning("forgetting update failed (a degenerate empirical covariance); beta and N at their "
                        "lower bounds")
        return out.dynamics, "forgetting" if out.fell_back else "", out.forgetting

    def _usable(self, params: NIWParams) -> bool:
        """Whether the prior's parameters are finite, Phi / n0 included;
        a ValueError for parameters no prior may return (a bug in the
        prior, not a numerical failure): wrong shapes, n0 or m not a finite
        number > 0. (An asymmetric Phi is refused by the core, also as a
        ValueError.)"""
        d = self.prior.dim
        Phi, mu0 = np.asarray(params.Phi), np.asarray(params.mu0)
        if Phi.shape != (d, d) or mu0.shape != (d,):
            raise ValueError(f"the prior returned Phi of shape {Phi.shape} and mu0 of shape {mu0.shape}, expected "
                             f"({d}, {d}) and ({d},)")
        for name in ("n0", "m"):
            value = getattr(params, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
                    or not (math.isfinite(value) and value > 0):
                raise ValueError(f"the prior returned {name} = {value!r}, expected a finite number > 0")
        peak = float(np.abs(Phi).max())  # NaN and inf propagate
        return math.isfinite(peak / float(params.n0)) and _finite(mu0)

    def _checked_state(self, x: ArrayLike) -> FloatArray:
        arr = np.asarray(x)
        if arr.dtype.kind not in "fiu":
            raise TypeError(f"x must be a real array, got dtype {arr.dtype}")
        state: FloatArray = np.array(arr, dtype=float)  # a copy: the caller may reuse its buffer
        if state.shape != (self.dx,):
            raise ValueError(f"x must have shape ({self.dx},), got {state.shape}")
        if not np.abs(state).max() <= MAX_MAGNITUDE:  # one reduction: NaN and inf fail it too
            if not np.all(np.isfinite(state)):
                raise ValueError("x contains NaN or inf")
            raise ValueError(f"x has entries beyond {MAX_MAGNITUDE:g} in magnitude; no model can use them")
        return state

    def act(self, x: ArrayLike) -> FloatArray:
        """The action for state x (see the class docstring): always finite
        torques within the limits. When no usable model or plan comes out of
        the step (a prior or a model that is not finite, a degenerate
        covariance at the first step, a plan whose rollout overflows), the
        action is the next one of the last usable plan (zero torque at the
        start of an episode), and the fallback is recorded."""
        x = self._checked_state(x)
        t0 = time.perf_counter()
        params = self.prior.evaluate(PriorContext(x=x, u=self.planner.U[0], x_prev=self.x_prev, u_prev=self.u_prev))
        t1 = time.perf_counter()
        nan = float("nan")
        beta = N = rho = err_emp = err_prior = nan
        model: LinearGaussianDynamics | None
        if not self._usable(params):
            log.warning("the prior's NIW parameters are not finite (or Phi / n0 overflows); keeping the previous "
                        "local model")
            model, fallback = self.model, "prior-not-finite"
            if self.adapt:
                beta, N = self.estimator.beta, self.estimator.N
        elif self.adapt:
            p = None if self.x_prev is None or self.u_prev is None else np.concatenate([self.x_prev, self.u_prev, x])
            model, fallback, forgetting = self._adapted_model(params, p)
            beta, N = forgetting.beta, forgetting.N
            rho, err_emp, err_prior = forgetting.rho, forgetting.err_emp, forgetting.err_prior
            if self.guard is not None and p is not None and self.model is not None and math.isfinite(err_prior):
                previous = self.model.Fxu @ p[:self.dx + self.du] + self.model.fc
                if float(np.sum((previous - x) ** 2)) > self.guard * (err_prior + RHO_GUARD):
                    log.info("the local model mispredicted the newest state; planning under the prior's model")
                    model, used = self._prior_model(params, "guard")
                    fallback = "+".join(t for t in (fallback, used) if t)
        else:
            model, fallback = self._prior_model(params)
        tags = [fallback] if fallback else []
        if model is not None and not (_finite(model.Fxu) and _finite(model.fc)):
            log.warning("the local model is not finite; keeping the previous one")
            model = self.model
            tags.append("model-not-finite")
        t2 = time.perf_counter()
        if model is None:
            u, status = self.planner.hold(), "NO_MODEL"
            tags.append("no-model")
        else:
            self.model = model  # finite: a fallback for the steps to come
            F, f = model.Fxu, model.fc  # one model for the whole horizon (the paper's)
            if self.time_varying:
                F, f, along = self._along_plan(x, model)
                if along:
                    tags.append(along)
            if self.kinematics is not None:
                F, f, kin = self._kinematic(x, F, f)
                if kin:
                    tags.append(kin)
            plan, u, planned = self.planner.plan(x, F, f)
            status = plan.status.name
            if planned:
                tags.append(planned)
        fallback = "+".join(tags)
        t3 = time.perf_counter()
        self.x_prev, self.u_prev = x, u
        self.records.append(StepRecord(
            beta=float(beta), N=float(N), rho=float(rho), err_emp=float(err_emp), err_prior=float(err_prior),
            estimator_s=t2 - t1, prior_s=t1 - t0, planner_s=t3 - t2, cost=self.cost.stage(x, u),
            status=status, fallback=fallback,
        ))
        return u.copy()  # the caller's to change: u_prev stays the action taken

    def _along_plan(self, x: FloatArray, model: LinearGaussianDynamics) -> tuple[FloatArray, FloatArray, str]:
        """The time-varying stacks (F (H, dX, dX+dU), f (H, dX)) of the module
        docstring, and "" or the fallback taken ("single-model": the nominal
        or the prior's linearisation along it is not finite, so the one
        model is used for the whole horizon)."""
        U = self.planner.U
        H = U.shape[0]
        X = np.empty((H, self.dx))
        X[0] = x
        Fx, Fu = model.Fxu[:, :self.dx], model.Fxu[:, self.dx:]
        for k in range(H - 1):  # the warm start rolled out under the current model
            X[k + 1] = Fx @ X[k] + Fu @ U[k] + model.fc
        X_prev, U_prev = np.empty_like(X), np.empty_like(U)
        X_prev[0] = x if self.x_prev is None else self.x_prev
        U_prev[0] = 0.0 if self.u_prev is None else self.u_prev
        X_prev[1:], U_prev[1:] = X[:-1], U[:-1]
        if _finite(X):
            fk, J = self.prior.linearize_along(X_prev, U_prev, X, U)  # type: ignore[attr-defined]
            if _finite(fk) and _finite(J):
                xu = np.concatenate([X, U], axis=1)
                c = fk - np.einsum("tij,tj->ti", J, xu)
                F = model.Fxu + (J - J[0])
                f = model.fc + (c - c[0])
                return F, f, ""
        log.warning("the nominal trajectory or the prior along it is not finite; one model for the horizon")
        return model.Fxu, model.fc, "single-model"


    def _kinematic(self, x: FloatArray, F: FloatArray, f: FloatArray) -> tuple[FloatArray, FloatArray, str]:
        """The plan's stacks with the points' rows from the kinematics, and
        "" or the fallback taken ("no-kinematics": the nominal rolled out
        under the plan's models, the kinematics along it or the rows derived
        are not finite; the plan keeps the model's own rows)."""
        assert self.kinematics is not None
        U = self.planner.U
        H = U.shape[0]
        F_in, f_in = F, f
        if F.ndim == 2:  # one model for the horizon: its rows, made per step
            F, f = np.broadcast_to(F, (H, *F.shape)), np.broadcast_to(f, (H, *f.shape))
        X = np.empty((H + 1, self.dx))
        X[0] = x
        with np.errstate(all="ignore"):
            for k in range(H):
                X[k + 1] = F[k, :, :self.dx] @ X[k] + F[k, :, self.dx:] @ U[k] + f[k]
            if _finite(X):
                try:
                    F_out, f_out = kinematic_rows(F, f, X[1:], self.kinematics)
                    if _finite(F_out) and _finite(f_out):
                        return F_out, f_out, ""
                except KinematicsNotFinite:
                    pass
        log.warning("the nominal, the kinematics along it or the rows derived are not finite; the points' rows "
                    "stay the model's")
        return F_in, f_in, "no-kinematics"


def _finite(a: FloatArray) -> bool:
    """All entries finite (about 2 us for a 71 x 71 Phi: cheaper than a
    sum under np.errstate, whose context manager alone costs more)."""
    return bool(np.isfinite(a).all())


__all__ = ["MAX_MAGNITUDE", "AdaptiveMPC", "StepRecord"]

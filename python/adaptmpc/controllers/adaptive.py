"""Online dynamics adaptation (the paper's Algorithm 1): iLQR
model-predictive control under a local linear model re-fitted at every
control step from the newest transitions, under a normal-inverse-Wishart
prior evaluated from a global model of other tasks.

:class:`AdaptiveMPC` takes one frozen options value, :class:`AdaptiveOptions`
(whether it adapts, the forgetting rule, the divergence guard, the horizon
model, the kinematic rows, the planner): a variant of the method is another
value (``dataclasses.replace(options, guard=None)``). The options compose the
stages that turn the step's local model into the plan's models
(:mod:`~adaptmpc.controllers.stages`).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from adaptmpc._checks import boolean, real
from adaptmpc._checks import seed as checked_seed
from adaptmpc.controllers.kinematics import PointKinematics, StateLayout
from adaptmpc.controllers.mpc import MPCOptions, RecedingHorizon
from adaptmpc.controllers.offset_free import InputDisturbance
from adaptmpc.controllers.stages import (
    NO_FALLBACK,
    AlongPlan,
    Fallback,
    FiniteModel,
    Guard,
    KinematicRows,
    OneModel,
    Plan,
    PlanStage,
    StepContext,
)
from adaptmpc.core import (
    MAX_TUPLE_MAGNITUDE,
    AdaptiveEstimator,
    DegenerateCovarianceError,
    EndEffectorCost,
    EstimatorStep,
    FloatArray,
    ForgettingOptions,
    ForgettingUpdate,
    LinearGaussianDynamics,
    condition_gaussian,
)
from adaptmpc.priors.base import DynamicsPrior, LinearisedPrior, NIWParams, PriorContext, niw_from_linearization

log = logging.getLogger(__name__)

# The largest |entry| of a state the controller takes: its square must stay
# finite inside the estimator's moments (larger values are a sensor fault,
# not a state).
MAX_MAGNITUDE = MAX_TUPLE_MAGNITUDE

HORIZON_MODELS = ("one-model", "along-plan")


@dataclass(frozen=True)
class AdaptiveOptions:
    """What an :class:`AdaptiveMPC` does, validated on construction and
    stored as given; the defaults are the paper's method.

    Attributes:
        adapt: False gives the non-adaptive twin: MPC directly under the
            prior's own model at every step (the prior's Gaussian
            conditioned on [x; u]; for a network prior, its linearisation),
            with no online estimator.
        forgetting: the estimator's forgetting rule, its bounds and start.
        guard: None (as published) or the divergence guard's ratio r > 0
            (:class:`~adaptmpc.controllers.stages.Guard`); needs adapt.
        horizon_model: "one-model" (as published: the one local model for
            the whole horizon) or "along-plan" (a model per plan step, the
            prior linearised along the nominal:
            :class:`~adaptmpc.controllers.stages.AlongPlan`; the prior must
            have ``linearize_along``, as the network and GP priors do).
        kinematic_rows: the points' rows of the plan's models from the
            arm's kinematics (:class:`~adaptmpc.controllers.stages.KinematicRows`;
            the controller is then given the kinematics).
        planner: the receding-horizon planner's settings.
        offset_free: None, or the gain in (0, 1] of offset-free MPC's
            input-disturbance estimate
            (:class:`~adaptmpc.controllers.offset_free.InputDisturbance`),
            added to every plan step's affine term (read on the joint
            velocities' rows when the kinematics give the state's layout).
    """

    adapt: bool = True
    forgetting: ForgettingOptions = ForgettingOptions()
    guard: float | None = None
    horizon_model: str = "one-model"
    kinematic_rows: bool = False
    planner: MPCOptions = MPCOptions()
    offset_free: float | None = None

    def __post_init__(self) -> None:
        boolean("adapt", self.adapt)
        boolean("kinematic_rows", self.kinematic_rows)
        if not isinstance(self.forgetting, ForgettingOptions):
            raise TypeError(f"forgetting must be ForgettingOptions, got {type(self.forgetting).__name__}")
        if not isinstance(self.planner, MPCOptions):
            raise TypeError(f"planner must be MPCOptions, got {type(self.planner).__name__}")
        if self.guard is not None:
            guard = real("guard", self.guard)
            if not (math.isfinite(guard) and guard > 0):
                raise ValueError(f"guard must be None or a finite number > 0, got {self.guard!r}")
            if not self.adapt:
                raise ValueError("guard needs adapt=True: without adaptation the plan is always under the prior's "
                                 "model")
            object.__setattr__(self, "guard", guard)
        if self.offset_free is not None:
            gain = real("offset_free", self.offset_free)
            if not (math.isfinite(gain) and 0 < gain <= 1):
                raise ValueError(f"offset_free must be None or a gain in (0, 1], got {self.offset_free!r}")
            object.__setattr__(self, "offset_free", gain)
        if not isinstance(self.horizon_model, str) or self.horizon_model not in HORIZON_MODELS:
            raise ValueError(f"horizon_model must be one of {', '.join(HORIZON_MODELS)}, got {self.horizon_model!r}")
        object.__setattr__(self, "adapt", bool(self.adapt))
        object.__setattr__(self, "kinematic_rows", bool(self.kinematic_rows))

    def model_stages(self) -> tuple[PlanStage, ...]:
        """The stages that may replace the step's local model: the guard (if
        any), then the finiteness check."""
        return (*((Guard(self.guard),) if self.guard is not None else ()), FiniteModel())

    def plan_stages(self, kinematics: PointKinematics | None) -> tuple[PlanStage, ...]:
        """The stages that make the plan's models from the local model: the
        horizon model, then the kinematic rows (if any)."""
        horizon: PlanStage = AlongPlan() if self.horizon_model == "along-plan" else OneModel()
        if not self.kinematic_rows:
            return (horizon,)
        assert kinematics is not None
        return (horizon, KinematicRows(kinematics))


@dataclass
class StepRecord:
    """What one control step did, for plots and diagnosis (the episode
    runner records every field, one list per field).

    Attributes:
        beta, N, rho: the forgetting rule's output (NaN without adaptation,
            rho and the errors NaN at the first step).
        err_emp, err_prior: squared errors of the empirical model's and the
            prior's predictions of the newest state.
        estimator_s, prior_s, plan_models_s, planner_s: seconds spent in
            the estimator (and the stages that may replace its model), the
            prior at the current step, the stages that make the plan's models
            (the prior along the plan, the kinematic rows), and the planner
            (iLQR, with the exploration draw).
        cost: stage cost of the state and the action taken.
        status: the iLQR status name ("NO_MODEL" when nothing was planned).
        fallback: what the step fell back on
            (:class:`~adaptmpc.controllers.stages.Fallback`; none is
            ``Fallback(0)``, whose text is "").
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
    fallback: Fallback = NO_FALLBACK
    plan_models_s: float = 0.0


class AdaptiveMPC:
    """iLQR MPC under online-adapted local dynamics.

    Each ``act(x)``: (1) forms p = [x_{t-1}; u_{t-1}; x_t]; (2) evaluates the
    prior; then, in one call of the C++ :class:`~adaptmpc.core.AdaptiveEstimator`,
    (3) folds p into the moments with the current beta, (4) sets beta (for the
    next update) and N from the two models' prediction errors (paper Eq. 5),
    (5) forms the NIW MAP posterior and (6) conditions it into
    x' = Fxu [x; u] + fc; the options' stages then make the plan's models
    from it; (7) runs iLQR warm-started from the previous plan shifted by
    one; (8) returns u ~ N(u_plan, s Quu^{-1}) clipped to the limits.

    A numerical failure inside a step (a degenerate covariance) is handled:
    the step falls back to the prior's own model, then to the previous local
    model, logs it and records it in ``records[-1].fallback``. Bad
    configuration raises at construction.

    Args:
        prior: a :class:`~adaptmpc.priors.DynamicsPrior` over [x; u; x'].
        cost: the task cost (its dx, du fix the sizes); ``reset`` may give it
            new targets.
        options: what the controller does (:class:`AdaptiveOptions`).
        u_min, u_max: torque limits (both or neither).
        seed: seed of the exploration noise for every ``reset`` that gives none.
        kinematics: the arm's kinematics
            (:class:`~adaptmpc.controllers.kinematics.PointKinematics`, its
            ``layout`` fitting the state), given exactly when
            ``options.kinematic_rows``; called once at construction (at
            q = 0) to check what it returns.
    """

    def __init__(self, prior: DynamicsPrior, cost: EndEffectorCost, options: AdaptiveOptions = AdaptiveOptions(), *,
                 u_min: ArrayLike | None = None, u_max: ArrayLike | None = None, seed: int | None = None,
                 kinematics: PointKinematics | None = None) -> None:
        if not isinstance(options, AdaptiveOptions):
            raise TypeError(_not_options(options))
        self.options = options
        self.planner = RecedingHorizon(cost, options.planner, u_min, u_max)
        self.dx, self.du = cost.dx, cost.du
        if prior.dim != 2 * self.dx + self.du:
            raise ValueError(f"prior.dim must be 2 dX + dU = {2 * self.dx + self.du}, got {prior.dim}")
        self.prior = prior
        self.seed = checked_seed("seed", seed)
        if options.horizon_model == "along-plan" and not callable(getattr(prior, "linearize_along", None)):
            raise TypeError(f"horizon_model 'along-plan' needs a prior that can be linearised along a trajectory "
                            f"(linearize_along: a network or GP prior), got {type(prior).__name__}")
        _check_kinematics(kinematics, options, self.dx)
        self.kinematics = kinematics
        self._model_stages = options.model_stages()
        self._plan_stages = options.plan_stages(kinematics)
        # A linearised prior (network, GP): the estimator builds its NIW
        # parameters in the core, and a model per plan step reuses its
        # linearisation at the step's context for the plan's first step.
        self._linear_prior: LinearisedPrior | None = prior if isinstance(prior, LinearisedPrior) else None
        self.estimator = AdaptiveEstimator(self.dx, self.du, options.forgetting)
        self.disturbance: InputDisturbance | None = None
        if options.offset_free is not None:
            bound = (np.inf if self.planner.u_min is None or self.planner.u_max is None
                     else np.maximum(np.abs(self.planner.u_min), np.abs(self.planner.u_max)))
            rows = kinematics.layout.dq if kinematics is not None else None
            self.disturbance = InputDisturbance(self.du, options.offset_free, bound, rows)
        self.reset(np.zeros(self.dx))

    @property
    def cost(self) -> EndEffectorCost:
        return self.planner.cost

    @property
    def forgetting(self) -> ForgettingOptions:
        """The forgetting rule in force (``options.forgetting``)."""
        return self.options.forgetting

    @property
    def adapt(self) -> bool:
        """Whether the model adapts online (``options.adapt``)."""
        return self.options.adapt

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
        self._applied: tuple[FloatArray, FloatArray] | None = None  # the last plan's first model
        if self.disturbance is not None:
            self.disturbance.reset()

    def _prior_model(self, params: NIWParams,
                     tag: Fallback = NO_FALLBACK) -> tuple[LinearGaussianDynamics | None, Fallback]:
        """The prior's own Gaussian conditioned on [x; u] (the non-adaptive
        model, and the adaptive one's fallback, recorded as ``tag``); the
        previous local model if even that is degenerate; None if there is
        none."""
        try:
            return condition_gaussian(params.mu0, params.Phi / params.n0, self.dx + self.du,
                                      self.forgetting.ridge), tag
        except DegenerateCovarianceError as err:
            if self.model is None:
                log.warning("prior conditioning failed (%s); there is no earlier local model", err)
                return None, NO_FALLBACK
            log.warning("prior conditioning failed (%s); keeping the previous local model", err)
            return self.model, Fallback.PREVIOUS_MODEL

    def _estimate(self, context: PriorContext, p: FloatArray | None, lin: tuple[FloatArray, FloatArray] | None,
                  niw: Callable[[], NIWParams]) -> EstimatorStep | None:
        """The estimator's step (or, without a transition yet, its posterior)
        under the prior at this step: a linearised prior's (f, J), its NIW
        parameters built in the core (None when they overflow, nothing
        stepped); any other prior's NIW parameters."""
        est = self.estimator
        if lin is not None:
            lp = self._linear_prior
            assert lp is not None
            (f, J), x, u = lin, context.x, context.u
            if p is None:
                return est.posterior_linearized(x, u, f, J, lp.alpha, lp.S_res, lp.m, lp.n0)
            return est.step_linearized(p, x, u, f, J, lp.alpha, lp.S_res, lp.m, lp.n0)
        params = niw()
        if p is None:
            return est.posterior(params.Phi, params.mu0, params.m, params.n0)
        return est.step(p, params.Phi, params.mu0, params.m, params.n0)

    def _adapted_model(self, context: PriorContext, p: FloatArray | None, lin: tuple[FloatArray, FloatArray] | None,
                       niw: Callable[[], NIWParams]
                       ) -> tuple[LinearGaussianDynamics | None, Fallback, ForgettingUpdate] | None:
        """:meth:`_estimate`'s local model, the fallback taken and the
        forgetting rule's output; None when the prior's parameters overflow."""
        try:
            out = self._estimate(context, p, lin, niw)
        except DegenerateCovarianceError as err:
            log.warning("posterior conditioning failed (%s); using the prior alone", err)
            forgetting, fell_back = self.estimator.last_forgetting
            model, used = self._prior_model(niw(), Fallback.PRIOR_ONLY)
            return model, (Fallback.FORGETTING if fell_back else NO_FALLBACK) | used, forgetting
        if out is None:
            return None
        if out.fell_back:
            log.warning("forgetting update failed (a degenerate empirical covariance); beta and N at their "
                        "lower bounds")
        return out.dynamics, Fallback.FORGETTING if out.fell_back else NO_FALLBACK, out.forgetting

    def _usable(self, params: NIWParams) -> bool:
        """Whether the prior's parameters are finite, Phi / n0 included;
        a ValueError for parameters no prior may return (a bug in the
        prior, not a numerical failure): wrong shapes, n0 or m not a finite
        number > 0. (An asymmetric Phi is refused by the core, also as a
        ValueError.)"""
        d = self.prior.dim
        Phi, mu0 = np.asarray(params.Phi), np.asarray(params.mu0)
        if Phi.shape != (d, d) or mu0.shape != (d,):
            raise ValueError(f"the prior ({type(self.prior).__name__}) returned Phi of shape {Phi.shape} and mu0 of "
                             f"shape {mu0.shape}, expected ({d}, {d}) and ({d},)")
        for name in ("n0", "m"):
            value = getattr(params, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
                    or not (math.isfinite(value) and value > 0):
                raise ValueError(f"the prior ({type(self.prior).__name__}) returned {name} = {value!r}, expected a "
                                 "finite number > 0")
        peak = float(np.abs(Phi).max())  # NaN and inf propagate
        return math.isfinite(peak / float(params.n0)) and bool(np.isfinite(mu0).all())

    def _with_disturbance(self, x: FloatArray, F: FloatArray, f: FloatArray) -> FloatArray:
        """Offset-free MPC: the estimate updated with the residual of the
        model the last plan applied, then added to every plan step's affine
        term; the first step's model (bias included) kept for the next."""
        est = self.disturbance
        assert est is not None
        if self._applied is not None and self.x_prev is not None and self.u_prev is not None:
            est.update(self.x_prev, self.u_prev, x, *self._applied)
        f = est.shift(F, f)
        self._applied = (F[0], f[0]) if F.ndim == 3 else (F, f)
        return f

    def _checked_linearization(self, lin: object) -> tuple[FloatArray, FloatArray]:
        """The prior's (f, J) as float arrays; a ValueError naming the prior
        when it returns anything but f of shape (dX,) and J of shape
        (dX, dX + dU) (a bug in the prior, not a numerical failure)."""
        name = type(self.prior).__name__
        if not isinstance(lin, tuple) or len(lin) != 2:
            raise ValueError(f"{name}.linearize must return a pair (f, J), got {type(lin).__name__}")
        f, J = (np.asarray(a) for a in lin)
        if f.dtype.kind not in "fiu" or J.dtype.kind not in "fiu":
            raise ValueError(f"{name}.linearize must return real arrays, got dtypes {f.dtype} and {J.dtype}")
        if f.shape != (self.dx,) or J.shape != (self.dx, self.dx + self.du):
            raise ValueError(f"{name}.linearize returned f of shape {f.shape} and J of shape {J.shape}, expected "
                             f"({self.dx},) and ({self.dx}, {self.dx + self.du})")
        return np.asarray(f, dtype=float), np.asarray(J, dtype=float)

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
        context = PriorContext(x=x, u=self.planner.U[0], x_prev=self.x_prev, u_prev=self.u_prev)
        lin: tuple[FloatArray, FloatArray] | None = None
        params: NIWParams | None = None
        if self._linear_prior is not None:
            # A linearised prior (network, GP): its (f, J) here; its NIW parameters
            # are built in the core by the estimator, in NumPy only where a
            # fallback needs them.
            lin = self._checked_linearization(self._linear_prior.linearize(context))
            usable = bool(np.isfinite(lin[0]).all() and np.isfinite(lin[1]).all())
        else:
            params = self.prior.evaluate(context)
            usable = self._usable(params)
        t1 = time.perf_counter()
        cache: list[NIWParams] = []

        def niw() -> NIWParams:
            """The prior's NIW parameters at this step (built once, when needed)."""
            if params is not None:
                return params
            if not cache:
                assert lin is not None and self._linear_prior is not None
                lp = self._linear_prior
                cache.append(niw_from_linearization(x, context.u, lin[0], lin[1], lp.alpha, lp.S_res, lp.n0, lp.m))
            return cache[0]

        nan = float("nan")
        beta = N = rho = err_emp = err_prior = nan
        model: LinearGaussianDynamics | None
        out = None
        if usable and self.options.adapt:
            p = None if self.x_prev is None or self.u_prev is None else np.concatenate([self.x_prev, self.u_prev, x])
            out = self._adapted_model(context, p, lin, niw)
            usable = out is not None  # None: the linearised prior's parameters overflow
        elif usable and lin is not None:
            usable = self._usable(niw())  # the twin conditions the prior's Gaussian itself
        if not usable:
            log.warning("the prior's NIW parameters are not finite (or Phi / n0 overflows); keeping the previous "
                        "local model")
            model, fallback = self.model, Fallback.PRIOR_NOT_FINITE
            if self.options.adapt:
                beta, N = self.estimator.beta, self.estimator.N
        elif self.options.adapt:
            assert out is not None
            model, fallback, forgetting = out
            beta, N = forgetting.beta, forgetting.N
            rho, err_emp, err_prior = forgetting.rho, forgetting.err_emp, forgetting.err_prior
        else:
            model, fallback = self._prior_model(niw())
        step = StepContext(x=x, U=self.planner.U, x_prev=self.x_prev, u_prev=self.u_prev, err_prior=err_prior,
                           previous_model=self.model, prior=self.prior,
                           prior_model=lambda tag: self._prior_model(niw(), tag), linearization=lin)
        plan = Plan(model, fallback=fallback)
        for stage in self._model_stages:
            plan = stage(step, plan)
        t2 = t_models = time.perf_counter()
        if plan.model is None:
            u, status = self.planner.hold(), "NO_MODEL"
            fallback = plan.fallback | Fallback.NO_MODEL
        else:
            self.model = plan.model  # finite: a fallback for the steps to come
            for stage in self._plan_stages:
                plan = stage(step, plan)
            t_models = time.perf_counter()
            assert plan.F is not None and plan.f is not None
            F, f = plan.F, plan.f
            if self.disturbance is not None:
                f = self._with_disturbance(x, F, f)
            result, u, planned = self.planner.plan(x, F, f)
            status, fallback = result.status.name, plan.fallback | planned
        t3 = time.perf_counter()
        self.x_prev, self.u_prev = x, u
        self.records.append(StepRecord(
            beta=float(beta), N=float(N), rho=float(rho), err_emp=float(err_emp), err_prior=float(err_prior),
            estimator_s=t2 - t1, prior_s=t1 - t0, planner_s=t3 - t_models, cost=self.cost.stage(x, u),
            status=status, fallback=fallback, plan_models_s=t_models - t2,
        ))
        return u.copy()  # the caller's to change: u_prev stays the action taken


def _not_options(options: object) -> str:
    hint = " (the planner's MPCOptions go in AdaptiveOptions(planner=...))" if isinstance(options, MPCOptions) else ""
    return f"options must be AdaptiveOptions, got {type(options).__name__}{hint}"


def _check_kinematics(kinematics: PointKinematics | None, options: AdaptiveOptions, dx: int) -> None:
    """Kinematics given exactly when the options ask for the kinematic rows,
    with a layout that fits the state and the shapes it promises."""
    if kinematics is None:
        if options.kinematic_rows:
            raise ValueError("options.kinematic_rows needs the arm's kinematics (kinematics=...)")
        return
    if not options.kinematic_rows:
        raise ValueError("kinematics given but options.kinematic_rows is False: say which is meant")
    layout = getattr(kinematics, "layout", None)
    if not callable(kinematics) or not isinstance(layout, StateLayout):
        raise TypeError(f"kinematics must be None or a PointKinematics (callable, with a StateLayout "
                        f"'layout'), got {type(kinematics).__name__}")
    try:
        nq, npt = layout.check(dx)
        p, J = kinematics(np.zeros(nq))
    except ValueError as err:
        raise ValueError(f"kinematics: {err}") from err
    if np.shape(p) != (npt,) or np.shape(J) != (npt, nq):
        raise ValueError(f"kinematics must return positions ({npt},) and a Jacobian ({npt}, {nq}); got "
                         f"{np.shape(p)} and {np.shape(J)} at q = 0")


__all__ = ["HORIZON_MODELS", "MAX_MAGNITUDE", "AdaptiveMPC", "AdaptiveOptions", "StepRecord"]

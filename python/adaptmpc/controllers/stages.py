"""The stages that turn one control step's local model into the models the
plan is made under, each a small part with one interface
(:class:`PlanStage`: a :class:`Plan` in, a :class:`Plan` out), composed in a
list by :class:`~adaptmpc.controllers.adaptive.AdaptiveOptions`, and the
fallbacks a step can take (:class:`Fallback`).

- :class:`Guard` (the divergence guard): when the model planned under at the
  previous step predicted the newest state much worse than the prior did,
  plan under the prior's own model instead.
- :class:`FiniteModel`: a model that is not finite is replaced by the
  previous step's (always in the list).
- :class:`OneModel` (as published): the one local model at every step of
  the horizon.
- :class:`AlongPlan`: a model per plan step, the prior linearised along the
  nominal and shifted by what the posterior learned at the current step::

      Fxu_k = Fxu + (J_k - J_0),   fc_k = fc + (c_k - c_0)

  with J_k, c_k = f_k - J_k [x_k; u_k] the prior's linearisation at step k
  of the nominal (the warm start rolled out from x_t under the current
  model) and J_0, c_0 at the current step: the posterior's correction is
  carried along the plan, the prior supplies how the dynamics change along
  it. With a prior whose Jacobian does not vary it is :class:`OneModel`.
- :class:`KinematicRows`: the points' rows of every plan step's model from
  the arm's kinematics (:func:`~adaptmpc.controllers.kinematics.kinematic_rows`).

A new stage is one class here and one field of the options.
"""

from __future__ import annotations

import enum
import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from adaptmpc.controllers.kinematics import KinematicsNotFinite, PointKinematics, kinematic_rows
from adaptmpc.core import RHO_GUARD, FloatArray, LinearGaussianDynamics
from adaptmpc.core.plan import rollout, shift_along

log = logging.getLogger(__name__)


class Fallback(enum.Flag):
    """What a control step fell back on (none: ``Fallback(0)``). Its text,
    ``str(flag)``, joins the members' names with "+" in this order, as the
    episode records hold them."""

    FORGETTING = enum.auto()  # the rule could not predict: beta and N at their lower bounds
    PRIOR_ONLY = enum.auto()  # the posterior could not be conditioned: the prior's own model
    PREVIOUS_MODEL = enum.auto()  # neither could the prior's Gaussian: the previous step's model
    PRIOR_NOT_FINITE = enum.auto()  # the prior gave NaN or inf (or a Phi / n0 that overflows)
    GUARD = enum.auto()  # the divergence guard: planned under the prior's model
    MODEL_NOT_FINITE = enum.auto()  # the local model was not finite: the previous one
    NO_MODEL = enum.auto()  # nothing to plan under: the previous plan's next action (or zero)
    SINGLE_MODEL = enum.auto()  # the nominal or the prior along it was not finite: one model
    NO_KINEMATICS = enum.auto()  # the kinematic rows were not finite: the model's own rows
    PLANNER_NOT_FINITE = enum.auto()  # the plan overflowed: the previous plan's next action
    PLANNER_INDEFINITE = enum.auto()  # iLQR found no positive-definite Quu: the warm start

    def __str__(self) -> str:
        return "+".join(m.name.lower().replace("_", "-") for m in type(self) if m in self and m.name)


NO_FALLBACK = Fallback(0)


@dataclass(frozen=True)
class StepContext:
    """What a stage may read of the step: the state and the warm start, the
    newest transition (None at an episode's first step), the prior's squared
    error predicting the newest state (NaN when not measured), the previous
    step's model, the prior, and the prior's own model for this step
    (``prior_model(fallback)``: the model and the fallback taken, the
    previous model when even the prior's Gaussian is degenerate)."""

    x: FloatArray
    U: FloatArray
    x_prev: FloatArray | None
    u_prev: FloatArray | None
    err_prior: float
    previous_model: LinearGaussianDynamics | None
    prior: object
    prior_model: Callable[[Fallback], tuple[LinearGaussianDynamics | None, Fallback]]
    linearization: tuple[FloatArray, FloatArray] | None = None


@dataclass(frozen=True)
class Plan:
    """The step's local model and the models the plan is made under: one
    (F (dX, dX+dU), f (dX,)) or a stack per plan step (F (H, dX, dX+dU), f
    (H, dX)); None while there is no model. ``fallback`` gathers what the
    step fell back on so far."""

    model: LinearGaussianDynamics | None
    F: FloatArray | None = None
    f: FloatArray | None = None
    fallback: Fallback = NO_FALLBACK


class PlanStage(Protocol):
    """One stage: the plan so far in, the plan after the stage out."""

    def __call__(self, step: StepContext, plan: Plan) -> Plan: ...


def _finite(a: FloatArray) -> bool:
    """All entries finite (about 2 us for a 71 x 71 Phi: cheaper than a
    sum under np.errstate, whose context manager alone costs more)."""
    return bool(np.isfinite(a).all())


@dataclass(frozen=True)
class Guard:
    """The divergence guard with ratio r > 0: when the previous step's model
    predicted the newest state more than r times worse (squared error) than
    the prior did, this step plans under the prior's own model (RHO_GUARD is
    added to the prior's error, so that an exact prior does not make every
    rounding error a divergence; no action where the prior's error was not
    measured, as when the forgetting rule fell back)."""

    ratio: float

    def __call__(self, step: StepContext, plan: Plan) -> Plan:
        if step.x_prev is None or step.u_prev is None or step.previous_model is None \
                or not np.isfinite(step.err_prior):
            return plan
        previous = step.previous_model
        xu = np.concatenate([step.x_prev, step.u_prev])
        predicted = previous.Fxu @ xu + previous.fc
        if float(np.sum((predicted - step.x) ** 2)) <= self.ratio * (step.err_prior + RHO_GUARD):
            return plan
        log.info("the local model mispredicted the newest state; planning under the prior's model")
        model, used = step.prior_model(Fallback.GUARD)
        return Plan(model, plan.F, plan.f, plan.fallback | used)


@dataclass(frozen=True)
class FiniteModel:
    """A local model that is not finite gives way to the previous step's."""

    def __call__(self, step: StepContext, plan: Plan) -> Plan:
        model = plan.model
        if model is None or (_finite(model.Fxu) and _finite(model.fc)):
            return plan
        log.warning("the local model is not finite; keeping the previous one")
        return Plan(step.previous_model, plan.F, plan.f, plan.fallback | Fallback.MODEL_NOT_FINITE)


@dataclass(frozen=True)
class OneModel:
    """The published horizon model: the one local model at every step."""

    def __call__(self, step: StepContext, plan: Plan) -> Plan:
        if plan.model is None:
            return plan
        return Plan(plan.model, plan.model.Fxu, plan.model.fc, plan.fallback)


@dataclass(frozen=True)
class AlongPlan:
    """A model per plan step (see the module docstring); the prior must be
    linearisable along a trajectory (``linearize_along``: a network or GP
    prior). When the nominal or the prior along it is not finite, the one
    model for the whole horizon (fallback SINGLE_MODEL)."""

    def __call__(self, step: StepContext, plan: Plan) -> Plan:
        model = plan.model
        if model is None:
            return plan
        x, U = step.x, step.U
        H = U.shape[0]
        fast = getattr(step.prior, "models_along", None)
        if fast is not None and step.linearization is not None:  # the network prior: one call of the core
            models = fast(x, U, model.Fxu, model.fc, step.linearization)
            if models is not None:
                return Plan(model, models[0], models[1], plan.fallback)
            log.warning("the nominal trajectory or the prior along it is not finite; one model for the horizon")
            return Plan(model, model.Fxu, model.fc, plan.fallback | Fallback.SINGLE_MODEL)
        # The warm start rolled out under the current model: the nominal.
        nominal = rollout(x, model.Fxu, model.fc, U[:H - 1])
        if nominal is not None:
            X = nominal
            X_prev, U_prev = np.empty_like(X), np.empty_like(U)
            X_prev[0] = x if step.x_prev is None else step.x_prev
            U_prev[0] = 0.0 if step.u_prev is None else step.u_prev
            X_prev[1:], U_prev[1:] = X[:-1], U[:-1]
            if step.linearization is not None:
                # The first context is the step's own: the prior's linearisation there is reused.
                f0, J0 = step.linearization
                rest = step.prior.linearize_along(X_prev[1:], U_prev[1:], X[1:], U[1:])  # type: ignore[attr-defined]
                fk, J = np.concatenate([f0[None], rest[0]]), np.concatenate([J0[None], rest[1]])
            else:
                fk, J = step.prior.linearize_along(X_prev, U_prev, X, U)  # type: ignore[attr-defined]
            models = shift_along(model.Fxu, model.fc, fk, J, X, U) if _finite(fk) and _finite(J) else None
            if models is not None:
                return Plan(model, models[0], models[1], plan.fallback)
        log.warning("the nominal trajectory or the prior along it is not finite; one model for the horizon")
        return Plan(model, model.Fxu, model.fc, plan.fallback | Fallback.SINGLE_MODEL)


@dataclass(frozen=True)
class KinematicRows:
    """The points' rows of every plan step's model from ``kinematics``,
    along the nominal rolled out under the plan's models; when the nominal,
    the kinematics along it or the rows derived are not finite, the plan
    keeps the model's own rows (fallback NO_KINEMATICS)."""

    kinematics: PointKinematics

    def __call__(self, step: StepContext, plan: Plan) -> Plan:
        F, f = plan.F, plan.f
        if F is None or f is None:
            return plan
        U = step.U
        H = U.shape[0]
        nominal = rollout(step.x, F, f, U)
        if nominal is not None:
            if F.ndim == 2:  # one model for the horizon: its rows, made per step
                F, f = np.broadcast_to(F, (H, *F.shape)), np.broadcast_to(f, (H, *f.shape))
            try:
                F_out, f_out = kinematic_rows(F, f, nominal[1:], self.kinematics)
                if _finite(F_out) and _finite(f_out):
                    return Plan(plan.model, F_out, f_out, plan.fallback)
            except KinematicsNotFinite:
                pass
        log.warning("the nominal, the kinematics along it or the rows derived are not finite; the points' rows "
                    "stay the model's")
        return Plan(plan.model, plan.F, plan.f, plan.fallback | Fallback.NO_KINEMATICS)


__all__ = ["NO_FALLBACK", "AlongPlan", "Fallback", "FiniteModel", "Guard", "KinematicRows", "OneModel", "Plan",
           "PlanStage", "StepContext"]

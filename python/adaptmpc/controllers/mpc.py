"""The receding-horizon part that every model-predictive controller here
shares (steps 7-8 of the control loop in docs/method.md): one iLQR solver
sized once, warm-started at every step from the previous plan shifted by
one, the action drawn from u ~ N(u_plan, s Quu^{-1}) and clipped to the torque limits, and the options
that set it (:class:`MPCOptions`). The controllers differ only in where the
local dynamics come from (:mod:`~adaptmpc.controllers.adaptive`,
:mod:`~adaptmpc.controllers.oracle`).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from adaptmpc._checks import positive_int, real
from adaptmpc.controllers.stages import NO_FALLBACK, Fallback
from adaptmpc.core import ILQR, EndEffectorCost, FloatArray, ILQRStatus
from adaptmpc.core.ilqr import PlanStep, exploration_draw

log = logging.getLogger(__name__)

# s of u ~ N(u_plan, s Quu^{-1}). The paper samples every action from this
# distribution ("a small amount of Gaussian noise", so that a jammed object is
# wiggled and the data excite the dynamics); the scale of Quu^{-1} follows
# the cost. The noise neither helps nor hurts much on the arm's development
# seeds, so the default is the best of the scales measured there
# (docs/notebook.md, 2026-12-17: figures that lived in the comments).
DEFAULT_EXPLORE_SCALE = 3e-3


@dataclass(frozen=True)
class MPCOptions:
    """Settings of the receding-horizon planner, validated on construction.

    Attributes:
        horizon: H, the number of planned controls (the paper's 15).
        gamma: discount of the objective, in (0, 1] (0.95).
        max_iter: iLQR iterations per control step, warm-started (3).
        explore_scale: s of the exploration noise u ~ N(u_plan, s Quu^{-1})
            (``DEFAULT_EXPLORE_SCALE``, chosen for the arm tasks on
            development seeds; 0 gives the deterministic controller).
    """

    horizon: int = 15
    gamma: float = 0.95
    max_iter: int = 3
    explore_scale: float = DEFAULT_EXPLORE_SCALE

    def __post_init__(self) -> None:
        # Checked, then stored as plain int and float (NumPy scalars included).
        horizon, max_iter = positive_int("horizon", self.horizon), positive_int("max_iter", self.max_iter)
        gamma = real("gamma", self.gamma)
        if not 0.0 < gamma <= 1.0:
            raise ValueError(f"gamma must be in (0, 1], got {self.gamma!r}")
        scale = real("explore_scale", self.explore_scale)
        if not (math.isfinite(scale) and scale >= 0.0):
            raise ValueError(f"explore_scale must be finite and >= 0, got {self.explore_scale!r}")
        for name, value in (("horizon", horizon), ("max_iter", max_iter), ("gamma", gamma),
                            ("explore_scale", scale)):
            object.__setattr__(self, name, value)


def exploration_noise(Quu: FloatArray, scale: float, rng: np.random.Generator) -> FloatArray:
    """A draw from N(0, scale Quu^{-1}). When the solver could not give a
    positive-definite Quu (a failed plan), its eigenvalues are floored at
    1e-6 of the largest (or 1 if all vanish) and the event is logged, so a
    numerical failure never stops the control loop."""
    z = rng.standard_normal(Quu.shape[0])
    noise = exploration_draw(Quu, z, scale)  # by Cholesky, in the core
    if noise is None:
        w, V = np.linalg.eigh(0.5 * (Quu + Quu.T))
        top = float(np.max(w)) if np.max(w) > 0 else 1.0
        w = np.maximum(w, 1e-6 * top)
        log.warning("Quu not positive definite; exploration uses its floored eigenvalues")
        noise = np.sqrt(scale) * (V @ (z / np.sqrt(w)))
    return noise


def torque_limits(du: int, u_min: ArrayLike | None, u_max: ArrayLike | None) -> tuple[FloatArray | None, FloatArray | None]:
    """Checked (u_min, u_max): both None, or finite (dU,) vectors with u_min < u_max."""
    if (u_min is None) != (u_max is None):
        raise ValueError("u_min and u_max must be given together")
    if u_min is None or u_max is None:
        return None, None
    lo, hi = np.array(u_min, dtype=float), np.array(u_max, dtype=float)
    for name, v in (("u_min", lo), ("u_max", hi)):
        if v.shape != (du,):
            raise ValueError(f"{name} must have shape ({du},), got {v.shape}")
        if not np.all(np.isfinite(v)):
            raise ValueError(f"{name} contains NaN or inf")
    if not np.all(lo < hi):
        raise ValueError("u_min must be < u_max in every coordinate")
    return lo, hi


class RecedingHorizon:
    """The planner and the warm start of one controller.

    ``plan(x, F, f)`` runs iLQR from x under the dynamics stacks (F, f),
    warm-started from the previous plan shifted by one step, and returns the
    plan and the action to apply: the plan's first control, plus exploration
    noise N(0, s Quu^{-1}) drawn from the episode's generator, clipped to
    the limits. ``restart(seed)`` begins an episode: a zero warm start and a
    new generator.

    Args:
        cost: the task cost (its dx, du fix the sizes).
        options: horizon, discount, iterations, exploration.
        u_min, u_max: torque limits (both or neither).
    """

    def __init__(self, cost: EndEffectorCost, options: MPCOptions, u_min: ArrayLike | None = None,
                 u_max: ArrayLike | None = None) -> None:
        if not isinstance(cost, EndEffectorCost):
            raise TypeError(f"cost must be an EndEffectorCost, got {type(cost).__name__}")
        if not isinstance(options, MPCOptions):
            raise TypeError(f"options must be MPCOptions, got {type(options).__name__}")
        self.cost, self.options = cost, options
        self.dx, self.du = cost.dx, cost.du
        self.u_min, self.u_max = torque_limits(self.du, u_min, u_max)
        self.solver = ILQR(options.horizon, self.dx, self.du, u_min=self.u_min, u_max=self.u_max,
                           gamma=options.gamma, max_iter=options.max_iter)
        self.U: FloatArray = np.zeros((options.horizon, self.du))
        self.rng = np.random.default_rng(0)

    def restart(self, seed: int | None) -> None:
        """A new episode: zero warm start, exploration noise from ``seed``."""
        self.U = np.zeros((self.options.horizon, self.du))
        self.rng = np.random.default_rng(seed)

    def plan(self, x: FloatArray, F: FloatArray, f: FloatArray) -> tuple[PlanStep, FloatArray, Fallback]:
        """The plan from x under (F, f) (a (T, dX, dX+dU) stack, or one model
        for every step, as :meth:`~adaptmpc.core.ILQR.solve` takes them), the
        action to apply now, and the fallback taken: none; PLANNER_NOT_FINITE
        when the plan is not finite (the model overflowed its rollout), with
        the :meth:`hold` action, the plan not kept as the warm start; or
        PLANNER_INDEFINITE when no backward pass found a positive-definite
        Quu (the warm start rolled out, without exploration)."""
        result = self.solver.solve_step(x, F, f, self.cost, self.U)
        if result.status is ILQRStatus.NON_FINITE or not np.all(np.isfinite(result.u)):
            log.warning("the plan is not finite (status %s); holding the previous plan's next action",
                        result.status.name)
            return result, self.hold(), Fallback.PLANNER_NOT_FINITE
        u: FloatArray = result.u[0].copy()
        if result.status is ILQRStatus.NOT_POSITIVE_DEFINITE:
            # No backward pass succeeded: the plan is the warm start rolled out,
            # and Quu (the cost's R) says nothing about the local problem, so no
            # exploration is drawn from it.
            log.warning("iLQR found no positive-definite Quu; applying the warm start without exploration")
            self.U = np.vstack([result.u[1:], result.u[-1:]])
            return result, u, Fallback.PLANNER_INDEFINITE
        if self.options.explore_scale > 0 and np.all(np.isfinite(result.Quu0)):
            noise = exploration_noise(result.Quu0, self.options.explore_scale, self.rng)
            if np.all(np.isfinite(noise)):  # a Quu with subnormal eigenvalues can overflow the draw
                u = u + noise
            else:
                log.warning("the exploration noise is not finite (Quu nearly singular); none added")
            if self.u_min is not None:
                u = np.clip(u, self.u_min, self.u_max)
        self.U = np.vstack([result.u[1:], result.u[-1:]])
        return result, u, NO_FALLBACK

    def hold(self) -> FloatArray:
        """The action when there is no usable plan: the next action of the
        last plan that was (the warm start, always finite and within the
        limits; zero torque at the start of an episode), the warm start then
        shifted by one as if that plan were followed."""
        u: FloatArray = self.U[0].copy()
        self.U = np.vstack([self.U[1:], self.U[-1:]])
        return u


__all__ = ["DEFAULT_EXPLORE_SCALE", "MPCOptions", "RecedingHorizon", "exploration_noise",
           "torque_limits"]

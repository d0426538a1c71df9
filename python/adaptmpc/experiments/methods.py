"""The registry of the methods a user runs (``METHODS``): the paper's
(its Table I's five rows and its physical robot's GP row), ours (the shipped
variant and its non-adaptive twin) and the references (the oracle, zero
torque). Each entry says what the method is: its prior, its controller's
options (:class:`~adaptmpc.controllers.AdaptiveOptions`), its label, the
paper's figures, and the old ids it answered to (aliases, so that records
written under them resume).

Variants and ablations are not here: they are options values in a TOML file
of named variants (:mod:`~adaptmpc.experiments.variants`; the project's own
in ``bench/research/variants.toml``), which ``adaptmpc eval/table
--variants FILE`` and the research scripts load beside the registry.

Importing this module imports neither MuJoCo nor torch: the controllers and
priors are built on demand.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from adaptmpc.controllers.adaptive import AdaptiveOptions, _not_options
from adaptmpc.controllers.base import Controller, ZeroController
from adaptmpc.core import EndEffectorCost, FloatArray, ForgettingOptions
from adaptmpc.experiments.prior_cache import FITTED_PRIORS, PRIOR_KINDS, check_network_fits, load_prior, prior_task
from adaptmpc.priors.network import NetworkPrior

if TYPE_CHECKING:
    from adaptmpc.controllers.adaptive import AdaptiveMPC
    from adaptmpc.envs.env import ArmTaskEnv
    from adaptmpc.priors.base import DynamicsPrior

# The forgetting rule of our methods: the paper's Eq. 5 with honest one-step
# predictions (order "predict-first": the moments predict x_t before they
# have seen it; the paper's order lets them predict a transition they have
# just absorbed, so rho is biased low), beta at least 0.5 (honest moments of
# a short window lose to the prior, and without a floor the window collapses)
# and eta0 = 0.25 (the paper's 8 was set for its in-sample rho, about a
# thousand times smaller than the honest one; with it beta sat at the floor
# whatever happened). Chosen on development seeds: docs/notebook.md,
# 2026-12-14 and 2026-12-15.
HONEST_FORGETTING = ForgettingOptions(order="predict-first", beta_bounds=(0.5, 0.99), eta0=0.25)

# The shipped variant: network #2 adapted online under the honest rule with
# the divergence guard (ratio 3), a model per plan step from the prior
# linearised along the plan, the points' rows from the arm's kinematics.
OURS = AdaptiveOptions(forgetting=HONEST_FORGETTING, guard=3.0, horizon_model="along-plan", kinematic_rows=True)
# Its non-adaptive twin: the same plan's models, from the prior alone.
OURS_TWIN = AdaptiveOptions(adapt=False, horizon_model="along-plan", kinematic_rows=True)
# Offset-free MPC, the peer for dynamics the prior cannot know: the twin with
# an input-disturbance estimate integrated from its model's residual on the
# joint velocities (adaptmpc.controllers.offset_free). The gain was chosen on
# development seeds with a payload (docs/notebook.md, 2026-12-17).
OFFSET_FREE_GAIN = 0.01
OFFSET_FREE = dataclasses.replace(OURS_TWIN, offset_free=OFFSET_FREE_GAIN)

GROUPS = {"paper": "the paper's", "ours": "ours", "reference": "references", "variant": "variants"}


@dataclass(frozen=True)
class PriorSources:
    """Where the priors come from: the prior data that the fitted priors are
    fitted to (without the task), and the folder of network priors (None:
    the ones shipped with the package)."""

    data: Path | None = None
    priors: Path | None = None


def exploration_for(env: ArmTaskEnv, options: AdaptiveOptions) -> AdaptiveOptions:
    """``options`` with the planner's exploration scale in the units of
    ``env``'s action cost: multiplied by the task cost's action weight over
    the package's arm's (so unchanged there).

    The exploration draw is N(u_plan, s Quu^{-1}), and Quu holds the action
    weight w times the actuator scale squared (kp^2 for a position servo):
    for the same s, a robot file that weighs the actions a thousand times
    less (the UR5e's 1e-6, for its links' gravity load) explores thirty times
    wider. Measured along an episode (insert-cylinder, development seed
    100): the arm's noise has a standard deviation of 4-8 % of its torque
    limits; the UR5e's would be 35 % of the shoulders' offset bounds and
    150 % of the wrists', and with s scaled by w it is 1.1 % and 4.7 %. On
    the UR5e's development seeds the scaled noise doubled the successes of
    the shipped variant and of its twin (docs/notebook.md, 2026-12-17).
    """
    from adaptmpc.envs.env import action_weight
    from adaptmpc.envs.robot import ARM_ACTION_WEIGHT

    if not isinstance(options, AdaptiveOptions):
        raise TypeError(_not_options(options))
    ratio = action_weight(env) / ARM_ACTION_WEIGHT
    if ratio == 1.0:
        return options
    planner = dataclasses.replace(options.planner, explore_scale=options.planner.explore_scale * ratio)
    return dataclasses.replace(options, planner=planner)


class TaskAdaptiveMPC:
    """An :class:`~adaptmpc.controllers.AdaptiveMPC` for one task
    environment: the task's cost and torque limits, the exploration scale in
    that cost's units (:func:`exploration_for`), the arm's kinematics when
    the options ask for the kinematic rows, and at every reset the targets
    the environment gives for the new episode."""

    def __init__(self, env: ArmTaskEnv, prior: DynamicsPrior, options: AdaptiveOptions = AdaptiveOptions()) -> None:
        from adaptmpc.controllers.adaptive import AdaptiveMPC
        from adaptmpc.envs.env import ArmKinematics, task_cost

        self.env = env
        options = exploration_for(env, options)
        self.mpc: AdaptiveMPC = AdaptiveMPC(prior, task_cost(env), options, u_min=-env.torque_limits,
                                            u_max=env.torque_limits,
                                            kinematics=ArmKinematics(env) if options.kinematic_rows else None)

    def reset(self, x0: FloatArray, *, seed: int | None = None) -> None:
        self.mpc.reset(x0, seed=seed, targets=self.env.targets_given)

    def act(self, x: FloatArray) -> ArrayLike:
        return self.mpc.act(x)

    @property
    def records(self) -> list[object]:
        return list(self.mpc.records)


class Approach:
    """A controller of ``env`` through the task's approach
    (``TaskSpec.approach_height`` above 0): each episode starts with the
    plan's targets raised by that height; at the first state whose points
    are lined up with the targets within ``approach_tolerance`` (x and y)
    the descent begins, and the aim comes down by ``approach_speed`` times
    the control step at every step until it is at the targets (the phase
    does not return). ``cost`` is the cost the controller plans with; its
    targets are the only thing changed."""

    def __init__(self, controller: Controller, env: ArmTaskEnv, cost: EndEffectorCost) -> None:
        self.controller, self.env, self.cost = controller, env, cost
        self.descending = False
        self.height = env.task.approach_height

    def reset(self, x0: FloatArray, *, seed: int | None = None) -> None:
        self.controller.reset(x0, seed=seed)  # the environment's targets for the episode
        self.descending = False
        self.height = self.env.task.approach_height
        self.cost.set_targets(self.env.approach_targets())

    def act(self, x: FloatArray) -> ArrayLike:
        if not self.descending and self.env.lined_up(np.asarray(x)):
            self.descending = True
        if self.descending and self.height > 0:
            self.height = max(0.0, self.height - self.env.task.approach_speed * self.env.dt)
            self.cost.set_targets(self.env.approach_targets(self.height))
        return self.controller.act(x)

    @property
    def records(self) -> list[object]:
        return list(getattr(self.controller, "records", []))


def _adaptive(method: Method, env: ArmTaskEnv, sources: PriorSources) -> Controller:
    assert method.prior is not None and method.options is not None
    prior = load_prior(method.prior, prior_task(env.task), sources.data, sources.priors)
    if isinstance(prior, NetworkPrior):  # one trained for this robot (its sizes, and its data where the file says)
        check_network_fits(prior, env.robot)
    controller = TaskAdaptiveMPC(env, prior, method.options)
    return Approach(controller, env, controller.mpc.planner.cost) if env.task.approach_height > 0 else controller


def _oracle(method: Method, env: ArmTaskEnv, sources: PriorSources) -> Controller:
    from adaptmpc.controllers.oracle import OracleMPC

    controller = OracleMPC(env)
    return Approach(controller, env, controller.planner.cost) if env.task.approach_height > 0 else controller


def _zero(method: Method, env: ArmTaskEnv, sources: PriorSources) -> Controller:
    return ZeroController(int(env.torque_limits.shape[0]))


@dataclass(frozen=True)
class Method:
    """One method.

    Attributes:
        name: its id on the command line and in the records.
        label: its row label in the tables (beside the id).
        group: "paper", "ours", "reference" or "variant" (:data:`GROUPS`).
        prior: the prior kind (see :mod:`~adaptmpc.experiments.prior_cache`),
            or None for a method without one.
        options: the adaptive controller's options (methods with a prior;
            default: the paper's method).
        paper: the paper's Table I row (successes of 25 on cylinder insertion,
            cross insertion, cylinder stacking, square stacking), if any.
        aliases: older ids that name it (records under them resume).
        build: makes the controller for a task environment.
    """

    name: str
    label: str
    group: str = "paper"
    prior: str | None = None
    options: AdaptiveOptions | None = None
    paper: tuple[int, int, int, int] | None = None
    aliases: tuple[str, ...] = field(default=())
    build: Callable[[Method, ArmTaskEnv, PriorSources], Controller] = _adaptive

    def __post_init__(self) -> None:
        if self.group not in GROUPS:
            raise ValueError(f"{self.name}: group must be one of {', '.join(GROUPS)}, got {self.group!r}")
        if self.prior is not None and self.prior not in PRIOR_KINDS:
            raise ValueError(f"{self.name}: prior must be one of {', '.join(PRIOR_KINDS)}, got {self.prior!r}")
        if self.build is _adaptive:
            if self.prior is None:
                raise ValueError(f"{self.name}: an adaptive method needs a prior")
            if self.options is None:
                object.__setattr__(self, "options", AdaptiveOptions())
            elif not isinstance(self.options, AdaptiveOptions):
                raise TypeError(f"{self.name}: options must be AdaptiveOptions, got {type(self.options).__name__}")

    @property
    def needs_data(self) -> bool:
        """Whether its prior is fitted to prior data (``--data``)."""
        return self.prior in FITTED_PRIORS

    @property
    def adapt(self) -> bool:
        """Whether it adapts online (False without a prior)."""
        return self.options is not None and self.options.adapt


def _paper(name: str, label: str, prior: str, paper: tuple[int, int, int, int] | None = None,
           adapt: bool = True) -> Method:
    return Method(name, label, "paper", prior=prior, options=AdaptiveOptions(adapt=adapt), paper=paper)


METHODS: dict[str, Method] = {m.name: m for m in (
    _paper("adapt-linear", "adaptation + linear prior (\"regularization\")", "linear", (10, 5, 18, 10)),
    _paper("adapt-gmm", "adaptation + GMM prior", "gmm", (10, 6, 25, 18)),
    _paper("nn2-only", "network #2 without adaptation", "nn2", (8, 1, 19, 12), adapt=False),
    _paper("adapt-nn1", "adaptation + network #1", "nn1", (14, 8, 20, 14)),
    _paper("adapt-nn2", "adaptation + network #2 (the paper's full method)", "nn2", (19, 11, 25, 20)),
    _paper("gp-only", "GP without adaptation (paper: robot only, 0/15)", "gp", adapt=False),
    Method("ours-adapt-nn2", "ours: network #2 adapted online (honest forgetting, divergence guard), a model per "
           "plan step, the points' rows from the arm's kinematics", "ours", prior="nn2", options=OURS,
           aliases=("adapt-nn2-tvk",)),
    Method("ours-nn2-only", "ours: the same plan without adaptation (ours-adapt-nn2's twin)", "ours", prior="nn2",
           options=OURS_TWIN, aliases=("nn2-tvk-only",)),
    Method("offset-free", "offset-free MPC: ours-nn2-only with an online estimate of a constant input disturbance "
           "added to its plan's models", "reference", prior="nn2", options=OFFSET_FREE),
    Method("oracle", "oracle (the simulator's own model)", "reference", build=_oracle),
    Method("zero", "zero torque", "reference", build=_zero),
)}
# The rows of ``adaptmpc table`` by default: every method but zero torque and
# offset-free MPC (a peer for the dynamics shifts, not a row of the paper's table).
TABLE_METHODS = tuple(name for name in METHODS if name not in ("zero", "offset-free"))


def aliases_of(methods: Mapping[str, Method]) -> dict[str, str]:
    """{old id: id} over ``methods``."""
    return {alias: m.name for m in methods.values() for alias in m.aliases}


# Variants loaded in this process (adaptmpc.experiments.variants.use_variants):
# looked up after the registry, and inherited by forked workers.
_LOADED: dict[str, Method] = {}


def known_methods() -> dict[str, Method]:
    """The registry and the variants loaded in this process."""
    return {**METHODS, **_LOADED}


def canonical(name: str) -> str:
    """The id of the method ``name`` names (itself, or the method of which it is an old id)."""
    return aliases_of(known_methods()).get(name, name)


def method(name: str) -> Method:
    """The method ``name`` names (an id or an old id, of the registry or of
    a loaded variant); a ``ValueError`` lists the known ones."""
    known = known_methods()
    found = known.get(canonical(name))
    if found is None:
        extra = "" if _LOADED else " (variants need --variants FILE, e.g. bench/research/variants.toml)"
        raise ValueError(f"unknown method {name!r}; known: {', '.join(known)}{extra}")
    return found


def make_controller(name: str | Method, env: ArmTaskEnv, data: Path | None = None,
                    priors: Path | None = None) -> Controller:
    """The controller of method ``name`` (an id, an old id, or a
    :class:`Method`) for ``env``: a fitted prior is fitted to the prior data
    in ``data`` without ``env``'s task, a network prior is the one trained
    without it, from ``priors`` (default: shipped; for a task that no
    network lists, the one trained on every task; a copy of a registered
    task under another name counts as that task, see
    :func:`~adaptmpc.experiments.prior_cache.prior_task`)."""
    spec = name if isinstance(name, Method) else method(name)
    return spec.build(spec, env, PriorSources(None if data is None else Path(data),
                                              None if priors is None else Path(priors)))


__all__ = ["GROUPS", "Approach", "HONEST_FORGETTING", "METHODS", "OFFSET_FREE", "OURS", "OURS_TWIN", "TABLE_METHODS", "Method", "PriorSources",
           "TaskAdaptiveMPC", "aliases_of", "canonical", "exploration_for", "known_methods", "make_controller", "method"]

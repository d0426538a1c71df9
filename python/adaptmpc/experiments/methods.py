"""The one registry of the evaluated methods: what each is (its prior, whether
it adapts, its label and the paper's Table I row) and how its controller is
built for a task environment. The command line, the evaluator, the tables
and the docs read ``METHODS``; adding a method is one entry.

Importing this module imports neither MuJoCo nor torch: the controllers and
priors are built on demand.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from numpy.typing import ArrayLike

from adaptmpc.controllers.base import Controller, ZeroController
from adaptmpc.core import FloatArray, ForgettingOptions
from adaptmpc.experiments.prior_cache import FITTED_PRIORS, PRIOR_KINDS, load_prior, prior_task

if TYPE_CHECKING:
    from adaptmpc.controllers.adaptive import AdaptiveMPC
    from adaptmpc.envs.env import ArmTaskEnv
    from adaptmpc.priors.base import DynamicsPrior


@dataclass(frozen=True)
class PriorSources:
    """Where the priors come from: the prior data that the fitted priors are
    fitted to (without the task), and the folder of network priors (None:
    the ones shipped with the package)."""

    data: Path | None = None
    priors: Path | None = None


# The forgetting rule of our variants: the paper's Eq. 5 with honest
# predictions (order "predict-first": the moments predict x_t before they
# have seen it), beta at least 0.5 (the honest moments of a short window
# lose to the prior, and without a floor the window collapses) and
# eta0 = 0.25 (the paper's 8 was set for its in-sample rho, about a
# thousand times smaller than the honest one: with it beta sat at the
# floor whatever happened). Chosen on development seeds; the measurements
# are in docs/notebook.md (2026-12-14, 2026-12-15).
FIXED_FORGETTING = ForgettingOptions(order="predict-first", beta_bounds=(0.5, 0.99), eta0=0.25)


class TaskAdaptiveMPC:
    """An :class:`~adaptmpc.controllers.AdaptiveMPC` for one task
    environment: the task's cost and torque limits, and at every reset the
    targets the environment gives for the new episode."""

    def __init__(self, env: ArmTaskEnv, prior: DynamicsPrior, *, adapt: bool = True, time_varying: bool = False,
                 fixed_forgetting: bool = False, guard: float | None = None, kinematics: bool = False) -> None:
        from adaptmpc.controllers.adaptive import AdaptiveMPC
        from adaptmpc.envs.env import ArmKinematics, task_cost

        self.env = env
        forgetting = FIXED_FORGETTING if fixed_forgetting else ForgettingOptions()
        self.mpc: AdaptiveMPC = AdaptiveMPC(prior, task_cost(env), u_min=-env.torque_limits,
                                            u_max=env.torque_limits, adapt=adapt, forgetting=forgetting,
                                            time_varying=time_varying, guard=guard,
                                            kinematics=ArmKinematics(env) if kinematics else None)

    def reset(self, x0: FloatArray, *, seed: int | None = None) -> None:
        self.mpc.reset(x0, seed=seed, targets=self.env.targets_given)

    def act(self, x: FloatArray) -> ArrayLike:
        return self.mpc.act(x)

    @property
    def records(self) -> list[object]:
        return list(self.mpc.records)


def _adaptive(method: Method, env: ArmTaskEnv, sources: PriorSources) -> Controller:
    assert method.prior is not None
    prior = load_prior(method.prior, prior_task(env.task), sources.data, sources.priors)
    return TaskAdaptiveMPC(env, prior, adapt=method.adapt, time_varying=method.time_varying,
                           fixed_forgetting=method.fixed_forgetting, guard=method.guard,
                           kinematics=method.kinematics)


def _oracle(method: Method, env: ArmTaskEnv, sources: PriorSources) -> Controller:
    from adaptmpc.controllers.oracle import OracleMPC

    return OracleMPC(env)


def _zero(method: Method, env: ArmTaskEnv, sources: PriorSources) -> Controller:
    return ZeroController(int(env.torque_limits.shape[0]))


@dataclass(frozen=True)
class Method:
    """One evaluated method.

    Attributes:
        name: the name on the command line and in the records.
        label: its row label in the tables.
        prior: the prior kind (see :mod:`~adaptmpc.experiments.prior_cache`),
            or None for a method without one.
        adapt: whether the local model adapts online (False: MPC under the
            prior's own model, the non-adaptive twin).
        paper: the paper's Table I row (successes of 25 on cylinder insertion,
            cross insertion, cylinder stacking, square stacking), if any.
        in_table: part of ``adaptmpc table`` by default.
        build: makes the controller for a task environment.
        time_varying, fixed_forgetting, guard, kinematics: our variants'
            parts (see :class:`~adaptmpc.controllers.AdaptiveMPC`): a model
            per horizon step, the fixed forgetting rule
            (:data:`FIXED_FORGETTING`), the divergence guard's
            ratio (None: off) and the points' rows from the arm's kinematics
            (:class:`~adaptmpc.envs.ArmKinematics`).
    """

    name: str
    label: str
    prior: str | None = None
    adapt: bool = True
    paper: tuple[int, int, int, int] | None = None
    in_table: bool = True
    build: Callable[[Method, ArmTaskEnv, PriorSources], Controller] = _adaptive
    time_varying: bool = False
    fixed_forgetting: bool = False
    guard: float | None = None
    kinematics: bool = False

    def __post_init__(self) -> None:
        if self.prior is not None and self.prior not in PRIOR_KINDS:
            raise ValueError(f"{self.name}: prior must be one of {', '.join(PRIOR_KINDS)}, got {self.prior!r}")
        if self.build is _adaptive and self.prior is None:
            raise ValueError(f"{self.name}: an adaptive method needs a prior")

    @property
    def needs_data(self) -> bool:
        """Whether its prior is fitted to prior data (``--data``)."""
        return self.prior in FITTED_PRIORS


METHODS: dict[str, Method] = {m.name: m for m in (
    Method("adapt-linear", "adaptation + linear prior (\"regularization\")", prior="linear", paper=(10, 5, 18, 10)),
    Method("adapt-gmm", "adaptation + GMM prior", prior="gmm", paper=(10, 6, 25, 18)),
    Method("nn2-only", "network #2 without adaptation", prior="nn2", adapt=False, paper=(8, 1, 19, 12)),
    Method("adapt-nn1", "adaptation + network #1", prior="nn1", paper=(14, 8, 20, 14)),
    Method("adapt-nn2", "adaptation + network #2 (full method)", prior="nn2", paper=(19, 11, 25, 20)),
    Method("adapt-nn2-fixed", "ours: adapt-nn2, fixed forgetting rule, divergence guard", prior="nn2",
           fixed_forgetting=True, guard=3.0),
    Method("adapt-nn2-tv", "ours: adapt-nn2-fixed with a model per plan step", prior="nn2",
           time_varying=True, fixed_forgetting=True, guard=3.0),
    Method("adapt-nn2-tvk", "ours: adapt-nn2-tv with the points' rows from the arm's kinematics", prior="nn2",
           time_varying=True, fixed_forgetting=True, guard=3.0, kinematics=True),
    Method("nn2-tvk-only", "ours: adapt-nn2-tvk's twin, network #2 without adaptation", prior="nn2", adapt=False,
           time_varying=True, kinematics=True),
    Method("nn2s-only", "ours: network nn2s (SiLU 128-128) without adaptation", prior="nn2s", adapt=False),
    Method("adapt-nn2s-tv", "ours: network nn2s, fixed forgetting and guard, a model per plan step", prior="nn2s",
           time_varying=True, fixed_forgetting=True, guard=3.0),
    Method("adapt-nn2s", "ablation: network nn2s under the paper's adaptation", prior="nn2s", in_table=False),
    Method("adapt-nn2s-fixed", "ablation: network nn2s, fixed forgetting and guard, one model", prior="nn2s",
           fixed_forgetting=True, guard=3.0, in_table=False),
    Method("adapt-nn2-tv-noguard", "ablation: adapt-nn2-tv without the divergence guard", prior="nn2",
           time_varying=True, fixed_forgetting=True, in_table=False),
    Method("adapt-nn2s-tv-paper", "ablation: network nn2s, the paper's rule, a model per plan step", prior="nn2s",
           time_varying=True, in_table=False),
    Method("nn2s-tv-only", "ablation: network nn2s without adaptation, linearised along the plan", prior="nn2s",
           adapt=False, time_varying=True, in_table=False),
    Method("nn2-tv-only", "ablation: network #2 without adaptation, linearised along the plan", prior="nn2",
           adapt=False, time_varying=True, in_table=False),
    Method("adapt-nn2-tv-paper", "ablation: adapt-nn2 with a model per plan step only", prior="nn2",
           time_varying=True, in_table=False),
    Method("gp-only", "GP without adaptation (paper: robot only, 0/15)", prior="gp", adapt=False),
    Method("adapt-gp", "adaptation + GP prior (paper: robot only, 1/15)", prior="gp"),
    Method("adapt-gp-fixed", "ours: adaptation + GP prior, fixed forgetting rule, divergence guard", prior="gp",
           fixed_forgetting=True, guard=3.0),
    Method("adapt-gp-tv", "ablation: adapt-gp-fixed's rule and guard, a model per plan step", prior="gp",
           time_varying=True, fixed_forgetting=True, guard=3.0, in_table=False),
    Method("oracle", "oracle (simulator's own model; ours only)", build=_oracle),
    Method("zero", "zero torque", build=_zero, in_table=False),
)}
TABLE_METHODS = tuple(name for name, m in METHODS.items() if m.in_table)


def method(name: str) -> Method:
    """The registry entry ``name``; a ``ValueError`` lists the known ones."""
    if name not in METHODS:
        raise ValueError(f"unknown method {name!r}; known: {', '.join(METHODS)}")
    return METHODS[name]


def make_controller(name: str, env: ArmTaskEnv, data: Path | None = None, priors: Path | None = None) -> Controller:
    """The controller of method ``name`` for ``env``: a fitted prior is
    fitted to the prior data in ``data`` without ``env``'s task, a network
    prior is the one trained without it, from ``priors`` (default: shipped;
    for a task that no network lists, the one trained on every task; a copy
    of a registered task under another name counts as that task, see
    :func:`~adaptmpc.experiments.prior_cache.prior_task`)."""
    spec = method(name)
    return spec.build(spec, env, PriorSources(None if data is None else Path(data),
                                              None if priors is None else Path(priors)))


__all__ = ["FIXED_FORGETTING", "METHODS", "TABLE_METHODS", "Method", "PriorSources", "TaskAdaptiveMPC", "make_controller", "method"]

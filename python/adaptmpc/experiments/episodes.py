"""Running one episode: :func:`run_episode` drives a controller through one
task episode and returns its :class:`EpisodeResult` (the record written as
one JSON line by the evaluator). Imports NumPy only; the simulator is the
caller's environment.
"""

from __future__ import annotations

import dataclasses
import enum
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from adaptmpc.controllers.base import Controller
from adaptmpc.experiments.latency import DEFAULT_DEADLINE, StepLatency, steady_heap

if TYPE_CHECKING:
    from adaptmpc.envs.env import ArmTaskEnv


@dataclass
class EpisodeResult:
    """Everything recorded about one episode.

    ``diagnostics`` holds, for controllers that keep per-step records (a
    ``records`` list of dataclass instances, as
    :class:`~adaptmpc.controllers.AdaptiveMPC` does), one list per field of
    the record class (for the adaptive controller: beta, N, rho, err_emp,
    err_prior, estimator_s, prior_s, planner_s, cost, status, fallback, plan_models_s).
    """

    task: str
    method: str
    seed: int
    success: bool
    final_distance: float
    first_success_step: int | None
    distances: list[float] = field(repr=False)
    costs: list[float] = field(repr=False)
    actions: list[list[float]] = field(repr=False)
    wall_time: float = 0.0
    step_time_mean: float = 0.0
    step_time_max: float = 0.0
    diagnostics: dict[str, list[Any]] = field(default_factory=dict, repr=False)
    dt: float = 0.05  # the control step (s)
    contacts: list[bool] = field(default_factory=list, repr=False)  # the object in contact after each step
    step_times: list[float] = field(default_factory=list, repr=False)  # seconds of each act call

    def step_latency(self, deadline: float = DEFAULT_DEADLINE) -> StepLatency:
        """The control step's median, tail and deadline misses (:class:`~adaptmpc.experiments.latency.StepLatency`)."""
        return StepLatency.of(self.step_times, deadline)

    @property
    def time_to_success(self) -> float | None:
        """Seconds until all points were first within the threshold (None: never)."""
        return None if self.first_success_step is None else self.dt * (self.first_success_step + 1)

    def to_json(self) -> dict[str, Any]:
        rec = asdict(self)
        rec["time_to_success"] = self.time_to_success
        return rec


def package_versions() -> dict[str, str]:
    """Versions of Python and of the packages an episode's result depends on."""
    import platform
    import sys

    from adaptmpc import __version__

    versions = {"python": platform.python_version(), "adaptmpc": __version__, "numpy": np.__version__}
    for name in ("mujoco", "torch", "sklearn"):
        module = sys.modules.get(name)
        if module is not None:
            versions[name] = str(module.__version__)
    return versions


def controller_seed(env: ArmTaskEnv) -> int:
    """The controller's seed for the episode the environment was just reset
    into: one draw of the environment's generator after ``reset(seed=s)``. An
    episode is thus reproducible from s alone, while the controller's random
    stream differs between episodes and from the environment's own draws."""
    return int(env.np_random.integers(2**63))


def step_diagnostics(records: list[Any]) -> dict[str, list[Any]]:
    """One list per field of the controller's per-step record dataclass (a
    flag, such as the fallback taken, as its text)."""
    if not records or not dataclasses.is_dataclass(records[0]):
        return {}

    def plain(value: Any) -> Any:
        return str(value) if isinstance(value, enum.Flag) else value

    return {f.name: [plain(getattr(r, f.name)) for r in records] for f in dataclasses.fields(records[0])}


def run_episode(env: ArmTaskEnv, controller: Controller, seed: int, *, method: str = "",
                on_frame: Callable[[np.ndarray], None] | None = None, frame_every: int = 2) -> EpisodeResult:
    """Runs one episode of ``env`` from ``reset(seed=seed)`` to truncation,
    the controller reset with :func:`controller_seed`; ``on_frame`` receives
    every ``frame_every``-th rendered frame. The loop runs inside
    :func:`~adaptmpc.experiments.latency.steady_heap`: a full collection of
    the set-up's objects (about 60-80 ms with the network prior and MuJoCo
    loaded, more than a 20 Hz step) never falls inside a step."""
    from adaptmpc.envs.env import task_cost

    start = time.perf_counter()
    x, info = env.reset(seed=seed)
    controller.reset(x, seed=controller_seed(env))
    cost = task_cost(env)
    distances, costs, actions, step_times, contacts = [], [], [], [], []
    first_success = None
    truncated = terminated = False
    t = 0
    with steady_heap():
        while not (truncated or terminated):
            tic = time.perf_counter()
            u = np.asarray(controller.act(x), dtype=float)
            step_times.append(time.perf_counter() - tic)
            applied = np.clip(u, -env.torque_limits, env.torque_limits)  # what the simulator applies
            costs.append(cost.stage(x, applied))
            x, _, terminated, truncated, info = env.step(u)
            distances.append(info["distance"])
            contacts.append(bool(info.get("contact", False)))
            actions.append(applied.tolist())
            if info["success"] and first_success is None:
                first_success = t
            if on_frame is not None and t % frame_every == 0:
                frame = env.render()
                if frame is not None:
                    on_frame(frame)
            t += 1
    return EpisodeResult(
        task=env.task.name, method=method, seed=int(seed), success=bool(info["success"]),
        final_distance=float(info["distance"]), first_success_step=first_success, distances=distances,
        costs=[float(c) for c in costs], actions=actions, wall_time=time.perf_counter() - start,
        step_time_mean=float(np.mean(step_times)), step_time_max=float(np.max(step_times)),
        diagnostics=step_diagnostics(getattr(controller, "records", [])), dt=env.dt, contacts=contacts,
        step_times=[float(s) for s in step_times],
    )


__all__ = ["EpisodeResult", "controller_seed", "package_versions", "run_episode", "step_diagnostics"]

"""The demonstrations. The main one (``make demo``, ``adaptmpc demo``):
one-shot insertion of the cylindrical peg by our variant (ours-adapt-nn2: the
paper's network #2 adapted online with the honest forgetting rule, the
divergence guard, a model per plan step and the points' rows from the arm's
kinematics: the best adaptive method on development seeds), with the
shipped prior that was trained without any insertion of that peg (on a task
that no hold-one-out prior lists, the prior trained on every task); it prints
the outcome beside the method's measured success rate on the task (the
published trial-seed tables, docs/results.md) and writes a video of the
episode (MP4, or an animated GIF without the video extra) and a plot of
distance, beta, N and rho with the contact steps. The
core one (``adaptmpc demo --core``): iLQR MPC of a 3-D point mass with
torque limits, the solver alone.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from adaptmpc._checks import boolean
from adaptmpc.core import ILQR, EndEffectorCost

if TYPE_CHECKING:
    from adaptmpc.envs.robot import RobotInfo
    from adaptmpc.envs.specs import TaskSpec

DEMO_METHOD = "ours-adapt-nn2"


def run_one_shot_demo(task: str | TaskSpec = "insert-cylinder", seed: int = 0, out: Path = Path("runs/demo"),
                      method: str = DEMO_METHOD, video: bool = True, robot: RobotInfo | None = None,
                      priors: Path | None = None, task_defaults: bool = True) -> dict[str, Any]:
    """Runs one episode of ``method`` on ``task`` (a task's name, a
    :class:`~adaptmpc.envs.TaskSpec` or a task file) from scratch and
    returns its record; on ``robot`` (a robot file's
    :func:`~adaptmpc.envs.robot.inspect_robot`) with the network priors in
    ``priors`` (trained on that robot's data; default: those shipped for
    it, if any); a task's name on ``robot`` with its robot file's task
    options unless ``task_defaults`` is False."""
    boolean("video", video)
    if video:
        from adaptmpc.envs.rendering import choose_backend

        choose_backend()  # MuJoCo's offscreen backend (MUJOCO_GL); before mujoco is imported
    from adaptmpc.envs import make
    from adaptmpc.envs.taskfile import resolve_task
    from adaptmpc.experiments.episodes import run_episode
    from adaptmpc.experiments.evaluate import single_threaded
    from adaptmpc.experiments.media import plot_episode, write_video
    from adaptmpc.experiments.methods import make_controller
    from adaptmpc.experiments.methods import method as method_spec
    from adaptmpc.envs.taskfile import task_digest
    from adaptmpc.experiments.results import MIXED
    from adaptmpc.experiments.prior_cache import (
        NETWORK_PRIORS,
        network_prior,
        prior_digest,
        prior_task,
    )
    from adaptmpc.experiments.table import (
        MEASURED_RATES,
        MEASURED_RATES_NEW,
        measured_on,
        measured_rate,
        robot_rates,
    )

    start = time.perf_counter()
    spec = resolve_task(task, robot=robot, task_defaults=task_defaults)
    task = spec.name
    arch = method_spec(method).prior
    if robot is not None and arch in NETWORK_PRIORS and priors is None:
        from adaptmpc.priors.serialization import shipped_robot_priors

        priors = shipped_robot_priors(robot.digest)
        if priors is None:
            raise ValueError(f"{method} on the robot {robot.name}: no network priors are shipped for it "
                             f"({robot.digest}); give priors trained on its own data (--priors)")
    single_threaded(arch in NETWORK_PRIORS)
    env = make(spec, render_mode="rgb_array" if video else None, robot=robot)
    if robot is not None:
        print(f"robot {robot.name} ({robot.digest}): {robot.dof} joints, {robot.actuation} actuation")
    controller = make_controller(method, env, None, priors)
    if arch in NETWORK_PRIORS:
        prior = network_prior(arch, prior_task(spec), priors)  # the controller's own (loaded once per process)
        every = ("" if prior.excluded_task is not None else
                 " (no prior was trained without this task: the one trained on every task of the prior data)")
        print(f"prior: {Path(prior.path).name}, trained on {', '.join(prior.manifest['trained_on'])} "
              f"(never on {task}){every}")
    frames: list[Any] = []
    result = run_episode(env, controller, seed, method=method, on_frame=frames.append if video else None)
    record = result.to_json()
    outcome = "success" if result.success else "failure"
    first = "" if result.time_to_success is None else f", first within the threshold at {result.time_to_success:.2f} s"
    print(f"{method} on {task}, seed {seed}, first attempt: {outcome}; final distance "
          f"{100 * result.final_distance:.2f} cm{first}")
    print(f"{result.step_latency().line()} (bench/bench_latency.py: 10,000 steps)")
    sources = ([(robot_rates(robot.digest), f"the published table for the robot {robot.name} (docs/results.md), "
                                            "with the priors shipped for it")] if robot is not None else
               [(MEASURED_RATES, "the published Table I (docs/results.md)"),
                (MEASURED_RATES_NEW, "the published new-task table (docs/results.md)")])
    found = [(rate, which, path) for path, which in sources
             if (rate := measured_rate(method, task, path)) is not None]
    if not found:
        where = "" if robot is None else f" for the robot {robot.name} ('adaptmpc eval --robot' measures one)"
        print(f"(no measured success rate of {method} on {task} is shipped{where})")
    else:
        (k, n, seeds), which, path = found[0]
        # Quoted only for the task and priors it was measured with.
        spec_id, prior_id = measured_on(method, task, path)
        mine = task_digest(spec)
        ours = prior_digest(str(arch), prior_task(spec), None, priors) if arch in NETWORK_PRIORS else ""
        if spec_id == MIXED or prior_id == MIXED:
            print(f"(the shipped rate of {method} on {task} was measured over several versions of the task or "
                  "its priors: not quoted)")
        elif spec_id and spec_id != mine:
            print(f"(the shipped rate of {method} on {task} was measured on another task of that name (fingerprint "
                  f"{spec_id}; this one's {mine}): not quoted)")
        elif prior_id and ours and prior_id != ours:
            print(f"(the shipped rate of {method} on {task} was measured with other priors ({prior_id}; these "
                  f"{ours}): not quoted)")
        else:
            print(f"measured: {method} succeeds on {task} in {k} of {n} first attempts ({100 * k / n:.0f} %; trial "
                  f"seeds {seeds}, {which}), so one episode's outcome says little on its own")
    out = Path(out)
    plot = plot_episode(record, out / f"{task}-{method}-seed{seed}.png")
    print(f"wrote {plot}")
    if video and frames:
        print(f"wrote {write_video(frames, out / f'{task}-{method}-seed{seed}')}")
    env.close()
    print(f"done in {time.perf_counter() - start:.0f} s")
    return record


def point_mass_dynamics(dt: float, mass: float, horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """x = [p (3), v (3)], u = force (3), semi-implicit Euler, as (F, f) stacks."""
    A = np.eye(6)
    A[:3, 3:] = dt * np.eye(3)
    B = np.zeros((6, 3))
    B[3:] = dt / mass * np.eye(3)
    B[:3] = dt * dt / mass * np.eye(3)
    F = np.repeat(np.hstack([A, B])[None], horizon, axis=0)
    return F, np.zeros((horizon, 6))


def run_core_demo(steps: int = 60, horizon: int = 15, seed: int = 0) -> float:
    """Runs the demo and returns the final distance to the target (metres)."""
    rng = np.random.default_rng(seed)
    dt, mass, limit = 0.05, 1.0, 2.0
    F, f = point_mass_dynamics(dt, mass, horizon)
    target = rng.uniform(-0.3, 0.3, size=3)
    Q = np.diag([0.0] * 3 + [0.01] * 3)  # a little velocity damping
    cost = EndEffectorCost(6, 3, [0], target[None], 1e-3 * np.eye(3), Q=Q)
    solver = ILQR(horizon, 6, 3, u_min=-limit * np.ones(3), u_max=limit * np.ones(3), gamma=0.95, max_iter=20)

    x = np.zeros(6)
    plan = solver.solve(x, F, f, cost)
    print(f"target {np.round(target, 3)} m, torque limit {limit} N, horizon {horizon}")
    print("first plan, total cost per iteration:")
    for i, c in enumerate(plan.costs):
        print(f"  iteration {i:2d}: {c: .6f}")
    print(f"  status: {plan.status.name}, {plan.iterations} iterations")

    u_warm = plan.u
    times = []
    for t in range(steps):
        start = time.perf_counter()
        plan = solver.solve(x, F, f, cost, u_warm)
        times.append(time.perf_counter() - start)
        u = plan.u[0]
        x = F[0] @ np.concatenate([x, u]) + f[0]
        u_warm = np.vstack([plan.u[1:], plan.u[-1:]])  # shift by one step
        if t % 10 == 9 or t == steps - 1:
            print(f"step {t + 1:3d}: distance {cost.distance(x) * 100:6.2f} cm, |u| {np.abs(u).max():.2f} N")
    final = cost.distance(x)
    print(f"final distance {final * 100:.2f} cm; median MPC solve {np.median(times) * 1e6:.0f} us")
    return final


__all__ = ["DEMO_METHOD", "point_mass_dynamics", "run_core_demo", "run_one_shot_demo"]

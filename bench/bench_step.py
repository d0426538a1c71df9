"""The control step of the adaptive controllers as a robot would see it: the
time of each ``act`` call over whole episodes (development seeds, one
thread), median and 90th percentile, with the estimator / prior / planner
split from the controller's records.

    python bench/bench_step.py [--data data] [--methods adapt-linear,adapt-nn2] [--seeds 100,101,102,103]
        [--breakdown] [--task NAME|FILE] [--robot FILE [--priors DIR]]

``--robot`` times the controller on a robot from a robot file (its shipped
network priors unless ``--priors`` names others), ``--task`` takes a task
file too (e.g. ``examples/tasks/approach/insert-cylinder-approach.toml``).

``--breakdown`` also times the parts of each step of an adaptive
controller (the prior at the current step, the estimator, the prior's
linearisation along the plan, the kinematic rows, the planner with the
exploration draw) by wrapping them, and prints their medians and the rest
("glue": argument checks, the guard, the record).

It also runs on the build before the package's restructuring (it falls back
to that build's module names), so that a before/after pair can be measured
on the same machine one right after the other.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

try:
    from adaptmpc.experiments.episodes import controller_seed
    from adaptmpc.experiments.methods import make_controller

    def reset(controller, env, x):
        controller.reset(x, seed=controller_seed(env))
except ImportError:  # the layout before adaptmpc.experiments
    from adaptmpc.episodes import make_controller

    def reset(controller, env, x):
        controller.reset(x)


PART_NAMES = {"evaluate": "prior", "linearize": "prior", "_adapted_model": "estimator",
              "AlongPlan": "linearisation along the plan",
              "KinematicRows": "kinematic rows", "OneModel": "one model", "plan": "planner"}


def wrap_parts(mpc):  # type: ignore[no-untyped-def]
    """Wraps the parts of an AdaptiveMPC's step with timers: the prior, the
    estimator, each stage that makes the plan's models, the planner;
    {part: [seconds this step]}."""
    if mpc is None:
        return None
    parts = {}

    def timer(fn, acc):  # type: ignore[no-untyped-def]
        def timed(*a, **k):  # type: ignore[no-untyped-def]
            tic = time.perf_counter()
            out = fn(*a, **k)
            acc[0] += time.perf_counter() - tic
            return out

        return timed

    def part(name):  # type: ignore[no-untyped-def]
        # the accumulator of a part's label: two functions with one label (the prior's two ways in) add up
        return parts.setdefault(PART_NAMES.get(name, name), [0.0])

    for owner, name in ((mpc.prior, "evaluate"), (mpc.prior, "linearize"), (mpc, "_adapted_model")):
        if getattr(owner, name, None) is not None:
            setattr(owner, name, timer(getattr(owner, name), part(name)))
    mpc._plan_stages = tuple(timer(stage, part(type(stage).__name__)) for stage in getattr(mpc, "_plan_stages", ()))
    mpc.planner.plan = timer(mpc.planner.plan, part("plan"))
    return parts


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", type=Path, default=Path("data"))
    parser.add_argument("--methods", default="adapt-linear",
                        help="comma-separated method ids (the project's variants' names work too)")
    parser.add_argument("--task", default="insert-cylinder")
    parser.add_argument("--seeds", default="100,101,102,103")
    parser.add_argument("--breakdown", action="store_true")
    parser.add_argument("--robot", type=Path, default=None, help="a robot file (default: the package's arm)")
    parser.add_argument("--priors", type=Path, default=None,
                        help="network priors (default: those shipped, for the robot too)")
    args = parser.parse_args()
    threadpool_limits(1)
    import adaptmpc
    from adaptmpc.envs import make

    try:  # the project's variants by name, beside the registry
        from adaptmpc.experiments.variants import use_variants

        use_variants(Path(__file__).with_name("research") / "variants.toml")
    except ImportError:  # a build from before the variants file
        pass

    robot, priors = None, args.priors
    if args.robot is not None:
        from adaptmpc.envs.robot import inspect_robot, load_robot
        from adaptmpc.priors.serialization import shipped_robot_priors

        robot = inspect_robot(load_robot(args.robot))
        priors = shipped_robot_priors(robot.digest) if priors is None else priors
    if robot is None and not args.task.lower().endswith(".toml"):
        env = make(args.task)  # (a registered task: also on a build from before task files)
    else:
        from adaptmpc.envs.taskfile import resolve_task

        env = make(resolve_task(args.task, robot=robot), robot=robot)
    where = "the package's arm" if robot is None else f"robot {robot.name} ({robot.digest})"
    print(f"adaptmpc {adaptmpc.__file__}, {where}, task {env.task.name}, seeds {args.seeds}")
    for method in args.methods.split(","):
        if "nn" in method:  # the network priors: torch on one thread too
            import torch

            torch.set_num_threads(1)
        controller = make_controller(method, env, args.data) if priors is None else \
            make_controller(method, env, args.data, priors)
        parts = wrap_parts(getattr(controller, "mpc", None)) if args.breakdown else None
        per_step: dict[str, list[float]] = {name: [] for name in (parts or {})}
        steps, estimator, prior, planner = [], [], [], []
        for seed in (int(s) for s in args.seeds.split(",")):
            x, _ = env.reset(seed=seed)
            reset(controller, env, x)
            truncated = False
            while not truncated:
                tic = time.perf_counter()
                u = controller.act(x)
                steps.append(time.perf_counter() - tic)
                if parts:
                    for name, acc in parts.items():
                        per_step[name].append(acc[0])
                        acc[0] = 0.0
                x, _, _, truncated, _ = env.step(u)
            records = controller.records
            estimator += [r.estimator_s for r in records]
            prior += [r.prior_s for r in records]
            planner += [r.planner_s + getattr(r, "plan_models_s", 0.0) for r in records]
        ms = lambda v: 1e3 * float(np.median(v))  # noqa: E731
        print(f"{method:13s} control step {ms(steps):.3f} ms median ({1e3 * np.percentile(steps, 90):.3f} p90) "
              f"over {len(steps)} steps; estimator {ms(estimator):.3f}, prior {ms(prior):.3f}, "
              f"planner {ms(planner):.3f} ms")
        if parts:
            glue = np.asarray(steps) - np.sum([per_step[n] for n in parts], axis=0)
            print("  where a step goes (medians, ms): " + ", ".join(
                f"{n} {ms(per_step[n]):.3f}" for n in parts) + f", glue {ms(glue):.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""The control step's latency tail: at least 10,000 steps of the shipped
variant (ours-adapt-nn2) over whole episodes, one thread, each ``act`` call
timed, printing the median, p99, p99.9 and the worst step and how many steps
miss a deadline. The episodes run twice, with Python's garbage collector as
it is and with the set-up's objects frozen out of it
(:func:`adaptmpc.experiments.latency.steady_heap`, what ``run_episode`` does),
and the full collections that fell inside a step are counted and timed.

    python bench/bench_latency.py [--method ours-adapt-nn2] [--task insert-cylinder]
        [--episodes 50] [--deadline 50] [--first-seed 100] [--robot FILE [--priors DIR]]

``--robot`` runs on a robot from a robot file (its shipped network priors
unless ``--priors`` names others); ``--task`` takes a task file too.

Development seeds (100 on), never the evaluation seeds.
"""

from __future__ import annotations

import argparse
import gc
import os
import sys
import time
from contextlib import nullcontext
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402


def _timed(fn) -> float:  # type: ignore[no-untyped-def]
    tic = time.perf_counter()
    fn()
    return time.perf_counter() - tic


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--method", default="ours-adapt-nn2")
    parser.add_argument("--task", default="insert-cylinder")
    parser.add_argument("--episodes", type=int, default=50, help="episodes per mode (200 steps each)")
    parser.add_argument("--deadline", type=float, default=50.0, help="deadline in milliseconds")
    parser.add_argument("--first-seed", type=int, default=100)
    parser.add_argument("--robot", type=Path, default=None, help="a robot file (default: the package's arm)")
    parser.add_argument("--priors", type=Path, default=None,
                        help="network priors (default: those shipped, for the robot too)")
    args = parser.parse_args()
    if args.episodes < 1 or not args.deadline > 0:
        parser.error("--episodes must be >= 1 and --deadline > 0")

    from threadpoolctl import threadpool_limits

    from adaptmpc import __version__
    from adaptmpc.build import build_info
    from adaptmpc.envs import make
    from adaptmpc.experiments.episodes import controller_seed
    from adaptmpc.experiments.evaluate import single_threaded
    from adaptmpc.experiments.latency import StepLatency, steady_heap
    from adaptmpc.experiments.methods import make_controller
    from adaptmpc.experiments.methods import method as method_spec
    from adaptmpc.experiments.prior_cache import NETWORK_PRIORS

    threadpool_limits(1)
    single_threaded(method_spec(args.method).prior in NETWORK_PRIORS)
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    from adaptmpc.envs.taskfile import resolve_task

    robot, priors = None, args.priors
    if args.robot is not None:
        from adaptmpc.envs.robot import inspect_robot, load_robot
        from adaptmpc.priors.serialization import shipped_robot_priors

        robot = inspect_robot(load_robot(args.robot))
        priors = shipped_robot_priors(robot.digest) if priors is None else priors
    env = make(resolve_task(args.task, robot=robot), robot=robot)
    controller = make_controller(args.method, env, priors=priors)
    where = "" if robot is None else f" of robot {robot.name} ({robot.digest})"
    print(f"adaptmpc {__version__}: {build_info().summary()}")
    print(f"{args.method} on {env.task.name}{where}, {args.episodes} episodes of {env.max_steps} steps per "
          f"mode, seeds {args.first_seed}-{args.first_seed + args.episodes - 1}, one thread")

    collections: list[tuple[int, float]] = []  # (generation, seconds) of collections inside act
    inside = [False]
    started = [0.0]

    def on_gc(phase: str, info: dict[str, int]) -> None:
        if not inside[0]:
            return
        if phase == "start":
            started[0] = time.perf_counter()
        else:
            collections.append((info["generation"], time.perf_counter() - started[0]))

    gc.callbacks.append(on_gc)
    # One warm-up episode: the first calls of every routine (imports, caches).
    x, _ = env.reset(seed=args.first_seed - 1)
    controller.reset(x, seed=controller_seed(env))
    for _ in range(20):
        x, *_ = env.step(controller.act(x))

    for mode, context in (("collector as it is", nullcontext), ("set-up frozen (gc.freeze)", steady_heap)):
        times: list[float] = []
        collections.clear()
        firsts: list[float] = []
        with context():
            for seed in range(args.first_seed, args.first_seed + args.episodes):
                x, _ = env.reset(seed=seed)
                controller.reset(x, seed=controller_seed(env))
                truncated = terminated = False
                first = True
                while not (truncated or terminated):
                    inside[0] = True
                    tic = time.perf_counter()
                    u = controller.act(x)
                    elapsed = time.perf_counter() - tic
                    inside[0] = False
                    times.append(elapsed)
                    if first:
                        firsts.append(elapsed)
                        first = False
                    x, _, terminated, truncated, _ = env.step(u)
        summary = StepLatency.of(times, args.deadline / 1e3)
        full = [s for g, s in collections if g == 2]
        print(f"\n{mode}: {summary.line()}")
        print(f"  first step of an episode: {1e3 * np.median(firsts):.2f} ms median, {1e3 * max(firsts):.2f} ms max")
        print(f"  collections inside a step: {len(collections)} ({len(full)} full"
              + (f", {1e3 * np.median(full):.1f} ms median, {1e3 * max(full):.1f} ms max" if full else "") + ")")
        worst = np.argsort(times)[-5:][::-1]
        print("  the five slowest steps (ms, step of its episode): "
              + ", ".join(f"{1e3 * times[i]:.2f} ({i % env.max_steps})" for i in worst))
    gc.callbacks.remove(on_gc)
    # What one full collection costs where the loop runs: the tail a step
    # gets when one falls inside it.
    full_live = min(_timed(gc.collect) for _ in range(5))
    with steady_heap():
        full_frozen = min(_timed(gc.collect) for _ in range(5))
    print(f"\none full collection ({len(gc.get_objects())} objects tracked): {1e3 * full_live:.1f} ms, "
          f"{1e3 * full_frozen:.2f} ms with the set-up frozen")
    env.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())

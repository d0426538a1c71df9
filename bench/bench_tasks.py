"""Benchmarks of the task suite: over 25 trial seeds per task, successes of
the oracle MPC and of a zero-torque controller, simulator steps per second,
and the oracle's time per control step. Episodes go to OUT/episodes.jsonl as
they finish, so an interrupted run resumes where it stopped.

    python bench/bench_tasks.py [--trials 25] [--workers 2] [--out bench/results/tasks]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from adaptmpc.envs import TASKS, make
from adaptmpc.experiments.evaluate import evaluate


def env_steps_per_second(task: str, steps: int = 2000) -> float:
    env = make(task, seed=0)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, size=(steps, 7)) * env.torque_limits
    start = time.perf_counter()
    for i in range(steps):
        _, _, _, truncated, _ = env.step(actions[i])
        if truncated:
            env.reset(seed=i)
    return steps / (time.perf_counter() - start)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--trials", type=int, default=25)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "tasks")
    args = parser.parse_args()
    seeds = list(range(args.seed, args.seed + args.trials))
    start = time.perf_counter()
    list(evaluate(TASKS, ["oracle", "zero"], seeds, args.out, workers=args.workers))
    records = [json.loads(line) for line in (args.out / "episodes.jsonl").read_text().splitlines()]
    records = [r for r in records if r["seed"] in seeds]
    print(f"{args.trials} trials per task (seeds {seeds[0]}..{seeds[-1]}), {time.perf_counter() - start:.0f} s wall")
    print(f"{'task':16s} {'oracle':>8s} {'zero':>6s} {'env steps/s':>12s} {'oracle step median':>19s} {'max':>8s}")
    rows = []
    for task in TASKS:
        oracle = [r for r in records if r["task"] == task and r["method"] == "oracle"]
        zero = [r for r in records if r["task"] == task and r["method"] == "zero"]
        sps = env_steps_per_second(task)
        step_med = float(np.median([r["step_time_mean"] for r in oracle])) * 1e3
        step_max = float(np.max([r["step_time_max"] for r in oracle])) * 1e3
        k_o, k_z = sum(r["success"] for r in oracle), sum(r["success"] for r in zero)
        print(f"{task:16s} {k_o:>4d}/{len(oracle):<3d} {k_z:>2d}/{len(zero):<3d} {sps:12.0f} {step_med:16.1f} ms {step_max:6.1f} ms")
        rows.append({"task": task, "oracle_successes": k_o, "zero_successes": k_z, "trials": len(oracle),
                     "env_steps_per_s": sps, "oracle_step_ms_median": step_med, "oracle_step_ms_max": step_max})
    total_o = sum(r["oracle_successes"] for r in rows)
    total_z = sum(r["zero_successes"] for r in rows)
    n = sum(r["trials"] for r in rows)
    print(f"{'total':16s} {total_o:>4d}/{n:<3d} {total_z:>2d}/{n:<3d}")
    (args.out / "summary.json").write_text(json.dumps({"rows": rows, "seeds": seeds}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())

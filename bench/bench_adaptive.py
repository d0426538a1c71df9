"""Benchmark of the adaptive controller: the control-step time split into
estimator / prior / planner (dX = 32, dU = 7, H = 15), and successes k/25
per task of adapt-linear and adapt-gmm beside the oracle, each prior fitted
hold-one-out. Collects the prior data first if DATA has none. Episodes go to
OUT/episodes.jsonl as they finish (resumable).

    python bench/bench_adaptive.py [--data data] [--trials 25] [--workers 2] [--out bench/results/adaptive]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from adaptmpc.experiments.collect import collect
from adaptmpc.envs import TASKS
from adaptmpc.experiments.evaluate import evaluate
from adaptmpc.experiments.records import tally
from adaptmpc.experiments.table import format_successes

METHODS = ("oracle", "adapt-linear", "adapt-gmm")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", type=Path, default=Path("data"))
    parser.add_argument("--trials", type=int, default=25)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "adaptive")
    args = parser.parse_args()
    start = time.perf_counter()
    if not any(args.data.rglob("*.npz")) if args.data.exists() else True:
        collect(args.data, episodes_per_task=100, free_motion=100, workers=args.workers)
    seeds = list(range(args.seed, args.seed + args.trials))
    list(evaluate(TASKS, METHODS, seeds, args.out, workers=args.workers, data=args.data))
    records = [json.loads(line) for line in (args.out / "episodes.jsonl").read_text().splitlines()]
    records = [r for r in records if r["seed"] in seeds]
    print(f"{args.trials} trials per task (seeds {seeds[0]}..{seeds[-1]}), {time.perf_counter() - start:.0f} s wall")

    print("control step of the adaptive methods (medians over all steps of all episodes):")
    timing = {}
    for method in METHODS[1:]:
        recs = [r for r in records if r["method"] == method]
        est = np.median(np.concatenate([r["diagnostics"]["estimator_s"] for r in recs])) * 1e3
        pri = np.median(np.concatenate([r["diagnostics"]["prior_s"] for r in recs])) * 1e3
        pla = np.median(np.concatenate([r["diagnostics"]["planner_s"] for r in recs])) * 1e3
        step = np.median([r["step_time_mean"] for r in recs]) * 1e3
        timing[method] = {"estimator_ms": est, "prior_ms": pri, "planner_ms": pla, "step_ms": step,
                          "real_time_factor": 50.0 / step}
        print(f"  {method:13s} estimator {est:.3f} ms, prior {pri:.3f} ms, planner {pla:.3f} ms; "
              f"whole step {step:.3f} ms = {50.0 / step:.0f}x real time at 20 Hz")

    counts = tally(records)
    print(format_successes(counts, METHODS, width=14))
    (args.out / "summary.json").write_text(json.dumps({
        "seeds": seeds, "timing": timing,
        "successes": {t: {m: counts.get(m, {}).get(t, [0, 0]) for m in METHODS} for t in TASKS},
    }, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())

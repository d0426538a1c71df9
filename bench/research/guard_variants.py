"""The divergence guard's ratio on development seeds: a registered method
with its guard set (None: off).

    python bench/research/guard_variants.py --method adapt-nn2-fixed --guard 4 --guard 20 --seeds 100-115 --data data
"""
from __future__ import annotations

import argparse
import logging
import multiprocessing
import sys
from pathlib import Path

from adaptmpc.envs import TASKS, make
from adaptmpc.experiments.episodes import run_episode
from adaptmpc.experiments.evaluate import single_threaded
from adaptmpc.experiments.methods import make_controller


def job(args: tuple[str, float | None, str, int, str]) -> tuple[float | None, str, bool]:
    method, guard, task, seed, data = args
    logging.disable(logging.WARNING)
    single_threaded(True)  # two workers with two torch threads each ran ~15x slower
    env = make(task)
    ctl = make_controller(method, env, Path(data))
    ctl.mpc.guard = guard
    return guard, task, run_episode(env, ctl, seed, method=method).success


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--method", default="adapt-nn2-fixed")
    ap.add_argument("--guard", type=float, action="append", required=True)
    ap.add_argument("--seeds", default="100-115")
    ap.add_argument("--data", default="data")
    args = ap.parse_args()
    lo, hi = (int(v) for v in args.seeds.split("-"))
    jobs = [(args.method, g, t, s, args.data) for g in args.guard for t in TASKS for s in range(lo, hi + 1)]
    with multiprocessing.get_context("fork").Pool(2) as pool:
        results = pool.map(job, jobs, chunksize=2)
    for g in args.guard:
        per = [sum(r[2] for r in results if r[0] == g and r[1] == t) for t in TASKS]
        print(f"{args.method} guard={g:g} {per} total {sum(per)}/{len(per) * (hi - lo + 1)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

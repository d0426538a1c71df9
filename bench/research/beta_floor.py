"""How often the forgetting factor beta sits at its lower bound, for a
method under the fixed forgetting rule with another eta0, on development
seeds (the episode records' per-step diagnostics and contact flags).

    python bench/research/beta_floor.py --method adapt-nn2-tv --eta0 8 --eta0 1 --seeds 100-103
"""
from __future__ import annotations

import argparse
import dataclasses
import logging
import sys

import numpy as np
from adaptmpc.core import AdaptiveEstimator
from adaptmpc.envs import make
from adaptmpc.experiments.cli import _parse_seeds as parse_seeds
from adaptmpc.experiments.episodes import run_episode
from adaptmpc.experiments.evaluate import single_threaded
from adaptmpc.experiments.methods import make_controller


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--method", default="adapt-nn2-tv")
    parser.add_argument("--eta0", type=float, action="append")
    parser.add_argument("--tasks", default="insert-cylinder,insert-cross")
    parser.add_argument("--seeds", default="100-103")
    args = parser.parse_args()
    seeds = parse_seeds(args.seeds)
    if min(seeds) < 100:
        parser.error("use development seeds (>= 100)")
    single_threaded(True)
    logging.disable(logging.WARNING)
    for eta0 in args.eta0 or [8.0]:
        for task in args.tasks.split(","):
            floor, in_contact, free, successes = [], [], [], 0
            for seed in seeds:
                env = make(task)
                ctl = make_controller(args.method, env)
                mpc = ctl.mpc  # type: ignore[attr-defined]
                options = dataclasses.replace(mpc.forgetting, eta0=eta0)
                mpc.forgetting, mpc.estimator = options, AdaptiveEstimator(mpc.dx, mpc.du, options)
                r = run_episode(env, ctl, seed)
                successes += r.success
                beta, contact = np.array(r.diagnostics["beta"]), np.array(r.contacts)
                floor.append(np.mean(beta <= options.beta_bounds[0] + 1e-9))
                in_contact += list(beta[contact])
                free += list(beta[~contact])
            print(f"{args.method}, eta0 {eta0:g}, {task}: {successes}/{len(seeds)} successes; beta at its floor in "
                  f"{np.mean(floor):.0%} of the steps; median beta in contact {np.median(in_contact):.2f}, "
                  f"free {np.median(free):.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

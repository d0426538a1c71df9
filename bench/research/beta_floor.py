"""Where the forgetting factor beta and the weight N sit, for a method under
the fixed forgetting rule with another eta0, on development seeds (the
episode records' per-step diagnostics and contact flags): how often each
sits at a bound, and how beta moves at the first contact of an episode.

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
    parser.add_argument("--nu0", type=float, default=None, help="nu0 of the rule (default: the method's)")
    parser.add_argument("--guard", type=float, default=None, help="a divergence guard (default: the method's)")
    parser.add_argument("--tasks", default="insert-cylinder,insert-cross,stack-cylinder,stack-square")
    parser.add_argument("--seeds", default="100-103")
    args = parser.parse_args()
    seeds = parse_seeds(args.seeds)
    if min(seeds) < 100:
        parser.error("use development seeds (>= 100)")
    single_threaded(True)
    logging.disable(logging.WARNING)
    for eta0 in args.eta0 or [8.0]:
        label = f"{args.method}, eta0 {eta0:g}" + (f", nu0 {args.nu0:g}" if args.nu0 else "") \
            + (f", guard {args.guard:g}" if args.guard is not None else "")
        total = 0
        for task in args.tasks.split(","):
            low, high, n_bound, in_contact, free, successes = [], [], [], [], [], 0
            before, after = [], []
            for seed in seeds:
                env = make(task)
                ctl = make_controller(args.method, env)
                mpc = ctl.mpc  # type: ignore[attr-defined]
                options = dataclasses.replace(mpc.forgetting, eta0=eta0, nu0=args.nu0 or mpc.forgetting.nu0)
                mpc.forgetting, mpc.estimator = options, AdaptiveEstimator(mpc.dx, mpc.du, options)
                if args.guard is not None:
                    mpc.guard = args.guard
                r = run_episode(env, ctl, seed)
                successes += r.success
                beta, N = np.array(r.diagnostics["beta"]), np.array(r.diagnostics["N"])
                # contacts[t] follows action t; the rule sees that step at act t + 1
                contact = np.r_[False, np.array(r.contacts[:-1], dtype=bool)]
                lo, hi = options.beta_bounds
                low.append(np.mean(beta <= lo + 1e-9))
                high.append(np.mean(beta >= hi - 1e-9))
                n_bound.append(np.mean((N <= options.n_bounds[0] * (1 + 1e-9)) | (N >= options.n_bounds[1] * (1 - 1e-9))))
                in_contact += list(beta[contact])
                free += list(beta[~contact])
                if contact[3:].any():  # the first contact after the first steps
                    tc = 3 + int(np.argmax(contact[3:]))
                    before.append(np.mean(beta[max(1, tc - 3):tc]))
                    after.append(np.min(beta[tc:tc + 3]))
            total += successes
            print(f"{label}, {task}: {successes}/{len(seeds)} successes; beta at its floor in "
                  f"{np.mean(low):.0%} of the steps, at its top in {np.mean(high):.0%}; N at a bound in "
                  f"{np.mean(n_bound):.0%}; median beta in contact {np.median(in_contact):.2f}, free "
                  f"{np.median(free):.2f}; at the first contact beta {np.median(before):.2f} -> "
                  f"{np.median(after):.2f} (median of the 3 steps before, of the minimum of the 3 from it)")
        print(f"{label}: {total} successes in all")
    return 0


if __name__ == "__main__":
    sys.exit(main())

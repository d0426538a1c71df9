"""Where the forgetting factor beta and the weight N sit, for a method under
its forgetting rule with another eta0 (or guard, or nu0), on development
seeds (the episode records' per-step diagnostics and contact flags): how
often each sits at a bound, N's spread, and how beta moves at the first
contact of an episode against its median over the episode.

    python bench/research/beta_floor.py --method adapt-nn2-honest-along-plan --eta0 8 --eta0 0.25 --seeds 100-103
"""
from __future__ import annotations

import sys

import numpy as np
from _common import dev_args, dev_parser, seen_contacts, with_rule
from adaptmpc.envs import make
from adaptmpc.experiments.episodes import run_episode


def main() -> int:
    parser = dev_parser(__doc__, seeds="100-103")
    parser.add_argument("--eta0", type=float, action="append", help="eta0 of the rule (default: the method's)")
    parser.add_argument("--nu0", type=float, default=None, help="nu0 of the rule (default: the method's)")
    parser.add_argument("--guard", default="method",
                        help="the divergence guard's ratio, or 'none' (default: the method's)")
    args, seeds = dev_args(parser)
    for eta0 in args.eta0 or [None]:
        total, label = 0, ""
        for task in args.tasks.split(","):
            low, high, n_bound, n_all, in_contact, free, successes = [], [], [], [], [], [], 0
            before, after, median = [], [], []
            for seed in seeds:
                env = make(task)
                ctl = with_rule(args.method, env, eta0, args.nu0, args.guard)
                options = ctl.mpc.options.forgetting
                label = f"{args.method}, eta0 {options.eta0:g}, nu0 {options.nu0:g}, guard {ctl.mpc.options.guard}"
                r = run_episode(env, ctl, seed)
                successes += r.success
                beta, N = np.array(r.diagnostics["beta"]), np.array(r.diagnostics["N"])
                contact = seen_contacts(r)
                lo, hi = options.beta_bounds
                low.append(np.mean(beta <= lo + 1e-9))
                high.append(np.mean(beta >= hi - 1e-9))
                n_bound.append(np.mean((N <= options.n_bounds[0] * (1 + 1e-9)) | (N >= options.n_bounds[1] * (1 - 1e-9))))
                n_all += list(N[1:])
                in_contact += list(beta[contact])
                free += list(beta[~contact])
                if contact[3:].any():  # the first contact after the first steps
                    tc = 3 + int(np.argmax(contact[3:]))
                    before.append(np.mean(beta[max(1, tc - 3):tc]))
                    after.append(np.mean(beta[tc:tc + 3]))
                    median.append(np.median(beta[1:]))
            total += successes
            print(f"{label}, {task}: {successes}/{len(seeds)} successes; beta at its floor in {np.mean(low):.0%} of "
                  f"the steps, at its top in {np.mean(high):.0%}; N at a bound in {np.mean(n_bound):.0%}, N 5/50/95 % "
                  f"{'/'.join(f'{v:.2g}' for v in np.percentile(n_all, [5, 50, 95]))}; median beta in contact "
                  f"{np.median(in_contact):.2f}, free {np.median(free):.2f}; at the first contact, medians over the "
                  f"episodes of beta's mean over the 3 steps before {np.median(before):.2f}, over the 3 from it "
                  f"{np.median(after):.2f}, of beta's median over the episode {np.median(median):.2f}")
        print(f"{label}: {total} successes in all")
    return 0


if __name__ == "__main__":
    sys.exit(main())

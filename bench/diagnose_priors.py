"""Which part of a prior's local model limits the adaptive controllers?

Runs the adaptive methods' planner (iLQR, one local model reused over the
horizon, as AdaptiveMPC does) on development seeds (100.., never the trial
seeds) under hybrid models built at every step from the simulator's exact
one-step Jacobian F* (finite differences at the current state and planned
action) and a prior's Jacobian G:

  exact        F*                                    (the best a local model can do)
  prior        G, offset set so the model is exact at the current (x, u)
  prior+points G with the exact rows of the point positions (x[14:23])
  prior+A      G's torque columns, exact state columns

and prints successes per task for each, for the linear prior (fitted
hold-one-out to DATA) and the shipped network #2.

    python bench/diagnose_priors.py [--data data] [--seeds 16] [--workers 2]
"""

from __future__ import annotations

import argparse
import multiprocessing
import sys
from pathlib import Path

import numpy as np

from adaptmpc.core import condition_gaussian
from adaptmpc.envs import TASKS, make
from adaptmpc.controllers.oracle import OracleMPC
from adaptmpc.experiments.episodes import run_episode
from adaptmpc.experiments.prior_cache import hold_one_out_prior, network_prior
from adaptmpc.priors import PriorContext

MODES = ("exact", "prior", "prior+points", "prior+A")


class HybridMPC(OracleMPC):
    def __init__(self, env, prior, mode: str) -> None:
        super().__init__(env, linearize="current")
        self.prior, self.mode = prior, mode
        self.x_prev = self.u_prev = None

    def reset(self, x0: np.ndarray, *, seed: int | None = None) -> None:
        super().reset(x0, seed=seed)
        self.x_prev = self.u_prev = None

    def act(self, x: np.ndarray) -> np.ndarray:
        u_plan = self.planner.U[0]
        F_true, f_true = self.linearize(x, u_plan)
        z = np.r_[x, u_plan]
        if self.mode == "exact":
            F = F_true
        else:
            ctx = PriorContext(x=x, u=u_plan, x_prev=self.x_prev, u_prev=self.u_prev)
            if hasattr(self.prior, "linearize"):
                G = self.prior.linearize(ctx)[1]
            else:
                p = self.prior.evaluate(ctx)
                G = condition_gaussian(p.mu0, p.Phi / p.n0, x.size + u_plan.size).Fxu
            F = G.copy()
            if self.mode == "prior+points":
                F[14:23, :32] = F_true[14:23, :32]
            elif self.mode == "prior+A":
                F[:, :32] = F_true[:, :32]
        f = F_true @ z + f_true - F @ z  # exact at the current (x, u)
        u = self.planner.plan(x, F, f)[1]
        self.x_prev, self.u_prev = x, u
        return u


def _job(job: tuple[str, str, str, int, str]) -> tuple[str, str, str, bool]:
    prior_name, mode, task, seed, data = job
    env = make(task)
    prior = None
    if mode != "exact":
        prior = network_prior("nn2", task) if prior_name == "nn2" else hold_one_out_prior("linear", task, Path(data))
    res = run_episode(env, HybridMPC(env, prior, mode), seed)
    return prior_name, mode, task, res.success


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", type=Path, default=Path("data"))
    parser.add_argument("--seeds", type=int, default=16, help="development seeds 100 .. 100 + SEEDS - 1")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    import torch

    torch.set_num_threads(1)
    for task in TASKS:  # fit once, before the workers fork
        hold_one_out_prior("linear", task, args.data)
    seeds = range(100, 100 + args.seeds)
    jobs = [("-", "exact", t, s, str(args.data)) for t in TASKS for s in seeds]
    jobs += [(p, m, t, s, str(args.data)) for p in ("linear", "nn2") for m in MODES[1:] for t in TASKS for s in seeds]
    with multiprocessing.get_context("fork").Pool(args.workers) as pool:
        results = pool.map(_job, jobs, chunksize=4)
    print(f"successes on development seeds {seeds[0]}..{seeds[-1]} per task ({', '.join(TASKS)}):")
    for p, m in [("-", "exact")] + [(p, m) for p in ("linear", "nn2") for m in MODES[1:]]:
        per = [sum(r[3] for r in results if r[:3] == (p, m, t)) for t in TASKS]
        label = "exact Jacobian" if m == "exact" else f"{p} prior, {m}"
        print(f"  {label:28s} {per}  total {sum(per)}/{len(per) * len(seeds)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

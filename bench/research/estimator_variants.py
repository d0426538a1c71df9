"""Variants of the online estimator on development seeds: the forgetting
rule's order (the paper's, rho after p_t is absorbed, or rho from the
predictions made before), the weight of the initial moments (the paper's
exponential average, or an average normalised over the samples seen with
the initial moments counting as INIT samples), the prior strength alpha and
the divergence guard's ratio (guard=R, or guard=none for off).
A NumPy estimator (a research copy of the reference twin) replaces the
controller's.

    python bench/research/estimator_variants.py --method adapt-nn2 --seeds 100-115
        --variant paper --variant order=first --variant order=first,init=1 --variant alpha=1 ...
    python bench/research/estimator_variants.py --method adapt-nn2-honest --data data --variant guard=3 --variant guard=none
"""
from __future__ import annotations

import argparse
import dataclasses
import logging
import multiprocessing
import sys
from pathlib import Path

import numpy as np

from adaptmpc.core import (DegenerateCovarianceError, EstimatorStep, ForgettingOptions, ForgettingUpdate,
                           condition_gaussian, niw_map)
from adaptmpc.envs import TASKS, make
from adaptmpc.experiments.episodes import run_episode
from adaptmpc.experiments.evaluate import single_threaded
from adaptmpc.experiments.methods import TaskAdaptiveMPC, make_controller
from adaptmpc.experiments.methods import method as method_spec
from adaptmpc.experiments.variants import use_variants

use_variants(Path(__file__).with_name("variants.toml"))  # the project's variants, by name


class Estimator:
    def __init__(self, dx: int, du: int, options: ForgettingOptions, order: str = "paper",
                 init: float | None = None, rho_of: str = "emp") -> None:
        self.dx, self.du, self.o, self.order, self.init, self.rho_of = dx, du, options, order, init, rho_of
        self.m = 1.0
        self.reset(np.zeros(2 * dx + du), np.eye(2 * dx + du))

    def reset(self, mean, cov) -> None:
        self.mu = np.array(mean, float)
        self.D = np.array(cov, float) + np.outer(mean, mean)
        self.count = self.init
        self.beta, self.N = self.o.beta_init, self.o.n_init
        self.last_forgetting = (ForgettingUpdate(self.beta, self.N, np.nan, np.nan, np.nan), False)

    @property
    def cov(self):
        return self.D - np.outer(self.mu, self.mu)

    def _absorb(self, p, beta) -> None:
        if self.count is None:
            w = 1.0 - beta
        else:
            self.count = beta * self.count + 1.0
            w = 1.0 / self.count
        self.mu = (1 - w) * self.mu + w * p
        self.D = (1 - w) * self.D + w * np.outer(p, p)

    def _predict(self, mu, Sigma, xu):
        n = self.dx + self.du
        m = condition_gaussian(mu, Sigma, n, self.o.ridge)
        return m.Fxu @ xu + m.fc

    def _rule(self, p, Phi, mu0, n0):
        n = self.dx + self.du
        xu, x = p[:n], p[n:]
        try:
            if self.rho_of == "post":  # the posterior (prior + data, current N) against the prior
                mu, Sigma = niw_map(self.mu, self.cov, self.N, Phi, mu0, self.m, n0)
                e_emp = float(np.sum((self._predict(mu, Sigma, xu) - x) ** 2))
            else:
                e_emp = float(np.sum((self._predict(self.mu, self.cov, xu) - x) ** 2))
            e_pri = float(np.sum((self._predict(mu0, Phi / n0, xu) - x) ** 2))
        except DegenerateCovarianceError:
            return ForgettingUpdate(self.o.beta_bounds[0], self.o.n_bounds[0], np.nan, np.nan, np.nan), True
        rho = (e_emp + 1e-12) / (e_pri + 1e-12)
        beta = float(np.clip(1 - self.o.eta0 * rho, *self.o.beta_bounds))
        N = float(np.clip(self.o.nu0 / rho, *self.o.n_bounds))
        return ForgettingUpdate(beta, N, rho, e_emp, e_pri), False

    def step(self, p, Phi, mu0, m, n0):
        self.m = m
        if self.order == "paper":
            self._absorb(p, self.beta)
            f, fb = self._rule(p, Phi, mu0, n0)
        else:  # predict x_t before p_t is absorbed, then absorb with the new beta
            f, fb = self._rule(p, Phi, mu0, n0)
            self._absorb(p, f.beta)
        self.beta, self.N = f.beta, f.N
        self.last_forgetting = (f, fb)
        return EstimatorStep(self._dynamics(Phi, mu0, m, n0), f, fb)

    def posterior(self, Phi, mu0, m, n0):
        f = ForgettingUpdate(self.beta, self.N, np.nan, np.nan, np.nan)
        return EstimatorStep(self._dynamics(Phi, mu0, m, n0), f, False)

    def _dynamics(self, Phi, mu0, m, n0):
        mu, Sigma = niw_map(self.mu, self.cov, self.N, Phi, mu0, m, n0)
        return condition_gaussian(mu, Sigma, self.dx + self.du, self.o.ridge)


def parse(spec: str) -> dict[str, str]:
    return dict(kv.split("=") for kv in spec.split(",") if "=" in kv)


def job(args: tuple[str, str, str, int, str | None]) -> tuple[str, str, bool]:
    method, spec, task, seed, data = args
    logging.disable(logging.WARNING)
    single_threaded(True)  # two workers with two torch threads each ran ~15x slower
    opts = parse(spec)
    env = make(task)
    base = make_controller(method, env, None if data is None else Path(data))
    base_method = method_spec(method)
    kw: dict = {k: float(v) for k, v in opts.items() if k in ("eta0", "nu0")}
    if "nmax" in opts or "nmin" in opts:
        kw["n_bounds"] = (float(opts.get("nmin", 0.1)), float(opts.get("nmax", 1e4)))
    if "bmin" in opts or "bmax" in opts:
        kw["beta_bounds"] = (float(opts.get("bmin", 0.1)), float(opts.get("bmax", 0.99)))
        kw["beta_init"] = min(max(0.9, kw["beta_bounds"][0]), kw["beta_bounds"][1])
    options = base_method.options  # unscaled: TaskAdaptiveMPC applies exploration_for once
    fo = ForgettingOptions(**kw) if kw else options.forgetting  # the method's own rule unless an option changes it
    options = dataclasses.replace(options, forgetting=fo)
    if "guard" in opts:  # the divergence guard's ratio ("none": off)
        options = dataclasses.replace(options, guard=None if opts["guard"] == "none" else float(opts["guard"]))
    if "alpha" in opts:
        base.mpc.prior.alpha = float(opts["alpha"])  # a prototype's knob: the prior object, not the method
    ctl = TaskAdaptiveMPC(env, base.mpc.prior, options)
    mpc = ctl.mpc
    if opts.get("order", "paper") != "paper" or "init" in opts or opts.get("numpy") == "1" or "rho" in opts \
            or (bool(kw) and fo != ForgettingOptions()):
        # a prototype estimator (another class, not an option): swapped in for this study only
        mpc.estimator = Estimator(mpc.dx, mpc.du, fo, opts.get("order", "paper"),
                                  float(opts["init"]) if "init" in opts else None, opts.get("rho", "emp"))
    res = run_episode(env, ctl, seed, method=method)
    return spec, task, res.success


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--method", default="adapt-nn2")
    ap.add_argument("--seeds", default="100-115")
    ap.add_argument("--variant", action="append", required=True)
    ap.add_argument("--data", default=None)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    lo, hi = (int(v) for v in args.seeds.split("-"))
    jobs = [(args.method, v, t, s, args.data) for v in args.variant for t in TASKS for s in range(lo, hi + 1)]
    with multiprocessing.get_context("fork").Pool(args.workers) as pool:
        results = pool.map(job, jobs, chunksize=2)
    for v in args.variant:
        per = [sum(r[2] for r in results if r[0] == v and r[1] == t) for t in TASKS]
        print(f"{args.method} {v:40s} {per} total {sum(per)}/{len(per) * (hi - lo + 1)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

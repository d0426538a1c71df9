"""Why the learned methods fail insert-cross, on development seeds.

Three experiments (the notebook's entry of 2026-12-14 has their figures):

``mouth``: for each episode of a method, the steps with the object's tip at
the mouth of the hole (between 5 mm below and 10 mm above the fixture's top
face) and how many of them were centred (|x|, |y| error of the tip < 3 mm),
had the yaw (rotation of the object about the vertical, from the side point)
below 5 degrees, the tilt of its axis from the vertical below 5 degrees, and
the medians of |yaw|, tilt and the tip's speed there. Options change the
scene or the cost for a diagnosis only (never for an evaluation):
``--friction S`` scales every sliding friction coefficient; ``--side-lever L``
lets the controller see the side point L times farther from the axis point,
``--axis-lever L`` the axis point L times farther from the tip (exact linear
maps of the state, applied to the prior and the targets too: yaw, or tilt,
then weighs L^2 times more in the cost).

``oracle``: the oracle's planner under other models: "along" (the oracle: the
simulator's Jacobians along the simulated nominal), "current" (the exact
Jacobian at the current state for the whole horizon: the published method's
one model, with a perfect prior) and "nominal" (that one Jacobian, with
offsets that make each step pass through the simulated nominal).

``relin``: a method with a model per plan step (adapt-nn2s-honest-along-plan) re-linearising
the prior along the plan between iLQR iterations (``--passes`` single
iterations, each followed by a new linearisation, before the usual solve).

    python bench/research/contact_diagnosis.py mouth --method adapt-gp-honest --data data --seeds 100-115
    python bench/research/contact_diagnosis.py mouth --method adapt-gp-honest --data data --side-lever 3
    python bench/research/contact_diagnosis.py oracle --mode along,current,nominal --task all --seeds 100-115
    python bench/research/contact_diagnosis.py relin --method adapt-nn2s-honest-along-plan --passes 0 --passes 1 --task all
"""
from __future__ import annotations

import argparse
import dataclasses
import logging
import multiprocessing
import sys
from pathlib import Path
from typing import Any

import numpy as np
from adaptmpc.controllers.adaptive import AdaptiveMPC
from adaptmpc.controllers.oracle import OracleMPC
from adaptmpc.envs import TASKS, make
from adaptmpc.envs.env import OBS_DIM, POINTS_SLICE, task_cost
from adaptmpc.experiments.cli import _parse_seeds as parse_seeds
from adaptmpc.experiments.episodes import controller_seed, run_episode
from adaptmpc.experiments.evaluate import single_threaded
from adaptmpc.experiments.methods import make_controller, method
from adaptmpc.experiments.variants import use_variants

use_variants(Path(__file__).with_name("variants.toml"))  # the project's variants, by name

TIP, AXIS, SIDE = (14, 23), (17, 26), (20, 29)  # first index of each point's position and velocity


def levers(axis: float, side: float) -> np.ndarray:
    """The state map that moves the axis point ``axis`` times farther from the
    tip, then the side point ``side`` times farther from the (moved) axis
    point, the side point keeping its offset: a rigid body's points stay
    points of the same body."""
    A = np.eye(OBS_DIM)
    for t, a in zip(TIP, AXIS):
        A[a:a + 3, a:a + 3] = axis * np.eye(3)
        A[a:a + 3, t:t + 3] = (1 - axis) * np.eye(3)
    for t, a, s in zip(TIP, AXIS, SIDE):  # side~ = axis~ + side (side - axis)
        A[s:s + 3, :] = A[a:a + 3, :]
        A[s:s + 3, s:s + 3] += side * np.eye(3)
        A[s:s + 3, a:a + 3] -= side * np.eye(3)
    return A


class MappedPrior:
    """A prior seen through the state map T (x~ = T x): exact for any prior."""

    def __init__(self, prior: Any, T: np.ndarray) -> None:
        self.prior, self.T, self.Ti, self.dim = prior, T, np.linalg.inv(T), prior.dim
        du = prior.dim - 2 * OBS_DIM
        self.M = np.eye(prior.dim)
        self.M[:OBS_DIM, :OBS_DIM] = self.M[OBS_DIM + du:, OBS_DIM + du:] = T
        self.Min = np.linalg.inv(self.M[:OBS_DIM + du, :OBS_DIM + du])
        if hasattr(prior, "linearize_along"):
            self.linearize_along = self._along

    def evaluate(self, c: Any) -> Any:
        back = dataclasses.replace(c, x=self.Ti @ c.x, x_prev=None if c.x_prev is None else self.Ti @ c.x_prev)
        p = self.prior.evaluate(back)
        return dataclasses.replace(p, Phi=self.M @ p.Phi @ self.M.T, mu0=self.M @ p.mu0)

    def moments(self) -> tuple[np.ndarray, np.ndarray]:
        mu, S = self.prior.moments()
        return self.M @ mu, self.M @ S @ self.M.T

    def _along(self, Xp: np.ndarray, Up: np.ndarray, X: np.ndarray, U: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        f, J = self.prior.linearize_along(Xp @ self.Ti.T, Up, X @ self.Ti.T, U)
        return f @ self.T.T, np.einsum("ij,tjk,kl->til", self.T, J, self.Min)


class Mapped:
    """A method's adaptive controller that sees the state through T."""

    def __init__(self, env: Any, name: str, data: Path | None, T: np.ndarray) -> None:
        inner = make_controller(name, env, data)
        mpc = inner.mpc
        self.env, self.T, self.P = env, T, T[POINTS_SLICE, POINTS_SLICE]
        self.mpc = AdaptiveMPC(MappedPrior(mpc.prior, T), task_cost(env, self._targets()), mpc.options,
                               u_min=-env.torque_limits, u_max=env.torque_limits, kinematics=mpc.kinematics)

    def _targets(self) -> np.ndarray:
        return (self.P @ self.env.targets_given.ravel()).reshape(3, 3)

    def reset(self, x0: np.ndarray, *, seed: int | None = None) -> None:
        self.mpc.reset(self.T @ x0, seed=seed, targets=self._targets())

    def act(self, x: np.ndarray) -> np.ndarray:
        return self.mpc.act(self.T @ x)


def _mouth(job: tuple[str, str, int, str | None, float, float]) -> dict[str, Any]:
    name, task, seed, data, friction, axis, side = job
    env = make(task)
    env.model.geom_friction[:, 0] *= friction
    data_path = None if data is None else Path(data)
    ctl = Mapped(env, name, data_path, levers(axis, side)) if (axis, side) != (1, 1) else make_controller(name, env, data_path)
    x, info = env.reset(seed=seed)
    ctl.reset(x, seed=controller_seed(env))
    top, rows = env.task.fixture_top, []
    for _ in range(env.max_steps):
        x, _, _, _, info = env.step(ctl.act(x))
        tip, axis, side = x[POINTS_SLICE].reshape(3, 3)
        e = tip - env.targets_true[0]
        lateral, down = side - axis, tip - axis
        rows.append((e[0], e[1], tip[2] - top, np.degrees(np.arctan2(-lateral[0], lateral[1])),
                     np.degrees(np.arccos(-down[2] / np.linalg.norm(down))), np.linalg.norm(x[23:26])))
    r = np.array(rows)
    at = (r[:, 2] < 0.010) & (r[:, 2] > -0.005)
    centred = at & (np.abs(r[:, 0]) < 0.003) & (np.abs(r[:, 1]) < 0.003)
    med = (lambda a: float(np.median(a[at])) if at.any() else float("nan"))
    return {"seed": seed, "success": bool(info["success"]), "mouth": int(at.sum()), "centred": int(centred.sum()),
            "yaw<5": int((at & (np.abs(r[:, 3]) < 5)).sum()), "tilt<5": int((at & (r[:, 4] < 5)).sum()),
            "|yaw|": med(np.abs(r[:, 3])), "tilt": med(r[:, 4]), "speed": med(r[:, 5])}


class _Variant(OracleMPC):
    """The oracle's planner under the models of the ``oracle`` experiment."""

    mode = "along"

    def act(self, x: np.ndarray) -> np.ndarray:
        if self.mode != "nominal":
            return super().act(x)
        U = self.planner.U
        F0, _ = self.linearize(x, U[0])
        X = self.nominal(x, U)
        F = np.repeat(F0[None], U.shape[0], axis=0)
        f = X[1:] - np.einsum("ij,tj->ti", F0, np.concatenate([X[:-1], U], axis=1))
        return self.planner.plan(x, F, f)[1]


class _Relinearised(AdaptiveMPC):
    """A model per plan step, re-linearised along the plan between iLQR iterations."""

    passes = 1

    def _along_plan(self, x: np.ndarray, model: Any) -> tuple[np.ndarray, np.ndarray, str]:
        from adaptmpc.core import ILQR

        planner = self.planner
        if not hasattr(self, "_single"):
            o = planner.options
            self._single = ILQR(o.horizon, planner.dx, planner.du, u_min=planner.u_min, u_max=planner.u_max,
                                gamma=o.gamma, max_iter=1)
        for _ in range(self.passes):
            F, f, tag = super()._along_plan(x, model)
            if tag:
                return F, f, tag
            result = self._single.solve(x, F, f, planner.cost, planner.U)
            if np.all(np.isfinite(result.u)) and result.status.name not in ("NON_FINITE", "NOT_POSITIVE_DEFINITE"):
                planner.U = result.u.copy()
        return super()._along_plan(x, model)


def _oracle(job: tuple[str, str, int]) -> dict[str, Any]:
    mode, task, seed = job
    env = make(task)
    ctl = _Variant(env, linearize="current" if mode == "current" else "along")
    ctl.mode = mode
    r = run_episode(env, ctl, seed)
    return {"variant": mode, "task": task, "seed": seed, "success": r.success}


def _relin(job: tuple[str, int, str, int]) -> dict[str, Any]:
    name, passes, task, seed = job
    env = make(task)
    ctl = make_controller(name, env)
    if passes:
        ctl.mpc.__class__ = _Relinearised
        ctl.mpc.passes = passes
    r = run_episode(env, ctl, seed)
    return {"variant": passes, "task": task, "seed": seed, "success": r.success, "step_ms": 1e3 * r.step_time_mean}


def _init() -> None:
    single_threaded(True)
    logging.disable(logging.WARNING)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("experiment", choices=("mouth", "oracle", "relin"))
    parser.add_argument("--method", default="adapt-gp-honest")
    parser.add_argument("--data", type=Path, default=None)
    parser.add_argument("--task", default="insert-cross", help="a task or 'all'")
    parser.add_argument("--seeds", default="100-115", help="development seeds, e.g. 100-115")
    parser.add_argument("--friction", type=float, default=1.0)
    parser.add_argument("--side-lever", type=float, default=1.0)
    parser.add_argument("--axis-lever", type=float, default=1.0)
    parser.add_argument("--mode", default="along,current,nominal")
    parser.add_argument("--passes", type=int, action="append")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    seeds = parse_seeds(args.seeds)
    if min(seeds) < 100:
        parser.error("use development seeds (>= 100); the trial seeds 0-24 are for evaluations")
    tasks = list(TASKS) if args.task == "all" else [args.task]
    if args.experiment == "mouth":
        if method(args.method).needs_data and args.data is None:
            parser.error(f"{args.method} needs --data")
        jobs: list[Any] = [(args.method, t, s, None if args.data is None else str(args.data), args.friction,
                            args.axis_lever, args.side_lever) for t in tasks for s in seeds]
        fn: Any = _mouth
    elif args.experiment == "oracle":
        jobs, fn = [(m, t, s) for m in args.mode.split(",") for t in tasks for s in seeds], _oracle
    else:
        jobs, fn = [(args.method, p, t, s) for p in (args.passes or [0, 1]) for t in tasks for s in seeds], _relin
    with multiprocessing.Pool(args.workers, initializer=_init) as pool:
        results = pool.map(fn, jobs)
    if args.experiment == "mouth":
        keys = ("mouth", "centred", "yaw<5", "tilt<5")
        print("seed success " + " ".join(keys) + " |yaw| tilt speed (medians at the mouth: deg, deg, m/s)")
        for r in results:
            print(r["seed"], r["success"], *(r[k] for k in keys), f"{r['|yaw|']:.1f} {r['tilt']:.1f} {r['speed']:.2f}")
        print(f"{args.method} (friction x{args.friction:g}, axis lever x{args.axis_lever:g}, side lever x{args.side_lever:g}): "
              f"{sum(r['success'] for r in results)}/{len(results)} successes; steps at the mouth "
              + ", ".join(f"{k} {sum(r[k] for r in results)}" for k in keys))
    else:
        for v in dict.fromkeys(r["variant"] for r in results):
            rs = [r for r in results if r["variant"] == v]
            per = [sum(r["success"] for r in rs if r["task"] == t) for t in tasks]
            extra = f", mean step {np.mean([r['step_ms'] for r in rs]):.2f} ms" if "step_ms" in rs[0] else ""
            print(f"{args.experiment} {v}: {' / '.join(map(str, per))} = {sum(per)}/{len(rs)} ({', '.join(tasks)}){extra}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

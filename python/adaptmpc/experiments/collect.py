"""Collecting prior data: transitions of an earlier method on each task plus
smooth random free-space arm motion, one shard per episode.

* Task episodes: the oracle with exploration noise (``explore_scale`` 1e-3),
  linearised at the current state (fast), from start poses drawn with three
  times the task's joint noise.
* Free-motion episodes (task label "free"): smooth random motion through
  the joint ranges, from the same start poses in the insert-cylinder scene
  (only the held object collides, and only with the fixture, which random
  motion seldom meets). A PD
  law tracks a random joint-space waypoint, drawn anew every 1-2 s at least
  0.2 rad inside each joint's range (within 1.5 rad of the start for the
  continuous rolls), plus low-pass filtered random torques (u_noise <-
  0.8 u_noise + 0.2 w, w uniform within 30 % of the limits) so that the
  torques vary independently of the state. (Purely random torques, as an
  earlier version did, left 69 % of the steps pressed against a joint limit
  and gave the priors little to learn from.)

Episode k of a kind uses seed ``seed + k`` (default seed 10000, far from the
evaluation seeds 0.. and development seeds 100..). Shards are
``OUT/<task>/ep-<seed>.npz``; a shard that exists is not collected again, so
an interrupted collection resumes where it stopped.
"""

from __future__ import annotations

import multiprocessing
import time
from pathlib import Path

import numpy as np

from adaptmpc.data import TransitionDataset
from adaptmpc.envs import TASKS, TASKS_SPECS, arm, make
from adaptmpc.envs.env import ArmTaskEnv

FREE = "free"
# PD gains of the free-motion waypoint tracking (N m / rad, N m s / rad).
_FREE_KP = np.array([40.0, 40.0, 10.0, 10.0, 3.0, 3.0, 3.0])
_FREE_KD = np.array([12.0, 12.0, 2.0, 2.0, 0.4, 0.4, 0.4])


def collection_env(kind: str, seed: int, max_steps: int = 200) -> ArmTaskEnv:
    """The environment an episode of ``kind`` (a task or "free") with
    ``seed`` is collected in, reset with that seed: the same scene, fixture
    position and start pose (so its transitions can be re-linearised)."""
    scene = "insert-cylinder" if kind == FREE else kind
    spec = TASKS_SPECS[scene]
    env = make(spec.replace(joint_noise=3 * spec.joint_noise), max_steps=max_steps)
    env.reset(seed=seed)
    return env


def _episode(job: tuple[str, int, str, int]) -> tuple[str, int]:
    kind, seed, out, max_steps = job
    path = Path(out) / kind / f"ep-{seed}.npz"
    if path.exists():
        return kind, 0
    env = collection_env(kind, seed, max_steps)
    x = env.state()
    rng = np.random.default_rng(seed)
    if kind == FREE:
        controller = None
        u_noise = np.zeros(7)
        q0 = x[:7].copy()
        lo = np.where(np.isfinite(arm.JOINT_LOWER), arm.JOINT_LOWER + 0.2, q0 - 1.5)
        hi = np.where(np.isfinite(arm.JOINT_UPPER), arm.JOINT_UPPER - 0.2, q0 + 1.5)
        target, switch = rng.uniform(lo, hi), 0
    else:
        from adaptmpc.controllers.mpc import MPCOptions
        from adaptmpc.controllers.oracle import OracleMPC

        controller = OracleMPC(env, options=MPCOptions(explore_scale=1e-3), seed=seed, linearize="current")
        controller.reset(x)
    xs, us, xn = [], [], []
    truncated = False
    while not truncated:
        if controller is None:
            if switch <= 0:
                target, switch = rng.uniform(lo, hi), int(rng.integers(20, 41))
            switch -= 1
            u_noise = 0.8 * u_noise + 0.2 * rng.uniform(-0.3, 0.3, 7) * env.torque_limits
            u = _FREE_KP * (target - x[:7]) - _FREE_KD * x[7:14] + u_noise
        else:
            u = controller.act(x)
        x_next, _, _, truncated, _ = env.step(u)
        xs.append(x)
        us.append(np.clip(u, -env.torque_limits, env.torque_limits))
        xn.append(x_next)
        x = x_next
    n = len(xs)
    data = TransitionDataset(np.array(xs), np.array(us), np.array(xn), np.full(n, kind), np.full(n, seed))
    data.save(path, meta={"kind": kind, "seed": seed, "max_steps": max_steps})
    return kind, n


def collect(out: Path, episodes_per_task: int, free_motion: int, workers: int = 1, seed: int = 10_000,
            max_steps: int = 200, tasks: tuple[str, ...] = TASKS, progress: bool = True) -> dict[str, int]:
    """Collects what is missing under ``out``; returns new transitions per kind."""
    jobs = [(t, seed + k, str(out), max_steps) for t in tasks for k in range(episodes_per_task)]
    jobs += [(FREE, seed + k, str(out), max_steps) for k in range(free_motion)]
    counts = {kind: 0 for kind in (*tasks, FREE)}
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(jobs), unit="episode", dynamic_ncols=True)
    pool = multiprocessing.get_context("fork").Pool(workers) if workers > 1 else None
    try:
        results = pool.imap_unordered(_episode, jobs) if pool else map(_episode, jobs)
        for kind, n in results:
            counts[kind] += n
            if bar is not None:
                bar.update(1)
    finally:
        if pool is not None:
            pool.terminate()
        if bar is not None:
            bar.close()
    return counts


def main_collect(out: Path, episodes_per_task: int, free_motion: int, workers: int, seed: int) -> int:
    start = time.perf_counter()
    counts = collect(out, episodes_per_task, free_motion, workers=workers, seed=seed)
    data = TransitionDataset.load(out)
    per_kind = {k: int(np.sum(data.task == k)) for k in data.tasks}
    print(f"collected {sum(counts.values())} new transitions in {time.perf_counter() - start:.0f} s; "
          f"{len(data)} in {out}: {per_kind}")
    return 0

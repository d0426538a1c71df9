"""Collecting prior data: transitions of an earlier method on each task plus
smooth random free-space arm motion, one shard per episode.

* Task episodes: the oracle with exploration noise, its scale drawn per
  episode log-uniformly in [1e-3, 1e-2] (from careful insertions to ones
  that probe and slide along the fixture), linearised at the current state
  (fast), from start poses drawn with three times the task's joint noise.
* Free-motion episodes (task label "free"): smooth random motion of the arm
  without contacts (MuJoCo's contact constraint is disabled in these
  episodes, so the held peg never meets the fixture or the table: an event
  step the prior cannot learn from free motion; joint limits stay), from the
  same start poses in the insert-cylinder scene. A PD law tracks a random
  joint-space waypoint, drawn anew every 1-2 s within ``spread`` of the start
  pose and at least 0.2 rad inside each joint's range, plus low-pass
  filtered random torques (u_noise <- 0.8 u_noise + 0.2 w, w uniform within
  ``speed`` x 30 % of the limits). Each episode draws its ``speed`` (which
  scales the PD gains, the damping by its square root) log-uniformly in
  [0.15, 1] and its ``spread`` uniformly in [0.3, 1.5] rad, so that slow,
  precise motion near the task poses is covered as well as fast wide motion.
  On a robot from a robot file (``robot``), the free-motion law is the
  same waypoint tracking in its terms: a position servo's target offset is
  ``speed`` times the way to the waypoint plus the filtered noise (within
  30 % of the offsets' bounds); a torque robot's torque is that command over
  0.2 rad of its limits, less damping. The folder's ``collection.json``
  records the robot's fingerprint and physics (control step, substeps):
  a folder holds one robot's data.
  (Purely random torques, as an early version did, left 69 % of the steps
  pressed against a joint limit; the previous version, always at full speed
  over the whole range and with contacts, moved the roll joints faster than
  5 rad/s in 8 % of the steps and had a contact in 3.5 %: see
  docs/notebook.md.)

Episode k of a kind uses seed ``seed + k`` (default seed 10000, far from the
evaluation seeds 0.. and development seeds 100..). Shards are
``OUT/<task>/ep-<seed>.npz``; a shard that exists is not collected again, so
an interrupted collection resumes where it stopped. The default size
(600 episodes per task and 2400 of free motion, 200 steps each: 960 000
transitions, 13.3 simulated hours at 20 Hz) is the paper's scale.
"""

from __future__ import annotations

import json
import logging
import multiprocessing
import time
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from adaptmpc._checks import boolean
from adaptmpc.experiments import _ray
from adaptmpc.data import EPISODES_PER_TASK, FREE_MOTION_EPISODES, TransitionDataset
from adaptmpc.envs import TASKS, TASKS_SPECS, make
from adaptmpc.envs.env import ArmTaskEnv
from adaptmpc.envs.robot import RobotInfo

log = logging.getLogger(__name__)

FREE = "free"
# PD gains of the free-motion waypoint tracking (N m / rad, N m s / rad).
_FREE_KP = np.array([40.0, 40.0, 10.0, 10.0, 3.0, 3.0, 3.0])
_FREE_KD = np.array([12.0, 12.0, 2.0, 2.0, 0.4, 0.4, 0.4])


POLICY = 2  # the collection policy's version, in every shard's metadata
# The oracle's exploration scale in task episodes (log-uniform).
_EXPLORE_RANGE = (1e-3, 1e-2)
# Free motion: the speed factor (log-uniform) and the waypoints' spread
# around the start pose in rad (uniform).
_SPEED_RANGE = (0.15, 1.0)
_SPREAD_RANGE = (0.3, 1.5)


def collection_env(kind: str, seed: int, max_steps: int = 200, robot: RobotInfo | None = None) -> ArmTaskEnv:
    """The environment an episode of ``kind`` (a task or "free") with
    ``seed`` is collected in, reset with that seed: the same scene, fixture
    position and start pose, and for free motion no contacts (so its
    transitions can be re-linearised)."""
    import mujoco

    scene = "insert-cylinder" if kind == FREE else kind
    spec = TASKS_SPECS[scene]
    env = make(spec.replace(joint_noise=3 * spec.joint_noise), max_steps=max_steps, robot=robot)
    if kind == FREE:
        env.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    env.reset(seed=seed)
    return env


POLICY_RECORD = "collection.json"


def collection_record(folder: Path) -> dict[str, object] | None:
    """The collection record of ``folder`` (None: none; a ValueError for a
    record that cannot be read)."""
    marker = Path(folder) / POLICY_RECORD
    if not marker.is_file():
        return None
    try:
        record = json.loads(marker.read_text())
    except (ValueError, RecursionError) as err:
        raise ValueError(f"{marker} is not a collection record: {err}") from None
    if not isinstance(record, dict):
        raise ValueError(f"{marker} is not a collection record: not a JSON object")
    return record


def collection_policy(folder: Path) -> int | None:
    """The collection policy recorded in ``folder`` (None: no record; a
    ValueError for a record that cannot be read)."""
    record = collection_record(folder)
    policy = None if record is None else record.get("policy")
    return policy if isinstance(policy, int) and not isinstance(policy, bool) else None


def _robot_record(robot: RobotInfo | None) -> dict[str, object]:
    """What a folder of a robot's data records about it (nothing for the package's arm)."""
    if robot is None:
        return {}
    return {"robot": robot.digest, "robot_name": robot.name, "dt": robot.substeps * robot.timestep,
            "substeps": robot.substeps, "actuation": robot.actuation}


def _machine(digest: object, name: object) -> str:
    return "the package's arm" if digest is None else f"robot {name} ({digest})"


def check_policy(out: Path, robot: RobotInfo | None = None) -> None:
    """Marks ``out`` as collected by this :data:`POLICY` (on ``robot``), or
    raises a ValueError when it holds shards of another policy or robot."""
    marker = out / POLICY_RECORD
    if marker.is_file():
        policy = collection_policy(out)
        if policy != POLICY:
            raise ValueError(f"{out} holds data of collection policy {policy}, this version collects policy "
                             f"{POLICY}: collect into a new folder (or delete {out})")
        record = collection_record(out) or {}
        theirs, ours = record.get("robot"), None if robot is None else robot.digest
        if theirs != ours:
            raise ValueError(f"{out} holds data of {_machine(theirs, record.get('robot_name'))}, this collection is "
                             f"on {_machine(ours, None if robot is None else robot.name)}: collect into a new folder")
        return
    if out.is_dir() and any(out.glob("*/ep-*.npz")):
        raise ValueError(f"{out} holds shards of an earlier collection policy (no {marker.name}): collect into a "
                         f"new folder (or delete {out})")
    out.mkdir(parents=True, exist_ok=True)
    marker.write_text(json.dumps({"policy": POLICY, **_robot_record(robot)}) + "\n")


class _Counter(logging.Handler):
    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.count = 0

    def emit(self, record: logging.LogRecord) -> None:
        self.count += 1


@contextmanager
def _counted_controller_warnings() -> Iterator[_Counter]:
    """The controllers' warnings during one episode, counted instead of
    printed: the oracle's planner falls back (a step without a
    positive-definite Quu applies its warm start) about a dozen times per
    task episode, which would bury the progress bar; the count goes into the
    shard's metadata."""
    logger = logging.getLogger("adaptmpc.controllers")
    counter, propagate = _Counter(), logger.propagate
    logger.addHandler(counter)
    logger.propagate = False
    try:
        yield counter
    finally:
        logger.removeHandler(counter)
        logger.propagate = propagate


def _log_uniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(np.exp(rng.uniform(np.log(lo), np.log(hi))))


def _free_action(env: ArmTaskEnv, x: np.ndarray, target: np.ndarray, speed: float, u_noise: np.ndarray,
                 kp: np.ndarray, kd: np.ndarray) -> np.ndarray:
    """The free-motion law's action (see the module docstring)."""
    n = env.n_joints
    q, dq = x[:n], x[n:2 * n]
    robot = env.robot
    if robot is None:
        u: np.ndarray = kp * (target - q) - kd * dq + u_noise
        return u
    lim = env.torque_limits
    if robot.actuation == "position":  # the servo's own PD tracks q + u
        return np.asarray(np.clip(speed * (target - q) + u_noise, -lim, lim))
    return np.asarray(lim * np.clip(speed * (target - q) / 0.2 - 0.1 * dq, -1.0, 1.0) + u_noise)


_Job = tuple[str, int, str, int, RobotInfo | None]  # kind, seed, out, max_steps, robot


def _shard_path(job: _Job) -> Path:
    kind, seed, out = job[0], job[1], job[2]
    return Path(out) / kind / f"ep-{seed}.npz"


def _episode(job: _Job) -> tuple[str, int, int]:
    """One episode, its shard written here (a process of the local pool)."""
    path = _shard_path(job)
    if path.exists():
        return job[0], 0, 0
    kind, data, meta, warnings = _simulate(job)
    data.save(path, meta=meta)
    return kind, len(data), warnings


_CHECKED_HERE: set[str] = set()  # robot fingerprints this process has found its model files to have


def _check_robot_here(robot: RobotInfo | None) -> None:
    """The robot's model files, as this process finds them (a Ray node's
    own), have the fingerprint the driver's had: else a ValueError naming
    the node, before an episode is simulated on another model."""
    if robot is None or robot.digest in _CHECKED_HERE:
        return
    import socket

    from adaptmpc.envs.robot import robot_digest

    here = robot_digest(robot.spec)
    if here != robot.digest:
        raise ValueError(f"the robot {robot.name}'s model on {socket.gethostname()} has the fingerprint {here}, not "
                         f"{robot.digest} as where the collection started: install the same model files there "
                         "(the same version of the package that ships them)")
    _CHECKED_HERE.add(robot.digest)


def _simulate(job: _Job) -> tuple[str, TransitionDataset, dict[str, object], int]:
    """One episode's transitions and the shard's metadata, the controllers'
    warnings counted: all a shard holds, computed where it runs (a Ray
    worker returns them, and the driver writes the shard)."""
    kind, seed, out, max_steps, robot = job
    _check_robot_here(robot)
    env = collection_env(kind, seed, max_steps, robot)
    x = env.state()
    n = env.n_joints
    rng = np.random.default_rng(seed)
    if kind == FREE:
        controller = None
        u_noise = np.zeros(n)
        q0 = x[:n].copy()
        speed, spread = _log_uniform(rng, *_SPEED_RANGE), float(rng.uniform(*_SPREAD_RANGE))
        kp, kd = speed * _FREE_KP, np.sqrt(speed) * _FREE_KD
        lower, upper = env.joint_lower, env.joint_upper
        lo = np.maximum(q0 - spread, np.where(np.isfinite(lower), lower + 0.2, -np.inf))
        hi = np.minimum(q0 + spread, np.where(np.isfinite(upper), upper - 0.2, np.inf))
        lo, hi = np.minimum(lo, hi), np.maximum(lo, hi)  # a start pose within 0.2 of a limit
        target, switch = rng.uniform(lo, hi), 0
    else:
        from adaptmpc.controllers.mpc import MPCOptions
        from adaptmpc.controllers.oracle import OracleMPC

        explore = _log_uniform(rng, *_EXPLORE_RANGE)
        controller = OracleMPC(env, options=MPCOptions(explore_scale=explore), seed=seed, linearize="current")
        controller.reset(x)
    xs, us, xn = [], [], []
    truncated = False
    with _counted_controller_warnings() as warnings:
        while not truncated:
            if controller is None:
                if switch <= 0:
                    target, switch = rng.uniform(lo, hi), int(rng.integers(20, 41))
                switch -= 1
                u_noise = 0.8 * u_noise + 0.2 * rng.uniform(-0.3, 0.3, n) * speed * env.torque_limits
                u = _free_action(env, x, target, speed, u_noise, kp, kd)
            else:
                u = controller.act(x)
            x_next, _, _, truncated, _ = env.step(u)
            xs.append(x)
            us.append(np.clip(u, -env.torque_limits, env.torque_limits))
            xn.append(x_next)
            x = x_next
    n = len(xs)
    data = TransitionDataset(np.array(xs), np.array(us), np.array(xn), np.full(n, kind), np.full(n, seed))
    meta: dict[str, object] = {"kind": kind, "seed": seed, "max_steps": max_steps, "policy": POLICY,
                               "controller_warnings": warnings.count, **_robot_record(robot)}
    if kind == FREE:
        meta.update(speed=speed, spread=spread, contacts=False)
    else:
        meta.update(explore_scale=explore)
    return kind, data, meta, warnings.count


def _ray_episodes(jobs: list[_Job]) -> Iterator[tuple[str, int, int]]:
    """The jobs as Ray tasks (one CPU each); each shard written here, by the
    driver, as its episode comes back, so that the cluster's nodes need no
    shared folder."""
    for job, (kind, data, meta, warnings) in _ray.as_completed(_simulate, jobs):
        data.save(_shard_path(job), meta=meta)
        yield kind, len(data), warnings


def collect(out: Path, episodes_per_task: int, free_motion: int, workers: int = 1, seed: int = 10_000,
            max_steps: int = 200, tasks: tuple[str, ...] = TASKS, progress: bool = True,
            robot: RobotInfo | None = None, backend: str = "local", address: str | None = None) -> dict[str, int]:
    """Collects what is missing under ``out`` (on ``robot``; None: the
    package's arm); returns new transitions per kind. A folder holds one
    collection policy and one robot: ``out/collection.json`` records them,
    and a folder of another policy's or robot's shards (or of shards from
    before the record existed) is refused with a ValueError before any work.

    backend "local" runs ``workers`` forked processes; "ray" runs the same
    episodes as Ray tasks, on a local Ray instance of ``workers`` CPUs or on
    the cluster at ``address`` (every node needs adaptmpc installed, and the
    robot's model files where the robot file finds them); the episodes
    come back to this process, which writes their shards under ``out``:
    the same shards as a local collection's, resumed the same way."""
    boolean("progress", progress)
    if backend not in ("local", "ray"):
        raise ValueError(f"backend must be 'local' or 'ray', got {backend!r}")
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    check_policy(Path(out), robot)
    jobs: list[_Job] = [(t, seed + k, str(out), max_steps, robot) for t in tasks for k in range(episodes_per_task)]
    jobs += [(FREE, seed + k, str(out), max_steps, robot) for k in range(free_motion)]
    counts = {kind: 0 for kind in (*tasks, FREE)}
    kept = len(jobs)
    jobs = [job for job in jobs if not _shard_path(job).exists()]  # what an earlier run left to do
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=kept, initial=kept - len(jobs), unit="episode", dynamic_ncols=True)
    pool = None
    started_ray = False
    fallbacks = 0
    results: Iterable[tuple[str, int, int]]
    try:
        if backend == "ray" and jobs:
            started_ray = _ray.start(address, workers)
            results = _ray_episodes(jobs)
        else:
            pool = multiprocessing.get_context("fork").Pool(workers) if workers > 1 and jobs else None
            results = pool.imap_unordered(_episode, jobs) if pool else map(_episode, jobs)
        for kind, n, w in results:
            counts[kind] += n
            fallbacks += w
            if bar is not None:
                bar.update(1)
    finally:
        if pool is not None:
            pool.terminate()
        _ray.stop(started_ray)
        if bar is not None:
            bar.close()
    if fallbacks:
        log.warning("the controllers warned %d times in the new episodes (the oracle's planner falling back to its "
                    "warm start where no Quu was positive definite, about a dozen times per task episode); each "
                    "shard's metadata counts its own (controller_warnings)", fallbacks)
    return counts


def main_collect(out: Path, episodes_per_task: int, free_motion: int, workers: int, seed: int,
                 robot: RobotInfo | None = None, backend: str = "local", address: str | None = None) -> int:
    start = time.perf_counter()
    counts = collect(out, episodes_per_task, free_motion, workers=workers, seed=seed, robot=robot, backend=backend,
                     address=address)
    data = TransitionDataset.load(out)
    per_kind = {k: int(np.sum(data.task == k)) for k in data.tasks}
    print(f"collected {sum(counts.values())} new transitions in {time.perf_counter() - start:.0f} s; "
          f"{len(data)} in {out}: {per_kind}")
    return 0

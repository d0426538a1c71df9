"""Evaluating methods on tasks: every (task, method, seed) episode not yet
recorded runs on a local pool of forked processes or as Ray tasks, and its
record is appended to ``OUT/episodes.jsonl`` as soon as it finishes, so an
interrupted evaluation resumes where it stopped. The records are identical
whichever executor runs them.
"""

from __future__ import annotations

import multiprocessing
import signal
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from adaptmpc._checks import boolean
from adaptmpc.experiments import _ray
from adaptmpc.experiments import records
from adaptmpc.experiments.methods import Method, aliases_of, make_controller, method
from adaptmpc.experiments.prior_cache import (
    NETWORK_PRIORS,
    hold_one_out_prior,
    network_prior,
    prior_digest,
    prior_task,
)

if TYPE_CHECKING:
    from adaptmpc.envs.env import ArmTaskEnv
    from adaptmpc.envs.robot import RobotInfo
    from adaptmpc.envs.specs import TaskSpec

# task, its fingerprint, method (the entry itself: a Ray worker has not loaded
# the driver's variants), seed, data, priors, target error, the prior's
# digest, the robot (None: the package's arm)
Job = tuple["TaskSpec", str, Method, int, str | None, str | None, float, str | None, "RobotInfo | None"]

_ENVS: dict[tuple[TaskSpec, float, str | None], ArmTaskEnv] = {}


def single_threaded(torch_too: bool) -> None:
    """One thread for BLAS (and torch): a control step's linear algebra is
    small, so threads only contend, with each other and with other workers
    (two 2-thread BLAS pools on two cores ran ~5x slower; the
    adapt-nn2s-tv step (then the demo's method) took 28.6 ms on average with torch's two threads
    beside a running evaluation)."""
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)
    if torch_too:
        import torch

        torch.set_num_threads(1)


def _worker_init() -> None:
    """A pool worker ignores Ctrl-C: the terminal sends it to the whole
    group, and the driver, which handles it (one line, the pool
    terminated), is the one to stop."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _run_job(job: Job) -> records.Record:
    from adaptmpc.envs import make
    from adaptmpc.experiments.episodes import package_versions, run_episode

    task, digest, spec, seed, data, priors, target_error, prior, robot = job
    single_threaded(spec.prior in NETWORK_PRIORS)
    key = (task, target_error, None if robot is None else robot.digest)
    env = _ENVS.get(key)
    if env is None:
        env = _ENVS[key] = make(task, target_error=target_error, robot=robot)
    controller = make_controller(spec, env, None if data is None else Path(data),
                                 None if priors is None else Path(priors))
    if spec.prior in NETWORK_PRIORS:  # the prior the records name, not files changed since
        loaded = network_prior(str(spec.prior), prior_task(task), None if priors is None else Path(priors)).digest
        if loaded != prior:
            raise ValueError(f"priors: the network prior {spec.prior} for {task.name} changed during the run ({prior}, "
                             f"now {loaded}); run again once the folder is no longer being written")
    rec = run_episode(env, controller, seed, method=spec.name).to_json()
    rec["versions"] = package_versions()
    rec["target_error"] = target_error
    rec["task_spec"] = digest  # computed by the driver: a worker of another version writes the same
    rec["prior"] = prior  # the same
    if robot is not None:  # the package's arm's records have no robot field
        rec["robot"] = robot.digest
    return rec


def _ray_results(jobs: list[Job]) -> Iterator[records.Record]:
    """The jobs as Ray tasks (one CPU each), yielded as each finishes."""
    for _, rec in _ray.as_completed(_run_job, jobs):
        yield rec


def evaluate(tasks: Iterable[str | TaskSpec], methods: Iterable[str], seeds: Iterable[int], out: Path,
             workers: int = 1, progress: bool = True, data: Path | None = None,
             priors: Path | None = None, target_error: float = 0.0, backend: str = "local",
             address: str | None = None, robot: RobotInfo | None = None,
             task_defaults: bool = True) -> Iterator[records.Record]:
    """Runs every (task, method, seed) not yet in ``out/episodes.jsonl``,
    appending each record as it finishes; yields the new records. A task is
    a registered task's name, a :class:`~adaptmpc.envs.TaskSpec` or a TOML
    task file's path (:func:`~adaptmpc.envs.taskfile.resolve_task`); the
    records name it by its ``name``. On ``robot`` a task's name gives the
    task with the robot file's ``[tasks]`` options (the UR5e's approach
    tasks) unless ``task_defaults`` is False. With
    ``target_error`` the controllers are given targets shifted by that much
    (the robustness protocol); keep one ``out`` per target error.

    backend "local" runs ``workers`` forked processes; "ray" runs the same
    episodes as Ray tasks, on a local Ray instance of ``workers`` CPUs or on
    the cluster at ``address`` (every node needs adaptmpc installed and the
    prior data at the same path; priors are fitted here first and cached
    beside the data). With ``robot`` (:func:`~adaptmpc.envs.robot.inspect_robot`
    of a robot file) the tasks run on that robot instead of the package's
    arm, and the records carry its fingerprint: a folder never mixes robots.

    The arguments are checked when ``evaluate`` is called, before any
    episode runs (the records come as they finish, from the returned
    iterator); each task, method and seed runs once however often it is
    listed, and a second evaluation writing into the same ``out`` at the same
    time is refused (:class:`~adaptmpc.experiments.records.RecordsInUseError`,
    raised by the first ``next``). The records file stays locked until the
    iterator is exhausted or closed: consume it fully, or close it
    (``it.close()``, or ``contextlib.closing``) when stopping early."""
    if backend not in ("local", "ray"):
        raise ValueError(f"backend must be 'local' or 'ray', got {backend!r}")
    if isinstance(target_error, bool) or not isinstance(target_error, (int, float, np.integer, np.floating)):
        raise TypeError(f"target_error must be a number (metres), got {type(target_error).__name__}")
    if not (np.isfinite(target_error) and target_error >= 0):
        raise ValueError(f"target_error must be finite and >= 0, got {target_error}")
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    boolean("progress", progress)
    for name, given in (("tasks", tasks), ("methods", methods), ("seeds", seeds)):
        if isinstance(given, (str, bytes)) or not isinstance(given, Iterable):
            raise TypeError(f"{name} must be a list, got {type(given).__name__} {given!r}")
    # Each task, method and seed once, in the order given; a method by its
    # id (an old id names the method it became).
    methods = list(dict.fromkeys(method(name).name for name in methods))  # the tasks: once each by resolve_tasks
    seeds = list(dict.fromkeys(seeds))
    for seed in seeds:
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seeds must be non-negative integers, got {seed!r}")
    from adaptmpc.envs.taskfile import resolve_tasks

    try:
        resolved = resolve_tasks(tasks, robot=robot, task_defaults=task_defaults)
    except ValueError as err:
        raise ValueError(f"tasks: {err}") from None
    specs = {name: method(name) for name in methods}
    for name, spec in specs.items():
        if spec.needs_data and data is None:
            raise ValueError(f"{name} fits its prior to prior data: give data (--data)")
    if robot is not None:
        from adaptmpc.envs.robot import RobotInfo

        if not isinstance(robot, RobotInfo):
            raise TypeError(f"robot must be None or a RobotInfo (inspect_robot of a robot file), got "
                            f"{type(robot).__name__}")
        networks = [name for name, spec in specs.items() if spec.prior in NETWORK_PRIORS]
        if networks and priors is None:
            from adaptmpc.priors.serialization import shipped_robot_priors

            priors = shipped_robot_priors(robot.digest)
            if priors is None:
                raise ValueError(f"{', '.join(networks)}: no network priors are shipped for the robot {robot.name} "
                                 f"({robot.digest}); give priors trained on its own data (--priors)")
    _check_priors_fit(specs, resolved, data, priors, robot)
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(f"out must be a folder for {records.RECORDS_FILE}, but {out} is a file")
    return _evaluate(out, resolved, methods, specs, [int(seed) for seed in seeds], int(workers), progress, data, priors,
                     float(target_error), backend, address, robot)


def _check_priors_fit(specs: dict[str, Method], tasks: list[TaskSpec], data: Path | None, priors: Path | None,
                      robot: RobotInfo | None) -> None:
    """Before any work: each network prior a method will load is one of the
    robot's (its sizes, and the robot whose data trained it where the file
    says), and prior data to fit are of the robot too (their collection
    record's). A ValueError names --priors or --data."""
    from adaptmpc.envs.robot import describe_robot
    from adaptmpc.experiments.prior_cache import check_network_fits, check_priors_folder
    from adaptmpc.experiments.training import data_record

    check_priors_folder(priors)
    digest = None if robot is None else robot.digest
    for spec in specs.values():
        if spec.prior in NETWORK_PRIORS:
            for t in tasks:
                try:
                    prior = network_prior(str(spec.prior), prior_task(t), priors)
                except FileNotFoundError as err:
                    raise ValueError(f"priors: {err}") from None
                check_network_fits(prior, robot)
        elif spec.needs_data and data is not None:
            record = data_record(Path(data))  # (data of your own, without one, are taken as they are)
            theirs = None if record is None else record.get("robot")
            if record is not None and theirs != digest:
                whose = describe_robot(None if theirs is None else str(theirs), str(record.get("robot_name")))
                mine = describe_robot(digest, None if robot is None else robot.name)
                raise ValueError(f"data: {data} holds prior data of {whose}; this evaluation runs on {mine}: give "
                                 "data collected on it (--data)")


def _evaluate(out: Path, tasks: list[TaskSpec], methods: list[str], specs: dict[str, Method], seeds: list[int],
              workers: int, progress: bool, data: Path | None, priors: Path | None, target_error: float,
              backend: str, address: str | None, robot: RobotInfo | None) -> Iterator[records.Record]:
    from adaptmpc import __version__
    from adaptmpc.envs.taskfile import task_digest

    out.mkdir(parents=True, exist_ok=True)
    digests = {t.name: task_digest(t) for t in tasks}
    # What made an episode of each (task, method): a record of the folder
    # made otherwise is refused, never resumed as this run's.
    prior_ids = {(t.name, m): None if specs[m].prior is None else
                 prior_digest(str(specs[m].prior), prior_task(t), data, priors) for t in tasks for m in methods}
    renamed = aliases_of(specs)  # records written under a method's old id count as the method's

    machine = records.ABSENT if robot is None else robot.digest  # the robot's fingerprint, or none

    def expect_for(rec: records.Record) -> dict[str, object]:
        task, name = str(rec["task"]), str(renamed.get(rec["method"], rec["method"]))
        if (task, name) in prior_ids:
            return {"task_spec": digests[task], "prior": prior_ids[(task, name)], "versions.adaptmpc": __version__,
                    "robot": machine}
        return {"task_spec": digests[task], "robot": machine} if task in digests else {"robot": machine}

    with records.RecordLog(out / records.RECORDS_FILE, expect={"target_error": target_error},
                           expect_for=expect_for) as record_log:
        yield from _run(record_log, tasks, digests, prior_ids, methods, specs, seeds, workers, progress, data, priors,
                        target_error, backend, address, robot)


def _run(record_log: records.RecordLog, tasks: list[TaskSpec], digests: dict[str, str],
         prior_ids: dict[tuple[str, str], str | None], methods: list[str], specs: dict[str, Method], seeds: list[int],
         workers: int, progress: bool, data: Path | None, priors: Path | None, target_error: float, backend: str,
         address: str | None, robot: RobotInfo | None) -> Iterator[records.Record]:
    renamed = aliases_of(specs)
    done = {(t, renamed.get(m, m), s) for t, m, s in record_log.completed}
    data_arg = None if data is None else str(data)
    priors_arg = None if priors is None else str(priors)
    jobs: list[Job] = [(t, digests[t.name], specs[m], s, data_arg, priors_arg, float(target_error),
                        prior_ids[(t.name, m)], robot) for t in tasks for m in methods for s in seeds
                       if (t.name, m, s) not in done]
    # Fit (or load) every prior once here: forked workers inherit them
    # instead of each fitting the same prior.
    for t, m in sorted({(prior_task(j[0]), j[2].name) for j in jobs}):
        spec = specs[m]
        if spec.needs_data:
            assert spec.prior is not None and data is not None  # checked by evaluate
            hold_one_out_prior(spec.prior, t, data)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(jobs), unit="episode", dynamic_ncols=True)
    successes = 0
    pool = None
    started_ray = False
    results: Iterable[records.Record]
    if backend == "ray":
        started_ray = _ray.start(address, workers)
        results = _ray_results(jobs)
    else:
        pool = multiprocessing.get_context("fork").Pool(workers, _worker_init) if workers > 1 else None
        results = pool.imap_unordered(_run_job, jobs) if pool else map(_run_job, jobs)
    try:
        for rec in results:
            record_log.append(rec)
            successes += rec["success"]
            if bar is not None:
                bar.update(1)
                bar.set_postfix(successes=successes)
            yield rec
    finally:
        if pool is not None:
            pool.terminate()
        _ray.stop(started_ray)
        if bar is not None:
            bar.close()


__all__ = ["evaluate"]

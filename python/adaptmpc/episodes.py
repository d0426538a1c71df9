"""Running episodes: the controller protocol, one-episode runner with its
record, and the evaluation loop that writes one JSON line per episode as it
finishes and resumes after an interruption."""

from __future__ import annotations

import json
import multiprocessing
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Protocol

import numpy as np

from adaptmpc.envs import TASKS, make
from adaptmpc.envs.env import ArmTaskEnv, task_cost
from adaptmpc.methods import METHODS, NETWORK_METHODS, PRIOR_METHODS


class Controller(Protocol):
    """What :func:`run_episode` drives: ``reset`` at the start of an episode
    (nothing may be carried over from an earlier one), ``act`` every step."""

    def reset(self, x0: np.ndarray) -> None: ...

    def act(self, x: np.ndarray) -> np.ndarray: ...


class ZeroController:
    """Applies no torque: the baseline that must never succeed."""

    def reset(self, x0: np.ndarray) -> None:
        pass

    def act(self, x: np.ndarray) -> np.ndarray:
        return np.zeros(7)


@dataclass
class EpisodeResult:
    """Everything recorded about one episode."""

    task: str
    method: str
    seed: int
    success: bool
    final_distance: float
    first_success_step: int | None
    distances: list[float] = field(repr=False)
    costs: list[float] = field(repr=False)
    actions: list[list[float]] = field(repr=False)
    wall_time: float = 0.0
    step_time_mean: float = 0.0
    step_time_max: float = 0.0
    # Per-step internals of controllers that keep records (the adaptive ones):
    # beta, N, rho, err_emp, err_prior, estimator_s, prior_s, planner_s.
    diagnostics: dict[str, list[float]] = field(default_factory=dict, repr=False)

    @property
    def time_to_success(self) -> float | None:
        """Seconds until all points were first within the threshold (None: never)."""
        return None if self.first_success_step is None else 0.05 * (self.first_success_step + 1)

    def to_json(self) -> dict[str, Any]:
        rec = asdict(self)
        rec["time_to_success"] = self.time_to_success
        return rec


def package_versions() -> dict[str, str]:
    """Versions of Python and of the packages an episode's result depends on."""
    import platform
    import sys

    import mujoco

    from adaptmpc import __version__

    versions = {"python": platform.python_version(), "adaptmpc": __version__, "numpy": np.__version__,
                "mujoco": mujoco.__version__}
    for name in ("torch", "sklearn"):
        module = sys.modules.get(name)
        if module is not None:
            versions[name] = str(module.__version__)
    return versions


def run_episode(env: ArmTaskEnv, controller: Controller, seed: int, *, method: str = "",
                on_frame: Callable[[np.ndarray], None] | None = None, frame_every: int = 2) -> EpisodeResult:
    """Runs one episode of ``env`` from ``reset(seed=seed)`` to truncation."""
    start = time.perf_counter()
    x, info = env.reset(seed=seed)
    controller.reset(x)
    cost = task_cost(env)
    distances, costs, actions, step_times = [], [], [], []
    first_success = None
    truncated = terminated = False
    t = 0
    while not (truncated or terminated):
        tic = time.perf_counter()
        u = np.asarray(controller.act(x), dtype=float)
        step_times.append(time.perf_counter() - tic)
        applied = np.clip(u, -env.torque_limits, env.torque_limits)  # what the simulator applies
        costs.append(cost.stage(x, applied))
        x, _, terminated, truncated, info = env.step(u)
        distances.append(info["distance"])
        actions.append(applied.tolist())
        if info["success"] and first_success is None:
            first_success = t
        if on_frame is not None and t % frame_every == 0:
            frame = env.render()
            if frame is not None:
                on_frame(frame)
        t += 1
    diagnostics: dict[str, list[float]] = {}
    records = getattr(controller, "records", None)
    if records:
        for name in ("beta", "N", "rho", "err_emp", "err_prior", "estimator_s", "prior_s", "planner_s"):
            diagnostics[name] = [float(getattr(r, name)) for r in records]
    return EpisodeResult(
        diagnostics=diagnostics,
        task=env.task.name, method=method, seed=int(seed), success=bool(info["success"]),
        final_distance=float(info["distance"]), first_success_step=first_success, distances=distances,
        costs=[float(c) for c in costs], actions=actions, wall_time=time.perf_counter() - start,
        step_time_mean=float(np.mean(step_times)), step_time_max=float(np.max(step_times)),
    )


# ----------------------------------------------------------------------------- evaluation


class EnvAdaptive:
    """An :class:`~adaptmpc.adaptive.AdaptiveMPC` bound to an environment:
    every reset hands it the targets given for the new episode and seeds its
    exploration noise from the episode's seed (one draw of the environment's
    generator after its reset), so that an episode is reproducible from its
    seed alone while different episodes explore independently."""

    def __init__(self, env: ArmTaskEnv, prior: Any, **options: Any) -> None:
        from adaptmpc.adaptive import AdaptiveMPC

        self.env = env
        self.mpc = AdaptiveMPC(prior, task_cost(env), u_min=-env.torque_limits, u_max=env.torque_limits, **options)

    def reset(self, x0: np.ndarray) -> None:
        self.mpc.cost.set_targets(self.env.targets_given)
        self.mpc.seed = int(self.env.np_random.integers(2**63))
        self.mpc.reset(x0)

    def act(self, x: np.ndarray) -> np.ndarray:
        return self.mpc.act(x)

    @property
    def records(self) -> list[Any]:
        return self.mpc.records


_PRIOR_CACHE: dict[tuple[str, str, str], Any] = {}


def hold_one_out_prior(method: str, task: str, data: Path) -> Any:
    """The prior of ``method`` fitted to every transition in ``data`` except
    those of ``task`` (one-shot: the prior never saw the task), cached per
    process."""
    from adaptmpc.data import TransitionDataset
    from adaptmpc.priors import GMMPrior, GPPrior, LinearPrior

    kind = "gp" if method in ("gp-only", "adapt-gp") else method  # both GP methods share one fit
    key = (kind, task, str(Path(data).resolve()))
    if key in _PRIOR_CACHE:
        return _PRIOR_CACHE[key]
    # On disk under DATA/.priors/, keyed by the shards' names and sizes and
    # by the fitting code's version, so a prior is refitted exactly when the
    # data or the way priors are fitted change.
    import hashlib
    import pickle

    from adaptmpc.priors import FIT_VERSION

    shards = sorted(p for p in Path(data).rglob("*.npz") if ".priors" not in p.parts)
    key_text = f"fit={FIT_VERSION};" + "".join(f"{p.relative_to(data)}:{p.stat().st_size};" for p in shards)
    digest = hashlib.sha256(key_text.encode()).hexdigest()[:16]
    cache = Path(data) / ".priors" / f"{kind}-{task}-{digest}.pkl"
    if cache.exists():
        prior = pickle.loads(cache.read_bytes())
    else:
        split = TransitionDataset.load(data).excluding(task)
        if task in set(split.task.tolist()):
            raise AssertionError("hold-one-out split contains the held-out task")
        if kind == "gp":
            prior = GPPrior.fit(split, seed=0)
        elif kind == "adapt-linear":
            prior = LinearPrior.fit(split)
        else:
            prior = GMMPrior.fit(split, seed=0)
        cache.parent.mkdir(parents=True, exist_ok=True)
        tmp = cache.with_suffix(".tmp")
        tmp.write_bytes(pickle.dumps(prior))
        tmp.replace(cache)
    _PRIOR_CACHE[key] = prior
    return prior


def network_prior(arch: str, task: str, priors: Path | None = None) -> Any:
    """The network prior ``arch`` trained without ``task`` (from ``priors``,
    default the priors shipped with the package), loaded once per process."""
    from adaptmpc.priors import NetworkPrior
    from adaptmpc.train import shipped_prior

    path = shipped_prior(arch, task, priors)
    key = (arch, task, str(path.resolve()))
    if key not in _PRIOR_CACHE:
        prior = NetworkPrior(path)
        if prior.excluded_task != task or task in prior.manifest["trained_on"]:
            raise ValueError(f"{path} was not trained without {task} (manifest: excluded {prior.excluded_task!r}, "
                             f"trained on {prior.manifest['trained_on']})")
        _PRIOR_CACHE[key] = prior
    return _PRIOR_CACHE[key]


def make_controller(method: str, env: ArmTaskEnv, data: Path | None = None, priors: Path | None = None) -> Controller:
    """The controller called ``method`` for ``env``: the adaptive methods
    with a linear or GMM prior fit it to the prior data in ``data`` without
    ``env``'s task; the network methods load the network trained without it
    from ``priors`` (default: the shipped priors)."""
    if method in NETWORK_METHODS:
        arch = "nn1" if method == "adapt-nn1" else "nn2"
        return EnvAdaptive(env, network_prior(arch, env.task.name, priors), adapt=method != "nn2-only")
    if method == "oracle":
        from adaptmpc.oracle import OracleMPC

        return OracleMPC(env)
    if method == "zero":
        return ZeroController()
    if method in PRIOR_METHODS:
        if data is None:
            raise ValueError(f"{method} needs prior data (--data)")
        return EnvAdaptive(env, hold_one_out_prior(method, env.task.name, data), adapt=method != "gp-only")
    raise ValueError(f"unknown method {method!r}; known: {', '.join(METHODS)}")




def _run_job(job: tuple[str, str, int, str | None, str | None, float]) -> dict[str, Any]:
    task, method, seed, data, priors, target_error = job
    # A control step's linear algebra is small: threads would only contend
    # with the other workers (two 2-thread BLAS pools on two cores ran ~5x slower).
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)
    if method in NETWORK_METHODS:
        import torch

        torch.set_num_threads(1)
    env = _ENV_CACHE.get((task, target_error))
    if env is None:
        env = _ENV_CACHE[(task, target_error)] = make(task, target_error=target_error)
    controller = make_controller(method, env, None if data is None else Path(data),
                                 None if priors is None else Path(priors))
    rec = run_episode(env, controller, seed, method=method).to_json()
    rec["versions"] = package_versions()
    rec["target_error"] = target_error
    return rec


_ENV_CACHE: dict[tuple[str, float], ArmTaskEnv] = {}


def completed(path: Path) -> set[tuple[str, str, int]]:
    """(task, method, seed) of every episode already recorded in ``path``;
    a torn last line (an interrupted write) is ignored and rewritten."""
    done: set[tuple[str, str, int]] = set()
    if not path.exists():
        return done
    good = []
    for line in path.read_text().splitlines():
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue
        done.add((rec["task"], rec["method"], int(rec["seed"])))
        good.append(line)
    path.write_text("".join(g + "\n" for g in good))
    return done


def evaluate(tasks: Iterable[str], methods: Iterable[str], seeds: Iterable[int], out: Path,
             workers: int = 1, progress: bool = True, data: Path | None = None,
             priors: Path | None = None, target_error: float = 0.0, backend: str = "local",
             address: str | None = None) -> Iterator[dict[str, Any]]:
    """Runs every (task, method, seed) not yet in ``out/episodes.jsonl``,
    appending each record as it finishes; yields the new records. With
    ``target_error`` the controllers are given targets shifted by that much
    (the robustness protocol); keep one ``out`` per target error.

    backend "local" runs ``workers`` forked processes; "ray" runs the same
    episodes as Ray tasks, on a local Ray instance of ``workers`` CPUs or on
    the cluster at ``address`` (every node needs adaptmpc installed and the
    prior data at the same path; priors are fitted here first and cached
    beside the data). The records are identical either way."""
    if backend not in ("local", "ray"):
        raise ValueError(f"backend must be 'local' or 'ray', got {backend!r}")
    if not (np.isfinite(target_error) and target_error >= 0):
        raise ValueError(f"target_error must be finite and >= 0, got {target_error}")
    methods = list(methods)
    for m in methods:
        if m not in METHODS:
            raise ValueError(f"unknown method {m!r}; known: {', '.join(METHODS)}")
    out.mkdir(parents=True, exist_ok=True)
    path = out / "episodes.jsonl"
    done = completed(path)
    data_arg = None if data is None else str(data)
    priors_arg = None if priors is None else str(priors)
    jobs = [(t, m, s, data_arg, priors_arg, float(target_error)) for t in tasks for m in methods for s in seeds
            if (t, m, s) not in done]
    # Fit (or load) every prior once here: forked workers inherit them
    # instead of each fitting the same prior.
    for t, m in sorted({(j[0], j[1]) for j in jobs}):
        if m in PRIOR_METHODS:
            if data is None:
                raise ValueError(f"{m} needs prior data (--data)")
            hold_one_out_prior(m, t, data)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(jobs), unit="episode", dynamic_ncols=True)
    successes = 0
    pool = None
    started_ray = False
    if backend == "ray":
        import ray

        if not ray.is_initialized():
            ray.init(address=address, num_cpus=None if address else workers, include_dashboard=False,
                     log_to_driver=False, configure_logging=False)
            started_ray = True
        results: Iterable[dict[str, Any]] = _ray_results(jobs)
    else:
        pool = multiprocessing.get_context("fork").Pool(workers) if workers > 1 else None
        results = pool.imap_unordered(_run_job, jobs) if pool else map(_run_job, jobs)
    try:
        with path.open("a") as fh:
            for rec in results:
                fh.write(json.dumps(rec) + "\n")
                fh.flush()
                successes += rec["success"]
                if bar is not None:
                    bar.update(1)
                    bar.set_postfix(successes=successes)
                yield rec
    finally:
        if pool is not None:
            pool.terminate()
        if started_ray:
            import ray

            ray.shutdown()
        if bar is not None:
            bar.close()


def _ray_results(jobs: list[tuple[str, str, int, str | None, str | None, float]]) -> Iterator[dict[str, Any]]:
    """The jobs as Ray tasks (one CPU each), yielded as each finishes."""
    import ray

    remote = ray.remote(num_cpus=1)(_run_job)
    pending = [remote.remote(job) for job in jobs]
    try:
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            yield ray.get(done[0])
    finally:
        for ref in pending:
            ray.cancel(ref, force=True)


def summarise(path: Path) -> dict[tuple[str, str], tuple[int, int]]:
    """{(task, method): (successes, trials)} over the records in ``path``."""
    table: dict[tuple[str, str], list[int]] = {}
    for line in path.read_text().splitlines():
        rec = json.loads(line)
        k = (rec["task"], rec["method"])
        table.setdefault(k, [0, 0])
        table[k][0] += int(rec["success"])
        table[k][1] += 1
    return {k: (v[0], v[1]) for k, v in table.items()}


__all__ = ["Controller", "EnvAdaptive", "EpisodeResult", "METHODS", "NETWORK_METHODS", "PRIOR_METHODS", "TASKS",
           "ZeroController", "evaluate", "hold_one_out_prior", "make_controller", "network_prior", "run_episode",
           "summarise"]

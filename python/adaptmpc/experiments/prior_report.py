"""How good is a prior where the controller needs it? The prior-quality
report: for a prior and held-out transitions (of the task it never saw, and
of free motion it was not trained on), the relative one-step error per state
group and the relative error of its linearisation against the true one.

Every prior is read the way the controller reads it: its NIW parameters at
the context (x_{t-1}, u_{t-1}, x_t, u_t), conditioned on [x_t; u_t] (the
prior's own local model x' ~ Fxu [x; u] + fc, :func:`prior_model`).

* Relative one-step error of a group of coordinates (q, dq, the points,
  their velocities): RMS of x'_pred - x' over the tuples, divided by the RMS
  of the one-step change x' - x. 0 is exact, 1 is "no better than
  predicting no change".
* Relative Jacobian error (on the arm, against the simulator's
  finite-difference linearisation of the 20 Hz step, :func:`arm_truth`):
  the state's point coordinates are functions of the joint state s = [q; dq],
  so both Jacobians are compared as maps of (s, u): the prior's
  ``Fxu[:, :dX] @ E`` (E = dx/ds) and ``Fxu[:, dX:]``. The error of the
  state part is measured on the *change* (d(x' - x)/ds, the identity taken
  out), rows scaled by 1/std of each coordinate's one-step change, columns by
  the std of each input, and reported as the median over the tuples of
  ||W (J_prior - J_true) C|| / ||W J_true C|| (Frobenius), for the state
  columns ("A") and the torque columns ("B") separately.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from adaptmpc.core import condition_gaussian
from adaptmpc.data import TransitionDataset
from adaptmpc.priors.base import DynamicsPrior, PriorContext

# The arm tasks' state groups (docs/method.md, the state layout).
ARM_GROUPS: dict[str, slice] = {"q": slice(0, 7), "dq": slice(7, 14), "points": slice(14, 23),
                                "point vel.": slice(23, 32)}

# The true linearisation of one tuple: (F_s, B, E) with F_s = dx'/ds (dX, nS),
# B = dx'/du (dX, dU) and E = dx/ds (dX, nS), s the true state: the first nS
# coordinates of x (on the arm the joint state [q; dq], nS = 14).
Truth = Callable[[int, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]


def prior_model(prior: DynamicsPrior, x_prev: np.ndarray | None, u_prev: np.ndarray | None, x: np.ndarray,
                u: np.ndarray, ridge: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """(Fxu, fc): the prior's own local model at the context (its NIW
    parameters' Gaussian conditioned on [x; u], as the non-adaptive twin
    plans under it)."""
    params = prior.evaluate(PriorContext(x=x, u=u, x_prev=x_prev, u_prev=u_prev))
    model = condition_gaussian(params.mu0, params.Phi / params.n0, x.shape[0] + u.shape[0], ridge)
    return model.Fxu, model.fc


@dataclass
class PriorQuality:
    """One prior on one set of transitions."""

    errors: dict[str, float]  # relative one-step error per group
    jacobian_A: float = float("nan")  # median relative error of the state part (NaN: not measured)
    jacobian_B: float = float("nan")  # ... of the torque part
    n_tuples: int = 0
    n_jacobians: int = 0
    jacobian_rows: dict[str, tuple[float, float]] = field(default_factory=dict)  # per group (A, B)


def group_errors(pred: np.ndarray, data: TransitionDataset, groups: dict[str, slice]) -> dict[str, float]:
    """Relative one-step error per group: RMS(pred - x') / RMS(x' - x)."""
    change = data.x_next - data.x
    out = {}
    for name, s in groups.items():
        scale = float(np.sqrt(np.mean(change[:, s] ** 2)))
        err = float(np.sqrt(np.mean((pred[:, s] - data.x_next[:, s]) ** 2)))
        out[name] = err / scale if scale > 0 else float("nan")
    return out


def assess(prior: DynamicsPrior, data: TransitionDataset, groups: dict[str, slice] = ARM_GROUPS, *,
           truth: Truth | None = None, jacobian_tuples: int = 0, max_tuples: int = 3000,
           seed: int = 0) -> PriorQuality:
    """The report's figures for ``prior`` on ``data`` (at most ``max_tuples``
    tuples drawn at random, and ``jacobian_tuples`` of them for the Jacobian
    errors when ``truth`` gives the true linearisation of a tuple by index)."""
    for name, value, low in (("max_tuples", max_tuples, 1), ("jacobian_tuples", jacobian_tuples, 0),
                             ("seed", seed, 0)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
            raise ValueError(f"{name} must be an int >= {low}, got {value!r}")
    if len(data) == 0:
        raise ValueError("no transitions to assess the prior on")
    dx_all = data.x.shape[1]
    for name, sl in groups.items():
        if not isinstance(sl, slice) or len(range(dx_all)[sl]) == 0 or (sl.stop is not None and sl.stop > dx_all):
            raise ValueError(f"group {name!r} must be a non-empty slice of the {dx_all} state coordinates, got {sl!r}")
    rng = np.random.default_rng(seed)
    x_prev_all, u_prev_all = data.previous()
    first = np.all(u_prev_all == 0, axis=1) & np.all(x_prev_all == data.x, axis=1)  # no previous step
    pick = np.sort(rng.choice(len(data), size=min(max_tuples, len(data)), replace=False))
    sub = data.select(pick)
    pred = np.empty_like(sub.x)
    models: list[tuple[np.ndarray, np.ndarray]] = []
    for k, i in enumerate(pick):
        ctx_prev = (None, None) if first[i] else (x_prev_all[i], u_prev_all[i])
        Fxu, fc = prior_model(prior, ctx_prev[0], ctx_prev[1], data.x[i], data.u[i])
        pred[k] = Fxu @ np.concatenate([data.x[i], data.u[i]]) + fc
        models.append((Fxu, fc))
    quality = PriorQuality(errors=group_errors(pred, sub, groups), n_tuples=len(pick))
    if truth is None or jacobian_tuples <= 0:
        return quality
    which = rng.choice(len(pick), size=min(jacobian_tuples, len(pick)), replace=False)
    row_scale = 1.0 / (np.std(data.x_next - data.x, axis=0) + 1e-12)
    errs_A: list[float] = []
    errs_B: list[float] = []
    rows: dict[str, tuple[list[float], list[float]]] = {name: ([], []) for name in groups}
    truths = [(k, truth(int(pick[k]), data.x[pick[k]], data.u[pick[k]])) for k in which]
    n_s = truths[0][1][0].shape[1]
    col_s = np.std(data.x[:, :n_s], axis=0)  # the true state s is x's first n_s coordinates
    col_u = np.std(data.u, axis=0)
    for k, (F_true, B_true, E) in truths:
        scaled = scaled_jacobian_errors(models[k][0], (F_true, B_true, E), row_scale, col_s, col_u)
        errs_A.append(_ratio(*scaled[0]))
        errs_B.append(_ratio(*scaled[1]))
        for name, s in groups.items():
            rows[name][0].append(_ratio(scaled[0][0][s], scaled[0][1][s]))
            rows[name][1].append(_ratio(scaled[1][0][s], scaled[1][1][s]))
    quality.jacobian_A = float(np.median(errs_A))
    quality.jacobian_B = float(np.median(errs_B))
    quality.jacobian_rows = {name: (float(np.median(a)), float(np.median(b))) for name, (a, b) in rows.items()}
    quality.n_jacobians = len(which)
    return quality


def _ratio(diff: np.ndarray, ref: np.ndarray) -> float:
    return float(np.linalg.norm(diff) / max(float(np.linalg.norm(ref)), 1e-300))


def scaled_jacobian_errors(Fxu: np.ndarray, true: tuple[np.ndarray, np.ndarray, np.ndarray], row_scale: np.ndarray,
                           col_s: np.ndarray, col_u: np.ndarray) -> tuple[tuple[np.ndarray, np.ndarray],
                                                                          tuple[np.ndarray, np.ndarray]]:
    """((dA, A), (dB, B)): a model's state and torque Jacobians against the
    true ones, as maps of (s, u), on the change x' - x, rows and columns
    scaled (see the module docstring): the error and the reference."""
    F_true, B_true, E = true
    dx = E.shape[0]
    A_model = Fxu[:, :dx] @ E - E  # d(x' - x)/ds
    A_true = F_true - E
    rs = row_scale[:, None]
    return ((rs * (A_model - A_true) * col_s[None, :], rs * A_true * col_s[None, :]),
            (rs * (Fxu[:, dx:] - B_true) * col_u[None, :], rs * B_true * col_u[None, :]))


def jacobian_errors(Fxu: np.ndarray, true: tuple[np.ndarray, np.ndarray, np.ndarray], row_scale: np.ndarray,
                    col_s: np.ndarray, col_u: np.ndarray) -> tuple[float, float]:
    """The relative errors (A, B) of one model's Jacobians (see above)."""
    (dA, nA), (dB, nB) = scaled_jacobian_errors(Fxu, true, row_scale, col_s, col_u)
    return _ratio(dA, nA), _ratio(dB, nB)


def check_report_data(folder: Path) -> list[str]:
    """The warnings of :func:`load_report_data` (which see)."""
    return load_report_data(folder)[1]


def load_report_data(folder: Path) -> tuple[TransitionDataset, list[str]]:
    """The transitions of a report folder and warnings about them, such as
    episodes whose seeds are those of the standard prior data (the priors
    were trained on them). A folder not collected by this version's
    collection policy is refused (ValueError) before it is read: its scenes
    could not be rebuilt for the true Jacobian (policy 1's free motion had
    contacts)."""
    from adaptmpc.data import EPISODES_PER_TASK, FREE_MOTION_EPISODES
    from adaptmpc.experiments.collect import POLICY, POLICY_RECORD, collection_policy

    policy = collection_policy(Path(folder))
    if policy != POLICY:
        raise ValueError(f"{folder} was not collected by collection policy {POLICY} (its {POLICY_RECORD} says "
                         f"{policy!r}): collect the report set with this version, e.g. 'adaptmpc collect --out "
                         f"data-report --episodes-per-task 10 --free-motion 40 --seed 90000'")
    data = TransitionDataset.load(Path(folder))
    standard = 10_000, 10_000 + max(EPISODES_PER_TASK, FREE_MOTION_EPISODES)
    overlap = int(np.sum((data.episode >= standard[0]) & (data.episode < standard[1])))
    warnings = []
    if overlap:
        warnings.append(f"{overlap} transitions of {folder} come from episodes with the seeds of the standard "
                        f"prior data ({standard[0]}..{standard[1] - 1}): the shipped priors were trained on them; "
                        f"collect the report set with another --seed")
    return data, warnings


def arm_truth(data: TransitionDataset, scenes: dict[tuple[str, int], Any] | None = None) -> Truth:
    """The simulator's linearisation of the arm's 20 Hz step at a tuple of
    ``data`` (collected by :mod:`adaptmpc.experiments.collect`: the scene,
    including the fixture's position, is rebuilt from the tuple's task label
    and episode seed), by the oracle's finite differences; E by finite
    differences of the observation. ``scenes`` caches the simulators by
    (task, episode) and may be shared between calls. The oracle's torque
    differences are one-sided, so at a torque limit the true column is
    clipped: tuples with saturated torques overstate the B error a little.
    Each tuple's linearisation is computed once, however many priors are
    assessed against the returned function."""
    from adaptmpc.controllers.oracle import OracleMPC
    from adaptmpc.experiments.collect import collection_env

    cache: dict[tuple[str, int], Any] = {} if scenes is None else scenes
    known: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    def truth(i: int, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if i not in known:
            known[i] = linearise(i, x, u)
        return known[i]

    def linearise(i: int, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        key = (str(data.task[i]), int(data.episode[i]))
        if key not in cache:
            env = collection_env(*key)
            cache[key] = OracleMPC(env, linearize="current")
        oracle = cache[key]
        F, _ = oracle.linearize(x, u)
        n_s = 14
        E = np.zeros((x.shape[0], n_s))
        eps = 1e-6
        env = oracle.env
        for j in range(n_s):
            s_plus, s_minus = x[:n_s].copy(), x[:n_s].copy()
            s_plus[j] += eps
            s_minus[j] -= eps
            E[:, j] = (env.set_joint_state(s_plus[:7], s_plus[7:]) - env.set_joint_state(s_minus[:7], s_minus[7:])) / (2 * eps)
        return F[:, :n_s], F[:, x.shape[0]:], E

    return truth


def render(rows: Sequence[tuple[str, str, PriorQuality]], groups: Sequence[str] = tuple(ARM_GROUPS)) -> str:
    """A markdown table: one row per (prior, data) pair."""
    head = "| prior | data | " + " | ".join(groups) + " | Jacobian A | Jacobian B |"
    lines = [head, "|" + "---|" * (len(groups) + 4)]
    for prior, where, q in rows:
        cells = [f"{q.errors[g]:.2f}" for g in groups]
        jac = [f"{v:.2f}" if np.isfinite(v) else "-" for v in (q.jacobian_A, q.jacobian_B)]
        lines.append(f"| {prior} | {where} | " + " | ".join(cells + jac) + " |")
    return "\n".join(lines) + "\n"


def shipped_report(data: TransitionDataset, *, archs: Sequence[str] = ("nn1", "nn2", "nn2s"), priors: Path | None = None,
                   max_tuples: int = 3000, jacobian_tuples: int = 200, seed: int = 0,
                   progress: Callable[[str], None] | None = None) -> list[tuple[str, str, PriorQuality]]:
    """The report of every network prior (``archs`` x the tasks of ``data``;
    ``priors`` a folder of them, default the shipped ones): each on the task
    it was trained without ("held-out") and on the free motion of ``data``
    ("free"), and the one trained on every task (``ARCH-all``, where there is
    one) on the free motion (it has no held-out task among the four).
    ``data`` should be collected apart from the priors' training data
    (another ``--seed``): the free motion of the training data was trained
    on."""
    from adaptmpc.envs import TASKS
    from adaptmpc.experiments.collect import FREE
    from adaptmpc.priors.network import NetworkPrior
    from adaptmpc.priors.serialization import EVERY_TASK, shipped_prior

    tasks = [t for t in TASKS if t in data.tasks]
    if not tasks:
        raise ValueError(f"the data have no transitions of a task (they have {', '.join(data.tasks) or 'none'})")
    scenes: dict[tuple[str, int], Any] = {}  # one simulator per episode, shared by every prior
    free = data.select(data.task == FREE) if FREE in data.tasks else None
    rows = []

    # Each part and its simulator linearisations once, shared by every prior.
    parts = {task: data.select(data.task == task) for task in tasks}
    if free is not None:
        parts[FREE] = free
    truths = {key: arm_truth(part, scenes) if jacobian_tuples > 0 else None for key, part in parts.items()}

    def add(name: str, where: str, prior: NetworkPrior, key: str) -> None:
        if progress is not None:
            progress(f"{name} on {where}")
        rows.append((name, where, assess(prior, parts[key], truth=truths[key], jacobian_tuples=jacobian_tuples,
                                         max_tuples=max_tuples, seed=seed)))

    for arch in archs:
        for task in tasks:
            prior = NetworkPrior(shipped_prior(arch, task, priors))
            add(f"{arch} without {task}", "held-out", prior, task)
            if free is not None:
                add(f"{arch} without {task}", "free", prior, FREE)
        try:
            every = NetworkPrior(shipped_prior(arch, EVERY_TASK, priors))
        except FileNotFoundError:
            continue
        if free is not None:
            add(f"{arch} on every task", "free", every, FREE)
    return rows


__all__ = ["ARM_GROUPS", "PriorQuality", "Truth", "arm_truth", "assess", "group_errors", "jacobian_errors",
           "check_report_data", "load_report_data", "prior_model", "render", "scaled_jacobian_errors", "shipped_report"]

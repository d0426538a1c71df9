"""Random-problem generators shared by the tests (NumPy and the core only)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from adaptmpc import _reference as ref
from adaptmpc.core import EndEffectorCost

if TYPE_CHECKING:
    from adaptmpc.priors import NetworkPrior


def random_spd(rng: np.random.Generator, n: int, floor: float = 0.1) -> np.ndarray:
    A = rng.normal(size=(n, n))
    return A @ A.T / n + floor * np.eye(n)


def random_lqr(rng: np.random.Generator, T: int, dx: int, du: int, scale: float = 0.5):
    """A random discounted LQR problem with positive-definite stage costs."""
    n = dx + du
    F = rng.normal(size=(T, dx, n)) * scale / np.sqrt(n)
    f = rng.normal(size=(T, dx))
    C = np.stack([random_spd(rng, n) for _ in range(T)])
    c = rng.normal(size=(T, n))
    return F, f, C, c


def stable_dynamics(rng: np.random.Generator, T: int, dx: int, du: int, drift: float = 0.0):
    """Time-varying affine dynamics x' = A x + B u + f with spectral radius < 1."""
    F = np.zeros((T, dx, dx + du))
    for t in range(T):
        A = rng.normal(size=(dx, dx))
        A *= 0.9 / max(1.0, np.max(np.abs(np.linalg.eigvals(A))))
        F[t, :, :dx] = A
        F[t, :, dx:] = rng.normal(size=(dx, du)) * 0.5
    f = rng.normal(size=(T, dx)) * drift
    return F, f


# ---------------------------------------------------------------- the core's routines (tests/core)


def random_box(rng, n):
    H = random_spd(rng, n, floor=0.05)
    g = rng.normal(size=n) * 3
    lo = -rng.uniform(0.1, 1.0, n)
    hi = rng.uniform(0.1, 1.0, n)
    return H, g, lo, hi


def ilqr_problem(rng, T=8, dx=9, du=3, limit=None, drift=0.05):
    """Dynamics, a cost and its twin, torque bounds and a start of an iLQR problem."""
    F, f = stable_dynamics(rng, T, dx, du, drift=drift)
    points = [0, 3]
    targets = rng.normal(size=(2, 3)) * 0.3
    R = np.diag(rng.uniform(0.01, 0.1, du))
    kw = dict(w=1.0, v=0.01, alpha=1e-5, terminal_weight=1.0)
    cost = EndEffectorCost(dx, du, points, targets, R, **kw)
    twin = ref.EndEffectorCost(dx, du, points, targets, R, **kw)
    bounds = {} if limit is None else dict(u_min=-limit * np.ones(du), u_max=limit * np.ones(du))
    x0 = rng.normal(size=dx) * 0.3
    return F, f, cost, twin, bounds, x0


# The end-effector cost's problem: 12 states, 3 inputs, points at states 2 and 6.
COST_DX, COST_DU = 12, 3
COST_POINTS = [2, 6]


def random_cost(rng, with_q=True, terminal_weight=1.5):
    """The cost and its NumPy twin on COST_DX states and COST_DU inputs."""
    targets = rng.normal(size=(2, 3)) * 0.2
    R = np.diag(rng.uniform(0.01, 0.1, COST_DU))
    Q = None
    x_ref = None
    if with_q:
        M = rng.normal(size=(COST_DX, COST_DX))
        Q = M @ M.T / COST_DX * 0.1
        x_ref = rng.normal(size=COST_DX)
    kw = dict(w=1.0, v=0.01, alpha=1e-5, Q=Q, x_ref=x_ref, terminal_weight=terminal_weight)
    return (EndEffectorCost(COST_DX, COST_DU, COST_POINTS, targets, R, **kw),
            ref.EndEffectorCost(COST_DX, COST_DU, COST_POINTS, targets, R, **kw))


def point_cost(dx=6, du=3):
    """One point's distance to (0.3, -0.2, 0.1), action weight 1e-3."""
    return EndEffectorCost(dx, du, [0], np.array([[0.3, -0.2, 0.1]]), 1e-3 * np.eye(du))


def linear_data(rng, n, dx, du, noise):
    """A random linear system (A, B, c) and n noisy tuples [x; u; x'] of it."""
    A = rng.normal(size=(dx, dx)) * 0.5
    B = rng.normal(size=(dx, du))
    c = rng.normal(size=dx)
    X = rng.normal(size=(n, dx))
    U = rng.normal(size=(n, du))
    Xn = X @ A.T + U @ B.T + c + noise * rng.normal(size=(n, dx))
    return A, B, c, np.hstack([X, U, Xn])


def estimator_problem(rng, dx, du):
    """Moments, a prior and a short run of tuples from a noisy linear system."""
    d = 2 * dx + du
    A, B, c, P = linear_data(rng, 60, dx, du, noise=0.05)
    mean, cov = P.mean(axis=0) + 0.1 * rng.normal(size=d), random_spd(rng, d)
    return mean, cov, P


def prior_params(rng, d):
    """A random NIW prior (Phi, mu0, m, n0) of dimension d."""
    return random_spd(rng, d), rng.normal(size=d), float(rng.uniform(0.5, 2)), float(rng.uniform(0.5, 2))


def contexts(prior: NetworkPrior, rng: np.random.Generator, T: int) -> tuple[np.ndarray, ...]:
    """T random contexts (x_prev, u_prev, x, u) near the network prior's mean."""
    X = prior.mean[:32] + 0.2 * rng.normal(size=(T, 32))
    U = rng.normal(size=(T, 7))
    return X - 0.01 * rng.normal(size=(T, 32)), rng.normal(size=(T, 7)), X, U

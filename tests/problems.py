"""Random-problem generators shared by the tests."""

from __future__ import annotations

import numpy as np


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

"""The point mass the adaptive controller and the Gaussian priors are tested
on: its exact linear dynamics and a dataset of its transitions."""

from __future__ import annotations

import numpy as np

from adaptmpc.data import TransitionDataset

DT = 0.05


def point_mass(mass: float, bias: np.ndarray):
    """x = [p (3), v (3)], u = force (3), semi-implicit Euler, constant force bias."""
    A = np.eye(6)
    A[:3, 3:] = DT * np.eye(3)
    B = np.zeros((6, 3))
    B[3:] = DT / mass * np.eye(3)
    B[:3] = DT * DT / mass * np.eye(3)
    c = B @ bias
    return A, B, c


def dataset(A, B, c, n, rng, task="other"):
    x = rng.normal(size=(n, 6)) * 0.3
    u = rng.normal(size=(n, 3)) * 2.0
    return TransitionDataset(x, u, x @ A.T + u @ B.T + c, np.full(n, task), np.arange(n) // 50)

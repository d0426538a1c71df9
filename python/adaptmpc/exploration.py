"""Exploration noise of the controllers (SPEC section 1 step 8):
u ~ N(u_plan, s Quu^{-1})."""

from __future__ import annotations

import logging

import numpy as np

log = logging.getLogger(__name__)


def exploration_noise(Quu: np.ndarray, scale: float, rng: np.random.Generator) -> np.ndarray:
    """A draw from N(0, scale Quu^{-1}). When the solver could not give a
    positive-definite Quu (a failed plan), its eigenvalues are floored at
    1e-6 of the largest (or 1 if all vanish) and the event is logged, so a
    numerical failure never stops the control loop."""
    z = rng.standard_normal(Quu.shape[0])
    try:
        L = np.linalg.cholesky(Quu)
    except np.linalg.LinAlgError:
        w, V = np.linalg.eigh(0.5 * (Quu + Quu.T))
        top = float(np.max(w)) if np.max(w) > 0 else 1.0
        w = np.maximum(w, 1e-6 * top)
        log.warning("Quu not positive definite; exploration uses its floored eigenvalues")
        return np.sqrt(scale) * (V @ (z / np.sqrt(w)))
    return np.sqrt(scale) * np.linalg.solve(L.T, z)

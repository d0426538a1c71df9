"""What a dynamics prior is (docs/method.md, "Priors as NIW parameters"): a
global model of other tasks'
experience that gives, at every control step, the normal-inverse-Wishart
parameters (Phi, mu0, m, n0) of the local dynamics over [x; u; x']
(:class:`NIWParams`) from what it may look at (:class:`PriorContext`); the
protocol (:class:`DynamicsPrior`), and the parts the priors share: one
Gaussian of the prior tuples, and the NIW parameters of a model linearised
at the current state (:class:`LinearisedPrior`, the network and GP priors).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

# The linearised priors' strength alpha (see NetworkPrior), chosen on the arm
# tasks' development seeds 100..131 (never the evaluation seeds): adapt-nn2
# succeeded on 22, 25 and 29 of 128 with alpha = 0.1, 1 and 10.
DEFAULT_NETWORK_ALPHA = 10.0

# Raised whenever fitting a prior or storing it changes (a rule, a default,
# a module's path), so that priors cached on disk by an earlier version are
# refitted. 3: the priors moved to adaptmpc.priors.*.
FIT_VERSION = 3


@dataclass(frozen=True)
class NIWParams:
    """Normal-inverse-Wishart prior over the joint Gaussian of [x; u; x']."""

    Phi: np.ndarray
    mu0: np.ndarray
    m: float
    n0: float


@dataclass(frozen=True)
class PriorContext:
    """What a prior may look at: the newest transition (x_{t-1}, u_{t-1}, x_t)
    and the planned u_t. At the first step x_prev and u_prev are None."""

    x: np.ndarray
    u: np.ndarray
    x_prev: np.ndarray | None = None
    u_prev: np.ndarray | None = None

    def newest_tuple(self) -> np.ndarray:
        """[x_{t-1}; u_{t-1}; x_t], or [x_t; u_t; x_t] before any transition."""
        if self.x_prev is None or self.u_prev is None:
            return np.concatenate([self.x, self.u, self.x])
        return np.concatenate([self.x_prev, self.u_prev, self.x])


class DynamicsPrior(Protocol):
    dim: int

    def evaluate(self, context: PriorContext) -> NIWParams: ...

    def moments(self) -> tuple[np.ndarray, np.ndarray]:
        """Mean and covariance of one Gaussian fitted to the prior data (the
        initial moments of the online estimator)."""
        ...


class FittedPrior(DynamicsPrior, Protocol):
    """A prior fitted to data that is nothing but its arrays: ``to_arrays``
    and the class's ``from_arrays`` round-trip it exactly (files without
    pickle)."""

    def to_arrays(self) -> dict[str, np.ndarray]: ...


def tuple_gaussian(tuples: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean and covariance of one Gaussian fitted to tuples (n, d), with a
    1e-6 diagonal floor: the priors' initial moments."""
    mean = tuples.mean(axis=0)
    cov = np.cov(tuples.T, bias=True)
    cov = 0.5 * (cov + cov.T) + 1e-6 * np.eye(tuples.shape[1])  # a floor keeps it positive definite
    return mean, cov


def niw_from_linearization(x: np.ndarray, u: np.ndarray, f: np.ndarray, J: np.ndarray, alpha: float,
                           S_res: np.ndarray, n0: float = 1.0, m: float = 1.0) -> NIWParams:
    """The NIW parameters of a model linearised at (x, u) (docs/method.md,
    "Priors as NIW parameters"):
    mu_bar = [x; u; f], Sigma_bar = [[alpha I, alpha J^T], [alpha J,
    alpha J J^T + S']], Phi = n0 Sigma_bar, mu0 = mu_bar. A huge J overflows
    into inf entries, without a warning: the controller checks the
    parameters' finiteness and falls back."""
    dx, n_in = J.shape
    Sigma = np.empty((n_in + dx, n_in + dx))
    with np.errstate(over="ignore", invalid="ignore"):
        Sigma[:n_in, :n_in] = alpha * np.eye(n_in)
        Sigma[n_in:, :n_in] = alpha * J
        Sigma[:n_in, n_in:] = alpha * J.T
        Sigma[n_in:, n_in:] = alpha * (J @ J.T) + S_res
        Phi = n0 * Sigma
    return NIWParams(Phi=Phi, mu0=np.concatenate([x, u, f]), m=m, n0=n0)


class LinearisedPrior:
    """What the network and GP priors share: a model f(x, u) linearised at
    the context, turned into NIW parameters by ``niw_from_linearization``.
    Subclasses set dx, du, alpha, S_res, n0, m, mean, cov and define
    ``linearize``."""

    dx: int
    du: int
    alpha: float
    S_res: np.ndarray
    n0: float
    m: float
    mean: np.ndarray
    cov: np.ndarray

    def _current(self, context: PriorContext) -> tuple[np.ndarray, np.ndarray]:
        x, u = np.asarray(context.x, float), np.asarray(context.u, float)
        if x.shape != (self.dx,) or u.shape != (self.du,):
            raise ValueError(f"context x and u must have shapes ({self.dx},), ({self.du},); got {x.shape}, {u.shape}")
        return x, u

    def linearize(self, context: PriorContext) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def _trajectory(self, X_prev: np.ndarray, U_prev: np.ndarray, X: np.ndarray,
                    U: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The arguments of :meth:`linearize_along`, checked: real arrays of
        shapes (T, dX), (T, dU), (T, dX), (T, dU) with T >= 1, finite."""
        out = []
        T = -1  # set by X_prev
        for name, a, width in (("X_prev", X_prev, self.dx), ("U_prev", U_prev, self.du), ("X", X, self.dx),
                               ("U", U, self.du)):
            arr = np.asarray(a)
            if arr.dtype.kind not in "fiu":
                raise TypeError(f"{name} must be a real array, got dtype {arr.dtype}")
            if T < 0:
                if arr.ndim != 2 or arr.shape[0] < 1:
                    raise ValueError(f"{name} must have shape (T, {width}) with T >= 1, got {arr.shape}")
                T = int(arr.shape[0])
            if arr.shape != (T, width):
                raise ValueError(f"{name} must have shape (T, {width}) with one T for all four arrays "
                                 f"(T = {T} from X_prev), got {arr.shape}")
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"{name} contains NaN or inf")
            out.append(np.ascontiguousarray(arr, dtype=float))
        return out[0], out[1], out[2], out[3]

    def linearize_along(self, X_prev: np.ndarray, U_prev: np.ndarray, X: np.ndarray,
                        U: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(f (T, dX), J (T, dX, dX + dU)): :meth:`linearize` at the T
        contexts (X_prev[k], U_prev[k], X[k], U[k]) of a trajectory, one
        call per context (the network prior does all in one batched call).
        The arguments are checked first (shapes, finite values)."""
        X_prev, U_prev, X, U = self._trajectory(X_prev, U_prev, X, U)
        out = [self.linearize(PriorContext(x=X[k], u=U[k], x_prev=X_prev[k], u_prev=U_prev[k]))
               for k in range(X.shape[0])]
        return np.stack([f for f, _ in out]), np.stack([J for _, J in out])

    def evaluate(self, context: PriorContext) -> NIWParams:
        return self.evaluate_linearized(context)[0]

    def evaluate_linearized(self, context: PriorContext) -> tuple[NIWParams, tuple[np.ndarray, np.ndarray]]:
        """The NIW parameters at the context and the linearisation (f, J)
        they come from (a controller that linearises along its plan reuses
        it for the plan's first step)."""
        f, J = self.linearize(context)
        return niw_from_linearization(context.x, context.u, f, J, self.alpha, self.S_res, self.n0, self.m), (f, J)

    def moments(self) -> tuple[np.ndarray, np.ndarray]:
        return self.mean, self.cov

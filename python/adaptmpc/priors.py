"""Dynamics priors: global models fitted to the experience of other tasks
that give, at every control step, the normal-inverse-Wishart parameters
(Phi, mu0, m, n0) of the local dynamics over [x; u; x'] (SPEC section 4).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from adaptmpc.data import TransitionDataset

# The network prior's strength alpha (see NetworkPrior), chosen on the arm
# tasks' development seeds 100..131 (never the evaluation seeds): adapt-nn2
# succeeded on 22, 25 and 29 of 128 with alpha = 0.1, 1 and 10.
DEFAULT_NETWORK_ALPHA = 10.0

# Raised whenever fitting a prior changes (a rule, a default), so that priors
# cached on disk by an earlier version are refitted.
FIT_VERSION = 2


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


def _gaussian(tuples: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    mean = tuples.mean(axis=0)
    cov = np.cov(tuples.T, bias=True)
    cov = 0.5 * (cov + cov.T) + 1e-6 * np.eye(tuples.shape[1])  # a floor keeps it positive definite
    return mean, cov


class LinearPrior:
    """The paper's "regularization" baseline: one Gaussian (mu_bar, S_bar)
    fitted to all prior tuples; Phi = n0 S_bar, mu0 = mu_bar, m = n0 = 1."""

    def __init__(self, mean: np.ndarray, cov: np.ndarray, n0: float = 1.0, m: float = 1.0) -> None:
        self.mean, self.cov = np.asarray(mean, float), np.asarray(cov, float)
        self.dim = self.mean.shape[0]
        self.params = NIWParams(Phi=n0 * self.cov, mu0=self.mean, m=m, n0=n0)

    @classmethod
    def fit(cls, data: TransitionDataset) -> LinearPrior:
        return cls(*_gaussian(data.tuples()))

    def evaluate(self, context: PriorContext) -> NIWParams:
        return self.params

    def moments(self) -> tuple[np.ndarray, np.ndarray]:
        return self.mean, self.cov


def gmm_components(n: int, dim: int, max_components: int = 20) -> int:
    """Component count: one component per 3 (dim + 1)(dim + 2)/2 samples (each
    full covariance and mean estimated from three samples per parameter),
    between 1 and ``max_components`` (20, as in earlier work). On the
    hold-one-out splits of the standard prior data (about 80k tuples of
    dimension 71: 10 components) this halves the one-step prediction error's
    gap between 3 and 20 components at a quarter of the fitting time of 20."""
    per_component = 3 * (dim + 1) * (dim + 2) // 2
    return int(min(max_components, max(1, n // per_component)))


class GMMPrior:
    """A Gaussian mixture over [x; u; x'] tuples (scikit-learn). At each
    step the newest tuple's responsibilities weight the components into one
    Gaussian (mu, Sigma) by moment matching; Phi = n0 Sigma, mu0 = mu,
    m = n0 = 1."""

    def __init__(self, gmm, mean: np.ndarray, cov: np.ndarray, n0: float = 1.0, m: float = 1.0) -> None:
        self.gmm = gmm
        self.mean, self.cov = mean, cov
        self.dim = mean.shape[0]
        self.n0, self.m = n0, m

    @classmethod
    def fit(cls, data: TransitionDataset, n_components: int | None = None, seed: int = 0) -> GMMPrior:
        from sklearn.mixture import GaussianMixture

        tuples = data.tuples()
        k = n_components or gmm_components(len(data), tuples.shape[1])
        gmm = GaussianMixture(n_components=k, covariance_type="full", reg_covar=1e-6, random_state=seed, max_iter=200)
        gmm.fit(tuples)
        return cls(gmm, *_gaussian(tuples))

    def evaluate(self, context: PriorContext) -> NIWParams:
        p = context.newest_tuple()[None]
        w = self.gmm.predict_proba(p)[0]
        means = self.gmm.means_
        mu = w @ means
        diff = means - mu
        Sigma = np.einsum("k,kij->ij", w, self.gmm.covariances_) + (w[:, None] * diff).T @ diff
        Sigma = 0.5 * (Sigma + Sigma.T)
        return NIWParams(Phi=self.n0 * Sigma, mu0=mu, m=self.m, n0=self.n0)

    def moments(self) -> tuple[np.ndarray, np.ndarray]:
        return self.mean, self.cov


class NetworkPrior:
    """A neural-network dynamics model as the prior (SPEC section 4): at
    every step the network is linearised at the current (x_t, u_t) (network
    #2 also reads x_{t-1}, u_{t-1}), x' ~ f + J ([x; u] - [x_t; u_t]), and

        mu_bar    = [x_t; u_t; f],
        Sigma_bar = [[alpha I, alpha J^T], [alpha J, alpha J J^T + S']],

    Phi = n0 Sigma_bar, mu0 = mu_bar, m = n0 = 1, with S' the covariance of
    the network's residuals on its training data (from the saved file).
    ``alpha`` is the prior's spread in [x; u]: how far from the linearisation
    point the prior vouches for its Jacobian, and so its weight against the
    recent data in every direction they do not cover.

    Before the first transition (no x_{t-1}) the context is (x_t, 0), the
    arm at rest, as in training.

    Args:
        path: a network prior file written by ``adaptmpc train-prior``
            (TorchScript plus its JSON manifest beside it).
        alpha: the strength parameter (see above).
    """

    def __init__(self, path, alpha: float = DEFAULT_NETWORK_ALPHA, n0: float = 1.0, m: float = 1.0) -> None:
        import torch

        from adaptmpc.serialization import load_network

        if not (np.isfinite(alpha) and alpha > 0):
            raise ValueError(f"alpha must be finite and > 0, got {alpha}")
        self.path = path
        self.module, self.manifest = load_network(path)
        self._torch = torch
        self.dx, self.du = int(self.manifest["dx"]), int(self.manifest["du"])
        self.dim = 2 * self.dx + self.du
        self.alpha, self.n0, self.m = float(alpha), float(n0), float(m)
        self.S_res = np.asarray(self.module.residual_cov.numpy(), float)
        self.mean = np.asarray(self.module.tuple_mean.numpy(), float)
        self.cov = np.asarray(self.module.tuple_cov.numpy(), float)
        self.arch = str(self.manifest["arch"])
        self.excluded_task = str(self.manifest["excluded_task"])

    def __getstate__(self) -> dict:
        # TorchScript modules do not pickle: a copy reloads from the file.
        return {"path": self.path, "alpha": self.alpha, "n0": self.n0, "m": self.m}

    def __setstate__(self, state: dict) -> None:
        self.__init__(state["path"], state["alpha"], state["n0"], state["m"])

    def linearize(self, context: PriorContext) -> tuple[np.ndarray, np.ndarray]:
        """(f, J) of the network at the context: the predicted x_{t+1} and
        d x_{t+1} / d [x_t; u_t]."""
        torch = self._torch
        x = np.asarray(context.x, float)
        u = np.asarray(context.u, float)
        if x.shape != (self.dx,) or u.shape != (self.du,):
            raise ValueError(f"context x and u must have shapes ({self.dx},), ({self.du},); got {x.shape}, {u.shape}")
        if context.x_prev is None or context.u_prev is None:
            xp, up = x, np.zeros(self.du)
        else:
            xp, up = np.asarray(context.x_prev, float), np.asarray(context.u_prev, float)
        with torch.inference_mode():
            f, J = self.module.linearize(torch.from_numpy(xp), torch.from_numpy(up), torch.from_numpy(x),
                                         torch.from_numpy(u))
        return f.numpy(), J.numpy()

    def evaluate(self, context: PriorContext) -> NIWParams:
        f, J = self.linearize(context)
        a = self.alpha
        n_in = self.dx + self.du
        Sigma = np.empty((self.dim, self.dim))
        Sigma[:n_in, :n_in] = a * np.eye(n_in)
        Sigma[n_in:, :n_in] = a * J
        Sigma[:n_in, n_in:] = a * J.T
        Sigma[n_in:, n_in:] = a * (J @ J.T) + self.S_res
        mu = np.concatenate([context.x, context.u, f])
        return NIWParams(Phi=self.n0 * Sigma, mu0=mu, m=self.m, n0=self.n0)

    def moments(self) -> tuple[np.ndarray, np.ndarray]:
        return self.mean, self.cov

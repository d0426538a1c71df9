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


def tuple_gaussian(tuples: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean and covariance of one Gaussian fitted to tuples (n, d), with a
    1e-6 diagonal floor: the priors' initial moments."""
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
        return cls(*tuple_gaussian(data.tuples()))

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
        return cls(gmm, *tuple_gaussian(tuples))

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


def niw_from_linearization(x: np.ndarray, u: np.ndarray, f: np.ndarray, J: np.ndarray, alpha: float,
                           S_res: np.ndarray, n0: float = 1.0, m: float = 1.0) -> NIWParams:
    """SPEC section 4's NIW parameters of a model linearised at (x, u):
    mu_bar = [x; u; f], Sigma_bar = [[alpha I, alpha J^T], [alpha J,
    alpha J J^T + S']], Phi = n0 Sigma_bar, mu0 = mu_bar."""
    dx, n_in = J.shape
    Sigma = np.empty((n_in + dx, n_in + dx))
    Sigma[:n_in, :n_in] = alpha * np.eye(n_in)
    Sigma[n_in:, :n_in] = alpha * J
    Sigma[:n_in, n_in:] = alpha * J.T
    Sigma[n_in:, n_in:] = alpha * (J @ J.T) + S_res
    return NIWParams(Phi=n0 * Sigma, mu0=np.concatenate([x, u, f]), m=m, n0=n0)


class _LinearisedPrior:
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

    def evaluate(self, context: PriorContext) -> NIWParams:
        f, J = self.linearize(context)
        return niw_from_linearization(context.x, context.u, f, J, self.alpha, self.S_res, self.n0, self.m)

    def moments(self) -> tuple[np.ndarray, np.ndarray]:
        return self.mean, self.cov


class NetworkPrior(_LinearisedPrior):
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
        x, u = self._current(context)
        if context.x_prev is None or context.u_prev is None:
            xp, up = x, np.zeros(self.du)
        else:
            xp, up = np.asarray(context.x_prev, float), np.asarray(context.u_prev, float)
        with torch.inference_mode():
            f, J = self.module.linearize(torch.from_numpy(xp), torch.from_numpy(up), torch.from_numpy(x),
                                         torch.from_numpy(u))
        return f.numpy(), J.numpy()


class GPPrior(_LinearisedPrior):
    """Gaussian-process regression of the one-step change x' - x on [x; u]
    (scikit-learn), the paper's GP baseline: used as a prior (linearised at
    the current (x_t, u_t) like a network, SPEC section 4) or directly.

    Inputs and outputs are standardised; the kernel is a constant times an
    isotropic RBF plus white noise, its hyperparameters fitted by maximum
    likelihood on ``n_hyper`` random tuples, then held fixed for the final
    fit on ``n_points`` random tuples. The size of that subsample: the mean
    and its Jacobian cost O(n_points (dX + dU) dX) per step, 2.2 ms at the
    default 10 000 (measured here; the paper also used about 10k), so a
    50 ms control step would allow ~200k points, but the exact fit does not:
    its kernel matrix takes 0.8 GB and 35 s per split at 10k, and would take
    3.2 GB and several minutes at 20k. The predicted mean and its Jacobian
    are computed in closed form. S' is the covariance of the residuals on
    2000 other tuples.
    """

    def __init__(self, Z: np.ndarray, alpha_vec: np.ndarray, z_mean: np.ndarray, z_std: np.ndarray,
                 y_mean: np.ndarray, y_std: np.ndarray, amplitude: float, length: float, S_res: np.ndarray,
                 tuple_mean: np.ndarray, tuple_cov: np.ndarray, dx: int, alpha: float = DEFAULT_NETWORK_ALPHA,
                 n0: float = 1.0, m: float = 1.0) -> None:
        self.Z, self.A = Z, alpha_vec
        self.z_mean, self.z_std, self.y_mean, self.y_std = z_mean, z_std, y_mean, y_std
        self.amplitude, self.length = float(amplitude), float(length)
        self.S_res, self.mean, self.cov = S_res, tuple_mean, tuple_cov
        self.dx = dx
        self.du = Z.shape[1] - dx
        self.dim = 2 * dx + self.du
        self.alpha, self.n0, self.m = float(alpha), float(n0), float(m)
        self._sq = np.sum(Z * Z, axis=1)

    @classmethod
    def fit(cls, data: TransitionDataset, n_points: int = 10_000, n_hyper: int = 800, seed: int = 0) -> GPPrior:
        from sklearn.gaussian_process import GaussianProcessRegressor
        from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

        if n_points < 10 or n_hyper < 10:
            raise ValueError(f"n_points and n_hyper must be >= 10, got {n_points}, {n_hyper}")
        rng = np.random.default_rng(seed)
        Zall = np.hstack([data.x, data.u])
        Yall = data.x_next - data.x
        z_mean, z_std = Zall.mean(0), Zall.std(0) + 1e-6
        y_mean, y_std = Yall.mean(0), Yall.std(0) + 1e-9
        order = rng.permutation(len(data))
        n = min(n_points, len(data) // 2)
        pick, rest = order[:n], order[n : 2 * n]
        Zn, Yn = (Zall - z_mean) / z_std, (Yall - y_mean) / y_std
        kernel = ConstantKernel(1.0, (1e-2, 1e2)) * RBF(3.0, (0.1, 100.0)) + WhiteKernel(0.1, (1e-4, 1.0))
        hyper = GaussianProcessRegressor(kernel, normalize_y=False, random_state=seed)
        hyper.fit(Zn[pick[: min(n_hyper, n)]], Yn[pick[: min(n_hyper, n)]])
        k = hyper.kernel_
        amplitude, length, noise = float(k.k1.k1.constant_value), float(k.k1.k2.length_scale), float(k.k2.noise_level)
        Z = Zn[pick]
        sq = np.sum(Z * Z, axis=1)
        K = amplitude * np.exp(-0.5 * np.maximum(sq[:, None] + sq[None] - 2 * Z @ Z.T, 0.0) / length**2)
        K[np.diag_indices_from(K)] += noise
        L = np.linalg.cholesky(K)
        A = np.linalg.solve(L.T, np.linalg.solve(L, Yn[pick]))
        prior = cls(Z, A, z_mean, z_std, y_mean, y_std, amplitude, length, np.zeros((data.x.shape[1],) * 2),
                    *tuple_gaussian(data.tuples()), data.x.shape[1])
        resid = np.array([prior.predict(data.x[i], data.u[i]) for i in rest[:2000]]) - data.x_next[rest[:2000]]
        S = np.cov(resid.T, bias=True)
        prior.S_res = 0.5 * (S + S.T)
        return prior

    def predict(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return self._mean_and_jacobian(x, u, jacobian=False)[0]

    def _mean_and_jacobian(self, x: np.ndarray, u: np.ndarray, jacobian: bool = True):
        z = (np.concatenate([x, u]) - self.z_mean) / self.z_std
        d2 = np.maximum(self._sq - 2 * self.Z @ z + z @ z, 0.0)
        k = self.amplitude * np.exp(-0.5 * d2 / self.length**2)       # (n,)
        y = k @ self.A                                                   # (dx,)
        f = x + self.y_mean + self.y_std * y
        if not jacobian:
            return f, None
        # d y / d z = sum_i A_i k_i (z_i - z)^T / l^2
        W = self.A * k[:, None]                                          # (n, dx)
        dy = (W.T @ self.Z - np.outer(W.sum(0), z)) / self.length**2     # (dx, n_in)
        J = (self.y_std[:, None] * dy) / self.z_std[None, :]
        J[:, : self.dx] += np.eye(self.dx)
        return f, J

    def linearize(self, context: PriorContext) -> tuple[np.ndarray, np.ndarray]:
        return self._mean_and_jacobian(*self._current(context))

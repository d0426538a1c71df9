"""The Gaussian-process prior (the paper's GP baseline): GP regression of the
one-step change (scikit-learn, imported when a GP is fitted), linearised at
every step in closed form."""

from __future__ import annotations

import numpy as np

from adaptmpc.data import TransitionDataset
from adaptmpc.priors.base import DEFAULT_NETWORK_ALPHA, LinearisedPrior, PriorContext, tuple_gaussian


class GPPrior(LinearisedPrior):
    """Gaussian-process regression of the one-step change x' - x on [x; u]
    (scikit-learn), the paper's GP baseline: used as a prior (linearised at
    the current (x_t, u_t) like a network; docs/method.md) or directly.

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

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Everything that defines the prior, as arrays (for files without pickle)."""
        return {"Z": self.Z, "A": self.A, "z_mean": self.z_mean, "z_std": self.z_std, "y_mean": self.y_mean,
                "y_std": self.y_std, "amplitude": np.array(self.amplitude), "length": np.array(self.length),
                "S_res": self.S_res, "tuple_mean": self.mean, "tuple_cov": self.cov, "dx": np.array(self.dx),
                "alpha": np.array(self.alpha), "n0": np.array(self.n0), "m": np.array(self.m)}

    @classmethod
    def from_arrays(cls, a: dict[str, np.ndarray]) -> GPPrior:
        return cls(a["Z"], a["A"], a["z_mean"], a["z_std"], a["y_mean"], a["y_std"], float(a["amplitude"]),
                   float(a["length"]), a["S_res"], a["tuple_mean"], a["tuple_cov"], int(a["dx"]),
                   alpha=float(a["alpha"]), n0=float(a["n0"]), m=float(a["m"]))

    def predict(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The predicted next state at (x, u)."""
        return self._mean_and_jacobian(x, u, jacobian=False)[0]

    def _mean_and_jacobian(self, x: np.ndarray, u: np.ndarray, jacobian: bool = True) -> tuple[np.ndarray, np.ndarray]:
        z = (np.concatenate([x, u]) - self.z_mean) / self.z_std
        d2 = np.maximum(self._sq - 2 * self.Z @ z + z @ z, 0.0)
        k = self.amplitude * np.exp(-0.5 * d2 / self.length**2)       # (n,)
        y = k @ self.A                                                   # (dx,)
        f: np.ndarray = x + self.y_mean + self.y_std * y
        if not jacobian:
            return f, np.empty((0, 0))
        # d y / d z = sum_i A_i k_i (z_i - z)^T / l^2
        W = self.A * k[:, None]                                          # (n, dx)
        dy = (W.T @ self.Z - np.outer(W.sum(0), z)) / self.length**2     # (dx, n_in)
        J: np.ndarray = (self.y_std[:, None] * dy) / self.z_std[None, :]
        J[:, : self.dx] += np.eye(self.dx)
        return f, J

    def linearize(self, context: PriorContext) -> tuple[np.ndarray, np.ndarray]:
        return self._mean_and_jacobian(*self._current(context))

"""The Gaussian priors fitted to the prior tuples [x; u; x']: one Gaussian
(the paper's linear "regularization" baseline) and a Gaussian mixture
(scikit-learn, imported when a mixture is fitted)."""

from __future__ import annotations

from typing import Any

import numpy as np

from adaptmpc.data import TransitionDataset
from adaptmpc.priors.base import NIWParams, PriorContext, tuple_gaussian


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

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Everything that defines the prior, as arrays (for files without pickle)."""
        return {"mean": self.mean, "cov": self.cov, "n0": np.array(self.params.n0), "m": np.array(self.params.m)}

    @classmethod
    def from_arrays(cls, a: dict[str, np.ndarray]) -> LinearPrior:
        return cls(a["mean"], a["cov"], n0=float(a["n0"]), m=float(a["m"]))


# The most tuples the mixture is fitted to.
GMM_MAX_POINTS = 100_000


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

    def __init__(self, gmm: Any, mean: np.ndarray, cov: np.ndarray, n0: float = 1.0, m: float = 1.0) -> None:
        self.gmm = gmm
        self.mean, self.cov = mean, cov
        self.dim = mean.shape[0]
        self.n0, self.m = n0, m

    @classmethod
    def fit(cls, data: TransitionDataset, n_components: int | None = None, seed: int = 0,
            max_points: int = GMM_MAX_POINTS) -> GMMPrior:
        """EM on at most ``max_points`` tuples (a random subset, drawn with
        ``seed``, of larger data: EM's cost is linear in the tuples, and at
        the standard 960 000 a full fit would take hours here); the moments
        (the estimator's start) from all of them."""
        from sklearn.mixture import GaussianMixture

        if isinstance(max_points, bool) or not isinstance(max_points, int) or max_points < 1:
            raise ValueError(f"max_points must be an int >= 1, got {max_points!r}")
        tuples = data.tuples()
        fit_on = tuples
        if len(tuples) > max_points:
            pick = np.random.default_rng(seed).choice(len(tuples), size=max_points, replace=False)
            fit_on = tuples[np.sort(pick)]
        k = n_components or gmm_components(len(fit_on), tuples.shape[1])
        gmm = GaussianMixture(n_components=k, covariance_type="full", reg_covar=1e-6, random_state=seed, max_iter=200)
        gmm.fit(fit_on)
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

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Everything that defines the prior, as arrays: the mixture's fitted
        parameters (for files without pickle)."""
        g = self.gmm
        return {"weights": g.weights_, "means": g.means_, "covariances": g.covariances_,
                "precisions_cholesky": g.precisions_cholesky_, "mean": self.mean, "cov": self.cov,
                "n0": np.array(self.n0), "m": np.array(self.m)}

    @classmethod
    def from_arrays(cls, a: dict[str, np.ndarray]) -> GMMPrior:
        """The prior of :meth:`to_arrays`: a scikit-learn mixture set to the
        stored parameters, so that its responsibilities are computed exactly
        as by the mixture that was fitted."""
        from sklearn.mixture import GaussianMixture

        weights, means = np.asarray(a["weights"], float), np.asarray(a["means"], float)
        k, d = means.shape
        covariances, chol = np.asarray(a["covariances"], float), np.asarray(a["precisions_cholesky"], float)
        if weights.shape != (k,) or covariances.shape != (k, d, d) or chol.shape != (k, d, d):
            raise ValueError(f"inconsistent mixture arrays: weights {weights.shape}, means {means.shape}, "
                             f"covariances {covariances.shape}, precisions_cholesky {chol.shape}")
        gmm = GaussianMixture(n_components=k, covariance_type="full")
        gmm.weights_, gmm.means_, gmm.covariances_, gmm.precisions_cholesky_ = weights, means, covariances, chol
        gmm.precisions_ = np.einsum("kij,klj->kil", chol, chol)
        gmm.converged_, gmm.n_iter_, gmm.lower_bound_, gmm.n_features_in_ = True, 0, -np.inf, d
        return cls(gmm, np.asarray(a["mean"], float), np.asarray(a["cov"], float), n0=float(a["n0"]),
                   m=float(a["m"]))

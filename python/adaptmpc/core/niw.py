"""The normal-inverse-Wishart parts of the online estimator: the recursive
moments (:class:`OnlineNIW`), the MAP posterior (:func:`niw_map`) and the
conditioning of a joint Gaussian into linear dynamics
(:func:`condition_gaussian`)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from adaptmpc import _core
from adaptmpc._checks import FloatArray, float64, integer, real

# The largest |entry| of a tuple p the moments take (its outer product must be finite).
MAX_TUPLE_MAGNITUDE: float = _core.MAX_TUPLE_MAGNITUDE


def _covariance(name: str, value: ArrayLike, dim: int) -> FloatArray:
    """A (dim, dim) symmetric positive semi-definite float64 array, or a
    ValueError naming the argument (checked by its eigenvalues: for the
    start of an episode, not for every step)."""
    cov = float64(name, value)
    if cov.shape != (dim, dim):
        raise ValueError(f"{name} must have shape (dim, dim) = ({dim}, {dim}), got {cov.shape}")
    if not np.all(np.isfinite(cov)):
        raise ValueError(f"{name} contains NaN or inf")
    scale = max(1.0, float(np.max(np.abs(cov))))
    unit = cov / scale  # entries in [-1, 1]: nothing below can overflow
    if np.max(np.abs(unit - unit.T)) > 1e-8:
        raise ValueError(f"{name} must be symmetric")
    lowest = float(np.linalg.eigvalsh(0.5 * unit + 0.5 * unit.T)[0])
    if lowest < -1e-9:
        raise ValueError(f"{name} must be positive semi-definite, but has the eigenvalue {lowest * scale:.3g}")
    return cov


def _moments_start(mean: FloatArray, cov: FloatArray) -> FloatArray:
    """The second moment cov + mean mean^T, refused (naming mean and cov)
    when it would not be finite."""
    if np.max(np.abs(mean), initial=0.0) > MAX_TUPLE_MAGNITUDE:
        raise ValueError(f"mean has entries beyond {MAX_TUPLE_MAGNITUDE:g} in magnitude: the second moment "
                         "would overflow")
    second = cov + np.outer(mean, mean)
    if not np.all(np.isfinite(second)):
        raise ValueError("cov + mean mean^T overflows: mean or cov too large")
    return second


class OnlineNIW:
    """Recursive moments of the newest transitions p_t = [x_{t-1}; u_{t-1}; x_t]
    with a forgetting factor beta (the paper's Eqs. 3-4)::

        mu_hat <- beta mu_hat + (1 - beta) p
        D      <- beta D + (1 - beta) p p^T
        S_hat   = D - mu_hat mu_hat^T

    The moments start at zero; :meth:`reset` (or :meth:`from_gaussian`) sets
    them from one Gaussian fitted to the prior data, as the paper does. The
    controller uses :class:`AdaptiveEstimator`, which holds these moments and
    does the rest of the step in the same call.
    """

    __slots__ = ("_impl",)

    def __init__(self, dim: int) -> None:
        self._impl = _core.OnlineNIW(integer("dim", dim))

    @classmethod
    def from_gaussian(cls, mean: ArrayLike, cov: ArrayLike) -> OnlineNIW:
        """An estimator whose moments equal those of N(mean, cov)."""
        mean = float64("mean", mean)
        if mean.ndim != 1:
            raise ValueError(f"mean must have shape (dim,), got {mean.shape}")
        cov = _covariance("cov", cov, mean.shape[0])
        est = cls(mean.shape[0])
        est.reset(mean, _moments_start(mean, cov))
        return est

    @property
    def dim(self) -> int:
        return int(self._impl.dim)

    def update(self, p: ArrayLike, beta: float) -> None:
        """Folds in the newest tuple p (dim,) with forgetting factor beta in [0, 1]."""
        self._impl.update(float64("p", p), real("beta", beta))

    def reset(self, mean: ArrayLike, second_moment: ArrayLike) -> None:
        """Sets mu_hat = mean and D = second_moment (symmetric, dim x dim)."""
        self._impl.reset(float64("mean", mean), float64("second_moment", second_moment))

    @property
    def mean(self) -> FloatArray:
        """mu_hat (a copy)."""
        return self._impl.mean

    @property
    def second_moment(self) -> FloatArray:
        """D (a copy)."""
        return self._impl.second_moment

    @property
    def cov(self) -> FloatArray:
        """S_hat = D - mu_hat mu_hat^T (a copy)."""
        return self._impl.cov


class NIWPosterior(NamedTuple):
    mu: FloatArray
    Sigma: FloatArray


def niw_map(
    mu_hat: ArrayLike,
    S_hat: ArrayLike,
    N: float,
    Phi: ArrayLike,
    mu0: ArrayLike,
    m: float,
    n0: float,
) -> NIWPosterior:
    """MAP estimate of a Gaussian under a normal-inverse-Wishart prior (the
    paper's Eq. 1, with the standard posterior mean)::

        Sigma = (Phi + N S_hat + N m/(N + m) (mu_hat - mu0)(mu_hat - mu0)^T) / (N + n0)
        mu    = (m mu0 + N mu_hat) / (m + N)

    The paper prints mu = (m mu0 + n0 mu_hat)/(m + n0), which is not the NIW
    posterior mean (it ignores the data count N); we use the standard form.

    Args:
        mu_hat, S_hat: empirical mean (d,) and symmetric covariance (d, d).
        N: effective number of samples, >= 0 (0 returns the prior's mean and Phi/n0).
        Phi, mu0, m, n0: NIW prior parameters (Phi symmetric, m > 0, n0 > 0).
    """
    mu, Sigma = _core.niw_map(
        float64("mu_hat", mu_hat),
        float64("S_hat", S_hat),
        real("N", N),
        float64("Phi", Phi),
        float64("mu0", mu0),
        real("m", m),
        real("n0", n0),
    )
    if not (np.all(np.isfinite(Sigma)) and np.all(np.isfinite(mu))):
        raise ValueError("the posterior overflows: mu_hat, mu0, S_hat or Phi too large (|mu_hat - mu0| beyond "
                         "about 1e150, or covariances beyond about 1e300)")
    return NIWPosterior(mu=mu, Sigma=Sigma)


class LinearGaussianDynamics(NamedTuple):
    """p(x' | x, u) = N(Fxu [x; u] + fc, cov): the dynamics matrix Fxu
    (dX, dX+dU), the offset fc (dX,) and the noise covariance cov (dX, dX)."""

    Fxu: FloatArray
    fc: FloatArray
    cov: FloatArray


def condition_gaussian(mu: ArrayLike, Sigma: ArrayLike, n_in: int, ridge: float = 1e-6) -> LinearGaussianDynamics:
    """Conditions the joint Gaussian N(mu, Sigma) over [a; b] on its first
    ``n_in`` entries a (the paper's Eq. 2)::

        Fxu = Sigma_ba (Sigma_aa + ridge I)^{-1},  fc = mu_b - Fxu mu_a
        cov = Sigma_bb - Fxu (Sigma_aa + ridge I) Fxu^T   (symmetric)

    The ridge is added to the diagonal of Sigma_aa only. Raises ``ValueError``
    for a wrong shape, NaN/inf or an asymmetric Sigma, and
    :data:`DegenerateCovarianceError` when Sigma_aa + ridge I is not positive
    definite or cov has a negative diagonal (Sigma not positive semi-definite).
    """
    return LinearGaussianDynamics(
        *_core.condition_gaussian(float64("mu", mu), float64("Sigma", Sigma), integer("n_in", n_in), real("ridge", ridge))
    )


__all__ = ["MAX_TUPLE_MAGNITUDE", "LinearGaussianDynamics", "NIWPosterior", "OnlineNIW", "condition_gaussian", "niw_map"]

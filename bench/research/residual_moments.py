"""A prototype (refuted, docs/notebook.md 2026-12-15): the online moments
hold residuals, x_t minus the prior's linearisation from the previous step
applied to [x_{t-1}; u_{t-1}], under the prior moved to residual
coordinates (zero mean, its [x; u] spread kept); the local model is the
prior's linearisation plus the posterior's residual model. It wraps the C++
estimator without changing it; compared with the same method on raw tuples.

    python bench/research/residual_moments.py --method adapt-nn2-honest-along-plan --seeds 100-131
    python bench/research/residual_moments.py --method adapt-nn2-honest-along-plan --seeds 100-131 --raw
"""
from __future__ import annotations

import sys
from typing import Any

import numpy as np
from _common import dev_args, dev_parser, success_counts
from adaptmpc.core import (
    AdaptiveEstimator,
    EstimatorStep,
    LinearGaussianDynamics,
    condition_gaussian,
)


class ResidualEstimator:
    """Duck-types :class:`adaptmpc.core.AdaptiveEstimator` for AdaptiveMPC."""

    def __init__(self, inner: AdaptiveEstimator) -> None:
        self.inner, self.options = inner, inner.options
        self.n_in, self.dx = inner.dx + inner.du, inner.dx
        self.lin: tuple[np.ndarray, np.ndarray] | None = None

    beta = property(lambda self: self.inner.beta)
    N = property(lambda self: self.inner.N)
    last_forgetting = property(lambda self: self.inner.last_forgetting)

    def reset(self, mean: np.ndarray, cov: np.ndarray) -> None:
        """The moments of the prior data's residuals from one global linear fit."""
        n = self.n_in
        Saa, Sba, Sbb = cov[:n, :n], cov[n:, :n], cov[n:, n:]
        K = np.linalg.solve(Saa + 1e-9 * np.eye(n), Sba.T).T
        res = Sbb - K @ Sba.T
        start = np.zeros_like(cov)
        start[:n, :n], start[n:, n:] = Saa, 0.5 * (res + res.T)
        self.inner.reset(np.concatenate([mean[:n], np.zeros(self.dx)]), start)
        self.lin = None

    def _residual_prior(self, Phi: np.ndarray, mu0: np.ndarray, n0: float):  # type: ignore[no-untyped-def]
        n = self.n_in
        J, c, _ = condition_gaussian(mu0, Phi / n0, n, self.options.ridge)
        T = np.eye(Phi.shape[0])
        T[n:, :n] = -J
        Phi_r = T @ Phi @ T.T
        mu_r = T @ mu0
        mu_r[n:] -= c
        return J, c, 0.5 * (Phi_r + Phi_r.T), mu_r

    @staticmethod
    def _full(out: EstimatorStep, J: np.ndarray, c: np.ndarray) -> EstimatorStep:
        d = out.dynamics
        return EstimatorStep(LinearGaussianDynamics(J + d.Fxu, c + d.fc, d.cov), out.forgetting, out.fell_back)

    def step(self, p: np.ndarray, Phi: np.ndarray, mu0: np.ndarray, m: float, n0: float) -> EstimatorStep:
        n = self.n_in
        J, c, Phi_r, mu_r = self._residual_prior(Phi, mu0, n0)
        J_prev, c_prev = self.lin if self.lin is not None else (J, c)
        q = p.copy()
        q[n:] = p[n:] - (J_prev @ p[:n] + c_prev)
        self.lin = (J, c)
        return self._full(self.inner.step(q, Phi_r, mu_r, m, n0), J, c)

    def posterior(self, Phi: np.ndarray, mu0: np.ndarray, m: float, n0: float) -> EstimatorStep:
        J, c, Phi_r, mu_r = self._residual_prior(Phi, mu0, n0)
        self.lin = (J, c)
        return self._full(self.inner.posterior(Phi_r, mu_r, m, n0), J, c)


def main() -> int:
    parser = dev_parser(__doc__)
    parser.add_argument("--raw", action="store_true", help="the method as it is (raw tuples), for comparison")
    args, seeds = dev_args(parser)
    floor: list[float] = []

    def alter(ctl: Any, env: Any) -> None:
        mpc = ctl.mpc
        if not args.raw:
            mpc.estimator = ResidualEstimator(AdaptiveEstimator(mpc.dx, mpc.du, mpc.forgetting))

    def each(record: Any, ctl: Any) -> None:
        bound = ctl.mpc.forgetting.beta_bounds[0]
        floor.append(float(np.mean(np.array(record.diagnostics["beta"]) <= bound + 1e-9)))

    counts = success_counts(args.method, args.tasks, seeds, alter, each)
    print(f"{args.method}, {'raw tuples' if args.raw else 'residual moments'}: "
          f"{' / '.join(map(str, counts))} = {sum(counts)}/{len(counts) * len(seeds)}; beta at its floor in "
          f"{np.mean(floor):.0%} of the steps")
    return 0


if __name__ == "__main__":
    sys.exit(main())

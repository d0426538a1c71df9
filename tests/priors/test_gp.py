"""The GP prior (adaptmpc.priors.gp): its Jacobian against finite
differences, its predictions of a smooth system, a valid NIW, and its sizes
checked."""

from __future__ import annotations

from extras import requires

requires("learn")

import numpy as np
import pytest

from adaptmpc.data import TransitionDataset
from adaptmpc.priors import PriorContext


def test_gp_prior_jacobian_matches_finite_differences_and_predicts_a_smooth_system():
    from adaptmpc.priors import GPPrior

    rng = np.random.default_rng(8)
    n = 1200
    x = rng.normal(size=(n, 6)) * 0.5
    u = rng.normal(size=(n, 3))
    x_next = x + 0.05 * np.tanh(np.hstack([x[:, 3:], u]) @ rng.normal(size=(6, 6)))
    data = TransitionDataset(x, u, x_next, np.full(n, "a"), np.arange(n) // 100)
    prior = GPPrior.fit(data, n_points=500, n_hyper=200, seed=0)
    ctx = PriorContext(x=x[0], u=u[0])
    f, J = prior.linearize(ctx)
    eps = 1e-6
    z = np.concatenate([x[0], u[0]])
    J_fd = np.stack([(prior.predict((z + eps * e)[:6], (z + eps * e)[6:]) - prior.predict((z - eps * e)[:6], (z - eps * e)[6:]))
                     / (2 * eps) for e in np.eye(9)], axis=1)
    np.testing.assert_allclose(J, J_fd, atol=1e-6)
    test = rng.choice(n, 100, replace=False)
    err = np.array([prior.predict(x[i], u[i]) for i in test]) - x_next[test]
    assert np.sqrt((err**2).mean()) < 0.3 * np.sqrt(((x_next[test] - x[test]) ** 2).mean())
    params = prior.evaluate(ctx)
    np.testing.assert_allclose(params.Phi, params.Phi.T)
    assert np.linalg.eigvalsh(params.Phi).min() > -1e-9
    with pytest.raises(ValueError, match="n_points and n_hyper must be >= 10"):
        GPPrior.fit(data, n_points=5)

"""The network prior (adaptmpc.priors.network.NetworkPrior): a symmetric
positive semi-definite Phi and the network's linearisation, bad arguments
refused, pickling for workers, and the plan's linearisation checking its
arguments before any work."""

from __future__ import annotations

from extras import requires

requires("learn")

import numpy as np
import pytest

from adaptmpc.priors import NetworkPrior, PriorContext
from adaptmpc.priors.serialization import SHIPPED


def test_network_prior_gives_a_symmetric_psd_phi_and_its_linearisation():
    prior = NetworkPrior(SHIPPED / "nn2-without-insert-cylinder.pt", alpha=0.5)
    rng = np.random.default_rng(3)
    x, u = prior.mean[:32] + 0.1 * rng.normal(size=32), rng.normal(size=7)
    ctx = PriorContext(x=x, u=u, x_prev=x - 0.01, u_prev=u)
    params = prior.evaluate(ctx)
    np.testing.assert_allclose(params.Phi, params.Phi.T)
    assert np.linalg.eigvalsh(params.Phi).min() > -1e-9 and params.m == params.n0 == 1.0
    f, J = prior.linearize(ctx)
    np.testing.assert_allclose(params.mu0, np.concatenate([x, u, f]))
    np.testing.assert_allclose(params.Phi[39:, :39], 0.5 * J)
    # conditioning the prior on [x; u] gives back the network's linearisation
    from adaptmpc.core import condition_gaussian

    model = condition_gaussian(params.mu0, params.Phi / params.n0, 39, ridge=1e-12)
    np.testing.assert_allclose(model.Fxu, J, atol=1e-8)
    np.testing.assert_allclose(model.Fxu @ np.r_[x, u] + model.fc, f, atol=1e-8)
    # no previous step yet: the context is the arm at rest
    f0, _ = prior.linearize(PriorContext(x=x, u=u))
    f1, _ = prior.linearize(PriorContext(x=x, u=u, x_prev=x, u_prev=np.zeros(7)))
    np.testing.assert_array_equal(f0, f1)


def test_network_prior_rejects_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match="alpha must be finite and > 0"):
        NetworkPrior(SHIPPED / "nn1-without-stack-square.pt", alpha=0.0)
    with pytest.raises(FileNotFoundError, match="no network prior"):
        NetworkPrior(tmp_path / "missing.pt")
    prior = NetworkPrior(SHIPPED / "nn1-without-stack-square.pt")
    with pytest.raises(ValueError, match="context x and u must have shapes"):
        prior.evaluate(PriorContext(x=np.zeros(31), u=np.zeros(7)))
    import pickle

    copy = pickle.loads(pickle.dumps(prior))  # workers receive priors by pickling
    ctx = PriorContext(x=prior.mean[:32], u=np.zeros(7))
    np.testing.assert_array_equal(copy.evaluate(ctx).Phi, prior.evaluate(ctx).Phi)


def test_linearize_along_checks_its_arguments_before_any_work():
    prior = NetworkPrior(SHIPPED / "nn2s-without-insert-cylinder.pt")
    rng = np.random.default_rng(4)
    X, U = rng.normal(size=(15, 32)), rng.normal(size=(15, 7))
    bad_x = X.copy()
    bad_x[3, 4] = np.nan
    for args, error, message in [((X[:3], U, X, U), ValueError, r"U_prev must have shape \(T, 7\).*T = 3"),
                                 ((X, U, X[:, :5], U), ValueError, r"X must have shape \(T, 32\)"),
                                 ((X, U, X, U[0]), ValueError, r"U must have shape"),
                                 ((X, U, bad_x, U), ValueError, "X contains NaN or inf"),
                                 ((X, U, X, U.astype(complex)), TypeError, "U must be a real array")]:
        with pytest.raises(error, match=message):
            prior.linearize_along(*args)
    f, J = prior.linearize_along(X, U, X, U)
    assert f.shape == (15, 32) and J.shape == (15, 32, 39)

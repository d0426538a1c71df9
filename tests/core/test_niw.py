"""The normal-inverse-Wishart parts of the estimator (adaptmpc.core.niw;
steps 3-5 of the control loop in docs/method.md): the online moments, the
NIW map and the Gaussian conditioning, the limits that pin their
conventions down, and inputs that are refused (including those that would
overflow or are not a covariance). NumPy only; the twins on random problems
drawn by Hypothesis are in test_niw_properties.py."""

from __future__ import annotations

import numpy as np
import pytest

from adaptmpc.core import (
    DegenerateCovarianceError,
    ForgettingOptions,
    OnlineNIW,
    adapt_forgetting,
    condition_gaussian,
    niw_map,
)

from problems import linear_data, random_spd


def test_forgetting_one_over_t_gives_the_batch_moments(rng):
    P = rng.normal(size=(50, 6)) @ rng.normal(size=(6, 6)) + rng.normal(size=6)
    est = OnlineNIW.from_gaussian(rng.normal(size=6), random_spd(rng, 6))  # forgotten at t = 1
    for t, p in enumerate(P, start=1):
        est.update(p, 1.0 - 1.0 / t)
    np.testing.assert_allclose(est.mean, P.mean(axis=0), rtol=1e-12)
    np.testing.assert_allclose(est.cov, np.cov(P.T, bias=True), rtol=1e-9, atol=1e-12)


def test_from_gaussian_sets_the_moments(rng):
    mean, S = rng.normal(size=4), random_spd(rng, 4)
    est = OnlineNIW.from_gaussian(mean, S)
    np.testing.assert_allclose(est.mean, mean)
    np.testing.assert_allclose(est.cov, S, atol=1e-14)
    est.update(rng.normal(size=4), 1.0)  # beta = 1 keeps everything
    np.testing.assert_allclose(est.mean, mean)


def test_niw_map_uses_the_standard_posterior_mean(rng):
    mu_hat, mu0 = rng.normal(size=3), rng.normal(size=3)
    S = np.eye(3)
    mu, _ = niw_map(mu_hat, S, 4.0, S, mu0, 1.0, 2.0)
    np.testing.assert_allclose(mu, (1.0 * mu0 + 4.0 * mu_hat) / 5.0)  # not (m mu0 + n0 mu_hat)/(m + n0)


def test_many_samples_reproduce_least_squares(rng):
    dx, du = 3, 2
    _, _, _, P = linear_data(rng, 200, dx, du, noise=0.1)
    mu_hat, S_hat = P.mean(axis=0), np.cov(P.T, bias=True)
    Phi = random_spd(rng, P.shape[1]) * 10  # a wrong prior
    mu, Sigma = niw_map(mu_hat, S_hat, 1e12, Phi, rng.normal(size=P.shape[1]), 1.0, 1.0)
    Fxu, fc, _ = condition_gaussian(mu, Sigma, dx + du, ridge=0.0)
    Z = np.hstack([P[:, : dx + du], np.ones((200, 1))])
    W, *_ = np.linalg.lstsq(Z, P[:, dx + du :], rcond=None)
    np.testing.assert_allclose(Fxu, W[:-1].T, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(fc, W[-1], rtol=1e-7, atol=1e-9)


def test_no_samples_reproduce_the_prior(rng):
    d = 7
    Phi, mu0, n0 = random_spd(rng, d), rng.normal(size=d), 3.0
    mu, Sigma = niw_map(rng.normal(size=d), random_spd(rng, d), 0.0, Phi, mu0, 2.0, n0)
    np.testing.assert_allclose(mu, mu0)
    np.testing.assert_allclose(Sigma, Phi / n0)


def test_conditioning_recovers_a_known_linear_gaussian_model(rng):
    dx, du = 4, 2
    A, B = rng.normal(size=(dx, dx)), rng.normal(size=(dx, du))
    c, noise = rng.normal(size=dx), random_spd(rng, dx)
    Fxu = np.hstack([A, B])
    m_in, S_in = rng.normal(size=dx + du), random_spd(rng, dx + du)
    mu = np.concatenate([m_in, Fxu @ m_in + c])
    Sigma = np.block([[S_in, S_in @ Fxu.T], [Fxu @ S_in, Fxu @ S_in @ Fxu.T + noise]])
    got = condition_gaussian(mu, Sigma, dx + du, ridge=0.0)
    np.testing.assert_allclose(got.Fxu, Fxu, rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(got.fc, c, rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(got.cov, noise, rtol=1e-8, atol=1e-10)


def test_ridge_goes_on_the_diagonal_of_the_input_block_only(rng):
    mu, Sigma = rng.normal(size=5), random_spd(rng, 5)
    r = 0.7
    got = condition_gaussian(mu, Sigma, 3, ridge=r)
    Saa = Sigma[:3, :3] + r * np.eye(3)
    np.testing.assert_allclose(got.Fxu, Sigma[3:, :3] @ np.linalg.inv(Saa), rtol=1e-10)
    # a scalar added to the whole block (an old bug elsewhere) gives something else
    wrong = Sigma[3:, :3] @ np.linalg.inv(Sigma[:3, :3] + r)
    assert not np.allclose(got.Fxu, wrong, rtol=1e-3)


def test_singular_input_covariance_is_rejected():
    Sigma = np.zeros((3, 3))
    Sigma[2, 2] = 1.0
    with pytest.raises(DegenerateCovarianceError, match=r"Sigma\[:n_in, :n_in\] \+ ridge\*I is not positive definite"):
        condition_gaussian(np.zeros(3), Sigma, 2, ridge=0.0)
    condition_gaussian(np.zeros(3), Sigma, 2, ridge=1e-6)  # the ridge makes it usable


def test_indefinite_joint_covariance_is_rejected():
    Sigma = np.array([[1.0, 2.0], [2.0, 1.0]])  # eigenvalues 3 and -1
    with pytest.raises(DegenerateCovarianceError, match="not positive semi-definite"):
        condition_gaussian(np.zeros(2), Sigma, 1, ridge=0.0)


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda: OnlineNIW(5).update(np.zeros(4), 0.5), r"p must have shape \(dim,\) = \(5,\)"),
        (lambda: OnlineNIW(5).update(np.zeros(5), 1.5), r"beta must be in \[0, 1\]"),
        (lambda: OnlineNIW(5).update(np.full(5, np.inf), 0.5), "p contains NaN or inf"),
        (lambda: OnlineNIW(1), "dim must be >= 2"),
        (lambda: niw_map(np.zeros(3), np.eye(3), -1.0, np.eye(3), np.zeros(3), 1.0, 1.0), "N must be finite and >= 0"),
        (lambda: niw_map(np.zeros(3), np.eye(3), 1.0, np.eye(3), np.zeros(3), 0.0, 1.0), "m must be finite and > 0"),
        (lambda: niw_map(np.zeros(3), np.eye(3), 1.0, np.triu(np.ones((3, 3))), np.zeros(3), 1.0, 1.0), "Phi must be symmetric"),
        (lambda: niw_map(np.zeros(3), np.eye(2), 1.0, np.eye(3), np.zeros(3), 1.0, 1.0), r"S_hat must have shape \(d, d\) = \(3, 3\)"),
        (lambda: condition_gaussian(np.zeros(3), np.eye(3), 3), "n_in must satisfy 1 <= n_in < d"),
        (lambda: condition_gaussian(np.zeros(3), np.eye(3), 1, ridge=-1.0), "ridge must be finite and >= 0"),
        (lambda: adapt_forgetting(np.zeros(3), np.eye(3), np.zeros(3), np.eye(3), 1.0, np.zeros(2), np.zeros(2)), r"x must have shape"),
        (lambda: ForgettingOptions(beta_bounds=(0.9, 0.1)), "beta_bounds must be"),
        (lambda: ForgettingOptions(eta0=-5.0), "eta0 must be finite and > 0"),
        (lambda: ForgettingOptions(n_bounds=(1.0, float("inf"))), "n_bounds must be"),
        (lambda: ForgettingOptions(beta_init=2.0), r"beta_init must be within beta_bounds"),
        (lambda: ForgettingOptions(order="first"), r"order must be one of paper, predict-first, got 'first'"),
        (lambda: adapt_forgetting(np.zeros(3), np.eye(3), np.zeros(3), np.eye(3), 0.0, np.zeros(2), np.zeros(1)), "n0 must be finite and > 0"),
    ],
)
def test_bad_inputs_are_rejected(call, message):
    with pytest.raises(ValueError, match=message):
        call()


def test_estimator_inputs_that_would_overflow_or_are_not_a_covariance_are_refused():
    est = OnlineNIW(4)
    with pytest.raises(ValueError, match="p has entries beyond"):
        est.update(np.full(4, 1e200), 0.5)
    np.testing.assert_array_equal(est.second_moment, 0.0)  # untouched
    with pytest.raises(ValueError, match="cov must be positive semi-definite"):
        OnlineNIW.from_gaussian(np.zeros(3), -np.eye(3))
    with pytest.raises(ValueError, match="mu_hat must have at least one entry|d must be >= 1"):
        niw_map(np.zeros(0), np.zeros((0, 0)), 1.0, np.zeros((0, 0)), np.zeros(0), 1.0, 1.0)
    with pytest.raises(ValueError, match="mean has entries beyond 1e\\+150"):
        OnlineNIW.from_gaussian(np.full(3, 1e200), np.eye(3))
    OnlineNIW.from_gaussian(np.ones(3), 1e308 * np.eye(3))  # huge but a covariance: its check must not overflow
    with pytest.raises(ValueError, match="the posterior overflows"):
        niw_map(np.full(2, 1e200), np.eye(2), 1.0, np.eye(2), np.zeros(2), 1.0, 1.0)

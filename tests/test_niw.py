"""The online NIW estimator (steps 3-6 of the control loop in docs/method.md): agreement with its
twin and the limits that pin its conventions down."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from adaptmpc import _reference as ref
from adaptmpc.core import (
    AdaptiveEstimator,
    DegenerateCovarianceError,
    ForgettingOptions,
    OnlineNIW,
    adapt_forgetting,
    condition_gaussian,
    niw_map,
)

from problems import random_spd
from tolerances import (C, EPS, assert_twin, conditioning_tolerances, estimator_twin_step, forgetting_tol,
                        niw_map_bound)


@given(dim=st.integers(2, 12), steps=st.integers(1, 30), seed=st.integers(0, 2**32 - 1))
def test_online_moments_match_reference(dim, steps, seed):
    rng = np.random.default_rng(seed)
    est, twin = OnlineNIW(dim), ref.OnlineNIW(dim)
    mean, S = rng.normal(size=dim), random_spd(rng, dim)
    est.reset(mean, S + np.outer(mean, mean))
    twin.reset(mean, S + np.outer(mean, mean))
    peak = float(np.abs(mean).max())  # the moments are convex combinations: no entry's terms exceed these
    for _ in range(steps):
        p, beta = rng.normal(size=dim), rng.uniform(0, 1)
        est.update(p, beta)
        twin.update(p, beta)
        peak = max(peak, float(np.abs(p).max()))
    tol, D_peak = C * EPS * (steps + 1), max(peak**2, float(np.abs(S + np.outer(mean, mean)).max()))
    assert_twin(est.mean, twin.mean, tol, scale=peak, err_msg="mean")
    assert_twin(est.cov, twin.cov, tol, scale=D_peak + peak**2, err_msg="cov")  # D - mu mu^T cancels
    assert_twin(est.second_moment, twin.second_moment, tol, scale=D_peak, err_msg="D")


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


@given(dim=st.integers(2, 10), N=st.floats(0.0, 1e3), m=st.floats(0.1, 10), n0=st.floats(0.1, 10), seed=st.integers(0, 2**32 - 1))
def test_niw_map_matches_reference(dim, N, m, n0, seed):
    rng = np.random.default_rng(seed)
    args = (rng.normal(size=dim), random_spd(rng, dim), N, random_spd(rng, dim), rng.normal(size=dim), m, n0)
    mu, Sigma = niw_map(*args)
    mu2, Sigma2 = ref.niw_map(*args)
    d_mu, d_Sigma = niw_map_bound(*args)  # sums, no solve: each entry to its terms' size
    assert_twin(mu, mu2, atol=d_mu, err_msg="mu")
    assert_twin(Sigma, Sigma2, atol=d_Sigma, err_msg="Sigma")
    np.testing.assert_array_equal(Sigma, Sigma.T)


def test_niw_map_uses_the_standard_posterior_mean(rng):
    mu_hat, mu0 = rng.normal(size=3), rng.normal(size=3)
    S = np.eye(3)
    mu, _ = niw_map(mu_hat, S, 4.0, S, mu0, 1.0, 2.0)
    np.testing.assert_allclose(mu, (1.0 * mu0 + 4.0 * mu_hat) / 5.0)  # not (m mu0 + n0 mu_hat)/(m + n0)


def linear_data(rng, n, dx, du, noise):
    A = rng.normal(size=(dx, dx)) * 0.5
    B = rng.normal(size=(dx, du))
    c = rng.normal(size=dx)
    X = rng.normal(size=(n, dx))
    U = rng.normal(size=(n, du))
    Xn = X @ A.T + U @ B.T + c + noise * rng.normal(size=(n, dx))
    return A, B, c, np.hstack([X, U, Xn])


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


@given(dim=st.integers(2, 12), seed=st.integers(0, 2**32 - 1), ridge=st.sampled_from([0.0, 1e-6, 0.3]))
def test_conditioning_matches_reference(dim, seed, ridge):
    rng = np.random.default_rng(seed)
    n_in = int(rng.integers(1, dim))
    mu, Sigma = rng.normal(size=dim), random_spd(rng, dim)
    got = condition_gaussian(mu, Sigma, n_in, ridge)
    want = ref.condition_gaussian(mu, Sigma, n_in, ridge)
    tol, sizes = conditioning_tolerances(mu, Sigma, n_in, ridge, want[0])
    for name, g, w, size in zip(("Fxu", "fc", "cov"), got, want, sizes):
        assert_twin(g, w, tol, scale=size, err_msg=name)
    np.testing.assert_array_equal(got.cov, got.cov.T)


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


def forgetting_case(rng, prior_error):
    """Empirical moments of exact linear data; a prior whose mean is off by prior_error."""
    dx, du = 3, 2
    A, B, c, P = linear_data(rng, 400, dx, du, noise=0.01)
    mu_hat, S_hat = P.mean(axis=0), np.cov(P.T, bias=True)
    mu0 = mu_hat.copy()
    mu0[dx + du :] += prior_error
    xu = P[-1, : dx + du]
    return mu_hat, S_hat, mu0, S_hat.copy(), xu, P[-1, dx + du :]


def test_forgetting_matches_reference(rng):
    mu_hat, S_hat, mu0, Phi, xu, x = forgetting_case(rng, 0.05)
    got = adapt_forgetting(mu_hat, S_hat, mu0, Phi, 2.0, xu, x)
    want = ref.adapt_forgetting(mu_hat, S_hat, mu0, Phi, 2.0, xu, x)
    assert_twin(tuple(got), want, atol=forgetting_tol(mu_hat, S_hat, mu0, Phi, 2.0, xu, x, ForgettingOptions()))


def test_forgetting_moves_the_documented_way_as_the_prior_gets_worse(rng):
    results = []
    for error in [0.01, 0.1, 1.0, 10.0]:
        mu_hat, S_hat, mu0, Phi, xu, x = forgetting_case(np.random.default_rng(1), error)
        results.append(adapt_forgetting(mu_hat, S_hat, mu0, Phi, 1.0, xu, x))
    rhos = [r.rho for r in results]
    assert rhos == sorted(rhos, reverse=True)  # a worse prior makes the data look better
    assert [r.beta for r in results] == sorted(r.beta for r in results)
    assert [r.N for r in results] == sorted(r.N for r in results)
    assert results[-1].beta == 0.99 and results[-1].N == 1e4  # clamped at the top


def test_forgetting_clamps_and_guards():
    d = 3
    S = np.eye(d)
    mu0 = np.zeros(d)
    # Both models exact: 0/0 gives rho = 1, so beta = 1 - 8 clamps to 0.1 and N = 1.
    r = adapt_forgetting(np.zeros(d), S, mu0, S, 1.0, np.zeros(2), np.zeros(1))
    assert r.rho == pytest.approx(1.0) and r.beta == 0.1 and r.N == 1.0
    # Empirical model far worse than the prior: rho huge, N at its floor.
    mu_hat = np.array([0.0, 0.0, 5.0])
    r = adapt_forgetting(mu_hat, S, mu0, S, 1.0, np.zeros(2), np.zeros(1),
                         ForgettingOptions(n_bounds=(0.5, 50.0)))
    assert r.beta == 0.1 and r.N == 0.5 and r.err_emp == pytest.approx(25.0)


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


# ----------------------------------------------------------------------------- the estimator step


def estimator_problem(rng, dx, du):
    """Moments, a prior and a short run of tuples from a noisy linear system."""
    d = 2 * dx + du
    A, B, c, P = linear_data(rng, 60, dx, du, noise=0.05)
    mean, cov = P.mean(axis=0) + 0.1 * rng.normal(size=d), random_spd(rng, d)
    return mean, cov, P


@given(dx=st.integers(1, 5), du=st.integers(1, 3), seed=st.integers(0, 2**32 - 1),
       eta0=st.sampled_from([0.5, 8.0]), beta_init=st.floats(0.1, 0.99),
       order=st.sampled_from(["paper", "predict-first"]))
def test_estimator_steps_match_the_twin(dx, du, seed, eta0, beta_init, order):
    rng = np.random.default_rng(seed)
    options = ForgettingOptions(eta0=eta0, beta_init=beta_init, n_bounds=(0.1, 1e3), order=order)
    mean, cov, P = estimator_problem(rng, dx, du)
    est, twin = AdaptiveEstimator(dx, du, options), ref.AdaptiveEstimator(dx, du, options)
    est.reset(mean, cov)
    twin.reset(mean, cov)
    d = 2 * dx + du
    first = est.posterior(*prior_params(rng, d))
    carried = 0.0  # tolerances from the steps' conditioning (tests/tolerances.py), not a fixed rtol
    for t in range(12):
        Phi, mu0, m, n0 = prior_params(rng, d)
        got = est.step(P[t], Phi, mu0, m, n0)
        want, tol, carried = estimator_twin_step(twin, t + 1, carried, P[t], Phi, mu0, m, n0)
        for name, g, w, size in zip(("Fxu", "fc", "cov"), got.dynamics, want, tol.scales):
            assert_twin(g, w, tol.rtol, scale=size, err_msg=f"step {t}: {name}")
        assert_twin(tuple(got.forgetting), twin.last, atol=tol.forgetting, err_msg=f"step {t}: forgetting")
        assert got.fell_back == twin.fell_back
        assert (est.beta, est.N) == (got.forgetting.beta, got.forgetting.N)
    # beta agrees to rounding (above), and the moments with it
    peak = float(np.abs(np.vstack([mean, P[:12]])).max())
    assert_twin(est.mean, twin.moments.mean, C * EPS * 12 + carried, scale=peak, err_msg="mean")
    assert_twin(est.cov, twin.moments.cov, C * EPS * 12 + carried, scale=float(np.abs(cov).max()) + 2 * peak**2,
                err_msg="cov")
    assert np.isnan(first.forgetting.rho) and first.forgetting.beta == beta_init


def test_predict_first_predicts_with_the_moments_before_the_tuple(rng):
    # The same kernels as the separate calls, in the other order: the rule
    # sees the moments without P[t], then P[t] joins them with the new beta.
    dx, du = 3, 2
    d, n_in = 2 * dx + du, dx + du
    options = ForgettingOptions(order="predict-first")
    mean, cov, P = estimator_problem(rng, dx, du)
    est, moments = AdaptiveEstimator(dx, du, options), OnlineNIW.from_gaussian(mean, cov)
    est.reset(mean, cov)
    Phi, mu0 = random_spd(rng, d), rng.normal(size=d)
    for t in range(15):
        fr = adapt_forgetting(moments.mean, moments.cov, mu0, Phi, 2.0, P[t, :n_in], P[t, n_in:], options)
        moments.update(P[t], fr.beta)
        mu, Sigma = niw_map(moments.mean, moments.cov, fr.N, Phi, mu0, 1.0, 2.0)
        want = condition_gaussian(mu, Sigma, n_in, options.ridge)
        got = est.step(P[t], Phi, mu0, 1.0, 2.0)
        np.testing.assert_allclose(got.dynamics.Fxu, want.Fxu, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(got.dynamics.fc, want.fc, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(tuple(got.forgetting), tuple(fr), rtol=1e-9, atol=1e-14)


def prior_params(rng, d):
    return random_spd(rng, d), rng.normal(size=d), float(rng.uniform(0.5, 2)), float(rng.uniform(0.5, 2))


def test_the_fused_step_equals_the_separate_calls(rng):
    dx, du = 4, 2
    d, n_in = 2 * dx + du, dx + du
    options = ForgettingOptions()
    mean, cov, P = estimator_problem(rng, dx, du)
    est, moments = AdaptiveEstimator(dx, du, options), OnlineNIW.from_gaussian(mean, cov)
    est.reset(mean, cov)
    beta = options.beta_init
    Phi, mu0 = random_spd(rng, d), rng.normal(size=d)
    for t in range(20):
        # the same prior at every step, as the linear prior gives: the rule reuses its factor
        moments.update(P[t], beta)
        fr = adapt_forgetting(moments.mean, moments.cov, mu0, Phi, 2.0, P[t, :n_in], P[t, n_in:], options)
        mu, Sigma = niw_map(moments.mean, moments.cov, fr.N, Phi, mu0, 1.0, 2.0)
        want = condition_gaussian(mu, Sigma, n_in, options.ridge)
        got = est.step(P[t], Phi, mu0, 1.0, 2.0)
        for g, w in zip(got.dynamics, want):
            np.testing.assert_array_equal(g, w)  # the same kernels in the same order
        assert tuple(got.forgetting) == tuple(fr)
        beta = fr.beta


def test_a_prior_that_comes_back_is_factored_again(rng):
    """The rule reuses the factor of an unchanged prior block only: alternating
    priors give what a fresh estimator gives for each."""
    dx, du = 3, 2
    d = 2 * dx + du
    mean, cov, P = estimator_problem(rng, dx, du)
    priors = [prior_params(rng, d) for _ in range(2)]
    est = AdaptiveEstimator(dx, du)
    est.reset(mean, cov)
    outs = [est.step(P[t], *priors[t % 2]) for t in range(6)]
    for t in range(6):
        fresh = AdaptiveEstimator(dx, du)
        fresh.reset(mean, cov)
        for s in range(t + 1):
            last = fresh.step(P[s], *priors[s % 2])
        for g, w in zip(outs[t].dynamics, last.dynamics):
            np.testing.assert_array_equal(g, w)


def test_a_degenerate_empirical_covariance_falls_back_and_a_degenerate_posterior_raises():
    dx, du = 2, 1
    d = 2 * dx + du
    options = ForgettingOptions(ridge=0.0)
    est = AdaptiveEstimator(dx, du, options)
    est.reset(np.zeros(d), np.zeros((d, d)))  # exact, singular moments
    p = np.zeros(d)
    out = est.step(p, np.eye(d), np.zeros(d), 1.0, 1.0)  # beta = 0.9 keeps the moments singular
    assert out.fell_back and (out.forgetting.beta, out.forgetting.N) == (0.1, 0.1)
    assert np.isnan(out.forgetting.rho) and np.all(np.isfinite(out.dynamics.Fxu))
    last, fell_back = est.last_forgetting
    assert fell_back and (last.beta, last.N) == (0.1, 0.1) and np.isnan(last.rho)
    with pytest.raises(DegenerateCovarianceError, match="posterior"):
        est.step(p, -np.eye(d), np.zeros(d), 1.0, 1.0)
    assert est.last_forgetting[1]  # the rule's outcome is kept


@pytest.mark.parametrize("call, message", [
    (lambda e: e.step(np.zeros(6), np.eye(7), np.zeros(7), 1.0, 1.0), r"p must have shape \(dim,\)"),
    (lambda e: e.step(np.full(7, np.nan), np.eye(7), np.zeros(7), 1.0, 1.0), "p contains NaN or inf"),
    (lambda e: e.step(np.zeros(7), np.triu(np.ones((7, 7))), np.zeros(7), 1.0, 1.0), "Phi must be symmetric"),
    (lambda e: e.posterior(np.eye(7), np.zeros(7), 0.0, 1.0), "m must be finite and > 0"),
    (lambda e: e.reset(np.zeros(7), np.eye(6)), r"cov must have shape \(dim, dim\) = \(7, 7\)"),
])
def test_estimator_arguments_are_checked_before_any_work(call, message):
    est = AdaptiveEstimator(3, 1)
    est.reset(np.zeros(7), np.eye(7))
    mean_before = est.mean
    with pytest.raises(ValueError, match=message):
        call(est)
    np.testing.assert_array_equal(est.mean, mean_before)


def test_a_checked_prior_is_not_trusted_when_it_changes():
    """The estimator checks Phi once while it stays the same matrix; any
    change (here an asymmetry, then a NaN) is checked again."""
    est = AdaptiveEstimator(3, 1)
    est.reset(np.zeros(7), np.eye(7))
    Phi = np.eye(7)
    est.posterior(Phi, np.zeros(7), 1.0, 1.0)
    est.posterior(Phi, np.zeros(7), 1.0, 1.0)  # the same matrix again
    bad = Phi.copy()
    bad[0, 1] = 0.5
    for _ in range(2):  # a failed check is not remembered as a pass
        with pytest.raises(ValueError, match="Phi must be symmetric"):
            est.posterior(bad, np.zeros(7), 1.0, 1.0)
    Phi[2, 2] = np.nan  # changed in place after it passed
    with pytest.raises(ValueError, match="Phi contains NaN or inf"):
        est.step(np.zeros(7), Phi, np.zeros(7), 1.0, 1.0)


# ----------------------------------------------------------------------------- the forgetting rule on a switch


def _switching_run(seed: int, options: ForgettingOptions, dx: int = 8, du: int = 4, before: int = 100,
                   after: int = 40) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A linear system whose dynamics switch suddenly at step ``before``,
    under a global linear prior fitted to both regimes (wrong for each, as a
    prior from other tasks is): the posterior model's relative error against
    the new dynamics, beta and N at every step."""
    from adaptmpc.priors.base import PriorContext
    from adaptmpc.priors.gaussian import LinearPrior

    r = np.random.default_rng(seed)
    systems = [(0.9 * np.linalg.qr(r.normal(size=(dx, dx)))[0], r.normal(size=(dx, du))) for _ in range(2)]

    def run(S, x, n):
        P = []
        for _ in range(n):
            u = r.normal(size=du)
            x_next = S[0] @ x + S[1] @ u + 0.01 * r.normal(size=dx)
            P.append(np.concatenate([x, u, x_next]))
            x = x_next
        return np.array(P), x

    both = np.vstack([run(systems[0], np.zeros(dx), 500)[0], run(systems[1], np.zeros(dx), 500)[0]])
    prior = LinearPrior(both.mean(0), np.cov(both.T))
    params = prior.evaluate(PriorContext(x=np.zeros(dx), u=np.zeros(du)))
    P1, x = run(systems[0], np.zeros(dx), before)
    P = np.vstack([P1, run(systems[1], x, after)[0]])
    new = np.hstack(systems[1])
    est = AdaptiveEstimator(dx, du, options)
    est.reset(*prior.moments())
    err, beta, N = [], [], []
    for p in P:
        out = est.step(p, params.Phi, params.mu0, params.m, params.n0)
        err.append(np.linalg.norm(out.dynamics.Fxu - new) / np.linalg.norm(new))
        beta.append(out.forgetting.beta)
        N.append(out.forgetting.N)
    return np.array(err), np.array(beta), np.array(N)


@pytest.mark.parametrize(("rho", "beta", "N"), [(1.0, 0.75, 1.0), (2.0, 0.5, 0.5), (4.0, 0.5, 0.25),
                                                 (0.04, 0.99, 25.0), (0.01, 0.99, 100.0)])
def test_the_fixed_rule_maps_the_honest_rho_into_betas_range(rho: float, beta: float, N: float) -> None:
    """eta0 = 0.25: models equally accurate give beta = 0.75, a moments' model
    twice as bad as the prior gives the floor, one 25 times better the top
    (block-diagonal Gaussians predict their x' mean, so the squared errors
    are those of the means)."""
    from adaptmpc.experiments.methods import HONEST_FORGETTING as FIXED_FORGETTING

    dx, du = 3, 2
    x = np.array([0.3, -0.2, 0.1])
    d = np.array([1.0, 0.0, 0.0])
    mu_hat = np.concatenate([np.zeros(dx + du), x + math.sqrt(rho) * 0.1 * d])
    mu0 = np.concatenate([np.zeros(dx + du), x + 0.1 * d])
    out = adapt_forgetting(mu_hat, np.eye(2 * dx + du), mu0, np.eye(2 * dx + du), 1.0, np.zeros(dx + du), x,
                           FIXED_FORGETTING)
    assert out.rho == pytest.approx(rho, rel=1e-6)
    assert out.beta == pytest.approx(beta, rel=1e-6)
    assert out.N == pytest.approx(N, rel=1e-6)


def test_after_a_sudden_switch_the_fixed_rule_forgets_and_tracks_while_the_paper_rule_trusts_the_old_model():
    from adaptmpc.experiments.methods import HONEST_FORGETTING as FIXED_FORGETTING

    tracked: dict[str, list[int]] = {"paper": [], "fixed": []}
    early: dict[str, list[float]] = {"paper": [], "fixed": []}
    for seed in range(6):
        for name, options in (("paper", ForgettingOptions()), ("fixed", FIXED_FORGETTING)):
            err, beta, N = _switching_run(seed, options)
            # the first step after which the model stays within 5 % of the new dynamics
            tracked[name].append(next((k for k in range(40) if np.all(err[100 + k:] < 0.05)), 40))
            early[name].append(float(err[100:120].mean()))  # the model's error in the first second
            wrong = err[100:105] > 0.3  # the first steps after the switch: the model is still wrong
            assert wrong.all()
            assert beta[90:100].min() > 0.9  # before the switch both rules keep a long window
            if name == "paper":
                # its moments have absorbed the newest tuple, so they "predict" it and
                # win: N at its upper bound while the model is wrong
                assert N[100:105].max() == options.n_bounds[1]
            else:
                # honest predictions: the moments lose, beta falls to its floor at once
                # and stays low while the model is wrong, N drops
                assert beta[100:102].max() <= options.beta_bounds[0] + 1e-12
                assert beta[100:105].mean() < 0.7
                assert N[100:105].max() < 2.0
                assert tracked[name][-1] < 40
                assert beta[100 + tracked[name][-1]:].min() > 0.9  # and recover once it tracks
    assert max(tracked["fixed"]) <= 35  # 1.75 s at 20 Hz
    # forgetting at once, the fixed rule's model is nearer the new dynamics in
    # the first second after the switch, on every seed
    assert all(f < p for f, p in zip(early["fixed"], early["paper"]))

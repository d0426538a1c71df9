"""The estimator's step (adaptmpc.core.estimator): the forgetting rule
against its twin and the way it moves, its clamps and guards; the whole step
(AdaptiveEstimator) against the separate calls, the predict-first order,
refactoring a prior that comes back, degenerate covariances, arguments
checked before any work (its options among them); the linearised step
against the step under the parameters built in Python (the shipped network
prior's linearisation: skipped without the 'learn' extra); and the fixed
forgetting rule on a system whose dynamics switch. NumPy only otherwise; the
twin of the whole step on random problems drawn by Hypothesis is in
test_estimator_properties.py."""

from __future__ import annotations

import math

import numpy as np
import pytest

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
from adaptmpc.priors import NetworkPrior, PriorContext
from adaptmpc.priors.base import niw_from_linearization

from problems import contexts, estimator_problem, linear_data, prior_params, random_spd
from tolerances import assert_twin, forgetting_tol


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


def test_options_are_checked_before_any_work():
    from adaptmpc import ForgettingOptions

    with pytest.raises(ValueError, match="beta_init must be within beta_bounds"):
        ForgettingOptions(beta_init=0.05, beta_bounds=(0.1, 0.99))
    with pytest.raises(ValueError, match="n_init"):
        ForgettingOptions(n_init=1e5, n_bounds=(0.1, 1e4))


# ----------------------------------------------------------------------------- the estimator step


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


def test_the_linearised_estimator_step_equals_the_step_under_the_built_parameters(prior: NetworkPrior) -> None:
    rng = np.random.default_rng(6)
    dx, du = 32, 7
    mean, cov = prior.mean, prior.cov
    fused, plain = AdaptiveEstimator(dx, du), AdaptiveEstimator(dx, du)
    fused.reset(mean, cov)
    plain.reset(mean, cov)
    Xp, Up, X, U = contexts(prior, rng, 6)
    for t in range(6):
        f, J = prior.linearize(PriorContext(x=X[t], u=U[t], x_prev=Xp[t], u_prev=Up[t]))
        params = niw_from_linearization(X[t], U[t], f, J, prior.alpha, prior.S_res, prior.n0, prior.m)
        p = np.r_[X[t], U[t], f + 0.01 * rng.normal(size=dx)]
        if t == 0:
            got = fused.posterior_linearized(X[t], U[t], f, J, prior.alpha, prior.S_res, prior.m, prior.n0)
            want = plain.posterior(params.Phi, params.mu0, params.m, params.n0)
        else:
            got = fused.step_linearized(p, X[t], U[t], f, J, prior.alpha, prior.S_res, prior.m, prior.n0)
            want = plain.step(p, params.Phi, params.mu0, params.m, params.n0)
        assert got is not None
        for g, w in zip(got.dynamics, want.dynamics):
            np.testing.assert_allclose(g, w, rtol=1e-9, atol=1e-10)
        np.testing.assert_allclose(tuple(got.forgetting)[:5], tuple(want.forgetting)[:5], rtol=1e-9, atol=1e-12)
    # parameters that overflow: None, and the estimator is as it was
    before = fused.posterior_linearized(X[0], U[0], f, J, prior.alpha, prior.S_res, prior.m, prior.n0)
    assert fused.step_linearized(p, X[0], U[0], f, 1e200 * J, prior.alpha, prior.S_res, prior.m, prior.n0) is None
    after = fused.posterior_linearized(X[0], U[0], f, J, prior.alpha, prior.S_res, prior.m, prior.n0)
    assert before is not None and after is not None
    for g, w in zip(before.dynamics, after.dynamics):
        np.testing.assert_array_equal(g, w)
    with pytest.raises(ValueError, match="J"):
        fused.step_linearized(p, X[0], U[0], f, J[:, :5], prior.alpha, prior.S_res, prior.m, prior.n0)
    # a residual covariance that is not positive semi-definite: refused before the tuple is taken
    w, V = np.linalg.eigh(prior.S_res)
    indefinite = prior.S_res - (w[0] + 0.1) * np.outer(V[:, 0], V[:, 0])
    for S in (indefinite, -np.eye(32)):
        with pytest.raises(ValueError, match="S must be positive semi-definite"):
            fused.step_linearized(p, X[0], U[0], f, J, prior.alpha, S, prior.m, prior.n0)
    again = fused.posterior_linearized(X[0], U[0], f, J, prior.alpha, prior.S_res, prior.m, prior.n0)
    assert again is not None
    for g, w_ in zip(again.dynamics, after.dynamics):
        np.testing.assert_array_equal(g, w_)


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

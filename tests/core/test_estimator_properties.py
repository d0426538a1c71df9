"""The estimator's whole step (adaptmpc.core.estimator.AdaptiveEstimator)
on random problems drawn by Hypothesis against its NumPy twin, step by step,
to tolerances from the steps' conditioning."""

from __future__ import annotations

from extras import requires

requires("test")

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from adaptmpc import _reference as ref
from adaptmpc.core import AdaptiveEstimator, ForgettingOptions

from problems import estimator_problem, prior_params
from tolerances import C, EPS, assert_twin, estimator_twin_step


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

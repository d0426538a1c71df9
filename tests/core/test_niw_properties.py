"""The normal-inverse-Wishart parts of the estimator (adaptmpc.core.niw)
on random problems drawn by Hypothesis against their NumPy twins: the online
moments, the NIW map and the Gaussian conditioning."""

from __future__ import annotations

from extras import requires

requires("test")

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from adaptmpc import _reference as ref
from adaptmpc.core import OnlineNIW, condition_gaussian, niw_map

from problems import random_spd
from tolerances import C, EPS, assert_twin, conditioning_tolerances, niw_map_bound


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

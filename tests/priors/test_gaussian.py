"""The Gaussian priors (adaptmpc.priors.gaussian): the GMM prior gives a
valid NIW and the documented component rule, and is fitted to a subset of
large data with its moments from all of it."""

from __future__ import annotations

from extras import requires

requires("learn")

import numpy as np
import pytest

from adaptmpc.data import TransitionDataset
from adaptmpc.priors import GMMPrior, LinearPrior, PriorContext, gmm_components

from point_mass import dataset, point_mass


def test_gmm_prior_gives_a_valid_niw_and_the_documented_component_rule():
    rng = np.random.default_rng(6)
    data = TransitionDataset.concatenate([
        dataset(*point_mass(1.0, np.zeros(3)), 1500, rng, "a"),
        dataset(*point_mass(5.0, np.array([1.0, 0, 0])), 1500, rng, "b"),
    ])
    # one component per 3 (d + 1)(d + 2)/2 samples, 1..20: 408 samples per component at d = 15
    assert gmm_components(816, 15) == 2 and gmm_components(3000, 15) == 7 and gmm_components(80_000, 71) == 10
    assert gmm_components(10**6, 15) == 20 and gmm_components(10, 15) == 1
    prior = GMMPrior.fit(data, seed=0)
    params = prior.evaluate(PriorContext(x=np.zeros(6), u=np.zeros(3), x_prev=np.zeros(6), u_prev=np.ones(3)))
    np.testing.assert_allclose(params.Phi, params.Phi.T)
    assert np.linalg.eigvalsh(params.Phi).min() > 0 and params.m == params.n0 == 1.0


def test_the_gmm_is_fitted_to_a_subset_of_large_data_and_its_moments_to_all():
    rng = np.random.default_rng(8)
    A, B, c = point_mass(1.0, np.zeros(3))
    data = dataset(A, B, c, 600, rng)
    prior = GMMPrior.fit(data, n_components=2, max_points=200)
    full = LinearPrior.fit(data)
    np.testing.assert_allclose(prior.moments()[0], full.moments()[0], atol=1e-12)
    assert prior.gmm.n_components == 2 and prior.gmm.means_.shape == (2, 15)
    with pytest.raises(ValueError, match="max_points must be an int >= 1"):
        GMMPrior.fit(data, max_points=0)

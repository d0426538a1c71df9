"""Dynamics priors: the protocol and NIW parameters (:mod:`.base`), the
Gaussian priors (:mod:`.gaussian`: linear, GMM), the GP prior (:mod:`.gp`)
and the network prior (:mod:`.network`), with the networks and their
training (:mod:`.dynamics_net`, needs torch) and their files
(:mod:`.serialization`, with the shipped priors in ``shipped/``). Importing
this package imports NumPy only."""

from __future__ import annotations

from adaptmpc.priors.base import (
    DEFAULT_NETWORK_ALPHA,
    DynamicsPrior,
    LinearisedPrior,
    NIWParams,
    PriorContext,
    niw_from_linearization,
    tuple_gaussian,
)
from adaptmpc.priors.gaussian import GMMPrior, LinearPrior, gmm_components
from adaptmpc.priors.gp import GPPrior
from adaptmpc.priors.network import NetworkPrior

__all__ = ["DEFAULT_NETWORK_ALPHA", "DynamicsPrior", "GMMPrior", "GPPrior", "LinearPrior", "LinearisedPrior",
           "NIWParams", "NetworkPrior", "PriorContext", "gmm_components", "niw_from_linearization", "tuple_gaussian"]

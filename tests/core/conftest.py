"""Fixtures of the core's tests."""

from __future__ import annotations

import pytest

from extras import requires


@pytest.fixture(scope="module")
def prior():
    """The shipped nn2 prior without insert-cylinder (alpha 0.5): realistic
    linearisations for the core's network and estimator. The tests that use
    it need the 'learn' extra: they are skipped without it."""
    requires("learn")
    from adaptmpc.priors import NetworkPrior
    from adaptmpc.priors.serialization import SHIPPED

    return NetworkPrior(SHIPPED / "nn2-without-insert-cylinder.pt", alpha=0.5)

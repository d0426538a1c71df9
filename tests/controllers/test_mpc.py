"""The receding-horizon planner's options (adaptmpc.controllers.mpc.MPCOptions)
and the forgetting options the controller is given, checked at construction:
bad values raise ValueError naming the field, counts that are not integers
TypeError."""

from __future__ import annotations

import numpy as np
import pytest


@pytest.mark.parametrize("make, message", [
    (lambda o, f: o(horizon=0), "horizon must be an integer >= 1"),
    (lambda o, f: o(max_iter=0), "max_iter must be an integer >= 1"),
    (lambda o, f: o(gamma=1.5), r"gamma must be in \(0, 1\]"),
    (lambda o, f: o(explore_scale=float("nan")), "explore_scale must be finite and >= 0"),
    (lambda o, f: f(eta0=-5.0), "eta0 must be finite and > 0"),
    (lambda o, f: f(beta_bounds=(0.9, 0.1)), "beta_bounds must be"),
    (lambda o, f: f(n_bounds=(-1.0, 10.0)), "n_bounds must be"),
    (lambda o, f: f(ridge=-1e-3), "ridge must be finite and >= 0"),
])
def test_bad_configuration_raises_at_construction(make, message):
    from adaptmpc import ForgettingOptions, MPCOptions

    with pytest.raises(ValueError, match=message):
        make(MPCOptions, ForgettingOptions)


def test_non_integer_counts_are_a_type_error():
    from adaptmpc import ForgettingOptions, MPCOptions

    with pytest.raises(TypeError, match="max_iter must be an integer >= 1, got float"):
        MPCOptions(max_iter=2.5)
    with pytest.raises(TypeError, match="horizon must be an integer >= 1, got bool"):
        MPCOptions(horizon=True)
    assert type(MPCOptions(horizon=np.int64(7)).horizon) is int
    assert type(ForgettingOptions(eta0=np.float32(2.0)).eta0) is float

"""The end-effector cost (adaptmpc.core.cost) on random states drawn by
Hypothesis against its NumPy twin: stage and terminal values, gradients and
Hessians, to forward error bounds from the cost's conditioning."""

from __future__ import annotations

from extras import requires

requires("test")

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from problems import COST_DU as DU
from problems import COST_DX as DX
from problems import random_cost as make
from tolerances import GAMMA, assert_twin, cost_bounds


@given(seed=st.integers(0, 2**32 - 1), spread=st.sampled_from([1e-3, 0.05, 0.5]), with_q=st.booleans())
def test_matches_reference(seed, spread, with_q):
    rng = np.random.default_rng(seed)
    cost, twin = make(rng, with_q)
    x = rng.normal(size=DX) * spread
    u = rng.normal(size=DU)
    value, grad, hess = cost_bounds(twin, x, u)  # forward error bounds from the cost's conditioning
    tw = twin.terminal_weight
    assert_twin(cost.stage(x, u), twin.stage(x, u), atol=value, err_msg="stage")
    assert_twin(cost.terminal(x), twin.terminal(x), atol=tw * value + GAMMA * abs(twin.terminal(x)), err_msg="terminal")
    g, H = cost.expand(x, u)
    g2, H2 = twin.expand(x, u)
    assert_twin(g, g2, atol=grad, err_msg="gradient")
    assert_twin(H, H2, atol=hess, err_msg="Hessian")
    gt, Ht = cost.terminal_expand(x)
    gt2, Ht2 = twin.terminal_expand(x)
    assert_twin(gt, gt2, atol=tw * grad[:DX] + GAMMA * np.abs(gt2), err_msg="terminal gradient")
    assert_twin(Ht, Ht2, atol=tw * hess[:DX, :DX] + GAMMA * np.abs(Ht2), err_msg="terminal Hessian")

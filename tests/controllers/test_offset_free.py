"""Offset-free MPC (adaptmpc.controllers.offset_free): the disturbance
estimate converges to a constant injected bias and the closed loop reaches
the target a plan without it misses; its gain is checked."""

from __future__ import annotations

import pytest


def test_the_offset_free_estimate_converges_to_a_constant_injected_bias():
    """A linear system x' = A x + B (u + d) with a constant d the model does
    not have: the estimate converges to d, and the closed loop reaches the
    target that a plan without the estimate misses."""
    import numpy as np

    from adaptmpc.controllers import AdaptiveMPC, AdaptiveOptions, MPCOptions
    from adaptmpc.core import EndEffectorCost
    from adaptmpc.priors.base import LinearisedPrior

    dt = 0.05
    A = np.eye(6)
    A[:3, 3:] = dt * np.eye(3)
    B = np.vstack([0.5 * dt * dt * np.eye(3), dt * np.eye(3)])
    d = np.array([0.8, -0.5, 1.2])

    class Exact(LinearisedPrior):  # the system's model without the bias
        dim = 15

        def __init__(self):
            self.dx, self.du, self.alpha, self.S_res, self.n0, self.m = 6, 3, 1.0, 1e-6 * np.eye(6), 1.0, 1.0
            self.mean, self.cov = np.zeros(15), np.eye(15)

        def moments(self):
            return self.mean, self.cov

        def linearize(self, context):
            return A @ context.x + B @ context.u, np.hstack([A, B])

    target = np.array([[0.3, -0.2, 0.1]])
    finals = {}
    for gain in (None, 0.3):
        cost = EndEffectorCost(6, 3, [0], target, 1e-3 * np.eye(3), Q=np.diag([0, 0, 0, 1e-2, 1e-2, 1e-2]))
        options = AdaptiveOptions(adapt=False, offset_free=gain, planner=MPCOptions(explore_scale=0.0))
        mpc = AdaptiveMPC(Exact(), cost, options, u_min=-5 * np.ones(3), u_max=5 * np.ones(3))
        x = np.zeros(6)
        mpc.reset(x)
        for _ in range(150):
            x = A @ x + B @ (mpc.act(x) + d)
        finals[gain] = np.linalg.norm(x[:3] - target[0])
        if gain is not None:
            np.testing.assert_allclose(mpc.disturbance.d, d, atol=1e-5)
    assert finals[0.3] < 1e-4 < finals[None]


def test_offset_free_options_are_checked():
    from adaptmpc.controllers import AdaptiveOptions

    for bad in (0.0, 1.5, float("nan")):
        with pytest.raises(ValueError, match="offset_free must be None or a gain in"):
            AdaptiveOptions(offset_free=bad)
    with pytest.raises(TypeError, match="offset_free must be a real number"):
        AdaptiveOptions(offset_free="0.2")

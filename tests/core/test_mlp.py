"""The core's network (the network prior's DynamicsMLP) against the torch
module: the shipped networks' linearisations along a plan, one context and
many; the network's plan models in one call against the generic path of
the AlongPlan stage; and a decoupled network (a robot of six servo-driven
joints) whose closed-form Jacobian equals autograd's and whose core
evaluator equals the module."""

from __future__ import annotations

from extras import requires

requires("learn")

import numpy as np
import pytest
import torch

from adaptmpc.controllers.stages import NO_FALLBACK, AlongPlan, Fallback, Plan, StepContext
from adaptmpc.core import LinearGaussianDynamics
from adaptmpc.priors import NetworkPrior, PriorContext
from adaptmpc.priors.dynamics_net import DynamicsNet, arm_layout
from adaptmpc.priors.serialization import SHIPPED

from problems import contexts
from tolerances import assert_twin, network_bound


@pytest.mark.parametrize("arch", ["nn1", "nn2", "nn2s"])
def test_the_cores_network_equals_the_torch_module(arch: str) -> None:
    prior = NetworkPrior(SHIPPED / f"{arch}-without-insert-cross.pt")
    rng = np.random.default_rng(1)
    args = contexts(prior, rng, 12)
    f, J = prior.linearize_along(*args)
    f_t, J_t = prior.torch_linearize_along(*args)
    # each context to its forward error bound through the network's layers (tests/tolerances.py)
    bounds = [network_bound(prior.module, np.concatenate([a[t] for a in (args if prior.module.context else args[2:])]))
              for t in range(12)]
    df, dJ = np.stack([b[0] for b in bounds]), np.stack([b[1] for b in bounds])
    assert_twin(f, f_t, atol=df, err_msg="f")
    assert_twin(J, J_t, atol=dJ, err_msg="J")
    # each row is the single context's linearisation
    f1, J1 = prior.linearize(PriorContext(x=args[2][4], u=args[3][4], x_prev=args[0][4], u_prev=args[1][4]))
    assert_twin(f1, f[4], atol=df[4], err_msg="f of one context")
    assert_twin(J1, J[4], atol=dJ[4], err_msg="J of one context")


class Generic:
    """The network prior without its one-call path: AlongPlan's generic path."""

    def __init__(self, prior: NetworkPrior) -> None:
        self.linearize_along = prior.linearize_along


def step_context(prior: object, x: np.ndarray, U: np.ndarray, x_prev: np.ndarray, u_prev: np.ndarray,
                 linearization: tuple[np.ndarray, np.ndarray]) -> StepContext:
    return StepContext(x=x, U=U, x_prev=x_prev, u_prev=u_prev, err_prior=float("nan"), previous_model=None,
                       prior=prior, prior_model=lambda fb: (None, fb), linearization=linearization)


def test_the_networks_plan_models_in_one_call_equal_the_generic_path(prior: NetworkPrior) -> None:
    rng = np.random.default_rng(2)
    Xp, Up, X, U = contexts(prior, rng, 15)
    x, x_prev, u_prev = X[0], Xp[0], Up[0]
    # a local model near the network's own, so the nominal stays in range
    f0, J0 = prior.linearize(PriorContext(x=x, u=U[0], x_prev=x_prev, u_prev=u_prev))
    Fxu = J0 + 1e-3 * rng.normal(size=J0.shape)
    model = LinearGaussianDynamics(Fxu, f0 - Fxu @ np.r_[x, U[0]], np.eye(32))
    plan = Plan(model, None, None, NO_FALLBACK)
    fast = AlongPlan()(step_context(prior, x, U, x_prev, u_prev, (f0, J0)), plan)
    slow = AlongPlan()(step_context(Generic(prior), x, U, x_prev, u_prev, (f0, J0)), plan)
    assert fast.fallback == slow.fallback == NO_FALLBACK
    assert fast.F is not None and slow.F is not None and fast.f is not None and slow.f is not None
    assert fast.F.shape == (15, 32, 39)
    np.testing.assert_allclose(fast.F, slow.F, rtol=1e-10, atol=1e-11)
    np.testing.assert_allclose(fast.f, slow.f, rtol=1e-10, atol=1e-10)
    # the first step's model is the local model itself
    np.testing.assert_allclose(fast.F[0], Fxu, atol=1e-14)
    # a local model that blows the nominal up: one model for the horizon
    wild = LinearGaussianDynamics(1e200 * np.ones_like(Fxu), model.fc, model.cov)
    out = AlongPlan()(step_context(prior, x, U, x_prev, u_prev, (f0, J0)), Plan(wild, None, None, NO_FALLBACK))
    assert out.fallback == Fallback.SINGLE_MODEL and out.F is wild.Fxu
    # a first linearisation whose shift overflows: None, not inf; arguments checked
    assert prior.models_along(x, U, Fxu, model.fc, (f0, np.full_like(J0, 1e308))) is None
    with pytest.raises(TypeError, match="U must be a real"):
        prior.models_along(x, U + 0j, Fxu, model.fc, (f0, J0))
    with pytest.raises(TypeError, match="first must be the pair"):
        prior.models_along(x, U, Fxu, model.fc, None)  # type: ignore[arg-type]


def test_a_decoupled_network_gives_each_row_its_acceleration_and_the_core_agrees():
    """A robot of six joints driven by servos (dX = 30): positions and
    velocities each take their own output; the closed-form Jacobian equals
    autograd's, and the core's evaluator equals the module."""
    from adaptmpc.priors.network import _core_network

    torch.manual_seed(0)
    pos, vel = arm_layout(30)
    assert pos == [0, 1, 2, 3, 4, 5, *range(12, 21)] and vel == [6, 7, 8, 9, 10, 11, *range(21, 30)]
    net = DynamicsNet(30, 6, True, pos, vel, substeps=25, decoupled=True).double()
    net.rebuild_integration()
    assert net.n_acc == 30
    g = torch.Generator().manual_seed(1)
    net.set_normalisation(torch.randn(72, generator=g, dtype=torch.float64),
                          0.5 + torch.rand(72, generator=g, dtype=torch.float64),
                          torch.randn(30, generator=g, dtype=torch.float64),
                          0.5 + torch.rand(30, generator=g, dtype=torch.float64))
    net.eval()
    x = torch.randn(30, dtype=torch.float64)
    a = torch.randn(30, dtype=torch.float64)
    out = net.integrate(x, a)
    p, v = torch.tensor(pos), torch.tensor(vel)
    torch.testing.assert_close(out[v], x[v] + a[:15] * net.dt)
    torch.testing.assert_close(out[p], x[p] + x[v] * net.dt + a[15:] * net.c * net.dt ** 2)
    xp, up, x, u = (torch.randn(n, dtype=torch.float64) for n in (30, 6, 30, 6))
    f, J = net.linearize(xp, up, x, u)
    J_auto = torch.autograd.functional.jacobian(lambda xu: net.linearize(xp, up, xu[:30], xu[30:])[0],
                                                torch.cat([x, u]))
    torch.testing.assert_close(J, J_auto, rtol=1e-10, atol=1e-12)
    core = _core_network(net, 30, 6, "relu")
    fc, Jc = core.linearize(xp.numpy()[None], up.numpy()[None], x.numpy()[None], u.numpy()[None])
    np.testing.assert_allclose(fc[0], f.detach().numpy(), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(Jc[0], J.detach().numpy(), rtol=1e-12, atol=1e-12)

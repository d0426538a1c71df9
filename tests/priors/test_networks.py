"""The dynamics networks (adaptmpc.priors.dynamics_net): the closed-form
Jacobian against autograd and finite differences, unknown activations and
schedules refused, the integration, training on a synthetic system, and the
previous step's context along episodes."""

from __future__ import annotations

from extras import requires

requires("learn")

import numpy as np
import pytest
import torch

from adaptmpc.priors.dynamics_net import DynamicsNet, arm_layout, network_inputs, train_network

from networks import random_inputs, random_net, synthetic_dataset


@pytest.mark.parametrize("context", [False, True])
@pytest.mark.parametrize("seed, activation, hidden", [(0, "relu", (60, 40)), (1, "relu", (60, 40)),
                                                      (2, "relu", (60, 40)), (3, "silu", (128, 128)),
                                                      (4, "tanh", (20, 30))])
def test_closed_form_jacobian_equals_autograd_and_finite_differences(context, seed, activation, hidden):
    net = random_net(context, seed, activation=activation, hidden=hidden)
    xp, up, x, u = random_inputs(seed)
    f, J = net.linearize(xp, up, x, u)

    def next_state(xu):
        return net.linearize(xp, up, xu[:32], xu[32:])[0]

    xu = torch.cat([x, u])
    J_auto = torch.autograd.functional.jacobian(next_state, xu)
    torch.testing.assert_close(J, J_auto, rtol=1e-10, atol=1e-12)
    eps = 1e-6
    J_fd = torch.stack([(next_state(xu + eps * e) - next_state(xu - eps * e)) / (2 * eps)
                        for e in torch.eye(39, dtype=torch.float64)], dim=1)
    torch.testing.assert_close(J, J_fd, rtol=1e-5, atol=1e-7)  # ReLU kinks are measure-zero
    # the prediction is the module's forward on the same inputs
    inputs = torch.cat([xp, up, x, u]) if context else torch.cat([x, u])
    torch.testing.assert_close(f, net(inputs[None])[0])
    if not context:  # network #1 does not read the previous step
        torch.testing.assert_close(net.linearize(xp * 3, up - 1, x, u)[0], f)


def test_a_network_refuses_an_unknown_activation_and_training_an_unknown_schedule():
    pos, vel = arm_layout()
    with pytest.raises(ValueError, match="activation must be one of"):
        DynamicsNet(32, 7, False, pos, vel, activation="gelu")
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="schedule must be"):
        train_network(synthetic_dataset(4, 10, rng), "nn1", pos_index=[0, 1], vel_index=[2, 3], schedule="step",
                      progress=False)


@pytest.mark.parametrize("substeps", [1, 5])
def test_integration_is_exact_for_constant_acceleration(substeps):
    net = random_net(False, substeps=substeps)
    x = torch.randn(32, dtype=torch.float64)
    a = torch.randn(16, dtype=torch.float64)
    pos, vel = torch.tensor(arm_layout()[0]), torch.tensor(arm_layout()[1])
    p, v = x[pos].clone(), x[vel].clone()
    h = net.dt / substeps
    for _ in range(substeps):  # the simulator's semi-implicit Euler substeps
        v = v + a * h
        p = p + v * h
    out = net.integrate(x, a)
    torch.testing.assert_close(out[vel], v)
    torch.testing.assert_close(out[pos], p)
    if substeps == 1:  # the plain semi-implicit step: v' = v + a dt, p' = p + v' dt
        torch.testing.assert_close(out[pos], x[pos] + out[vel] * net.dt)


def test_training_loss_falls_on_a_synthetic_system():
    data = synthetic_dataset(40, 50, np.random.default_rng(0))
    res = train_network(data, "nn2", pos_index=[0, 1], vel_index=[2, 3], seed=0, max_epochs=60, patience=60,
                        batch_size=128, progress=False)
    assert res.val_loss[-1] < 0.1 * res.val_loss[0]
    assert res.val_rmse < 0.15 and res.residual_cov.shape == (4, 4)
    assert np.all(np.linalg.eigvalsh(res.residual_cov) >= -1e-12)
    # the same seed gives the same network
    again = train_network(data, "nn2", pos_index=[0, 1], vel_index=[2, 3], seed=0, max_epochs=3, patience=60,
                          batch_size=128, progress=False)
    first = train_network(data, "nn2", pos_index=[0, 1], vel_index=[2, 3], seed=0, max_epochs=3, patience=60,
                          batch_size=128, progress=False)
    assert again.val_loss == first.val_loss


def test_previous_step_context_follows_episodes():
    data = synthetic_dataset(3, 4, np.random.default_rng(1))
    x_prev, u_prev = data.previous()
    for i in range(len(data)):
        if i % 4 == 0:  # an episode's first step: at rest before it
            assert np.array_equal(x_prev[i], data.x[i]) and not u_prev[i].any()
        else:
            assert np.array_equal(x_prev[i], data.x[i - 1]) and np.array_equal(u_prev[i], data.u[i - 1])
    assert network_inputs(data, True).shape == (12, 12) and network_inputs(data, False).shape == (12, 6)

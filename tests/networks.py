"""Random networks, their inputs and synthetic data, shared by the tests of
the networks, their files and their training. Imports torch: a module that
uses it calls requires("learn") first."""

from __future__ import annotations

import numpy as np
import torch

from adaptmpc.data import TransitionDataset
from adaptmpc.priors.dynamics_net import DynamicsNet, arm_layout


def random_net(context: bool, seed: int = 0, substeps: int = 5, activation: str = "relu",
               hidden: tuple[int, int] = (60, 40)) -> DynamicsNet:
    torch.manual_seed(seed)
    pos, vel = arm_layout()
    net = DynamicsNet(32, 7, context, pos, vel, substeps=substeps, activation=activation, hidden=hidden).double()
    net.rebuild_integration()
    n_in = net.n_in
    g = torch.Generator().manual_seed(seed)
    net.set_normalisation(torch.randn(n_in, generator=g, dtype=torch.float64),
                          0.5 + torch.rand(n_in, generator=g, dtype=torch.float64),
                          torch.randn(16, generator=g, dtype=torch.float64),
                          0.5 + torch.rand(16, generator=g, dtype=torch.float64))
    return net.eval()


def random_inputs(seed: int):
    g = torch.Generator().manual_seed(100 + seed)
    return [torch.randn(n, generator=g, dtype=torch.float64) for n in (32, 7, 32, 7)]


def synthetic_dataset(n_episodes: int, steps: int, rng: np.random.Generator, task: str = "toy") -> TransitionDataset:
    """A damped double integrator in two dimensions (pos 0, 1; vel 2, 3),
    simulated with 5 semi-implicit substeps, torque-driven."""
    xs, us, xn, ep = [], [], [], []
    h = 0.01
    for e in range(n_episodes):
        x = rng.normal(size=4)
        for _ in range(steps):
            u = rng.uniform(-1, 1, size=2)
            y = x.copy()
            for _ in range(5):
                a = 2.0 * u - 0.5 * y[2:] - np.sin(y[:2])
                y[2:] += h * a
                y[:2] += h * y[2:]
            xs.append(x)
            us.append(u)
            xn.append(y)
            ep.append(e)
            x = y
    return TransitionDataset(np.array(xs), np.array(us), np.array(xn), np.full(len(xs), task), np.array(ep))

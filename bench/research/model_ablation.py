"""Which part of the learned model stops the learned methods? The twin's own
pipeline (``ours-nn2-only``: its options, stages, cost and bounds) with the
plan's models taken, in part or whole, from the simulator instead of the
network prior:

* ``network``: the twin as shipped (the network prior; ``--method`` names
  another method of the nn2 prior whose pipeline to use);
* ``sim-local-nominal``: the simulator's finite-difference linearisation,
  along the nominal the plan stage rolls out under the one local model;
* ``sim``: the simulator's linearisation along its own rollout of the warm
  start (the oracle's models, through the twin's pipeline);
* ``sim-drift``: the simulator's next states along its rollout, the
  network's Jacobians there;
* ``sim-drift-no-contact``: the same with contacts off in the simulator's
  rollout (a perfect free-space model that does not see the fixture);
* ``net-drift``: the network's next states along its own rollout, the
  simulator's Jacobians there.

Each variant's linearisation (f_k, J_k) at its own rollout's state z~_k is
handed to the stage as f_k + J_k (z_k - z~_k), so that the affine model the
plan uses is that linearisation whatever nominal z_k the stage passes.
Exploration is off (the deterministic controller), so the variants differ
only in their models. The simulator's variants run MuJoCo at every plan step
(seconds per control step): use a few development seeds.

    python bench/research/model_ablation.py --robot examples/robots/ur5e.toml --priors priors-ur5e \\
        --tasks insert-cylinder,stack-square --seeds 100-103 --variants network,sim,sim-drift

(docs/notebook.md, 2026-12-17, third session, for the figures.)
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from _common import dev_args, dev_parser

from adaptmpc.envs import make
from adaptmpc.envs.robot import inspect_robot, load_robot
from adaptmpc.experiments.episodes import run_episode
from adaptmpc.experiments.methods import TaskAdaptiveMPC, method
from adaptmpc.experiments.prior_cache import load_prior, prior_task
from adaptmpc.priors.base import LinearisedPrior, PriorContext

VARIANTS = ("network", "sim-local-nominal", "sim", "sim-drift", "sim-drift-no-contact", "net-drift")


class SimulatorPrior(LinearisedPrior):
    """The simulator's one-step model of ``env``'s scene (a second MuJoCo
    model of it, the fixture moved where the episode put it), with the
    network prior's NIW parameters, so that the controller reads it as it
    reads the network."""

    def __init__(self, env: Any, net: Any, variant: str, eps: float = 1e-5) -> None:
        self.env, self.net, self.variant, self.eps = env, net, variant, eps
        self.shadow = make(env.task, robot=env.robot)
        if variant == "sim-drift-no-contact":
            self.shadow.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
        for name in ("dim", "dx", "du", "alpha", "S_res", "n0", "m", "mean", "cov"):
            setattr(self, name, getattr(net, name))

    def step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The observation one control step after x under u."""
        e, n = self.shadow, self.env.n_joints
        e.model.body_pos[:] = self.env.model.body_pos
        d = e.data
        d.qpos[e.built.joint_qpos], d.qvel[e.built.joint_dof] = x[:n], x[n:2 * n]
        d.qacc_warmstart[:] = 0.0
        d.ctrl[:] = e.ctrl_of(x[:n], u)
        mujoco.mj_step(e.model, d, nstep=e.substeps)
        mujoco.mj_forward(e.model, d)
        return e.state()

    def simulator(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(f, J) by forward differences in the joint state and u (the
        points' columns are zero: they are functions of the joint state)."""
        n = self.env.n_joints
        f0 = self.step(x, u)
        J = np.zeros((self.dx, self.dx + self.du))
        for i in [*range(2 * n), *range(self.dx, self.dx + self.du)]:
            z = np.concatenate([x, u])
            z[i] += self.eps
            J[:, i] = (self.step(z[:self.dx], z[self.dx:]) - f0) / self.eps
        return f0, J

    def linearize(self, context: PriorContext) -> tuple[np.ndarray, np.ndarray]:
        x, u = self._current(context)
        if self.variant in ("sim-local-nominal", "sim"):
            return self.simulator(x, u)
        f, J = self.net.linearize(context)
        if self.variant.startswith("sim-drift"):
            return self.step(x, u), J
        return f, self.simulator(x, u)[1]  # net-drift

    def linearize_along(self, X_prev: np.ndarray, U_prev: np.ndarray, X: np.ndarray,
                        U: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        X_prev, U_prev, X, U = self._trajectory(X_prev, U_prev, X, U)
        if self.variant == "sim-local-nominal":
            out = [self.simulator(X[k], U[k]) for k in range(X.shape[0])]
            return np.stack([f for f, _ in out]), np.stack([J for _, J in out])
        x, xp, up = X[0].copy(), X_prev[0], U_prev[0]
        fs, Js = [], []
        for k in range(X.shape[0]):
            f, J = self.linearize(PriorContext(x=x, u=U[k], x_prev=xp, u_prev=up))
            fs.append(f + J @ (np.concatenate([X[k], U[k]]) - np.concatenate([x, U[k]])))
            Js.append(J)
            xp, up, x = x, U[k], f
        return np.stack(fs), np.stack(Js)


def main() -> None:
    ap = dev_parser(__doc__, method="ours-nn2-only", tasks="insert-cylinder,stack-square", seeds="100-103")
    ap.add_argument("--robot", default=None, help="a robot file (default: the package's arm)")
    ap.add_argument("--priors", default=None, help="network priors (default: the shipped ones)")
    ap.add_argument("--variants", default=",".join(VARIANTS))
    args, seeds = dev_args(ap)
    variants = args.variants.split(",")
    if unknown := [v for v in variants if v not in VARIANTS]:
        ap.error(f"unknown variants {unknown}; known: {', '.join(VARIANTS)}")
    robot = None if args.robot is None else inspect_robot(load_robot(args.robot))
    base = method(args.method)
    if base.options is None or base.prior != "nn2":
        ap.error(f"--method must be a method with the nn2 prior (its pipeline is what is ablated), got {args.method}")
    options = dataclasses.replace(base.options, planner=dataclasses.replace(base.options.planner, explore_scale=0.0))
    for variant in variants:
        row = []
        for task in args.tasks.split(","):
            env = make(task, robot=robot)
            net = load_prior("nn2", prior_task(env.task), None, None if args.priors is None else Path(args.priors))
            wins = 0
            for seed in seeds:
                prior = net if variant == "network" else SimulatorPrior(env, net, variant)
                wins += run_episode(env, TaskAdaptiveMPC(env, prior, options), seed, method=variant).success
            row.append(f"{task} {wins}/{len(seeds)}")
        print(f"{variant}: " + ", ".join(row), flush=True)


if __name__ == "__main__":
    main()

"""The oracle controller: the same iLQR MPC (cost, horizon, discount) as the
adaptive method, but under the simulator's own linearisation of the 20 Hz
transition, by finite differences through MuJoCo along the nominal plan. It
shows that the tasks are solvable and is the upper bound in every table.

All simulations of one control step (the nominal rollout and the 22
perturbed transitions at each of the 15 steps of the horizon) run as two
batched calls of ``mujoco.rollout``; the points' positions and velocities
come from the model's frame sensors.
"""

from __future__ import annotations

import mujoco
import numpy as np
from mujoco import rollout

from adaptmpc.core import ILQR
from adaptmpc.envs import arm
from adaptmpc.envs.env import ACT_DIM, OBS_DIM, ArmTaskEnv, task_cost
from adaptmpc.exploration import exploration_noise

_NS = 14  # the joint state [q; dq]; the point coordinates are functions of it


class OracleMPC:
    """iLQR MPC under finite-difference linearisations of the simulator.

    Args:
        env: the environment whose model (including the fixture's position) is used.
        horizon, gamma: as for the adaptive controller (15, 0.95).
        max_iter: iLQR iterations per control step (warm-started).
        eps: forward-difference step for joint angles, velocities and torques.
        explore_scale: s in u ~ N(u_plan, s Quu^{-1}), the paper's exploration
            noise (SPEC section 1 step 8); 0 gives the deterministic controller.
        seed: seed of the exploration noise (re-seeded by ``reset``).
        linearize: "along" the nominal plan (the oracle proper) or at the
            "current" state only, reused over the horizon (15 times cheaper;
            used to collect prior data).
    """

    def __init__(self, env: ArmTaskEnv, horizon: int = 15, gamma: float = 0.95, max_iter: int = 3,
                 eps: float = 1e-5, explore_scale: float = 0.0, seed: int | None = None,
                 linearize: str = "along") -> None:
        if linearize not in ("along", "current"):
            raise ValueError(f"linearize must be 'along' or 'current', got {linearize!r}")
        self.linearize_mode = linearize
        if not (np.isfinite(explore_scale) and explore_scale >= 0):
            raise ValueError(f"explore_scale must be finite and >= 0, got {explore_scale}")
        self.explore_scale = float(explore_scale)
        self.seed = seed
        self.rng = np.random.default_rng(seed)
        self.env = env
        self.model = env.model
        self.sim = mujoco.MjData(self.model)
        self.horizon = horizon
        self.eps = eps
        self.solver = ILQR(horizon, OBS_DIM, ACT_DIM, u_min=-env.torque_limits, u_max=env.torque_limits,
                           gamma=gamma, max_iter=max_iter)
        self.cost = task_cost(env)
        self.U = np.zeros((horizon, ACT_DIM))
        m = self.model
        if m.nq != 7 or m.nv != 7 or m.na != 0:
            raise ValueError("OracleMPC expects a model whose only degrees of freedom are the 7 arm joints")
        self._spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        mujoco.mj_resetData(m, self.sim)
        template = np.empty(mujoco.mj_stateSize(m, self._spec))
        mujoco.mj_getState(m, self.sim, template, self._spec)
        self._template = template  # [time, qpos (7), qvel (7), ...]

    def reset(self, x0: np.ndarray) -> None:
        self.cost = task_cost(self.env)  # the targets given for this episode
        self.U = np.zeros((self.horizon, ACT_DIM))
        self.rng = np.random.default_rng(self.seed)

    def _initial_states(self, S: np.ndarray) -> np.ndarray:
        init = np.repeat(self._template[None], S.shape[0], axis=0)
        init[:, 1:8] = S[:, :7]
        init[:, 8:15] = S[:, 7:14]
        return init

    def _observations(self, state: np.ndarray, sensordata: np.ndarray) -> np.ndarray:
        """Observations from rollout outputs taken at the same instant."""
        return np.concatenate([state[..., 1:8], state[..., 8:15], sensordata[..., :18]], axis=-1)

    def transitions(self, S: np.ndarray, U: np.ndarray) -> np.ndarray:
        """Observations one control step (5 physics steps) after joint states
        S (N, 14) under torques U (N, 7)."""
        control = np.repeat(np.clip(U, -self.env.torque_limits, self.env.torque_limits)[:, None], arm.SUBSTEPS + 1, axis=1)
        state, sensordata = rollout.rollout(self.model, self.sim, self._initial_states(S), control)
        # Sensors are evaluated before each step's integration: those of the
        # extra sixth step describe the state after five.
        return self._observations(state[:, arm.SUBSTEPS - 1], sensordata[:, arm.SUBSTEPS])

    def nominal(self, x: np.ndarray, U: np.ndarray) -> np.ndarray:
        """The observations along the rollout of the plan U from x, (T+1, 32)."""
        T = U.shape[0]
        control = np.repeat(np.clip(U, -self.env.torque_limits, self.env.torque_limits), arm.SUBSTEPS, axis=0)
        control = np.vstack([control, control[-1:]])[None]
        state, sensordata = rollout.rollout(self.model, self.sim, self._initial_states(x[None, :_NS]), control)
        idx = np.arange(1, T + 1) * arm.SUBSTEPS
        X = np.empty((T + 1, OBS_DIM))
        X[0] = x
        X[1:] = self._observations(state[0, idx - 1], sensordata[0, idx])
        return X

    def linearize_along(self, X: np.ndarray, U: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(F, f) stacks of x' ~ F_t [x; u] + f_t at every (X[t], U[t]); the
        point coordinates of x are functions of the joint state, so their
        columns of F are zero."""
        T = U.shape[0]
        n = 1 + _NS + ACT_DIM
        S = np.repeat(X[:T, None, :_NS], n, axis=1)
        A = np.repeat(U[:, None], n, axis=1)
        for i in range(_NS):
            S[:, 1 + i, i] += self.eps
        for j in range(ACT_DIM):
            A[:, 1 + _NS + j, j] += self.eps
        Y = self.transitions(S.reshape(-1, _NS), A.reshape(-1, ACT_DIM)).reshape(T, n, OBS_DIM)
        F = np.zeros((T, OBS_DIM, OBS_DIM + ACT_DIM))
        D = (Y[:, 1:] - Y[:, :1]) / self.eps  # (T, 21, 32)
        F[:, :, :_NS] = np.swapaxes(D[:, :_NS], 1, 2)
        F[:, :, OBS_DIM:] = np.swapaxes(D[:, _NS:], 1, 2)
        z = np.concatenate([X[:T], U], axis=1)
        f = Y[:, 0] - np.einsum("tij,tj->ti", F, z)
        return F, f

    def linearize(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(F, f) of one transition at (x, u)."""
        F, f = self.linearize_along(np.vstack([x, x]), u[None])
        return F[0], f[0]

    def act(self, x: np.ndarray) -> np.ndarray:
        if self.linearize_mode == "along":
            X = self.nominal(x, self.U)
            F, f = self.linearize_along(X, self.U)
        else:
            F1, f1 = self.linearize(x, self.U[0])
            F = np.repeat(F1[None], self.horizon, axis=0)
            f = np.repeat(f1[None], self.horizon, axis=0)
        plan = self.solver.solve(x, F, f, self.cost, self.U)
        u = plan.u[0].copy()
        self.U = np.vstack([plan.u[1:], plan.u[-1:]])
        if self.explore_scale > 0:
            u = u + exploration_noise(plan.Quu[0], self.explore_scale, self.rng)
            u = np.clip(u, -self.env.torque_limits, self.env.torque_limits)
        return u

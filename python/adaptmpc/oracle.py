"""The oracle controller: the same iLQR MPC (cost, horizon, discount) as the
adaptive method, but under the simulator's own linearisation of the 20 Hz
transition, by finite differences through MuJoCo along the nominal plan. It
shows that the tasks are solvable and is the upper bound in every table.
"""

from __future__ import annotations

import mujoco
import numpy as np

from adaptmpc.core import ILQR
from adaptmpc.envs import arm
from adaptmpc.envs.env import ACT_DIM, OBS_DIM, ArmTaskEnv, task_cost


class OracleMPC:
    """iLQR MPC under finite-difference linearisations of the simulator.

    Args:
        env: the environment whose model (including the fixture's position) is used.
        horizon, gamma: as for the adaptive controller (15, 0.95).
        max_iter: iLQR iterations per control step (warm-started).
        eps: finite-difference step for joint angles, velocities and torques.
    """

    def __init__(self, env: ArmTaskEnv, horizon: int = 15, gamma: float = 0.95, max_iter: int = 3,
                 eps: float = 1e-5) -> None:
        self.env = env
        self.model = env.model
        self.sim = mujoco.MjData(self.model)
        self.horizon = horizon
        self.eps = eps
        self.solver = ILQR(horizon, OBS_DIM, ACT_DIM, u_min=-env.torque_limits, u_max=env.torque_limits,
                           gamma=gamma, max_iter=max_iter)
        self.cost = task_cost(env)
        self.U = np.zeros((horizon, ACT_DIM))
        self._jac = np.zeros((3, self.model.nv))

    def reset(self, x0: np.ndarray) -> None:
        self.cost = task_cost(self.env)  # the targets given for this episode
        self.U = np.zeros((self.horizon, ACT_DIM))

    def _observe(self) -> np.ndarray:
        d, b = self.sim, self.env.built
        x = np.empty(OBS_DIM)
        x[:7] = d.qpos[b.joint_qpos]
        x[7:14] = d.qvel[b.joint_dof]
        x[14:23] = d.site_xpos[b.point_sites].ravel()
        for k, site in enumerate(b.point_sites):
            mujoco.mj_jacSite(self.model, d, self._jac, None, site)
            x[23 + 3 * k : 26 + 3 * k] = self._jac @ d.qvel
        return x

    def _transition(self, s: np.ndarray, u: np.ndarray) -> np.ndarray:
        b = self.env.built
        mujoco.mj_resetData(self.model, self.sim)
        self.sim.qpos[b.joint_qpos] = s[:7]
        self.sim.qvel[b.joint_dof] = s[7:14]
        self.sim.ctrl[:] = np.clip(u, -self.env.torque_limits, self.env.torque_limits)
        mujoco.mj_step(self.model, self.sim, nstep=arm.SUBSTEPS)
        mujoco.mj_forward(self.model, self.sim)
        return self._observe()

    def linearize(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(F, f) of x' ~ F [x; u] + f at (x, u); the point coordinates of x
        are functions of the joint state, so their columns are zero."""
        s = x[:14].copy()
        x1 = self._transition(s, u)
        F = np.zeros((OBS_DIM, OBS_DIM + ACT_DIM))
        for i in range(14):
            sp = s.copy()
            sp[i] += self.eps
            F[:, i] = (self._transition(sp, u) - x1) / self.eps
        for j in range(ACT_DIM):
            up = u.copy()
            up[j] += self.eps
            F[:, OBS_DIM + j] = (self._transition(s, up) - x1) / self.eps
        f = x1 - F @ np.concatenate([x, u])
        return F, f

    def act(self, x: np.ndarray) -> np.ndarray:
        T = self.horizon
        F = np.zeros((T, OBS_DIM, OBS_DIM + ACT_DIM))
        f = np.zeros((T, OBS_DIM))
        xt = x.copy()
        for t in range(T):
            F[t], f[t] = self.linearize(xt, self.U[t])
            xt = F[t] @ np.concatenate([xt, self.U[t]]) + f[t]
        plan = self.solver.solve(x, F, f, self.cost, self.U)
        u = plan.u[0].copy()
        self.U = np.vstack([plan.u[1:], plan.u[-1:]])
        return u

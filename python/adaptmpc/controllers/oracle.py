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

from adaptmpc._checks import seed as checked_seed
from adaptmpc.controllers.mpc import MPCOptions, RecedingHorizon
from adaptmpc.core import FloatArray
from adaptmpc.envs import arm
from adaptmpc.envs.env import ACT_DIM, OBS_DIM, ArmTaskEnv, task_cost, unstable_warnings

_NS = 14  # the joint state [q; dq]; the point coordinates are functions of it


# The oracle is deterministic by default: it is the upper bound of every
# table, not a method that needs to explore.
ORACLE_OPTIONS = MPCOptions(explore_scale=0.0)


class OracleMPC:
    """iLQR MPC under finite-difference linearisations of the simulator.

    Args:
        env: the environment whose model (including the fixture's position)
            is used; every ``reset`` reads the targets it gives for the episode.
        options: as for the adaptive controller (horizon 15, discount 0.95,
            3 iterations), without exploration by default.
        eps: forward-difference step for joint angles, velocities and torques.
        seed: seed of the exploration noise for every ``reset`` that gives none.
        linearize: "along" the nominal plan (the oracle proper) or at the
            "current" state only, reused over the horizon (15 times cheaper;
            used to collect prior data).
    """

    def __init__(self, env: ArmTaskEnv, *, options: MPCOptions = ORACLE_OPTIONS, eps: float = 1e-5,
                 seed: int | None = None, linearize: str = "along") -> None:
        if linearize not in ("along", "current"):
            raise ValueError(f"linearize must be 'along' or 'current', got {linearize!r}")
        if not (np.isfinite(eps) and eps > 0):
            raise ValueError(f"eps must be finite and > 0, got {eps!r}")
        m = env.model
        if m.nq != 7 or m.nv != 7 or m.na != 0:
            raise ValueError("OracleMPC expects a model whose only degrees of freedom are the 7 arm joints")
        self.linearize_mode = linearize
        self.seed = checked_seed("seed", seed)
        self.env = env
        self.model = m
        self.sim = mujoco.MjData(m)
        self.eps = eps
        self.planner = RecedingHorizon(task_cost(env), options, -env.torque_limits, env.torque_limits)
        self.horizon = options.horizon
        self._spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self._probe = mujoco.MjData(m)  # for checking states: the rollouts' scratch data stays untouched
        mujoco.mj_resetData(m, self.sim)
        template = np.empty(mujoco.mj_stateSize(m, self._spec))
        mujoco.mj_getState(m, self.sim, template, self._spec)
        self._template = template  # [time, qpos (7), qvel (7), ...]

    def reset(self, x0: FloatArray, *, seed: int | None = None) -> None:
        """A new episode: the targets the environment gives for it, a zero
        warm start, exploration noise from ``seed`` (default: the constructor's)."""
        self.planner.cost.set_targets(self.env.targets_given)
        self.planner.restart(self.seed if seed is None else checked_seed("seed", seed))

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

    def _checked_state(self, x: FloatArray) -> FloatArray:
        """x as a float array of the observation's shape, finite, and a state
        the simulator can integrate a control step from (tried at zero
        torque on a scratch copy); else a TypeError or ValueError naming x."""
        arr = np.asarray(x)
        if arr.dtype.kind not in "fiu":
            raise TypeError(f"x must be a real array, got dtype {arr.dtype}")
        if arr.shape != (OBS_DIM,):
            raise ValueError(f"x must have shape ({OBS_DIM},), got {arr.shape}")
        state = np.array(arr, dtype=float)
        if not np.all(np.isfinite(state)):
            raise ValueError("x contains NaN or inf")
        probe = self._probe
        probe.qpos[:] = state[:7]
        probe.qvel[:] = state[7:_NS]
        mujoco.mj_forward(self.model, probe)
        warnings = unstable_warnings(self.model, probe)
        if warnings:
            raise ValueError(f"x: the simulator cannot integrate a step from this joint state ({', '.join(warnings)}; "
                             f"largest |q| {np.abs(state[:7]).max():.3g}, |dq| {np.abs(state[7:_NS]).max():.3g})")
        return state

    def act(self, x: FloatArray) -> FloatArray:
        """The action for state x: iLQR under the simulator's linearisation.
        A state that is not the observation's shape, not finite, or one the
        simulator cannot integrate from is refused (see :meth:`_checked_state`)."""
        x = self._checked_state(x)
        U = self.planner.U
        if self.linearize_mode == "along":
            X = self.nominal(x, U)
            F, f = self.linearize_along(X, U)
        else:
            F, f = self.linearize(x, U[0])  # one model for the whole horizon
        return self.planner.plan(x, F, f)[1]

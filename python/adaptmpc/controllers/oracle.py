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
from adaptmpc.envs.env import ArmTaskEnv, task_cost, unstable_warnings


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
        n = env.n_joints
        if m.nq != n or m.nv != n or m.na != 0:
            raise ValueError(f"OracleMPC expects a model whose only degrees of freedom are the {n} joints")
        self.n = n
        self.ns = 2 * n  # the joint state [q; dq]; the point coordinates are functions of it
        self.obs_dim = env.obs_dim
        self.substeps = env.substeps
        # Position servos are sent q + u: the controls of a plan depend on
        # the states it passes, so its rollout goes one control step at a time.
        self._ctrl_depends_on_q = env.robot is not None and env.robot.actuation == "position"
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
        n = self.n
        init = np.repeat(self._template[None], S.shape[0], axis=0)
        init[:, 1:1 + n] = S[:, :n]
        init[:, 1 + n:1 + 2 * n] = S[:, n:2 * n]
        return init

    def _observations(self, state: np.ndarray, sensordata: np.ndarray) -> np.ndarray:
        """Observations from rollout outputs taken at the same instant."""
        n = self.n
        return np.concatenate([state[..., 1:1 + n], state[..., 1 + n:1 + 2 * n], sensordata[..., :18]], axis=-1)

    def transitions(self, S: np.ndarray, U: np.ndarray) -> np.ndarray:
        """Observations one control step (the environment's physics steps)
        after joint states S (N, 2n) under actions U (N, n)."""
        k = self.substeps
        ctrl = self.env.ctrl_of(S[:, :self.n], U)
        control = np.repeat(ctrl[:, None], k + 1, axis=1)
        state, sensordata = rollout.rollout(self.model, self.sim, self._initial_states(S), control)
        # Sensors are evaluated before each step's integration: those of the
        # extra step describe the state after the control step's last.
        return self._observations(state[:, k - 1], sensordata[:, k])

    def nominal(self, x: np.ndarray, U: np.ndarray) -> np.ndarray:
        """The observations along the rollout of the plan U from x, (T+1, dX)."""
        T = U.shape[0]
        X = np.empty((T + 1, self.obs_dim))
        X[0] = x
        if self._ctrl_depends_on_q:
            for t in range(T):
                X[t + 1] = self.transitions(X[t:t + 1, :self.ns], U[t:t + 1])[0]
            return X
        k = self.substeps
        control = np.repeat(self.env.ctrl_of(x[:self.n], U), k, axis=0)
        control = np.vstack([control, control[-1:]])[None]
        state, sensordata = rollout.rollout(self.model, self.sim, self._initial_states(x[None, :self.ns]), control)
        idx = np.arange(1, T + 1) * k
        X[1:] = self._observations(state[0, idx - 1], sensordata[0, idx])
        return X

    def linearize_along(self, X: np.ndarray, U: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(F, f) stacks of x' ~ F_t [x; u] + f_t at every (X[t], U[t]); the
        point coordinates of x are functions of the joint state, so their
        columns of F are zero."""
        T = U.shape[0]
        ns, du, dx = self.ns, self.n, self.obs_dim
        n = 1 + ns + du
        S = np.repeat(X[:T, None, :ns], n, axis=1)
        A = np.repeat(U[:, None], n, axis=1)
        for i in range(ns):
            S[:, 1 + i, i] += self.eps
        for j in range(du):
            A[:, 1 + ns + j, j] += self.eps
        Y = self.transitions(S.reshape(-1, ns), A.reshape(-1, du)).reshape(T, n, dx)
        F = np.zeros((T, dx, dx + du))
        D = (Y[:, 1:] - Y[:, :1]) / self.eps  # (T, 2n + n, dX)
        F[:, :, :ns] = np.swapaxes(D[:, :ns], 1, 2)
        F[:, :, dx:] = np.swapaxes(D[:, ns:], 1, 2)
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
        if arr.shape != (self.obs_dim,):
            raise ValueError(f"x must have shape ({self.obs_dim},), got {arr.shape}")
        state = np.array(arr, dtype=float)
        if not np.all(np.isfinite(state)):
            raise ValueError("x contains NaN or inf")
        probe, n = self._probe, self.n
        probe.qpos[:] = state[:n]
        probe.qvel[:] = state[n:self.ns]
        mujoco.mj_forward(self.model, probe)
        hold = None if not self._ctrl_depends_on_q else self.env.ctrl_of(state[:n], np.zeros(n))
        warnings = unstable_warnings(self.model, probe, self.substeps, hold)
        if warnings:
            raise ValueError(f"x: the simulator cannot integrate a step from this joint state ({', '.join(warnings)}; "
                             f"largest |q| {np.abs(state[:n]).max():.3g}, |dq| {np.abs(state[n:self.ns]).max():.3g})")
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

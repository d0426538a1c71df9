"""The oracle controller: the same iLQR MPC (cost, horizon, discount) as the
adaptive method, but under the simulator's own linearisation of the 20 Hz
transition, by finite differences through MuJoCo along the nominal plan. It
shows that the tasks are solvable and is the upper bound in every table.

The simulations of one control step (the nominal rollout and the 1 + 2n + n
perturbed transitions at each of the 15 steps of the horizon, for n joints)
run as batched calls of ``mujoco.rollout``; the points' positions and
velocities come from the model's frame sensors. Collision detection is most
of a physics step's cost where the held object is near the fixture's geoms,
and it is skipped where it cannot matter: the nominal rollout is run again
without it, and the plan's steps before the first whose states differ are
differenced without it (``skip_free_collisions``).
"""

from __future__ import annotations

import copy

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
        skip_free_collisions: simulate the perturbed states of the plan's
            steps along which the nominal rollout meets no contact without
            collision detection (see :meth:`nominal`): the same model to the
            bit unless a perturbed state touches a contact that the nominal
            misses (2 of 16 UR5e development episodes moved, by 1e-6 of
            their final distance); False: every simulation with it (the
            oracle until 2026-12).
        threads: threads among which the perturbed transitions of a
            control step are split (``mujoco.rollout`` with one ``MjData``
            each): the same model to the bit. It helps only where cores are
            free (not when an evaluation's workers take every core): two
            threads on an idle 2-core machine, 1.55x a control step on the
            UR5e (bench/bench_oracle.py's ``2threads`` setting).
    """

    def __init__(self, env: ArmTaskEnv, *, options: MPCOptions = ORACLE_OPTIONS, eps: float = 1e-5,
                 seed: int | None = None, linearize: str = "along", skip_free_collisions: bool = True,
                 threads: int = 1) -> None:
        if linearize not in ("along", "current"):
            raise ValueError(f"linearize must be 'along' or 'current', got {linearize!r}")
        if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or not 1 <= threads <= 256:
            raise ValueError(f"threads must be an integer in [1, 256], got {threads!r}")
        if not isinstance(skip_free_collisions, bool):
            raise TypeError(f"skip_free_collisions must be True or False, got {skip_free_collisions!r}")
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
        self.skip_free_collisions = skip_free_collisions
        self._spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self._probe = mujoco.MjData(m)  # for checking states: the rollouts' scratch data stays untouched
        mujoco.mj_resetData(m, self.sim)
        template = np.empty(mujoco.mj_stateSize(m, self._spec))
        mujoco.mj_getState(m, self.sim, template, self._spec)
        self._template = template  # [time, qpos (7), qvel (7), ...]
        # The same model without collision detection, for the steps of a plan
        # along which the nominal rollout meets no contact: its states are
        # then the full model's bit for bit, and so are those of states
        # eps away, unless they come within eps of a contact the nominal misses.
        self._free_model = copy.copy(m)
        self._free_model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
        self._free_sim = mujoco.MjData(self._free_model)
        # The perturbed transitions' scratch data: one per thread.
        self._sims = self.sim if threads == 1 else [mujoco.MjData(m) for _ in range(threads)]
        self._free_sims = self._free_sim if threads == 1 else [mujoco.MjData(self._free_model) for _ in range(threads)]
        self._free: np.ndarray | None = None  # per plan step, of the last nominal rollout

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

    def transitions(self, S: np.ndarray, U: np.ndarray, free: np.ndarray | None = None) -> np.ndarray:
        """Observations one control step (the environment's physics steps)
        after joint states S (N, 2n) under actions U (N, n); the rows where
        ``free`` (N,) is true are simulated without collision detection."""
        k = self.substeps
        ctrl = self.env.ctrl_of(S[:, :self.n], U)
        control = np.repeat(ctrl[:, None], k + 1, axis=1)
        init = self._initial_states(S)
        if free is None or not free.any():
            state, sensordata = rollout.rollout(self.model, self._sims, init, control)
        else:
            state = np.empty((S.shape[0], k + 1, init.shape[1]))
            sensordata = np.empty((S.shape[0], k + 1, self.model.nsensordata))
            for model, data, rows in ((self.model, self._sims, ~free), (self._free_model, self._free_sims, free)):
                if rows.any():
                    state[rows], sensordata[rows] = rollout.rollout(model, data, init[rows], control[rows])
        # Sensors are evaluated before each step's integration: those of the
        # extra step describe the state after the control step's last.
        return self._observations(state[:, k - 1], sensordata[:, k])

    def nominal(self, x: np.ndarray, U: np.ndarray) -> np.ndarray:
        """The observations along the rollout of the plan U from x, (T+1, dX).
        It is rolled out again without collision detection: the plan's steps
        before the first whose states differ (the first contact) are marked
        free of contact (``self._free``)."""
        T, k = U.shape[0], self.substeps
        X = np.empty((T + 1, self.obs_dim))
        X[0] = x
        free = np.zeros(T, dtype=bool)
        steps = 1 if self._ctrl_depends_on_q else T  # servos: one control step at a time
        for t0 in range(0, T, steps):
            ctrl = self.env.ctrl_of(X[t0, :self.n], U[t0:t0 + steps])
            control = np.vstack([np.repeat(ctrl, k, axis=0), ctrl[-1:]])[None]
            init = self._initial_states(X[t0:t0 + 1, :self.ns])
            state, sensordata = rollout.rollout(self.model, self.sim, init, control)
            idx = np.arange(1, steps + 1) * k
            X[t0 + 1:t0 + 1 + steps] = self._observations(state[0, idx - 1], sensordata[0, idx])
            if self.skip_free_collisions and (t0 == 0 or free[t0 - 1]):  # after a contact, no step is free
                free_state, _ = rollout.rollout(self._free_model, self._free_sim, init, control)
                same = np.all(free_state[0, :steps * k] == state[0, :steps * k], axis=1).reshape(steps, k)
                free[t0:t0 + steps] = np.logical_and.accumulate(same.all(axis=1))
        self._free = free
        return X

    def linearize_along(self, X: np.ndarray, U: np.ndarray,
                        free: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(F, f) stacks of x' ~ F_t [x; u] + f_t at every (X[t], U[t]); the
        point coordinates of x are functions of the joint state, so their
        columns of F are zero. The steps where ``free`` (T,) is true are
        differenced without collision detection."""
        T = U.shape[0]
        ns, du, dx = self.ns, self.n, self.obs_dim
        n = 1 + ns + du
        S = np.repeat(X[:T, None, :ns], n, axis=1)
        A = np.repeat(U[:, None], n, axis=1)
        for i in range(ns):
            S[:, 1 + i, i] += self.eps
        for j in range(du):
            A[:, 1 + ns + j, j] += self.eps
        rows = None if free is None else np.repeat(free, n)
        Y = self.transitions(S.reshape(-1, ns), A.reshape(-1, du), rows).reshape(T, n, dx)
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
            F, f = self.linearize_along(X, U, self._free)
        else:
            F, f = self.linearize(x, U[0])  # one model for the whole horizon
        return self.planner.plan(x, F, f)[1]

"""The Gymnasium environment of the task suite.

Observation (32 numbers, in this order; docs/method.md, "The state
layout"): joint angles q (7), joint velocities (7), the three end-effector
points on the held object in world coordinates (9) and their world-frame
linear velocities (9). Action: the 7
joint torques, clipped to the torque limits. One step is 0.05 s (5 physics
steps of 0.01 s); an episode is truncated after 200 steps (10 s).

Each ``reset(seed=...)`` draws the initial joint angles uniformly within
``joint_noise`` of the task's start configuration (the object
``start_height`` above its seated pose) and moves the fixture uniformly
within ``target_range`` in x and y. With ``target_error = e`` the target
handed to the controller (``info["targets_given"]``) is the true one shifted
by e in a random horizontal direction, while success is judged against the
true target (the paper's robustness protocol).

``info["sim_warnings"]`` names the MuJoCo warnings raised during a step
(e.g. ``mjWARN_BADQACC``: an acceleration MuJoCo could not integrate, after
which it resets the simulator's state); it is empty in a sound step and each
one is also logged.
"""

from __future__ import annotations

import copy
import logging
from typing import TYPE_CHECKING, Any

import gymnasium
import mujoco
import numpy as np

from adaptmpc import _core
from adaptmpc._checks import float64
from adaptmpc.envs import arm
from adaptmpc.envs.geometry import build
from adaptmpc.envs.rendering import offscreen_renderer
from adaptmpc.envs.robot import ARM_ACTION_WEIGHT
from adaptmpc.envs.specs import TASKS_SPECS, TaskSpec, seated_points

if TYPE_CHECKING:
    from adaptmpc.core import EndEffectorCost
    from adaptmpc.envs.robot import RobotInfo

log = logging.getLogger(__name__)

OBS_DIM = 32
ACT_DIM = 7
POINTS_SLICE = slice(14, 23)
POINT_VEL_SLICE = slice(23, 32)
POINT_INDEX = (14, 17, 20)


class ArmKinematics:
    """The arm's kinematics (:class:`~adaptmpc.controllers.kinematics.PointKinematics`,
    for the controller's points' rows, and the inverse kinematics): at joint
    angles q the three points' positions (9,) and their Jacobian (9, 7), from
    the task's MuJoCo model (the arm and its held object), as
    :meth:`ArmTaskEnv.state` defines them. Built from an environment or its
    built model; its own MjData, so no simulation is touched.

    :meth:`batch` gives them at many configurations in one call of the
    core (``_core.ChainKinematics``): the forward kinematics of the bodies
    between the world and the points as MuJoCo computes them, read from the
    model once, and the Jacobians from the joints' world axes and anchors
    (for a hinge, the column of a point p is axis x (p - anchor); for a
    slide joint, the axis), as ``mj_kinematics`` and ``mj_jacSite`` give
    them (the tests hold the two together), without their per-call set-up.
    Where a body on the way carries a ball or free joint or is a mocap body,
    :meth:`batch` calls MuJoCo at each row instead."""

    def __init__(self, source: ArmTaskEnv | arm.BuiltModel) -> None:
        from adaptmpc.controllers.kinematics import StateLayout

        built = source if isinstance(source, arm.BuiltModel) else getattr(source, "unwrapped", source).built
        self.model, self.built = built.model, built
        self.data = mujoco.MjData(self.model)
        self._jac = np.zeros((3, self.model.nv))
        n = self.n = len(built.joint_qpos)
        self.layout = StateLayout(q=slice(0, n), dq=slice(n, 2 * n), points=slice(2 * n, 2 * n + 9),
                                  point_velocities=slice(2 * n + 9, 2 * n + 18))
        self._chain = _chain_kinematics(self.model, built.joint_qpos, built.point_sites)

    def __call__(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        d = self.data
        d.qpos[self.built.joint_qpos] = q
        mujoco.mj_kinematics(self.model, d)
        mujoco.mj_comPos(self.model, d)
        J = np.empty((9, self.n))
        for k, site in enumerate(self.built.point_sites):
            mujoco.mj_jacSite(self.model, d, self._jac, None, site)
            J[3 * k:3 * k + 3] = self._jac[:, self.built.joint_dof]
        return d.site_xpos[self.built.point_sites].ravel().copy(), J

    def batch(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The points (T, 9) and their Jacobians (T, 9, n) at the T rows of Q."""
        Q = float64("Q", Q)
        nq = len(self.built.joint_qpos)
        if Q.ndim != 2 or Q.shape[1] != nq:
            raise ValueError(f"Q must have shape (T, {nq}), got {Q.shape}")
        if self._chain is None:  # a ball or free joint or a mocap body: MuJoCo's own Jacobian at each row
            out = [self(q) for q in Q]
            return np.stack([p for p, _ in out]).reshape(-1, 9), np.stack([J for _, J in out]).reshape(-1, 9, nq)
        P, J = self._chain.batch(Q)
        return P, J


def _chain_kinematics(m: mujoco.MjModel, joint_qpos: np.ndarray, sites: np.ndarray) -> Any:
    """The core's forward kinematics of the bodies between the world and the
    sites, read from the model, or None where MuJoCo's own is needed: a body
    on the way is a mocap body, or carries a ball or free joint. A hinge or
    slide joint on the way that q does not hold stays at its reference value
    (MuJoCo's qpos0), where it moves nothing, as in :meth:`ArmKinematics.batch`'s
    own MjData."""
    q_of = {int(a): k for k, a in enumerate(joint_qpos)}
    if np.any(m.site_bodyid[sites] == 0):  # a site on the world body: nothing moves it, MuJoCo's calls will do
        return None
    bodies: set[int] = set()
    for body in m.site_bodyid[sites]:
        while body > 0:
            bodies.add(int(body))
            body = m.body_parentid[body]
    order = sorted(bodies)  # MuJoCo numbers a parent before its children
    index = {b: i for i, b in enumerate(order)}
    joint_body, joint_q, hinge, joint_pos, joint_axis, q0 = [], [], [], [], [], []
    for b in order:
        if m.body_mocapid[b] >= 0:
            return None
        for j in range(m.body_jntadr[b], m.body_jntadr[b] + m.body_jntnum[b]):
            kind = int(m.jnt_type[j])
            if kind not in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)):
                return None
            adr = int(m.jnt_qposadr[j])
            if adr not in q_of:
                continue
            joint_body.append(index[b])
            joint_q.append(q_of[adr])
            hinge.append(kind == int(mujoco.mjtJoint.mjJNT_HINGE))
            joint_pos.append(m.jnt_pos[j])
            joint_axis.append(m.jnt_axis[j])
            q0.append(m.qpos0[adr])
    parent = [index.get(int(m.body_parentid[b]), -1) for b in order]
    return _core.ChainKinematics(
        parent, m.body_pos[order], m.body_quat[order], joint_body, joint_q, hinge,
        np.array(joint_pos, dtype=float).reshape(-1, 3), np.array(joint_axis, dtype=float).reshape(-1, 3),
        np.array(q0, dtype=float), [index[int(b)] for b in m.site_bodyid[sites]], m.site_pos[sites],
        len(joint_qpos))


def solve_ik(built: arm.BuiltModel, targets: np.ndarray, q0: np.ndarray, iterations: int = 300,
             bounds: tuple[np.ndarray, np.ndarray] = (arm.JOINT_LOWER, arm.JOINT_UPPER)) -> tuple[np.ndarray, float]:
    """Joint angles that put the three points at ``targets`` (3, 3), by damped
    least squares from ``q0`` within the joint ranges ``bounds`` (default:
    the package's arm's); returns (q, residual)."""
    kinematics = ArmKinematics(built)
    q = np.array(q0, dtype=float)
    damping = 1e-3
    for _ in range(iterations):
        points, J = kinematics(q)
        err = targets.ravel() - points
        if np.linalg.norm(err) < 1e-7:
            break
        step = np.linalg.solve(J.T @ J + damping * np.eye(len(q)), J.T @ err)
        q = np.clip(q + step, bounds[0], bounds[1])
    return q, float(np.linalg.norm(targets.ravel() - kinematics(q)[0]))


# Seeds for the inverse kinematics of the seated pose; the solution kept is
# the one farthest from the joint limits (at the seated and start poses).
_IK_SEEDS = (
    np.array([-0.3, 0.6, -np.pi, -1.2, 0.0, -1.0, 0.0]),
    np.array([0.0, 0.5, -np.pi, -1.5, 0.0, -1.0, 0.0]),
    np.array([-0.5, 0.8, -1.5, -1.0, 1.5, -1.0, 0.0]),
    np.array([0.0, 0.3, -np.pi / 2, -1.8, np.pi / 2, -1.2, 0.0]),
)


def joint_bounds(robot: RobotInfo | None) -> tuple[np.ndarray, np.ndarray]:
    """The joints' lower and upper bounds (rad; unlimited: infinite) of
    ``robot`` (None: the package's arm)."""
    if robot is None:
        return arm.JOINT_LOWER, arm.JOINT_UPPER
    return (np.array([r[0] if r else -np.inf for r in robot.joint_ranges]),
            np.array([r[1] if r else np.inf for r in robot.joint_ranges]))


def _ik_seeds(robot: RobotInfo | None) -> list[np.ndarray]:
    """Where the inverse kinematics starts: for the package's arm, four
    poses; for a robot, its model's first keyframe (its home pose, when it
    has one) and eight configurations drawn within its ranges (a full turn
    where a range is wider), with a fixed seed."""
    if robot is None:
        return list(_IK_SEEDS)
    lower, upper = joint_bounds(robot)
    lo, hi = np.maximum(lower, -np.pi), np.minimum(upper, np.pi)
    draws = list(np.random.default_rng(0).uniform(lo, hi, size=(8, robot.dof)))
    return ([np.array(robot.home)] if robot.home is not None else []) + draws


def _near_reference(robot: RobotInfo, q_seat: np.ndarray, q_start: np.ndarray,
                    bounds: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """The two poses with each joint that turns a full circle or more taken
    to the turn nearest the robot's home pose (its first keyframe, else
    zero): the same physical pose, so that every task's start lies where the
    others' do (the inverse kinematics may land a turn apart from one task
    to the next, which a prior learning from joint angles would see as
    another pose)."""
    ref = np.zeros(robot.dof) if robot.home is None else np.array(robot.home)
    q_seat, q_start = q_seat.copy(), q_start.copy()
    for j in range(robot.dof):
        if bounds[1][j] - bounds[0][j] < 2 * np.pi:
            continue
        turn = 2 * np.pi * np.round((q_seat[j] - ref[j]) / (2 * np.pi))
        moved = q_seat[j] - turn, q_start[j] - turn
        if all(bounds[0][j] <= v <= bounds[1][j] for v in moved):
            q_seat[j], q_start[j] = moved
    return q_seat, q_start


def task_configurations(built: arm.BuiltModel, task: TaskSpec,
                        robot: RobotInfo | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Joint angles of the seated pose and of the start pose (the object
    ``start_height`` above it) at the nominal target, farthest from the
    limits (of ``robot``; None: the package's arm)."""
    seated = seated_points(task, np.asarray(task.target_xy, dtype=float))
    bounds = joint_bounds(robot)
    best: tuple[float, np.ndarray, np.ndarray] | None = None
    for seed in _ik_seeds(robot):
        q_seat, r_seat = solve_ik(built, seated, seed, 500, bounds)
        q_start, r_start = solve_ik(built, seated + np.array([0.0, 0.0, task.start_height]), q_seat, 500, bounds)
        if max(r_seat, r_start) > 1e-5:
            continue
        both = np.stack([q_seat, q_start])
        margin = float(np.min(np.minimum(both - bounds[0], bounds[1] - both)))
        if best is None or margin > best[0]:
            best = (margin, q_seat, q_start)
    if best is not None and robot is not None:
        best = (best[0], *_near_reference(robot, best[1], best[2], bounds))
    if best is None:
        where = "move target_xy or table_z" if robot is None else "move the robot file's workspace"
        raise ValueError(f"task {task.name}: the {'arm' if robot is None else 'robot'} cannot reach the seated and "
                         f"start poses; {where}")
    # The fixture moves up to target_range in x and y: every corner of that
    # square must be reachable too.
    for corner in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
        xy = np.asarray(task.target_xy, dtype=float) + task.target_range * np.asarray(corner, dtype=float)
        if solve_ik(built, seated_points(task, xy), best[1], 500, bounds)[1] > 1e-5:
            where = "target_xy" if robot is None else "the robot file's workspace"
            raise ValueError(f"task {task.name}: the {'arm' if robot is None else 'robot'} cannot reach the seated pose "
                             f"with the fixture moved by target_range = {task.target_range} m (at x, y = {xy[0]:.3f}, "
                             f"{xy[1]:.3f}); reduce target_range or move {where}")
    return best[1], best[2]


def robot_task(task: TaskSpec, robot: RobotInfo) -> TaskSpec:
    """``task`` as ``robot`` runs it: its fixture at the robot file's
    workspace (x, y and the table's height) instead of ``target_xy`` and
    ``table_z``."""
    return task.replace(target_xy=robot.workspace[:2], table_z=robot.workspace[2])


class ArmTaskEnv(gymnasium.Env):
    """One task of the suite (see the module docstring)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(self, task: TaskSpec, target_error: float = 0.0, max_steps: int = 200,
                 render_mode: str | None = None, robot: RobotInfo | None = None) -> None:
        from adaptmpc._checks import positive_int, real
        from adaptmpc.envs.robot import RobotInfo

        if not isinstance(task, TaskSpec):
            raise TypeError(f"task must be a TaskSpec, got {type(task).__name__}")
        if robot is not None and not isinstance(robot, RobotInfo):
            raise TypeError(f"robot must be a RobotInfo (inspect_robot(load_robot(path)) of a robot file) or None, got "
                            f"{type(robot).__name__}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        if robot is not None:  # the fixture where the robot file puts it
            task = robot_task(task, robot)
        target_error = real("target_error", target_error)
        if not (np.isfinite(target_error) and target_error >= 0):
            raise ValueError(f"target_error must be finite and >= 0 (metres), got {target_error}")
        max_steps = positive_int("max_steps", max_steps)
        self.task = task
        self.target_error = float(target_error)
        self.max_steps = int(max_steps)
        self.render_mode = render_mode
        self.robot = robot
        self.built = build(task, robot)
        self.model = self.built.model
        self.data = mujoco.MjData(self.model)
        n = self.n_joints = len(self.built.joint_qpos)
        self.obs_dim, self.act_dim = 2 * n + 18, n
        self.points_slice, self.point_vel_slice = slice(2 * n, 2 * n + 9), slice(2 * n + 9, 2 * n + 18)
        if robot is None:
            self.substeps = arm.SUBSTEPS
            self.dt = arm.CONTROL_DT
            # The bound on each action: torques for the package's arm.
            self.torque_limits = arm.TORQUE_LIMITS.copy()
        else:
            self.substeps = robot.substeps
            self.dt = robot.substeps * robot.timestep
            # Torques, or a servo's target offsets (see adaptmpc.envs.robot); symmetric.
            self.torque_limits = np.minimum(-np.array(robot.u_lower), np.array(robot.u_upper))
            # What ctrl_of divides by or clips to, made once.
            self._gear = np.array(robot.gear)
            self._ctrl_lower, self._ctrl_upper = np.array(robot.ctrl_lower), np.array(robot.ctrl_upper)
        self.joint_lower, self.joint_upper = joint_bounds(robot)
        self.observation_space = gymnasium.spaces.Box(-np.inf, np.inf, (self.obs_dim,), np.float64)
        self.action_space = gymnasium.spaces.Box(-self.torque_limits, self.torque_limits, (n,), np.float64)
        nominal = np.asarray(task.target_xy, dtype=float)
        self._fixture_origin = self.model.body_pos[self.built.fixture_body].copy()
        self.q_seated, self.q_start = task_configurations(self.built, task, robot)
        self._jac = np.zeros((3, self.model.nv))
        self._steps = 0
        self.targets_true = seated_points(task, nominal)
        self.targets_given = self.targets_true.copy()
        self._renderer: mujoco.Renderer | None = None

    # --------------------------------------------------------------- approach

    def approach_targets(self, height: float | None = None) -> np.ndarray:
        """The points' targets of the approach phase: the given targets raised
        by ``height`` (default: the task's ``approach_height``,
        :class:`~adaptmpc.envs.TaskSpec`)."""
        lift = self.task.approach_height if height is None else float(height)
        raised: np.ndarray = self.targets_given + np.array([0.0, 0.0, lift])
        return raised

    def lined_up(self, x: np.ndarray) -> bool:
        """Whether every point of state ``x`` is within the task's
        ``approach_tolerance`` of its given target in x and y."""
        points = np.asarray(x, dtype=float)[self.points_slice].reshape(3, 3)
        lateral = np.linalg.norm((points - self.targets_given)[:, :2], axis=1)
        return bool(lateral.max() <= self.task.approach_tolerance)

    # ------------------------------------------------------------------ state

    def state(self) -> np.ndarray:
        """The observation of the current simulator state (32 numbers on the
        package's arm; 2 n + 18 on a robot of n joints)."""
        d = self.data
        n = self.n_joints
        x = np.empty(self.obs_dim)
        x[:n] = d.qpos[self.built.joint_qpos]
        x[n:2 * n] = d.qvel[self.built.joint_dof]
        x[self.points_slice] = d.site_xpos[self.built.point_sites].ravel()
        v0 = self.point_vel_slice.start
        for k, site in enumerate(self.built.point_sites):
            mujoco.mj_jacSite(self.model, d, self._jac, None, site)
            x[v0 + 3 * k : v0 + 3 + 3 * k] = self._jac @ d.qvel
        return x

    def ctrl_of(self, q: np.ndarray, u: np.ndarray) -> np.ndarray:
        """What the actuators are sent for actions u (..., n) at joint angles
        q (..., n): the torques clipped to their limits (over a robot's
        gears); for position servos, the targets q + u, u clipped to its
        bound and the targets to the servos' control ranges."""
        u = np.asarray(np.clip(u, -self.torque_limits, self.torque_limits), dtype=float)
        robot = self.robot
        if robot is None:
            return u
        ctrl: np.ndarray = (u / self._gear if robot.actuation == "torque" else
                            np.clip(q + u, self._ctrl_lower, self._ctrl_upper))
        return ctrl

    def distances(self, x: np.ndarray | None = None) -> np.ndarray:
        """Distance of each point to its true target."""
        x = self.state() if x is None else x
        dist: np.ndarray = np.linalg.norm(x[self.points_slice].reshape(3, 3) - self.targets_true, axis=1)
        return dist

    def _info(self, x: np.ndarray) -> dict[str, Any]:
        dist = self.distances(x)
        return {
            "distance": float(dist.mean()),
            "success": bool(np.all(dist < self.task.success_threshold)),
            "targets_true": self.targets_true.copy(),
            "targets_given": self.targets_given.copy(),
            "sim_warnings": (),
        }

    def set_joint_state(self, q: np.ndarray, qd: np.ndarray | None = None) -> np.ndarray:
        """Places the arm at joint angles q (and velocities qd, default zero);
        returns the observation.

        Raises:
            ValueError: q or qd not finite arrays of shape (n,), or a state
                MuJoCo cannot integrate one control step from at zero torque
                (tried on a scratch copy: a bad acceleration, position or
                velocity warning, after which MuJoCo would reset the arm to
                q = 0); the simulator's state is then left as it was.
        """
        q = _joint_vector("q", q, self.n_joints)
        qd = np.zeros(self.n_joints) if qd is None else _joint_vector("qd", qd, self.n_joints)
        saved = self.data.qpos.copy(), self.data.qvel.copy()
        self.data.qpos[self.built.joint_qpos] = q
        self.data.qvel[self.built.joint_dof] = qd
        mujoco.mj_forward(self.model, self.data)
        warnings = unstable_warnings(self.model, self.data, self.substeps, self._hold_ctrl(q))
        if warnings:
            self.data.qpos[:], self.data.qvel[:] = saved
            mujoco.mj_forward(self.model, self.data)
            peak = float(np.max(np.abs(qd)))
            raise ValueError(f"q, qd: the simulator cannot integrate a step from this state ({', '.join(warnings)}; "
                             f"joint speeds up to {peak:.3g} rad/s); give angles within the joint ranges and "
                             "smaller velocities")
        return self.state()

    # ------------------------------------------------------------------ gym API

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        rng = self.np_random
        task = self.task
        offset = rng.uniform(-task.target_range, task.target_range, size=2)
        self.model.body_pos[self.built.fixture_body] = self._fixture_origin + np.r_[offset, 0.0]
        xy = np.asarray(task.target_xy) + offset
        self.targets_true = seated_points(task, xy)
        angle = rng.uniform(0, 2 * np.pi)
        shift = self.target_error * np.array([np.cos(angle), np.sin(angle), 0.0])
        self.targets_given = self.targets_true + shift
        mujoco.mj_resetData(self.model, self.data)
        q = self.q_start + rng.uniform(-task.joint_noise, task.joint_noise, size=self.n_joints)
        x = self.set_joint_state(np.clip(q, self.joint_lower, self.joint_upper))
        self._steps = 0
        return x, self._info(x)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        a = float64("action", action)  # a real array: complex, bool, object and strings refused, as the core does
        if a.shape != (self.act_dim,):
            raise ValueError(f"action must have shape ({self.act_dim},), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError("action contains NaN or inf")
        self.data.ctrl[:] = self.ctrl_of(self.data.qpos[self.built.joint_qpos], a)
        counts = [w.number for w in self.data.warning]
        mujoco.mj_step(self.model, self.data, nstep=self.substeps)
        # mj_step leaves positions and Jacobians at the start of its last
        # step; refresh them so the observation describes the new state.
        mujoco.mj_forward(self.model, self.data)
        self._steps += 1
        x = self.state()
        info = self._info(x)
        # The object touches the fixture or the table (only they collide).
        info["contact"] = bool(self.data.ncon > 0)
        info["sim_warnings"] = tuple(mujoco.mjtWarning(i).name for i, w in enumerate(self.data.warning)
                                     if w.number > counts[i])
        if info["sim_warnings"]:
            log.warning("MuJoCo warned during step %d: %s (for a bad acceleration it resets the simulator's "
                        "state)", self._steps, ", ".join(info["sim_warnings"]))
        reward = -info["distance"]
        return x, reward, False, self._steps >= self.max_steps, info

    def _hold_ctrl(self, q: np.ndarray) -> np.ndarray | None:
        """The controls of a zero action at q (None: zero torque)."""
        if self.robot is None or self.robot.actuation == "torque":
            return None
        return self.ctrl_of(q, np.zeros(self.n_joints))

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:  # (MUJOCO_GL: adaptmpc.envs.rendering)
            self._renderer = offscreen_renderer(self.model, 360, 480)
        cam = mujoco.MjvCamera()
        cam.lookat[:] = [*self.targets_true[0][:2], self.task.fixture_top]
        cam.distance, cam.azimuth, cam.elevation = 1.4, 150, -25
        self._renderer.update_scene(self.data, cam)
        frame: np.ndarray = self._renderer.render()
        return frame

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


_UNSTABLE = (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL)


def unstable_warnings(model: mujoco.MjModel, data: mujoco.MjData, substeps: int = arm.SUBSTEPS,
                      ctrl: np.ndarray | None = None) -> tuple[str, ...]:
    """The instability warnings MuJoCo raises in one control step
    (``substeps`` physics steps) from ``data`` at zero torque (or the
    controls ``ctrl``: position servos holding their joints), on a scratch
    copy (``data`` is not touched)."""
    scratch = copy.copy(data)
    scratch.ctrl[:] = 0.0 if ctrl is None else ctrl
    before = [scratch.warning[int(w)].number for w in _UNSTABLE]
    mujoco.mj_step(model, scratch, nstep=substeps)
    return tuple(w.name for w, n in zip(_UNSTABLE, before) if scratch.warning[int(w)].number > n)


def _joint_vector(name: str, value: object, n: int = ACT_DIM) -> np.ndarray:
    arr = np.asarray(value)
    if arr.dtype.kind not in "fiu":
        raise TypeError(f"{name} must be a real array, got dtype {arr.dtype}")
    if arr.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    return np.asarray(arr, dtype=float)


def make(name_or_spec: str | TaskSpec, seed: int | None = None, target_error: float = 0.0, **kwargs: Any) -> ArmTaskEnv:
    """An environment for a task name (see ``TASKS``) or a :class:`TaskSpec`;
    with ``seed`` it is reset once with that seed; ``robot`` (a
    :class:`~adaptmpc.envs.robot.RobotInfo`) drives the task on that robot
    instead of the package's arm."""
    if isinstance(name_or_spec, str):
        if name_or_spec not in TASKS_SPECS:
            raise ValueError(f"unknown task {name_or_spec!r}; known: {', '.join(TASKS_SPECS)}")
        spec = TASKS_SPECS[name_or_spec]
    else:
        spec = name_or_spec
    env = ArmTaskEnv(spec, target_error=target_error, **kwargs)
    if seed is not None:
        env.reset(seed=seed)
    return env


def action_weight(env: ArmTaskEnv) -> float:
    """The weight of the actions' cost (per torque squared) in the task's
    cost: :data:`ARM_ACTION_WEIGHT` on the package's arm, the robot file's
    ``action_weight`` on a robot."""
    return ARM_ACTION_WEIGHT if env.robot is None else float(env.robot.spec.action_weight)


def task_cost(env: ArmTaskEnv, targets: np.ndarray | None = None, *, torque_weight: float | None = None,
              velocity_weight: float = 1e-2, joint_velocity_weight: float | None = None) -> EndEffectorCost:
    """The task's cost (docs/method.md, the cost) for the controller: the paper's
    r(d) = w d^2 + v log(d^2 + alpha) (w = 1, v = 0.01, alpha = 1e-5) over the
    three points against ``targets`` (default: the targets given to the
    controller), 1/2 torque_weight |u|^2, and 1/2 velocity_weight |v|^2 on
    the joint and point velocities, which slows the approach enough for the
    object to line up before it meets the fixture. The two weights were
    chosen with the oracle on development seeds 100-111, never on the
    evaluation seeds. On a robot from a robot file the torque weight is the
    file's ``action_weight`` (a robot whose links gravity loads pays for
    holding them up at every step: the package's arm is counterbalanced), and
    a position servo's target offset u is weighed as the torque kp u."""
    from adaptmpc.core import EndEffectorCost

    tgt = env.targets_given if targets is None else np.asarray(targets, dtype=float)
    if torque_weight is None:
        torque_weight = action_weight(env)
    n = env.n_joints
    q_diag = np.zeros(env.obs_dim)
    q_diag[n:2 * n] = velocity_weight if joint_velocity_weight is None else joint_velocity_weight
    q_diag[env.point_vel_slice] = velocity_weight
    p0 = env.points_slice.start
    # A servo's target offset u asks for the torque kp u: weighed as that torque.
    scale = np.ones(n) if env.robot is None or env.robot.kp is None else np.array(env.robot.kp)
    return EndEffectorCost(env.obs_dim, n, [p0, p0 + 3, p0 + 6], tgt, torque_weight * np.diag(scale ** 2),
                           w=1.0, v=0.01, alpha=1e-5, Q=np.diag(q_diag))

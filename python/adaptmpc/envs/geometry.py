"""MuJoCo geometry of the tasks: the held object (with the three
end-effector point sites), the fixture, the point sensors, and ``build``,
which compiles the arm holding a :class:`~adaptmpc.envs.specs.TaskSpec`'s
object above its fixture. The shapes and their dimensions are documented in
:mod:`adaptmpc.envs.specs`.
"""

from __future__ import annotations

import math

import mujoco

from adaptmpc.envs import arm
from adaptmpc.envs.specs import TaskSpec


def _add_object(gripper: mujoco.MjsBody, task: TaskSpec) -> None:
    """The held object, its axis along the gripper's +x from the grip point."""
    g0 = arm.GRIPPER_LENGTH
    L = task.object_length
    if task.object_shape == "cylinder":
        arm.object_geom(gripper, type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[task.half_width, L / 2, 0],
                        pos=[g0 + L / 2, 0, 0], quat=[math.cos(math.pi / 4), 0, math.sin(math.pi / 4), 0])
    elif task.object_shape == "cross":
        a, b = task.half_width, task.thickness
        arm.object_geom(gripper, type=mujoco.mjtGeom.mjGEOM_BOX, size=[L / 2, a, b], pos=[g0 + L / 2, 0, 0])
        arm.object_geom(gripper, type=mujoco.mjtGeom.mjGEOM_BOX, size=[L / 2, b, a], pos=[g0 + L / 2, 0, 0])
    else:  # square tube on a rod: opening half-size = post half-width + clearance
        rod = L - 0.15
        h = task.half_width + task.clearance
        wall = 0.01
        arm.object_geom(gripper, type=mujoco.mjtGeom.mjGEOM_BOX, size=[rod / 2, 0.01, 0.01], pos=[g0 + rod / 2, 0, 0])
        cx = g0 + rod + 0.075
        arm.object_geom(gripper, type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.005, h + wall, h + wall], pos=[g0 + rod + 0.005, 0, 0])
        for sy, sz in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            size = [0.075, wall / 2 if sy else h + wall, wall / 2 if sz else h + wall]
            arm.object_geom(gripper, type=mujoco.mjtGeom.mjGEOM_BOX, size=size,
                            pos=[cx, sy * (h + wall / 2), sz * (h + wall / 2)])
    tip = g0 + L
    gripper.add_site(name="ee_tip", pos=[tip, 0, 0], size=[0.006, 0, 0], rgba=[1, 0, 0, 1])
    gripper.add_site(name="ee_axis", pos=[tip - 0.15, 0, 0], size=[0.006, 0, 0], rgba=[0, 1, 0, 1])
    gripper.add_site(name="ee_side", pos=[tip - 0.15, 0.05, 0], size=[0.006, 0, 0], rgba=[0, 0, 1, 1])


def _add_point_sensors(spec: mujoco.MjSpec) -> None:
    """World positions, then world linear velocities, of the three points:
    sensordata is then exactly the point part of the observation, which lets
    batched rollouts (``mujoco.rollout``) return observations directly."""
    for kind in (mujoco.mjtSensor.mjSENS_FRAMEPOS, mujoco.mjtSensor.mjSENS_FRAMELINVEL):
        for name in arm.POINT_SITES:
            sensor = spec.add_sensor(type=kind, objtype=mujoco.mjtObj.mjOBJ_SITE, objname=name)
            sensor.name = f"{name}_{'pos' if kind == mujoco.mjtSensor.mjSENS_FRAMEPOS else 'vel'}"


def _add_fixture(spec: mujoco.MjSpec, task: TaskSpec) -> None:
    """The fixture as one static body whose origin is the centre of its base."""
    body = spec.worldbody.add_body(name="fixture", pos=[task.target_xy[0], task.target_xy[1], task.table_z])
    H = task.fixture_height
    c = task.clearance
    base = 0.12
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.4, 0.4, 0.01],
                            pos=[task.target_xy[0], task.target_xy[1], task.table_z - 0.01], rgba=[0.5, 0.4, 0.3, 1],
                            contype=2, conaffinity=1)
    if task.fixture_shape == "round_hole":
        r = task.half_width + c
        K, wall = 24, 0.03
        width = 2 * r * math.tan(math.pi / K) * 1.2  # overlapping segments leave no gaps
        floor = H - task.depth
        arm.fixture_geom(body, type=mujoco.mjtGeom.mjGEOM_BOX, size=[base, base, floor / 2], pos=[0, 0, floor / 2])
        for k in range(K):
            ang = 2 * math.pi * k / K
            d = r + wall / 2
            arm.fixture_geom(body, type=mujoco.mjtGeom.mjGEOM_BOX, size=[wall / 2, width / 2 + wall * math.tan(math.pi / K), task.depth / 2],
                             pos=[d * math.cos(ang), d * math.sin(ang), floor + task.depth / 2],
                             quat=[math.cos(ang / 2), 0, 0, math.sin(ang / 2)])
    elif task.fixture_shape == "cross_hole":
        a, b = task.half_width + c, task.thickness + c
        Hh = a + 0.04
        floor = H - task.depth
        zc = floor + task.depth / 2
        arm.fixture_geom(body, type=mujoco.mjtGeom.mjGEOM_BOX, size=[Hh, Hh, floor / 2], pos=[0, 0, floor / 2])
        q = (Hh - b) / 2
        for sx in (1, -1):
            for sy in (1, -1):  # the four corner blocks between the arms
                arm.fixture_geom(body, type=mujoco.mjtGeom.mjGEOM_BOX, size=[q, q, task.depth / 2],
                                 pos=[sx * (b + q), sy * (b + q), zc])
        e = (Hh - a) / 2
        for sx, sy in ((1, 0), (-1, 0), (0, 1), (0, -1)):  # caps beyond the arm tips
            size = [e if sx else b, e if sy else b, task.depth / 2]
            arm.fixture_geom(body, type=mujoco.mjtGeom.mjGEOM_BOX, size=size, pos=[sx * (a + e), sy * (a + e), zc])
    elif task.fixture_shape == "cylinder_post":
        arm.fixture_geom(body, type=mujoco.mjtGeom.mjGEOM_BOX, size=[base, base, 0.005], pos=[0, 0, 0.005])
        arm.fixture_geom(body, type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[task.half_width, H / 2, 0], pos=[0, 0, H / 2])
    else:
        arm.fixture_geom(body, type=mujoco.mjtGeom.mjGEOM_BOX, size=[base, base, 0.005], pos=[0, 0, 0.005])
        s = task.half_width
        arm.fixture_geom(body, type=mujoco.mjtGeom.mjGEOM_BOX, size=[s, s, H / 2], pos=[0, 0, H / 2])


def build(task: TaskSpec) -> arm.BuiltModel:
    """Compiles the arm holding ``task``'s object above its fixture."""
    spec = arm.new_spec()
    gripper = arm.add_arm(spec)
    _add_object(gripper, task)
    _add_fixture(spec, task)
    _add_point_sensors(spec)
    return arm.compile_model(spec)

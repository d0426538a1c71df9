"""The four contact-rich tasks of the paper, each a :class:`TaskSpec`, and the
builder that turns a spec into a MuJoCo model (arm + held object + fixture).

Geometry (metres). Every task has at most 3 mm clearance per side:

* ``insert-cylinder``: peg radius 0.028, length 0.30, into a round hole of
  radius 0.031 and depth 0.10 (the hole wall is 24 flat segments whose inner
  faces are tangent to the 0.031 circle).
* ``insert-cross``: a cross-shaped peg (arms 0.056 across, 0.02 thick, length
  0.30) into a matching cross-shaped hole with 3 mm clearance, depth 0.10.
* ``stack-cylinder``: a piece with a square opening (inner half-size 0.031,
  walls 0.01, length 0.15) on a 0.10 m rod, slid down over a cylindrical
  post of radius 0.028 and height 0.20;
* ``stack-square``: the same piece over a square post of half-size 0.028.

A new task is a new ``TaskSpec`` (see the README): choose ``kind``,
``object_shape`` and ``fixture_shape`` from the shapes below, the dimensions,
and where the fixture stands.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import mujoco
import numpy as np

from adaptmpc.envs import arm

OBJECT_SHAPES = ("cylinder", "cross", "square_tube")
FIXTURE_SHAPES = ("round_hole", "cross_hole", "cylinder_post", "square_post")


@dataclass(frozen=True)
class TaskSpec:
    """Everything that defines a task.

    Attributes:
        name: registry name.
        kind: "insert" (object into a hole) or "stack" (piece over a post).
        object_shape, fixture_shape: one of OBJECT_SHAPES, FIXTURE_SHAPES.
        half_width: peg radius / cross arm half-length / post radius or half-size.
        thickness: half-thickness of the cross arms (cross shapes only).
        object_length: length of the held object along the gripper axis.
        clearance: gap per side between object and fixture.
        depth: hole depth, or how far the post must enter the piece.
        fixture_height: height of the fixture (hole block or post).
        target_xy: nominal (x, y) of the fixture centre, world frame.
        table_z: z of the table surface the fixture stands on.
        target_range: half-width of the uniform random offset of the fixture in x and y.
        joint_noise: half-width of the uniform random offset of each initial joint angle (rad).
        start_height: how far above the seated pose the object starts (m).
        success_threshold: every point within this distance of its target counts as seated.
    """

    name: str
    kind: str
    object_shape: str
    fixture_shape: str
    half_width: float
    object_length: float
    clearance: float
    depth: float
    fixture_height: float
    thickness: float = 0.01
    target_xy: tuple[float, float] = (0.5, -0.2)
    table_z: float = -0.8
    target_range: float = 0.03
    joint_noise: float = 0.1
    start_height: float = 0.25
    success_threshold: float = 0.015

    def __post_init__(self) -> None:
        if self.kind not in ("insert", "stack"):
            raise ValueError(f"kind must be 'insert' or 'stack', got {self.kind!r}")
        if self.object_shape not in OBJECT_SHAPES:
            raise ValueError(f"object_shape must be one of {OBJECT_SHAPES}, got {self.object_shape!r}")
        if self.fixture_shape not in FIXTURE_SHAPES:
            raise ValueError(f"fixture_shape must be one of {FIXTURE_SHAPES}, got {self.fixture_shape!r}")
        for name in ("half_width", "object_length", "depth", "fixture_height", "thickness", "success_threshold"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if not 0 < self.clearance <= 0.003:
            raise ValueError(f"clearance must be in (0, 0.003] m, got {self.clearance}")
        if self.depth > self.fixture_height:
            raise ValueError("depth must not exceed fixture_height")

    def replace(self, **changes) -> TaskSpec:
        return dataclasses.replace(self, **changes)

    @property
    def fixture_top(self) -> float:
        return self.table_z + self.fixture_height

    def seated_tip_height(self) -> float:
        """z of the object's tip when it is seated."""
        if self.kind == "insert":
            return self.fixture_top - self.depth + 0.005
        return self.fixture_top - self.depth


TASKS_SPECS = {
    "insert-cylinder": TaskSpec(
        name="insert-cylinder", kind="insert", object_shape="cylinder", fixture_shape="round_hole",
        half_width=0.028, object_length=0.30, clearance=0.003, depth=0.10, fixture_height=0.12,
    ),
    "insert-cross": TaskSpec(
        name="insert-cross", kind="insert", object_shape="cross", fixture_shape="cross_hole",
        half_width=0.028, thickness=0.01, object_length=0.30, clearance=0.003, depth=0.10, fixture_height=0.12,
    ),
    "stack-cylinder": TaskSpec(
        name="stack-cylinder", kind="stack", object_shape="square_tube", fixture_shape="cylinder_post",
        half_width=0.028, object_length=0.25, clearance=0.003, depth=0.10, fixture_height=0.20,
    ),
    "stack-square": TaskSpec(
        name="stack-square", kind="stack", object_shape="square_tube", fixture_shape="square_post",
        half_width=0.028, object_length=0.25, clearance=0.003, depth=0.10, fixture_height=0.20,
    ),
}


# ----------------------------------------------------------------------------- geometry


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


def seated_points(task: TaskSpec, fixture_xy: np.ndarray) -> np.ndarray:
    """(3, 3) world positions of the three points when the object is seated
    on a fixture centred at ``fixture_xy``: axis vertical, pointing down, the
    object's lateral direction along world +y."""
    tip = np.array([fixture_xy[0], fixture_xy[1], task.seated_tip_height()])
    axis = tip + np.array([0.0, 0.0, 0.15])
    side = axis + np.array([0.0, 0.05, 0.0])
    return np.stack([tip, axis, side])

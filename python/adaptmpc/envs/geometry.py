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
from adaptmpc.envs.robot import RobotInfo, robot_mjspec
from adaptmpc.envs.specs import (
    BLOCK_LENGTH,
    KEY_PROUD,
    KEY_SHORT,
    PIECE_LENGTH,
    TaskSpec,
)

# A cylinder's axis (its z) turned onto the object's axis (the gripper's x).
_ALONG_AXIS = [math.cos(math.pi / 4), 0, math.sin(math.pi / 4), 0]
# The fixtures that stand on a thin base plate: posts the piece goes over.
_POSTS = ("cylinder_post", "square_post", "rounded_peg", "keyed_shaft")


def _axis_quat(angle: float) -> list[float]:
    """Rotation by ``angle`` about the object's axis (the gripper's x)."""
    return [math.cos(angle / 2), math.sin(angle / 2), 0.0, 0.0]


def _vertical_quat(angle: float) -> list[float]:
    """Rotation by ``angle`` about the world's z (a fixture's axis)."""
    return [math.cos(angle / 2), 0.0, 0.0, math.sin(angle / 2)]


def _rod(gripper: mujoco.MjsBody, task: TaskSpec, length: float) -> None:
    """The 2 cm square rod from the grip point that carries a piece."""
    arm.object_geom(gripper, friction=task.friction, type=mujoco.mjtGeom.mjGEOM_BOX, size=[length / 2, 0.01, 0.01],
                    pos=[arm.GRIPPER_LENGTH + length / 2, 0, 0])


def _ring(gripper: mujoco.MjsBody, task: TaskSpec, x: float, half_length: float, inner: float, width: float,
          segments: int, skip: float = 0.0) -> None:
    """A polygonal annulus about the object's axis centred at ``x``: flat
    segments whose inner faces are tangent to the circle of radius
    ``inner``; the segments within ``skip`` rad of the lateral +y direction
    are left out (a keyway)."""
    tangential = inner * math.tan(math.pi / segments) * 1.2 + width * math.tan(math.pi / segments)
    d = inner + width / 2
    for k in range(segments):
        angle = 2 * math.pi * k / segments
        if min(angle, 2 * math.pi - angle) < skip:
            continue
        arm.object_geom(gripper, friction=task.friction, type=mujoco.mjtGeom.mjGEOM_BOX,
                        size=[half_length, width / 2, tangential], pos=[x, d * math.cos(angle), d * math.sin(angle)],
                        quat=_axis_quat(angle))


def _cage(gripper: mujoco.MjsBody, task: TaskSpec, ring_length: float, radius: float, outer: float) -> None:
    """What holds a ring-like piece at the object's tip: a rod, a cap 0.15
    from the tip and four struts at ``radius`` (at 45 degrees from the
    lateral direction) down to the piece, leaving the bore free for the post."""
    tip = arm.GRIPPER_LENGTH + task.object_length
    cage = PIECE_LENGTH
    _rod(gripper, task, task.object_length - cage)
    arm.object_geom(gripper, friction=task.friction, type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.005, outer, outer],
                    pos=[tip - cage + 0.005, 0, 0])
    strut = (cage - 0.01 - ring_length) / 2
    for k in range(4):
        angle = math.pi / 4 + k * math.pi / 2
        arm.object_geom(gripper, friction=task.friction, type=mujoco.mjtGeom.mjGEOM_BOX, size=[strut, 0.004, 0.004],
                        pos=[tip - ring_length - strut, radius * math.cos(angle), radius * math.sin(angle)],
                        quat=_axis_quat(angle))


def _add_object(gripper: mujoco.MjsBody, task: TaskSpec) -> None:
    """The held object, its axis along the gripper's +x from the grip point."""
    g0 = arm.GRIPPER_LENGTH
    L = task.object_length
    tip = g0 + L
    f = task.friction
    box = mujoco.mjtGeom.mjGEOM_BOX
    if task.object_shape == "cylinder":
        arm.object_geom(gripper, friction=f, type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[task.half_width, L / 2, 0],
                        pos=[g0 + L / 2, 0, 0], quat=_ALONG_AXIS)
    elif task.object_shape == "cross":
        a, b = task.half_width, task.thickness
        arm.object_geom(gripper, friction=f, type=box, size=[L / 2, a, b], pos=[g0 + L / 2, 0, 0])
        arm.object_geom(gripper, friction=f, type=box, size=[L / 2, b, a], pos=[g0 + L / 2, 0, 0])
    elif task.object_shape == "square":  # a square-section nail
        a = task.half_width
        arm.object_geom(gripper, friction=f, type=box, size=[L / 2, a, a], pos=[g0 + L / 2, 0, 0])
    elif task.object_shape == "square_tube":  # on a rod: opening half-size = post half-width + clearance
        rod = L - PIECE_LENGTH
        h = task.half_width + task.clearance
        wall = 0.01
        _rod(gripper, task, rod)
        cx = g0 + rod + 0.075
        arm.object_geom(gripper, friction=f, type=box, size=[0.005, h + wall, h + wall], pos=[g0 + rod + 0.005, 0, 0])
        for sy, sz in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            size = [0.075, wall / 2 if sy else h + wall, wall / 2 if sz else h + wall]
            arm.object_geom(gripper, friction=f, type=box, size=size,
                            pos=[cx, sy * (h + wall / 2), sz * (h + wall / 2)])
    elif task.object_shape == "ring":
        inner, width, length = task.half_width + task.clearance, 0.012, 0.03
        _ring(gripper, task, tip - length / 2, length / 2, inner, width, 16)
        _cage(gripper, task, length, inner + width / 2, inner + width)
    elif task.object_shape == "keyed_gear":
        inner, width, length = task.half_width + task.clearance, 0.015, 0.03
        slot = task.thickness + task.clearance  # the keyway's half-width
        _ring(gripper, task, tip - length / 2, length / 2, inner, width, 24, skip=math.radians(25))
        x = tip - length / 2
        outer = inner + width
        reach = outer * math.tan(math.radians(25))  # to the first segment kept on each side
        for side in (1, -1):  # the keyway's side walls, then its back wall
            arm.object_geom(gripper, friction=f, type=box, size=[length / 2, width / 2, (reach - slot) / 2],
                            pos=[x, inner + width / 2, side * (slot + reach) / 2])
        back = task.half_width + KEY_PROUD + task.clearance
        arm.object_geom(gripper, friction=f, type=box, size=[length / 2, (outer - back) / 2, slot],
                        pos=[x, (outer + back) / 2, 0])
        for k in range(24):  # the teeth, drawn only
            angle = 2 * math.pi * (k + 0.5) / 24
            arm.visual_geom(gripper, type=box, size=[length / 2, 0.004, 0.003],
                            pos=[x, (outer + 0.003) * math.cos(angle), (outer + 0.003) * math.sin(angle)],
                            quat=_axis_quat(angle))
        _cage(gripper, task, length, inner + width / 2, outer)
    elif task.object_shape == "recess_block":
        outer = task.half_width + task.clearance + 0.027
        length, recess = BLOCK_LENGTH, task.depth + 0.005
        h = task.half_width + task.clearance
        wall = outer - h
        _rod(gripper, task, L - length)
        solid = length - recess
        arm.object_geom(gripper, friction=f, type=box, size=[solid / 2, outer, outer], pos=[tip - length + solid / 2, 0, 0])
        x = tip - recess / 2
        for sy, sz in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            size = [recess / 2, wall / 2 if sy else h, wall / 2 if sz else h]
            if sy:
                size[2] = outer
            arm.object_geom(gripper, friction=f, type=box, size=size, pos=[x, sy * (h + wall / 2), sz * (h + wall / 2)])
    else:  # two_pin_plate: two pins 1 cm longer than the holes are deep, on a plate
        r, off = task.half_width, task.pin_offset
        pin = task.depth + 0.01
        for side in (1, -1):
            arm.object_geom(gripper, friction=f, type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[r, pin / 2, 0],
                            pos=[tip - pin / 2, side * off, 0], quat=_ALONG_AXIS)
        arm.object_geom(gripper, friction=f, type=box, size=[0.005, off + r + 0.015, r + 0.02],
                        pos=[tip - pin - 0.005, 0, 0])
        _rod(gripper, task, L - pin - 0.01)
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


def _round_wall(body: mujoco.MjsBody, task: TaskSpec, centre: tuple[float, float], radius: float, wall: float,
                floor: float, segments: int = 24) -> None:
    """The wall of a round hole of ``radius`` about ``centre`` (x, y in the
    fixture's frame) from ``floor`` up ``task.depth``: flat segments whose
    inner faces are tangent to the circle, overlapping so they leave no gaps."""
    K = segments
    width = 2 * radius * math.tan(math.pi / K) * 1.2
    for k in range(K):
        ang = 2 * math.pi * k / K
        d = radius + wall / 2
        arm.fixture_geom(body, friction=task.friction, type=mujoco.mjtGeom.mjGEOM_BOX,
                         size=[wall / 2, width / 2 + wall * math.tan(math.pi / K), task.depth / 2],
                         pos=[centre[0] + d * math.cos(ang), centre[1] + d * math.sin(ang), floor + task.depth / 2],
                         quat=_vertical_quat(ang))


def _add_fixture(spec: mujoco.MjSpec, task: TaskSpec) -> None:
    """The fixture as one static body whose origin is the centre of its base."""
    body = spec.worldbody.add_body(name="fixture", pos=[task.target_xy[0], task.target_xy[1], task.table_z])
    H = task.fixture_height
    c = task.clearance
    f = task.friction
    base = 0.12
    box = mujoco.mjtGeom.mjGEOM_BOX
    spec.worldbody.add_geom(type=box, size=[0.4, 0.4, 0.01],
                            pos=[task.target_xy[0], task.target_xy[1], task.table_z - 0.01], rgba=[0.5, 0.4, 0.3, 1],
                            contype=2, conaffinity=1)
    floor = H - task.depth
    zc = floor + task.depth / 2
    if task.fixture_shape in _POSTS:
        arm.fixture_geom(body, friction=f, type=box, size=[base, base, 0.005], pos=[0, 0, 0.005])
    if task.fixture_shape == "round_hole":
        arm.fixture_geom(body, friction=f, type=box, size=[base, base, floor / 2], pos=[0, 0, floor / 2])
        _round_wall(body, task, (0.0, 0.0), task.half_width + c, 0.03, floor)
    elif task.fixture_shape == "cross_hole":
        a, b = task.half_width + c, task.thickness + c
        Hh = a + 0.04
        arm.fixture_geom(body, friction=f, type=box, size=[Hh, Hh, floor / 2], pos=[0, 0, floor / 2])
        q = (Hh - b) / 2
        for sx in (1, -1):
            for sy in (1, -1):  # the four corner blocks between the arms
                arm.fixture_geom(body, friction=f, type=box, size=[q, q, task.depth / 2], pos=[sx * (b + q), sy * (b + q), zc])
        e = (Hh - a) / 2
        for sx, sy in ((1, 0), (-1, 0), (0, 1), (0, -1)):  # caps beyond the arm tips
            size = [e if sx else b, e if sy else b, task.depth / 2]
            arm.fixture_geom(body, friction=f, type=box, size=size, pos=[sx * (a + e), sy * (a + e), zc])
    elif task.fixture_shape == "square_hole":  # a bench with a square hole, its rim chamfered at 45 degrees
        a = task.half_width + c
        Hh = a + 0.04
        ch = task.chamfer
        arm.fixture_geom(body, friction=f, type=box, size=[Hh, Hh, floor / 2], pos=[0, 0, floor / 2])
        e = (Hh - a) / 2
        wall = (task.depth - ch) / 2  # the walls stop where the chamfer begins
        for side in (1, -1):
            arm.fixture_geom(body, friction=f, type=box, size=[e, Hh, wall], pos=[side * (a + e), 0, floor + wall])
            arm.fixture_geom(body, friction=f, type=box, size=[a, e, wall], pos=[0, side * (a + e), floor + wall])
            if ch > 0:  # above them: the rim beyond the chamfer, and the chamfer as a box turned 45 degrees
                r = (Hh - a - ch) / 2
                arm.fixture_geom(body, friction=f, type=box, size=[r, Hh, ch / 2], pos=[side * (Hh - r), 0, H - ch / 2])
                arm.fixture_geom(body, friction=f, type=box, size=[a + ch, r, ch / 2], pos=[0, side * (Hh - r), H - ch / 2])
                h = ch / math.sqrt(2)
                turn = math.cos(math.pi / 8), math.sin(math.pi / 8)
                arm.fixture_geom(body, friction=f, type=box, size=[h, a + ch, h], pos=[side * (a + ch), 0, H - ch],
                                 quat=[turn[0], 0, turn[1], 0])
                arm.fixture_geom(body, friction=f, type=box, size=[a + ch, h, h], pos=[0, side * (a + ch), H - ch],
                                 quat=[turn[0], turn[1], 0, 0])
    elif task.fixture_shape == "two_hole_block":
        r, off, wall = task.half_width + c, task.pin_offset, 0.02
        inner = r + wall / 2  # the top's slabs reach in to the middle of each hole's round wall
        X, Y = r + wall + 0.02, off + r + wall + 0.02
        arm.fixture_geom(body, friction=f, type=box, size=[X, Y, floor / 2], pos=[0, 0, floor / 2])
        q = (inner - r) / 2  # boxes in the corners between a round wall and its slabs, from |x|, |y| >= r
        for side in (1, -1):
            arm.fixture_geom(body, friction=f, type=box, size=[(X - inner) / 2, Y, task.depth / 2],
                             pos=[side * (inner + X) / 2, 0, zc])
            arm.fixture_geom(body, friction=f, type=box, size=[inner, (Y - off - inner) / 2, task.depth / 2],
                             pos=[0, side * (off + inner + Y) / 2, zc])
            _round_wall(body, task, (0.0, side * off), r, wall, floor, 16)
            for cx, cy in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
                arm.fixture_geom(body, friction=f, type=box, size=[q, q, task.depth / 2],
                                 pos=[cx * (r + q), side * off + cy * (r + q), zc])
        if off > inner:
            arm.fixture_geom(body, friction=f, type=box, size=[inner, off - inner, task.depth / 2], pos=[0, 0, zc])
    elif task.fixture_shape == "cylinder_post":
        arm.fixture_geom(body, friction=f, type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[task.half_width, H / 2, 0],
                         pos=[0, 0, H / 2])
    elif task.fixture_shape == "square_post":
        s = task.half_width
        arm.fixture_geom(body, friction=f, type=box, size=[s, s, H / 2], pos=[0, 0, H / 2])
    elif task.fixture_shape in ("rounded_peg", "keyed_shaft"):  # a cylinder with a hemispherical top
        r = task.half_width
        arm.fixture_geom(body, friction=f, type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[r, (H - 2 * r) / 2, 0],
                         pos=[0, 0, H / 2])
        if task.fixture_shape == "keyed_shaft":
            # The key along the shaft at +y, KEY_PROUD proud and 3 mm sunk
            # in, ending KEY_SHORT below the top: the bore centres on the
            # round shaft before its keyway must meet the key.
            length = H - KEY_SHORT
            arm.fixture_geom(body, friction=f, type=box, size=[task.thickness, (KEY_PROUD + 0.003) / 2, length / 2],
                             pos=[0, r + (KEY_PROUD - 0.003) / 2, length / 2])
    else:  # stud_block: a block with a square stud, as tall as depth, on top
        s = task.half_width
        outer = s + c + 0.027
        arm.fixture_geom(body, friction=f, type=box, size=[outer, outer, floor / 2], pos=[0, 0, floor / 2])
        arm.fixture_geom(body, friction=f, type=box, size=[s, s, task.depth / 2], pos=[0, 0, zc])


def _add_payload(gripper: mujoco.MjsBody, task: TaskSpec) -> None:
    """The object's own mass, rigidly fixed to the gripper at the middle of
    the object (a uniform rod of its length), and gravity on: the links are
    compensated, so only the payload's weight acts."""
    m, L = task.object_mass, task.object_length
    body = gripper.add_body(name="payload", pos=[arm.GRIPPER_LENGTH + L / 2, 0, 0])
    body.mass = m
    body.explicitinertial = True
    across = m * (L * L / 12 + task.half_width ** 2 / 4)
    body.inertia = [m * task.half_width ** 2 / 2, across, across]


def _add_cable(spec: mujoco.MjSpec, gripper: mujoco.MjsBody, task: TaskSpec) -> None:
    """The task's cable (``TaskSpec.cable_tension``): a spatial tendon from
    the grip point to the anchor, a spring of rest length 0 whose stiffness
    gives ``cable_tension`` at the seated pose (the grip point the object's
    length above its seated tip). A passive force of the model: MuJoCo adds
    it at every physics step, in the environment and in the oracle's
    rollouts alike; the cable does not collide."""
    import numpy as np

    x, y = task.target_xy
    anchor = np.array([x, y, task.table_z]) + np.array(task.cable_anchor)
    grip = np.array([x, y, task.seated_tip_height() + task.object_length])
    length = float(np.linalg.norm(anchor - grip))
    gripper.add_site(name="cable_clip", pos=[arm.GRIPPER_LENGTH, 0, 0], size=[0.004, 0, 0])
    spec.worldbody.add_site(name="cable_anchor", pos=anchor.tolist(), size=[0.01, 0, 0])
    cable = spec.add_tendon(name="cable", rgba=[0.1, 0.1, 0.1, 1], width=0.003)
    cable.stiffness = [task.cable_tension / length, 0.0, 0.0]  # the linear term first (MuJoCo 4)
    cable.springlength = [0.0, 0.0]
    cable.wrap_site("cable_clip")
    cable.wrap_site("cable_anchor")


def _mount(spec: mujoco.MjSpec, robot: RobotInfo) -> mujoco.MjsBody:
    """A body on the robot's site whose +x is the site's +z (out of the
    flange), its origin ``GRIPPER_LENGTH`` behind the site, so that the
    object built along the arm's gripper x starts at the site. The site's
    place and orientation in its body are the ones MuJoCo compiles (however
    the file gives them: ``quat``, ``euler``, ``axisangle``, ``xyaxes``,
    ``zaxis`` or ``fromto``, in the file's angle unit, inside a ``frame``
    or a default class)."""
    import numpy as np

    site = spec.site(robot.site)
    m = spec.compile()  # compiling leaves the spec as it was
    k = m.site(robot.site).id
    site_quat = np.array(m.site_quat[k], dtype=float)
    turn = np.array([math.cos(-math.pi / 4), 0.0, math.sin(-math.pi / 4), 0.0])  # x onto z: -90 degrees about y
    quat = np.zeros(4)
    mujoco.mju_mulQuat(quat, site_quat, turn)
    axis = np.zeros(3)
    mujoco.mju_rotVecQuat(axis, np.array([1.0, 0.0, 0.0]), quat)
    pos = np.array(m.site_pos[k], dtype=float) - arm.GRIPPER_LENGTH * axis
    return site.parent.add_body(name="mount", pos=pos.tolist(), quat=quat.tolist())


def _robot_spec(robot: RobotInfo) -> mujoco.MjSpec:
    """The robot's model as it ships (inertias, actuators, limits, gravity,
    physics step, its angle unit), its own geoms drawn only: as on the
    package's arm, only the held object and the fixture collide (its
    explicit contact pairs are dropped too). Its own sensors are dropped:
    the state is read from the simulator, and the point sensors added here
    must be the whole of ``sensordata``. Every orientation the package adds
    is a quaternion, so the file's angle unit (MuJoCo's default is degrees)
    applies to its own angles only."""
    spec = robot_mjspec(robot.spec)
    spec.compiler.fusestatic = False  # the fixture is a static body of its own
    for element in [*spec.sensors, *spec.pairs]:  # (explicit contact pairs would make its geoms collide)
        spec.delete(element)
    for geom in spec.geoms:
        geom.contype = 0
        geom.conaffinity = 0
    if not spec.lights:
        spec.worldbody.add_light(pos=[0.5, 0, 1.5], dir=[0, 0, -1])
    return spec


def build(task: TaskSpec, robot: RobotInfo | None = None) -> arm.BuiltModel:
    """Compiles the arm (or ``robot``, from its robot file) holding
    ``task``'s object above its fixture. On a robot the object is mounted
    at its site, along the site's z, and gravity is as the model ships it
    (the package's own arm is counterbalanced: gravity acts only on a
    payload)."""
    if robot is None:
        spec = arm.new_spec()
        gripper = arm.add_arm(spec)
    else:
        spec = _robot_spec(robot)
        gripper = _mount(spec, robot)
    _add_object(gripper, task)
    if task.object_mass > 0:
        _add_payload(gripper, task)
        if robot is None:
            spec.option.gravity = [0.0, 0.0, -arm.GRAVITY]
    if task.cable_tension > 0:
        _add_cable(spec, gripper, task)
    _add_fixture(spec, task)
    _add_point_sensors(spec)
    try:
        if robot is not None:
            return arm.compile_model(spec, robot.joints)
        return arm.compile_model(spec)
    except ValueError as err:  # a geometry the spec's checks let through: name the task, not a geom id
        raise ValueError(f"task {task.name}: MuJoCo cannot build its geometry ({str(err).splitlines()[0]}); check "
                         "the shape's dimensions") from None

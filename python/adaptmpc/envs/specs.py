"""What defines a task, without the simulator: :class:`TaskSpec`, the four
contact-rich tasks of the paper's simulated suite (``TASKS``), six more
modelled on its physical robot's tasks (``NEW_TASKS``), all of them in
``TASKS_SPECS``, and where the end-effector points sit when the object is
seated. Importing this module imports NumPy only;
:mod:`adaptmpc.envs.geometry` turns a spec into a MuJoCo model.

Geometry (metres). Every task has at most 3 mm clearance per side. The
paper's simulated suite:

* ``insert-cylinder``: peg radius 0.028, length 0.30, into a round hole of
  radius 0.031 and depth 0.10 (the hole wall is 24 flat segments whose inner
  faces are tangent to the 0.031 circle).
* ``insert-cross``: a cross-shaped peg (arms 0.056 across, 0.02 thick, length
  0.30) into a matching cross-shaped hole with 3 mm clearance, depth 0.10.
* ``stack-cylinder``: a piece with a square opening (inner half-size 0.031,
  walls 0.01, length 0.15) on a 0.10 m rod, slid down over a cylindrical
  post of radius 0.028 and height 0.20;
* ``stack-square``: the same piece over a square post of half-size 0.028.

Modelled on the paper's physical tasks (its Tables II and III):

* ``nail-bench``: a square-section nail (half-size 0.015, length 0.25) into
  a square hole of a bench (half-size 0.018, depth 0.08, bench 0.10 high,
  a 1 cm lead-in chamfer at 45 degrees on the rim);
  ``nail-bench-friction``: the same with sliding friction 0.6 instead of 0.2
  (without the chamfer the oracle's nail sticks on the rim it lands on: 2 of
  8 development episodes at 0.6, 5 of 8 at 0.4; with it 8 of 8).
* ``ring-peg``: a ring (16 flat segments, inner radius 0.028, 0.012 wide,
  0.03 along its axis, held by four struts of a 0.15 m cage) lowered 0.08
  over a peg of radius 0.025 and height 0.16 with a hemispherical top.
* ``block-stack``: a block (half-size 0.05, 0.06 along the axis) with a
  square recess (half-size 0.023, 0.03 deep) placed onto a block with a
  matching stud (half-size 0.02, 0.025 high) on a 0.10 m block.
* ``gear-shaft``: a gear (bore radius 0.023 of 24 segments, 0.015 wide,
  0.03 along its axis, with a keyway 0.014 wide reaching 0.032 from the
  axis; visual teeth) slid 0.08 down a shaft of radius 0.02 and height 0.15
  with a rounded end that carries a key 0.008 wide standing 0.009 proud and
  ending 0.03 below the top (the bore centres on the round shaft first): the
  gear goes on only within about 7 degrees of the key's orientation about
  the axis, wherever the clearance lets it shift.
* ``two-pin-part``: a plate with two pins (radius 0.012, 0.06 long, 0.08
  apart) into two round holes (radius 0.015, depth 0.05; 16 segments each,
  the block's top filled around them) of a block: the pose is fully
  constrained.

A new task is a new ``TaskSpec`` (see docs/tasks.md), in Python or in a TOML
file (:mod:`adaptmpc.envs.taskfile`): choose ``kind``, ``object_shape`` and
``fixture_shape`` from the shapes below (an object that goes into a hole for
``insert``, over a post for ``stack``), the dimensions, the friction, and
where the fixture stands.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import re
from dataclasses import dataclass
from typing import Any

import numpy as np

from adaptmpc._checks import real

OBJECT_SHAPES = ("cylinder", "cross", "square_tube", "square", "ring", "recess_block", "keyed_gear", "two_pin_plate")
_POSITIVE = ("half_width", "object_length", "depth", "fixture_height", "thickness", "start_height",
             "success_threshold")
MAX_LENGTH = 1.0
# and at least MIN_LENGTH: a part a tenth of a millimetre across is below what
# the simulator's contacts resolve (and a subnormal size is a typo).
MIN_LENGTH = 1e-4
MIN_CLEARANCE = 1e-5
# The geometry's version of each shape whose MuJoCo model was corrected after
# its first release (1 when absent); task fingerprints include it, so that
# records of the old geometry are not resumed as the new one's.
SHAPE_VERSIONS: dict[str, int] = {"keyed_gear": 2, "keyed_shaft": 2, "two_hole_block": 2}
# The length along the axis of a piece that goes over a post (the square
# tube, the ring or gear with its cage), and of the block with a recess.
PIECE_LENGTH = 0.15
BLOCK_LENGTH = 0.06
# How far a keyed shaft's key stands proud: three times the largest
# clearance, so that a gear shifted sideways by its clearance still meets the
# key when turned (at twice the clearance it could turn over it).
KEY_PROUD = 0.009
# How far below the shaft's top the key ends.
KEY_SHORT = 0.03
# A cable's anchor is at least this far (m) from the seated grip point: its
# pull (a zero-length spring) then changes by a few per cent over a task.
MIN_CABLE = 0.5
# Task names go into file names and records; these words mean something else
# where a task name is expected (the free-motion data, the command line's
# task sets, the prior trained on every task).
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")
RESERVED_NAMES = ("all", "free", "new", "none")
# Which objects and fixtures each kind pairs: into a hole, or over a post.
KIND_SHAPES: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "insert": (("cylinder", "cross", "square", "two_pin_plate"),
               ("round_hole", "cross_hole", "square_hole", "two_hole_block")),
    "stack": (("square_tube", "ring", "recess_block", "keyed_gear"),
              ("cylinder_post", "square_post", "rounded_peg", "stud_block", "keyed_shaft")),
}
# The fixtures each object fits (its half_width sized for that fixture, at a
# clearance of at most 3 mm): a round peg over a square opening's post is
# fine, a square nail in a round hole is not.
FITS: dict[str, tuple[str, ...]] = {
    "cylinder": ("round_hole",), "cross": ("cross_hole",), "square": ("square_hole",),
    "two_pin_plate": ("two_hole_block",),
    "square_tube": ("cylinder_post", "square_post", "rounded_peg"),
    "ring": ("cylinder_post", "rounded_peg"), "keyed_gear": ("keyed_shaft", "cylinder_post", "rounded_peg"),
    "recess_block": ("stud_block",),
}
FIXTURE_SHAPES = ("round_hole", "cross_hole", "cylinder_post", "square_post", "square_hole", "rounded_peg",
                  "stud_block", "keyed_shaft", "two_hole_block")


_real = functools.partial(real, finite=True)  # the fields are finite real numbers


def _point(name: str, value: object, size: int, what: str, within: str) -> tuple[float, ...]:
    """A point field of ``size`` coordinates as a tuple of floats, one form
    that is hashable and comparable; each coordinate at most 2 m (``within``
    says from what)."""
    if not isinstance(value, (tuple, list)) or len(value) != size:
        raise TypeError(f"{name} must be {what}, got {value!r}")
    for v in value:
        if abs(_real(name, v)) > 2.0:
            raise ValueError(f"{name} must {within}, got {value!r}")
    return tuple(float(v) for v in value)


@dataclass(frozen=True)
class TaskSpec:
    """Everything that defines a task.

    Attributes:
        name: registry name.
        kind: "insert" (object into a hole) or "stack" (piece over a post).
        object_shape, fixture_shape: one of OBJECT_SHAPES, FIXTURE_SHAPES.
        half_width: peg radius / cross arm half-length / post radius or half-size.
        thickness: half-thickness of the cross arms (cross shapes), the
            key's half-width (keyed gear and shaft).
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
        friction: sliding friction coefficient of the object-fixture contact
            (the arm's other contact parameters are fixed, see
            :mod:`adaptmpc.envs.arm`).
        pin_offset: the two pins' (and holes') distance from the axis, along
            the object's lateral direction (two-pin shapes only).
        chamfer: width of a 45-degree lead-in at the hole's rim (square
            holes only; 0: a sharp edge).
        object_mass: the held object's own mass (kg; 0: massless, as in
            the paper's four tasks). Its weight then acts on the arm, whose
            links stay gravity-compensated (the PR2's counterbalance): an
            unknown payload, which no prior trained on massless objects
            knows.
        approach_height: a pre-insertion pose (m; 0: none, the paper's
            tasks). When above 0, the controllers of
            :mod:`adaptmpc.experiments.methods` first aim the points this far
            above their targets; once every point is within
            ``approach_tolerance`` of its target in x and y, the aim descends
            to the targets at ``approach_speed`` (the phase does not
            return). On a stiff position-servo robot the object otherwise
            meets the fixture's top before it is lined up, and friction
            holds it there (docs/notebook.md, 2026-12-17).
        approach_tolerance: how closely (m, in x and y) the points must be
            lined up before the descent; within the clearance, so that the
            object does not land on the rim.
        approach_speed: how fast (m/s) the aim descends from the approach
            pose to the targets. A plan aimed at once at targets 12 cm below
            trades the few millimetres of lateral error, small beside the
            vertical one in its cost, for speed, and the object meets the
            rim; an aim a few millimetres below the object keeps the lateral
            error the larger part of the cost all the way down. Both
            (``approach_tolerance`` too) other than their defaults only with
            an ``approach_height`` above 0: without it they would do nothing.
        cable_tension: a cable pulling on the tool (N at the seated pose;
            0: none): a hose or power cable clipped at the grip point and run
            to a spring balancer at ``cable_anchor``, its pull along the
            cable. It is a zero-length spring (stiffness ``cable_tension``
            over the cable's seated length), so the pull changes by a few per
            cent over the task's motion, and it is part of the MuJoCo model:
            the oracle knows it, no prior does.
        cable_anchor: where the cable's balancer is (m, x y z), from the
            fixture's nominal centre on the table (so it moves with the
            robot file's workspace): above the table, at least 0.5 m from
            the seated grip point. The default, 1 m to the side and 0.3 m
            above the table (a little below the grip point), pulls the tool
            sideways, across the direction of insertion.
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
    friction: float = 0.2
    pin_offset: float = 0.04
    chamfer: float = 0.0
    object_mass: float = 0.0
    approach_height: float = 0.0
    approach_tolerance: float = 0.002
    approach_speed: float = 0.04
    cable_tension: float = 0.0
    cable_anchor: tuple[float, float, float] = (0.0, 1.0, 0.3)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise TypeError(f"name must be a non-empty string, got {self.name!r}")
        if (not _NAME.fullmatch(self.name) or len(self.name) > 64 or self.name.lower() in RESERVED_NAMES
                or self.name.lower().endswith(".toml")):
            raise ValueError(f"name must be up to 64 letters, digits, '-', '_' or '.' (starting with a letter or "
                             f"digit, not ending in .toml) and none of {', '.join(RESERVED_NAMES)}, got {self.name!r}")
        if self.kind not in ("insert", "stack"):
            raise ValueError(f"kind must be 'insert' or 'stack', got {self.kind!r}")
        if self.object_shape not in OBJECT_SHAPES:
            raise ValueError(f"object_shape must be one of {OBJECT_SHAPES}, got {self.object_shape!r}")
        if self.fixture_shape not in FIXTURE_SHAPES:
            raise ValueError(f"fixture_shape must be one of {FIXTURE_SHAPES}, got {self.fixture_shape!r}")
        objects, fixtures = KIND_SHAPES[self.kind]
        if self.object_shape not in objects or self.fixture_shape not in fixtures:
            raise ValueError(f"kind {self.kind!r} pairs object_shape in {objects} with fixture_shape in {fixtures}, "
                             f"got {self.object_shape!r} and {self.fixture_shape!r}")
        if self.fixture_shape not in FITS[self.object_shape]:
            raise ValueError(f"object_shape {self.object_shape!r} fits fixture_shape in {FITS[self.object_shape]}, "
                             f"got {self.fixture_shape!r}")
        # Every number checked and stored as a finite float (a NumPy float32
        # would compare equal to a registered task's value and build another
        # geometry); the ranges below read them as stored.
        for f in dataclasses.fields(self):
            if f.type in ("float", float):
                object.__setattr__(self, f.name, _real(f.name, getattr(self, f.name)))
        # Lengths in metres, at most MAX_LENGTH (the arm reaches about a metre:
        # a larger value is most likely millimetres).
        for name in _POSITIVE:
            if not MIN_LENGTH <= getattr(self, name) <= MAX_LENGTH:
                raise ValueError(f"{name} must be in [{MIN_LENGTH:g}, {MAX_LENGTH:g}] m, got {getattr(self, name)!r}")
        if not 0 <= self.target_range <= MAX_LENGTH:
            raise ValueError(f"target_range must be in [0, {MAX_LENGTH:g}] m, got {self.target_range!r}")
        if not 0 <= self.joint_noise <= math.pi:
            raise ValueError(f"joint_noise must be in [0, pi] rad, got {self.joint_noise!r}")
        if abs(self.table_z) > 2.0:
            raise ValueError(f"table_z must be within 2 m of the shoulder, got {self.table_z!r}")
        if not 0 < self.friction <= 2.0:
            raise ValueError(f"friction must be in (0, 2], got {self.friction!r}")
        if not 0 < self.pin_offset <= 0.2:
            raise ValueError(f"pin_offset must be in (0, 0.2] m, got {self.pin_offset!r}")
        if not 0 <= self.chamfer <= min(0.02, self.depth / 2) or 0 < self.chamfer < MIN_LENGTH:
            raise ValueError(f"chamfer must be 0 or in [{MIN_LENGTH:g}, min(0.02, depth / 2)] m, got {self.chamfer!r}")
        if not 0 <= self.object_mass <= 5.0:
            raise ValueError(f"object_mass must be in [0, 5] kg, got {self.object_mass!r}")
        if not 0 <= self.approach_height <= 0.3:
            raise ValueError(f"approach_height must be in [0, 0.3] m (0: no approach), got {self.approach_height!r}")
        if not MIN_LENGTH <= self.approach_tolerance <= 0.02:
            raise ValueError(f"approach_tolerance must be in [{MIN_LENGTH:g}, 0.02] m, got {self.approach_tolerance!r}")
        if not 0.001 <= self.approach_speed <= 1.0:
            raise ValueError(f"approach_speed must be in [0.001, 1] m/s, got {self.approach_speed!r}")
        defaults = {f.name: f.default for f in dataclasses.fields(self)}
        if self.approach_height == 0 and (self.approach_tolerance != defaults["approach_tolerance"]
                                          or self.approach_speed != defaults["approach_speed"]):
            raise ValueError("approach_tolerance and approach_speed are for an approach: give approach_height > 0 "
                             f"too, got approach_height 0 with approach_tolerance {self.approach_tolerance!r} and "
                             f"approach_speed {self.approach_speed!r}")
        if not 0 <= self.cable_tension <= 100.0:
            raise ValueError(f"cable_tension must be in [0, 100] N (0: no cable), got {self.cable_tension!r}")
        anchor = _point("cable_anchor", self.cable_anchor, 3, "a point (x, y, z) in metres",
                        "have each coordinate within 2 m of the fixture")
        object.__setattr__(self, "cable_anchor", anchor)
        if self.chamfer > 0 and self.fixture_shape != "square_hole":
            raise ValueError(f"chamfer is for fixture_shape 'square_hole' only, got {self.fixture_shape!r}")
        if self.object_shape == "two_pin_plate" and self.pin_offset < self.half_width + self.clearance + 0.012:
            raise ValueError(f"pin_offset ({self.pin_offset}) must leave at least 12 mm of wall between the two "
                             f"holes of radius half_width + clearance = {self.half_width + self.clearance:g}")
        xy = _point("target_xy", self.target_xy, 2, "a pair (x, y) of metres", "be within 2 m of the shoulder")
        object.__setattr__(self, "target_xy", xy)
        if not MIN_CLEARANCE <= self.clearance <= 0.003:
            raise ValueError(f"clearance must be in [{MIN_CLEARANCE:g}, 0.003] m, got {self.clearance}")
        if self.depth > self.fixture_height:
            raise ValueError("depth must not exceed fixture_height")
        self._check_shape_sizes()
        if self.cable_anchor[2] < 0:
            raise ValueError(f"cable_anchor must be above the table (z >= 0), got {self.cable_anchor!r}")
        grip = self.seated_tip_height() - self.table_z + self.object_length  # the grip point's height, seated
        if math.dist(self.cable_anchor, (0.0, 0.0, grip)) < MIN_CABLE:
            raise ValueError(f"cable_anchor must be at least {MIN_CABLE:g} m from the seated grip point (0, 0, "
                             f"{grip:.3g}) (nearer, the pull would change by more than a few per cent over the "
                             f"task's motion), got {self.cable_anchor!r}")
        if self.success_threshold >= self.start_height:
            raise ValueError(f"success_threshold ({self.success_threshold}) must be below start_height "
                             f"({self.start_height}): the start pose would count as seated")

    def _check_shape_sizes(self) -> None:
        """The sizes each shape's parts derive from the fields must be
        positive, and a post must fit the piece's open length (see
        :mod:`adaptmpc.envs.geometry`); a ValueError names the fields."""
        floor = self.fixture_shape in ("round_hole", "cross_hole", "square_hole", "two_hole_block", "stud_block")
        if floor and self.depth >= self.fixture_height:
            raise ValueError(f"depth ({self.depth}) must be below fixture_height ({self.fixture_height}): the "
                             f"{self.fixture_shape} needs a floor")
        if "cross" in (self.object_shape, self.fixture_shape.split("_")[0]) and self.thickness >= self.half_width:
            raise ValueError(f"thickness ({self.thickness}) must be below half_width ({self.half_width}) for a cross")
        if self.fixture_shape == "two_hole_block" and self.half_width + self.clearance > 0.025:
            raise ValueError(f"half_width + clearance ({self.half_width + self.clearance:g}) must be at most 0.025 m "
                             "for the two-hole block (its top is filled around holes up to that radius)")
        if self.object_shape in ("square_tube", "ring", "keyed_gear"):
            if self.object_length <= PIECE_LENGTH + 0.01:
                raise ValueError(f"object_length ({self.object_length}) must exceed {PIECE_LENGTH + 0.01:g} m: the "
                                 f"{self.object_shape} and what holds it take {PIECE_LENGTH:g} m, and a rod leads to it")
            if self.depth >= PIECE_LENGTH - 0.01:
                raise ValueError(f"depth ({self.depth}) must be below {PIECE_LENGTH - 0.01:g} m, the "
                                 f"{self.object_shape}'s open length")
        if self.object_shape == "recess_block":
            if self.depth >= BLOCK_LENGTH - 0.005 - 0.005:
                raise ValueError(f"depth ({self.depth}) must be below {BLOCK_LENGTH - 0.01:g} m: the block is "
                                 f"{BLOCK_LENGTH:g} m long and its recess 5 mm deeper than depth")
            if self.object_length <= BLOCK_LENGTH + 0.01:
                raise ValueError(f"object_length ({self.object_length}) must exceed {BLOCK_LENGTH + 0.01:g} m: the "
                                 f"block is {BLOCK_LENGTH:g} m long, and a rod leads to it")
        if self.object_shape == "two_pin_plate" and self.object_length <= self.depth + 0.03:
            raise ValueError(f"object_length ({self.object_length}) must exceed depth + 0.03 m: the pins are "
                             "1 cm longer than depth, on a 1 cm plate, on a rod")
        if self.fixture_shape == "keyed_shaft" and self.depth <= KEY_SHORT:
            raise ValueError(f"depth ({self.depth}) must exceed {KEY_SHORT:g} m: the key ends {KEY_SHORT:g} m below "
                             "the shaft's top")
        if self.fixture_shape in ("rounded_peg", "keyed_shaft") and self.fixture_height <= 2 * self.half_width:
            raise ValueError(f"fixture_height ({self.fixture_height}) must exceed twice half_width "
                             f"({self.half_width}): the {self.fixture_shape}'s rounded top is a hemisphere")
        if self.object_shape == "keyed_gear" or self.fixture_shape == "keyed_shaft":
            reach = (self.half_width + self.clearance + 0.015) * math.tan(math.radians(25))
            if not 0 < self.thickness < min(self.half_width, reach - self.clearance):
                raise ValueError(f"thickness (the key's half-width, {self.thickness}) must be in (0, "
                                 f"{min(self.half_width, reach - self.clearance):.4f}) m for this bore")

    def replace(self, **changes: Any) -> TaskSpec:
        """A copy with the given fields changed (validated like a new spec)."""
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
# The paper's simulated suite, in the order of every table.
TASKS: tuple[str, ...] = tuple(TASKS_SPECS)

_NAIL = TaskSpec(
    name="nail-bench", kind="insert", object_shape="square", fixture_shape="square_hole",
    half_width=0.015, object_length=0.25, clearance=0.003, depth=0.08, fixture_height=0.10, chamfer=0.01,
)
TASKS_SPECS.update({
    "nail-bench": _NAIL,
    # the paper's harder variant: the same bench, three times the friction
    "nail-bench-friction": _NAIL.replace(name="nail-bench-friction", friction=0.6),
    "ring-peg": TaskSpec(
        name="ring-peg", kind="stack", object_shape="ring", fixture_shape="rounded_peg",
        half_width=0.025, object_length=0.25, clearance=0.003, depth=0.08, fixture_height=0.16,
    ),
    "block-stack": TaskSpec(
        name="block-stack", kind="stack", object_shape="recess_block", fixture_shape="stud_block",
        half_width=0.02, object_length=0.25, clearance=0.003, depth=0.025, fixture_height=0.125,
    ),
    "gear-shaft": TaskSpec(
        name="gear-shaft", kind="stack", object_shape="keyed_gear", fixture_shape="keyed_shaft",
        half_width=0.02, thickness=0.004, object_length=0.25, clearance=0.003, depth=0.08, fixture_height=0.15,
    ),
    "two-pin-part": TaskSpec(
        name="two-pin-part", kind="insert", object_shape="two_pin_plate", fixture_shape="two_hole_block",
        half_width=0.012, object_length=0.25, clearance=0.003, depth=0.05, fixture_height=0.10, pin_offset=0.04,
    ),
})
# The tasks modelled on the paper's physical robot (Tables II and III), in
# the order of their table; no shipped prior was trained on them.
NEW_TASKS: tuple[str, ...] = tuple(name for name in TASKS_SPECS if name not in TASKS)


def seated_points(task: TaskSpec, fixture_xy: np.ndarray) -> np.ndarray:
    """(3, 3) world positions of the three points when the object is seated
    on a fixture centred at ``fixture_xy``: axis vertical, pointing down, the
    object's lateral direction along world +y."""
    tip = np.array([fixture_xy[0], fixture_xy[1], task.seated_tip_height()])
    axis = tip + np.array([0.0, 0.0, 0.15])
    side = axis + np.array([0.0, 0.05, 0.0])
    return np.stack([tip, axis, side])

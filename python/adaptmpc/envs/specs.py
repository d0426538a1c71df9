"""What defines a task, without the simulator: :class:`TaskSpec`, the four
contact-rich tasks of the paper (``TASKS_SPECS``, ``TASKS``) and where the
end-effector points sit when the object is seated. Importing this module
imports NumPy only; :mod:`adaptmpc.envs.geometry` turns a spec into a MuJoCo
model.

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
from typing import Any

import numpy as np

OBJECT_SHAPES = ("cylinder", "cross", "square_tube")
_POSITIVE = ("half_width", "object_length", "depth", "fixture_height", "thickness", "start_height",
             "success_threshold")
MAX_LENGTH = 1.0
FIXTURE_SHAPES = ("round_hole", "cross_hole", "cylinder_post", "square_post")


def _real(name: str, value: object) -> float:
    """A finite real number (not a bool), or a TypeError/ValueError naming the field."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__}")
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return float(value)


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
        if not isinstance(self.name, str) or not self.name:
            raise TypeError(f"name must be a non-empty string, got {self.name!r}")
        if self.kind not in ("insert", "stack"):
            raise ValueError(f"kind must be 'insert' or 'stack', got {self.kind!r}")
        if self.object_shape not in OBJECT_SHAPES:
            raise ValueError(f"object_shape must be one of {OBJECT_SHAPES}, got {self.object_shape!r}")
        if self.fixture_shape not in FIXTURE_SHAPES:
            raise ValueError(f"fixture_shape must be one of {FIXTURE_SHAPES}, got {self.fixture_shape!r}")
        # Lengths in metres, at most MAX_LENGTH (the arm reaches about a metre:
        # a larger value is most likely millimetres).
        for name in _POSITIVE:
            if not 0 < _real(name, getattr(self, name)) <= MAX_LENGTH:
                raise ValueError(f"{name} must be in (0, {MAX_LENGTH:g}] m, got {getattr(self, name)!r}")
        if not 0 <= _real("target_range", self.target_range) <= MAX_LENGTH:
            raise ValueError(f"target_range must be in [0, {MAX_LENGTH:g}] m, got {self.target_range!r}")
        if not 0 <= _real("joint_noise", self.joint_noise) <= math.pi:
            raise ValueError(f"joint_noise must be in [0, pi] rad, got {self.joint_noise!r}")
        if abs(_real("table_z", self.table_z)) > 2.0:
            raise ValueError(f"table_z must be within 2 m of the shoulder, got {self.table_z!r}")
        _real("clearance", self.clearance)
        xy = self.target_xy
        if not isinstance(xy, (tuple, list)) or len(xy) != 2:
            raise TypeError(f"target_xy must be a pair (x, y) of metres, got {xy!r}")
        for v in xy:
            if abs(_real("target_xy", v)) > 2.0:
                raise ValueError(f"target_xy must be within 2 m of the shoulder, got {xy!r}")
        if not 0 < self.clearance <= 0.003:
            raise ValueError(f"clearance must be in (0, 0.003] m, got {self.clearance}")
        if self.depth > self.fixture_height:
            raise ValueError("depth must not exceed fixture_height")
        if self.success_threshold >= self.start_height:
            raise ValueError(f"success_threshold ({self.success_threshold}) must be below start_height "
                             f"({self.start_height}): the start pose would count as seated")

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
# The task names in the suite's order (the order of every table).
TASKS: tuple[str, ...] = tuple(TASKS_SPECS)


def seated_points(task: TaskSpec, fixture_xy: np.ndarray) -> np.ndarray:
    """(3, 3) world positions of the three points when the object is seated
    on a fixture centred at ``fixture_xy``: axis vertical, pointing down, the
    object's lateral direction along world +y."""
    tip = np.array([fixture_xy[0], fixture_xy[1], task.seated_tip_height()])
    axis = tip + np.array([0.0, 0.0, 0.15])
    side = axis + np.array([0.0, 0.05, 0.0])
    return np.stack([tip, axis, side])

"""The simulated 7-DoF arm: a PR2-like right arm written with ``mujoco.MjSpec``,
holding a task object rigidly in its gripper, above a task fixture.

Facts taken from the PR2 model used in earlier open-source work: joint
order, ranges, damping and armature; upper arm 0.4 m, forearm 0.321 m; no gravity (the PR2 counterbalances its arm); physics step 0.01 s
with 5 steps per 20 Hz control step. Our own choices, documented here:

* Link masses (kg): shoulder pan 5.0, shoulder lift 2.0, upper arm 3.0,
  elbow 1.5, forearm 1.5, wrist 0.5, gripper with object 0.5 (about the
  PR2's arm without its counterweights). Gravity is off, as the PR2's
  counterbalance cancels it on the arm; a task whose object has a mass of
  its own (``TaskSpec.object_mass``) turns gravity on, with the links
  compensated (``gravcomp``), so that only the payload's weight acts.
* Torque limits (N m): 30, 30, 30, 30, 10, 10, 10 for the seven joints, after
  the PR2's effort limits; the actuators are motors with ``ctrlrange`` at
  these limits, so MuJoCo itself clips the torques.
* Only the held object and the fixture collide (the arm links are visual);
  contacts use MuJoCo's soft constraints with condim 3, sliding friction 0.2
  (smooth machined parts; at 0.5 the peg sticks on the rim it lands on and
  the oracle fails on half of the cross insertions; a task may set its own,
  ``TaskSpec.friction``), and
  ``solref = (0.02, 1)`` (the stiffest time constant that is stable at the
  0.01 s step). Pressing the object into the fixture at the torque limits
  then penetrates it by at most about 4 mm (tested).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

JOINTS = (
    "shoulder_pan",
    "shoulder_lift",
    "upper_arm_roll",
    "elbow_flex",
    "forearm_roll",
    "wrist_flex",
    "wrist_roll",
)
_AXES = ((0, 0, 1), (0, 1, 0), (1, 0, 0), (0, 1, 0), (1, 0, 0), (0, 1, 0), (1, 0, 0))
# Ranges in rad; None: continuous.
JOINT_RANGES = (
    (-2.285, 1.715),
    (-0.524, 1.396),
    (-3.9, 0.8),
    (-2.321, 0.0),
    None,
    (-2.094, 0.0),
    None,
)
# The ranges as bound vectors (continuous joints: unbounded).
JOINT_LOWER = np.array([r[0] if r else -np.inf for r in JOINT_RANGES])
JOINT_UPPER = np.array([r[1] if r else np.inf for r in JOINT_RANGES])
DAMPING = (10.0, 10.0, 0.1, 1.0, 0.1, 0.1, 0.1)
ARMATURE = 0.04
LINK_MASSES = (5.0, 2.0, 3.0, 1.5, 1.5, 0.5, 0.5)
TORQUE_LIMITS = np.array([30.0, 30.0, 30.0, 30.0, 10.0, 10.0, 10.0])
UPPER_ARM = 0.4
FOREARM = 0.321
SHOULDER_OFFSET = 0.1
GRIPPER_LENGTH = 0.12  # wrist joint to the object's grip point
GRAVITY = 9.81
TIMESTEP = 0.01
SUBSTEPS = 5
CONTROL_DT = TIMESTEP * SUBSTEPS
POINT_SITES = ("ee_tip", "ee_axis", "ee_side")

# Collision classes: the object (1) collides with the fixture (2) only.
_OBJECT_BITS = dict(contype=1, conaffinity=2)
_FIXTURE_BITS = dict(contype=2, conaffinity=1)
_VISUAL_BITS = dict(contype=0, conaffinity=0)
_FRICTION = (0.2, 0.005, 0.0001)  # sliding, torsional, rolling
_CONTACT = dict(condim=3, friction=list(_FRICTION), solref=[0.02, 1.0])


@dataclass(frozen=True)
class BuiltModel:
    """A compiled model with the indices the environment needs."""

    model: mujoco.MjModel
    joint_qpos: np.ndarray  # qpos address of each arm joint
    joint_dof: np.ndarray  # dof address of each arm joint
    point_sites: np.ndarray  # site ids of the three end-effector points
    fixture_body: int  # body id of the task fixture (moved to randomise the target)


def add_arm(spec: mujoco.MjSpec) -> mujoco.MjsBody:
    """Adds the arm to ``spec``'s world body; returns the gripper body."""
    parent = spec.worldbody
    offsets = ((0, 0, 0), (SHOULDER_OFFSET, 0, 0), (0, 0, 0), (UPPER_ARM, 0, 0), (0, 0, 0), (FOREARM, 0, 0), (0, 0, 0))
    for i, name in enumerate(JOINTS):
        body = parent.add_body(name=f"{name}_link", pos=list(offsets[i]))
        body.mass = LINK_MASSES[i]
        body.gravcomp = 1.0  # counterbalanced: gravity (on only for a payload) never acts on the links
        body.explicitinertial = True
        body.inertia = [0.01 * LINK_MASSES[i]] * 3
        joint = body.add_joint(name=name, type=mujoco.mjtJoint.mjJNT_HINGE, axis=list(_AXES[i]))
        joint.damping = [DAMPING[i], 0.0, 0.0]  # MuJoCo 4: linear term first
        joint.armature = ARMATURE
        joint_range = JOINT_RANGES[i]
        if joint_range is not None:
            joint.range = list(joint_range)
            joint.limited = mujoco.mjtLimited.mjLIMITED_TRUE
        else:
            joint.limited = mujoco.mjtLimited.mjLIMITED_FALSE
        length = {2: UPPER_ARM, 4: FOREARM, 6: GRIPPER_LENGTH}.get(i, 0.05)
        body.add_geom(
            type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[0.03, 0, 0], fromto=[0, 0, 0, length, 0, 0],
            rgba=[0.6, 0.6, 0.65, 1], mass=0, **_VISUAL_BITS,
        )
        parent = body
    for i, name in enumerate(JOINTS):
        act = spec.add_actuator(name=f"{name}_motor", target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_motor()
        act.ctrlrange = [-TORQUE_LIMITS[i], TORQUE_LIMITS[i]]
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
    return parent


def new_spec() -> mujoco.MjSpec:
    spec = mujoco.MjSpec()
    spec.modelname = "adaptmpc_arm"
    spec.compiler.degree = False  # every angle here is in radians
    spec.option.timestep = TIMESTEP
    spec.option.gravity = [0.0, 0.0, 0.0]
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.worldbody.add_light(pos=[0.5, 0, 1.5], dir=[0, 0, -1])
    return spec


def _contact(friction: float | None) -> dict[str, Any]:
    """The contact parameters, with the sliding friction replaced if given."""
    if friction is None:
        return _CONTACT
    return {**_CONTACT, "friction": [friction, *_FRICTION[1:]]}


def object_geom(body: mujoco.MjsBody, friction: float | None = None, **kwargs: Any) -> None:
    """A geom of the held object (collides with the fixture only; sliding
    friction 0.2 unless given)."""
    body.add_geom(rgba=[0.85, 0.45, 0.1, 1], mass=0, **_OBJECT_BITS, **_contact(friction), **kwargs)


def fixture_geom(body: mujoco.MjsBody, friction: float | None = None, **kwargs: Any) -> None:
    """A geom of the fixture (collides with the object only; sliding
    friction 0.2 unless given)."""
    body.add_geom(rgba=[0.3, 0.5, 0.8, 1], **_FIXTURE_BITS, **_contact(friction), **kwargs)


def visual_geom(body: mujoco.MjsBody, **kwargs: Any) -> None:
    """A geom that is only drawn (no mass, no collision)."""
    body.add_geom(rgba=[0.85, 0.45, 0.1, 1], mass=0, **_VISUAL_BITS, **kwargs)


def compile_model(spec: mujoco.MjSpec, joints: tuple[str, ...] = JOINTS) -> BuiltModel:
    """The compiled model and the addresses of ``joints`` (default: the
    arm's), its point sites and its fixture."""
    model = spec.compile()
    qpos = np.array([model.jnt_qposadr[model.joint(n).id] for n in joints])
    dof = np.array([model.jnt_dofadr[model.joint(n).id] for n in joints])
    sites = np.array([model.site(n).id for n in POINT_SITES])
    return BuiltModel(model=model, joint_qpos=qpos, joint_dof=dof, point_sites=sites, fixture_body=model.body("fixture").id)

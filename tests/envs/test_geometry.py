"""The tasks' shapes and physics (adaptmpc.envs.geometry): the fit of the
new tasks constrains the object's turn about its axis (the key, the second
pin, the square's corners), the two-hole block is closed around its holes,
the friction variant differs only in friction, the chamfer guides a nail
that lands off the hole, a geometry MuJoCo refuses names the task, a
payload's weight is the only gravity on the arm, and a cable pulls the grip
point toward its anchor with its tension."""

from __future__ import annotations

from extras import requires

requires("sim")

import dataclasses

import mujoco
import numpy as np
import pytest

from adaptmpc.envs import TASKS_SPECS, make, solve_ik
from adaptmpc.envs.specs import seated_points


def _penetration(env) -> float:
    """The deepest object-fixture penetration now (0 without contact)."""
    return min([env.data.contact[i].dist for i in range(env.data.ncon)] or [0.0])


def _rotated_seat(env, angle: float, lift: float = 0.0, shift: float = 0.0) -> np.ndarray:
    """Joint angles with the object seated (raised by ``lift``, moved by
    ``shift`` along +y) but turned by ``angle`` about its vertical axis."""
    targets = seated_points(env.task, np.asarray(env.task.target_xy, dtype=float))
    c, s = np.cos(angle), np.sin(angle)
    turn = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    centre = targets[0]
    turned = (targets - centre) @ turn.T + centre + np.array([0.0, shift, lift])
    q, residual = solve_ik(env.built, turned, env.q_seated)
    assert residual < 1e-6
    return q


@pytest.mark.parametrize("name", ["gear-shaft", "two-pin-part", "nail-bench"])
def test_the_fit_constrains_the_orientation_about_the_axis(name):
    """Seated as designed the object is clear of the fixture; turned by 20
    degrees about its axis it would cut into it (the key, the second pin,
    the square's corners)."""
    env = make(name)
    env.set_joint_state(_rotated_seat(env, 0.0))
    assert _penetration(env) > -1e-6
    env.set_joint_state(_rotated_seat(env, np.radians(20)))
    assert _penetration(env) < -0.001


def test_the_gear_cannot_turn_over_the_key_wherever_the_clearance_lets_it_shift():
    env = make("gear-shaft")
    for shift in (0.0, 0.003):  # up to the clearance towards the key (+y)
        for degrees in (12, 30, 90, 180):
            q = _rotated_seat(env, np.radians(degrees), shift=shift)
            env.set_joint_state(q)
            assert _penetration(env) < -0.002, (shift, degrees)


def test_the_two_hole_block_is_closed_around_its_holes():
    """Rays from above hit the block's top everywhere outside the two holes,
    and the floor inside them."""
    env = make("two-pin-part")
    m, d = env.model, env.data
    mujoco.mj_forward(m, d)
    centre = m.body_pos[env.built.fixture_body]
    top = centre[2] + env.task.fixture_height
    r, off = env.task.half_width + env.task.clearance, env.task.pin_offset
    geom = np.array([-1], dtype=np.int32)
    for x in np.linspace(-0.054, 0.054, 37) + 1.3e-4:
        for y in np.linspace(-0.094, 0.094, 63) + 0.7e-4:
            hole = min(np.hypot(x, y - off), np.hypot(x, y + off))
            if abs(hole - r) < 0.001:
                continue
            depth = mujoco.mj_ray(m, d, centre + np.array([x, y, top - centre[2] + 0.05]),
                                  np.array([0.0, 0.0, -1.0]), None, 1, -1, geom) - 0.05
            assert depth == pytest.approx(env.task.depth if hole < r else 0.0, abs=1e-6), (x, y)


def test_the_gear_turned_within_the_keyway_clearance_fits():
    env = make("gear-shaft")
    env.set_joint_state(_rotated_seat(env, np.radians(3)))  # 1.2 mm at the key, within the 3 mm clearance
    assert _penetration(env) > -1e-6


def test_the_friction_variant_differs_only_in_friction():
    plain, rough = TASKS_SPECS["nail-bench"], TASKS_SPECS["nail-bench-friction"]
    assert dataclasses.replace(rough, name=plain.name, friction=plain.friction) == plain
    m_plain, m_rough = make(plain).model, make(rough).model
    colliding = m_rough.geom_contype > 0
    np.testing.assert_array_equal(m_plain.geom_size, m_rough.geom_size)
    # the object's and the fixture's geoms (not the table's) carry the task's friction
    body = m_rough.geom_bodyid
    fixture = body == m_rough.body("fixture").id
    assert np.all(m_rough.geom_friction[fixture, 0] == 0.6) and np.all(m_plain.geom_friction[fixture, 0] == 0.2)
    held = colliding & (m_rough.geom_contype == 1)
    assert held.any() and np.all(m_rough.geom_friction[held, 0] == 0.6)


def test_the_chamfer_guides_a_nail_that_lands_off_the_hole():
    """The nail 8 mm off the hole's axis, 4 mm above the rim: without the
    chamfer it sits on the rim's flat top, with it on the 45-degree face
    (lower, and pushed sideways towards the hole)."""
    def tip_height_after_pressing(chamfer: float) -> float:
        spec = TASKS_SPECS["nail-bench"].replace(name="nail-test", chamfer=chamfer)
        env = make(spec)
        targets = seated_points(spec, np.asarray(spec.target_xy, dtype=float))
        start = targets + np.array([0.008, 0.0, spec.depth - 0.005 + 0.004])
        q, _ = solve_ik(env.built, start, env.q_seated)
        env.set_joint_state(q)
        jac = np.zeros((3, env.model.nv))
        for _ in range(20):
            mujoco.mj_jacSite(env.model, env.data, jac, None, env.model.site("ee_tip").id)
            tau = jac.T @ np.array([0.0, 0.0, -20.0])
            x, *_ = env.step(np.clip(tau, -env.torque_limits, env.torque_limits))
        return float(x[16] - targets[0, 2])

    assert tip_height_after_pressing(0.01) < tip_height_after_pressing(0.0) - 0.003


def test_a_geometry_mujoco_refuses_names_the_task():
    from adaptmpc.envs.geometry import build

    spec = TASKS_SPECS["ring-peg"].replace(name="thin-ring")
    object.__setattr__(spec, "object_length", 0.15)  # past the checks, as a future shape might slip through
    with pytest.raises(ValueError, match="task thin-ring: MuJoCo cannot build its geometry"):
        build(spec)


def test_a_payload_s_weight_is_the_only_gravity_on_the_arm():
    """With object_mass the payload's weight acts (J^T m g at rest), the
    counterbalanced links feel none; without it gravity is off and the
    model has no payload."""
    spec = TASKS_SPECS["insert-cylinder"].replace(object_mass=1.5)
    env = make(spec, seed=0)
    m, d = env.model, env.data
    mujoco.mj_forward(m, d)
    jac = np.zeros((3, m.nv))
    mujoco.mj_jacBodyCom(m, d, jac, None, m.body("payload").id)
    np.testing.assert_allclose(-d.qfrc_bias + d.qfrc_gravcomp, jac.T @ np.array([0.0, 0.0, -9.81 * 1.5]), atol=1e-9)
    assert m.body("payload").mass[0] == 1.5
    x0 = env.state()
    for _ in range(10):
        x, *_ = env.step(np.zeros(7))
    assert x0[16] - x[16] > 0.05  # unheld, the weight pulls the object down
    plain = make("insert-cylinder")
    assert np.all(plain.model.opt.gravity == 0) and "payload" not in [plain.model.body(i).name
                                                                     for i in range(plain.model.nbody)]
    with pytest.raises(ValueError, match="object_mass must be in"):
        spec.replace(object_mass=-1.0)


def test_a_cable_pulls_the_grip_point_toward_its_anchor_with_its_tension():
    """The cable is a zero-length spring from the grip point to the anchor:
    at the seated pose its pull is cable_tension along the cable (the joint
    forces J^T F), a few per cent less 5 cm nearer the anchor, and a task
    without one has no tendon."""
    spec = TASKS_SPECS["insert-cylinder"].replace(cable_tension=20.0, cable_anchor=(0.0, 0.8, 0.4))
    env = make(spec, seed=0)
    m, d = env.model, env.data
    env.set_joint_state(env.q_seated, np.zeros(7))
    clip, anchor = d.site("cable_clip").xpos.copy(), d.site("cable_anchor").xpos.copy()
    np.testing.assert_allclose(anchor, [*spec.target_xy, spec.table_z] + np.array([0.0, 0.8, 0.4]))
    np.testing.assert_allclose(clip[:2], spec.target_xy, atol=1e-6)  # the nominal seat (reset offset not applied)
    force = 20.0 * (anchor - clip) / np.linalg.norm(anchor - clip)
    jac = np.zeros((3, m.nv))
    mujoco.mj_jacSite(m, d, jac, None, m.site("cable_clip").id)
    np.testing.assert_allclose(d.qfrc_passive, jac.T @ force, atol=1e-6)
    tendon = m.tendon("cable").id
    assert m.tendon_stiffness[tendon] * d.ten_length[tendon] == pytest.approx(20.0, rel=1e-6)
    nearer = _rotated_seat(env, 0.0, shift=0.05)
    env.set_joint_state(nearer, np.zeros(7))
    pull = m.tendon_stiffness[tendon] * d.ten_length[tendon]
    assert 18.0 < pull < 20.0
    plain = make("insert-cylinder")
    assert plain.model.ntendon == 0 and np.all(plain.model.tendon_stiffness == 0)

"""The core's chain kinematics against MuJoCo's: a chain with slides,
joint references, branches and a fixed joint; the arm's batch kinematics
per configuration (and what is not a real array refused); a ball joint on
the way leaves the kinematics to MuJoCo."""

from __future__ import annotations

from extras import requires

requires("sim")

import mujoco
import numpy as np
import pytest

from adaptmpc.envs.env import ArmKinematics, _chain_kinematics, make

from tolerances import assert_twin, chain_bound


CHAIN_XML = """
<mujoco>
  <worldbody>
    <body name="base" pos="0.1 -0.2 0.3" quat="0.9 0.1 0.3 -0.2">
      <joint name="slide" type="slide" axis="0.3 0.4 0.5" pos="0.1 0 0" ref="0.05"/>
      <geom size="0.05"/>
      <body name="a" pos="0.2 0.1 0" euler="10 20 30">
        <joint name="h1" type="hinge" axis="0 1 0.2" pos="0 0.05 0.02"/>
        <joint name="h2" type="hinge" axis="1 0 0" pos="0.01 0 0" ref="0.3"/>
        <geom size="0.05"/>
        <site name="s_a" pos="0.3 0.02 -0.1"/>
        <body name="b" pos="0.25 0 0.05" quat="0.7 0 0.7 0">
          <joint name="fixed_here" type="hinge" axis="0 0 1"/>
          <joint name="h3" type="hinge" axis="0 0 1" pos="0 0 0.1"/>
          <geom size="0.05"/>
          <site name="s_b" pos="0.1 0.1 0.1"/>
        </body>
      </body>
      <body name="c" pos="-0.2 0 0">
        <joint name="h4" type="hinge" axis="1 1 0"/>
        <geom size="0.05"/>
        <site name="s_c" pos="0 0 -0.2"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def test_the_chain_kinematics_equal_mujocos_with_slides_references_branches_and_fixed_joints() -> None:
    m = mujoco.MjModel.from_xml_string(CHAIN_XML)
    names = ["slide", "h1", "h2", "h3", "h4"]  # "fixed_here" is not in q: it stays at its reference
    qpos = np.array([m.jnt_qposadr[m.joint(n).id] for n in names])
    sites = np.array([m.site(n).id for n in ("s_b", "s_a", "s_c")])
    chain = _chain_kinematics(m, qpos, sites)
    assert chain is not None and chain.nq == 5 and chain.points == 3
    d = mujoco.MjData(m)
    jac = np.zeros((3, m.nv))
    dofs = np.array([m.jnt_dofadr[m.joint(n).id] for n in names])
    Q = np.random.default_rng(3).uniform(-2, 2, (6, 5))
    P, J = chain.batch(Q)
    assert P.shape == (6, 9) and J.shape == (6, 9, 5)
    for t, q in enumerate(Q):
        d.qpos[qpos] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        dP, dJ = chain_bound(m, Q[t])
        assert_twin(P[t], d.site_xpos[sites].ravel(), atol=dP, err_msg="points")
        for k, s in enumerate(sites):
            mujoco.mj_jacSite(m, d, jac, None, s)
            assert_twin(J[t, 3 * k:3 * k + 3], jac[:, dofs], atol=dJ, err_msg="J")


def test_the_arms_batch_kinematics_equal_mujocos_per_configuration() -> None:
    for task in ("insert-cross", "stack-square"):
        kin = ArmKinematics(make(task))
        assert kin._chain is not None
        Q = np.random.default_rng(4).uniform(-1.5, 1.5, (7, 7))
        P, J = kin.batch(Q)
        for t, q in enumerate(Q):
            p, Jq = kin(q)
            dP, dJ = chain_bound(kin.model, q)
            assert_twin(P[t], p, atol=dP, err_msg="points")
            assert_twin(J[t], Jq, atol=dJ, err_msg="J")


def test_a_ball_joint_on_the_way_leaves_the_kinematics_to_mujoco() -> None:
    m = mujoco.MjModel.from_xml_string("""<mujoco><worldbody><body><joint type="ball"/><geom size="0.1"/>
        <body pos="0 0 0.3"><joint name="h" type="hinge"/><geom size="0.1"/><site name="s" pos="0.1 0 0"/></body>
        </body></worldbody></mujoco>""")
    assert _chain_kinematics(m, np.array([m.jnt_qposadr[m.joint("h").id]]), np.array([m.site("s").id])) is None


def test_the_arms_batch_kinematics_refuse_what_is_not_a_real_array() -> None:
    kin = ArmKinematics(make("insert-cylinder"))
    for Q in (np.zeros((2, 7)) + 0j, np.ones((2, 7), dtype=bool), np.array([["0.1"] * 7])):
        with pytest.raises(TypeError, match="Q must be a real"):
            kin.batch(Q)

"""The core's chain kinematics (adaptmpc._core.ChainKinematics): its
arguments refused before any work, naming the argument, and rotations and
axes normalised as MuJoCo normalises them. NumPy only; the kinematics
against MuJoCo's are in test_chain_mujoco.py."""

from __future__ import annotations

import numpy as np
import pytest

from adaptmpc import _core


def test_the_chain_refuses_bad_arguments() -> None:
    ok = dict(parent=[-1, 0], body_pos=np.zeros((2, 3)), body_quat=np.tile([1.0, 0, 0, 0], (2, 1)),
              joint_body=[0, 1], joint_q=[0, 1], joint_hinge=[True, True], joint_pos=np.zeros((2, 3)),
              joint_axis=np.tile([0.0, 0, 1], (2, 1)), joint_q0=np.zeros(2), site_body=[1],
              site_pos=np.ones((1, 3)), nq=2)
    chain = _core.ChainKinematics(**ok)
    for change, message in [(dict(parent=[1, 0]), "parent must come before"),
                            (dict(joint_body=[1, 0]), "grouped by body"),
                            (dict(joint_q=[0, 2]), "q index is out of range"),
                            (dict(site_body=[2]), "site's body is out of range"),
                            (dict(body_pos=np.zeros((3, 3))), "body_pos"),
                            (dict(nq=0), "nq must be >= 1")]:
        with pytest.raises(ValueError, match=message):
            _core.ChainKinematics(**{**ok, **change})
    for change, message in [(dict(joint_body=[-1, 1]), "joint's body is out of range"),
                            (dict(body_quat=np.zeros((2, 4))), "body_quat"),
                            (dict(joint_axis=np.zeros((2, 3))), "joint_axis"),
                            (dict(body_pos=np.full((2, 3), np.nan)), "body_pos contains NaN")]:
        with pytest.raises(ValueError, match=message):
            _core.ChainKinematics(**{**ok, **change})
    # rotations and axes are normalised, as MuJoCo normalises them
    scaled = _core.ChainKinematics(**{**ok, "body_quat": 3.0 * ok["body_quat"], "joint_axis": 2.0 * ok["joint_axis"]})
    Q = np.array([[0.3, -0.7]])
    for got, want in zip(scaled.batch(Q), chain.batch(Q)):
        np.testing.assert_allclose(got, want, atol=1e-15)
    with pytest.raises(ValueError, match=r"Q must have shape"):
        chain.batch(np.zeros((3, 4)))
    with pytest.raises(ValueError, match="Q contains NaN or inf"):
        chain.batch(np.array([[0.0, np.nan]]))

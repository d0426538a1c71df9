"""The simulated task suite (adaptmpc.envs.env, the Gymnasium environment):
registration, the state layout, determinism, robustness to extreme torques,
success detection, the task cost, the compiled model's physics, the arm's
kinematics, input checking (actions of a non-real dtype refused as the core
refuses them, an impossible joint velocity refused, the simulator's
warnings reported, a fixture range the arm cannot reach refused at
construction) and the new tasks' start poses."""

from __future__ import annotations

from extras import requires

requires("sim")

import gymnasium
import mujoco
import numpy as np
import pytest

from adaptmpc import envs
from adaptmpc.envs import NEW_TASKS, TASKS, TASKS_SPECS, make, solve_ik, task_cost
from adaptmpc.envs.env import POINT_INDEX


@pytest.fixture(scope="module", params=TASKS + NEW_TASKS)
def env(request):
    e = make(request.param)
    yield e
    e.close()


def test_the_tasks_are_registered():
    assert TASKS == ("insert-cylinder", "insert-cross", "stack-cylinder", "stack-square")
    assert NEW_TASKS == ("nail-bench", "nail-bench-friction", "ring-peg", "block-stack", "gear-shaft", "two-pin-part")
    assert set(TASKS_SPECS) == set(TASKS + NEW_TASKS)
    assert all(f"adaptmpc/{name}-v0" in gymnasium.registry for name in TASKS_SPECS)
    e = gymnasium.make("adaptmpc/insert-cross-v0")
    x, info = e.reset(seed=0)
    assert x.shape == (32,) and "distance" in info
    assert e.unwrapped.dt == pytest.approx(0.05)


def test_state_layout_matches_mujoco(env):
    x, _ = env.reset(seed=3)
    for _ in range(5):
        x, *_ = env.step(env.np_random.uniform(-1, 1, 7) * env.torque_limits)
    m, d = env.model, env.data
    np.testing.assert_array_equal(x[:7], d.qpos[env.built.joint_qpos])
    np.testing.assert_array_equal(x[7:14], d.qvel[env.built.joint_dof])
    for k, name in enumerate(("ee_tip", "ee_axis", "ee_side")):
        sid = m.site(name).id
        np.testing.assert_allclose(x[14 + 3 * k : 17 + 3 * k], d.site_xpos[sid], atol=1e-12)
        vel = np.zeros(6)
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, sid, vel, 0)  # world frame
        np.testing.assert_allclose(x[23 + 3 * k : 26 + 3 * k], vel[3:], atol=1e-9)


def test_points_fix_the_object_pose(env):
    x, _ = env.reset(seed=0)
    p = x[14:23].reshape(3, 3)
    assert np.linalg.norm(p[0] - p[1]) == pytest.approx(0.15)
    assert np.linalg.norm(p[2] - p[1]) == pytest.approx(0.05)
    assert abs(np.dot(p[0] - p[1], p[2] - p[1])) < 1e-9  # not collinear


def test_a_seed_reproduces_an_episode(env):
    def run(seed):
        xs = [env.reset(seed=seed)[0]]
        rng = np.random.default_rng(seed)
        for _ in range(20):
            xs.append(env.step(rng.uniform(-1, 1, 7) * env.torque_limits)[0])
        return np.array(xs), env.targets_true.copy()

    a, ta = run(11)
    b, tb = run(11)
    c, _ = run(12)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(ta, tb)
    assert not np.allclose(a[0], c[0])


def test_torques_at_the_limits_never_blow_up(env):
    env.reset(seed=5)
    rng = np.random.default_rng(5)
    for t in range(200):
        x, _, terminated, truncated, info = env.step(rng.choice([-1.0, 1.0], 7) * env.torque_limits * 2)
        assert np.all(np.isfinite(x))
        assert np.all(np.abs(x[14:23]) < 3.0)  # the points stay within reach
    assert truncated and not terminated
    assert np.all(np.abs(env.data.ctrl) <= env.torque_limits)


def test_success_when_seated_and_not_two_centimetres_above(env):
    env.reset(seed=7)
    q, residual = solve_ik(env.built, env.targets_true, env.q_seated)
    assert residual < 1e-6
    x = env.set_joint_state(q)
    info = env._info(x)
    assert info["success"] and info["distance"] < 1e-5
    if env.task.name == "block-stack":  # the block rests on the lower one, without penetrating it
        assert env.data.ncon > 0 and min(env.data.contact[i].dist for i in range(env.data.ncon)) > -1e-6
    else:
        assert env.data.ncon == 0  # the clearance leaves room: seated without contact
    q_up, _ = solve_ik(env.built, env.targets_true + np.array([0, 0, 0.02]), q)
    info = env._info(env.set_joint_state(q_up))
    assert not info["success"] and info["distance"] == pytest.approx(0.02, abs=1e-4)


def test_target_error_shifts_only_the_given_target():
    e = make("insert-cylinder", target_error=0.01)
    _, info = e.reset(seed=4)
    shift = info["targets_given"] - info["targets_true"]
    np.testing.assert_allclose(np.linalg.norm(shift, axis=1), 0.01)
    np.testing.assert_allclose(shift[:, 2], 0.0)
    np.testing.assert_allclose(shift, np.broadcast_to(shift[0], shift.shape))  # one offset for all points


def test_reset_randomises_start_and_target():
    e = make("stack-square")
    starts, targets = [], []
    for seed in range(5):
        x, info = e.reset(seed=seed)
        starts.append(x[:7])
        targets.append(info["targets_true"][0, :2])
    assert np.ptp(np.array(starts), axis=0).max() > 0.02
    spread = np.ptp(np.array(targets), axis=0)
    assert np.all(spread > 0.005) and np.all(spread <= 0.06)


def test_bad_actions_and_arguments_are_rejected():
    e = make("insert-cylinder", seed=0)
    with pytest.raises(ValueError, match=r"action must have shape \(7,\), got \(6,\)"):
        e.step(np.zeros(6))
    with pytest.raises(ValueError, match="action contains NaN or inf"):
        e.step(np.array([0, 0, np.nan, 0, 0, 0, 0.0]))
    with pytest.raises(ValueError, match="unknown task 'insert-square'"):
        make("insert-square")
    with pytest.raises(ValueError, match="target_error must be finite and >= 0"):
        make("insert-cylinder", target_error=-0.01)
    with pytest.raises(ValueError, match=r"clearance must be in \[1e-05, 0.003\]"):
        envs.TASKS_SPECS["insert-cylinder"].replace(clearance=0.005)
    # the environment's own arguments, by type, before any model is built
    for kwargs, error, match in [({"robot": "examples/robots/ur5e.toml"}, TypeError, r"inspect_robot\(load_robot"),
                                 ({"robot": {"name": "ur5e"}}, TypeError, "robot must be a RobotInfo"),
                                 ({"target_error": "a"}, TypeError, "target_error must be a real number"),
                                 ({"max_steps": 1.5}, TypeError, "max_steps must be an integer"),
                                 ({"max_steps": 0}, ValueError, "max_steps must be"),
                                 ({"render_mode": "human"}, ValueError, "render_mode must be")]:
        with pytest.raises(error, match=match):
            make("insert-cylinder", **kwargs)


def test_task_cost_gradient_matches_finite_differences():
    e = make("insert-cross", seed=1)
    cost = task_cost(e)
    assert cost.point_index == list(POINT_INDEX)
    x = e.state()
    u = np.random.default_rng(0).normal(size=7)
    g, _ = cost.expand(x, u)
    h = 1e-6
    fd = np.array([(cost.stage(x + h * ei, u) - cost.stage(x - h * ei, u)) / (2 * h) for ei in np.eye(32)])
    np.testing.assert_allclose(g[:32], fd, rtol=1e-5, atol=1e-7)
    assert cost.distance(x) == pytest.approx(np.linalg.norm(x[14:23] - e.targets_given.ravel()))


def test_compiled_model_has_the_documented_physics():
    from adaptmpc.envs import arm

    e = make("insert-cylinder")
    m = e.model
    assert m.opt.timestep == pytest.approx(0.01) and np.all(m.opt.gravity == 0.0)
    for i, name in enumerate(arm.JOINTS):
        j = m.joint(name)
        rng = arm.JOINT_RANGES[i]
        if rng is None:
            assert not m.jnt_limited[j.id]
        else:
            assert m.jnt_limited[j.id]
            np.testing.assert_allclose(m.jnt_range[j.id], rng)  # radians, not degrees
        assert m.dof_damping[m.jnt_dofadr[j.id]] == pytest.approx(arm.DAMPING[i])
        assert m.dof_armature[m.jnt_dofadr[j.id]] == pytest.approx(arm.ARMATURE)
    np.testing.assert_allclose(m.actuator_ctrlrange[:, 1], arm.TORQUE_LIMITS)
    # the start pose is inside the joint limits and at rest
    x, _ = e.reset(seed=0)
    x1, *_ = e.step(np.zeros(7))
    assert np.abs(x1[7:14]).max() < 1e-9


def test_contacts_stay_stable_when_pushing_at_the_torque_limits(env):
    """Press the object into its fixture (down and sideways, the direction
    turning) with the torques scaled until one joint is at its limit, for
    10 s: the soft contacts must hold it, with bounded penetration."""
    env.reset(seed=0)
    q, _ = solve_ik(env.built, env.targets_true + np.array([0.0, 0.0, 0.02]), env.q_seated)
    env.set_joint_state(q)  # 2 cm above seated: deep in the hole / over the post, not touching
    assert env.data.ncon == 0
    jac = np.zeros((3, env.model.nv))
    tip = env.model.site("ee_tip").id
    worst, touched = 0.0, 0
    for t in range(200):
        mujoco.mj_jacSite(env.model, env.data, jac, None, tip)
        tau = jac.T @ np.array([np.cos(t / 20), np.sin(t / 20), -1.0])
        x, *_ = env.step(tau / np.max(np.abs(tau) / env.torque_limits))
        assert np.all(np.isfinite(x)) and np.abs(x[7:14]).max() < 10.0
        touched += env.data.ncon > 0
        for i in range(env.data.ncon):
            worst = min(worst, env.data.contact[i].dist)
    assert touched > 150  # pressed against the fixture nearly all the time
    assert worst > -0.005  # soft-contact penetration stays below 5 mm


@pytest.mark.parametrize("name", NEW_TASKS)
def test_the_start_pose_is_not_a_success_and_zero_torque_never_succeeds(name):
    env = make(name)
    _, info = env.reset(seed=3)
    assert not info["success"] and info["distance"] > 0.2
    for _ in range(200):
        _, _, _, truncated, info = env.step(np.zeros(7))
        assert not info["success"]
    assert truncated


def test_a_fixture_range_the_arm_cannot_reach_is_refused_at_construction():
    from adaptmpc.envs import make
    from adaptmpc.envs.specs import TASKS_SPECS

    with pytest.raises(ValueError, match="cannot reach the seated pose with the fixture moved by target_range"):
        make(TASKS_SPECS["stack-square"].replace(target_range=0.5))


def test_an_impossible_joint_velocity_is_refused_and_simulator_warnings_are_reported():
    from adaptmpc.envs import make

    env = make("stack-square", seed=0)
    x = env.state()
    for q, qd in ((env.q_start, np.full(7, 1e8)), (env.q_start, np.full(7, 1e3)), (np.full(7, 1e3), None)):
        with pytest.raises(ValueError, match="cannot integrate a step from this state"):
            env.set_joint_state(q, qd)
        np.testing.assert_array_equal(env.state(), x)  # left as it was
    env.set_joint_state(env.q_start, np.full(7, 1.0))  # a brisk but sound state
    assert env.step(np.zeros(7))[4]["sim_warnings"] == ()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"qd must have shape \(7,\)"):
        env.set_joint_state(env.q_start, np.zeros(6))
    assert env.step(np.zeros(7))[4]["sim_warnings"] == ()
    env.data.qvel[0] = 1e8  # behind the environment's back
    assert "mjWARN_BADQACC" in env.step(np.zeros(7))[4]["sim_warnings"]


def test_the_arm_kinematics_give_the_states_points_and_their_velocities() -> None:
    from adaptmpc.envs import ArmKinematics, make

    env = make("insert-cross")
    x, _ = env.reset(seed=3)
    rng = np.random.default_rng(0)
    kin = ArmKinematics(env)
    for _ in range(5):
        x, *_ = env.step(rng.uniform(-1, 1, 7) * env.torque_limits)
        p, J = kin(x[0:7])
        np.testing.assert_allclose(p, x[14:23], atol=1e-12)
        np.testing.assert_allclose(J @ x[7:14], x[23:32], atol=1e-12)
    before = env.state()
    kin(np.zeros(7))  # its own MjData: the simulation is untouched
    np.testing.assert_array_equal(env.state(), before)
    # the Jacobian is that of the positions (central differences)
    q = x[0:7]
    _, J = kin(q)
    eps = 1e-6
    fd = np.stack([(kin(q + eps * e)[0] - kin(q - eps * e)[0]) / (2 * eps) for e in np.eye(7)], axis=1)
    np.testing.assert_allclose(J, fd, atol=1e-7)


# ---------------------------------------------------------------- actions of a non-real dtype


@pytest.fixture(scope="module")
def cylinder_env():
    e = make("insert-cylinder", seed=0)
    yield e
    e.close()


@pytest.mark.parametrize("action", [np.zeros(7) + 1j, np.zeros(7, dtype=complex), np.zeros(7, dtype=bool),
                                    [True] * 7, np.array([0.0] * 7, dtype=object), np.array(["0"] * 7)],
                         ids=["complex", "complex-zero", "bool", "bool-list", "object", "str"])
def test_a_non_real_action_is_refused_naming_it(cylinder_env, action):
    before = cylinder_env.state()
    with pytest.raises(TypeError, match=r"^action must be a real floating-point array, got dtype"):
        cylinder_env.step(action)
    np.testing.assert_array_equal(cylinder_env.state(), before)  # refused before the step


def test_real_actions_of_any_real_dtype_step(cylinder_env):
    cylinder_env.reset(seed=0)
    for action in (np.zeros(7), np.zeros(7, dtype=np.float32), np.zeros(7, dtype=np.int64), [0] * 7):
        x, *_ = cylinder_env.step(action)
        assert x.shape == (32,) and np.all(np.isfinite(x))

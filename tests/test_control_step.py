"""The control step's fast paths, each held to its reference: the core's
network against the torch module, the network's plan models in one call
against the generic path, the chain kinematics against MuJoCo, the plan
helpers against their NumPy twins, the estimator's linearised step against
the step under the parameters built in Python, and the solver's step against
its full solve."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from adaptmpc import _core
from adaptmpc import _reference as ref
from adaptmpc.controllers.kinematics import layout_view
from adaptmpc.controllers.stages import NO_FALLBACK, AlongPlan, Fallback, Plan, StepContext
from adaptmpc.core import (
    ILQR,
    AdaptiveEstimator,
    EndEffectorCost,
    LinearGaussianDynamics,
    exploration_draw,
    points_rows,
    rollout,
    shift_along,
)
from adaptmpc.envs.env import ArmKinematics, _chain_kinematics, make
from adaptmpc.priors import NetworkPrior, PriorContext
from adaptmpc.priors.base import niw_from_linearization
from adaptmpc.priors.serialization import SHIPPED

from problems import stable_dynamics
from tolerances import (assert_twin, chain_bound, network_bound, points_rows_bound, rollout_bound, shift_bound,
                        solve_tol)


@pytest.fixture(scope="module")
def prior() -> NetworkPrior:
    return NetworkPrior(SHIPPED / "nn2-without-insert-cylinder.pt", alpha=0.5)


def contexts(prior: NetworkPrior, rng: np.random.Generator, T: int) -> tuple[np.ndarray, ...]:
    X = prior.mean[:32] + 0.2 * rng.normal(size=(T, 32))
    U = rng.normal(size=(T, 7))
    return X - 0.01 * rng.normal(size=(T, 32)), rng.normal(size=(T, 7)), X, U


@pytest.mark.parametrize("arch", ["nn1", "nn2", "nn2s"])
def test_the_cores_network_equals_the_torch_module(arch: str) -> None:
    prior = NetworkPrior(SHIPPED / f"{arch}-without-insert-cross.pt")
    rng = np.random.default_rng(1)
    args = contexts(prior, rng, 12)
    f, J = prior.linearize_along(*args)
    f_t, J_t = prior.torch_linearize_along(*args)
    # each context to its forward error bound through the network's layers (tests/tolerances.py)
    bounds = [network_bound(prior.module, np.concatenate([a[t] for a in (args if prior.module.context else args[2:])]))
              for t in range(12)]
    df, dJ = np.stack([b[0] for b in bounds]), np.stack([b[1] for b in bounds])
    assert_twin(f, f_t, atol=df, err_msg="f")
    assert_twin(J, J_t, atol=dJ, err_msg="J")
    # each row is the single context's linearisation
    f1, J1 = prior.linearize(PriorContext(x=args[2][4], u=args[3][4], x_prev=args[0][4], u_prev=args[1][4]))
    assert_twin(f1, f[4], atol=df[4], err_msg="f of one context")
    assert_twin(J1, J[4], atol=dJ[4], err_msg="J of one context")


class Generic:
    """The network prior without its one-call path: AlongPlan's generic path."""

    def __init__(self, prior: NetworkPrior) -> None:
        self.linearize_along = prior.linearize_along


def step_context(prior: object, x: np.ndarray, U: np.ndarray, x_prev: np.ndarray, u_prev: np.ndarray,
                 linearization: tuple[np.ndarray, np.ndarray]) -> StepContext:
    return StepContext(x=x, U=U, x_prev=x_prev, u_prev=u_prev, err_prior=float("nan"), previous_model=None,
                       prior=prior, prior_model=lambda fb: (None, fb), linearization=linearization)


def test_the_networks_plan_models_in_one_call_equal_the_generic_path(prior: NetworkPrior) -> None:
    rng = np.random.default_rng(2)
    Xp, Up, X, U = contexts(prior, rng, 15)
    x, x_prev, u_prev = X[0], Xp[0], Up[0]
    # a local model near the network's own, so the nominal stays in range
    f0, J0 = prior.linearize(PriorContext(x=x, u=U[0], x_prev=x_prev, u_prev=u_prev))
    Fxu = J0 + 1e-3 * rng.normal(size=J0.shape)
    model = LinearGaussianDynamics(Fxu, f0 - Fxu @ np.r_[x, U[0]], np.eye(32))
    plan = Plan(model, None, None, NO_FALLBACK)
    fast = AlongPlan()(step_context(prior, x, U, x_prev, u_prev, (f0, J0)), plan)
    slow = AlongPlan()(step_context(Generic(prior), x, U, x_prev, u_prev, (f0, J0)), plan)
    assert fast.fallback == slow.fallback == NO_FALLBACK
    assert fast.F is not None and slow.F is not None and fast.f is not None and slow.f is not None
    assert fast.F.shape == (15, 32, 39)
    np.testing.assert_allclose(fast.F, slow.F, rtol=1e-10, atol=1e-11)
    np.testing.assert_allclose(fast.f, slow.f, rtol=1e-10, atol=1e-10)
    # the first step's model is the local model itself
    np.testing.assert_allclose(fast.F[0], Fxu, atol=1e-14)
    # a local model that blows the nominal up: one model for the horizon
    wild = LinearGaussianDynamics(1e200 * np.ones_like(Fxu), model.fc, model.cov)
    out = AlongPlan()(step_context(prior, x, U, x_prev, u_prev, (f0, J0)), Plan(wild, None, None, NO_FALLBACK))
    assert out.fallback == Fallback.SINGLE_MODEL and out.F is wild.Fxu
    # a first linearisation whose shift overflows: None, not inf; arguments checked
    assert prior.models_along(x, U, Fxu, model.fc, (f0, np.full_like(J0, 1e308))) is None
    with pytest.raises(TypeError, match="U must be a real"):
        prior.models_along(x, U + 0j, Fxu, model.fc, (f0, J0))
    with pytest.raises(TypeError, match="first must be the pair"):
        prior.models_along(x, U, Fxu, model.fc, None)  # type: ignore[arg-type]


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


def test_the_arms_batch_kinematics_refuse_what_is_not_a_real_array() -> None:
    kin = ArmKinematics(make("insert-cylinder"))
    for Q in (np.zeros((2, 7)) + 0j, np.ones((2, 7), dtype=bool), np.array([["0.1"] * 7])):
        with pytest.raises(TypeError, match="Q must be a real"):
            kin.batch(Q)


def test_the_plan_helpers_equal_their_twins() -> None:
    rng = np.random.default_rng(5)
    T, dx, du = 9, 23, 7
    F, f = stable_dynamics(rng, T, dx, du)
    x0, U = rng.normal(size=dx), rng.normal(size=(T, du))
    assert_twin(rollout(x0, F, f, U), ref.rollout(x0, F, f, U), atol=rollout_bound(x0, F, f, U), err_msg="X")
    assert_twin(rollout(x0, F[0], f[0], U), ref.rollout(x0, F[0], f[0], U), atol=rollout_bound(x0, F[0], f[0], U),
                err_msg="X of one model")
    assert rollout(x0, 1e300 * F, f, U) is None and ref.rollout(x0, 1e300 * F, f, U) is None
    X = ref.rollout(x0, F, f, U)[:T]
    fk, J = rng.normal(size=(T, dx)), rng.normal(size=(T, dx, dx + du))
    for got, want, bound in zip(shift_along(F[0], f[0], fk, J, X, U), ref.shift_along(F[0], f[0], fk, J, X, U),
                                shift_bound(F[0], f[0], fk, J, X, U)):
        assert_twin(got, want, atol=bound, err_msg="shift_along")
    layout = (0, 2, 2, 4, 7, 3)  # q 0:2, dq 2:4, 3 point coordinates at 4:7 and their velocities at 7:10
    Qn, P, Jp = rng.normal(size=(T, 2)), rng.normal(size=(T, 3)), rng.normal(size=(T, 3, 2))
    F10, f10 = stable_dynamics(rng, T, 10, 3)
    got, want = points_rows(layout, F10, f10, Qn, P, Jp), ref.points_rows(layout, F10, f10, Qn, P, Jp)
    for g, w, bound in zip(got, want, points_rows_bound(layout, F10, f10, Qn, P, Jp)):
        assert_twin(g, w, atol=bound, err_msg="points_rows")
    for bad in [(0, 2, 2, 4, 9, 3), (0, 2, 2, 4, 4, 3), (0, 2, 2, 0, 7, 3), (0, 3, 2, 2, 7, 3), (-1, 2, 2, 4, 7, 3),
                (1, 2, 2**31 - 1, 4, 7, 3)]:
        with pytest.raises(ValueError, match="layout"):
            points_rows(bad, F10, f10, Qn, P, Jp)
    # models that overflow: None, not inf
    huge = J.copy()
    huge[0], huge[1] = -1e308, 1e308
    assert shift_along(F[0], f[0], fk, huge, X, U) is None
    kin = ArmKinematics(make("insert-cylinder"))
    assert layout_view(kin.layout) == (0, 7, 7, 14, 23, 9)


def test_the_linearised_estimator_step_equals_the_step_under_the_built_parameters(prior: NetworkPrior) -> None:
    rng = np.random.default_rng(6)
    dx, du = 32, 7
    mean, cov = prior.mean, prior.cov
    fused, plain = AdaptiveEstimator(dx, du), AdaptiveEstimator(dx, du)
    fused.reset(mean, cov)
    plain.reset(mean, cov)
    Xp, Up, X, U = contexts(prior, rng, 6)
    for t in range(6):
        f, J = prior.linearize(PriorContext(x=X[t], u=U[t], x_prev=Xp[t], u_prev=Up[t]))
        params = niw_from_linearization(X[t], U[t], f, J, prior.alpha, prior.S_res, prior.n0, prior.m)
        p = np.r_[X[t], U[t], f + 0.01 * rng.normal(size=dx)]
        if t == 0:
            got = fused.posterior_linearized(X[t], U[t], f, J, prior.alpha, prior.S_res, prior.m, prior.n0)
            want = plain.posterior(params.Phi, params.mu0, params.m, params.n0)
        else:
            got = fused.step_linearized(p, X[t], U[t], f, J, prior.alpha, prior.S_res, prior.m, prior.n0)
            want = plain.step(p, params.Phi, params.mu0, params.m, params.n0)
        assert got is not None
        for g, w in zip(got.dynamics, want.dynamics):
            np.testing.assert_allclose(g, w, rtol=1e-9, atol=1e-10)
        np.testing.assert_allclose(tuple(got.forgetting)[:5], tuple(want.forgetting)[:5], rtol=1e-9, atol=1e-12)
    # parameters that overflow: None, and the estimator is as it was
    before = fused.posterior_linearized(X[0], U[0], f, J, prior.alpha, prior.S_res, prior.m, prior.n0)
    assert fused.step_linearized(p, X[0], U[0], f, 1e200 * J, prior.alpha, prior.S_res, prior.m, prior.n0) is None
    after = fused.posterior_linearized(X[0], U[0], f, J, prior.alpha, prior.S_res, prior.m, prior.n0)
    assert before is not None and after is not None
    for g, w in zip(before.dynamics, after.dynamics):
        np.testing.assert_array_equal(g, w)
    with pytest.raises(ValueError, match="J"):
        fused.step_linearized(p, X[0], U[0], f, J[:, :5], prior.alpha, prior.S_res, prior.m, prior.n0)
    # a residual covariance that is not positive semi-definite: refused before the tuple is taken
    w, V = np.linalg.eigh(prior.S_res)
    indefinite = prior.S_res - (w[0] + 0.1) * np.outer(V[:, 0], V[:, 0])
    for S in (indefinite, -np.eye(32)):
        with pytest.raises(ValueError, match="S must be positive semi-definite"):
            fused.step_linearized(p, X[0], U[0], f, J, prior.alpha, S, prior.m, prior.n0)
    again = fused.posterior_linearized(X[0], U[0], f, J, prior.alpha, prior.S_res, prior.m, prior.n0)
    assert again is not None
    for g, w_ in zip(again.dynamics, after.dynamics):
        np.testing.assert_array_equal(g, w_)


def test_the_solvers_step_is_its_full_solves_plan() -> None:
    rng = np.random.default_rng(7)
    T, dx, du = 8, 9, 3
    F, f = stable_dynamics(rng, T, dx, du)
    cost = EndEffectorCost(dx, du, [0, 3], rng.normal(size=(2, 3)) * 0.3, np.diag(rng.uniform(0.01, 0.1, du)))
    solver = ILQR(T, dx, du, gamma=0.95, max_iter=6, u_min=-np.ones(du), u_max=np.ones(du))
    x0, U0 = rng.normal(size=dx) * 0.3, rng.normal(size=(T, du)) * 0.1
    full = solver.solve(x0, F, f, cost, U0)
    step = solver.solve_step(x0, F, f, cost, U0)
    np.testing.assert_array_equal(step.u, full.u)
    np.testing.assert_array_equal(step.Quu0, full.Quu[0])
    assert step.status == full.status
    with pytest.raises(TypeError, match="EndEffectorCost"):
        solver.solve_step(x0, F, f, object(), U0)  # type: ignore[arg-type]


def test_the_exploration_draw_is_the_cholesky_solve() -> None:
    rng = np.random.default_rng(8)
    A = rng.normal(size=(7, 7))
    Quu, z = A @ A.T + 0.1 * np.eye(7), rng.normal(size=7)
    L = np.linalg.cholesky(Quu)
    assert_twin(exploration_draw(Quu, z, 0.3), np.sqrt(0.3) * np.linalg.solve(L.T, z), solve_tol(Quu), err_msg="draw")
    # its covariance is scale Quu^{-1}
    Z = rng.normal(size=(20000, 7))
    draws = np.array([exploration_draw(Quu, zk, 0.3) for zk in Z])
    np.testing.assert_allclose(np.cov(draws.T), 0.3 * np.linalg.inv(Quu), atol=0.05 * np.abs(0.3 * np.linalg.inv(Quu)).max())
    assert exploration_draw(-Quu, z, 0.3) is None
    with pytest.raises(ValueError, match="z"):
        exploration_draw(Quu, z[:3], 0.3)
    asymmetric = Quu.copy()
    asymmetric[0, 2] += 50.0
    with pytest.raises(ValueError, match="Quu must be symmetric"):
        exploration_draw(asymmetric, z, 0.3)
    # a nearly singular Quu whose draw overflows: None, as for an indefinite one
    assert exploration_draw(np.diag([1.0, 1e-320, 1.0]), z[:3], 1e308) is None

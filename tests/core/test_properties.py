"""Property tests: every routine of the core against its NumPy twin
(adaptmpc._reference, or the torch module and MuJoCo where those are the
reference) on well-posed problems of random sizes drawn by Hypothesis, with
tolerances from each problem's conditioning (tests/tolerances.py), never a
fixed number that holds on one CPU.

The problems: symmetric positive definite matrices Q diag(eigs) Q^T with
eigenvalues in [1, kappa], kappa up to 1e4 (both ends drawn, so the
condition number is kappa); dynamics of spectral radius below one; sizes up
to about ten, horizons up to ten.
"""

from __future__ import annotations

from extras import requires

requires("test", "sim", "learn")

import math

import mujoco
import numpy as np
import torch
from hypothesis import assume, given
from hypothesis import strategies as st

from adaptmpc import _reference as ref
from adaptmpc.controllers.kinematics import StateLayout, kinematic_rows
from adaptmpc.core import (
    ILQR,
    AdaptiveEstimator,
    EndEffectorCost,
    ForgettingOptions,
    OnlineNIW,
    adapt_forgetting,
    box_qp,
    condition_gaussian,
    exploration_draw,
    lqr_backward,
    niw_map,
    rollout,
    shift_along,
)
from adaptmpc.envs.env import _chain_kinematics
from adaptmpc.priors.dynamics_net import DynamicsNet
from adaptmpc.priors.network import _core_network

from problems import stable_dynamics
from tolerances import (
    GAMMA,
    assert_twin,
    chain_bound,
    conditioning_tolerances,
    cost_bounds,
    cost_sharpness,
    estimator_twin_step,
    forgetting_tol,
    lqr_tolerances,
    network_bound,
    niw_map_bound,
    points_rows_bound,
    rollout_bound,
    shift_bound,
    solve_tol,
    sum_tol,
)

seeds = st.integers(0, 2**32 - 1)
log_kappas = st.floats(0.0, 4.0)  # log10 of the condition number


def spd(rng: np.random.Generator, n: int, kappa: float, scale: float = 1.0) -> np.ndarray:
    """scale Q diag(eigs) Q^T, eigs in [1, kappa] with both ends taken (its
    condition number is kappa), exactly symmetric."""
    Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    eigs = np.exp(rng.uniform(0.0, math.log(kappa), n))
    eigs[0] = 1.0
    eigs[-1] = kappa if n > 1 else 1.0
    M = (Q * (scale * eigs)) @ Q.T
    return 0.5 * (M + M.T)


def scaled_dynamics(rng: np.random.Generator, T: int, dx: int, du: int) -> tuple[np.ndarray, np.ndarray]:
    F = rng.normal(size=(T, dx, dx + du)) * 0.5 / math.sqrt(dx + du)
    return F, rng.normal(size=(T, dx))


# ----------------------------------------------------------------------------- LQR


@given(T=st.integers(1, 10), dx=st.integers(1, 8), du=st.integers(1, 4), gamma=st.floats(0.5, 1.0),
       reg=st.sampled_from([0.0, 1e-3, 0.5]), log_kappa=log_kappas, seed=seeds)
def test_lqr_backward(T, dx, du, gamma, reg, log_kappa, seed):
    rng = np.random.default_rng(seed)
    n = dx + du
    F, f = scaled_dynamics(rng, T, dx, du)
    Cs = np.stack([spd(rng, n, 10**log_kappa, 10 ** rng.uniform(-1, 1)) for _ in range(T)])
    c = rng.normal(size=(T, n))
    sol = lqr_backward(F, f, Cs, c, gamma=gamma, reg=reg)
    K, k, Quu, Vxx, Vx, used = ref.lqr_backward(F, f, Cs, c, gamma, reg)
    assert sol.reg == used == reg  # positive definite stage costs: no regularisation added
    tol, sizes = lqr_tolerances(F, f, Cs, c, gamma, reg, (K, k, Quu, Vxx, Vx))
    for name, got, want in [("K", sol.K, K), ("k", sol.k, k), ("Quu", sol.Quu, Quu), ("Vxx", sol.Vxx, Vxx),
                            ("Vx", sol.Vx, Vx)]:
        assert_twin(got, want, tol, scale=sizes[name], err_msg=name)


# ----------------------------------------------------------------------------- box QP


@given(n=st.integers(1, 10), log_kappa=log_kappas, log_scale=st.floats(-2, 2), free_sides=st.floats(0, 0.5),
       seed=seeds)
def test_box_qp(n, log_kappa, log_scale, free_sides, seed):
    rng = np.random.default_rng(seed)
    H = spd(rng, n, 10**log_kappa, 10**log_scale)
    g = rng.normal(size=n) * 3 * 10**log_scale
    lo, hi = -rng.uniform(0.1, 1.0, n), rng.uniform(0.1, 1.0, n)
    lo[rng.uniform(size=n) < free_sides] = -np.inf
    hi[rng.uniform(size=n) < free_sides] = np.inf
    x0 = rng.normal(size=n)
    got = box_qp(H, g, lo, hi, x0)
    x, status, free, _ = ref.box_qp(H, g, lo, hi, x0)
    assert got.status == status
    np.testing.assert_array_equal(got.free, free)
    # x solves H_ff x_f = -(g_f + H_fc x_c) on the free set, its clamped entries are bounds
    assert_twin(got.x, x, solve_tol(H), err_msg="x")


# ----------------------------------------------------------------------------- NIW


@given(dim=st.integers(2, 12), N=st.floats(0.0, 1e3), m=st.floats(0.1, 10), n0=st.floats(0.1, 10),
       log_kappa=log_kappas, offset=st.floats(0, 10), seed=seeds)
def test_niw_map(dim, N, m, n0, log_kappa, offset, seed):
    rng = np.random.default_rng(seed)
    kappa = 10**log_kappa
    mu_hat, mu0 = rng.normal(size=dim) + offset, rng.normal(size=dim)
    S_hat, Phi = spd(rng, dim, kappa), spd(rng, dim, kappa, 10 ** rng.uniform(-1, 1))
    mu, Sigma = niw_map(mu_hat, S_hat, N, Phi, mu0, m, n0)
    mu2, Sigma2 = ref.niw_map(mu_hat, S_hat, N, Phi, mu0, m, n0)
    d_mu, d_Sigma = niw_map_bound(mu_hat, S_hat, N, Phi, mu0, m, n0)  # sums, no solve: to their terms' size
    assert_twin(mu, mu2, atol=d_mu, err_msg="mu")
    assert_twin(Sigma, Sigma2, atol=d_Sigma, err_msg="Sigma")
    np.testing.assert_array_equal(Sigma, Sigma.T)


@given(dim=st.integers(2, 12), ridge=st.sampled_from([0.0, 1e-6, 0.3]), log_kappa=log_kappas, seed=seeds)
def test_condition_gaussian(dim, ridge, log_kappa, seed):
    rng = np.random.default_rng(seed)
    n_in = int(rng.integers(1, dim))
    mu, Sigma = rng.normal(size=dim) * 3, spd(rng, dim, 10**log_kappa, 10 ** rng.uniform(-1, 1))
    got = condition_gaussian(mu, Sigma, n_in, ridge)
    want = ref.condition_gaussian(mu, Sigma, n_in, ridge)
    tol, sizes = conditioning_tolerances(mu, Sigma, n_in, ridge, want[0])
    for name, g, w, size in zip(("Fxu", "fc", "cov"), got, want, sizes):
        assert_twin(g, w, tol, scale=size, err_msg=name)
    np.testing.assert_array_equal(got.cov, got.cov.T)


@given(dim=st.integers(2, 10), steps=st.integers(0, 25), offset=st.floats(0, 5), seed=seeds)
def test_online_niw_update_and_reset(dim, steps, offset, seed):
    rng = np.random.default_rng(seed)
    est, twin = OnlineNIW(dim), ref.OnlineNIW(dim)
    mean = rng.normal(size=dim) + offset
    D = spd(rng, dim, 10 ** rng.uniform(0, 3)) + np.outer(mean, mean)
    D = 0.5 * (D + D.T)
    est.reset(mean, D)
    twin.reset(mean, D)
    np.testing.assert_array_equal(est.mean, twin.mean)  # reset copies
    np.testing.assert_array_equal(est.second_moment, twin.second_moment)
    mag_mean, mag_D = np.abs(mean), np.abs(D)
    for _ in range(steps):
        p, beta = rng.normal(size=dim) + offset, float(rng.uniform(0, 1))
        est.update(p, beta)
        twin.update(p, beta)
        mag_mean = beta * mag_mean + (1 - beta) * np.abs(p)
        mag_D = beta * mag_D + (1 - beta) * np.outer(np.abs(p), np.abs(p))
    assert_twin(est.mean, twin.mean, atol=sum_tol(mag_mean, steps + 1), err_msg="mean")
    assert_twin(est.second_moment, twin.second_moment, atol=sum_tol(mag_D, steps + 1), err_msg="D")
    # S = D - mu mu^T cancels: to the size of its terms
    assert_twin(est.cov, twin.cov, atol=sum_tol(mag_D + np.outer(mag_mean, mag_mean), steps + 1), err_msg="cov")


# ----------------------------------------------------------------------------- the forgetting rule and the estimator step


def linear_tuples(rng: np.random.Generator, n: int, dx: int, du: int, noise: float) -> np.ndarray:
    A = rng.normal(size=(dx, dx)) * 0.5
    B = rng.normal(size=(dx, du))
    X, U = rng.normal(size=(n, dx)), rng.normal(size=(n, du))
    Xn = X @ A.T + U @ B.T + rng.normal(size=dx) + noise * rng.normal(size=(n, dx))
    return np.hstack([X, U, Xn])


@given(dx=st.integers(1, 5), du=st.integers(1, 3), log_kappa=log_kappas, n0=st.floats(0.2, 5),
       eta0=st.sampled_from([0.25, 8.0]), nu0=st.sampled_from([0.5, 1.0, 4.0]), ridge=st.sampled_from([0.0, 1e-6]),
       near=st.booleans(), seed=seeds)
def test_adapt_forgetting(dx, du, log_kappa, n0, eta0, nu0, ridge, near, seed):
    rng = np.random.default_rng(seed)
    d, n_in = 2 * dx + du, dx + du
    kappa = 10**log_kappa
    mu_hat, S_hat = rng.normal(size=d), spd(rng, d, kappa, 0.1)
    mu0, Phi = rng.normal(size=d), spd(rng, d, kappa, n0)
    xu = rng.normal(size=n_in)
    x = rng.normal(size=dx)
    if near:  # x close to the empirical prediction: the squared error cancels (rho small)
        x = ref.predict(mu_hat, S_hat, n_in, xu, 1.0, ridge) + 1e-4 * rng.normal(size=dx)
    options = ForgettingOptions(eta0=eta0, nu0=nu0, n_bounds=(0.1, 1e4), ridge=ridge)
    got = adapt_forgetting(mu_hat, S_hat, mu0, Phi, n0, xu, x, options)
    want = ref.adapt_forgetting(mu_hat, S_hat, mu0, Phi, n0, xu, x, options)
    tol = forgetting_tol(mu_hat, S_hat, mu0, Phi, n0, xu, x, options)
    assert_twin(tuple(got), want, atol=tol, err_msg="(beta, N, rho, err_emp, err_prior)")


def prior_params(rng: np.random.Generator, d: int, kappa: float) -> tuple[np.ndarray, np.ndarray, float, float]:
    n0 = float(rng.uniform(0.5, 2))
    return spd(rng, d, kappa, n0), rng.normal(size=d), float(rng.uniform(0.5, 2)), n0


@given(dx=st.integers(1, 4), du=st.integers(1, 3), steps=st.integers(1, 10), log_kappa=st.floats(0, 3),
       eta0=st.sampled_from([0.25, 8.0]), beta_init=st.floats(0.1, 0.99),
       order=st.sampled_from(["paper", "predict-first"]), seed=seeds)
def test_estimator_steps(dx, du, steps, log_kappa, eta0, beta_init, order, seed):
    rng = np.random.default_rng(seed)
    d = 2 * dx + du
    options = ForgettingOptions(eta0=eta0, beta_init=beta_init, n_bounds=(0.1, 1e3), order=order)
    P = linear_tuples(rng, 40, dx, du, noise=0.05)
    mean, cov = P.mean(axis=0) + 0.1 * rng.normal(size=d), spd(rng, d, 10**log_kappa, 0.3)
    est, twin = AdaptiveEstimator(dx, du, options), ref.AdaptiveEstimator(dx, du, options)
    est.reset(mean, cov)
    twin.reset(mean, cov)
    carried = 0.0
    for t in range(steps):
        Phi, mu0, m, n0 = prior_params(rng, d, 10**log_kappa)
        got = est.step(P[t], Phi, mu0, m, n0)
        want, tol, carried = estimator_twin_step(twin, t + 1, carried, P[t], Phi, mu0, m, n0)
        assert got.fell_back == twin.fell_back
        for name, g, w, s in zip(("Fxu", "fc", "cov"), got.dynamics, want, tol.scales):
            assert_twin(g, w, tol.rtol, scale=s, err_msg=f"step {t}: {name}")
        assert_twin(tuple(got.forgetting), twin.last, atol=tol.forgetting, err_msg=f"step {t}: forgetting")
        assert (est.beta, est.N) == (got.forgetting.beta, got.forgetting.N)


# ----------------------------------------------------------------------------- the plan's models


@given(T=st.integers(1, 10), dx=st.integers(1, 10), du=st.integers(1, 4), single=st.booleans(),
       drift=st.floats(0, 2), seed=seeds)
def test_rollout(T, dx, du, single, drift, seed):
    rng = np.random.default_rng(seed)
    F, f = stable_dynamics(rng, T, dx, du, drift=drift)
    if single:
        F, f = F[0], f[0]
    x0, U = rng.normal(size=dx), rng.normal(size=(T, du))
    got = rollout(x0, F, f, U)
    assert got is not None
    assert_twin(got, ref.rollout(x0, F, f, U), atol=rollout_bound(x0, F, f, U), err_msg="X")


@given(T=st.integers(1, 10), dx=st.integers(1, 10), du=st.integers(1, 4), seed=seeds)
def test_shift_along(T, dx, du, seed):
    rng = np.random.default_rng(seed)
    F, f = stable_dynamics(rng, T, dx, du)
    x0, U = rng.normal(size=dx), rng.normal(size=(T, du))
    X = ref.rollout(x0, F, f, U)[:T]
    fk, J = rng.normal(size=(T, dx)), rng.normal(size=(T, dx, dx + du))
    got = shift_along(F[0], f[0], fk, J, X, U)
    assert got is not None
    want = ref.shift_along(F[0], f[0], fk, J, X, U)
    dF, df = shift_bound(F[0], f[0], fk, J, X, U)
    assert_twin(got[0], want[0], atol=dF, err_msg="F")
    assert_twin(got[1], want[1], atol=df, err_msg="f")


def random_layout(rng: np.random.Generator, nq: int, points: int) -> tuple[StateLayout, int]:
    """The four slices (q, dq, points, their velocities) in a random order,
    with random gaps between them."""
    lengths = {"q": nq, "dq": nq, "points": 3 * points, "point_velocities": 3 * points}
    order = list(rng.permutation(list(lengths)))
    start, slices = int(rng.integers(0, 3)), {}
    for name in order:
        slices[name] = slice(start, start + lengths[name])
        start += lengths[name] + int(rng.integers(0, 3))
    return StateLayout(**slices), start


class LinearKinematics:
    """Points and Jacobians given outright (the rows' algebra does not care
    where they come from), with batch()."""

    def __init__(self, layout: StateLayout, P: np.ndarray, J: np.ndarray) -> None:
        self.layout, self._P, self._J = layout, P, J

    def __call__(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        raise AssertionError("kinematic_rows should use batch()")

    def batch(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self._P, self._J


@given(T=st.integers(1, 10), nq=st.integers(1, 4), points=st.integers(1, 3), du=st.integers(1, 3), seed=seeds)
def test_kinematic_rows(T, nq, points, du, seed):
    rng = np.random.default_rng(seed)
    layout, dx = random_layout(rng, nq, points)
    F, f = stable_dynamics(rng, T, dx, du, drift=0.5)
    X_next = rng.normal(size=(T, dx))
    P, J = rng.normal(size=(T, 3 * points)), rng.normal(size=(T, 3 * points, nq))
    got_F, got_f = kinematic_rows(F, f, X_next, LinearKinematics(layout, P, J))
    view = (layout.q.start, layout.dq.start, nq, layout.points.start, layout.point_velocities.start, 3 * points)
    want_F, want_f = ref.points_rows(view, F, f, X_next[:, layout.q], P, J)
    rows = np.zeros(dx, dtype=bool)
    rows[layout.points] = rows[layout.point_velocities] = True
    np.testing.assert_array_equal(got_F[:, ~rows], F[:, ~rows])  # the other rows are the model's own
    np.testing.assert_array_equal(got_f[:, ~rows], f[:, ~rows])
    dF, df = points_rows_bound(view, F, f, X_next[:, layout.q], P, J)
    assert_twin(got_F, want_F, atol=dF, err_msg="F")
    assert_twin(got_f, want_f, atol=df, err_msg="f")


# ----------------------------------------------------------------------------- the exploration draw


@given(n=st.integers(1, 10), log_kappa=log_kappas, log_scale=st.floats(-2, 2), scale=st.floats(1e-3, 10),
       seed=seeds)
def test_exploration_draw(n, log_kappa, log_scale, scale, seed):
    rng = np.random.default_rng(seed)
    Quu = spd(rng, n, 10**log_kappa, 10**log_scale)
    z = rng.normal(size=n)
    L = np.linalg.cholesky(Quu)
    tol = solve_tol(Quu)
    got = exploration_draw(Quu, z, scale)
    assert got is not None
    assert_twin(got, math.sqrt(scale) * np.linalg.solve(L.T, z), tol, err_msg="sqrt(scale) L^-T z")
    # the draw of z = L^T w is sqrt(scale) w: its covariance is scale Quu^-1 for z ~ N(0, I)
    w = rng.normal(size=n)
    assert_twin(exploration_draw(Quu, L.T @ w, scale), math.sqrt(scale) * w, tol, err_msg="L^T w")
    assert exploration_draw(-Quu, z, scale) is None


# ----------------------------------------------------------------------------- the cost


def cost_problem(rng: np.random.Generator, points: int, extra: int, du: int, log_kappa: float, with_q: bool,
                 spread: float):
    dx = 3 * points + extra
    starts = np.sort(rng.choice(extra + points, size=points, replace=False))
    point_index = [int(s + 2 * k) for k, s in enumerate(starts)]  # gaps of the unused entries, no overlap
    targets = rng.normal(size=(points, 3)) * 0.3
    R = spd(rng, du, 10**log_kappa, 10 ** rng.uniform(-2, 0))
    kw = dict(w=float(rng.uniform(0, 2)), v=float(rng.uniform(0, 0.05)), alpha=10 ** rng.uniform(-6, -3),
              terminal_weight=float(rng.uniform(0, 2)))
    if with_q:
        kw.update(Q=spd(rng, dx, 10**log_kappa, 10 ** rng.uniform(-2, 0)), x_ref=rng.normal(size=dx))
    cost = EndEffectorCost(dx, du, point_index, targets, R, **kw)
    twin = ref.EndEffectorCost(dx, du, point_index, targets, R, **kw)
    x = rng.normal(size=dx)
    x[twin._idx] = targets.ravel() + spread * rng.normal(size=3 * points)
    return cost, twin, x, rng.normal(size=du)


@given(points=st.integers(1, 3), extra=st.integers(0, 5), du=st.integers(1, 4), log_kappa=log_kappas,
       with_q=st.booleans(), spread=st.sampled_from([1e-4, 1e-2, 0.3, 2.0]), seed=seeds)
def test_end_effector_cost(points, extra, du, log_kappa, with_q, spread, seed):
    rng = np.random.default_rng(seed)
    cost, twin, x, u = cost_problem(rng, points, extra, du, log_kappa, with_q, spread)
    value, grad, hess = cost_bounds(twin, x, u)
    dx, tw = x.size, twin.terminal_weight
    assert_twin(cost.stage(x, u), twin.stage(x, u), atol=value, err_msg="stage")
    assert_twin(cost.terminal(x), twin.terminal(x), atol=tw * value + GAMMA * abs(twin.terminal(x)),
                err_msg="terminal")
    g, H = cost.expand(x, u)
    g2, H2 = twin.expand(x, u)
    assert_twin(g, g2, atol=grad, err_msg="gradient")
    assert_twin(H, H2, atol=hess, err_msg="Hessian")
    gt, Ht = cost.terminal_expand(x)
    gt2, Ht2 = twin.terminal_expand(x)
    assert_twin(gt, gt2, atol=tw * grad[:dx] + GAMMA * np.abs(gt2), err_msg="terminal gradient")
    assert_twin(Ht, Ht2, atol=tw * hess[:dx, :dx] + GAMMA * np.abs(Ht2), err_msg="terminal Hessian")


# ----------------------------------------------------------------------------- iLQR


@given(T=st.integers(1, 10), points=st.integers(1, 2), extra=st.integers(0, 4), du=st.integers(1, 4),
       limit=st.sampled_from([None, 0.3, 2.0]), gamma=st.sampled_from([1.0, 0.95]), log_kappa=st.floats(0, 3),
       seed=seeds)
def test_ilqr_solve_and_solve_step(T, points, extra, du, limit, gamma, log_kappa, seed):
    rng = np.random.default_rng(seed)
    cost, twin, _, _ = cost_problem(rng, points, extra, du, log_kappa, with_q=False, spread=0.1)
    dx = 3 * points + extra
    F, f = stable_dynamics(rng, T, dx, du, drift=0.05)
    x0, U0 = rng.normal(size=dx) * 0.3, rng.normal(size=(T, du)) * 0.1
    bounds = {} if limit is None else dict(u_min=-limit * np.ones(du), u_max=limit * np.ones(du))
    solver = ILQR(T, dx, du, gamma=gamma, max_iter=10, **bounds)
    got = solver.solve(x0, F, f, cost, U0)
    want = ref.ilqr(x0, F, f, twin, U0, gamma=gamma, max_iter=10, **bounds)
    assert int(got.status) == want.status
    assert got.iterations == want.iterations
    # every iteration solves against the Quu_t of its backward pass, at derivatives of the cost along
    # a nominal it computed, and rolls its result out
    tol = solve_tol(want.Quu, steps=T * (want.iterations + 1)) * cost_sharpness(twin, want.x)
    for name in ("x", "u", "K", "Quu"):
        assert_twin(getattr(got, name), getattr(want, name), tol, err_msg=name)
    # k, the step still to take, solves against a gradient in u that cancels near the optimum: to the
    # size of the controls it moves (each term of that gradient is about Quu u)
    assert_twin(got.k, want.k, tol, scale=float(np.max(np.abs(want.u))), err_msg="k")
    assert_twin(got.costs, want.costs, tol, err_msg="costs")
    step = solver.solve_step(x0, F, f, cost, U0)
    np.testing.assert_array_equal(step.u, got.u)  # the same solve, less copied out
    np.testing.assert_array_equal(step.Quu0, got.Quu[0])
    assert step.status == got.status


# ----------------------------------------------------------------------------- the network prior


def random_network(rng: np.random.Generator, npos: int, du: int, context: bool, activation: str,
                   hidden: tuple[int, int], decoupled: bool, substeps: int) -> DynamicsNet:
    """A network of random weights and normalisation (as tests/networks.py's random_net), of random sizes."""
    pos = list(rng.permutation(2 * npos))
    torch.manual_seed(int(rng.integers(2**31)))
    net = DynamicsNet(2 * npos, du, context, [int(i) for i in pos[:npos]], [int(i) for i in pos[npos:]],
                      substeps=substeps, hidden=hidden, activation=activation, decoupled=decoupled).double()
    net.rebuild_integration()
    n_in, n_acc = net.n_in, net.n_acc
    t = lambda a: torch.from_numpy(np.asarray(a, dtype=np.float64))  # noqa: E731
    net.set_normalisation(t(rng.normal(size=n_in)), t(0.5 + rng.uniform(size=n_in)), t(rng.normal(size=n_acc)),
                          t(0.5 + rng.uniform(size=n_acc)))
    return net.eval()


network_sizes = dict(npos=st.integers(1, 4), du=st.integers(1, 3), context=st.booleans(),
                     activation=st.sampled_from(["relu", "silu", "tanh"]),
                     hidden=st.tuples(st.integers(2, 12), st.integers(2, 12)), decoupled=st.booleans(),
                     substeps=st.integers(1, 5))


@given(T=st.integers(1, 6), seed=seeds, **network_sizes)
def test_dynamics_mlp_linearize(T, npos, du, context, activation, hidden, decoupled, substeps, seed):
    rng = np.random.default_rng(seed)
    net = random_network(rng, npos, du, context, activation, hidden, decoupled, substeps)
    dx = net.dx
    mlp = _core_network(net, dx, du, activation)
    Xp, Up, X, U = rng.normal(size=(T, dx)), rng.normal(size=(T, du)), rng.normal(size=(T, dx)), rng.normal(size=(T, du))
    f, J = mlp.linearize(Xp, Up, X, U)
    for t in range(T):
        with torch.inference_mode():
            ft, Jt = (a.numpy() for a in net.linearize(*(torch.from_numpy(a[t]) for a in (Xp, Up, X, U))))
        inputs = np.concatenate([Xp[t], Up[t], X[t], U[t]] if context else [X[t], U[t]])
        df, dJ, margin = network_bound(net, inputs)
        assume(margin > 1.0)  # a ReLU unit at zero to rounding: either side is right
        assert_twin(f[t], ft, atol=df, err_msg=f"f[{t}]")
        assert_twin(J[t], Jt, atol=dJ, err_msg=f"J[{t}]")


@given(H=st.integers(1, 8), seed=seeds, **network_sizes)
def test_dynamics_mlp_along_plan(H, npos, du, context, activation, hidden, decoupled, substeps, seed):
    """The plan's models from the network along the nominal: the warm start
    rolled out under the local model, the network linearised at each
    step's context (X[t-1], U[t-1], X[t], U[t]), the first given, shifted;
    against the twin's rollout, the torch module and the twin's shift."""
    rng = np.random.default_rng(seed)
    net = random_network(rng, npos, du, context, activation, hidden, decoupled, substeps)
    dx = net.dx
    mlp = _core_network(net, dx, du, activation)
    x, U = rng.normal(size=dx), rng.normal(size=(H, du))
    Fxu = stable_dynamics(rng, 1, dx, du)[0][0]
    fc = rng.normal(size=dx) * 0.1
    f0, J0 = rng.normal(size=dx), rng.normal(size=(dx, dx + du))
    got = mlp.along_plan(x, U, Fxu, fc, f0, J0)
    assert got is not None
    X = ref.rollout(x, Fxu, fc, U[: H - 1])
    dX = rollout_bound(x, Fxu, fc, U[: H - 1])
    fk, Jk = np.empty((H, dx)), np.empty((H, dx, dx + du))
    dfk, dJk = np.zeros((H, dx)), np.zeros((H, dx, dx + du))
    fk[0], Jk[0] = f0, J0
    for t in range(1, H):
        with torch.inference_mode():
            ft, Jt = net.linearize(*(torch.from_numpy(a) for a in (X[t - 1], U[t - 1], X[t], U[t])))
        fk[t], Jk[t] = ft.numpy(), Jt.numpy()
        ctx = [X[t - 1], U[t - 1], X[t], U[t]] if context else [X[t], U[t]]
        d_ctx = [dX[t - 1], 0 * U[t], dX[t], 0 * U[t]] if context else [dX[t], 0 * U[t]]
        dfk[t], dJk[t], margin = network_bound(net, np.concatenate(ctx), np.concatenate(d_ctx))
        assume(margin > 1.0)
    # the nominal's errors reach f through the network's Jacobian as well (dfk holds them within the net)
    want = ref.shift_along(Fxu, fc, fk, Jk, X, U)
    dF, df = shift_bound(Fxu, fc, fk, Jk, X, U, dfk, dJk, dX)
    assert_twin(got[0], want[0], atol=dF, err_msg="F")
    assert_twin(got[1], want[1], atol=df, err_msg="f")


# ----------------------------------------------------------------------------- the chain kinematics


def chain_xml(rng: np.random.Generator, bodies: int, sites: int) -> tuple[str, list[str], list[str]]:
    """A random tree of bodies (each a child of an earlier one or of the
    world), each with up to two hinge or slide joints at random anchors and
    axes (some with a reference value), random offsets and orientations;
    sites on random bodies."""
    def vec(n: int, s: float) -> str:
        return " ".join(f"{v:.6f}" for v in rng.normal(size=n) * s)

    children: dict[int, list[int]] = {-1: []}
    for b in range(bodies):
        children.setdefault(b, [])
        children[int(rng.integers(-1, b))].append(b)
    joints: list[str] = []
    site_names: list[str] = []
    site_of = {int(b): [] for b in rng.integers(0, bodies, size=sites)}
    for b in site_of:
        site_of[b] = [f"s{b}_{k}" for k in range(1 + int(rng.integers(0, 2)))]

    def body(b: int) -> str:
        xml = f'<body name="b{b}" pos="{vec(3, 0.3)}" quat="{vec(4, 1.0)}"><geom size="0.05"/>'
        for k in range(int(rng.integers(0, 3))):
            kind = "hinge" if rng.uniform() < 0.7 else "slide"
            name = f"j{b}_{k}"
            joints.append(name)
            ref_attr = f' ref="{rng.uniform(-0.5, 0.5):.4f}"' if rng.uniform() < 0.3 else ""
            xml += f'<joint name="{name}" type="{kind}" axis="{vec(3, 1.0)}" pos="{vec(3, 0.1)}"{ref_attr}/>'
        for s in site_of.get(b, []):
            site_names.append(s)
            xml += f'<site name="{s}" pos="{vec(3, 0.2)}"/>'
        return xml + "".join(body(c) for c in children[b]) + "</body>"

    xml = "<mujoco><worldbody>" + "".join(body(c) for c in children[-1]) + "</worldbody></mujoco>"
    return xml, joints, site_names


@given(bodies=st.integers(1, 6), sites=st.integers(1, 3), T=st.integers(1, 5), held=st.floats(0.5, 1.0),
       seed=seeds)
def test_chain_kinematics_batch(bodies, sites, T, held, seed):
    rng = np.random.default_rng(seed)
    xml, joints, site_names = chain_xml(rng, bodies, sites)
    m = mujoco.MjModel.from_xml_string(xml)
    names = [j for j in joints if rng.uniform() < held]  # the others stay at their reference in both
    assume(names)
    qpos = np.array([m.jnt_qposadr[m.joint(n).id] for n in names])
    dofs = np.array([m.jnt_dofadr[m.joint(n).id] for n in names])
    site_ids = np.array([m.site(s).id for s in site_names])
    chain = _chain_kinematics(m, qpos, site_ids)
    assert chain is not None and chain.nq == len(names) and chain.points == len(site_names)
    Q = rng.uniform(-2, 2, (T, len(names)))
    P, J = chain.batch(Q)
    d = mujoco.MjData(m)
    jac = np.zeros((3, m.nv))
    dP, dJ = chain_bound(m, Q)
    for t in range(T):
        d.qpos[:] = m.qpos0
        d.qpos[qpos] = Q[t]
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        assert_twin(P[t], d.site_xpos[site_ids].ravel(), atol=dP, err_msg=f"points[{t}]")
        for k, s in enumerate(site_ids):
            mujoco.mj_jacSite(m, d, jac, None, s)
            assert_twin(J[t, 3 * k:3 * k + 3], jac[:, dofs], atol=dJ, err_msg=f"J[{t}] of site {k}")

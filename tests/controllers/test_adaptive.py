"""The adaptive controller (adaptmpc.controllers.adaptive: AdaptiveMPC and
AdaptiveOptions). On a linear toy system where the truth is known, the local
model converges to the true (A, B, c) from a wrong prior and stays there
from an exact one; limits, bad observations and degenerate priors; the
variant's parts (the model along the plan, the divergence guard) and its
options. Under priors whose models are huge or not finite, act always gives
finite torques within the limits (a Hypothesis fuzz among them), keeps its
warm start and says what it fell back on; a prior of the wrong shape is
named; the returned action is the caller's; options and constructor
arguments are checked."""

from __future__ import annotations

from extras import requires

requires("test")

import dataclasses
import warnings

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from adaptmpc.controllers import AdaptiveMPC, AdaptiveOptions, Fallback, MPCOptions
from adaptmpc.core import DegenerateCovarianceError, EndEffectorCost
from adaptmpc.experiments.evaluate import evaluate
from adaptmpc.priors import LinearPrior, NIWParams, PriorContext
from adaptmpc.priors.base import LinearisedPrior

from point_mass import dataset, point_mass
from problems import point_cost as _cost

DX, DU = 6, 3
D = 2 * DX + DU
LIMIT = 5.0


def controller(prior, seed=0, explore=0.0, **options):
    cost = EndEffectorCost(6, 3, [0], np.array([[0.3, -0.2, 0.1]]), 1e-3 * np.eye(3), Q=np.diag([0, 0, 0, 0.01, 0.01, 0.01]))
    return AdaptiveMPC(prior, cost, AdaptiveOptions(planner=MPCOptions(explore_scale=explore), **options), seed=seed,
                       u_min=-5 * np.ones(3), u_max=5 * np.ones(3))


def run(ctl, A, B, c, steps, rng):
    x = np.zeros(6)
    ctl.reset(x)
    errors = []
    for _ in range(steps):
        u = ctl.act(x)
        errors.append(np.abs(ctl.model.Fxu - np.hstack([A, B])).max() + np.abs(ctl.model.fc - c).max())
        x = A @ x + B @ u + c
    return x, np.array(errors)


def test_converges_to_the_true_model_from_a_wrong_prior():
    rng = np.random.default_rng(0)
    A, B, c = point_mass(1.0, np.array([0.5, -0.3, 0.8]))
    Aw, Bw, cw = point_mass(4.0, np.zeros(3))
    prior = LinearPrior.fit(dataset(Aw, Bw, cw, 2000, rng))
    # Closed-loop data identify the model only as far as they excite it: explore.
    ctl = controller(prior, explore=1.0)
    _, errors = run(ctl, A, B, c, 200, rng)
    assert errors[0] > 0.05  # the prior alone is wrong
    assert np.median(errors[-20:]) < 0.15 * errors[0]
    assert np.median(errors[-20:]) < np.median(errors[20:40])  # still improving, not luck


def test_stays_at_the_truth_from_an_exact_prior():
    rng = np.random.default_rng(1)
    A, B, c = point_mass(1.0, np.array([0.5, -0.3, 0.8]))
    prior = LinearPrior.fit(dataset(A, B, c, 2000, rng))
    ctl = controller(prior)
    x, errors = run(ctl, A, B, c, 60, rng)
    assert errors.max() < 5e-3 and np.median(errors) < 1e-3
    assert np.linalg.norm(x[:3] - np.array([0.3, -0.2, 0.1])) < 0.01  # and it reaches the target


def test_records_stay_within_their_bounds_and_actions_within_the_limits():
    rng = np.random.default_rng(2)
    A, B, c = point_mass(1.0, np.array([2.0, 0.0, 0.0]))
    prior = LinearPrior.fit(dataset(*point_mass(3.0, np.zeros(3)), 1000, rng))
    ctl = controller(prior, explore=1e-2, seed=3)
    x = np.zeros(6)
    ctl.reset(x)
    for _ in range(40):
        u = ctl.act(x)
        assert np.all(np.abs(u) <= 5.0)
        x = A @ x + B @ u + c
    recs = ctl.records[1:]
    (b_lo, b_hi), (n_lo, n_hi) = ctl.forgetting.beta_bounds, ctl.forgetting.n_bounds
    assert (b_lo, b_hi, n_lo, n_hi) == (0.1, 0.99, 0.1, 1e4)  # the documented defaults
    assert all(b_lo <= r.beta <= b_hi and n_lo <= r.N <= n_hi for r in recs)
    assert all(np.isfinite(r.rho) for r in recs)
    # the prior is wrong, so the data soon predict better: rho < 1 and N grows above the prior's weight
    assert np.median([r.rho for r in recs[10:]]) < 1.0


def test_reset_forgets_everything():
    rng = np.random.default_rng(4)
    A, B, c = point_mass(1.0, np.zeros(3))
    ctl = controller(LinearPrior.fit(dataset(A, B, c, 500, rng)), explore=1e-3, seed=5)
    _, first = run(ctl, A, B, c, 10, rng)
    actions_a = [ctl.act(np.zeros(6)) for _ in range(1)]
    _, second = run(ctl, A, B, c, 10, rng)
    np.testing.assert_array_equal(first, second)
    assert len(ctl.records) == 10 and actions_a


def test_bad_observations_are_rejected():
    rng = np.random.default_rng(5)
    ctl = controller(LinearPrior.fit(dataset(*point_mass(1.0, np.zeros(3)), 500, rng)))
    with pytest.raises(ValueError, match="x contains NaN or inf"):
        ctl.act(np.array([0, 0, np.nan, 0, 0, 0.0]))
    with pytest.raises(ValueError, match=r"x must have shape \(6,\)"):
        ctl.act(np.zeros(5))


class _FixedPrior:
    def __init__(self, Phi, mean, cov):
        self.dim = Phi.shape[0]
        self.params = NIWParams(Phi=Phi, mu0=np.zeros(self.dim), m=1.0, n0=1.0)
        self._moments = (mean, cov)

    def evaluate(self, context):
        return self.params

    def moments(self):
        return self._moments


def test_singular_covariances_are_handled_or_rejected_as_documented():
    d = 15
    # singular moments, positive-definite prior: the posterior is usable
    ctl = controller(_FixedPrior(np.eye(d), np.zeros(d), np.zeros((d, d))))
    assert np.all(np.isfinite(ctl.act(np.zeros(6)))) and ctl.records[-1].fallback == Fallback(0)
    # singular everything: the conditioning ridge still gives a (zero) model
    ctl = controller(_FixedPrior(np.zeros((d, d)), np.zeros(d), np.zeros((d, d))))
    assert np.all(np.isfinite(ctl.act(np.zeros(6))))
    # an indefinite prior and singular moments at the first step: no model can
    # be formed and there is no earlier one to keep -> zero torque, recorded
    ctl = controller(_FixedPrior(-np.eye(d), np.zeros(d), np.zeros((d, d))))
    np.testing.assert_array_equal(ctl.act(np.zeros(6)), np.zeros(3))
    assert ctl.records[-1].fallback == Fallback.NO_MODEL and ctl.records[-1].status == "NO_MODEL"
    # moments that are not a covariance are refused at reset, naming the argument
    with pytest.raises(ValueError, match="cov must be positive semi-definite"):
        controller(_FixedPrior(np.eye(d), np.zeros(d), -np.eye(d)))


class _BrokenPrior(_FixedPrior):
    """A prior with a bug: its Phi has the wrong shape."""

    def evaluate(self, context):
        return NIWParams(Phi=np.eye(self.dim - 1), mu0=np.zeros(self.dim), m=1.0, n0=1.0)


class _DegenerateEstimator:
    """Stands in for the estimator: every posterior is degenerate."""

    def __init__(self, real):
        self.real = real

    def __getattr__(self, name):
        return getattr(self.real, name)

    def posterior(self, *args):
        raise DegenerateCovarianceError("degenerate")

    step = posterior


def test_only_numerical_failures_are_handled_inside_a_step():
    d = 15
    # a degenerate posterior falls back to the prior's model and says so
    ctl = controller(_FixedPrior(np.eye(d), np.zeros(d), np.eye(d)))
    ctl.estimator = _DegenerateEstimator(ctl.estimator)
    ctl.act(np.zeros(6))
    assert ctl.records[-1].fallback == Fallback.PRIOR_ONLY
    # a bug (a wrong shape) is not a numerical failure: it is raised, not logged and skipped
    ctl = controller(_BrokenPrior(np.eye(d), np.zeros(d), np.eye(d)))
    with pytest.raises(ValueError, match=r"the prior \(_BrokenPrior\) returned Phi of shape \(14, 14\).*expected \(15, 15\)"):
        ctl.act(np.zeros(6))


def test_the_controller_rejects_bad_limits_and_types_at_construction():
    from adaptmpc import AdaptiveMPC, ForgettingOptions, LinearPrior
    from adaptmpc.core import EndEffectorCost

    prior = LinearPrior(np.zeros(15), np.eye(15))
    cost = EndEffectorCost(6, 3, [0], np.zeros((1, 3)), np.eye(3))
    with pytest.raises(ValueError, match="u_min must be < u_max"):
        AdaptiveMPC(prior, cost, u_min=np.ones(3), u_max=-np.ones(3))
    with pytest.raises(ValueError, match="u_min and u_max must be given together"):
        AdaptiveMPC(prior, cost, u_min=np.ones(3))
    from adaptmpc.controllers import AdaptiveOptions

    with pytest.raises(TypeError, match="forgetting must be ForgettingOptions"):
        AdaptiveOptions(forgetting={"eta0": 8.0})  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"prior.dim must be 2 dX \+ dU = 15"):
        AdaptiveMPC(LinearPrior(np.zeros(14), np.eye(14)), cost)
    AdaptiveMPC(prior, cost, AdaptiveOptions(forgetting=ForgettingOptions(eta0=4.0)))


def test_boolean_options_refuse_truthy_values():
    from adaptmpc.controllers import AdaptiveMPC, AdaptiveOptions
    from adaptmpc.envs.taskfile import load_task

    for field in ("adapt", "kinematic_rows"):
        for value in ("no", 0, 1, None):
            with pytest.raises(TypeError, match=f"{field} must be a bool"):
                AdaptiveOptions(**{field: value})
    with pytest.raises(TypeError):
        AdaptiveMPC(None, None, adapt="no")  # type: ignore[call-arg]
    with pytest.raises(TypeError, match="progress must be a bool"):
        evaluate(["stack-square"], ["zero"], [0], "unused", progress="no")  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="check_reach must be a bool"):
        load_task("unused.toml", check_reach="no")  # type: ignore[arg-type]


# ----------------------------------------------------------------------------- huge and non-finite models


class _Prior:
    """A prior whose NIW parameters are given, step by step."""

    def __init__(self, params):
        self.dim = D
        self.params = list(params)
        self.calls = 0

    def evaluate(self, context):
        p = self.params[min(self.calls, len(self.params) - 1)]
        self.calls += 1
        return p

    def moments(self):
        return np.zeros(D), np.eye(D)


def _gaussian(scale, rng):
    """NIW parameters of x' = J [x; u] with J ~ scale N(0, 1)."""
    J = scale * rng.standard_normal((DX, DX + DU))
    S = np.eye(D)
    S[DX + DU:, : DX + DU], S[: DX + DU, DX + DU:] = J, J.T
    with np.errstate(over="ignore", invalid="ignore"):
        S[DX + DU:, DX + DU:] = J @ J.T + np.eye(DX)
    return NIWParams(Phi=S, mu0=np.zeros(D), m=1.0, n0=1.0)


def _controller(prior, adapt=True, explore=1e-3):
    options = AdaptiveOptions(adapt=adapt, planner=MPCOptions(horizon=8, max_iter=5, explore_scale=explore))
    return AdaptiveMPC(prior, _cost(), options, u_min=-LIMIT * np.ones(DU), u_max=LIMIT * np.ones(DU), seed=0)


@pytest.mark.parametrize("adapt", [True, False])
@pytest.mark.parametrize("scale", [1e30, 1e150, 1e160])
def test_act_gives_finite_torques_under_a_huge_model(scale, adapt):
    ctl = _controller(_Prior([_gaussian(scale, np.random.default_rng(0))]), adapt=adapt)
    x = np.zeros(DX)
    for _ in range(5):
        u = ctl.act(x)
        assert np.all(np.isfinite(u)) and np.all(np.abs(u) <= LIMIT)
        x = x + 0.01
    assert all(r.fallback for r in ctl.records[1:])  # each step says what it fell back on


def test_act_gives_finite_torques_under_a_prior_that_is_not_finite():
    bad = NIWParams(Phi=np.full((D, D), np.nan), mu0=np.zeros(D), m=1.0, n0=1.0)
    ctl = _controller(_Prior([bad]))
    np.testing.assert_array_equal(ctl.act(np.zeros(DX)), 0.0)
    assert str(ctl.records[-1].fallback) == "prior-not-finite+no-model"
    good = _Prior([_gaussian(0.1, np.random.default_rng(1)), bad])
    ctl = _controller(good, explore=0.0)
    ctl.act(np.zeros(DX))
    model = ctl.model
    u = ctl.act(np.zeros(DX))
    assert np.all(np.isfinite(u)) and ctl.model is model  # the previous model, kept
    assert str(ctl.records[-1].fallback) == "prior-not-finite"


def test_a_huge_model_does_not_poison_the_warm_start():
    rng = np.random.default_rng(2)
    sane = _gaussian(0.1, rng)
    ctl = _controller(_Prior([sane, _gaussian(1e30, rng), sane, sane]), adapt=False, explore=0.0)
    x = 0.05 * np.ones(DX)
    ctl.act(x)
    warm = ctl.planner.U.copy()
    u = ctl.act(x)  # the huge model: the plan is not kept
    assert Fallback.PLANNER_NOT_FINITE in ctl.records[-1].fallback
    np.testing.assert_array_equal(u, warm[0])  # the previous plan's next action
    assert np.all(np.isfinite(ctl.planner.U)) and np.all(np.abs(ctl.planner.U) <= LIMIT)
    ctl.act(x)  # a sane model again: planning resumes
    assert str(ctl.records[-1].fallback) == "" and ctl.records[-1].status != "NON_FINITE"


@given(
    scale=st.sampled_from([0.0, 1e-300, 1e-8, 1.0, 1e8, 1e30, 1e100, 1e150, 1e155, 1e300]),
    kind=st.sampled_from(["gaussian", "indefinite", "zero", "nan", "inf", "huge-mean"]),
    x_scale=st.sampled_from([0.0, 1e-3, 1.0, 1e6, 1e30, 1e150, 1e151, np.inf]),
    adapt=st.booleans(),
    n0=st.sampled_from([1e-300, 1e-10, 1.0, 1e10, 1e300]),
    m=st.sampled_from([1e-300, 1.0, 1e300]),
    seed=st.integers(0, 2**16),
)
def test_act_fuzz_always_finite_torques_within_the_limits(scale, kind, x_scale, adapt, n0, m, seed):
    rng = np.random.default_rng(seed)
    if kind == "gaussian":
        params = dataclasses.replace(_gaussian(scale, rng), n0=n0, m=m)
    else:
        Phi = {"indefinite": -scale * np.eye(D), "zero": np.zeros((D, D))}.get(kind, np.eye(D))
        mu0 = scale * rng.standard_normal(D) if kind == "huge-mean" else np.zeros(D)
        if kind in ("nan", "inf"):
            Phi = Phi.copy()
            Phi[rng.integers(D), rng.integers(D)] = np.nan if kind == "nan" else np.inf
        params = NIWParams(Phi=Phi, mu0=mu0, m=m, n0=n0)
    ctl = _controller(_Prior([params, _gaussian(1.0, rng), params]), adapt=adapt)
    for _ in range(3):
        x = x_scale * rng.standard_normal(DX)
        if not np.all(np.isfinite(x)) or np.max(np.abs(x)) > 1e150:
            with pytest.raises(ValueError, match="x contains NaN or inf|x has entries beyond"):
                ctl.act(x)
            continue
        u = ctl.act(x)
        assert u.shape == (DU,) and np.all(np.isfinite(u)) and np.all(np.abs(u) <= LIMIT)


def test_a_prior_whose_phi_over_n0_overflows_falls_back_and_a_malformed_one_is_named():
    huge = NIWParams(Phi=1e300 * np.eye(D), mu0=np.zeros(D), m=1.0, n0=1e-10)
    for adapt in (True, False):
        ctl = _controller(_Prior([huge]), adapt=adapt)
        assert np.all(np.isfinite(ctl.act(np.zeros(DX))))
        assert str(ctl.records[-1].fallback) == "prior-not-finite+no-model"
    for n0 in (0.0, -1.0, float("nan"), float("inf")):
        ctl = _controller(_Prior([NIWParams(Phi=np.eye(D), mu0=np.zeros(D), m=1.0, n0=n0)]))
        with pytest.raises(ValueError, match=r"the prior \(_Prior\) returned n0 = .*, expected a finite number > 0"):
            ctl.act(np.zeros(DX))


def test_the_returned_action_is_the_callers_to_change():
    ctl = _controller(_Prior([_gaussian(0.1, np.random.default_rng(0))]), explore=0.0)
    u = ctl.act(np.zeros(DX))
    u_taken = u.copy()
    u[:] = 1e6
    np.testing.assert_array_equal(ctl.u_prev, u_taken)


def test_act_refuses_a_complex_state():
    ctl = _controller(_Prior([_gaussian(0.1, np.random.default_rng(0))]))
    with pytest.raises(TypeError, match="x must be a real array, got dtype complex128"):
        ctl.act(np.zeros(DX) + 1j)


def _linearised(dx, du, f, J):
    """A linearised prior (as the network and GP priors are) whose model
    is x' = J [x; u] + f everywhere."""
    from adaptmpc.priors.base import LinearisedPrior

    class Given(LinearisedPrior):
        dim = 2 * dx + du

        def __init__(self):
            self.dx, self.du, self.alpha, self.S_res, self.n0, self.m = dx, du, 1.0, np.eye(dx), 1.0, 1.0
            self.mean, self.cov = np.zeros(self.dim), np.eye(self.dim)

        def moments(self):
            return self.mean, self.cov

        def linearize(self, context):
            return f, J

        def linearize_along(self, X_prev, U_prev, X, U):
            T = len(X)
            return np.broadcast_to(f, (T, *np.shape(f))).copy(), np.broadcast_to(J, (T, *np.shape(J))).copy()

    return Given()


def test_a_prior_that_returns_the_wrong_shape_is_named():
    from adaptmpc.controllers import AdaptiveMPC, AdaptiveOptions

    dx, du = 6, 3
    skewed = _linearised(dx, du, np.zeros(dx + 1), np.zeros((dx, dx + du)))
    mpc = AdaptiveMPC(skewed, _cost(dx, du), AdaptiveOptions())
    with pytest.raises(ValueError, match=r"Given.linearize returned f of shape \(7,\)"):
        mpc.act(np.zeros(dx))


@pytest.mark.parametrize("adapt", [True, False])
@pytest.mark.parametrize("horizon_model", ["one-model", "along-plan"])
@pytest.mark.parametrize("scale", [1e150, 1e160, 1e300])
def test_a_step_under_an_overflowing_model_raises_no_numpy_warning(adapt, horizon_model, scale):
    from adaptmpc.controllers import AdaptiveMPC, AdaptiveOptions, MPCOptions

    dx, du = 6, 3
    rng = np.random.default_rng(0)
    prior = _linearised(dx, du, scale * rng.standard_normal(dx), scale * rng.standard_normal((dx, dx + du)))
    options = AdaptiveOptions(adapt=adapt, horizon_model=horizon_model, planner=MPCOptions(horizon=8, max_iter=3))
    mpc = AdaptiveMPC(prior, _cost(dx, du), options, u_min=-5 * np.ones(du), u_max=5 * np.ones(du), seed=0)
    x = np.zeros(dx)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for _ in range(5):
            u = mpc.act(x)
            assert np.all(np.isfinite(u))
            x = x + 1e3


# ----------------------------------------------------------------------------- our variant's parts


class ModelPrior(LinearisedPrior):
    """A linearised prior of a known model f(x, u) (the network prior's
    form): linear when ``bend`` is 0, else with a state-dependent Jacobian."""

    def __init__(self, A, B, c, bend=0.0):
        self.A, self.B, self.c, self.bend = A, B, c, bend
        self.dx, self.du = B.shape
        self.dim = 2 * self.dx + self.du
        self.alpha, self.n0, self.m = 0.1, 1.0, 1.0
        self.S_res = 1e-6 * np.eye(self.dx)
        self.mean, self.cov = np.zeros(self.dim), np.eye(self.dim)

    def linearize(self, context):
        x, u = np.asarray(context.x, float), np.asarray(context.u, float)
        s = 1.0 + self.bend * float(np.sum(x[:3] ** 2))  # the torque gain grows with |p|^2
        J = np.hstack([self.A, s * self.B])
        f = self.A @ x + s * self.B @ u + self.c
        if self.bend:
            J[:, :3] += self.bend * 2.0 * np.outer(self.B @ u, x[:3])
        return f, J


def spy_plans(ctl):
    """Records the (F, f) stacks every plan is made under."""
    seen, plan = [], ctl.planner.plan

    def spy(x, F, f):
        seen.append((np.array(F), np.array(f)))
        return plan(x, F, f)

    ctl.planner.plan = spy
    return seen


def test_with_a_linear_prior_and_linear_dynamics_the_time_varying_model_is_the_single_model():
    rng = np.random.default_rng(3)
    A, B, c = point_mass(1.0, np.array([0.5, -0.3, 0.8]))
    prior = ModelPrior(*point_mass(2.0, np.zeros(3)))  # wrong, so the posterior moves away from it
    runs = []
    for tv in (False, True):
        cost = EndEffectorCost(6, 3, [0], np.array([[0.3, -0.2, 0.1]]), 1e-3 * np.eye(3),
                               Q=np.diag([0, 0, 0, 0.01, 0.01, 0.01]))
        options = AdaptiveOptions(planner=MPCOptions(explore_scale=0.5),
                                  horizon_model="along-plan" if tv else "one-model")
        ctl = AdaptiveMPC(prior, cost, options, seed=4, u_min=-5 * np.ones(3), u_max=5 * np.ones(3))
        seen = spy_plans(ctl)
        x, us = np.zeros(6), []
        ctl.reset(x)
        for _ in range(40):
            u = ctl.act(x)
            us.append(u)
            x = A @ x + B @ u + c
        runs.append((np.array(us), seen, ctl))
    (u_single, seen_single, _), (u_tv, seen_tv, ctl_tv) = runs
    assert all(F.ndim == 2 for F, _ in seen_single)
    for (F1, f1), (F2, f2) in zip(seen_single, seen_tv):
        assert F2.shape == (15, 6, 9) and f2.shape == (15, 6)
        np.testing.assert_allclose(F2, np.broadcast_to(F1, F2.shape), atol=1e-12)
        np.testing.assert_allclose(f2, np.broadcast_to(f1, f2.shape), atol=1e-12)
    np.testing.assert_allclose(u_tv, u_single, atol=1e-9)
    assert not any(r.fallback for r in ctl_tv.records)


def test_the_time_varying_model_carries_the_posterior_offset_along_the_prior():
    A, B, c = point_mass(1.0, np.zeros(3))
    prior = ModelPrior(A, B, c, bend=0.5)
    cost = EndEffectorCost(6, 3, [0], np.array([[0.3, -0.2, 0.1]]), 1e-3 * np.eye(3))
    ctl = AdaptiveMPC(prior, cost, AdaptiveOptions(planner=MPCOptions(explore_scale=0.0), horizon_model="along-plan"),
                      u_min=-5 * np.ones(3), u_max=5 * np.ones(3))
    seen = spy_plans(ctl)
    x = np.array([0.2, 0.1, -0.1, 0.0, 0.0, 0.0])
    ctl.reset(x)
    for _ in range(6):
        u = ctl.act(x)
        x = A @ x + (1.0 + 0.5 * float(np.sum(x[:3] ** 2))) * (B @ u) + c
    F, f = seen[-1]
    model = ctl.model  # the posterior planned under at the current step
    np.testing.assert_allclose(F[0], model.Fxu, atol=1e-12)  # the current step's model is the posterior
    np.testing.assert_allclose(f[0], model.fc, atol=1e-12)
    # every later step: the posterior plus the prior's change of Jacobian along the nominal
    assert not np.allclose(F[5], F[0])  # the prior's Jacobian varies along the plan


def test_the_divergence_guard_plans_under_the_prior_after_an_injected_model_error():
    from adaptmpc.core import condition_gaussian

    rng = np.random.default_rng(5)
    A, B, c = point_mass(1.0, np.array([0.5, -0.3, 0.8]))
    prior = LinearPrior.fit(dataset(*point_mass(2.0, np.zeros(3)), 2000, rng))  # a wrong prior
    runs = {}
    for guard, inject in ((None, True), (3.0, True), (3.0, False)):
        ctl = controller(prior, guard=guard)
        seen = spy_plans(ctl)
        x = np.zeros(6)
        ctl.reset(x)
        for t in range(12):
            if t == 8 and inject:  # a local model gone wrong: it mispredicts the next state by a lot
                ctl.model = ctl.model._replace(fc=ctl.model.fc + 1.0)
            if t == 8:
                x8 = x
            u = ctl.act(x)
            x = A @ x + B @ u + c
        runs[guard, inject] = ([r.fallback for r in ctl.records], seen, x8, ctl)
    assert not any(Fallback.GUARD in f for f in runs[None, True][0])  # off: the wrong model is planned under
    tags, seen, x8, ctl = runs[3.0, True]
    assert tags[8] == Fallback.GUARD and runs[3.0, False][0][8] != Fallback.GUARD  # the injected error trips it
    assert tags[9] != Fallback.GUARD  # and the next step's own model is trusted again
    assert str(tags[8]) == "guard" and str(Fallback.FORGETTING | Fallback.PRIOR_ONLY) == "forgetting+prior-only"
    params = prior.evaluate(PriorContext(x=x8, u=np.zeros(3)))
    own = condition_gaussian(params.mu0, params.Phi / params.n0, 9, ctl.forgetting.ridge)
    np.testing.assert_allclose(seen[8][0], own.Fxu, atol=1e-12)  # planned under the prior's own model
    np.testing.assert_allclose(seen[8][1], own.fc, atol=1e-12)


def test_the_variant_options_are_checked():
    rng = np.random.default_rng(6)
    A, B, c = point_mass(1.0, np.zeros(3))
    prior = LinearPrior.fit(dataset(A, B, c, 200, rng))
    cost = EndEffectorCost(6, 3, [0], np.array([[0.3, -0.2, 0.1]]), 1e-3 * np.eye(3))
    with pytest.raises(TypeError, match="horizon_model 'along-plan' needs a prior that can be linearised"):
        AdaptiveMPC(prior, cost, AdaptiveOptions(horizon_model="along-plan"))
    with pytest.raises(ValueError, match="horizon_model must be one of one-model, along-plan"):
        AdaptiveOptions(horizon_model="tv")
    for name in ("adapt", "kinematic_rows"):
        for bad in (1, "no", None):
            with pytest.raises(TypeError, match=f"{name} must be a bool"):
                AdaptiveOptions(**{name: bad})
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="guard must be None or a finite number > 0"):
            AdaptiveOptions(guard=bad)
    for bad in (True, "3"):
        with pytest.raises(TypeError, match="guard must be a real number"):
            AdaptiveOptions(guard=bad)
    with pytest.raises(ValueError, match="guard needs adapt=True"):
        AdaptiveOptions(guard=3.0, adapt=False)
    with pytest.raises(TypeError, match=r"options must be AdaptiveOptions, got MPCOptions \(the planner's MPCOptions go"):
        AdaptiveMPC(prior, cost, MPCOptions())  # type: ignore[arg-type]
    # a variant is a value: the options are stored as given and compose the stages
    import dataclasses

    base = AdaptiveOptions(guard=3.0)
    ctl = AdaptiveMPC(prior, cost, dataclasses.replace(base, guard=None))
    assert ctl.options == AdaptiveOptions() and base.guard == 3.0
    assert [type(s).__name__ for s in base.model_stages()] == ["Guard", "FiniteModel"]
    assert [type(s).__name__ for s in AdaptiveOptions().plan_stages(None)] == ["OneModel"]
    from adaptmpc.core import ForgettingOptions

    with pytest.raises(TypeError, match="order must be a str"):
        ForgettingOptions(order=1)

"""The adaptive controller on a linear toy system where the truth is known:
the local model converges to the true (A, B, c) from a wrong prior and stays
there from an exact one; limits, bad observations and degenerate priors."""

from __future__ import annotations

import numpy as np
import pytest

from adaptmpc.controllers import AdaptiveMPC, AdaptiveOptions, Fallback, MPCOptions
from adaptmpc.core import DegenerateCovarianceError, EndEffectorCost
from adaptmpc.data import TransitionDataset
from adaptmpc.priors import GMMPrior, LinearPrior, NIWParams, PriorContext, gmm_components
from adaptmpc.priors.base import LinearisedPrior

DT = 0.05


def point_mass(mass: float, bias: np.ndarray):
    """x = [p (3), v (3)], u = force (3), semi-implicit Euler, constant force bias."""
    A = np.eye(6)
    A[:3, 3:] = DT * np.eye(3)
    B = np.zeros((6, 3))
    B[3:] = DT / mass * np.eye(3)
    B[:3] = DT * DT / mass * np.eye(3)
    c = B @ bias
    return A, B, c


def dataset(A, B, c, n, rng, task="other"):
    x = rng.normal(size=(n, 6)) * 0.3
    u = rng.normal(size=(n, 3)) * 2.0
    return TransitionDataset(x, u, x @ A.T + u @ B.T + c, np.full(n, task), np.arange(n) // 50)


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


def test_gmm_prior_gives_a_valid_niw_and_the_documented_component_rule():
    rng = np.random.default_rng(6)
    data = TransitionDataset.concatenate([
        dataset(*point_mass(1.0, np.zeros(3)), 1500, rng, "a"),
        dataset(*point_mass(5.0, np.array([1.0, 0, 0])), 1500, rng, "b"),
    ])
    # one component per 3 (d + 1)(d + 2)/2 samples, 1..20: 408 samples per component at d = 15
    assert gmm_components(816, 15) == 2 and gmm_components(3000, 15) == 7 and gmm_components(80_000, 71) == 10
    assert gmm_components(10**6, 15) == 20 and gmm_components(10, 15) == 1
    prior = GMMPrior.fit(data, seed=0)
    params = prior.evaluate(PriorContext(x=np.zeros(6), u=np.zeros(3), x_prev=np.zeros(6), u_prev=np.ones(3)))
    np.testing.assert_allclose(params.Phi, params.Phi.T)
    assert np.linalg.eigvalsh(params.Phi).min() > 0 and params.m == params.n0 == 1.0


def test_hold_one_out_split_never_contains_the_held_out_task(tmp_path):
    rng = np.random.default_rng(7)
    data = TransitionDataset.concatenate([dataset(*point_mass(1.0, np.zeros(3)), 100, rng, t) for t in ("a", "b", "c")])
    data.save(tmp_path / "shard-000.npz", meta={"note": "test"})
    loaded = TransitionDataset.load(tmp_path)
    assert len(loaded) == 300 and loaded.tasks == ["a", "b", "c"]
    split = loaded.excluding("b")
    assert "b" not in set(split.task.tolist()) and len(split) == 200


def test_collection_is_labelled_resumable_and_loads(tmp_path):
    from adaptmpc.experiments.collect import FREE, collect

    counts = collect(tmp_path, episodes_per_task=1, free_motion=1, max_steps=10, tasks=("insert-cross",), progress=False)
    assert counts == {"insert-cross": 10, FREE: 10}
    again = collect(tmp_path, episodes_per_task=1, free_motion=1, max_steps=10, tasks=("insert-cross",), progress=False)
    assert sum(again.values()) == 0  # nothing collected twice
    data = TransitionDataset.load(tmp_path)
    assert data.tasks == [FREE, "insert-cross"] and len(data) == 20
    np.testing.assert_array_equal(data.x[1:10], data.x_next[0:9])  # consecutive transitions of one episode
    assert len(data.excluding("insert-cross")) == 10


def test_free_motion_is_collected_without_contacts_at_a_drawn_speed(tmp_path):
    import json

    import mujoco

    from adaptmpc.experiments.collect import FREE, POLICY, collect, collection_env

    contact = int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    assert collection_env(FREE, 5).model.opt.disableflags & contact
    assert not collection_env("insert-cross", 5).model.opt.disableflags & contact
    collect(tmp_path, episodes_per_task=1, free_motion=2, max_steps=5, tasks=("insert-cross",), progress=False)
    assert json.loads((tmp_path / "collection.json").read_text()) == {"policy": POLICY}
    metas = []
    for shard in sorted(tmp_path.rglob("ep-*.npz")):
        with np.load(shard) as z:
            metas.append(json.loads(str(z["meta"])))
    free = [m for m in metas if m["kind"] == FREE]
    task = [m for m in metas if m["kind"] != FREE]
    assert len(free) == 2 and all(not m["contacts"] and 0.15 <= m["speed"] <= 1 and 0.3 <= m["spread"] <= 1.5
                                  for m in free)
    assert len(task) == 1 and 1e-3 <= task[0]["explore_scale"] <= 1e-2
    assert free[0]["speed"] != free[1]["speed"]  # drawn per episode
    assert all(isinstance(m["controller_warnings"], int) for m in metas)


def test_collection_counts_the_controllers_warnings_instead_of_printing_each(tmp_path, caplog):
    from adaptmpc.experiments.collect import collect

    import json

    collect(tmp_path, episodes_per_task=2, free_motion=0, max_steps=60, tasks=("insert-cylinder",), progress=False)
    counted = 0
    for shard in tmp_path.rglob("ep-*.npz"):
        with np.load(shard) as z:
            counted += json.loads(str(z["meta"]))["controller_warnings"]
    assert counted > 0  # these episodes do warn (seeds 10000, 10001: 2 and 4 times)
    per_step = [r for r in caplog.records if r.name.startswith("adaptmpc.controllers")]
    assert per_step == []  # none reaches the log one by one
    summary = [r.getMessage() for r in caplog.records if r.name == "adaptmpc.experiments.collect"]
    assert len(summary) == 1 and f"warned {counted} times" in summary[0]


def test_a_folder_of_another_collection_policy_is_refused_before_any_work(tmp_path):
    import json

    from adaptmpc.experiments.collect import collect

    old = tmp_path / "old"
    (old / "free").mkdir(parents=True)
    (old / "free" / "ep-1.npz").write_bytes(b"")  # a shard from before the policy record
    with pytest.raises(ValueError, match="shards of an earlier collection policy"):
        collect(old, 1, 1, max_steps=5, progress=False)
    other = tmp_path / "other"
    other.mkdir()
    (other / "collection.json").write_text(json.dumps({"policy": 1}))
    with pytest.raises(ValueError, match="collection policy 1"):
        collect(other, 1, 1, max_steps=5, progress=False)
    assert sorted(p.name for p in other.iterdir()) == ["collection.json"]


def test_the_gmm_is_fitted_to_a_subset_of_large_data_and_its_moments_to_all():
    rng = np.random.default_rng(8)
    A, B, c = point_mass(1.0, np.zeros(3))
    data = dataset(A, B, c, 600, rng)
    prior = GMMPrior.fit(data, n_components=2, max_points=200)
    full = LinearPrior.fit(data)
    np.testing.assert_allclose(prior.moments()[0], full.moments()[0], atol=1e-12)
    assert prior.gmm.n_components == 2 and prior.gmm.means_.shape == (2, 15)
    with pytest.raises(ValueError, match="max_points must be an int >= 1"):
        GMMPrior.fit(data, max_points=0)


def test_gp_prior_jacobian_matches_finite_differences_and_predicts_a_smooth_system():
    from adaptmpc.priors import GPPrior

    rng = np.random.default_rng(8)
    n = 1200
    x = rng.normal(size=(n, 6)) * 0.5
    u = rng.normal(size=(n, 3))
    x_next = x + 0.05 * np.tanh(np.hstack([x[:, 3:], u]) @ rng.normal(size=(6, 6)))
    data = TransitionDataset(x, u, x_next, np.full(n, "a"), np.arange(n) // 100)
    prior = GPPrior.fit(data, n_points=500, n_hyper=200, seed=0)
    ctx = PriorContext(x=x[0], u=u[0])
    f, J = prior.linearize(ctx)
    eps = 1e-6
    z = np.concatenate([x[0], u[0]])
    J_fd = np.stack([(prior.predict((z + eps * e)[:6], (z + eps * e)[6:]) - prior.predict((z - eps * e)[:6], (z - eps * e)[6:]))
                     / (2 * eps) for e in np.eye(9)], axis=1)
    np.testing.assert_allclose(J, J_fd, atol=1e-6)
    test = rng.choice(n, 100, replace=False)
    err = np.array([prior.predict(x[i], u[i]) for i in test]) - x_next[test]
    assert np.sqrt((err**2).mean()) < 0.3 * np.sqrt(((x_next[test] - x[test]) ** 2).mean())
    params = prior.evaluate(ctx)
    np.testing.assert_allclose(params.Phi, params.Phi.T)
    assert np.linalg.eigvalsh(params.Phi).min() > -1e-9
    with pytest.raises(ValueError, match="n_points and n_hyper must be >= 10"):
        GPPrior.fit(data, n_points=5)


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

"""The adaptive controller on a linear toy system where the truth is known:
the local model converges to the true (A, B, c) from a wrong prior and stays
there from an exact one; limits, bad observations and degenerate priors."""

from __future__ import annotations

import numpy as np
import pytest

from adaptmpc.controllers import AdaptiveMPC, MPCOptions
from adaptmpc.core import DegenerateCovarianceError, EndEffectorCost
from adaptmpc.data import TransitionDataset
from adaptmpc.priors import GMMPrior, LinearPrior, NIWParams, PriorContext, gmm_components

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


def controller(prior, seed=0, explore=0.0):
    cost = EndEffectorCost(6, 3, [0], np.array([[0.3, -0.2, 0.1]]), 1e-3 * np.eye(3), Q=np.diag([0, 0, 0, 0.01, 0.01, 0.01]))
    return AdaptiveMPC(prior, cost, options=MPCOptions(explore_scale=explore), seed=seed, u_min=-5 * np.ones(3),
                       u_max=5 * np.ones(3))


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
    assert np.all(np.isfinite(ctl.act(np.zeros(6)))) and ctl.records[-1].fallback == ""
    # singular everything: the conditioning ridge still gives a (zero) model
    ctl = controller(_FixedPrior(np.zeros((d, d)), np.zeros(d), np.zeros((d, d))))
    assert np.all(np.isfinite(ctl.act(np.zeros(6))))
    # an indefinite prior and singular moments at the first step: no model can
    # be formed and there is no earlier one to keep -> zero torque, recorded
    ctl = controller(_FixedPrior(-np.eye(d), np.zeros(d), np.zeros((d, d))))
    np.testing.assert_array_equal(ctl.act(np.zeros(6)), np.zeros(3))
    assert ctl.records[-1].fallback == "no-model" and ctl.records[-1].status == "NO_MODEL"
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
    assert ctl.records[-1].fallback == "prior-only"
    # a bug (a wrong shape) is not a numerical failure: it is raised, not logged and skipped
    ctl = controller(_BrokenPrior(np.eye(d), np.zeros(d), np.eye(d)))
    with pytest.raises(ValueError, match=r"the prior returned Phi of shape \(14, 14\).*expected \(15, 15\)"):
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

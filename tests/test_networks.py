"""Network priors: the closed-form Jacobian against autograd and finite
differences, the integration, the saved network's round trip, training on a
synthetic system, the hold-one-out manifests of the shipped priors, and the
NIW parameters they give."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from adaptmpc.data import TransitionDataset
from adaptmpc.priors.dynamics_net import ARCH_SPECS, DynamicsNet, arm_layout, network_inputs, train_network
from adaptmpc.priors import NetworkPrior, PriorContext
from adaptmpc.priors.serialization import SHIPPED, data_hash, load_network, save_network
from adaptmpc.experiments.training import train_prior

TASKS = ("insert-cylinder", "insert-cross", "stack-cylinder", "stack-square")


def random_net(context: bool, seed: int = 0, substeps: int = 5, activation: str = "relu",
               hidden: tuple[int, int] = (60, 40)) -> DynamicsNet:
    torch.manual_seed(seed)
    pos, vel = arm_layout()
    net = DynamicsNet(32, 7, context, pos, vel, substeps=substeps, activation=activation, hidden=hidden).double()
    net.rebuild_integration()
    n_in = net.n_in
    g = torch.Generator().manual_seed(seed)
    net.set_normalisation(torch.randn(n_in, generator=g, dtype=torch.float64),
                          0.5 + torch.rand(n_in, generator=g, dtype=torch.float64),
                          torch.randn(16, generator=g, dtype=torch.float64),
                          0.5 + torch.rand(16, generator=g, dtype=torch.float64))
    return net.eval()


def random_inputs(seed: int):
    g = torch.Generator().manual_seed(100 + seed)
    return [torch.randn(n, generator=g, dtype=torch.float64) for n in (32, 7, 32, 7)]


@pytest.mark.parametrize("context", [False, True])
@pytest.mark.parametrize("seed, activation, hidden", [(0, "relu", (60, 40)), (1, "relu", (60, 40)),
                                                      (2, "relu", (60, 40)), (3, "silu", (128, 128)),
                                                      (4, "tanh", (20, 30))])
def test_closed_form_jacobian_equals_autograd_and_finite_differences(context, seed, activation, hidden):
    net = random_net(context, seed, activation=activation, hidden=hidden)
    xp, up, x, u = random_inputs(seed)
    f, J = net.linearize(xp, up, x, u)

    def next_state(xu):
        return net.linearize(xp, up, xu[:32], xu[32:])[0]

    xu = torch.cat([x, u])
    J_auto = torch.autograd.functional.jacobian(next_state, xu)
    torch.testing.assert_close(J, J_auto, rtol=1e-10, atol=1e-12)
    eps = 1e-6
    J_fd = torch.stack([(next_state(xu + eps * e) - next_state(xu - eps * e)) / (2 * eps)
                        for e in torch.eye(39, dtype=torch.float64)], dim=1)
    torch.testing.assert_close(J, J_fd, rtol=1e-5, atol=1e-7)  # ReLU kinks are measure-zero
    # the prediction is the module's forward on the same inputs
    inputs = torch.cat([xp, up, x, u]) if context else torch.cat([x, u])
    torch.testing.assert_close(f, net(inputs[None])[0])
    if not context:  # network #1 does not read the previous step
        torch.testing.assert_close(net.linearize(xp * 3, up - 1, x, u)[0], f)


def test_a_network_refuses_an_unknown_activation_and_training_an_unknown_schedule():
    pos, vel = arm_layout()
    with pytest.raises(ValueError, match="activation must be one of"):
        DynamicsNet(32, 7, False, pos, vel, activation="gelu")
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="schedule must be"):
        train_network(synthetic_dataset(4, 10, rng), "nn1", pos_index=[0, 1], vel_index=[2, 3], schedule="step",
                      progress=False)


@pytest.mark.parametrize("substeps", [1, 5])
def test_integration_is_exact_for_constant_acceleration(substeps):
    net = random_net(False, substeps=substeps)
    x = torch.randn(32, dtype=torch.float64)
    a = torch.randn(16, dtype=torch.float64)
    pos, vel = torch.tensor(arm_layout()[0]), torch.tensor(arm_layout()[1])
    p, v = x[pos].clone(), x[vel].clone()
    h = net.dt / substeps
    for _ in range(substeps):  # the simulator's semi-implicit Euler substeps
        v = v + a * h
        p = p + v * h
    out = net.integrate(x, a)
    torch.testing.assert_close(out[vel], v)
    torch.testing.assert_close(out[pos], p)
    if substeps == 1:  # the plain semi-implicit step: v' = v + a dt, p' = p + v' dt
        torch.testing.assert_close(out[pos], x[pos] + out[vel] * net.dt)


@pytest.mark.parametrize("activation", ["relu", "silu"])
def test_a_saved_network_loads_as_the_same_function(tmp_path, activation):
    net = random_net(True, 3, activation=activation)
    manifest = {"arch": "nn2", "robot": None}
    path = save_network(net, tmp_path / "net", manifest, np.zeros(71), np.eye(71), np.eye(32) * 1e-3)
    module, meta = load_network(path)
    assert meta["arch"] == "nn2" and np.allclose(meta["residual_cov"], np.eye(32) * 1e-3)
    assert type(module) is DynamicsNet  # built by the package from data, not unpickled
    xp, up, x, u = random_inputs(3)
    f0, J0 = net.linearize(xp, up, x, u)
    f1, J1 = module.linearize(xp, up, x, u)
    assert torch.equal(f0, f1) and torch.equal(J0, J1)
    batch = torch.randn(5, 78, dtype=torch.float64)
    assert torch.equal(net(batch), module(batch))
    torch.testing.assert_close(module.residual_cov, torch.eye(32, dtype=torch.float64) * 1e-3)


def synthetic_dataset(n_episodes: int, steps: int, rng: np.random.Generator, task: str = "toy") -> TransitionDataset:
    """A damped double integrator in two dimensions (pos 0, 1; vel 2, 3),
    simulated with 5 semi-implicit substeps, torque-driven."""
    xs, us, xn, ep = [], [], [], []
    h = 0.01
    for e in range(n_episodes):
        x = rng.normal(size=4)
        for _ in range(steps):
            u = rng.uniform(-1, 1, size=2)
            y = x.copy()
            for _ in range(5):
                a = 2.0 * u - 0.5 * y[2:] - np.sin(y[:2])
                y[2:] += h * a
                y[:2] += h * y[2:]
            xs.append(x)
            us.append(u)
            xn.append(y)
            ep.append(e)
            x = y
    return TransitionDataset(np.array(xs), np.array(us), np.array(xn), np.full(len(xs), task), np.array(ep))


def test_training_loss_falls_on_a_synthetic_system():
    data = synthetic_dataset(40, 50, np.random.default_rng(0))
    res = train_network(data, "nn2", pos_index=[0, 1], vel_index=[2, 3], seed=0, max_epochs=60, patience=60,
                        batch_size=128, progress=False)
    assert res.val_loss[-1] < 0.1 * res.val_loss[0]
    assert res.val_rmse < 0.15 and res.residual_cov.shape == (4, 4)
    assert np.all(np.linalg.eigvalsh(res.residual_cov) >= -1e-12)
    # the same seed gives the same network
    again = train_network(data, "nn2", pos_index=[0, 1], vel_index=[2, 3], seed=0, max_epochs=3, patience=60,
                          batch_size=128, progress=False)
    first = train_network(data, "nn2", pos_index=[0, 1], vel_index=[2, 3], seed=0, max_epochs=3, patience=60,
                          batch_size=128, progress=False)
    assert again.val_loss == first.val_loss


def test_previous_step_context_follows_episodes():
    data = synthetic_dataset(3, 4, np.random.default_rng(1))
    x_prev, u_prev = data.previous()
    for i in range(len(data)):
        if i % 4 == 0:  # an episode's first step: at rest before it
            assert np.array_equal(x_prev[i], data.x[i]) and not u_prev[i].any()
        else:
            assert np.array_equal(x_prev[i], data.x[i - 1]) and np.array_equal(u_prev[i], data.u[i - 1])
    assert network_inputs(data, True).shape == (12, 12) and network_inputs(data, False).shape == (12, 6)


def test_train_prior_holds_one_task_out_and_writes_its_files(tmp_path):
    rng = np.random.default_rng(2)
    parts = [synthetic_dataset(3, 20, rng, t) for t in ("a", "b", "c")]
    data = TransitionDataset.concatenate(parts)
    # train_prior uses the arm layout, so pad the toy state to the arm's 32 / 7
    pad = lambda d: TransitionDataset(np.hstack([d.x, np.zeros((len(d), 28))]), np.hstack([d.u, np.zeros((len(d), 5))]),  # noqa: E731
                                      np.hstack([d.x_next, np.zeros((len(d), 28))]), d.task, d.episode)
    data = pad(data)
    path = train_prior(data, "nn1", "b", tmp_path, max_epochs=2, progress=False, robot=None)
    meta = json.loads(path.with_suffix(".json").read_text())
    split = data.excluding("b")
    assert meta["excluded_task"] == "b" and meta["trained_on"] == ["a", "c"]
    assert meta["data_hash"] == data_hash(split.x, split.u, split.x_next, split.task)
    assert meta["data_hash"] != data_hash(data.x, data.u, data.x_next, data.task)
    assert path.with_suffix(".png").read_bytes()[:4] == b"\x89PNG"
    with pytest.raises(ValueError, match="exclude must be one of"):
        train_prior(data, "nn1", "zzz", tmp_path, progress=False, robot=None)


def test_the_smooth_network_is_network_two_with_silu_layers_and_its_manifest_is_checked(tmp_path):
    rng = np.random.default_rng(3)
    parts = [synthetic_dataset(3, 20, rng, t) for t in ("a", "b")]
    d = TransitionDataset.concatenate(parts)
    data = TransitionDataset(np.hstack([d.x, np.zeros((len(d), 28))]), np.hstack([d.u, np.zeros((len(d), 5))]),
                             np.hstack([d.x_next, np.zeros((len(d), 28))]), d.task, d.episode)
    path = train_prior(data, "nn2s", "b", tmp_path, max_epochs=1, progress=False, robot=None)
    assert path.name == "nn2s-without-b.safetensors"
    assert {p.suffix for p in tmp_path.glob("nn2s-without-b.*")} == {".safetensors", ".json", ".pt", ".png"}
    prior = NetworkPrior(path)
    assert prior.arch == "nn2s" and bool(prior.module.context) and prior.module.activation == "silu"
    assert tuple(prior.module.l1.weight.shape) == (128, 78) and tuple(prior.module.l2.weight.shape) == (128, 128)
    meta = json.loads(path.with_suffix(".json").read_text())
    assert meta["hidden"] == [128, 128] and meta["activation"] == "silu"
    meta["activation"] = "relu"  # a manifest that says another network
    path.with_suffix(".json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=r"describes another network than its weights were saved as \(activation\)"):
        NetworkPrior(path)


def test_each_architecture_trains_with_its_own_weight_decay_unless_told_otherwise(tmp_path):
    """Every architecture trains with AdamW's weight decay 1.0 by default; an
    explicit weight_decay overrides it (0: Adam without decay), and the
    manifest records the one used."""
    rng = np.random.default_rng(4)
    d = TransitionDataset.concatenate([synthetic_dataset(3, 20, rng, t) for t in ("a", "b")])
    data = TransitionDataset(np.hstack([d.x, np.zeros((len(d), 28))]), np.hstack([d.u, np.zeros((len(d), 5))]),
                             np.hstack([d.x_next, np.zeros((len(d), 28))]), d.task, d.episode)

    def trained(arch: str, folder: str, **options):
        path = train_prior(data, arch, "b", tmp_path / folder, max_epochs=2, progress=False, robot=None, **options)
        meta = json.loads(path.with_suffix(".json").read_text())
        return NetworkPrior(path).module.l1.weight.detach().clone(), meta["weight_decay"]

    default, wd_default = trained("nn2s", "default")
    none, wd_none = trained("nn2s", "none", weight_decay=0.0)
    strong, wd_strong = trained("nn2s", "strong", weight_decay=1.0)
    assert (wd_default, wd_none, wd_strong) == (1.0, 0.0, 1.0)
    assert torch.equal(default, strong) and not torch.equal(default, none)
    assert trained("nn2", "paper")[1] == trained("nn1", "paper-1")[1] == 1.0
    assert trained("nn1", "paper-0", weight_decay=0.0)[1] == 0.0
    for bad in (-1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="weight_decay must be finite and >= 0"):
            train_network(data, "nn2s", weight_decay=bad, max_epochs=1, progress=False)
    with pytest.raises(ValueError, match="weight_decay must be finite and >= 0"):
        train_network(data, "nn2s", weight_decay=True, max_epochs=1, progress=False)  # type: ignore[arg-type]


@pytest.mark.parametrize("arch", ["nn1", "nn2", "nn2s"])
@pytest.mark.parametrize("task", TASKS)
def test_each_shipped_prior_was_trained_without_its_task(arch, task):
    path = SHIPPED / f"{arch}-without-{task}.safetensors"
    assert path.stat().st_size <= 1024 * 1024  # the bound
    meta = json.loads(path.with_suffix(".json").read_text())
    assert meta["arch"] == arch and meta["excluded_task"] == task
    assert task not in meta["trained_on"] and set(meta["trained_on"]) == ({"free", *TASKS} - {task})
    # the standard data of collection policy 2 without one task's 120 000 transitions
    assert meta["n_train"] + meta["n_val"] == 840_000
    assert meta["training"] == {"max_epochs": 30, "patience": 100, "schedule": "cosine", "time_limit": None}
    assert meta["weight_decay"] == ARCH_SPECS[arch].weight_decay == 1.0


def test_network_prior_gives_a_symmetric_psd_phi_and_its_linearisation():
    prior = NetworkPrior(SHIPPED / "nn2-without-insert-cylinder.pt", alpha=0.5)
    rng = np.random.default_rng(3)
    x, u = prior.mean[:32] + 0.1 * rng.normal(size=32), rng.normal(size=7)
    ctx = PriorContext(x=x, u=u, x_prev=x - 0.01, u_prev=u)
    params = prior.evaluate(ctx)
    np.testing.assert_allclose(params.Phi, params.Phi.T)
    assert np.linalg.eigvalsh(params.Phi).min() > -1e-9 and params.m == params.n0 == 1.0
    f, J = prior.linearize(ctx)
    np.testing.assert_allclose(params.mu0, np.concatenate([x, u, f]))
    np.testing.assert_allclose(params.Phi[39:, :39], 0.5 * J)
    # conditioning the prior on [x; u] gives back the network's linearisation
    from adaptmpc.core import condition_gaussian

    model = condition_gaussian(params.mu0, params.Phi / params.n0, 39, ridge=1e-12)
    np.testing.assert_allclose(model.Fxu, J, atol=1e-8)
    np.testing.assert_allclose(model.Fxu @ np.r_[x, u] + model.fc, f, atol=1e-8)
    # no previous step yet: the context is the arm at rest
    f0, _ = prior.linearize(PriorContext(x=x, u=u))
    f1, _ = prior.linearize(PriorContext(x=x, u=u, x_prev=x, u_prev=np.zeros(7)))
    np.testing.assert_array_equal(f0, f1)


def test_network_prior_rejects_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match="alpha must be finite and > 0"):
        NetworkPrior(SHIPPED / "nn1-without-stack-square.pt", alpha=0.0)
    with pytest.raises(FileNotFoundError, match="no network prior"):
        NetworkPrior(tmp_path / "missing.pt")
    prior = NetworkPrior(SHIPPED / "nn1-without-stack-square.pt")
    with pytest.raises(ValueError, match="context x and u must have shapes"):
        prior.evaluate(PriorContext(x=np.zeros(31), u=np.zeros(7)))
    import pickle

    copy = pickle.loads(pickle.dumps(prior))  # workers receive priors by pickling
    ctx = PriorContext(x=prior.mean[:32], u=np.zeros(7))
    np.testing.assert_array_equal(copy.evaluate(ctx).Phi, prior.evaluate(ctx).Phi)


@pytest.mark.parametrize("method", ["nn2-only", "adapt-nn2"])
def test_eval_runs_the_network_methods_with_the_shipped_priors(method, tmp_path):
    import subprocess
    import sys

    result = subprocess.run([sys.executable, "-m", "adaptmpc", "eval", "--method", method, "--task", "stack-cylinder",
                             "--trials", "1", "--seed", "7", "--out", str(tmp_path), "--quiet"],
                            capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stderr
    assert f"{method} on stack-cylinder:" in result.stdout
    rec = json.loads((tmp_path / "episodes.jsonl").read_text().splitlines()[0])
    assert rec["method"] == method and len(rec["distances"]) == 200
    betas = rec["diagnostics"]["beta"]
    if method == "nn2-only":  # no online estimator
        assert all(np.isnan(b) for b in betas)
    else:
        assert all(0.1 <= b <= 0.99 for b in betas)


def test_a_prior_trained_with_the_task_is_refused(tmp_path):
    import shutil

    from adaptmpc.envs import make
    from adaptmpc.experiments.methods import make_controller

    # a copy of the insert-cylinder network filed under another task's name
    for ext in (".safetensors", ".json"):
        shutil.copy(SHIPPED / f"nn2-without-insert-cylinder{ext}", tmp_path / f"nn2-without-stack-square{ext}")
    with pytest.raises(ValueError, match="was not trained without stack-square"):
        make_controller("adapt-nn2", make("stack-square"), priors=tmp_path)


def test_linearize_along_checks_its_arguments_before_any_work():
    prior = NetworkPrior(SHIPPED / "nn2s-without-insert-cylinder.pt")
    rng = np.random.default_rng(4)
    X, U = rng.normal(size=(15, 32)), rng.normal(size=(15, 7))
    bad_x = X.copy()
    bad_x[3, 4] = np.nan
    for args, error, message in [((X[:3], U, X, U), ValueError, r"U_prev must have shape \(T, 7\).*T = 3"),
                                 ((X, U, X[:, :5], U), ValueError, r"X must have shape \(T, 32\)"),
                                 ((X, U, X, U[0]), ValueError, r"U must have shape"),
                                 ((X, U, bad_x, U), ValueError, "X contains NaN or inf"),
                                 ((X, U, X, U.astype(complex)), TypeError, "U must be a real array")]:
        with pytest.raises(error, match=message):
            prior.linearize_along(*args)
    f, J = prior.linearize_along(X, U, X, U)
    assert f.shape == (15, 32) and J.shape == (15, 32, 39)


def test_a_decoupled_network_gives_each_row_its_acceleration_and_the_core_agrees():
    """A robot of six joints driven by servos (dX = 30): positions and
    velocities each take their own output; the closed-form Jacobian equals
    autograd's, and the core's evaluator equals the module."""
    from adaptmpc.priors.network import _core_network

    torch.manual_seed(0)
    pos, vel = arm_layout(30)
    assert pos == [0, 1, 2, 3, 4, 5, *range(12, 21)] and vel == [6, 7, 8, 9, 10, 11, *range(21, 30)]
    net = DynamicsNet(30, 6, True, pos, vel, substeps=25, decoupled=True).double()
    net.rebuild_integration()
    assert net.n_acc == 30
    g = torch.Generator().manual_seed(1)
    net.set_normalisation(torch.randn(72, generator=g, dtype=torch.float64),
                          0.5 + torch.rand(72, generator=g, dtype=torch.float64),
                          torch.randn(30, generator=g, dtype=torch.float64),
                          0.5 + torch.rand(30, generator=g, dtype=torch.float64))
    net.eval()
    x = torch.randn(30, dtype=torch.float64)
    a = torch.randn(30, dtype=torch.float64)
    out = net.integrate(x, a)
    p, v = torch.tensor(pos), torch.tensor(vel)
    torch.testing.assert_close(out[v], x[v] + a[:15] * net.dt)
    torch.testing.assert_close(out[p], x[p] + x[v] * net.dt + a[15:] * net.c * net.dt ** 2)
    xp, up, x, u = (torch.randn(n, dtype=torch.float64) for n in (30, 6, 30, 6))
    f, J = net.linearize(xp, up, x, u)
    J_auto = torch.autograd.functional.jacobian(lambda xu: net.linearize(xp, up, xu[:30], xu[30:])[0],
                                                torch.cat([x, u]))
    torch.testing.assert_close(J, J_auto, rtol=1e-10, atol=1e-12)
    core = _core_network(net, 30, 6, "relu")
    fc, Jc = core.linearize(xp.numpy()[None], up.numpy()[None], x.numpy()[None], u.numpy()[None])
    np.testing.assert_allclose(fc[0], f.detach().numpy(), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(Jc[0], J.detach().numpy(), rtol=1e-12, atol=1e-12)

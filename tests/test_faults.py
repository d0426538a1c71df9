"""The faults a hostile and careless probe found, one test each: code from a
data folder, a cache that ignored content, undefined outputs of a failed
solve, unchecked network files, concurrent writers, records that are not
records, unvalidated task specs and options, the CLI's tracebacks. Each
test reproduces the failure first and pins the fixed behaviour."""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import pickle
import shutil
import threading

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from adaptmpc.controllers import AdaptiveMPC, AdaptiveOptions, Fallback, MPCOptions
from adaptmpc.core import ILQR, EndEffectorCost, ILQRStatus, OnlineNIW, niw_map
from adaptmpc.priors import NIWParams
from threads import run_in_threads

DX, DU = 6, 3
D = 2 * DX + DU
LIMIT = 5.0


# ---------------------------------------------------------------- 1, 2: the prior cache

class _Payload:
    """Unpickling this creates ``marker``: proof that code ran."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return open, (self.marker, "w")


def test_a_planted_pickle_in_the_cache_is_never_unpickled(data, tmp_path, caplog):
    import hashlib

    from adaptmpc.experiments import prior_cache

    marker = tmp_path / "code-ran"
    cache = prior_cache.cache_file("linear", "stack-square", data)
    cache.parent.mkdir()
    # The old cache's file name, and an .npz with an object array whose manifest
    # matches it exactly (anyone can compute both): neither may run code.
    cache.with_suffix(".pkl").write_bytes(pickle.dumps(_Payload(marker)))
    with cache.open("wb") as fh:
        np.savez(fh, mu=np.array([_Payload(marker)], dtype=object))
    manifest = {"format": prior_cache.CACHE_FORMAT, "kind": "linear", "task": "stack-square",
                "fit_version": prior_cache.FIT_VERSION, "data_sha256": prior_cache.data_sha256(data),
                "arrays_sha256": hashlib.sha256(cache.read_bytes()).hexdigest()}
    cache.with_suffix(".json").write_text(json.dumps(manifest))
    with caplog.at_level(logging.WARNING):
        prior = prior_cache.hold_one_out_prior("linear", "stack-square", data)
    assert not marker.exists()
    assert prior.dim == 71 and "fitting it again" in caplog.text and str(cache) in caplog.text


def test_a_shard_rewritten_in_place_with_the_same_size_refits(data):
    from adaptmpc.data import TransitionDataset
    from adaptmpc.experiments.prior_cache import cache_file, clear_loaded, hold_one_out_prior

    def write(shard, ds, shift=0.0):  # uncompressed: the same arrays, the same size
        np.savez(shard, x=ds.x + shift, u=ds.u, x_next=ds.x_next, task=ds.task, episode=ds.episode)

    shard = min(data.rglob("*.npz"))
    write(shard, TransitionDataset.load(shard))
    before = hold_one_out_prior("linear", "stack-square", data).moments()[0]
    key = cache_file("linear", "stack-square", data)
    stat = shard.stat()
    write(shard, TransitionDataset.load(shard), shift=0.25)
    os.utime(shard, ns=(stat.st_atime_ns, stat.st_mtime_ns))  # same size, same time: only the content differs
    assert shard.stat().st_size == stat.st_size and shard.stat().st_mtime_ns == stat.st_mtime_ns
    clear_loaded()  # as a new process would start
    after = hold_one_out_prior("linear", "stack-square", data).moments()[0]
    assert cache_file("linear", "stack-square", data) != key
    assert not np.allclose(before, after)


@pytest.mark.parametrize("damage", ["truncate", "garbage", "manifest"])
def test_a_corrupt_cache_entry_is_named_and_refitted(data, caplog, damage):
    from adaptmpc.experiments.prior_cache import cache_file, clear_loaded, hold_one_out_prior

    good = hold_one_out_prior("linear", "stack-square", data).moments()[0]
    cache = cache_file("linear", "stack-square", data)
    if damage == "truncate":
        cache.write_bytes(cache.read_bytes()[:100])
    elif damage == "garbage":
        cache.write_bytes(b"\x00" * cache.stat().st_size)
    else:
        cache.with_suffix(".json").write_text("{not json")
    clear_loaded()
    with caplog.at_level(logging.WARNING):
        again = hold_one_out_prior("linear", "stack-square", data).moments()[0]
    np.testing.assert_allclose(again, good)
    assert "fitting it again" in caplog.text and cache.stem in caplog.text


@pytest.mark.parametrize("plant", ["nan-mean", "indefinite-cov", "wrong-dim", "bad-n0"])
def test_a_cache_entry_that_is_not_a_usable_prior_is_refitted(data, caplog, plant):
    """Its manifest matches (anyone can compute one): the contents are checked too."""
    import hashlib
    import io

    from adaptmpc.experiments import prior_cache

    good = prior_cache.hold_one_out_prior("linear", "stack-square", data).moments()[0]
    cache = prior_cache.cache_file("linear", "stack-square", data)
    arrays = {"mean": np.zeros(71), "cov": np.eye(71), "n0": np.array(1.0), "m": np.array(1.0)}
    arrays.update({"nan-mean": {"mean": np.full(71, np.nan)}, "indefinite-cov": {"cov": -np.eye(71)},
                   "wrong-dim": {"mean": np.zeros(3), "cov": np.eye(3)}, "bad-n0": {"n0": np.ones(2)}}[plant])
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    cache.write_bytes(buffer.getvalue())
    manifest = json.loads(cache.with_suffix(".json").read_text())
    manifest["arrays_sha256"] = hashlib.sha256(buffer.getvalue()).hexdigest()
    cache.with_suffix(".json").write_text(json.dumps(manifest))
    prior_cache.clear_loaded()
    with caplog.at_level(logging.WARNING):
        again = prior_cache.hold_one_out_prior("linear", "stack-square", data).moments()[0]
    np.testing.assert_allclose(again, good)
    assert "fitting it again" in caplog.text


def test_a_split_without_other_tasks_is_refused_and_nothing_is_cached(data):
    from adaptmpc.experiments.prior_cache import hold_one_out_prior

    for folder in data.iterdir():
        if folder.is_dir() and folder.name != "stack-square":
            shutil.rmtree(folder)
    with pytest.raises(ValueError, match="holds transitions of stack-square only"):
        hold_one_out_prior("linear", "stack-square", data)
    assert not list(data.glob(".priors/*.npz"))


def test_an_unreadable_shard_is_named(data):
    from adaptmpc.data import TransitionDataset

    shard = min(data.rglob("*.npz"))
    shard.write_bytes(shard.read_bytes()[: shard.stat().st_size // 2])
    with pytest.raises(ValueError, match=f"cannot read the dataset shard {shard}"):
        TransitionDataset.load(data)


# ---------------------------------------------------------------- 3: failed solves and act

def _cost(dx=DX, du=DU):
    return EndEffectorCost(dx, du, [0], np.array([[0.3, -0.2, 0.1]]), 1e-3 * np.eye(du))


def test_an_overflowing_solve_returns_defined_outputs():
    cost = _cost()
    F = 1e150 * np.hstack([np.eye(DX), np.ones((DX, DU))])
    results = []
    for _ in range(2):  # fresh solvers: nothing left over from an earlier solve
        solver = ILQR(10, DX, DU, u_min=-np.ones(DU), u_max=np.ones(DU))
        results.append(solver.solve(np.ones(DX), F, np.zeros(DX), cost, 0.5 * np.ones((10, DU))))
    for r in results:
        assert r.status is ILQRStatus.NON_FINITE
        np.testing.assert_array_equal(r.Quu, np.broadcast_to(cost.R, r.Quu.shape))  # R + reg_init (0)
        np.testing.assert_array_equal(r.K, 0.0)
        np.testing.assert_array_equal(r.k, 0.0)
        np.testing.assert_array_equal(r.u, 0.5)  # the warm start
    np.testing.assert_array_equal(results[0].Quu, results[1].Quu)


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


def test_a_concurrent_set_targets_never_mixes_into_a_solve():
    dx, du, T = 9, 3, 20
    a, b = np.zeros((3, 3)), np.full((3, 3), 0.5)
    cost = EndEffectorCost(dx, du, [0, 3, 6], a, 1e-2 * np.eye(du))
    F = np.hstack([np.eye(dx), 0.1 * np.random.default_rng(0).standard_normal((dx, du))])
    F, f = np.repeat(F[None], T, 0), np.zeros((T, dx))
    solver, x0 = ILQR(T, dx, du), 0.1 * np.ones(dx)
    plan_a = solver.solve(x0, F, f, cost).u
    cost.set_targets(b)
    plan_b = solver.solve(x0, F, f, cost).u
    stop = threading.Event()

    def flip():
        i = 0
        while not stop.is_set():
            cost.set_targets(a if i % 2 else b)
            i += 1

    thread = threading.Thread(target=flip)
    thread.start()
    try:
        plans = [solver.solve(x0, F, f, cost).u for _ in range(200)]
    finally:
        stop.set()
        thread.join()
    assert all(np.array_equal(p, plan_a) or np.array_equal(p, plan_b) for p in plans)


# ---------------------------------------------------------------- 4: network files

@pytest.fixture
def net_copy(tmp_path):
    from adaptmpc.priors.serialization import SHIPPED

    for arch in ("nn1", "nn2"):
        for ext in (".safetensors", ".json"):
            shutil.copy(SHIPPED / f"{arch}-without-stack-square{ext}", tmp_path / f"{arch}{ext}")
    return tmp_path


def test_a_flipped_bit_in_a_network_file_is_refused(net_copy):
    from adaptmpc.priors.serialization import load_network

    load_network(net_copy / "nn2.safetensors")  # intact: loads
    raw = bytearray((net_copy / "nn2.safetensors").read_bytes())
    raw[len(raw) // 2] ^= 0x04
    (net_copy / "nn2.safetensors").write_bytes(bytes(raw))
    with pytest.raises(ValueError, match=r"nn2\.safetensors: SHA-256 .* does not match its manifest"):
        load_network(net_copy / "nn2.safetensors")


def test_a_network_under_another_architectures_manifest_is_refused(net_copy):
    from adaptmpc.priors.serialization import file_sha256, load_network

    shutil.copy(net_copy / "nn1.safetensors", net_copy / "nn2.safetensors")  # nn1 weights, nn2 manifest...
    meta = json.loads((net_copy / "nn2.json").read_text())
    meta["sha256"] = file_sha256(net_copy / "nn2.safetensors")  # ...with a matching checksum
    (net_copy / "nn2.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=r"describes another network than its weights were saved as \(context\)"):
        load_network(net_copy / "nn2.safetensors")


@pytest.mark.parametrize("edit, message", [
    (lambda m: m.update(format=1), "manifest format 1, this version reads 3"),
    (lambda m: m.pop("sha256"), "field 'sha256' must be a str"),
    (lambda m: m.update(dx=31), r"describes another network than its weights were saved as \(dx\)"),
    (lambda m: m.update(residual_cov=np.eye(32).tolist()), "residual_cov differs from the manifest's"),
])
def test_a_manifest_that_does_not_describe_the_file_is_refused(net_copy, edit, message):
    from adaptmpc.priors.serialization import load_network

    meta = json.loads((net_copy / "nn1.json").read_text())
    edit(meta)
    (net_copy / "nn1.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=message):
        load_network(net_copy / "nn1.safetensors")


# ---------------------------------------------------------------- 5, 6: records

def test_a_second_writer_into_the_same_folder_is_refused(tmp_path, capsys):
    from adaptmpc.experiments.cli import main
    from adaptmpc.experiments.evaluate import evaluate
    from adaptmpc.experiments.records import RecordLog, RecordsInUseError

    with RecordLog(tmp_path / "episodes.jsonl"):
        with pytest.raises(RecordsInUseError, match="being written by another evaluation"):
            list(evaluate(["stack-square"], ["zero"], [0], tmp_path, progress=False))
        with pytest.raises(SystemExit) as exit_info:
            main(["eval", "--method", "zero", "--task", "stack-square", "--trials", "1", "--out", str(tmp_path),
                  "--quiet"])
        assert exit_info.value.code == 2
        assert "adaptmpc eval:" in capsys.readouterr().err
    assert not (tmp_path / "episodes.jsonl").exists() or (tmp_path / "episodes.jsonl").read_text() == ""


def test_repeated_tasks_methods_and_seeds_run_once_and_count_once(tmp_path):
    from adaptmpc.experiments.evaluate import evaluate
    from adaptmpc.experiments.records import summarise

    records = list(evaluate(["stack-square", "stack-square"], ["zero", "zero"], [0, 1, 0], tmp_path,
                            progress=False))
    assert sorted(r["seed"] for r in records) == [0, 1]
    path = tmp_path / "episodes.jsonl"
    lines = path.read_text().splitlines()
    path.write_text("\n".join(lines + lines) + "\n")  # two writers' worth of the same episodes
    assert summarise(path) == {("stack-square", "zero"): (0, 2)}


def test_a_json_line_that_is_not_a_record_is_set_aside(tmp_path, caplog):
    from adaptmpc.experiments.evaluate import evaluate

    first = list(evaluate(["stack-square"], ["zero"], [0], tmp_path, progress=False))
    path = tmp_path / "episodes.jsonl"
    with path.open("a") as fh:
        fh.write('{}\n[1, 2]\n{"task": "stack-square", "method": "zero", "seed": "x", "success": false}\n')
    with caplog.at_level(logging.WARNING):
        more = list(evaluate(["stack-square"], ["zero"], [0, 1], tmp_path, progress=False))
    assert [r["seed"] for r in first] == [0] and [r["seed"] for r in more] == [1]
    assert "set aside 3 line(s)" in caplog.text
    rejected = (tmp_path / "episodes.rejected.jsonl").read_text().splitlines()
    assert rejected[:2] == ["{}", "[1, 2]"] and len(rejected) == 3
    assert [json.loads(line)["seed"] for line in path.read_text().splitlines()] == [0, 1]


def test_lines_that_are_not_utf8_or_have_wrong_types_are_set_aside_and_the_lock_is_released(tmp_path):
    from adaptmpc.experiments.evaluate import evaluate
    from adaptmpc.experiments.records import RecordLog, summarise

    list(evaluate(["stack-square"], ["zero"], [0], tmp_path, progress=False))
    path = tmp_path / "episodes.jsonl"
    bad = [b"\xff\xfe garbage", b'{"task": "stack-square", "method": "zero", "seed": 1, "success": "false"}',
           b'{"task": {}, "method": "zero", "seed": 2, "success": false}']
    with path.open("ab") as fh:
        fh.write(b"\n".join(bad) + b"\n")
    assert summarise(path) == {("stack-square", "zero"): (0, 1)}  # none of them counted, nothing raised
    with RecordLog(path) as log:
        assert log.rejected == 3 and log.completed == {("stack-square", "zero", 0)}
    assert (tmp_path / "episodes.rejected.jsonl").read_bytes() == b"\n".join(bad) + b"\n"
    # a failure while the writer opens (here: the rejected file cannot be written) releases the lock
    with path.open("ab") as fh:
        fh.write(b"{}\n")
    (tmp_path / "episodes.rejected.jsonl").unlink()
    (tmp_path / "episodes.rejected.jsonl").mkdir()
    with pytest.raises(ValueError, match="must be a regular file, but it is a folder"):
        RecordLog(path).__enter__()
    (tmp_path / "episodes.rejected.jsonl").rmdir()
    with RecordLog(path) as log:  # not "in use"
        assert log.rejected == 1


def test_a_folder_of_another_target_error_is_not_resumed(tmp_path):
    from adaptmpc.experiments.evaluate import evaluate

    list(evaluate(["stack-square"], ["zero"], [0], tmp_path, progress=False, target_error=0.01))
    with pytest.raises(ValueError, match="another target error: target_error = 0.01, this run.s 0.0.*give another --out"):
        list(evaluate(["stack-square"], ["zero"], [0, 1], tmp_path, progress=False))
    assert len(list(evaluate(["stack-square"], ["zero"], [0, 1], tmp_path, progress=False, target_error=0.01))) == 1


def test_evaluate_checks_every_argument_before_it_creates_anything(tmp_path):
    from adaptmpc.experiments.evaluate import evaluate

    out = tmp_path / "run"
    with pytest.raises(ValueError, match="adapt-linear fits its prior to prior data: give data"):
        evaluate(["stack-square"], ["adapt-linear"], [0], out)
    with pytest.raises(TypeError, match="seeds must be a list, got int 5"):
        evaluate(["stack-square"], ["zero"], 5, out)
    with pytest.raises(TypeError, match="target_error must be a number"):
        evaluate(["stack-square"], ["zero"], [0], out, target_error="x")
    assert not out.exists()
    assert len(list(evaluate(["stack-square"], ["zero"], [0], out, workers=np.int64(1), progress=False))) == 1


# ---------------------------------------------------------------- 7, 8: validation

@pytest.mark.parametrize("field, value, error", [
    ("target_xy", (float("nan"), 0.0), ValueError),
    ("target_xy", (0.5,), TypeError),
    ("success_threshold", float("inf"), ValueError),
    ("target_range", -0.01, ValueError),
    ("joint_noise", -1.0, ValueError),
    ("half_width", 0.0, ValueError),
    ("start_height", float("nan"), ValueError),
    ("depth", "deep", TypeError),
    ("clearance", "x", TypeError),
    ("half_width", 28.0, ValueError),  # millimetres, not metres
    ("target_range", 1e6, ValueError),
    ("joint_noise", 1e6, ValueError),
])
def test_task_spec_fields_are_validated_at_construction(field, value, error):
    from adaptmpc.envs.specs import TASKS_SPECS

    with pytest.raises(error, match=field):
        dataclasses.replace(TASKS_SPECS["stack-square"], **{field: value})


def test_a_fixture_range_the_arm_cannot_reach_is_refused_at_construction():
    from adaptmpc.envs import make
    from adaptmpc.envs.specs import TASKS_SPECS

    with pytest.raises(ValueError, match="cannot reach the seated pose with the fixture moved by target_range"):
        make(TASKS_SPECS["stack-square"].replace(target_range=0.5))


def test_estimator_inputs_that_would_overflow_or_are_not_a_covariance_are_refused():
    est = OnlineNIW(4)
    with pytest.raises(ValueError, match="p has entries beyond"):
        est.update(np.full(4, 1e200), 0.5)
    np.testing.assert_array_equal(est.second_moment, 0.0)  # untouched
    with pytest.raises(ValueError, match="cov must be positive semi-definite"):
        OnlineNIW.from_gaussian(np.zeros(3), -np.eye(3))
    with pytest.raises(ValueError, match="mu_hat must have at least one entry|d must be >= 1"):
        niw_map(np.zeros(0), np.zeros((0, 0)), 1.0, np.zeros((0, 0)), np.zeros(0), 1.0, 1.0)
    with pytest.raises(ValueError, match="mean has entries beyond 1e\\+150"):
        OnlineNIW.from_gaussian(np.full(3, 1e200), np.eye(3))
    OnlineNIW.from_gaussian(np.ones(3), 1e308 * np.eye(3))  # huge but a covariance: its check must not overflow
    with pytest.raises(ValueError, match="the posterior overflows"):
        niw_map(np.full(2, 1e200), np.eye(2), 1.0, np.eye(2), np.zeros(2), 1.0, 1.0)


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


# ---------------------------------------------------------------- 8: the command line

@pytest.mark.parametrize("argv, message", [
    (["eval", "--method", "zero", "--task", "stack-square", "--seed", "-1"], "--seed must be >= 0, got -1"),
    (["eval", "--method", "zero", "--task", "stack-square", "--seeds", "-3"], "--seeds must list non-negative"),
    (["eval", "--method", "zero", "--task", "stack-square", "--trials", "0"], "--trials must be in [1, 1000000]"),
    (["table", "--seeds", "0-2,x"], "--seeds must list non-negative"),
    (["eval", "--method", "zero", "--task", "stack-square", "--seeds", "0-100000000000"], "at most 1000000 seeds"),
    (["collect", "--seed", "-5"], "--seed must be >= 0"),
    (["train-prior", "--arch", "nn1", "--exclude", "stack-square", "--data", ".", "--seed", "-1"],
     "--seed must be >= 0"),
    (["train-prior", "--arch", "nn2s", "--exclude", "stack-square", "--data", ".", "--weight-decay", "-0.5"],
     "--weight-decay must be a finite number >= 0"),
    (["train-prior", "--arch", "nn2s", "--exclude", "stack-square", "--data", ".", "--weight-decay", "inf"],
     "--weight-decay must be a finite number >= 0"),
])
def test_bad_command_line_values_are_one_line_errors_and_write_nothing(tmp_path, capsys, argv, message):
    from adaptmpc.experiments.cli import main

    out = tmp_path / "run"
    with pytest.raises(SystemExit) as exit_info:
        main([*argv, "--out", str(out)])
    assert exit_info.value.code == 2 and message in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize("command", [["eval", "--method", "zero", "--task", "stack-square"], ["table"],
                                     ["collect"], ["demo", "--no-video"]])
def test_an_out_that_is_a_file_is_an_error(tmp_path, capsys, command):
    from adaptmpc.experiments.cli import main

    out = tmp_path / "file"
    out.write_text("keep me")
    with pytest.raises(SystemExit) as exit_info:
        main([*command, "--out", str(out)])
    assert exit_info.value.code == 2 and "--out must be a folder" in capsys.readouterr().err
    assert out.read_text() == "keep me"


def test_plot_episode_names_what_it_wrote_and_what_is_missing(tmp_path, capsys):
    from adaptmpc.experiments.cli import main
    from adaptmpc.experiments.evaluate import evaluate

    list(evaluate(["stack-square"], ["zero"], [0], tmp_path / "run", progress=False))
    plots = tmp_path / "plots"
    plots.mkdir()
    base = ["plot-episode", "--run", str(tmp_path / "run"), "--task", "stack-square", "--method", "zero"]
    assert main([*base, "--seed", "0", "--out", str(plots)]) == 0
    png = plots / "stack-square-zero-seed0.png"
    assert png.is_file() and f"wrote {png}" in capsys.readouterr().out
    with pytest.raises(SystemExit) as exit_info:
        main([*base, "--seed", "7"])
    assert exit_info.value.code == 2 and "no episode (stack-square, zero, seed 7)" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_info:
        main([*base, "--seed", "0", "--out", str(tmp_path / "plot.xyz")])
    assert exit_info.value.code == 2 and "a file ending in .png, .pdf, .svg" in capsys.readouterr().err


def test_errors_found_while_working_are_one_line(tmp_path, capsys, net_copy, monkeypatch):
    from adaptmpc.experiments.cli import main

    raw = bytearray((net_copy / "nn1.safetensors").read_bytes())
    raw[len(raw) // 2] ^= 0x04
    (net_copy / "nn1-without-stack-square.safetensors").write_bytes(bytes(raw))
    shutil.copy(net_copy / "nn1.json", net_copy / "nn1-without-stack-square.json")
    monkeypatch.delenv("ADAPTMPC_TRACEBACK", raising=False)
    argv = ["eval", "--method", "adapt-nn1", "--task", "stack-square", "--trials", "1", "--priors", str(net_copy),
            "--out", str(tmp_path / "run"), "--quiet"]
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    err = capsys.readouterr().err
    assert exit_info.value.code == 2 and "adaptmpc eval: error:" in err and "does not match its manifest" in err
    monkeypatch.setenv("ADAPTMPC_TRACEBACK", "1")
    with pytest.raises(ValueError, match="does not match its manifest"):
        main(argv)


def test_train_prior_checks_the_tasks_before_training(data, capsys):
    from adaptmpc.experiments.cli import main

    for shard in data.rglob("*.npz"):
        with np.load(shard) as z:
            if "insert-cross" in set(z["task"].tolist()):
                shard.unlink()
    with pytest.raises(SystemExit) as exit_info:
        main(["train-prior", "--arch", "nn1", "--exclude", "all", "--data", str(data), "--out",
              str(data / "nets"), "--quiet"])
    assert exit_info.value.code == 2 and "no transitions of insert-cross" in capsys.readouterr().err
    assert not (data / "nets").exists() or not list((data / "nets").glob("*.json"))


def test_options_are_checked_before_any_work():
    from adaptmpc import ForgettingOptions

    with pytest.raises(ValueError, match="beta_init must be within beta_bounds"):
        ForgettingOptions(beta_init=0.05, beta_bounds=(0.1, 0.99))
    with pytest.raises(ValueError, match="n_init"):
        ForgettingOptions(n_init=1e5, n_bounds=(0.1, 1e4))


def _long_problem(T: int = 10000):
    dx, du = 32, 7
    rng = np.random.default_rng(1)
    cost = EndEffectorCost(dx, du, [14, 17, 20], 0.1 * np.ones((3, 3)), 1e-2 * np.eye(du))
    F = np.hstack([np.eye(dx), 0.01 * rng.standard_normal((dx, du))])
    return ILQR(T, dx, du, max_iter=3), 0.1 * np.ones(dx), F, np.zeros(dx), cost


def test_solvers_in_threads_give_the_sequential_plans():
    problems = [_long_problem(200) for _ in range(3)]
    want = [s.solve(x0, F, f, c).u for s, x0, F, f, c in problems]
    got: list = [None] * 3

    def work(i):
        s, x0, F, f, c = problems[i]
        for _ in range(5):
            got[i] = s.solve(x0, F, f, c).u

    run_in_threads(work, 3)
    for g, w in zip(got, want):
        np.testing.assert_array_equal(g, w)


def test_one_solver_used_by_two_threads_at_once_is_refused():
    solver, x0, F, f, cost = _long_problem()
    started, errors = threading.Event(), []

    def long_solve():
        started.set()
        solver.solve(x0, F, f, cost)

    thread = threading.Thread(target=long_solve)
    thread.start()
    started.wait()
    import time

    time.sleep(0.02)  # the long solve (about 0.15 s) is under way, without the GIL
    try:
        solver.solve(x0, F, f, cost)
    except RuntimeError as err:
        errors.append(str(err))
    thread.join()
    assert errors and "in use by another thread" in errors[0]
    assert solver.solve(x0, F, f, cost).u.shape == (10000, 7)  # free again afterwards


def test_targets_given_to_a_solve_leave_the_cost_alone():
    dx, du, T = 9, 3, 20
    a, b = np.zeros((3, 3)), np.full((3, 3), 0.5)
    cost = EndEffectorCost(dx, du, [0, 3, 6], a, 1e-2 * np.eye(du))
    F = np.hstack([np.eye(dx), 0.1 * np.random.default_rng(0).standard_normal((dx, du))])
    solver, x0 = ILQR(T, dx, du), 0.1 * np.ones(dx)
    at_b = solver.solve(x0, F, np.zeros(dx), cost, targets=b).u
    np.testing.assert_array_equal(cost.targets, a)
    cost.set_targets(b)
    np.testing.assert_array_equal(solver.solve(x0, F, np.zeros(dx), cost).u, at_b)
    with pytest.raises(ValueError, match=r"targets must have shape \(P, 3\)"):
        solver.solve(x0, F, np.zeros(dx), cost, targets=np.zeros((2, 3)))

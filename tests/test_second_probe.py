"""The faults a second hostile and careless probe found, one test each:
resumed runs that mixed priors, a video reported written on a full disk,
deeply nested TOML, a summary of the folder instead of the run, unbounded
--trials, records that parse but have bad fields, a records file that is not
a regular file, truthy strings as booleans, an empty --seeds, and the smaller
ones (Ctrl-C, the oracle's input, subnormal sizes, overflow warnings, a prior
of the wrong shape, the lock file left behind, extras named one at a time).
Each test reproduces the failure first and pins the fixed behaviour."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
import warnings

import numpy as np
import pytest

from adaptmpc.experiments.cli import main
from adaptmpc.experiments.evaluate import evaluate
from adaptmpc.experiments.records import RecordLog, read_records, summarise


def _one_line_error(capsys, argv, message):
    """main(argv) ends with status 2 and one error line containing message."""
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    err = capsys.readouterr().err
    assert exit_info.value.code == 2, err
    assert message in err, err
    assert "Traceback" not in err
    return err


# ---------------------------------------------------------------- 1: resuming under other priors or data

def _shipped_copy(folder, arch="nn2", task="stack-square"):
    from adaptmpc.priors.serialization import SHIPPED

    folder.mkdir(parents=True, exist_ok=True)
    for ext in (".safetensors", ".json"):
        shutil.copy(SHIPPED / f"{arch}-without-{task}{ext}", folder / f"{arch}-without-{task}{ext}")
    return folder


def test_a_resume_under_other_network_priors_refuses_and_the_same_priors_resume(tmp_path, data, capsys):
    from adaptmpc.experiments.prior_cache import clear_loaded
    from adaptmpc.experiments.training import train_prior

    run = tmp_path / "run"
    base = ["eval", "--method", "nn2-only", "--task", "stack-square", "--out", str(run), "--quiet"]
    assert main([*base, "--seeds", "0"]) == 0
    (first,) = read_records(run / "episodes.jsonl")
    assert first["prior"].startswith("nn2:")
    # A copy of the same files elsewhere is the same prior: the run resumes.
    same = _shipped_copy(tmp_path / "same")
    assert main([*base, "--seeds", "0-1", "--priors", str(same)]) == 0
    assert len(read_records(run / "episodes.jsonl")) == 2
    # A network trained otherwise (here: one epoch on the tiny data) is another prior.
    other = tmp_path / "other"
    train_prior(data, "nn2", "stack-square", other, progress=False, max_epochs=1, robot=None)
    clear_loaded()
    before = (run / "episodes.jsonl").read_bytes()
    _one_line_error(capsys, [*base, "--seeds", "0-2", "--priors", str(other)], "other priors")
    assert (run / "episodes.jsonl").read_bytes() == before  # nothing reused, nothing lost
    assert main([*base, "--seeds", "0-2", "--priors", str(other), "--out", str(tmp_path / "run2")]) == 0
    assert len(read_records(tmp_path / "run2" / "episodes.jsonl")) == 3


def test_a_resume_on_other_prior_data_refuses(tmp_path, data, capsys):
    run = tmp_path / "run"
    list(evaluate(["stack-square"], ["adapt-linear"], [0], run, progress=False, data=data))
    (rec,) = read_records(run / "episodes.jsonl")
    assert rec["prior"].startswith("linear:")
    shard = next(p for p in sorted(data.rglob("*.npz")) if ".priors" not in p.parts)
    shutil.copy(shard, shard.with_name("extra-" + shard.name))  # more data: another prior
    with pytest.raises(ValueError, match="other priors .*give another --out"):
        list(evaluate(["stack-square"], ["adapt-linear"], [0, 1], run, progress=False, data=data))
    assert len(read_records(run / "episodes.jsonl")) == 1


def test_records_without_provenance_or_of_another_version_are_not_resumed(tmp_path):
    run = tmp_path / "run"
    list(evaluate(["stack-square"], ["zero"], [0], run, progress=False))
    path = run / "episodes.jsonl"
    (rec,) = read_records(path)
    assert rec["prior"] is None and rec["versions"]["adaptmpc"]
    for edit, message in ((lambda r: r.pop("prior"), "recorded without prior"),
                          (lambda r: r["versions"].update(adaptmpc="0.0.1"), "another version of adaptmpc")):
        changed = json.loads(json.dumps(rec))
        edit(changed)
        path.write_text(json.dumps(changed) + "\n")
        with pytest.raises(ValueError, match=message):
            list(evaluate(["stack-square"], ["zero"], [0, 1], run, progress=False))
        assert path.read_text() == json.dumps(changed) + "\n"


# ---------------------------------------------------------------- 2: a video cut short by a full disk

_LIMITED = textwrap.dedent("""
    import resource, signal, sys
    from adaptmpc.experiments import media

    real = media.write_mp4

    def write_mp4_on_a_full_disk(*args, **kwargs):
        # The encoder (a child process) inherits a 4 KB limit on file size,
        # as if the disk were full; the records were written before.
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        old = resource.getrlimit(resource.RLIMIT_FSIZE)
        resource.setrlimit(resource.RLIMIT_FSIZE, (4096, old[1]))
        try:
            return real(*args, **kwargs)
        finally:
            resource.setrlimit(resource.RLIMIT_FSIZE, old)

    media.write_mp4 = write_mp4_on_a_full_disk
    from adaptmpc.experiments.cli import main
    sys.exit(main(sys.argv[1:]))
""")


def test_an_mp4_cut_short_by_a_full_disk_is_an_error_and_the_records_stay(tmp_path):
    result = subprocess.run([sys.executable, "-c", _LIMITED, "eval", "--method", "zero", "--task", "stack-square",
                             "--seeds", "0", "--out", str(tmp_path), "--video", "--quiet"],
                            capture_output=True, text=True, check=False, env=dict(os.environ, MUJOCO_GL="egl"),
                            timeout=300)
    assert result.returncode == 2, result.stderr
    assert "incomplete MP4" in result.stderr and "Traceback" not in result.stderr
    assert "wrote" not in result.stdout
    assert not list((tmp_path / "videos").iterdir())  # no partial file, under any name
    assert len(read_records(tmp_path / "episodes.jsonl")) == 1


def test_a_truncated_mp4_is_not_complete(tmp_path):
    from adaptmpc.experiments.media import mp4_is_complete, write_mp4

    frames = [np.random.default_rng(k).integers(0, 255, (32, 48, 3), dtype=np.uint8) for k in range(8)]
    path = write_mp4(frames, tmp_path / "clip.mp4")
    assert mp4_is_complete(path)
    raw = path.read_bytes()
    for cut in (8, len(raw) // 2, len(raw) - 1):
        path.write_bytes(raw[:cut])
        assert not mp4_is_complete(path)


# ---------------------------------------------------------------- 3: deeply nested TOML

@pytest.mark.parametrize("text", ["z = " + "[" * 500 + "]" * 500 + "\n",
                                  "a" + ".a" * 20000 + " = 1\n",  # the parser's memory grows with its square
                                  "[" + ".".join(["t"] * 40) + "]\nx = 1\n"])
def test_deeply_nested_toml_is_a_one_line_error(tmp_path, capsys, text):
    from adaptmpc.envs.taskfile import load_task
    from adaptmpc.experiments.variants import VariantFileError, load_variants

    task = tmp_path / "deep.toml"
    task.write_text(text)
    with pytest.raises(ValueError, match="these files nest at most 16 levels"):
        load_task(task)
    with pytest.raises(VariantFileError, match="these files nest at most 16 levels"):
        load_variants(task)
    _one_line_error(capsys, ["eval", "--method", "zero", "--task", str(task), "--out", str(tmp_path / "r")],
                    "nest at most 16 levels")


def test_deeply_nested_json_in_records_and_manifests_is_refused(tmp_path, net_copy):
    from adaptmpc.experiments.records import parse_record
    from adaptmpc.priors.serialization import load_manifest

    assert parse_record("[" * 100_000 + "]" * 100_000) is None
    run = tmp_path / "run"
    list(evaluate(["stack-square"], ["zero"], [0], run, progress=False))
    (good,) = read_records(run / "episodes.jsonl")
    line = json.dumps(good)
    for depth in (5, 50, 900, 990, 5000):  # the same answer at any depth, whatever the parser's stack allows
        assert parse_record(line[:-1] + ', "extra": ' + "[" * depth + "1" + "]" * depth + "}") is None
    assert parse_record(json.dumps(dict(good, extra=[[1]]))) is not None  # unknown shallow fields are kept
    (net_copy / "nn2.json").write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(ValueError, match="unreadable manifest"):
        load_manifest(net_copy / "nn2.safetensors")


@pytest.fixture
def net_copy(tmp_path):
    return _shipped_copy(tmp_path / "nets", "nn2") and _rename(tmp_path / "nets")


def _rename(folder):
    for ext in (".safetensors", ".json"):
        (folder / f"nn2-without-stack-square{ext}").rename(folder / f"nn2{ext}")
    return folder


# ---------------------------------------------------------------- 4, 5, 9: seeds and trials

def test_the_eval_summary_counts_the_runs_seeds_only(tmp_path, capsys):
    base = ["eval", "--method", "zero", "--task", "stack-square", "--out", str(tmp_path), "--quiet"]
    assert main([*base, "--seeds", "0-1"]) == 0
    assert "0/2 successes (seeds 0-1)" in capsys.readouterr().out
    assert main([*base, "--seeds", "7"]) == 0
    assert "zero on stack-square: 0/1 successes (seed 7)" in capsys.readouterr().out
    assert summarise(tmp_path / "episodes.jsonl") == {("stack-square", "zero"): (0, 3)}  # the folder keeps all


@pytest.mark.parametrize("extra, message", [
    (["--trials", "1000000000"], "--trials must be in [1, 1000000]"),
    (["--seeds", ""], "--seeds must list non-negative seeds"),
    (["--seeds", " , "], "--seeds must list non-negative seeds"),
])
def test_trials_are_bounded_and_an_empty_seed_list_is_an_error(tmp_path, capsys, extra, message):
    out = tmp_path / "run"
    _one_line_error(capsys, ["eval", "--method", "zero", "--task", "stack-square", *extra, "--out", str(out)], message)
    assert not out.exists()


# ---------------------------------------------------------------- 6: records that parse but have bad fields

@pytest.mark.parametrize("edit", [
    {"distances": None}, {"final_distance": None}, {"contacts": 5}, {"distances": ["far"]},
    {"first_success_step": -1}, {"target_error": None}, {"dt": 0}, {"dt": 1e308}, {"final_distance": float("nan")},
    {"diagnostics": {"beta": [{}]}}, {"diagnostics": {"N": [1, 1, []]}}, "minimal",
])
def test_a_record_with_bad_fields_is_set_aside_everywhere(tmp_path, capsys, caplog, edit):
    run = tmp_path / "run"
    list(evaluate(["stack-square"], ["zero"], [0], run, progress=False))
    path = run / "episodes.jsonl"
    (good,) = read_records(path)
    bad = dict(good, seed=1)
    if edit == "minimal":
        bad = {k: bad[k] for k in ("task", "method", "seed", "success")}
    else:
        bad.update(edit)
    with path.open("a") as fh:
        fh.write(json.dumps(bad) + "\n")
    assert summarise(path) == {("stack-square", "zero"): (0, 1)}  # the tallies do not count it
    _one_line_error(capsys, ["plot-episode", "--run", str(run), "--task", "stack-square", "--method", "zero",
                             "--seed", "1"], "no episode (stack-square, zero, seed 1)")
    assert main(["plot-episode", "--run", str(run), "--task", "stack-square", "--method", "zero"]) == 0
    # Resuming sets it aside (it no longer blocks the run) and runs the episode again.
    more = list(evaluate(["stack-square"], ["zero"], [0, 1], run, progress=False))
    assert [r["seed"] for r in more] == [1]
    assert "set aside 1 line(s)" in caplog.text
    assert json.loads((run / "episodes.rejected.jsonl").read_text()) == json.loads(json.dumps(bad))


# ---------------------------------------------------------------- 7: a records file that is not a regular file

_READ = "import sys; from adaptmpc.experiments.records import read_records; read_records(sys.argv[1])"


@pytest.mark.parametrize("kind", ["fifo", "device-link"])
def test_a_records_file_that_is_not_a_regular_file_is_refused(tmp_path, kind):
    run = tmp_path / "run"
    run.mkdir()
    path = run / "episodes.jsonl"
    if kind == "fifo":
        os.mkfifo(path)
    else:
        path.symlink_to("/dev/zero")
    for argv in ([sys.executable, "-c", _READ, str(path)],
                 [sys.executable, "-m", "adaptmpc", "eval", "--method", "zero", "--task", "stack-square", "--seeds",
                  "0", "--out", str(run), "--quiet"]):
        result = subprocess.run(argv, capture_output=True, text=True, check=False, timeout=120)  # no hang
        assert result.returncode != 0 and "must be a regular file" in result.stderr
    assert result.returncode == 2 and len(result.stderr.strip().splitlines()) == 1, result.stderr  # the command
    result = subprocess.run([sys.executable, "-m", "adaptmpc", "plot-episode", "--run", str(path), "--task",
                             "stack-square", "--method", "zero"], capture_output=True, text=True, check=False,
                            timeout=120)
    assert result.returncode == 2 and "Traceback" not in result.stderr


# ---------------------------------------------------------------- 8: booleans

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


# ---------------------------------------------------------------- the smaller ones

def test_ctrl_c_prints_one_line_with_the_resume_command_and_keeps_the_records(tmp_path):
    cmd = [sys.executable, "-m", "adaptmpc", "table", "--methods", "zero", "--seeds", "0-29", "--out", str(tmp_path),
           "--workers", "2", "--quiet"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    path = tmp_path / "episodes.jsonl"
    deadline = time.time() + 120
    while time.time() < deadline and (not path.exists() or len(path.read_text().splitlines()) < 3):
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGINT)  # as the terminal does: the driver and its workers
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "interrupted" in lines[0] and "run the same command" in lines[0], err
    assert "adaptmpc table --methods zero" in lines[0]
    kept = read_records(path)
    assert 3 <= len(kept) < 120
    assert not (tmp_path / "episodes.jsonl.lock").exists()


def test_the_oracle_checks_its_input():
    from adaptmpc.controllers.oracle import OracleMPC
    from adaptmpc.envs import make

    env = make("stack-square", seed=0)
    oracle = OracleMPC(env, linearize="current")
    x = env.state()
    oracle.reset(x, seed=0)
    for bad, error, message in ((np.full_like(x, np.nan), ValueError, "x contains NaN or inf"),
                                (x[:-1], ValueError, r"x must have shape \(32,\)"),
                                (x.astype(complex), TypeError, "x must be a real array"),
                                (np.r_[x[:7], np.full(7, 1e300), x[14:]], ValueError, "cannot integrate a step")):
        with pytest.raises(error, match=message):
            oracle.act(bad)
    u = oracle.act(x)  # still in working order
    assert u.shape == (7,) and np.all(np.isfinite(u))


@pytest.mark.parametrize("field, value", [("half_width", 1e-320), ("depth", 5e-324), ("clearance", 1e-310),
                                          ("chamfer", 1e-320)])
def test_subnormal_sizes_are_refused(field, value):
    import dataclasses

    from adaptmpc.envs.specs import TASKS_SPECS

    base = TASKS_SPECS["insert-cylinder"] if field != "chamfer" else TASKS_SPECS["nail-bench"]
    with pytest.raises(ValueError, match=field):
        dataclasses.replace(base, name="tiny", **{field: value})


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


def _cost(dx, du):
    from adaptmpc.core import EndEffectorCost

    return EndEffectorCost(dx, du, [0], np.array([[0.3, -0.2, 0.1]]), 1e-3 * np.eye(du))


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


def test_no_lock_file_is_left_behind(tmp_path):
    list(evaluate(["stack-square"], ["zero"], [0], tmp_path, progress=False))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["episodes.jsonl"]
    with RecordLog(tmp_path / "episodes.jsonl") as log:
        assert (tmp_path / "episodes.jsonl.lock").exists() and log.completed
    assert not (tmp_path / "episodes.jsonl.lock").exists()


def test_every_missing_extra_is_named_at_once(monkeypatch, capsys):
    from adaptmpc.experiments import cli

    monkeypatch.setattr(cli, "_installed", lambda module: module not in ("mujoco", "torch"))
    with pytest.raises(SystemExit) as exit_info:
        cli.main(["demo", "--no-video"])
    message = str(exit_info.value.code)
    assert "the 'sim' and 'learn' extras (mujoco, torch not installed)" in message
    assert "pip install 'adaptmpc[sim,learn]'" in message


# ---------------------------------------------------------------- from a hostile review of the fixes

def test_a_records_file_that_is_a_link_is_locked_and_rewritten_where_it_lies(tmp_path):
    target = tmp_path / "store"
    target.mkdir()
    (target / "real.jsonl").write_text("")
    for name in ("a", "b"):
        (tmp_path / name).mkdir()
        (tmp_path / name / "episodes.jsonl").symlink_to(target / "real.jsonl")
    with RecordLog(tmp_path / "a" / "episodes.jsonl"):
        from adaptmpc.experiments.records import RecordsInUseError

        with pytest.raises(RecordsInUseError):  # the same file by another link: one writer
            RecordLog(tmp_path / "b" / "episodes.jsonl").__enter__()
    list(evaluate(["stack-square"], ["zero"], [0], tmp_path / "a", progress=False))
    with (target / "real.jsonl").open("a") as fh:
        fh.write("garbage\n")
    list(evaluate(["stack-square"], ["zero"], [0, 1], tmp_path / "a", progress=False))
    assert (tmp_path / "a" / "episodes.jsonl").is_symlink()  # still the link, the file it names rewritten
    assert [r["seed"] for r in read_records(target / "real.jsonl")] == [0, 1]
    assert (target / "episodes.rejected.jsonl").read_text() == "garbage\n"


def test_a_leftover_temporary_link_is_never_written_through(tmp_path):
    list(evaluate(["stack-square"], ["zero"], [0], tmp_path, progress=False))
    precious = tmp_path / "precious.txt"
    precious.write_text("precious")
    (tmp_path / "episodes.jsonl.tmp").symlink_to(precious)
    with (tmp_path / "episodes.jsonl").open("a") as fh:
        fh.write("bad\n")
    list(evaluate(["stack-square"], ["zero"], [0, 1], tmp_path, progress=False))
    assert precious.read_text() == "precious" and not (tmp_path / "episodes.jsonl").is_symlink()
    assert len(read_records(tmp_path / "episodes.jsonl")) == 2


def test_a_writer_never_removes_a_lock_that_is_not_its_own(tmp_path):
    path = tmp_path / "episodes.jsonl"
    first = RecordLog(path).__enter__()
    first.lock_path.unlink()  # someone removes the lock the first writer holds
    second = RecordLog(path).__enter__()  # and a second writer takes a new one
    first.__exit__(None, None, None)
    assert second.lock_path.exists()  # the first writer's release left the second's lock alone
    from adaptmpc.experiments.records import RecordsInUseError

    with pytest.raises(RecordsInUseError):
        RecordLog(path).__enter__()
    second.__exit__(None, None, None)


def test_seed_lists_are_bounded_while_they_are_read(capsys):
    text = ",".join(["0-999999"] * 8)
    err = _one_line_error(capsys, ["eval", "--method", "zero", "--task", "stack-square", "--seeds", text, "--out",
                                   "unused"], "at most 1000000 seeds")
    assert len(err) < 300


def test_a_path_with_a_newline_stays_one_line(tmp_path, capsys):
    out = tmp_path / "a\nb"
    (out / "episodes.jsonl").mkdir(parents=True)
    _one_line_error(capsys, ["eval", "--method", "zero", "--task", "stack-square", "--seeds", "0", "--out", str(out),
                             "--quiet"], "a\\nb")

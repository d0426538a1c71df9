"""The records of an evaluation (adaptmpc.experiments.records): one writer
at a time (the lock, also through a link to the same file, never removing
another writer's lock, never left behind), lines that are not records or
have bad fields set aside everywhere (and deeply nested JSON refused), and
a records file that is not a regular file refused; a records file that is a
link is rewritten where it lies, a leftover temporary link never written
through."""

from __future__ import annotations

from extras import requires

requires("sim", "learn")

import json
import logging
import os
import subprocess
import sys

import pytest

from adaptmpc.experiments.cli import main
from adaptmpc.experiments.evaluate import evaluate
from adaptmpc.experiments.records import RecordLog, read_records, summarise

from command_line import one_line_error as _one_line_error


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


def test_no_lock_file_is_left_behind(tmp_path):
    list(evaluate(["stack-square"], ["zero"], [0], tmp_path, progress=False))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["episodes.jsonl"]
    with RecordLog(tmp_path / "episodes.jsonl") as log:
        assert (tmp_path / "episodes.jsonl.lock").exists() and log.completed
    assert not (tmp_path / "episodes.jsonl.lock").exists()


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


# ---------------------------------------------------------------- lines set aside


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


# ---------------------------------------------------------------- a records file that is not a regular file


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

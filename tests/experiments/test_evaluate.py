"""Evaluation (adaptmpc.experiments.evaluate): one JSON line per finished
episode, resuming after an interruption without loss or repetition, the
same records from parallel workers, repeated tasks, methods and seeds run
once, every argument checked before anything is created, and the
provenance that decides what resumes: a folder of another target error, of
other priors (network files, prior data), of records without provenance or
of another version, or of another task under the same name is not
resumed."""

from __future__ import annotations

from extras import requires

requires("sim", "learn")

import json
import shutil

import numpy as np
import pytest

from adaptmpc.envs import TASKS_SPECS
from adaptmpc.envs.taskfile import dump_task
from adaptmpc.experiments.cli import main
from adaptmpc.experiments.evaluate import evaluate
from adaptmpc.experiments.records import RecordLog, read_records, summarise

from command_line import one_line_error as _one_line_error


def test_evaluation_resumes_without_loss_or_repetition(tmp_path):
    records = list(evaluate(["insert-cylinder"], ["zero"], [0, 1], tmp_path, progress=False))
    assert [r["seed"] for r in records] == [0, 1]
    path = tmp_path / "episodes.jsonl"
    with path.open("a") as fh:  # a run killed in the middle of a write
        fh.write('{"task": "insert-cylinder", "meth')
    with RecordLog(path) as record_log:
        assert record_log.completed == {("insert-cylinder", "zero", 0), ("insert-cylinder", "zero", 1)}
        assert record_log.rejected == 1  # the torn line, set aside
    assert (tmp_path / "episodes.rejected.jsonl").read_text() == '{"task": "insert-cylinder", "meth\n'
    more = list(evaluate(["insert-cylinder"], ["zero"], [0, 1, 2, 3], tmp_path, progress=False))
    assert sorted(r["seed"] for r in more) == [2, 3]
    lines = path.read_text().splitlines()
    seeds = [json.loads(line)["seed"] for line in lines]
    assert sorted(seeds) == [0, 1, 2, 3]
    assert summarise(path) == {("insert-cylinder", "zero"): (0, 4)}


def test_parallel_workers_give_the_same_records(tmp_path):
    a = sorted((r["seed"], r["final_distance"]) for r in evaluate(["insert-cross"], ["zero"], [5, 6, 7], tmp_path / "a", progress=False))
    b = sorted((r["seed"], r["final_distance"]) for r in evaluate(["insert-cross"], ["zero"], [5, 6, 7], tmp_path / "b", workers=2, progress=False))
    assert a == b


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


# ---------------------------------------------------------------- what resumes


def test_a_folder_of_another_target_error_is_not_resumed(tmp_path):
    from adaptmpc.experiments.evaluate import evaluate

    list(evaluate(["stack-square"], ["zero"], [0], tmp_path, progress=False, target_error=0.01))
    with pytest.raises(ValueError, match="another target error: target_error = 0.01, this run.s 0.0.*give another --out"):
        list(evaluate(["stack-square"], ["zero"], [0, 1], tmp_path, progress=False))
    assert len(list(evaluate(["stack-square"], ["zero"], [0, 1], tmp_path, progress=False, target_error=0.01))) == 1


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


def test_records_of_another_task_under_the_same_name_are_not_resumed(tmp_path):
    from adaptmpc.experiments.evaluate import evaluate

    first = TASKS_SPECS["nail-bench"].replace(name="dup")
    list(evaluate([first], ["zero"], [0], tmp_path, progress=False))
    assert len(list(evaluate([first], ["zero"], [0], tmp_path, progress=False))) == 0  # resumed: done
    with pytest.raises(ValueError, match="holds episodes of zero on dup made with another task under the same name"):
        list(evaluate([first.replace(friction=0.3)], ["zero"], [0], tmp_path, progress=False))
    from adaptmpc.experiments.cli import main

    other = tmp_path / "dup.toml"
    other.write_text(dump_task(first.replace(friction=0.3)))
    with pytest.raises(SystemExit):  # its plot would show the first task's episode
        main(["plot-episode", "--run", str(tmp_path), "--task", str(other), "--method", "zero", "--seed", "0"])
    same = tmp_path / "dup-same.toml"
    same.write_text(dump_task(first))
    assert main(["plot-episode", "--run", str(tmp_path), "--task", str(same), "--method", "zero", "--seed", "0",
                 "--out", str(tmp_path / "p.png")]) == 0

"""The command line (adaptmpc.experiments.cli): unknown commands and tasks
refused; bad values (seeds, trials, weight decay), an --out that is a file,
seed lists too long and a path with a newline are one-line errors that write
nothing; errors found while working are one line (a traceback on request);
the eval command prints the success count of the run's seeds, writes a
video and says which prior a task file gets; the task lists; plot-episode
names what it wrote and what is missing; train-prior checks the tasks and
collect that there is something to collect before any work; Ctrl-C prints
one line with the command that resumes."""

from __future__ import annotations

from extras import requires

requires("sim", "learn", "video")

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from adaptmpc.envs import NEW_TASKS, TASKS, TASKS_SPECS
from adaptmpc.envs.taskfile import dump_task
from adaptmpc.experiments.cli import main
from adaptmpc.experiments.records import read_records, summarise

from command_line import one_line_error as _one_line_error

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "tasks"


@pytest.mark.parametrize("argv", [["bogus"], []])
def test_cli_rejects_unknown_commands(argv):
    result = subprocess.run([sys.executable, "-m", "adaptmpc", *argv], capture_output=True, text=True, check=False)
    assert result.returncode == 2


def test_eval_command_rejects_unknown_tasks(tmp_path):
    result = subprocess.run([sys.executable, "-m", "adaptmpc", "eval", "--method", "zero", "--task", "nope",
                             "--out", str(tmp_path)], capture_output=True, text=True, check=False)
    assert result.returncode != 0 and "unknown task 'nope'" in result.stderr


@pytest.mark.parametrize("argv, message", [
    (["eval", "--method", "zero", "--task", "stack-square", "--seed", "-1"], "--seed must be >= 0, got -1"),
    (["eval", "--method", "zero", "--task", "stack-square", "--seeds", "-3"], "--seeds must list non-negative"),
    (["eval", "--method", "zero", "--task", "stack-square", "--trials", "0"], "--trials must be in [1, 1000000]"),
    (["table", "--seeds", "0-2,x"], "--seeds must list non-negative"),
    (["eval", "--method", "zero", "--task", "stack-square", "--seeds", "0-100000000000"], "at most 1000000 seeds"),
    (["collect", "--seed", "-5"], "--seed must be >= 0"),
    (["collect", "--address", "10.0.0.1:6379"], "--address is a Ray cluster's: give --backend ray"),
    (["eval", "--method", "zero", "--task", "stack-square", "--no-task-defaults"], "--no-task-defaults applies to"),
    (["table", "--methods", "zero", "--no-task-defaults"], "--no-task-defaults applies to"),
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


@pytest.mark.parametrize("extra, message", [
    (["--trials", "1000000000"], "--trials must be in [1, 1000000]"),
    (["--seeds", ""], "--seeds must list non-negative seeds"),
    (["--seeds", " , "], "--seeds must list non-negative seeds"),
])
def test_trials_are_bounded_and_an_empty_seed_list_is_an_error(tmp_path, capsys, extra, message):
    out = tmp_path / "run"
    _one_line_error(capsys, ["eval", "--method", "zero", "--task", "stack-square", *extra, "--out", str(out)], message)
    assert not out.exists()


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


# ---------------------------------------------------------------- the commands


def test_eval_command_prints_the_success_count_and_writes_a_video(tmp_path):
    env = dict(os.environ, MUJOCO_GL="egl")
    result = subprocess.run(
        [sys.executable, "-m", "adaptmpc", "eval", "--method", "zero", "--task", "stack-square", "--trials", "2",
         "--out", str(tmp_path), "--video", "--quiet"],
        capture_output=True, text=True, check=False, env=env,
    )
    assert result.returncode == 0, result.stderr
    assert "zero on stack-square: 0/2 successes" in result.stdout
    mp4 = tmp_path / "videos" / "stack-square-zero-seed0.mp4"  # the video extra is part of the test set-up
    assert mp4.is_file() and mp4.stat().st_size > 1_000 and mp4.read_bytes()[4:8] == b"ftyp"
    assert f"wrote {mp4}" in result.stdout
    assert len((tmp_path / "episodes.jsonl").read_text().splitlines()) == 2


def test_the_eval_summary_counts_the_runs_seeds_only(tmp_path, capsys):
    base = ["eval", "--method", "zero", "--task", "stack-square", "--out", str(tmp_path), "--quiet"]
    assert main([*base, "--seeds", "0-1"]) == 0
    assert "0/2 successes (seeds 0-1)" in capsys.readouterr().out
    assert main([*base, "--seeds", "7"]) == 0
    assert "zero on stack-square: 0/1 successes (seed 7)" in capsys.readouterr().out
    assert summarise(tmp_path / "episodes.jsonl") == {("stack-square", "zero"): (0, 3)}  # the folder keeps all


def _cli(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "adaptmpc", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=300, check=False)


def test_eval_runs_a_task_file_and_says_which_prior(tmp_path):
    task = tmp_path / "my-gear.toml"
    task.write_text(dump_task(TASKS_SPECS["gear-shaft"].replace(name="my-gear", clearance=0.002)))
    done = _cli("eval", "--method", "nn2-tvk-only", "--task", f"{task},nail-bench", "--seeds", "0", "--out",
                str(tmp_path / "run"), "--quiet", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "my-gear, nail-bench: no nn2 prior was trained without them" in done.stdout
    # the old id names the method it became
    assert "ours-nn2-only on my-gear: " in done.stdout and "ours-nn2-only on nail-bench: " in done.stdout
    names = {json.loads(line)["task"] for line in (tmp_path / "run" / "episodes.jsonl").read_text().splitlines()}
    assert names == {"my-gear", "nail-bench"}
    bad = _cli("eval", "--method", "zero", "--task", "gears", "--seeds", "0", "--out", str(tmp_path / "x"),
               cwd=tmp_path)
    assert bad.returncode == 2 and "unknown task 'gears'" in bad.stderr


def test_the_command_line_task_lists():
    import argparse

    from adaptmpc.experiments.cli import _tasks

    parser = argparse.ArgumentParser()
    assert [t.name for t in _tasks("nail-bench,new, all", parser)] == list(NEW_TASKS + TASKS)
    same = str(EXAMPLES / "nail-bench.toml")
    assert [t.name for t in _tasks(f"nail-bench,{same}", parser)] == ["nail-bench"]
    with pytest.raises(SystemExit):
        _tasks("gears", parser)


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


def test_collecting_nothing_is_refused(tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["collect", "--episodes-per-task", "0", "--free-motion", "0", "--out", str(tmp_path / "d")])
    assert exit_info.value.code == 2 and "nothing to collect" in capsys.readouterr().err
    assert not (tmp_path / "d").exists()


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

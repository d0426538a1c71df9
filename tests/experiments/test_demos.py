"""The demonstrations (adaptmpc.experiments.demos): the core demo reaches
its target, directly and from the command line, and the one-shot demo
prints its outcome and the method's measured rate and writes its media, on
a paper task and on a task file (with the prior trained on every task and
the new tasks' rates)."""

from __future__ import annotations

from extras import requires

requires("sim", "learn", "video")

import json
import os
import subprocess
import sys
from pathlib import Path

import adaptmpc
from adaptmpc.experiments.demos import run_core_demo


def test_core_demo_reaches_the_target(capsys):
    final = run_core_demo(steps=60, seed=3)
    out = capsys.readouterr().out
    assert "iteration  0" in out and "final distance" in out
    assert final < 0.005


def test_cli_demo_runs():
    result = subprocess.run([sys.executable, "-m", "adaptmpc", "demo", "--core", "--steps", "20"], capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stderr
    assert "first plan, total cost per iteration" in result.stdout


def test_one_shot_demo_prints_the_outcome_and_writes_a_video_and_a_plot(tmp_path):
    env = dict(os.environ, MUJOCO_GL="egl")
    result = subprocess.run([sys.executable, "-m", "adaptmpc", "demo", "--out", str(tmp_path)], capture_output=True,
                            text=True, check=False, env=env)
    assert result.returncode == 0, result.stderr
    assert "ours-adapt-nn2 on insert-cylinder, seed 0, first attempt:" in result.stdout
    assert "never on insert-cylinder" in result.stdout and "final distance" in result.stdout
    # the method's measured rate on the task, from the shipped copy of the table's rates
    rates = json.loads((Path(adaptmpc.__file__).parent / "experiments" / "measured_rates.json").read_text())
    k, n = rates["successes"]["ours-adapt-nn2"]["insert-cylinder"]
    assert f"measured: ours-adapt-nn2 succeeds on insert-cylinder in {k} of {n} first attempts" in result.stdout
    mp4 = tmp_path / "insert-cylinder-ours-adapt-nn2-seed0.mp4"
    png = tmp_path / "insert-cylinder-ours-adapt-nn2-seed0.png"
    assert mp4.read_bytes()[4:8] == b"ftyp" and png.read_bytes()[:4] == b"\x89PNG"


def test_the_demo_on_a_task_file_uses_the_all_task_prior_and_the_new_task_rates(tmp_path):
    task = Path(__file__).resolve().parents[2] / "examples" / "tasks" / "gear-shaft.toml"
    result = subprocess.run([sys.executable, "-m", "adaptmpc", "demo", "--task", str(task), "--no-video", "--out",
                             str(tmp_path)], capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stderr
    assert "prior: nn2-all.safetensors" in result.stdout and "never on gear-shaft" in result.stdout
    rates = json.loads((Path(adaptmpc.__file__).parent / "experiments" / "measured_rates_new.json").read_text())
    k, n = rates["successes"]["ours-adapt-nn2"]["gear-shaft"]
    assert f"succeeds on gear-shaft in {k} of {n} first attempts" in result.stdout
    assert "the published new-task table" in result.stdout
    assert not list(tmp_path.glob("*.mp4")) and (tmp_path / "gear-shaft-ours-adapt-nn2-seed0.png").is_file()

"""The typed surface passes mypy --strict against the stubs, and the core
demonstration reaches its target."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from adaptmpc.demo import run_core_demo

PACKAGE = Path(__file__).resolve().parents[1] / "python" / "adaptmpc"


def test_public_layer_type_checks_against_the_stubs():
    files = [PACKAGE / "core.py", PACKAGE / "_core.pyi", PACKAGE / "__init__.py", PACKAGE / "demo.py", PACKAGE / "cli.py"]
    result = subprocess.run(
        [sys.executable, "-m", "mypy", "--strict", "--no-incremental", *map(str, files)],
        capture_output=True, text=True, check=False,
    )
    assert result.returncode == 0, result.stdout + result.stderr


def test_core_demo_reaches_the_target(capsys):
    final = run_core_demo(steps=60, seed=3)
    out = capsys.readouterr().out
    assert "iteration  0" in out and "final distance" in out
    assert final < 0.005


def test_cli_demo_runs():
    result = subprocess.run([sys.executable, "-m", "adaptmpc", "demo", "--core", "--steps", "20"], capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stderr
    assert "first plan, total cost per iteration" in result.stdout


@pytest.mark.parametrize("argv", [["bogus"], []])
def test_cli_rejects_unknown_commands(argv):
    result = subprocess.run([sys.executable, "-m", "adaptmpc", *argv], capture_output=True, text=True, check=False)
    assert result.returncode == 2


def test_one_shot_demo_prints_the_outcome_and_writes_a_video_and_a_plot(tmp_path):
    env = dict(os.environ, MUJOCO_GL="egl")
    result = subprocess.run([sys.executable, "-m", "adaptmpc", "demo", "--out", str(tmp_path)], capture_output=True,
                            text=True, check=False, env=env)
    assert result.returncode == 0, result.stderr
    assert "adapt-nn2 on insert-cylinder, seed 0, first attempt:" in result.stdout
    assert "never on insert-cylinder" in result.stdout and "final distance" in result.stdout
    gif = tmp_path / "insert-cylinder-adapt-nn2-seed0.gif"
    png = tmp_path / "insert-cylinder-adapt-nn2-seed0.png"
    assert gif.read_bytes()[:6] == b"GIF89a" and png.read_bytes()[:4] == b"\x89PNG"


def test_task_names_without_the_simulator_match_the_suite():
    from adaptmpc.envs import TASKS
    from adaptmpc.methods import TASK_NAMES

    assert TASK_NAMES == TASKS

"""The typed surface passes mypy --strict against the stubs, and the core
demonstration reaches its target."""

from __future__ import annotations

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
    result = subprocess.run([sys.executable, "-m", "adaptmpc", "demo", "--steps", "20"], capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stderr
    assert "first plan, total cost per iteration" in result.stdout


@pytest.mark.parametrize("argv", [["bogus"], []])
def test_cli_rejects_unknown_commands(argv):
    result = subprocess.run([sys.executable, "-m", "adaptmpc", *argv], capture_output=True, text=True, check=False)
    assert result.returncode == 2

"""The package as a user meets it: what importing it pulls in, the core
without any extra, and one line naming the missing extra (every missing one
at once)."""

from __future__ import annotations

from extras import requires

requires("sim", "learn")

import subprocess
import sys

import pytest


HEAVY = ("mujoco", "torch", "sklearn", "gymnasium", "matplotlib", "ray")


def run_python(code: str, hide: tuple[str, ...] = ()) -> subprocess.CompletedProcess[str]:
    """Runs ``code`` in a fresh interpreter in which the modules ``hide``
    cannot be imported (as if their extra were not installed)."""
    prelude = "import sys\n" + "".join(f"sys.modules[{m!r}] = None\n" for m in hide)
    return subprocess.run([sys.executable, "-c", prelude + code], capture_output=True, text=True, check=False)


def test_importing_the_package_imports_numpy_only():
    result = run_python(
        "import adaptmpc, adaptmpc.controllers, adaptmpc.priors, adaptmpc.experiments, adaptmpc.envs.specs\n"
        f"print(sorted(m for m in {HEAVY!r} if m in sys.modules))\n"
    )
    assert result.returncode == 0, result.stderr
    # gymnasium is imported by adaptmpc.envs to register the tasks (no MuJoCo)
    assert result.stdout.strip() == "['gymnasium']"


def test_the_bare_package_gives_the_working_core_and_the_core_demo():
    code = (
        "import numpy as np\n"
        "from adaptmpc import AdaptiveMPC, LinearPrior, TransitionDataset, MPCOptions\n"
        "from adaptmpc.core import ILQR, EndEffectorCost\n"
        "from adaptmpc.experiments.cli import main\n"
        "cost = EndEffectorCost(6, 3, [0], np.zeros((1, 3)), np.eye(3))\n"
        "print(ILQR(5, 6, 3).solve(np.ones(6), np.repeat(np.eye(6, 9)[None], 5, 0), np.zeros((5, 6)), cost).status.name)\n"
        "sys.exit(main(['demo', '--core', '--steps', '5']))\n"
    )
    result = run_python(code, hide=HEAVY + ("tqdm", "threadpoolctl", "PIL"))
    assert result.returncode == 0, result.stderr
    assert "first plan, total cost per iteration" in result.stdout


@pytest.mark.parametrize("argv, hidden, extra", [
    (["eval", "--method", "oracle", "--task", "insert-cross", "--out", "x"], ("mujoco",), "sim"),
    (["eval", "--method", "adapt-nn2", "--task", "insert-cross", "--out", "x"], ("torch",), "learn"),
    (["collect", "--out", "x"], ("gymnasium",), "sim"),
    (["train-prior", "--arch", "nn1", "--exclude", "all", "--data", "x", "--out", "y"], ("torch",), "learn"),
    (["demo"], ("mujoco",), "sim"),
    (["table", "--out", "x", "--methods", "zero"], ("matplotlib",), "learn"),
    (["eval", "--method", "zero", "--task", "insert-cross", "--out", "x", "--backend", "ray"], ("ray",), "ray"),
    (["collect", "--out", "x", "--backend", "ray"], ("ray",), "ray"),
])
def test_a_command_whose_extra_is_missing_says_which_to_install(argv, hidden, extra, tmp_path):
    result = run_python(f"from adaptmpc.experiments.cli import main\nsys.exit(main({argv!r}))", hide=hidden)
    assert result.returncode == 1
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and f"pip install 'adaptmpc[{extra}]'" in lines[0], result.stderr
    assert "Traceback" not in result.stderr


def test_every_missing_extra_is_named_at_once(monkeypatch, capsys):
    from adaptmpc.experiments import cli

    monkeypatch.setattr(cli, "_installed", lambda module: module not in ("mujoco", "torch"))
    with pytest.raises(SystemExit) as exit_info:
        cli.main(["demo", "--no-video"])
    message = str(exit_info.value.code)
    assert "the 'sim' and 'learn' extras (mujoco, torch not installed)" in message
    assert "pip install 'adaptmpc[sim,learn]'" in message

"""The package as a user meets it: what importing it pulls in, the core
without any extra, one line naming the missing extra, the method registry
that the command line and the tables read, and configuration checked at
construction."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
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
])
def test_a_command_whose_extra_is_missing_says_which_to_install(argv, hidden, extra, tmp_path):
    result = run_python(f"from adaptmpc.experiments.cli import main\nsys.exit(main({argv!r}))", hide=hidden)
    assert result.returncode == 1
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and f"pip install 'adaptmpc[{extra}]'" in lines[0], result.stderr
    assert "Traceback" not in result.stderr


def test_the_registry_is_what_the_command_line_and_the_table_read():
    from adaptmpc.experiments.cli import build_parser
    from adaptmpc.experiments.methods import METHODS, TABLE_METHODS
    from adaptmpc.experiments.prior_cache import PRIOR_KINDS
    from adaptmpc.experiments.table import render_markdown

    eval_parser = build_parser()._subparsers._group_actions[0].choices["eval"]  # type: ignore[union-attr]
    assert any(a.dest == "method" for a in eval_parser._actions)  # any id, old id or loaded variant
    assert "zero" not in TABLE_METHODS and set(TABLE_METHODS) <= set(METHODS)
    assert len(METHODS) <= 11  # what a user runs (offset-free MPC: the peer for shifts); variants live in a file
    for m in METHODS.values():
        assert m.prior is None or m.prior in PRIOR_KINDS
        assert m.needs_data == (m.prior in ("linear", "gmm", "gp"))
    text = render_markdown({}, list(TABLE_METHODS))
    for name in TABLE_METHODS:
        assert METHODS[name].label in text
    assert "19 / 11 / 25 / 20; 75" in text  # the paper's row of the full method


def test_adding_a_method_is_one_entry(monkeypatch):
    from adaptmpc.envs import make
    from adaptmpc.experiments import methods
    from adaptmpc.experiments.episodes import run_episode

    monkeypatch.setitem(methods.METHODS, "nn2-again", methods.Method("nn2-again", "the full method, again",
                                                                      prior="nn2"))  # the paper's options by default
    env = make("stack-square", max_steps=5)
    controller = methods.make_controller("nn2-again", env)
    result = run_episode(env, controller, seed=0, method="nn2-again")
    assert len(result.actions) == 5 and len(result.diagnostics["beta"]) == 5
    with pytest.raises(ValueError, match="prior must be one of"):
        methods.Method("bad", "bad", prior="nope")
    with pytest.raises(ValueError, match="unknown method 'nope'"):
        methods.make_controller("nope", env)


@pytest.mark.parametrize("make, message", [
    (lambda o, f: o(horizon=0), "horizon must be an integer >= 1"),
    (lambda o, f: o(max_iter=0), "max_iter must be an integer >= 1"),
    (lambda o, f: o(gamma=1.5), r"gamma must be in \(0, 1\]"),
    (lambda o, f: o(explore_scale=float("nan")), "explore_scale must be finite and >= 0"),
    (lambda o, f: f(eta0=-5.0), "eta0 must be finite and > 0"),
    (lambda o, f: f(beta_bounds=(0.9, 0.1)), "beta_bounds must be"),
    (lambda o, f: f(n_bounds=(-1.0, 10.0)), "n_bounds must be"),
    (lambda o, f: f(ridge=-1e-3), "ridge must be finite and >= 0"),
])
def test_bad_configuration_raises_at_construction(make, message):
    from adaptmpc import ForgettingOptions, MPCOptions

    with pytest.raises(ValueError, match=message):
        make(MPCOptions, ForgettingOptions)


def test_non_integer_counts_are_a_type_error():
    from adaptmpc import ForgettingOptions, MPCOptions

    with pytest.raises(TypeError, match="max_iter must be an integer >= 1, got float"):
        MPCOptions(max_iter=2.5)
    with pytest.raises(TypeError, match="horizon must be an integer >= 1, got bool"):
        MPCOptions(horizon=True)
    assert type(MPCOptions(horizon=np.int64(7)).horizon) is int
    assert type(ForgettingOptions(eta0=np.float32(2.0)).eta0) is float


def test_the_controller_rejects_bad_limits_and_types_at_construction():
    from adaptmpc import AdaptiveMPC, ForgettingOptions, LinearPrior
    from adaptmpc.core import EndEffectorCost

    prior = LinearPrior(np.zeros(15), np.eye(15))
    cost = EndEffectorCost(6, 3, [0], np.zeros((1, 3)), np.eye(3))
    with pytest.raises(ValueError, match="u_min must be < u_max"):
        AdaptiveMPC(prior, cost, u_min=np.ones(3), u_max=-np.ones(3))
    with pytest.raises(ValueError, match="u_min and u_max must be given together"):
        AdaptiveMPC(prior, cost, u_min=np.ones(3))
    from adaptmpc.controllers import AdaptiveOptions

    with pytest.raises(TypeError, match="forgetting must be ForgettingOptions"):
        AdaptiveOptions(forgetting={"eta0": 8.0})  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"prior.dim must be 2 dX \+ dU = 15"):
        AdaptiveMPC(LinearPrior(np.zeros(14), np.eye(14)), cost)
    AdaptiveMPC(prior, cost, AdaptiveOptions(forgetting=ForgettingOptions(eta0=4.0)))

"""Methods as options values (adaptmpc.experiments.methods, variants): the
registry, what the command line and the table read from it, adding a method
as one entry, the variants file beside it, old ids that keep naming their
methods (so that old records resume), the network methods run with the
shipped priors, and the approach stage (only a task with an approach gets
one; it aims above the targets until lined up, then descends at its
speed)."""

from __future__ import annotations

from extras import requires

requires("sim", "learn")

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from adaptmpc.controllers import AdaptiveOptions
from adaptmpc.envs import TASKS_SPECS, make
from adaptmpc.envs.taskfile import load_task
from adaptmpc.experiments import methods
from adaptmpc.experiments.variants import VariantFileError, load_variants, use_variants

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples" / "tasks"


PROJECT_VARIANTS = ROOT / "bench" / "research" / "variants.toml"


@pytest.fixture(autouse=True)
def _no_variants_left_loaded():
    yield
    use_variants(None)


def test_the_registry_holds_what_a_user_runs_and_old_ids_still_name_them():
    assert len(methods.METHODS) <= 11  # the paper's six, ours two, offset-free MPC, oracle, zero
    assert {m.group for m in methods.METHODS.values()} == {"paper", "ours", "reference"}
    assert methods.method("adapt-nn2-tvk") is methods.METHODS["ours-adapt-nn2"]
    assert methods.method("nn2-tvk-only").options == methods.OURS_TWIN
    assert methods.canonical("adapt-nn2-tvk") == "ours-adapt-nn2" and methods.canonical("zero") == "zero"
    with pytest.raises(ValueError, match="variants need --variants FILE"):
        methods.method("adapt-nn2-tv")


def test_the_project_variants_load_and_are_options_values():
    variants = load_variants(PROJECT_VARIANTS)
    assert "adapt-nn2-honest-along-plan" in variants and all(v.group == "variant" for v in variants.values())
    tv = variants["adapt-nn2-honest-along-plan"]
    # our shipped variant without the kinematic rows, as a value
    import dataclasses

    assert tv.options == dataclasses.replace(methods.OURS, kinematic_rows=False)
    use_variants(PROJECT_VARIANTS)
    assert methods.method("adapt-nn2-tv") is methods.known_methods()["adapt-nn2-honest-along-plan"]


@pytest.mark.parametrize("text, message", [
    ('[x]\nlabel = "x"\nprior = "nn2"\nspeed = 3\n', "unknown keys ['speed']"),
    ('[x]\nprior = "nn2"\n', "label must be a non-empty string"),
    ('[x]\nlabel = "x"\nprior = "nn9"\n', "prior must be one of"),
    ('[x]\nlabel = "x"\nprior = "nn2"\nadapt = "no"\n', "adapt must be true or false"),
    ('[x]\nlabel = "x"\nprior = "nn2"\nguard = -1.0\n', "guard must be None or a finite number > 0"),
    ('[x]\nlabel = "x"\nprior = "nn2"\nadapt = false\nguard = 3.0\n', "guard needs adapt=True"),
    ('[x]\nlabel = "x"\nprior = "nn2"\nhorizon_model = "tv"\n', "horizon_model must be one of"),
    ('[x]\nlabel = "x"\nprior = "nn2"\nforgetting = "fixed"\n', "forgetting must be one of paper, honest"),
    ('[x]\nlabel = "x"\nprior = "nn2"\nforgetting = { eta = 1.0 }\n', "forgetting has unknown fields ['eta']"),
    ('[x]\nlabel = "x"\nprior = "nn2"\nforgetting = { eta0 = -1.0 }\n', "eta0 must be finite and > 0"),
    ('[adapt-nn2]\nlabel = "x"\nprior = "nn2"\n', "already names a method"),
    ('[x]\nlabel = "x"\nprior = "nn2"\naliases = ["adapt-nn2-tvk"]\n', "already names a method"),
    ('x = 1\n', "must be a table"),
    ('[x\n', "not a TOML file"),
])
def test_a_bad_variants_file_is_refused_naming_the_variant(tmp_path, text, message):
    path = tmp_path / "v.toml"
    path.write_text(text)
    with pytest.raises(VariantFileError, match=message.replace("[", r"\[").replace("]", r"\]")):
        load_variants(path)


def test_a_variant_with_forgetting_fields_and_a_table_of_options(tmp_path):
    path = tmp_path / "v.toml"
    path.write_text('[mine]\nlabel = "mine"\nprior = "linear"\nforgetting = { eta0 = 2.0, beta_bounds = [0.3, 0.9] }\n'
                    'guard = 2\n')
    mine = load_variants(path)["mine"]
    assert mine.options == AdaptiveOptions(forgetting=methods.ForgettingOptions(eta0=2.0, beta_bounds=(0.3, 0.9)),
                                           guard=2.0)
    assert mine.needs_data


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "adaptmpc", *args], capture_output=True, text=True, check=False,
                          cwd=ROOT)


def test_methods_lists_the_registry_by_group_and_the_variants_on_request():
    plain = _cli("methods")
    assert plain.returncode == 0, plain.stderr
    listed = [line.split()[0] for line in plain.stdout.splitlines() if line.startswith("  ")]
    assert listed == list(methods.METHODS) and len(listed) <= 11
    assert "the paper's:" in plain.stdout and "ours:" in plain.stdout and "(was adapt-nn2-tvk)" in plain.stdout
    with_variants = _cli("methods", "--variants", str(PROJECT_VARIANTS))
    assert "variants:" in with_variants.stdout and "adapt-nn2-honest-along-plan" in with_variants.stdout


def test_records_under_an_old_id_resume_as_the_method(tmp_path):
    """Records written when the twin was 'nn2-tvk-only': a run of its new id
    counts them and runs nothing again."""
    args = ("--task", "stack-square", "--seeds", "0", "--out", str(tmp_path), "--quiet")
    first = _cli("eval", "--method", "nn2-tvk-only", *args)
    assert first.returncode == 0, first.stderr
    path = tmp_path / "episodes.jsonl"
    (rec,) = [json.loads(line) for line in path.read_text().splitlines()]
    assert rec["method"] == "ours-nn2-only"  # written under the id
    rec["method"] = "nn2-tvk-only"  # as an older version wrote it
    path.write_text(json.dumps(rec) + "\n")
    again = _cli("eval", "--method", "ours-nn2-only", *args)
    assert again.returncode == 0, again.stderr
    assert path.read_text().count("\n") == 1  # nothing rerun
    assert f"ours-nn2-only on stack-square: {int(rec['success'])}/1 successes" in again.stdout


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


@pytest.mark.parametrize("method", ["nn2-only", "adapt-nn2"])
def test_eval_runs_the_network_methods_with_the_shipped_priors(method, tmp_path):
    import subprocess
    import sys

    result = subprocess.run([sys.executable, "-m", "adaptmpc", "eval", "--method", method, "--task", "stack-cylinder",
                             "--trials", "1", "--seed", "7", "--out", str(tmp_path), "--quiet"],
                            capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stderr
    assert f"{method} on stack-cylinder:" in result.stdout
    rec = json.loads((tmp_path / "episodes.jsonl").read_text().splitlines()[0])
    assert rec["method"] == method and len(rec["distances"]) == 200
    betas = rec["diagnostics"]["beta"]
    if method == "nn2-only":  # no online estimator
        assert all(np.isnan(b) for b in betas)
    else:
        assert all(0.1 <= b <= 0.99 for b in betas)


# ---------------------------------------------------------------- the approach


class _Recorder:
    """A controller that records what it is asked."""

    def __init__(self):
        self.resets, self.acts = 0, 0

    def reset(self, x0, *, seed=None):
        self.resets += 1

    def act(self, x):
        self.acts += 1
        return np.zeros(7)


def test_the_approach_aims_above_the_targets_until_lined_up_then_descends_at_its_speed():
    from adaptmpc.envs.env import task_cost
    from adaptmpc.experiments.methods import Approach

    env = make(TASKS_SPECS["insert-cylinder"].replace(name="insert-cylinder-approach", approach_height=0.1,
                                                      approach_tolerance=0.002, approach_speed=0.4))
    step = 0.4 * env.dt  # 2 cm of descent per control step
    x, _ = env.reset(seed=0)
    cost, inner = task_cost(env), _Recorder()
    ctrl = Approach(inner, env, cost)
    ctrl.reset(x, seed=1)
    assert inner.resets == 1

    def at(points):
        y = x.copy()
        y[env.points_slice] = np.asarray(points).ravel()
        return y

    def aim_is(height):
        return cost.distance(at(env.approach_targets(height))) == pytest.approx(0.0, abs=1e-12)

    above = env.approach_targets()
    assert np.allclose(above - env.targets_given, [0.0, 0.0, 0.1])
    assert aim_is(0.1)                                                  # the plan aims above the seat
    off = above + np.array([0.003, 0.0, 0.0])                           # 3 mm to the side: not lined up
    ctrl.act(at(off))
    assert not ctrl.descending and aim_is(0.1)
    ctrl.act(at(above + np.array([0.0015, 0.0, 0.05])))                 # within 2 mm in x and y, at any height
    assert ctrl.descending and aim_is(0.1 - step)                       # the aim starts down
    ctrl.act(at(off))                                                   # the phase does not return
    assert ctrl.descending and aim_is(0.1 - 2 * step)
    for _ in range(10):
        ctrl.act(at(off))
    assert aim_is(0.0)                                                  # at the targets, and no lower
    assert inner.acts == 13
    ctrl.reset(x, seed=2)                                               # a new episode approaches again
    assert not ctrl.descending and aim_is(0.1)


def test_only_a_task_with_an_approach_gets_one():
    from adaptmpc.experiments.methods import Approach, make_controller

    plain = make("insert-cylinder")
    assert not isinstance(make_controller("ours-nn2-only", plain), Approach)
    assert not isinstance(make_controller("oracle", plain), Approach)
    staged = make(load_task(EXAMPLES / "approach" / "insert-cylinder-approach.toml"))
    for method in ("ours-nn2-only", "oracle"):
        ctrl = make_controller(method, staged)
        assert isinstance(ctrl, Approach)
        x, _ = staged.reset(seed=0)
        ctrl.reset(x, seed=0)
        assert np.isfinite(np.asarray(ctrl.act(x))).all()

"""Methods as options values: the registry, the variants file beside it,
old ids that keep naming their methods (so that old records resume)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from adaptmpc.controllers import AdaptiveOptions
from adaptmpc.experiments import methods
from adaptmpc.experiments.variants import VariantFileError, load_variants, use_variants

ROOT = Path(__file__).resolve().parents[1]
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

"""Task files (adaptmpc.envs.taskfile): every task round-trips through its
TOML file, the example files are the new tasks and the paper's tasks with a
payload, an approach or a cable, a minimal file takes the defaults and its
stem, bad files are refused naming the file and the field (deeply nested
TOML in one line), a task file must be a small regular file, the known
tasks are named, and task fingerprints ignore defaults and follow corrected
shapes."""

from __future__ import annotations

from extras import requires

requires("sim")

import dataclasses
from pathlib import Path

import pytest

from adaptmpc.envs import NEW_TASKS, TASKS, TASKS_SPECS, TaskSpec, make
from adaptmpc.envs.taskfile import dump_task, load_task, resolve_task, task_from_dict

from command_line import one_line_error as _one_line_error

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "tasks"


@pytest.mark.parametrize("name", TASKS + NEW_TASKS)
def test_a_task_file_round_trips(tmp_path, name):
    path = tmp_path / "t.toml"
    path.write_text(dump_task(TASKS_SPECS[name]))
    assert load_task(path, check_reach=False) == TASKS_SPECS[name]


def test_task_spec_is_a_frozen_dataclass_with_every_field_in_the_file():
    spec = TASKS_SPECS["two-pin-part"]
    assert isinstance(spec, TaskSpec)
    keys = [line.split(" = ")[0] for line in dump_task(spec).splitlines()]
    assert keys == [f.name for f in dataclasses.fields(TaskSpec)]


@pytest.mark.parametrize("name", NEW_TASKS)
def test_the_example_task_files_are_the_new_tasks(name):
    path = EXAMPLES / f"{name}.toml"
    assert load_task(path) == TASKS_SPECS[name]
    assert resolve_task(str(path)) == TASKS_SPECS[name]


@pytest.mark.parametrize("mass", ["1", "1.5", "2", "3"])
@pytest.mark.parametrize("name", TASKS)
def test_the_payload_examples_are_the_paper_tasks_with_a_heavy_object(name, mass):
    from adaptmpc.experiments.prior_cache import prior_task

    spec = load_task(EXAMPLES / "payload" / f"{name}-{mass}kg.toml", check_reach=mass == "1.5")
    assert spec == TASKS_SPECS[name].replace(name=f"{name}-{mass}kg", object_mass=float(mass))
    assert prior_task(spec) == name  # its hold-one-out priors, which never saw the task (nor a payload)


@pytest.mark.parametrize("name", TASKS)
def test_the_approach_examples_are_the_paper_tasks_with_a_pre_insertion_pose(name):
    from adaptmpc.envs.taskfile import task_digest
    from adaptmpc.experiments.prior_cache import prior_task

    spec = load_task(EXAMPLES / "approach" / f"{name}-approach.toml")
    assert spec == TASKS_SPECS[name].replace(name=f"{name}-approach", approach_height=0.12, approach_tolerance=0.002,
                                             approach_speed=0.04)
    assert prior_task(spec) == name
    # the new fields' defaults leave every earlier task's fingerprint (and so its records) as it was
    assert task_digest(TASKS_SPECS["insert-cylinder"]) == "51632691f704e128"


@pytest.mark.parametrize("name", NEW_TASKS)
def test_the_new_approach_examples_are_the_new_tasks_with_a_pre_insertion_pose(name):
    from adaptmpc.experiments.prior_cache import prior_task

    spec = load_task(EXAMPLES / "approach-new" / f"{name}-approach.toml")
    assert spec == TASKS_SPECS[name].replace(name=f"{name}-approach", approach_height=0.12, approach_tolerance=0.002,
                                             approach_speed=0.04)
    assert prior_task(spec) == spec.name  # no hold-one-out prior lists it: the priors trained on every task


def test_a_cable_in_a_task_file_round_trips(tmp_path):
    from adaptmpc.envs.taskfile import task_digest

    spec = TASKS_SPECS["insert-cylinder"].replace(name="insert-cylinder-cable", cable_tension=15.0,
                                                  cable_anchor=(0.2, 1.0, 0.3))
    path = tmp_path / "insert-cylinder-cable.toml"
    path.write_text(dump_task(spec))
    assert load_task(path) == spec
    assert task_digest(spec) != task_digest(spec.replace(cable_tension=16.0))
    path.write_text(dump_task(spec).replace("cable_anchor = [0.2, 1.0, 0.3]", "cable_anchor = [0.2, 1.0]"))
    with pytest.raises(TypeError, match="cable_anchor"):
        load_task(path)


@pytest.mark.parametrize("tension", ["30", "60", "90"])
@pytest.mark.parametrize("name", TASKS)
def test_the_cable_examples_are_the_approach_tasks_with_a_cable(name, tension):
    from adaptmpc.experiments.prior_cache import prior_task

    spec = load_task(EXAMPLES / "cable-approach" / f"{name}-cable-{tension}N-approach.toml")
    approach = load_task(EXAMPLES / "approach" / f"{name}-approach.toml")
    assert spec == approach.replace(name=f"{name}-cable-{tension}N-approach", cable_tension=float(tension),
                                    cable_anchor=(0.0, 1.0, 0.3))
    assert prior_task(spec) == name  # its hold-one-out priors, which never saw the task (nor a cable)


def test_a_minimal_task_file_takes_the_defaults_and_its_stem(tmp_path):
    path = tmp_path / "my-peg.toml"
    path.write_text('kind = "insert"\nobject_shape = "cylinder"\nfixture_shape = "round_hole"\nhalf_width = 0.02\n'
                    "object_length = 0.25\nclearance = 0.002\ndepth = 0.08\nfixture_height = 0.1\n")
    spec = load_task(path)
    assert spec.name == "my-peg" and spec.friction == 0.2 and spec.target_xy == (0.5, -0.2)
    env = make(spec, seed=0)
    assert env.task is spec


BASE = dump_task(TASKS_SPECS["nail-bench"]).replace('name = "nail-bench"', 'name = "my-nail"')


@pytest.mark.parametrize("text, error, match", [
    (BASE + "colour = 3\n", ValueError, "unknown key 'colour'; a task has name, kind"),
    (BASE.replace("depth = 0.08", 'depth = "8 cm"'), TypeError, "depth must be a real number, got str"),
    (BASE.replace("half_width = 0.015", "half_width = -0.015"), ValueError, r"half_width must be in \[0.0001, 1\]"),
    (BASE.replace("clearance = 0.003", "clearance = 0.01"), ValueError, "clearance must be in"),
    (BASE.replace('kind = "insert"', 'kind = "screw"'), ValueError, "kind must be 'insert' or 'stack'"),
    (BASE.replace('kind = "insert"', "kind = 3"), TypeError, "kind must be a string"),
    (BASE.replace("target_xy = [0.5, -0.2]", "target_xy = [0.5]"), TypeError, "target_xy must be an array of two"),
    (BASE.replace("target_xy = [0.5, -0.2]", "target_xy = [1.9, 1.9]"), ValueError, "the arm cannot reach"),
    (BASE.replace("depth = 0.08\n", ""), ValueError, "missing field depth"),
    (BASE.replace('name = "my-nail"', 'name = "nail-bench"').replace("depth = 0.08", "depth = 0.07"), ValueError,
     "'nail-bench' is a registered task with other values"),
    (BASE.replace('name = "my-nail"', 'name = "all"'), ValueError, "name must be"),
    ("kind = \n", ValueError, "not a TOML file"),
    (BASE.replace("depth = 0.08", "depth = 8" + "0" * 400), ValueError, "depth must be a real number within"),
    (BASE.replace("approach_speed = 0.04", "approach_speed = 0.1"), ValueError,
     "approach_tolerance and approach_speed are for an approach"),
])
def test_bad_task_files_are_refused_with_the_field_named(tmp_path, text, error, match):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(error, match=match) as err:
        load_task(path)
    assert str(path) in str(err.value)


@pytest.mark.parametrize("text", ["z = " + "[" * 500 + "]" * 500 + "\n",
                                  "a" + ".a" * 20000 + " = 1\n",  # the parser's memory grows with its square
                                  "[" + ".".join(["t"] * 40) + "]\nx = 1\n"])
def test_deeply_nested_toml_is_a_one_line_error(tmp_path, capsys, text):
    from adaptmpc.envs.taskfile import load_task
    from adaptmpc.experiments.variants import VariantFileError, load_variants

    task = tmp_path / "deep.toml"
    task.write_text(text)
    with pytest.raises(ValueError, match="these files nest at most 16 levels"):
        load_task(task)
    with pytest.raises(VariantFileError, match="these files nest at most 16 levels"):
        load_variants(task)
    _one_line_error(capsys, ["eval", "--method", "zero", "--task", str(task), "--out", str(tmp_path / "r")],
                    "nest at most 16 levels")


def test_a_task_file_must_be_a_small_regular_file(tmp_path):
    import os

    fifo = tmp_path / "pipe.toml"
    os.mkfifo(fifo)
    with pytest.raises(ValueError, match="must be a regular file"):
        load_task(fifo)
    big = tmp_path / "big.toml"
    big.write_text("# " + "x" * 200_000)
    with pytest.raises(ValueError, match="a task file is a few hundred"):
        load_task(big)
    stem = tmp_path / "all.toml"
    stem.write_text(BASE.replace('name = "my-nail"\n', ""))
    with pytest.raises(ValueError, match="named by its stem 'all'"):
        load_task(stem)


def test_resolve_task_names_the_known_tasks():
    assert resolve_task("gear-shaft") is TASKS_SPECS["gear-shaft"]
    with pytest.raises(ValueError, match="known: insert-cylinder, .*two-pin-part, or a task file"):
        resolve_task("gears")
    with pytest.raises(FileNotFoundError, match="no task file"):
        resolve_task("missing.toml")
    with pytest.raises(TypeError, match="a task is a table"):
        task_from_dict([1, 2])  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="'nail-bench' is a registered task's name, with other values"):
        resolve_task(TASKS_SPECS["nail-bench"].replace(friction=0.9))


def test_task_fingerprints_ignore_defaults_and_follow_corrected_shapes(monkeypatch):
    from adaptmpc.envs import specs
    from adaptmpc.envs.taskfile import task_digest

    # pinned: a field added later with a default must not change a task's fingerprint (resume)
    assert task_digest(TASKS_SPECS["insert-cylinder"]) == "51632691f704e128"
    gear = TASKS_SPECS["gear-shaft"]
    before = task_digest(gear)
    assert task_digest(gear.replace(friction=0.3)) != before
    monkeypatch.setitem(specs.SHAPE_VERSIONS, "keyed_shaft", 3)
    assert task_digest(gear) != before

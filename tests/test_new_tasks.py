"""The tasks modelled on the paper's physical robot, task files, the prior
trained on every task, the new-task table and MP4 videos."""

from __future__ import annotations

import dataclasses
import json
import shutil
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest
from adaptmpc.envs import NEW_TASKS, TASKS, TASKS_SPECS, TaskSpec, make, solve_ik
from adaptmpc.envs.specs import seated_points
from adaptmpc.envs.taskfile import dump_task, load_task, resolve_task, task_from_dict

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "tasks"


def _penetration(env) -> float:
    """The deepest object-fixture penetration now (0 without contact)."""
    return min([env.data.contact[i].dist for i in range(env.data.ncon)] or [0.0])


@pytest.mark.parametrize("name", NEW_TASKS)
def test_the_start_pose_is_not_a_success_and_zero_torque_never_succeeds(name):
    env = make(name)
    _, info = env.reset(seed=3)
    assert not info["success"] and info["distance"] > 0.2
    for _ in range(200):
        _, _, _, truncated, info = env.step(np.zeros(7))
        assert not info["success"]
    assert truncated


def _rotated_seat(env, angle: float, lift: float = 0.0, shift: float = 0.0) -> np.ndarray:
    """Joint angles with the object seated (raised by ``lift``, moved by
    ``shift`` along +y) but turned by ``angle`` about its vertical axis."""
    targets = seated_points(env.task, np.asarray(env.task.target_xy, dtype=float))
    c, s = np.cos(angle), np.sin(angle)
    turn = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    centre = targets[0]
    turned = (targets - centre) @ turn.T + centre + np.array([0.0, shift, lift])
    q, residual = solve_ik(env.built, turned, env.q_seated)
    assert residual < 1e-6
    return q


@pytest.mark.parametrize("name", ["gear-shaft", "two-pin-part", "nail-bench"])
def test_the_fit_constrains_the_orientation_about_the_axis(name):
    """Seated as designed the object is clear of the fixture; turned by 20
    degrees about its axis it would cut into it (the key, the second pin,
    the square's corners)."""
    env = make(name)
    env.set_joint_state(_rotated_seat(env, 0.0))
    assert _penetration(env) > -1e-6
    env.set_joint_state(_rotated_seat(env, np.radians(20)))
    assert _penetration(env) < -0.001


def test_the_gear_cannot_turn_over_the_key_wherever_the_clearance_lets_it_shift():
    env = make("gear-shaft")
    for shift in (0.0, 0.003):  # up to the clearance towards the key (+y)
        for degrees in (12, 30, 90, 180):
            q = _rotated_seat(env, np.radians(degrees), shift=shift)
            env.set_joint_state(q)
            assert _penetration(env) < -0.002, (shift, degrees)


def test_the_two_hole_block_is_closed_around_its_holes():
    """Rays from above hit the block's top everywhere outside the two holes,
    and the floor inside them."""
    env = make("two-pin-part")
    m, d = env.model, env.data
    mujoco.mj_forward(m, d)
    centre = m.body_pos[env.built.fixture_body]
    top = centre[2] + env.task.fixture_height
    r, off = env.task.half_width + env.task.clearance, env.task.pin_offset
    geom = np.array([-1], dtype=np.int32)
    for x in np.linspace(-0.054, 0.054, 37) + 1.3e-4:
        for y in np.linspace(-0.094, 0.094, 63) + 0.7e-4:
            hole = min(np.hypot(x, y - off), np.hypot(x, y + off))
            if abs(hole - r) < 0.001:
                continue
            depth = mujoco.mj_ray(m, d, centre + np.array([x, y, top - centre[2] + 0.05]),
                                  np.array([0.0, 0.0, -1.0]), None, 1, -1, geom) - 0.05
            assert depth == pytest.approx(env.task.depth if hole < r else 0.0, abs=1e-6), (x, y)


def test_the_gear_turned_within_the_keyway_clearance_fits():
    env = make("gear-shaft")
    env.set_joint_state(_rotated_seat(env, np.radians(3)))  # 1.2 mm at the key, within the 3 mm clearance
    assert _penetration(env) > -1e-6


def test_the_friction_variant_differs_only_in_friction():
    plain, rough = TASKS_SPECS["nail-bench"], TASKS_SPECS["nail-bench-friction"]
    assert dataclasses.replace(rough, name=plain.name, friction=plain.friction) == plain
    m_plain, m_rough = make(plain).model, make(rough).model
    colliding = m_rough.geom_contype > 0
    np.testing.assert_array_equal(m_plain.geom_size, m_rough.geom_size)
    # the object's and the fixture's geoms (not the table's) carry the task's friction
    body = m_rough.geom_bodyid
    fixture = body == m_rough.body("fixture").id
    assert np.all(m_rough.geom_friction[fixture, 0] == 0.6) and np.all(m_plain.geom_friction[fixture, 0] == 0.2)
    held = colliding & (m_rough.geom_contype == 1)
    assert held.any() and np.all(m_rough.geom_friction[held, 0] == 0.6)


def test_the_chamfer_guides_a_nail_that_lands_off_the_hole():
    """The nail 8 mm off the hole's axis, 4 mm above the rim: without the
    chamfer it sits on the rim's flat top, with it on the 45-degree face
    (lower, and pushed sideways towards the hole)."""
    def tip_height_after_pressing(chamfer: float) -> float:
        spec = TASKS_SPECS["nail-bench"].replace(name="nail-test", chamfer=chamfer)
        env = make(spec)
        targets = seated_points(spec, np.asarray(spec.target_xy, dtype=float))
        start = targets + np.array([0.008, 0.0, spec.depth - 0.005 + 0.004])
        q, _ = solve_ik(env.built, start, env.q_seated)
        env.set_joint_state(q)
        jac = np.zeros((3, env.model.nv))
        for _ in range(20):
            mujoco.mj_jacSite(env.model, env.data, jac, None, env.model.site("ee_tip").id)
            tau = jac.T @ np.array([0.0, 0.0, -20.0])
            x, *_ = env.step(np.clip(tau, -env.torque_limits, env.torque_limits))
        return float(x[16] - targets[0, 2])

    assert tip_height_after_pressing(0.01) < tip_height_after_pressing(0.0) - 0.003


def test_shapes_must_suit_the_kind_and_fit_each_other():
    spec = TASKS_SPECS["nail-bench"]
    with pytest.raises(ValueError, match="pairs object_shape"):
        spec.replace(object_shape="ring")
    for task, changes in (("ring-peg", {"fixture_shape": "keyed_shaft"}), ("nail-bench", {"fixture_shape": "round_hole"}),
                          ("two-pin-part", {"fixture_shape": "round_hole"}),
                          ("insert-cylinder", {"fixture_shape": "cross_hole", "thickness": 0.08})):
        with pytest.raises(ValueError, match="fits fixture_shape in"):
            TASKS_SPECS[task].replace(**changes)
    with pytest.raises(ValueError, match="at most 0.025 m for the two-hole block"):
        TASKS_SPECS["two-pin-part"].replace(half_width=0.03, pin_offset=0.07)
    with pytest.raises(ValueError, match="chamfer is for fixture_shape 'square_hole'"):
        TASKS_SPECS["insert-cylinder"].replace(chamfer=0.005)
    with pytest.raises(ValueError, match="friction must be in"):
        spec.replace(friction=0.0)
    with pytest.raises(ValueError, match="pin_offset"):
        TASKS_SPECS["two-pin-part"].replace(pin_offset=0.02)
    for name in ("all", "new", "none", "free", "ALL", "None", "../x", "a b", "x.toml", "n" * 65):
        with pytest.raises(ValueError, match="name must be"):
            spec.replace(name=name)
    listed = spec.replace(target_xy=[0.5, -0.2])  # type: ignore[arg-type]
    assert listed.target_xy == (0.5, -0.2) and listed == spec and hash(listed) == hash(spec)


@pytest.mark.parametrize("task, changes, match", [
    ("block-stack", {"depth": 0.06}, "depth .* must be below 0.05 m"),
    ("block-stack", {"object_length": 0.05}, "object_length .* must exceed 0.07 m"),
    ("ring-peg", {"object_length": 0.15}, "object_length .* must exceed 0.16 m"),
    ("ring-peg", {"depth": 0.15}, "depth .* must be below 0.14 m, the ring's open length"),
    ("stack-cylinder", {"depth": 0.2}, "the square_tube's open length"),
    ("ring-peg", {"half_width": 0.05, "fixture_height": 0.09}, "fixture_height .* must exceed twice half_width"),
    ("gear-shaft", {"thickness": 0.02}, "thickness .the key's half-width"),
    ("two-pin-part", {"object_length": 0.05}, "object_length .* must exceed depth"),
    ("nail-bench", {"depth": 0.10}, "needs a floor"),
    ("insert-cross", {"thickness": 0.03}, "thickness .* must be below half_width"),
])
def test_shapes_whose_parts_would_not_fit_are_refused(task, changes, match):
    with pytest.raises(ValueError, match=match):
        TASKS_SPECS[task].replace(**changes)


def test_a_geometry_mujoco_refuses_names_the_task():
    from adaptmpc.envs.geometry import build

    spec = TASKS_SPECS["ring-peg"].replace(name="thin-ring")
    object.__setattr__(spec, "object_length", 0.15)  # past the checks, as a future shape might slip through
    with pytest.raises(ValueError, match="task thin-ring: MuJoCo cannot build its geometry"):
        build(spec)


# ---------------------------------------------------------------- task files

@pytest.mark.parametrize("name", TASKS + NEW_TASKS)
def test_a_task_file_round_trips(tmp_path, name):
    path = tmp_path / "t.toml"
    path.write_text(dump_task(TASKS_SPECS[name]))
    assert load_task(path, check_reach=False) == TASKS_SPECS[name]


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


@pytest.mark.parametrize("field, value", [("approach_height", -0.01), ("approach_height", 0.5),
                                          ("approach_height", float("nan")), ("approach_tolerance", 0.0),
                                          ("approach_tolerance", 0.05), ("approach_speed", 0.0),
                                          ("approach_speed", float("inf"))])
def test_a_bad_approach_is_refused_naming_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        TASKS_SPECS["insert-cylinder"].replace(**{field: value})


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


def test_every_number_of_a_task_is_stored_as_a_float():
    """A NumPy float32 (or an int) is stored as the float it is, so that it
    neither passes for a registered task's value nor builds another geometry
    under the same fingerprint."""
    spec = TASKS_SPECS["insert-cylinder"].replace(half_width=np.float32(0.028), friction=1)
    assert type(spec.half_width) is float and type(spec.friction) is float
    assert spec.half_width == float(np.float32(0.028)) != 0.028
    with pytest.raises(ValueError, match="registered task's name, with other values"):
        resolve_task(spec.replace(friction=0.2))


def test_a_task_file_is_checked_for_reach_on_the_robot_that_runs_it(tmp_path):
    """On a robot the fixture sits at the robot file's workspace, so a
    target_xy the package's arm cannot reach is no reason to refuse the file
    there."""
    from adaptmpc.envs.robot import inspect_robot, load_robot

    path = tmp_path / "far.toml"
    path.write_text(dump_task(TASKS_SPECS["insert-cylinder"].replace(name="far", target_xy=(1.9, 1.9))))
    with pytest.raises(ValueError, match="the arm cannot reach"):
        resolve_task(str(path))
    robot = inspect_robot(load_robot(EXAMPLES.parent / "robots" / "ur5e.toml"))
    assert resolve_task(str(path), robot=robot).target_xy == (1.9, 1.9)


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


def test_the_command_line_task_lists():
    import argparse

    from adaptmpc.experiments.cli import _tasks

    parser = argparse.ArgumentParser()
    assert [t.name for t in _tasks("nail-bench,new, all", parser)] == list(NEW_TASKS + TASKS)
    same = str(EXAMPLES / "nail-bench.toml")
    assert [t.name for t in _tasks(f"nail-bench,{same}", parser)] == ["nail-bench"]
    with pytest.raises(SystemExit):
        _tasks("gears", parser)


# ---------------------------------------------------------------- the prior trained on every task

def test_the_all_task_priors_list_every_task():
    from adaptmpc.priors.serialization import SHIPPED, load_manifest

    for arch in ("nn1", "nn2"):
        path = SHIPPED / f"{arch}-all.safetensors"
        meta = load_manifest(path)
        assert meta["excluded_task"] is None
        assert sorted(meta["trained_on"]) == sorted(["free", *TASKS])
        assert path.stat().st_size <= 1_000_000


def test_a_new_task_gets_the_all_task_prior_and_a_listed_one_its_hold_one_out_prior():
    from adaptmpc.experiments.prior_cache import network_prior, prior_note

    assert network_prior("nn2", "gear-shaft").excluded_task is None
    assert prior_note("nn2", ["insert-cross", "gear-shaft", "ring-peg"]) == (
        "gear-shaft, ring-peg: no nn2 prior was trained without them, so the one trained on every task is used: "
        "nn2-all.safetensors (trained on free, insert-cross, insert-cylinder, stack-cylinder, stack-square; never on them)")
    for task in TASKS:
        assert network_prior("nn2", task).excluded_task == task
        assert prior_note("nn2", task) is None
    assert prior_note("linear", "gear-shaft") is None


def test_an_unlisted_task_named_like_a_task_the_prior_saw_is_refused(tmp_path):
    from adaptmpc.experiments.prior_cache import clear_loaded, network_prior
    from adaptmpc.priors.serialization import SHIPPED

    for suffix in (".safetensors", ".json"):
        shutil.copy(SHIPPED / f"nn2-all{suffix}", tmp_path / f"nn2-all{suffix}")
    meta = json.loads((tmp_path / "nn2-all.json").read_text())
    meta["trained_on"].append("my-task")
    (tmp_path / "nn2-all.json").write_text(json.dumps(meta))
    clear_loaded()
    with pytest.raises(ValueError, match="was not trained without my-task"):
        network_prior("nn2", "my-task", tmp_path)
    assert network_prior("nn2", "other-task", tmp_path).excluded_task is None
    with pytest.raises(FileNotFoundError, match="--exclude insert-cross"):
        network_prior("nn2", "insert-cross", tmp_path)  # a listed task never falls back to the all-task prior
    clear_loaded()


def test_a_variant_of_a_paper_task_gets_that_task_s_hold_one_out_priors():
    """A renamed copy, or the same parts with another clearance, threshold
    or payload: a prior trained on the paper's task has seen those parts."""
    from adaptmpc.experiments.methods import make_controller
    from adaptmpc.experiments.prior_cache import prior_task

    copy = TASKS_SPECS["insert-cylinder"].replace(name="cyl-copy")
    for variant in (copy, copy.replace(clearance=0.002), copy.replace(success_threshold=0.0101),
                    copy.replace(object_mass=1.0, target_xy=(0.45, -0.2))):
        assert prior_task(variant) == "insert-cylinder"
    assert prior_task(TASKS_SPECS["stack-square"].replace(name="sq", fixture_shape="rounded_peg")) == "sq"
    assert prior_task(TASKS_SPECS["gear-shaft"].replace(name="my-gear", clearance=0.002)) == "my-gear"
    assert prior_task("insert-cross") == "insert-cross" and prior_task(TASKS_SPECS["ring-peg"]) == "ring-peg"
    controller = make_controller("nn2-only", make(copy.replace(clearance=0.002)))
    assert controller.mpc.prior.excluded_task == "insert-cylinder"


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


# ---------------------------------------------------------------- command line, table, video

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


def test_the_new_task_table_renders_ours_beside_the_robot():
    from adaptmpc.experiments.table import render_robot_markdown

    counts = {"ours-adapt-nn2": {t: [k, 25] for k, t in enumerate(NEW_TASKS, start=20)}}
    text = render_robot_markdown(counts, ["ours-adapt-nn2", "oracle"])
    lines = text.splitlines()
    assert lines[0] == "| method | " + " | ".join(NEW_TASKS) + " | total |"
    assert lines[2].endswith("| 20/25 | 21/25 | 22/25 | 23/25 | 24/25 | 25/25 | 135/150 |")
    assert lines[3].endswith("| 0/0 | 0/0 | 0/0 | 0/0 | 0/0 | 0/0 | 0/0 |")
    assert "| paper, physical robot: adaptation + network #2 (full method) | 5/5 | 4/5 | 4/5 | 4/5 | 4/5 |" in text
    assert "| paper, physical robot: network #2 alone | 3/5 | 3/5 | 4/5 | — | — | — | |" in text


def test_videos_are_h264_mp4_and_gif_without_the_encoder(tmp_path, monkeypatch):
    from adaptmpc.experiments import media

    frames = [np.full((36, 48, 3), 10 * i, np.uint8) for i in range(12)]
    mp4 = media.write_video(frames, tmp_path / "clip")
    assert mp4.suffix == ".mp4" and mp4.read_bytes()[4:8] == b"ftyp"
    import imageio_ffmpeg

    probe = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-i", str(mp4)], capture_output=True, text=True,
                           check=False)
    assert "Video: h264" in probe.stderr and "48x36" in probe.stderr
    monkeypatch.setattr(media, "video_format", lambda: "gif")
    gif = media.write_video(frames, tmp_path / "clip")
    assert gif.suffix == ".gif" and gif.read_bytes()[:6] == b"GIF89a"
    with pytest.raises(ValueError, match="no frames"):
        media.write_mp4([], tmp_path / "empty.mp4")
    with pytest.raises(TypeError, match="uint8"):
        media.write_video([np.zeros((36, 48, 3))], tmp_path / "floats")
    monkeypatch.undo()
    dotted = media.write_video(frames, tmp_path / "my.task-zero-seed0")
    assert dotted.name == "my.task-zero-seed0.mp4"


def test_the_suite_picture_shows_every_task(tmp_path):
    import os

    from PIL import Image

    script = Path(__file__).resolve().parents[1] / "bench" / "render_tasks.py"
    done = subprocess.run([sys.executable, str(script), "--out", str(tmp_path / "s.png")], capture_output=True,
                          text=True, check=False, env=dict(os.environ, MUJOCO_GL="egl"), timeout=300)
    assert done.returncode == 0, done.stderr
    image = np.asarray(Image.open(tmp_path / "s.png"))
    assert image.shape == (600, 1500, 3)  # ten tiles of 300 x 300, five to a row
    tiles = [image[300 * (k // 5):300 * (k // 5 + 1), 300 * (k % 5):300 * (k % 5 + 1)] for k in range(10)]
    assert all(tile.std() > 10 for tile in tiles)  # every tile rendered, none blank


def test_task_spec_is_a_frozen_dataclass_with_every_field_in_the_file():
    spec = TASKS_SPECS["two-pin-part"]
    assert isinstance(spec, TaskSpec)
    keys = [line.split(" = ")[0] for line in dump_task(spec).splitlines()]
    assert keys == [f.name for f in dataclasses.fields(TaskSpec)]


def test_a_payload_s_weight_is_the_only_gravity_on_the_arm():
    """With object_mass the payload's weight acts (J^T m g at rest), the
    counterbalanced links feel none; without it gravity is off and the
    model has no payload."""
    spec = TASKS_SPECS["insert-cylinder"].replace(object_mass=1.5)
    env = make(spec, seed=0)
    m, d = env.model, env.data
    mujoco.mj_forward(m, d)
    jac = np.zeros((3, m.nv))
    mujoco.mj_jacBodyCom(m, d, jac, None, m.body("payload").id)
    np.testing.assert_allclose(-d.qfrc_bias + d.qfrc_gravcomp, jac.T @ np.array([0.0, 0.0, -9.81 * 1.5]), atol=1e-9)
    assert m.body("payload").mass[0] == 1.5
    x0 = env.state()
    for _ in range(10):
        x, *_ = env.step(np.zeros(7))
    assert x0[16] - x[16] > 0.05  # unheld, the weight pulls the object down
    plain = make("insert-cylinder")
    assert np.all(plain.model.opt.gravity == 0) and "payload" not in [plain.model.body(i).name
                                                                     for i in range(plain.model.nbody)]
    with pytest.raises(ValueError, match="object_mass must be in"):
        spec.replace(object_mass=-1.0)


def test_a_cable_pulls_the_grip_point_toward_its_anchor_with_its_tension():
    """The cable is a zero-length spring from the grip point to the anchor:
    at the seated pose its pull is cable_tension along the cable (the joint
    forces J^T F), a few per cent less 5 cm nearer the anchor, and a task
    without one has no tendon."""
    spec = TASKS_SPECS["insert-cylinder"].replace(cable_tension=20.0, cable_anchor=(0.0, 0.8, 0.4))
    env = make(spec, seed=0)
    m, d = env.model, env.data
    env.set_joint_state(env.q_seated, np.zeros(7))
    clip, anchor = d.site("cable_clip").xpos.copy(), d.site("cable_anchor").xpos.copy()
    np.testing.assert_allclose(anchor, [*spec.target_xy, spec.table_z] + np.array([0.0, 0.8, 0.4]))
    np.testing.assert_allclose(clip[:2], spec.target_xy, atol=1e-6)  # the nominal seat (reset offset not applied)
    force = 20.0 * (anchor - clip) / np.linalg.norm(anchor - clip)
    jac = np.zeros((3, m.nv))
    mujoco.mj_jacSite(m, d, jac, None, m.site("cable_clip").id)
    np.testing.assert_allclose(d.qfrc_passive, jac.T @ force, atol=1e-6)
    tendon = m.tendon("cable").id
    assert m.tendon_stiffness[tendon] * d.ten_length[tendon] == pytest.approx(20.0, rel=1e-6)
    nearer = _rotated_seat(env, 0.0, shift=0.05)
    env.set_joint_state(nearer, np.zeros(7))
    pull = m.tendon_stiffness[tendon] * d.ten_length[tendon]
    assert 18.0 < pull < 20.0
    plain = make("insert-cylinder")
    assert plain.model.ntendon == 0 and np.all(plain.model.tendon_stiffness == 0)


@pytest.mark.parametrize("field, value, error", [("cable_tension", -1.0, ValueError),
                                                 ("cable_tension", 500.0, ValueError),
                                                 ("cable_tension", float("nan"), ValueError),
                                                 ("cable_anchor", (0.0, 1.0), TypeError),
                                                 ("cable_anchor", (0.0, 0.1, 0.1), ValueError),
                                                 ("cable_anchor", (0.0, 3.0, 0.0), ValueError),
                                                 ("cable_anchor", (0.0, 1.0, -0.1), ValueError),  # below the table
                                                 ("cable_anchor", (0.0, 0.0, 0.6), ValueError),   # 0.27 m above the grip
                                                 ("cable_anchor", (0.0, float("inf"), 0.0), ValueError)])
def test_a_bad_cable_is_refused_naming_the_field(field, value, error):
    with pytest.raises(error, match=field):
        TASKS_SPECS["insert-cylinder"].replace(**{field: value})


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


@pytest.mark.parametrize("name", NEW_TASKS)
def test_the_new_approach_examples_are_the_new_tasks_with_a_pre_insertion_pose(name):
    from adaptmpc.experiments.prior_cache import prior_task

    spec = load_task(EXAMPLES / "approach-new" / f"{name}-approach.toml")
    assert spec == TASKS_SPECS[name].replace(name=f"{name}-approach", approach_height=0.12, approach_tolerance=0.002,
                                             approach_speed=0.04)
    assert prior_task(spec) == spec.name  # no hold-one-out prior lists it: the priors trained on every task

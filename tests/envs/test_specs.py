"""Task specs (adaptmpc.envs.specs.TaskSpec) validated at construction:
each field's type and range (subnormal sizes among the refused), shapes that
suit the task's kind and fit each other, an approach and a cable refused
naming the field, and every number stored as a float."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from adaptmpc.envs import TASKS_SPECS
from adaptmpc.envs.taskfile import resolve_task


@pytest.mark.parametrize("field, value, error", [
    ("target_xy", (float("nan"), 0.0), ValueError),
    ("target_xy", (0.5,), TypeError),
    ("success_threshold", float("inf"), ValueError),
    ("target_range", -0.01, ValueError),
    ("joint_noise", -1.0, ValueError),
    ("half_width", 0.0, ValueError),
    ("start_height", float("nan"), ValueError),
    ("depth", "deep", TypeError),
    ("clearance", "x", TypeError),
    ("half_width", 28.0, ValueError),  # millimetres, not metres
    ("target_range", 1e6, ValueError),
    ("joint_noise", 1e6, ValueError),
])
def test_task_spec_fields_are_validated_at_construction(field, value, error):
    from adaptmpc.envs.specs import TASKS_SPECS

    with pytest.raises(error, match=field):
        dataclasses.replace(TASKS_SPECS["stack-square"], **{field: value})


@pytest.mark.parametrize("field, value", [("half_width", 1e-320), ("depth", 5e-324), ("clearance", 1e-310),
                                          ("chamfer", 1e-320)])
def test_subnormal_sizes_are_refused(field, value):
    import dataclasses

    from adaptmpc.envs.specs import TASKS_SPECS

    base = TASKS_SPECS["insert-cylinder"] if field != "chamfer" else TASKS_SPECS["nail-bench"]
    with pytest.raises(ValueError, match=field):
        dataclasses.replace(base, name="tiny", **{field: value})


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


@pytest.mark.parametrize("field, value", [("approach_height", -0.01), ("approach_height", 0.5),
                                          ("approach_height", float("nan")), ("approach_tolerance", 0.0),
                                          ("approach_tolerance", 0.05), ("approach_speed", 0.0),
                                          ("approach_speed", float("inf"))])
def test_a_bad_approach_is_refused_naming_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        TASKS_SPECS["insert-cylinder"].replace(**{field: value})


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


def test_every_number_of_a_task_is_stored_as_a_float():
    """A NumPy float32 (or an int) is stored as the float it is, so that it
    neither passes for a registered task's value nor builds another geometry
    under the same fingerprint."""
    spec = TASKS_SPECS["insert-cylinder"].replace(half_width=np.float32(0.028), friction=1)
    assert type(spec.half_width) is float and type(spec.friction) is float
    assert spec.half_width == float(np.float32(0.028)) != 0.028
    with pytest.raises(ValueError, match="registered task's name, with other values"):
        resolve_task(spec.replace(friction=0.2))

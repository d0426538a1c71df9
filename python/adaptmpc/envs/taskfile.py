"""Tasks from TOML files: ``load_task(path)`` reads one :class:`TaskSpec`,
``dump_task(spec)`` writes one, and ``resolve_task(text)`` is what every
``--task`` option accepts (a registered task's name or a ``.toml`` path).

A task file holds the fields of :class:`TaskSpec` as top-level keys (see
``examples/tasks/``); the fields with defaults may be left out, and ``name``
defaults to the file's stem::

    name = "my-peg"
    kind = "insert"
    object_shape = "cylinder"
    fixture_shape = "round_hole"
    half_width = 0.02
    object_length = 0.25
    clearance = 0.002
    depth = 0.08
    fixture_height = 0.10
    target_xy = [0.5, -0.2]

Reading a file refuses, before any simulation, an unknown key (naming it and
the keys known), a missing required field, a value of the wrong type
(``TypeError`` naming the field) or an impossible one (``ValueError``, from
:class:`TaskSpec`'s checks), and a name that a registered task already has
with other values (the records and the priors' hold-one-out lists go by
name). With ``check_reach`` (the default) the arm's model is built and a
seated or start pose the arm cannot reach is refused too.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from adaptmpc import _toml
from adaptmpc._checks import boolean
from adaptmpc.envs.specs import TASKS_SPECS, TaskSpec

if TYPE_CHECKING:
    from adaptmpc.envs.robot import RobotInfo

_FIELDS = {f.name: f for f in dataclasses.fields(TaskSpec)}
_REQUIRED = [name for name, f in _FIELDS.items()
             if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING and name != "name"]


def task_from_dict(values: dict[str, Any], *, source: str = "the task", default_name: str | None = None) -> TaskSpec:
    """A :class:`TaskSpec` from the keys of a task file (see the module
    docstring); errors name ``source`` and the field."""
    if not isinstance(values, dict):
        raise TypeError(f"{source}: a task is a table of fields, got {type(values).__name__}")
    unknown = sorted(set(values) - set(_FIELDS))
    if unknown:
        raise ValueError(f"{source}: unknown key{'s' if len(unknown) > 1 else ''} {', '.join(map(repr, unknown))}; "
                         f"a task has {', '.join(_FIELDS)}")
    missing = [name for name in _REQUIRED if name not in values]
    if "name" not in values and default_name is None:
        missing.insert(0, "name")
    if missing:
        raise ValueError(f"{source}: missing field{'s' if len(missing) > 1 else ''} {', '.join(missing)}")
    fields = dict(values)
    fields.setdefault("name", default_name)
    points = (("target_xy", 2, "two numbers [x, y]"), ("cable_anchor", 3, "three numbers [x, y, z]"))
    for name, size, coordinates in points:
        if name in fields:
            point = fields[name]
            if not isinstance(point, list) or len(point) != size:
                raise TypeError(f"{source}: {name} must be an array of {coordinates} (metres), got {point!r}")
            fields[name] = tuple(point)
    for name in ("name", "kind", "object_shape", "fixture_shape"):
        if not isinstance(fields[name], str):
            raise TypeError(f"{source}: {name} must be a string, got {type(fields[name]).__name__} {fields[name]!r}")
    try:
        spec = TaskSpec(**fields)
    except (TypeError, ValueError) as err:
        raise type(err)(f"{source}: {err}") from None
    registered = TASKS_SPECS.get(spec.name)
    if registered is not None and registered != spec:
        raise ValueError(f"{source}: name {spec.name!r} is a registered task with other values; give the task a "
                         "name of its own (records and the priors' hold-one-out lists go by name)")
    return spec


MAX_FILE_BYTES = 100_000


def load_task(path: str | Path, *, check_reach: bool = True, robot: RobotInfo | None = None) -> TaskSpec:
    """The :class:`TaskSpec` in TOML file ``path`` (see the module docstring);
    with ``check_reach`` also refuses a task whose poses the arm (or
    ``robot``, a robot file's :func:`~adaptmpc.envs.robot.inspect_robot`)
    cannot reach (this builds the MuJoCo model)."""
    boolean("check_reach", check_reach)
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no task file {path}")
    if not path.is_file():
        raise ValueError(f"{path}: a task file must be a regular file")
    if path.stat().st_size > MAX_FILE_BYTES:
        raise ValueError(f"{path}: {path.stat().st_size} bytes; a task file is a few hundred")
    try:
        text = path.read_text(encoding="utf-8-sig")  # a byte-order mark is not TOML
    except (OSError, UnicodeDecodeError) as err:
        raise ValueError(f"{path}: cannot read the task file ({err})") from None
    values = _toml.loads(text, str(path))
    source = str(path) if "name" in values else f"{path} (named by its stem {path.stem!r})"
    spec = task_from_dict(values, source=source, default_name=path.stem)
    if check_reach:
        check_reachable(spec, source=str(path), robot=robot)
    return spec


def check_reachable(spec: TaskSpec, *, source: str = "the task", robot: RobotInfo | None = None) -> None:
    """Refuses (ValueError naming ``source``) a task whose seated or start
    pose the arm (or ``robot``, whose workspace places the fixture) cannot
    reach anywhere within its target range."""
    from adaptmpc.envs.env import robot_task, task_configurations
    from adaptmpc.envs.geometry import build

    try:
        if robot is None:
            task_configurations(build(spec), spec)
        else:
            placed = robot_task(spec, robot)
            task_configurations(build(placed, robot), placed, robot)
    except ValueError as err:
        raise ValueError(f"{source}: {err}") from None


def _toml_value(value: Any) -> str:
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    number = float(value)
    if not math.isfinite(number):
        raise ValueError(f"cannot write {value!r} to a task file")
    return repr(number)


def dump_task(spec: TaskSpec) -> str:
    """``spec`` as the text of a task file (every field; reading it back
    gives an equal spec)."""
    if not isinstance(spec, TaskSpec):
        raise TypeError(f"spec must be a TaskSpec, got {type(spec).__name__}")
    return "".join(f"{name} = {_toml_value(getattr(spec, name))}\n" for name in _FIELDS)


def robot_task_defaults(spec: TaskSpec, robot: RobotInfo | None) -> TaskSpec:
    """A registered task with the options of the robot file's ``[tasks]``
    table; named ``NAME-approach`` where they give it a pre-insertion pose
    (the same task as the file ``examples/tasks/approach/NAME-approach.toml``
    when the options are its own). Without a robot or options, ``spec``."""
    if robot is None or not robot.spec.tasks or spec.approach_height > 0:  # (one with an approach keeps its own)
        return spec
    options: dict[str, Any] = dict(robot.spec.tasks)
    approach = options.get("approach_height", spec.approach_height) > 0 and spec.approach_height == 0
    return dataclasses.replace(spec, name=f"{spec.name}-approach" if approach else spec.name, **options)


def resolve_task(text: str | Path | TaskSpec, *, robot: RobotInfo | None = None,
                 task_defaults: bool = True) -> TaskSpec:
    """What a ``--task`` option names: a registered task, or a TOML task file
    (a path ending in ``.toml``); a ValueError lists the registered tasks. A
    registered task on ``robot`` takes the options of its robot file's
    ``[tasks]`` table (:func:`robot_task_defaults`) unless ``task_defaults``
    is False; a task file is as it is written. A :class:`TaskSpec` is
    returned as it is, unless it has a registered task's name with other
    values (refused: records go by name)."""
    if isinstance(text, TaskSpec):
        registered = TASKS_SPECS.get(text.name)
        if registered is not None and registered != text:
            raise ValueError(f"task {text.name!r} is a registered task's name, with other values; give the task a "
                             "name of its own")
        return text
    if isinstance(text, Path) or str(text).lower().endswith(".toml"):
        return load_task(text, robot=robot)
    if text not in TASKS_SPECS:
        raise ValueError(f"unknown task {text!r}; known: {', '.join(TASKS_SPECS)}, or a task file ending in .toml")
    spec = TASKS_SPECS[str(text)]
    return robot_task_defaults(spec, robot) if boolean("task_defaults", task_defaults) else spec


def resolve_tasks(items: Iterable[str | Path | TaskSpec], *, robot: RobotInfo | None = None,
                  task_defaults: bool = True) -> list[TaskSpec]:
    """:func:`resolve_task` of each item (a file's reach checked on
    ``robot``, None: the package's arm; a registered task with the robot
    file's task options unless ``task_defaults`` is False), each task once
    (in the order given); a ValueError when two different tasks have one
    name."""
    tasks: dict[str, TaskSpec] = {}
    for item in items:
        spec = resolve_task(item, robot=robot, task_defaults=task_defaults)
        if tasks.setdefault(spec.name, spec) != spec:
            raise ValueError(f"two different tasks are named {spec.name!r}")
    return list(tasks.values())


def task_digest(spec: TaskSpec) -> str:
    """A short fingerprint of ``spec`` (records carry it, so that two tasks
    under one name are never mixed): its required fields, the fields that
    differ from their defaults (so a field added later, with a default, does
    not change it) and the geometry versions of its shapes
    (:data:`~adaptmpc.envs.specs.SHAPE_VERSIONS`, so a corrected shape
    does too)."""
    from adaptmpc.envs.specs import SHAPE_VERSIONS

    lines = [f"{name} = {_toml_value(getattr(spec, name))}" for name, f in _FIELDS.items()
             if f.default is dataclasses.MISSING or getattr(spec, name) != f.default]
    versions = {shape: SHAPE_VERSIONS.get(shape, 1) for shape in (spec.object_shape, spec.fixture_shape)}
    lines += [f"# {shape} version {v}" for shape, v in versions.items() if v != 1]
    return hashlib.sha256("\n".join(lines).encode()).hexdigest()[:16]


__all__ = ["check_reachable", "dump_task", "load_task", "resolve_task", "resolve_tasks", "robot_task_defaults",
           "task_digest", "task_from_dict"]

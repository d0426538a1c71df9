"""The simulated task suite: a PR2-like 7-DoF arm in MuJoCo with the four
contact-rich manipulation tasks of the paper's simulation (``TASKS``) and six
modelled on its physical robot's (``NEW_TASKS``), as Gymnasium environments.

``TaskSpec``, ``TASKS_SPECS``, ``TASKS`` and ``NEW_TASKS``
(:mod:`adaptmpc.envs.specs`) need NumPy only; task files
(:mod:`adaptmpc.envs.taskfile`) need it and, to check that the arm reaches
the task, MuJoCo. The environment (``make``, ``ArmTaskEnv``, ``task_cost``,
``solve_ik``; :mod:`adaptmpc.envs.env`) needs MuJoCo and Gymnasium (the
``sim`` extra) and is imported on first use. Importing this package
registers the tasks with Gymnasium as ``adaptmpc/<task>-v0`` when Gymnasium
is installed (the Gymnasium convention; the entry point is a string, so
MuJoCo is imported only when an environment is made). Importing it also
chooses MuJoCo's offscreen OpenGL backend where ``MUJOCO_GL`` is unset
(:mod:`adaptmpc.envs.rendering`: EGL on Linux), before any of its modules
imports MuJoCo.
"""

from __future__ import annotations

import importlib
import importlib.util
from typing import TYPE_CHECKING, Any

from adaptmpc.envs.rendering import choose_backend
from adaptmpc.envs.specs import NEW_TASKS, TASKS, TASKS_SPECS, TaskSpec

# MuJoCo reads MUJOCO_GL once, at its import: chosen before any module of
# this package imports it (the two above need NumPy only).
choose_backend()

if TYPE_CHECKING:
    from adaptmpc.envs.env import ArmKinematics, ArmTaskEnv, make, solve_ik, task_cost

__all__ = ["NEW_TASKS", "TASKS", "TASKS_SPECS", "ArmKinematics", "ArmTaskEnv", "TaskSpec", "make", "solve_ik", "task_cost"]

_ENV_NAMES = ("ArmKinematics", "ArmTaskEnv", "make", "solve_ik", "task_cost")


def __getattr__(name: str) -> Any:
    if name in _ENV_NAMES:
        return getattr(importlib.import_module("adaptmpc.envs.env"), name)
    raise AttributeError(f"module 'adaptmpc.envs' has no attribute {name!r}")


def _register_with_gymnasium() -> None:
    if importlib.util.find_spec("gymnasium") is None:
        return
    import gymnasium

    for name in TASKS_SPECS:
        env_id = f"adaptmpc/{name}-v0"
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point="adaptmpc.envs.env:make", kwargs={"name_or_spec": name},
                               max_episode_steps=None)


_register_with_gymnasium()

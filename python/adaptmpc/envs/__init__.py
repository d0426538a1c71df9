"""The simulated task suite: a PR2-like 7-DoF arm in MuJoCo with four
contact-rich manipulation tasks, as Gymnasium environments."""

from __future__ import annotations

import gymnasium

from adaptmpc.envs.env import ArmTaskEnv, make, solve_ik, task_cost
from adaptmpc.envs.tasks import TASKS_SPECS, TaskSpec

TASKS: tuple[str, ...] = tuple(TASKS_SPECS)

__all__ = ["TASKS", "TASKS_SPECS", "ArmTaskEnv", "TaskSpec", "make", "solve_ik", "task_cost"]


def _register() -> None:
    for name in TASKS:
        env_id = f"adaptmpc/{name}-v0"
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point="adaptmpc.envs.env:make", kwargs={"name_or_spec": name},
                               max_episode_steps=None)


_register()

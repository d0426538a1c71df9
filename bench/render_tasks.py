"""The picture of the task suite in the documentation (docs/tasks.png): every
registered task, the paper's four then the six modelled on its robot's,
each object 6 cm above its seated pose.

    python bench/render_tasks.py [--out docs/tasks.png]
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("docs/tasks.png"))
    args = ap.parse_args()
    os.environ.setdefault("MUJOCO_GL", "egl")
    from adaptmpc.envs import NEW_TASKS, TASKS
    from adaptmpc.experiments.media import task_stills

    print(f"wrote {task_stills(list(TASKS + NEW_TASKS), args.out)}")


if __name__ == "__main__":
    main()

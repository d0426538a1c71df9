"""The oracle's cost against its successes: episodes of the oracle's
settings, interleaved episode by episode in one process so that all see the
same machine: ``full`` (every simulation with collision detection: the
oracle until 2026-12) and ``rollout`` (the default: the plan's
contact-free steps without it, the same episodes to the bit unless a
perturbed state touches what the nominal rollout misses) and ``2threads``
(the default's rollouts split between two threads: the same episodes, faster
where a second core is free). Prints per setting the successes, the median over episodes of the
mean time of a control step and its ratio to the first setting's; each
episode goes to OUT/episodes.jsonl as it finishes, and a rerun resumes.

    python bench/bench_oracle.py [--robot examples/robots/ur5e.toml] [--tasks insert-cross,...]
        [--seeds 100-103] [--settings full,rollout] [--out bench/results/oracle]

Development seeds (100 and up) by default: the settings are chosen here, and
the trial seeds stay for the tables.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from adaptmpc._files import write_atomically
from adaptmpc.controllers.oracle import OracleMPC
from adaptmpc.envs import make
from adaptmpc.envs.robot import inspect_robot, load_robot
from adaptmpc.envs.taskfile import resolve_task
from adaptmpc.experiments.cli import _parse_seeds as parse_seeds
from adaptmpc.experiments.episodes import run_episode
from adaptmpc.experiments.methods import Approach

DEFAULT_TASKS = "insert-cross,insert-cylinder,stack-cylinder,stack-square"


SETTINGS = {"full": {"skip_free_collisions": False}, "rollout": {}, "2threads": {"threads": 2}}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--robot", type=Path, default=None, help="a robot file (default: the package's arm)")
    parser.add_argument("--tasks", default=DEFAULT_TASKS)
    parser.add_argument("--seeds", default="100-103")
    parser.add_argument("--settings", default="full,rollout", help=f"the baseline first, of {', '.join(SETTINGS)}")
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "oracle")
    args = parser.parse_args()
    settings = args.settings.split(",")
    if not settings or any(s not in SETTINGS for s in settings):
        parser.error(f"--settings: a comma-separated list of {', '.join(SETTINGS)}, got {args.settings!r}")
    robot = None if args.robot is None else inspect_robot(load_robot(args.robot))
    # The tasks as the package defines them (a robot file's [tasks] aside):
    # the figures of docs/performance.md are of these.
    tasks = [resolve_task(t, robot=robot, task_defaults=False) for t in args.tasks.split(",")]
    seeds = parse_seeds(args.seeds)
    args.out.mkdir(parents=True, exist_ok=True)
    log = args.out / "episodes.jsonl"
    done: dict[tuple[str, int, str], dict] = {}
    if log.exists():
        for line in log.read_text().splitlines():
            if line.strip():
                r = json.loads(line)
                done[(r["task"], r["seed"], r["setting"])] = r
    robot_key = "arm" if robot is None else robot.digest
    for task in tasks:
        env = make(task, robot=robot)
        for seed in seeds:
            for setting in settings:
                key = (f"{robot_key}:{task.name}", seed, setting)
                if key in done:
                    continue
                oracle = OracleMPC(env, **SETTINGS[setting])
                controller = Approach(oracle, env, oracle.planner.cost) if task.approach_height > 0 else oracle
                res = run_episode(env, controller, seed, method="oracle")
                rec = {"task": key[0], "seed": seed, "setting": setting, "success": res.success,
                       "final_distance": res.final_distance, "wall_time": res.wall_time,
                       "step_time": res.step_time_mean, "steps": len(res.distances)}
                done[key] = rec
                text = "".join(json.dumps(r) + "\n" for r in done.values())
                write_atomically(log, text.encode())
                print(f"{task.name} seed {seed} {setting}: success {res.success}, "
                      f"{res.final_distance:.4f} m, {len(res.distances)} steps, {1e3 * res.step_time_mean:.0f} ms a step",
                      flush=True)
    base = None
    for setting in settings:
        rows = [done[(f"{robot_key}:{t.name}", s, setting)] for t in tasks for s in seeds]
        step = float(np.median([r["step_time"] for r in rows]))
        base = step if base is None else base
        print(f"{setting}: {sum(r['success'] for r in rows)}/{len(rows)} successes, median of the episodes' "
              f"mean control step {1e3 * step:.1f} ms ({base / step:.2f}x the first setting's speed)")
    if "full" in settings and "rollout" in settings:
        same = sum(done[(f"{robot_key}:{t.name}", s, "full")]["final_distance"]
                   == done[(f"{robot_key}:{t.name}", s, "rollout")]["final_distance"] for t in tasks for s in seeds)
        print(f"rollout and full: the same final distance, to the bit, in {same} of {len(tasks) * len(seeds)} episodes")
    return 0


if __name__ == "__main__":
    sys.exit(main())

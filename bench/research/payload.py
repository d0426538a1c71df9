"""Does adaptation pay once the prior's joint dynamics are wrong? The paper's
tasks with a held object of its own mass (``TaskSpec.object_mass``: its
weight acts on the counterbalanced arm), which no prior knows (they were
trained on massless objects). Each task keeps its name, so the network
priors are the hold-one-out ones. Prints successes per mass and method on
development seeds.

    python bench/research/payload.py --masses 0,0.5,1 --methods ours-adapt-nn2,ours-nn2-only \\
        --tasks insert-cylinder,stack-square --seeds 100-131 [--workers 2]
"""
from __future__ import annotations

import multiprocessing

from _common import dev_args, dev_parser
from adaptmpc.envs import TASKS_SPECS, make
from adaptmpc.experiments.episodes import run_episode
from adaptmpc.experiments.methods import make_controller


def _episode(job: tuple[float, str, str, int]) -> tuple[float, str, str, int, bool, float]:
    mass, method, task, seed = job
    env = make(TASKS_SPECS[task].replace(object_mass=mass))
    record = run_episode(env, make_controller(method, env), seed)
    return mass, method, task, seed, bool(record.success), float(record.final_distance)


def main() -> int:
    parser = dev_parser(__doc__, tasks="insert-cylinder,stack-square")
    parser.add_argument("--masses", default="0,0.5,1")
    parser.add_argument("--methods", default="ours-adapt-nn2,ours-nn2-only")
    parser.add_argument("--workers", type=int, default=2)
    args, seeds = dev_args(parser)
    masses = [float(m) for m in args.masses.split(",")]
    methods, tasks = args.methods.split(","), args.tasks.split(",")
    jobs = [(m, me, t, s) for m in masses for me in methods for t in tasks for s in seeds]
    with multiprocessing.get_context("fork").Pool(args.workers) as pool:
        results = pool.map(_episode, jobs)
    print(f"successes of {len(seeds)} per task ({', '.join(tasks)}), development seeds {args.seeds}")
    for m in masses:
        for me in methods:
            per = [sum(r[4] for r in results if r[:3] == (m, me, t)) for t in tasks]
            print(f"  object mass {m:g} kg, {me}: {' / '.join(map(str, per))} = {sum(per)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

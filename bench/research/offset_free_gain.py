"""The gain of offset-free MPC's disturbance estimate (the registry's
``offset-free``), on development seeds, with a payload no prior knows: the
paper's tasks holding an object of ``--mass`` kg on the package's arm.
Prints successes per gain beside the twin (``ours-nn2-only``) and the
shipped adaptive variant.

    python bench/research/offset_free_gain.py --gains 0.05,0.2,0.5 --mass 1.5 \\
        --tasks insert-cylinder,stack-square --seeds 100-107 [--workers 2]
"""
from __future__ import annotations

import dataclasses
import multiprocessing

from _common import dev_args, dev_parser
from adaptmpc.envs import TASKS_SPECS, make
from adaptmpc.experiments.episodes import run_episode
from adaptmpc.experiments.methods import METHODS, Method, make_controller


def _method(gain: float | None, name: str) -> Method:
    if gain is None:
        return METHODS[name]
    base = METHODS["offset-free"]
    assert base.options is not None
    return dataclasses.replace(base, name=f"offset-free-{gain:g}",
                               options=dataclasses.replace(base.options, offset_free=gain))


def _episode(job: tuple[float, float | None, str, str, int]) -> tuple[str, str, int, bool, float]:
    mass, gain, name, task, seed = job
    env = make(TASKS_SPECS[task].replace(object_mass=mass))
    spec = _method(gain, name)
    record = run_episode(env, make_controller(spec, env), seed)
    return spec.name, task, seed, bool(record.success), float(record.final_distance)


def main() -> int:
    parser = dev_parser(__doc__, tasks="insert-cylinder,stack-square")
    parser.add_argument("--gains", default="0.05,0.2,0.5")
    parser.add_argument("--mass", type=float, default=1.5)
    parser.add_argument("--baselines", default="ours-nn2-only,ours-adapt-nn2")
    parser.add_argument("--workers", type=int, default=2)
    args, seeds = dev_args(parser)
    rows: list[tuple[float | None, str]] = [(float(g), "offset-free") for g in args.gains.split(",") if g]
    rows += [(None, b) for b in args.baselines.split(",") if b]
    tasks = args.tasks.split(",")
    jobs = [(args.mass, g, n, t, s) for g, n in rows for t in tasks for s in seeds]
    with multiprocessing.get_context("fork").Pool(args.workers) as pool:
        results = pool.map(_episode, jobs)
    print(f"{args.mass:g} kg payload; successes of {len(seeds)} per task ({', '.join(tasks)}), development seeds "
          f"{args.seeds}")
    for g, n in rows:
        name = _method(g, n).name
        per_task = [sum(ok for m, t, _, ok, _ in results if m == name and t == task) for task in tasks]
        print(f"  {name:22s} {sum(per_task):3d}  ({' / '.join(map(str, per_task))})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Dynamics the prior cannot know: the paper's four tasks on a robot holding a
payload of 0 / 1 / 2 / 3 kg (the task files in ``examples/tasks/payload/``;
0 kg is the suite's massless object), for the shipped adaptive variant, its
twin, offset-free MPC and the oracle. Runs what ``--out`` does not hold yet
(resumable: one JSON line per episode, as ``adaptmpc eval`` writes them),
then prints, per payload row and method, the successes and the median time
to success (of the successful episodes).

    python bench/bench_shifts.py --robot examples/robots/ur5e.toml \\
        --out runs/ur5e-shifts --seeds 0-24 --oracle-seeds 0-4 --workers 2

The oracle costs about 40 s an episode on the UR5e (2 cores): give it fewer
seeds with ``--oracle-seeds``; its row then says over how many episodes.
``--approach`` runs the tasks with the pre-insertion pose instead
(``examples/tasks/approach/`` at 0 kg, ``examples/tasks/payload-approach/``).
``--cables 30,60,90`` gives rows of a cable pulling on the tool with that
tension in N instead (``examples/tasks/cable-approach/``: with ``--approach``
only), beside the payload rows that ``--masses`` names (default with
``--cables``: none; ``--masses 0`` adds the row without either):

    python bench/bench_shifts.py --approach --masses 0 --cables 30,60,90 --robot examples/robots/ur5e.toml \\
        --out runs/ur5e-approach --seeds 0-24 --oracle-seeds 0-4 --workers 2
"""

from __future__ import annotations

import argparse
import math
import statistics
from pathlib import Path

from adaptmpc.envs.robot import inspect_robot, load_robot
from adaptmpc.envs.specs import TASKS_SPECS, TaskSpec
from adaptmpc.envs.taskfile import load_task
from adaptmpc.experiments.cli import _parse_seeds, _seed_text
from adaptmpc.experiments.evaluate import evaluate
from adaptmpc.experiments.methods import method
from adaptmpc.experiments.records import read_records

TASKS = ("insert-cylinder", "insert-cross", "stack-cylinder", "stack-square")
EXAMPLES = Path(__file__).resolve().parent.parent / "examples" / "tasks"
METHODS = ("ours-adapt-nn2", "ours-nn2-only", "offset-free", "oracle")


def seeds_of(text: str) -> list[int]:
    """Seeds as ``adaptmpc eval --seeds`` reads them (argparse's type: a bad value is a usage error)."""
    try:
        return _parse_seeds(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def levels_of(what: str, unit: str, text: str) -> list[str]:
    """Comma-separated levels of a shift (payloads in kg, tensions in N),
    each a number >= 0; '' is none."""
    if not text.strip():
        return []
    try:
        values = [float(m) for m in text.split(",")]
        ok = all(math.isfinite(v) and v >= 0 for v in values)
    except ValueError:
        ok = False
    if not ok:
        raise argparse.ArgumentTypeError(f"{what} must be numbers >= 0 ({unit}) separated by commas, got {text!r}")
    return [f"{v:g}" for v in values]  # as the task files name them: 30.0 and 3e1 are 30


def masses_of(text: str) -> list[str]:
    """Comma-separated payloads in kg, each a number >= 0."""
    return levels_of("masses", "kg", text)


def cables_of(text: str) -> list[str]:
    """Comma-separated cable tensions in N, each a number > 0."""
    out = levels_of("cables", "N", text)
    if any(float(t) == 0 for t in out):
        raise argparse.ArgumentTypeError(f"cables must be tensions > 0 N (--masses 0 gives the row without a "
                                         f"cable), got {text!r}")
    return out


def row_tasks(mass: str, approach: bool = False) -> list[str | TaskSpec]:
    """The tasks (0 kg: as the package defines them, whatever the robot
    file's task options) or payload task files of one row (with the
    pre-insertion pose: the approach files)."""
    if float(mass) == 0 and not approach:
        return [TASKS_SPECS[t] for t in TASKS]
    if float(mass) == 0:
        files = [EXAMPLES / "approach" / f"{task}-approach.toml" for task in TASKS]
    else:
        files = [EXAMPLES / ("payload-approach" if approach else "payload") / f"{task}-{mass}kg"
                 f"{'-approach' if approach else ''}.toml" for task in TASKS]
    if missing := [str(f) for f in files if not f.is_file()]:
        raise SystemExit(f"no payload task files for {mass} kg: {', '.join(missing)}")
    return [str(f) for f in files]


def cable_tasks(tension: str, approach: bool = False) -> list[str]:
    """The cable task files of one row: the paper's tasks with a cable of
    that tension (N) pulling on the tool."""
    if not approach:
        raise SystemExit("the cable task files have the pre-insertion pose: add --approach")
    folder = EXAMPLES / "cable-approach"
    files = [folder / f"{task}-cable-{tension}N-approach.toml" for task in TASKS]
    if missing := [str(f) for f in files if not f.is_file()]:
        have = sorted({f.name.split("-cable-")[1].split("N-")[0] for f in folder.glob("*-cable-*N-approach.toml")},
                      key=float)
        raise SystemExit(f"no cable task files for {tension} N ({', '.join(missing)}); {folder} has "
                         f"{', '.join(have) or 'none'} N")
    return [str(f) for f in files]


def task_name(task: str | TaskSpec) -> str:
    """The name the records give a task (a task file's own ``name``; its
    reach is checked where it runs, on the robot)."""
    if isinstance(task, TaskSpec):
        return task.name
    return load_task(task, check_reach=False).name if task.lower().endswith(".toml") else task


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--robot", required=True, help="a robot file")
    ap.add_argument("--priors", type=Path, default=None,
                    help="network priors trained on that robot's data (default: those shipped for it)")
    ap.add_argument("--out", required=True, type=Path)
    ap.add_argument("--seeds", type=seeds_of, default="0-24")
    ap.add_argument("--oracle-seeds", type=seeds_of, default=None, help="the oracle's seeds (default: --seeds)")
    ap.add_argument("--masses", type=masses_of, default=None,
                    help="payload rows in kg (task files must exist; '' for none; default 0,1,2,3, or none with "
                         "--cables)")
    ap.add_argument("--cables", type=cables_of, default="", help="cable rows, tensions in N (task files must exist)")
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--summary-only", action="store_true", help="print the table of what --out holds; run nothing")
    ap.add_argument("--approach", action="store_true", help="the tasks with the pre-insertion pose")
    args = ap.parse_args()
    try:
        robot = inspect_robot(load_robot(args.robot))
    except (OSError, ValueError) as err:
        ap.error(f"--robot: {err}")
    seeds = args.seeds
    oracle_seeds = seeds if args.oracle_seeds is None else args.oracle_seeds
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    try:
        methods = [method(m).name for m in methods]
    except ValueError as err:
        ap.error(f"--methods: {err}")
    if not methods:
        ap.error("--methods: give at least one method")
    if args.workers < 1:
        ap.error(f"--workers must be >= 1, got {args.workers}")
    if args.priors is not None and not args.priors.is_dir():
        ap.error(f"--priors must be a folder of network priors, got {args.priors}")
    if args.summary_only and not (args.out / "episodes.jsonl").is_file():
        ap.error(f"--summary-only: no episodes in {args.out} (no episodes.jsonl): run without it first")
    if args.masses is None:
        args.masses = [] if args.cables else masses_of("0,1,2,3")
    # The row without a shift is "0 kg" beside payloads, "0 N" beside cables only.
    unshifted = "0 N" if args.cables and all(float(m) == 0 for m in args.masses) else "0 kg"
    rows = {unshifted if float(mass) == 0 else f"{mass} kg": row_tasks(mass, args.approach) for mass in args.masses}
    rows |= {f"cable {tension} N": cable_tasks(tension, args.approach) for tension in args.cables}
    if not rows:
        ap.error("no rows: give --masses or --cables")
    if not args.summary_only:
        tasks = [t for ts in rows.values() for t in ts]
        for m in methods:
            try:
                for _ in evaluate(tasks, [m], oracle_seeds if m == "oracle" else seeds, args.out,
                                  workers=args.workers, progress=False, priors=args.priors, robot=robot):
                    pass
            except ValueError as err:  # refused before any work (priors of another robot, records of another run)
                ap.error(str(err))
    records = [r for r in read_records(args.out / "episodes.jsonl") if r.get("robot") == robot.digest]
    print(f"robot {robot.name} ({robot.digest}); {_seed_text(seeds)} (oracle: {_seed_text(oracle_seeds)}); "
          f"successes of the four tasks' episodes, median time to success (s)\n")
    print("| shift | " + " | ".join(methods) + " |")
    print("|---|" + "---|" * len(methods))
    for row, tasks in rows.items():
        names = {task_name(t) for t in tasks}
        cells = []
        for m in methods:
            want = set(oracle_seeds if m == "oracle" else seeds)
            mine = [r for r in records if r["method"] == m and r["task"] in names and r["seed"] in want]
            wins = [r for r in mine if r["success"]]
            times = [r["time_to_success"] for r in wins if r.get("time_to_success") is not None]
            median = f", {statistics.median(times):.1f} s" if times else ""
            cells.append(f"{len(wins)}/{len(mine)}{median}")
        print(f"| {row} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()

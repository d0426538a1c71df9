"""The ``adaptmpc`` command line."""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import Sequence

from adaptmpc.methods import METHODS


def _eval(args: argparse.Namespace) -> int:
    if args.video:
        os.environ.setdefault("MUJOCO_GL", "egl")  # offscreen; must precede the first mujoco import
    from adaptmpc.envs import TASKS
    from adaptmpc.episodes import evaluate, summarise

    tasks = list(TASKS) if args.task == "all" else [args.task]
    for t in tasks:
        if t not in TASKS:
            raise SystemExit(f"unknown task {t!r}; known: {', '.join(TASKS)}, all")
    seeds = list(range(args.seed, args.seed + args.trials))
    for _ in evaluate(tasks, [args.method], seeds, args.out, workers=args.workers, progress=not args.quiet,
                      data=args.data, priors=args.priors, backend=args.backend, address=args.address):
        pass
    table = summarise(args.out / "episodes.jsonl")
    for t in tasks:
        k, n = table.get((t, args.method), (0, 0))
        print(f"{args.method} on {t}: {k}/{n} successes")
    if args.video:
        _write_videos(tasks, args.method, seeds[0], args.out, args.data, args.priors)
    return 0


def _write_videos(tasks: list[str], method: str, seed: int, out: Path, data: Path | None, priors: Path | None) -> None:
    """Replays the first trial of each task with rendering (episodes are
    deterministic, so it is the recorded one) and writes an animated GIF."""
    import numpy as np
    from adaptmpc.envs import make
    from adaptmpc.episodes import make_controller, run_episode
    from adaptmpc.showcase import write_gif

    (out / "videos").mkdir(parents=True, exist_ok=True)
    for task in tasks:
        env = make(task, render_mode="rgb_array")
        frames: list[np.ndarray] = []
        run_episode(env, make_controller(method, env, data, priors), seed, method=method, on_frame=frames.append)
        path = write_gif(frames, out / "videos" / f"{task}-{method}-seed{seed}.gif")
        env.close()
        print(f"wrote {path}")


def _parse_seeds(text: str) -> list[int]:
    """'0-24' or '0,3,7' (or a mix: '0-4,10')."""
    seeds: list[int] = []
    for part in text.split(","):
        part = part.strip()
        if "-" in part:
            lo, hi = part.split("-", 1)
            seeds.extend(range(int(lo), int(hi) + 1))
        elif part:
            seeds.append(int(part))
    if not seeds or len(set(seeds)) != len(seeds) or min(seeds) < 0:
        raise ValueError(f"--seeds must list distinct non-negative seeds, got {text!r}")
    return seeds


def _trial_seeds(args: argparse.Namespace, parser: argparse.ArgumentParser) -> list[int]:
    """--seeds if given, else --trials seeds from --seed."""
    try:
        return _parse_seeds(args.seeds) if args.seeds else list(range(args.seed, args.seed + args.trials))
    except ValueError as err:
        parser.error(str(err))


def _table(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    from adaptmpc.methods import METHODS, PRIOR_METHODS
    from adaptmpc.table import TABLE_METHODS

    methods = list(TABLE_METHODS) if args.methods is None else [m.strip() for m in args.methods.split(",")]
    bad = [m for m in methods if m not in METHODS]
    if bad:
        parser.error(f"unknown methods {bad}; known: {', '.join(METHODS)}")
    seeds = _trial_seeds(args, parser)
    workers = args.workers or os.cpu_count() or 1
    from adaptmpc.envs import TASKS
    from adaptmpc.episodes import evaluate
    from adaptmpc.table import write_table

    if any(m in PRIOR_METHODS for m in methods) and not any(Path(args.data).rglob("*.npz")):
        from adaptmpc.collect import main_collect

        print(f"no prior data in {args.data}: collecting the standard set first")
        main_collect(Path(args.data), 100, 100, workers, 10_000)
    for _ in evaluate(TASKS, methods, seeds, args.out, workers=workers, progress=not args.quiet, data=args.data,
                      priors=args.priors, backend=args.backend, address=args.address):
        pass
    note = (f"{len(seeds)} trials per task (seeds {seeds[0]}..{seeds[-1]}), from {args.out / 'episodes.jsonl'}; "
            "paper: Fu, Levine & Abbeel 2016, Table I (simulated, of 25 per task).")
    write_table(args.out, methods, seeds, note)
    print((args.out / "table.md").read_text())
    print(f"wrote {args.out / 'table.md'} and {args.out / 'table.png'}")
    return 0


def _robustness(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    try:
        offsets = [float(v) for v in args.offsets.split(",") if v.strip()]
    except ValueError:
        parser.error(f"--offsets must be comma-separated metres, got {args.offsets!r}")
    if not offsets or any(not (0 <= e < 1) for e in offsets):
        parser.error(f"--offsets must be metres in [0, 1), got {args.offsets!r}")
    seeds = _trial_seeds(args, parser)
    workers = args.workers or os.cpu_count() or 1
    from adaptmpc.envs import TASKS
    from adaptmpc.episodes import evaluate
    from adaptmpc.table import load_records, render_robustness, tally

    methods = ["nn2-only", "adapt-nn2"]
    counts = {}
    for e in offsets:
        sub = args.out / f"offset-{1000 * e:.0f}mm"
        for _ in evaluate(TASKS, methods, seeds, sub, workers=workers, progress=not args.quiet, priors=args.priors,
                          target_error=e, backend=args.backend, address=args.address):
            pass
        counts[e] = tally(load_records(sub / "episodes.jsonl"), seeds)
    note = (f"{len(seeds)} trials per task and offset (seeds {seeds[0]}..{seeds[-1]}); the target given to the cost is "
            "shifted by the offset in a random horizontal direction, success is judged against the true target; in "
            f"brackets per task ({', '.join(TASKS)}). Episodes in {args.out}/offset-*/episodes.jsonl.")
    text = render_robustness(counts, methods, note)
    (args.out / "robustness.md").write_text(text)
    print(text)
    print(f"wrote {args.out / 'robustness.md'}")
    return 0


def _train_prior(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    from adaptmpc.data import TransitionDataset
    from adaptmpc.envs import TASKS
    from adaptmpc.train import train_prior

    tasks = list(TASKS) if args.exclude == "all" else [args.exclude]
    if any(t not in TASKS for t in tasks):
        parser.error(f"--exclude must be one of {', '.join(TASKS)}, all; got {args.exclude!r}")
    from adaptmpc.serialization import load_manifest

    data = TransitionDataset.load(args.data)
    for task in tasks:
        path = train_prior(data, args.arch, task, args.out, seed=args.seed, progress=not args.quiet)
        meta = load_manifest(path)
        print(f"wrote {path} ({path.stat().st_size / 1024:.0f} kB): {meta['epochs']} epochs in {meta['seconds']} s, "
              f"validation RMSE {meta['val_rmse_normalised']:.3f} (normalised), trained on {', '.join(meta['trained_on'])}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="adaptmpc", description="One-shot manipulation with online dynamics adaptation.")
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="one-shot insertion by adapt-nn2 (or --core: the solver demo)")
    demo.add_argument("--seed", type=int, default=0)
    demo.add_argument("--task", default="insert-cylinder")
    demo.add_argument("--out", type=Path, default=Path("runs/demo"), help="folder for the GIF and the plot")
    demo.add_argument("--no-video", action="store_true")
    demo.add_argument("--core", action="store_true", help="the core demo: iLQR MPC of a point mass")
    demo.add_argument("--steps", type=int, default=60, help="steps of the core demo")
    ev = sub.add_parser("eval", help="evaluate a method on a task; one JSON line per episode in OUT/episodes.jsonl")
    ev.add_argument("--method", required=True, choices=list(METHODS))
    ev.add_argument("--data", type=Path, default=None,
                    help="prior data (from 'adaptmpc collect') for adapt-linear and adapt-gmm")
    ev.add_argument("--priors", type=Path, default=None,
                    help="folder of network priors for nn2-only, adapt-nn1, adapt-nn2 (default: the shipped ones)")
    ev.add_argument("--task", required=True, help="a task name or 'all'")
    ev.add_argument("--trials", type=int, default=25)
    ev.add_argument("--seed", type=int, default=0, help="first trial seed; trial i uses seed + i")
    ev.add_argument("--out", type=Path, required=True)
    ev.add_argument("--workers", type=int, default=1, help="parallel processes")
    ev.add_argument("--video", action="store_true", help="also write a GIF of the first trial of each task")
    ev.add_argument("--backend", choices=["local", "ray"], default="local",
                    help="local process pool, or Ray tasks (pip install 'adaptmpc[ray]')")
    ev.add_argument("--address", default=None, help="Ray cluster address (default: a local Ray instance)")
    ev.add_argument("--quiet", action="store_true", help="no progress bar")
    co = sub.add_parser("collect", help="collect prior data: the oracle on every task plus free-space motion")
    co.add_argument("--out", type=Path, required=True)
    co.add_argument("--episodes-per-task", type=int, default=100)
    co.add_argument("--free-motion", type=int, default=100, help="free-space episodes")
    co.add_argument("--workers", type=int, default=1)
    co.add_argument("--seed", type=int, default=10_000)
    tp = sub.add_parser("train-prior", help="train a network prior without one task's data (hold-one-out)")
    tp.add_argument("--arch", required=True, choices=["nn1", "nn2"])
    tp.add_argument("--exclude", required=True, help="the held-out task, or 'all' for one network per task")
    tp.add_argument("--data", type=Path, required=True, help="prior data from 'adaptmpc collect'")
    tp.add_argument("--out", type=Path, required=True, help="folder for ARCH-without-TASK.{pt,json,png}")
    tp.add_argument("--seed", type=int, default=0)
    tp.add_argument("--quiet", action="store_true", help="no progress bar")
    tb = sub.add_parser("table", help="the paper's Table I: every method on every task, beside the paper")
    tb.add_argument("--trials", type=int, default=25)
    tb.add_argument("--seed", type=int, default=0, help="first trial seed (trial i uses seed + i)")
    tb.add_argument("--seeds", default=None, help="explicit trial seeds, e.g. '0-24' or '0,5,9' (overrides --trials)")
    tb.add_argument("--methods", default=None, help="comma-separated methods (default: all of the table)")
    tb.add_argument("--out", type=Path, required=True)
    tb.add_argument("--data", type=Path, default=Path("data"), help="prior data (collected first if empty)")
    tb.add_argument("--priors", type=Path, default=None, help="network priors (default: the shipped ones)")
    tb.add_argument("--workers", type=int, default=0, help="processes (default: all cores)")
    tb.add_argument("--backend", choices=["local", "ray"], default="local",
                    help="local process pool, or Ray tasks (pip install 'adaptmpc[ray]')")
    tb.add_argument("--address", default=None, help="Ray cluster address (default: a local Ray instance)")
    tb.add_argument("--quiet", action="store_true")
    rb = sub.add_parser("robustness", help="targets offset by a fixed error: nn2-only versus adapt-nn2")
    rb.add_argument("--offsets", default="0.005,0.01,0.015", help="target errors in metres, comma-separated")
    rb.add_argument("--trials", type=int, default=25)
    rb.add_argument("--seed", type=int, default=0)
    rb.add_argument("--seeds", default=None, help="explicit trial seeds, e.g. '0-24' (overrides --trials)")
    rb.add_argument("--out", type=Path, required=True)
    rb.add_argument("--priors", type=Path, default=None)
    rb.add_argument("--workers", type=int, default=0, help="processes (default: all cores)")
    rb.add_argument("--backend", choices=["local", "ray"], default="local",
                    help="local process pool, or Ray tasks (pip install 'adaptmpc[ray]')")
    rb.add_argument("--address", default=None, help="Ray cluster address (default: a local Ray instance)")
    rb.add_argument("--quiet", action="store_true")
    pe = sub.add_parser("plot-episode", help="plot distance, beta, N and rho of a recorded episode")
    pe.add_argument("--run", type=Path, required=True, help="an eval output folder or its episodes.jsonl")
    pe.add_argument("--task", required=True)
    pe.add_argument("--method", required=True)
    pe.add_argument("--seed", type=int, default=0)
    pe.add_argument("--out", type=Path, default=None, help="PNG path (default: RUN/plots/TASK-METHOD-seedS.png)")
    args = parser.parse_args(argv)
    if args.command == "plot-episode":
        from adaptmpc.plots import load_episode, plot_episode

        jsonl = args.run / "episodes.jsonl" if args.run.is_dir() else args.run
        out = args.out or jsonl.parent / "plots" / f"{args.task}-{args.method}-seed{args.seed}.png"
        print(f"wrote {plot_episode(load_episode(jsonl, args.task, args.method, args.seed), out)}")
        return 0
    if args.command == "table":
        if args.trials < 1 or args.workers < 0:
            parser.error("--trials must be >= 1 and --workers >= 0")
        return _table(args, parser)
    if args.command == "robustness":
        if args.trials < 1 or args.workers < 0:
            parser.error("--trials must be >= 1 and --workers >= 0")
        return _robustness(args, parser)
    if args.command == "train-prior":
        return _train_prior(args, parser)
    if args.command == "collect":
        from adaptmpc.collect import main_collect

        if args.episodes_per_task < 0 or args.free_motion < 0 or args.workers < 1:
            parser.error("--episodes-per-task and --free-motion must be >= 0, --workers >= 1")
        return main_collect(args.out, args.episodes_per_task, args.free_motion, args.workers, args.seed)
    if args.command == "demo":
        if args.core:
            from adaptmpc.demo import run_core_demo

            run_core_demo(steps=args.steps, seed=args.seed)
            return 0
        from adaptmpc.methods import TASK_NAMES
        from adaptmpc.showcase import run_one_shot_demo

        if args.task not in TASK_NAMES:
            parser.error(f"--task must be one of {', '.join(TASK_NAMES)}; got {args.task!r}")
        run_one_shot_demo(args.task, args.seed, args.out, video=not args.no_video)
        return 0
    if args.trials < 1 or args.workers < 1:
        parser.error("--trials and --workers must be >= 1")
    return _eval(args)

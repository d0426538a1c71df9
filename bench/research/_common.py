"""What the research scripts share: the command line of a run on
development seeds, and success counts of a method whose controller a
script alters."""
from __future__ import annotations

import argparse
import dataclasses
import logging
from collections.abc import Callable
from typing import Any

import numpy as np
from adaptmpc.core import AdaptiveEstimator, ForgettingOptions
from adaptmpc.envs import make
from adaptmpc.experiments.cli import _parse_seeds as parse_seeds
from adaptmpc.experiments.episodes import run_episode
from adaptmpc.experiments.evaluate import single_threaded
from adaptmpc.experiments.methods import make_controller

ALL_TASKS = "insert-cylinder,insert-cross,stack-cylinder,stack-square"


def dev_parser(doc: str | None, *, method: str = "adapt-nn2-tv", tasks: str = ALL_TASKS,
               seeds: str = "100-131") -> argparse.ArgumentParser:
    """A parser with --method, --tasks and --seeds (development seeds only)."""
    parser = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--method", default=method)
    parser.add_argument("--tasks", default=tasks)
    parser.add_argument("--seeds", default=seeds)
    return parser


def dev_args(parser: argparse.ArgumentParser) -> tuple[argparse.Namespace, list[int]]:
    """The parsed arguments and seeds; refuses trial seeds (< 100); one
    thread, warnings off."""
    args = parser.parse_args()
    seeds = parse_seeds(args.seeds)
    if min(seeds) < 100:
        parser.error("use development seeds (>= 100)")
    single_threaded(True)
    logging.disable(logging.WARNING)
    return args, list(seeds)


def success_counts(method: str, tasks: str, seeds: list[int], alter: Callable[[Any, Any], None],
                   each: Callable[[Any, Any], None] | None = None) -> list[int]:
    """Successes per task of ``method`` with its controller altered by
    ``alter(controller, env)`` before each episode; ``each(record,
    controller)`` sees every episode's record. Prints each task's count."""
    counts = []
    for task in tasks.split(","):
        successes = 0
        for seed in seeds:
            env = make(task)
            ctl = make_controller(method, env)
            alter(ctl, env)
            record = run_episode(env, ctl, seed)
            successes += record.success
            if each is not None:
                each(record, ctl)
        counts.append(successes)
        print(f"  {task}: {successes}/{len(seeds)}", flush=True)
    return counts


def override_rule(mpc: Any, eta0: float | None = None, nu0: float | None = None,
                  guard: str = "method") -> ForgettingOptions:
    """Gives an AdaptiveMPC another eta0 or nu0 (None: its own) and guard
    ("method": its own, "none": off, or a ratio), with a fresh estimator;
    returns the forgetting options in force."""
    options = dataclasses.replace(mpc.forgetting, eta0=mpc.forgetting.eta0 if eta0 is None else eta0,
                                  nu0=mpc.forgetting.nu0 if nu0 is None else nu0)
    mpc.forgetting, mpc.estimator = options, AdaptiveEstimator(mpc.dx, mpc.du, options)
    if guard != "method":
        mpc.guard = None if guard == "none" else float(guard)
    return options


def seen_contacts(record: Any) -> np.ndarray:
    """Per control step, whether the step the forgetting rule sees there was
    in contact (contacts[t] follows action t; act t + 1 sees that step)."""
    return np.r_[False, np.array(record.contacts[:-1], dtype=bool)]

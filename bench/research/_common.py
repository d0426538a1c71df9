"""What the research scripts share: the command line of a run on
development seeds, the project's variants (bench/research/variants.toml,
loaded beside the registry, so that every script takes their names), a
method's controller rebuilt with other options, and success counts of a
method whose controller a script alters."""
from __future__ import annotations

import argparse
import dataclasses
import logging
from collections.abc import Callable
from typing import Any

from pathlib import Path

import numpy as np
from adaptmpc.core import ForgettingOptions
from adaptmpc.envs import make
from adaptmpc.experiments.cli import _parse_seeds as parse_seeds
from adaptmpc.experiments.episodes import run_episode
from adaptmpc.experiments.evaluate import single_threaded
from adaptmpc.experiments.methods import TaskAdaptiveMPC, make_controller, method
from adaptmpc.experiments.variants import use_variants

ALL_TASKS = "insert-cylinder,insert-cross,stack-cylinder,stack-square"
VARIANTS = Path(__file__).with_name("variants.toml")
use_variants(VARIANTS)


def dev_parser(doc: str | None, *, method: str = "adapt-nn2-honest-along-plan", tasks: str = ALL_TASKS,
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


def success_counts(method: str, tasks: str, seeds: list[int], alter: Callable[[Any, Any], Any],
                   each: Callable[[Any, Any], None] | None = None) -> list[int]:
    """Successes per task of ``method`` with its controller altered by
    ``alter(controller, env)`` before each episode (which may return a
    controller to use instead); ``each(record, controller)`` sees every
    episode's record. Prints each task's count."""
    counts = []
    for task in tasks.split(","):
        successes = 0
        for seed in seeds:
            env = make(task)
            ctl = make_controller(method, env)
            ctl = alter(ctl, env) or ctl
            record = run_episode(env, ctl, seed)
            successes += record.success
            if each is not None:
                each(record, ctl)
        counts.append(successes)
        print(f"  {task}: {successes}/{len(seeds)}", flush=True)
    return counts


def with_rule(name: str, env: Any, eta0: float | None = None, nu0: float | None = None,
              guard: str = "method") -> TaskAdaptiveMPC:
    """The controller of method ``name`` for ``env`` with another eta0 or
    nu0 (None: its own) and guard ("method": its own, "none": off, or a
    ratio): a variant as a value, ``dataclasses.replace`` of its options."""
    spec = method(name)
    assert spec.options is not None, f"{name} is not an adaptive method"
    forgetting: ForgettingOptions = dataclasses.replace(
        spec.options.forgetting, eta0=spec.options.forgetting.eta0 if eta0 is None else eta0,
        nu0=spec.options.forgetting.nu0 if nu0 is None else nu0)
    options = dataclasses.replace(spec.options, forgetting=forgetting)
    if guard != "method":
        options = dataclasses.replace(options, guard=None if guard == "none" else float(guard))
    base = make_controller(spec, env)
    assert isinstance(base, TaskAdaptiveMPC)
    return TaskAdaptiveMPC(env, base.mpc.prior, options)


def seen_contacts(record: Any) -> np.ndarray:
    """Per control step, whether the step the forgetting rule sees there was
    in contact (contacts[t] follows action t; act t + 1 sees that step)."""
    return np.r_[False, np.array(record.contacts[:-1], dtype=bool)]

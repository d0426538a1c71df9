"""The ``adaptmpc`` command line."""

from __future__ import annotations

import argparse
from typing import Sequence


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="adaptmpc", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="run the demonstration")
    demo.add_argument("--seed", type=int, default=0)
    demo.add_argument("--steps", type=int, default=60)
    args = parser.parse_args(argv)
    if args.command == "demo":
        from adaptmpc.demo import run_core_demo

        run_core_demo(steps=args.steps, seed=args.seed)
    return 0

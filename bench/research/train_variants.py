"""Trains network-prior variants on one hold-one-out split of DATA and prints
the prior-quality report of each on the held-out task and on free motion of
REPORT (episodes never trained on).

    python bench/research/train_variants.py DATA REPORT --exclude stack-square
        --variant name:arch=nn2,hidden=60x40,activation=relu,schedule=constant,lr=2e-3,epochs=300 ...
"""
from __future__ import annotations

import argparse
import logging
import sys
import time
from pathlib import Path

import numpy as np
import torch

from adaptmpc.data import TransitionDataset
from adaptmpc.experiments.prior_report import arm_truth, assess, render
from adaptmpc.experiments.training import train_prior
from adaptmpc.priors.network import NetworkPrior


def parse(spec: str) -> tuple[str, dict[str, object]]:
    name, _, rest = spec.partition(":")
    opts: dict[str, object] = {}
    for kv in filter(None, rest.split(",")):
        k, v = kv.split("=")
        if k == "hidden":
            opts[k] = tuple(int(h) for h in v.split("x"))
        elif k in ("lr", "weight_decay", "time_limit"):
            opts[k] = float(v)
        elif k in ("epochs", "patience", "batch_size"):
            opts["max_epochs" if k == "epochs" else k] = int(v)
        else:
            opts[k] = v
    return name, opts


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("data")
    ap.add_argument("report")
    ap.add_argument("--exclude", default="stack-square")
    ap.add_argument("--variant", action="append", required=True)
    ap.add_argument("--out", default="runs/variants")
    ap.add_argument("--jacobians", type=int, default=100)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    logging.disable(logging.WARNING)
    torch.set_num_threads(args.threads)
    data = TransitionDataset.load(Path(args.data))
    report = TransitionDataset.load(Path(args.report))
    rows = []
    for spec in args.variant:
        name, opts = parse(spec)
        arch = str(opts.pop("arch", "nn2"))
        t0 = time.time()
        path = train_prior(data, arch, args.exclude, Path(args.out) / name, progress=False, **opts)
        prior = NetworkPrior(path)
        secs = time.time() - t0
        for where in (args.exclude, "free"):
            d = report.select(report.task == where)
            q = assess(prior, d, truth=arm_truth(d), jacobian_tuples=args.jacobians, max_tuples=2000)
            rows.append((f"{name} ({secs:.0f} s, {prior.manifest['epochs']} ep.)", where, q))
        print(render(rows[-2:]), flush=True)
    print(render(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())

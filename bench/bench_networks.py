"""Benchmark of the network priors.

1. ``linearize`` of the shipped TorchScript network #2 (next state and its
   Jacobian in closed form) against ``torch.func.jacrev`` of the same
   network's forward, median time per call over the same inputs, one thread.
2. Successes k/25 per task of nn2-only, adapt-nn1 and adapt-nn2 (the shipped
   priors, each trained without its task) beside the oracle. Episodes go to
   OUT/episodes.jsonl as they finish (resumable).

    python bench/bench_networks.py [--trials 25] [--workers 2] [--out bench/results/networks] [--priors DIR]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

from adaptmpc.envs import TASKS
from adaptmpc.experiments.evaluate import evaluate
from adaptmpc.experiments.records import tally
from adaptmpc.experiments.table import format_successes
from adaptmpc.priors.dynamics_net import DynamicsNet
from adaptmpc.priors.serialization import load_network, shipped_prior

METHODS = ("oracle", "nn2-only", "adapt-nn1", "adapt-nn2")


def time_calls(fn, inputs, repeats: int) -> float:
    for args in inputs[:50]:
        fn(*args)
    times = []
    for i in range(repeats):
        args = inputs[i % len(inputs)]
        t = time.perf_counter()
        fn(*args)
        times.append(time.perf_counter() - t)
    return float(np.median(times))


def bench_linearize(priors: Path | None, repeats: int = 2000) -> dict[str, float]:
    torch.set_num_threads(1)
    path = shipped_prior("nn2", "insert-cylinder", priors)
    scripted, meta = load_network(path)
    net = DynamicsNet(meta["dx"], meta["du"], True, scripted.pos_index.tolist(), scripted.vel_index.tolist(),
                      dt=meta["dt"]).double()
    net.load_state_dict(scripted.state_dict(), strict=False)
    net.c = float(scripted.c)
    net.rebuild_integration()
    net.eval()
    rng = np.random.default_rng(0)
    mean = scripted.tuple_mean.numpy()
    inputs = []
    for _ in range(64):
        x = torch.from_numpy(mean[:32] + 0.05 * rng.normal(size=32))
        u = torch.from_numpy(rng.normal(size=7))
        inputs.append((x - 0.01, u, x, u))

    def closed_form(xp, up, x, u):
        with torch.inference_mode():
            return scripted.linearize(xp, up, x, u)

    def jacrev(xp, up, x, u):
        head = torch.cat([xp, up])
        return torch.func.jacrev(lambda xu: net(torch.cat([head, xu])[None])[0])(torch.cat([x, u]))

    # the two agree (a check, not a timing)
    f, J = closed_form(*inputs[0])
    assert torch.allclose(J, jacrev(*inputs[0]), atol=1e-9)
    t_closed = time_calls(closed_form, inputs, repeats)
    t_jacrev = time_calls(jacrev, inputs, max(200, repeats // 10))
    print(f"linearize (TorchScript, closed form): median {t_closed * 1e6:.0f} us per call")
    print(f"torch.func.jacrev of the same network: median {t_jacrev * 1e6:.0f} us per call "
          f"({t_jacrev / t_closed:.0f}x slower)")
    return {"linearize_us": t_closed * 1e6, "jacrev_us": t_jacrev * 1e6}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--trials", type=int, default=25)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--priors", type=Path, default=None, help="folder of network priors (default: shipped)")
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "networks")
    parser.add_argument("--skip-episodes", action="store_true", help="only time linearize")
    args = parser.parse_args()
    timing = bench_linearize(args.priors)
    if args.skip_episodes:
        return 0
    torch.set_num_threads(1)  # one thread per worker process
    start = time.perf_counter()
    seeds = list(range(args.seed, args.seed + args.trials))
    list(evaluate(TASKS, METHODS, seeds, args.out, workers=args.workers, priors=args.priors))
    records = [json.loads(line) for line in (args.out / "episodes.jsonl").read_text().splitlines()]
    records = [r for r in records if r["seed"] in seeds and r["method"] in METHODS]
    print(f"{args.trials} trials per task (seeds {seeds[0]}..{seeds[-1]}), {time.perf_counter() - start:.0f} s wall")
    for method in METHODS[1:]:
        recs = [r for r in records if r["method"] == method]
        step = np.median([r["step_time_mean"] for r in recs]) * 1e3
        pri = np.median(np.concatenate([r["diagnostics"]["prior_s"] for r in recs])) * 1e3
        print(f"  {method:10s} control step {step:.3f} ms (prior {pri:.3f} ms) = {50.0 / step:.0f}x real time at 20 Hz")
    counts = tally(records)
    print(format_successes(counts, METHODS, width=12))
    (args.out / "summary.json").write_text(json.dumps({
        "seeds": seeds, "timing": timing,
        "successes": {t: {m: counts.get(m, {}).get(t, [0, 0]) for m in METHODS} for t in TASKS},
    }, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())

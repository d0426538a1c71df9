"""Compares two sets of episode records of the same (task, method, seed)
episodes, e.g. before and after a change that must not alter behaviour.

    python bench/compare_records.py BEFORE/episodes.jsonl AFTER/episodes.jsonl [--tol 1e-9]

For every episode present in both files it compares the outcome (success,
first-success step), the final distance, the per-step distances and applied
torques, and the adaptive controllers' per-step beta, N, rho and prediction
errors (timings are ignored). It prints one row per method (episodes
compared, how many differ, the largest differences) and exits with status 1
when any episode differs by more than ``--tol`` or its outcome differs.

Methods are compared by id: an old id (of the registry, or of the variants
given with ``--variants FILE``) on either side names the method it became.
The records are produced by the same command on both sides, for example

    OLD_PYTHON -m adaptmpc table --methods oracle,adapt-linear --seeds 100-102 --data data --out runs/before
    .venv/bin/python -m adaptmpc table --methods oracle,adapt-linear --seeds 100-102 --data data --out runs/after
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

# Per-step diagnostics that are arithmetic, not timing.
DIAGNOSTICS = ("beta", "N", "rho", "err_emp", "err_prior")


def load(path: Path, renamed: dict[str, str]) -> dict[tuple[str, str, int], dict[str, Any]]:
    records = {}
    for line in path.read_text().splitlines():
        if line.strip():
            rec = json.loads(line)
            records[(rec["task"], renamed.get(rec["method"], rec["method"]), int(rec["seed"]))] = rec
    return records


def max_abs_diff(a: list[Any], b: list[Any]) -> float:
    """Largest |a_i - b_i| over nested lists of numbers (NaN equals NaN;
    lists of different lengths differ by inf)."""
    if len(a) != len(b):
        return math.inf
    worst = 0.0
    for x, y in zip(a, b):
        if isinstance(x, list):
            worst = max(worst, max_abs_diff(x, y))
        elif isinstance(x, (int, float)) and isinstance(y, (int, float)):
            if math.isnan(x) and math.isnan(y):
                continue
            d = abs(x - y)
            worst = max(worst, d if not math.isnan(d) else math.inf)
    return worst


def compare(before: dict[str, Any], after: dict[str, Any]) -> dict[str, float]:
    """The largest differences between two records of one episode."""
    diffs = {
        "outcome": float(before["success"] != after["success"]
                         or before["first_success_step"] != after["first_success_step"]),
        "final_distance": abs(before["final_distance"] - after["final_distance"]),
        "distances": max_abs_diff(before["distances"], after["distances"]),
        "actions": max_abs_diff(before["actions"], after["actions"]),
    }
    diag_b, diag_a = before.get("diagnostics") or {}, after.get("diagnostics") or {}
    diffs["diagnostics"] = max((max_abs_diff(diag_b[k], diag_a.get(k, [])) for k in DIAGNOSTICS if k in diag_b),
                               default=0.0)
    return diffs


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("before", type=Path)
    parser.add_argument("after", type=Path)
    parser.add_argument("--tol", type=float, default=1e-9, help="largest allowed difference of any compared number")
    parser.add_argument("--variants", type=Path, default=None, help="a variants file whose old ids to map")
    args = parser.parse_args()
    from adaptmpc.experiments.methods import aliases_of, known_methods
    from adaptmpc.experiments.variants import use_variants

    use_variants(args.variants)
    renamed = aliases_of(known_methods())
    before, after = load(args.before, renamed), load(args.after, renamed)
    common = sorted(set(before) & set(after))
    if not common:
        print("no episode is in both files")
        return 1
    rows: dict[str, list[dict[str, float]]] = defaultdict(list)
    for key in common:
        rows[key[1]].append(compare(before[key], after[key]))
    print(f"{len(common)} episodes in both files ({len(before)} before, {len(after)} after)")
    print(f"{'method':36s} {'episodes':>8s} {'differ':>7s} {'outcome':>8s} {'final dist.':>12s} {'distances':>10s} "
          f"{'actions':>10s} {'diagnostics':>12s}")
    failed = False
    for method, diffs in sorted(rows.items()):
        worst = {k: max(d[k] for d in diffs) for k in diffs[0]}
        differ = sum(1 for d in diffs if d["outcome"] or max(v for k, v in d.items() if k != "outcome") > args.tol)
        failed |= differ > 0
        print(f"{method:36s} {len(diffs):8d} {differ:7d} {int(sum(d['outcome'] for d in diffs)):8d} "
              f"{worst['final_distance']:12.2e} {worst['distances']:10.2e} {worst['actions']:10.2e} "
              f"{worst['diagnostics']:12.2e}")
    print("identical within tolerance" if not failed else f"DIFFERENT (tolerance {args.tol:g})")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())

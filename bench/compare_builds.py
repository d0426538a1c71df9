"""bench/bench_core.py for several builds of the core on one machine, in
alternating rounds (a shared machine's speed drifts by tens of per cent
over minutes, so back-to-back runs of one build then the other compare the
drift, not the builds), and one table: per routine, each build's median
over the rounds' medians, with its NumPy twin's ratio, and per build the
dense kernels' worst margin over Eigen.

    python bench/compare_builds.py --rounds 5 \\
        --build native=.venv/bin/python \\
        --build x86_64=/path/to/portable-venv/bin/python@x86_64 \\
        --build x86_64_v3=/path/to/portable-venv/bin/python@x86_64_v3

Each --build is LABEL=PYTHON[@VARIANT]: an interpreter with adaptmpc
installed and, for a portable install, the variant to load (ADAPTMPC_CORE).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def parse_build(text: str) -> tuple[str, str, str | None]:
    label, sep, rest = text.partition("=")
    if not sep or not label or not rest:
        raise argparse.ArgumentTypeError(f"--build must be LABEL=PYTHON[@VARIANT], got {text!r}")
    python, _, variant = rest.partition("@")
    return label, python, variant or None


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--build", type=parse_build, action="append", required=True)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--runs", type=int, default=500, help="bench_core's --runs")
    parser.add_argument("--ref-runs", type=int, default=50, help="bench_core's --ref-runs")
    args = parser.parse_args()

    results: dict[str, list[dict]] = {label: [] for label, _, _ in args.build}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.rounds):
            for label, python, variant in args.build:
                out = Path(tmp) / f"{label}-{r}"
                env = dict(os.environ)
                env.pop("ADAPTMPC_CORE", None)
                if variant:
                    env["ADAPTMPC_CORE"] = variant
                subprocess.run([python, str(HERE / "bench_core.py"), "--runs", str(args.runs), "--ref-runs",
                                str(args.ref_runs), "--out", str(out)], env=env, check=True, capture_output=True)
                (path,) = out.glob("core-*.json")
                results[label].append(json.loads(path.read_text()))
            print(f"round {r + 1} of {args.rounds} done", file=sys.stderr)

    first = next(iter(results.values()))[0]
    print(f"{first['cpu']}, one core; medians over {args.rounds} alternating rounds of bench_core.py "
          f"(--runs {args.runs})")
    for label, runs in results.items():
        b = runs[0]["build"]
        print(f"  {label}: variant {b['variant']} ({b['target_flags'] or 'default flags'}), "
              f"{b['vector_lanes']}-double vectors, {b['compiler']}")
    routines = [row["routine"] for row in first["rows"]]
    labels = list(results)
    print(f"\n{'routine':40s} " + " ".join(f"{label:>22s}" for label in labels))
    for i, name in enumerate(routines):
        cells = []
        for label in labels:
            cpp = np.median([run["rows"][i]["cpp_median_us"] for run in results[label]])
            twin = np.median([run["rows"][i]["numpy_median_us"] for run in results[label]])
            cells.append(f"{cpp:9.1f} us ({twin / cpp:5.1f}x)")
        print(f"{name:40s} " + " ".join(f"{c:>22s}" for c in cells))
    print("(in brackets: the NumPy twin's time over the C++ one, same run)")
    if len(labels) > 1:
        base = labels[0]
        for label in labels[1:]:
            ratios = [np.median([run["rows"][i]["cpp_median_us"] for run in results[label]])
                      / np.median([run["rows"][i]["cpp_median_us"] for run in results[base]])
                      for i in range(len(routines))]
            print(f"{label} against {base}: " + ", ".join(f"{n.strip()} {q:.2f}x" for n, q in zip(routines, ratios)))
    print("\ndense kernels: the smallest Eigen/ours ratio over the operations (> 1: every kernel beats Eigen)")
    for label in labels:
        worst = min(np.median([run["kernels"][k]["eigen_ns"] / run["kernels"][k]["ours_ns"] for run in results[label]])
                    for k in range(len(results[label][0]["kernels"])))
        print(f"  {label}: {worst:.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())

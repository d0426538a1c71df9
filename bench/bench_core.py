"""Benchmarks of the C++ core at the paper's sizes (T = 15, dX = 32, dU = 7),
each beside its NumPy reference twin measured in the same run on the same
inputs, and the core's dense kernels beside Eigen's own routines for the
same operations. Prints the CPU, the core variant loaded and the
instruction sets it was built for and uses, a table of medians, and writes
JSON to bench/results/.

    python bench/bench_core.py [--runs 500] [--ref-runs 200]

A portable install holds several variants; ADAPTMPC_CORE picks one, so that
each is measured on one machine (ADAPTMPC_CORE=x86_64 python bench/bench_core.py).
The targets are those of a control step at 20 Hz with room to spare on an
AVX2 CPU: lqr_backward 120 us, ILQR.solve (5 iterations) 600 us, the
estimator step 30 us.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # one core, for both sides
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from adaptmpc import __version__, _core, _reference as ref  # noqa: E402
from adaptmpc.build import build_info  # noqa: E402
from adaptmpc.core import (  # noqa: E402
    ILQR,
    AdaptiveEstimator,
    EndEffectorCost,
    ForgettingOptions,
    OnlineNIW,
    adapt_forgetting,
    condition_gaussian,
    lqr_backward,
    niw_map,
)

T, DX, DU = 15, 32, 7
N = DX + DU
POINTS = [14, 17, 20]


def timings_us(fn, runs: int, warmup: int = 20) -> np.ndarray:
    for _ in range(warmup):
        fn()
    times = np.empty(runs)
    for i in range(runs):
        start = time.perf_counter()
        fn()
        times[i] = time.perf_counter() - start
    return times * 1e6


def lqr_case(rng):
    F = rng.normal(size=(T, DX, N)) * 0.5 / np.sqrt(N)
    f = rng.normal(size=(T, DX))
    A = rng.normal(size=(T, N, N))
    C = A @ np.swapaxes(A, 1, 2) / N + 0.1 * np.eye(N)
    c = rng.normal(size=(T, N))
    return F, f, C, c


def arm_like_dynamics(rng, dt=0.05):
    """A local linear model with the arm's state layout: joint angles q (7),
    velocities (7), three points p = J q (9) and their velocities (9), under
    torques through a random positive-definite inverse inertia, integrated
    semi-implicitly as in the simulator."""
    J = rng.normal(size=(9, 7)) * 0.3
    M = rng.normal(size=(7, 7))
    Minv = np.linalg.inv(M @ M.T / 7 + np.eye(7))
    A = np.zeros((DX, DX))
    B = np.zeros((DX, DU))
    A[:7, :7] = np.eye(7)
    A[:7, 7:14] = dt * np.eye(7)
    A[7:14, 7:14] = np.eye(7) * (1 - 0.5 * dt)  # joint damping
    B[7:14] = dt * Minv
    B[:7] = dt * B[7:14]
    A[14:23, 14:23] = np.eye(9)
    A[14:23] += J @ (A[:7] - np.eye(7, DX))  # p' = p + J (q' - q)
    B[14:23] = J @ B[:7]
    A[23:32] = J @ A[7:14] / 1.0  # point velocities = J q'
    B[23:32] = J @ B[7:14]
    F = np.repeat(np.hstack([A, B])[None], T, axis=0)
    return F, np.zeros((T, DX)), J


def mpc_case(rng):
    """A warm-started MPC solve on an arm-like local model: the converged plan
    of the previous control step, shifted by one, from the state it predicted
    plus a small disturbance, with torque limits."""
    F, f, J = arm_like_dynamics(rng)
    q0 = rng.normal(size=7) * 0.3
    x0 = np.zeros(DX)
    x0[:7] = q0
    x0[14:23] = J @ q0
    targets = (J @ (q0 + rng.normal(size=7) * 0.3)).reshape(3, 3)  # reachable, ~10 cm away
    R = 1e-3 * np.eye(DU)
    Q = np.diag(np.r_[np.zeros(7), 1e-3 * np.ones(7), np.zeros(9), 1e-3 * np.ones(9)])
    kw = dict(w=1.0, v=0.01, alpha=1e-5, Q=Q, terminal_weight=1.0)
    cost = EndEffectorCost(DX, DU, POINTS, targets, R, **kw)
    twin = ref.EndEffectorCost(DX, DU, POINTS, targets, R, **kw)
    limits = dict(u_min=-2.0 * np.ones(DU), u_max=2.0 * np.ones(DU))
    first = ILQR(T, DX, DU, gamma=0.95, max_iter=200, **limits).solve(x0, F, f, cost)
    x1 = first.x[1] + 1e-3 * rng.normal(size=DX)
    warm = np.vstack([first.u[1:], first.u[-1:]])
    return x1, F, f, cost, twin, warm, limits


def estimator_case(rng):
    d = 2 * DX + DU
    M = rng.normal(size=(d, d))
    S = M @ M.T / d + np.eye(d)
    mean = rng.normal(size=d)
    Phi = S * 1.5
    mu0 = mean + 0.1 * rng.normal(size=d)
    p = rng.normal(size=d)
    return d, S, mean, Phi, mu0, p


def git_commit() -> str:
    try:
        return subprocess.check_output(["git", "rev-parse", "--short", "HEAD"], text=True, stderr=subprocess.DEVNULL).strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=500, help="timed runs of each C++ routine")
    parser.add_argument("--ref-runs", type=int, default=200, help="timed runs of each NumPy twin")
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "results")
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})  # one core

    rng = np.random.default_rng(0)
    rows = []

    F, f, C, c = lqr_case(rng)
    rows.append((
        "lqr_backward",
        timings_us(lambda: lqr_backward(F, f, C, c, gamma=0.95), args.runs),
        timings_us(lambda: ref.lqr_backward(F, f, C, c, 0.95), args.ref_runs),
        120.0,
    ))

    x1, Fd, fd, cost, twin, warm, limits = mpc_case(rng)
    solver = ILQR(T, DX, DU, gamma=0.95, max_iter=5, **limits)
    res = solver.solve(x1, Fd, fd, cost, warm)
    twin_res = ref.ilqr(x1, Fd, fd, twin, warm, gamma=0.95, max_iter=5, **limits)
    assert np.allclose(res.u, twin_res.u, atol=1e-8), "C++ and NumPy iLQR disagree"
    rows.append((
        f"ILQR.solve, warm start ({res.iterations} it.)",
        timings_us(lambda: solver.solve(x1, Fd, fd, cost, warm), args.runs),
        timings_us(lambda: ref.ilqr(x1, Fd, fd, twin, warm, gamma=0.95, max_iter=5, **limits), max(20, args.ref_runs // 10)),
        600.0,
    ))
    one = ILQR(T, DX, DU, gamma=0.95, max_iter=1, **limits)
    rows.append((
        "  one iteration of the same",
        timings_us(lambda: one.solve(x1, Fd, fd, cost, warm), args.runs),
        timings_us(lambda: ref.ilqr(x1, Fd, fd, twin, warm, gamma=0.95, max_iter=1, **limits), max(20, args.ref_runs // 10)),
        None,
    ))

    d, S, mean, Phi, mu0, p = estimator_case(rng)
    options = ForgettingOptions()
    est = OnlineNIW.from_gaussian(mean, S)
    twin_est = ref.OnlineNIW(d)
    twin_est.reset(mean, S + np.outer(mean, mean))

    def estimator_calls():
        # The estimator step as the controller made it before AdaptiveEstimator:
        # separate calls, each copying its arrays across the binding.
        est.update(p, 0.95)
        mu_hat, S_hat = est.mean, est.cov
        fr = adapt_forgetting(mu_hat, S_hat, mu0, Phi, 1.0, p[:N], p[N:], options)
        mu, Sigma = niw_map(mu_hat, S_hat, fr.N, Phi, mu0, 1.0, 1.0)
        return condition_gaussian(mu, Sigma, N)

    def estimator_step_ref():
        twin_est.update(p, 0.95)
        mu_hat, S_hat = twin_est.mean, twin_est.cov
        fr = ref.adapt_forgetting(mu_hat, S_hat, mu0, Phi, 1.0, p[:N], p[N:], options)
        mu, Sigma = ref.niw_map(mu_hat, S_hat, fr[1], Phi, mu0, 1.0, 1.0)
        return ref.condition_gaussian(mu, Sigma, N)

    rows.append((
        "estimator step, separate calls",
        timings_us(estimator_calls, args.runs),
        timings_us(estimator_step_ref, args.ref_runs),
        None,
    ))

    fused = AdaptiveEstimator(DX, DU, options)
    fused.reset(mean, S)
    rows.append((
        "AdaptiveEstimator.step (one call)",
        timings_us(lambda: fused.step(p, Phi, mu0, 1.0, 1.0), args.runs),
        timings_us(estimator_step_ref, args.ref_runs),
        30.0,
    ))
    # A prior whose [x; u] block changes at every step (a mixture) gets no
    # reuse of its factor in the forgetting rule.
    Phis = [Phi * (1.0 + 1e-3 * k) for k in range(8)]
    count = iter(range(10**9))
    rows.append((
        "  same, prior changing every step",
        timings_us(lambda: fused.step(p, Phis[next(count) % 8], mu0, 1.0, 1.0), args.runs),
        timings_us(estimator_step_ref, args.ref_runs),
        30.0,
    ))

    info = build_info()
    print(f"adaptmpc {__version__} ({git_commit()}), {cpu_name()}, one core, T={T} dX={DX} dU={DU}")
    print(info.summary())
    print(f"built for: {', '.join(info.target_features) or 'the baseline'}; this CPU has: "
          f"{', '.join(info.cpu_features) or 'none of the x86 extensions checked'}")
    print("medians (10th percentiles in brackets: the shared machine is noisy)")
    print(f"{'routine':40s} {'C++':>18s} {'NumPy twin':>20s} {'ratio':>7s} {'target':>9s}")
    summary = []
    for name, cpp, npy, target in rows:
        c_med, c_p10 = float(np.median(cpp)), float(np.percentile(cpp, 10))
        n_med, n_p10 = float(np.median(npy)), float(np.percentile(npy, 10))
        flag = "" if target is None or c_med <= target else "  over target"
        aim = "" if target is None else f"{target:6.0f} us"
        print(f"{name:40s} {c_med:8.1f} ({c_p10:6.1f}) us {n_med:9.1f} ({n_p10:7.1f}) us {n_med / c_med:6.1f}x {aim:>9s}{flag}")
        summary.append({"routine": name, "cpp_median_us": c_med, "cpp_p10_us": c_p10, "numpy_median_us": n_med,
                        "numpy_p10_us": n_p10, "ratio": n_med / c_med, "target_us": target,
                        "runs_cpp": int(cpp.size), "runs_numpy": int(npy.size)})

    kernels = _core._kernel_timings(max(200, args.runs * 4))
    print("\nthe core's dense kernels against Eigen's routine for the same operation (medians)")
    print(f"{'operation':42s} {'ours':>9s} {'Eigen':>9s} {'Eigen/ours':>10s}  where")
    kernel_rows = []
    for name, where, ours, eigen in kernels:
        print(f"{name:42s} {ours / 1e3:6.2f} us {eigen / 1e3:6.2f} us {eigen / ours:9.2f}x  {where}")
        kernel_rows.append({"operation": name, "where": where, "ours_ns": ours, "eigen_ns": eigen})

    args.out.mkdir(parents=True, exist_ok=True)
    stamp = time.strftime("%Y%m%d-%H%M%S")
    path = args.out / f"core-{info.variant}-{stamp}.json"
    path.write_text(json.dumps({
        "version": __version__,
        "commit": git_commit(),
        "cpu": cpu_name(),
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "build": dataclasses.asdict(info),
        "sizes": {"T": T, "dX": DX, "dU": DU},
        "rows": summary,
        "kernels": kernel_rows,
    }, indent=2))
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

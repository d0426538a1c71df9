"""This core's LQR backward pass beside crocoddyl's DDP backward pass on the
same problem, in one run.

    pip install 'adaptmpc[bench]'      # crocoddyl, from PyPI
    python bench/peer_crocoddyl.py [--runs 2000] [--rounds 10] [--seed 0]

The problem: one random time-varying LQR with the controller's sizes
(T = 15, nx = 32, nu = 7): dynamics x' = A_t x + B_t u + f_t and stage costs
1/2 [x; u]^T C_t [x; u] + c_t^T [x; u] with C_t positive definite, no
terminal cost, no discount (crocoddyl has none). crocoddyl gets it as one
ActionModelLQR per step in a ShootingProblem; its SolverDDP is given a
candidate (the zero trajectory), its derivatives are computed once, and
``backwardPass()`` alone is timed. Ours is ``adaptmpc.core.lqr_backward`` (the
public call, with its argument checks and output arrays) on the same
matrices, and the raw binding beside it. Both run with no regularisation,
and their feedback gains are compared first (crocoddyl's u = u_ref - K dx,
ours u = K x + k: K_croc = -K_ours), so the two solve the same problem.
The runs alternate between the two, one core, and each side's median is
printed with the ratio.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from adaptmpc import _core  # noqa: E402
from adaptmpc.build import build_info  # noqa: E402
from adaptmpc.core import lqr_backward  # noqa: E402

T, NX, NU = 15, 32, 7


def random_problem(seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """F (T, nx, nx+nu), f (T, nx), C (T, n, n) positive definite, c (T, n)."""
    rng = np.random.default_rng(seed)
    n = NX + NU
    F = rng.normal(size=(T, NX, n)) * 0.5 / np.sqrt(n)
    F[:, :, :NX] += np.eye(NX)  # a stable-ish system near the identity, as a local model of a robot is
    f = rng.normal(size=(T, NX)) * 0.1
    M = rng.normal(size=(T, n, n))
    C = M @ np.swapaxes(M, 1, 2) / n + 0.1 * np.eye(n)
    c = rng.normal(size=(T, n))
    return F, f, C, c


def crocoddyl_solver(F: np.ndarray, f: np.ndarray, C: np.ndarray, c: np.ndarray):  # type: ignore[no-untyped-def]
    import crocoddyl

    models = []
    for t in range(T):
        A, B = F[t, :, :NX], F[t, :, NX:]
        Q, N, R = C[t, :NX, :NX], C[t, :NX, NX:], C[t, NX:, NX:]
        models.append(crocoddyl.ActionModelLQR(A, B, Q, R, N, f[t], c[t, :NX], c[t, NX:]))
    zero = np.zeros
    terminal = crocoddyl.ActionModelLQR(np.eye(NX), zero((NX, NU)), zero((NX, NX)), zero((NU, NU)), zero((NX, NU)),
                                        zero(NX), zero(NX), zero(NU))
    problem = crocoddyl.ShootingProblem(zero(NX), models, terminal)
    solver = crocoddyl.SolverDDP(problem)
    solver.preg = 0.0  # no regularisation of Quu or Vxx, as ours below
    solver.dreg = 0.0
    xs = [zero(NX) for _ in range(T + 1)]
    us = [zero(NU) for _ in range(T)]
    solver.setCandidate(xs, us, False)
    solver.calcDiff()
    return solver, crocoddyl.__version__


def median_us(fn, runs: int) -> float:  # type: ignore[no-untyped-def]
    times = np.empty(runs)
    for i in range(runs):
        start = time.perf_counter()
        fn()
        times[i] = time.perf_counter() - start
    return float(np.median(times)) * 1e6


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=2000, help="timed calls per side per round")
    parser.add_argument("--rounds", type=int, default=10, help="alternating rounds")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    try:
        import crocoddyl  # noqa: F401
    except ImportError:
        print("bench/peer_crocoddyl.py needs crocoddyl: pip install 'adaptmpc[bench]'", file=sys.stderr)
        return 2
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})

    F, f, C, c = random_problem(args.seed)
    solver, version = crocoddyl_solver(F, f, C, c)
    solver.backwardPass()
    ours = lqr_backward(F, f, C, c, gamma=1.0)
    K_croc = np.stack([np.asarray(K) for K in solver.K])
    K_err = float(np.max(np.abs(K_croc + ours.K)) / max(1.0, float(np.max(np.abs(ours.K)))))
    Vxx_err = float(np.max(np.abs(np.stack([np.asarray(V) for V in solver.Vxx[:T]]) - ours.Vxx))
                    / max(1.0, float(np.max(np.abs(ours.Vxx)))))
    print(f"adaptmpc {_core.__version__}: {build_info().summary()}")
    print(f"crocoddyl {version}, SolverDDP.backwardPass; T={T} nx={NX} nu={NU}, time-varying, seed {args.seed}")
    print(f"same problem: feedback gains agree to {K_err:.1e}, value Hessians to {Vxx_err:.1e} (relative)")
    if not (K_err < 1e-8 and Vxx_err < 1e-8):
        print("the two disagree: not the same problem", file=sys.stderr)
        return 1

    def raw() -> None:
        _core.lqr_backward(F, f, C, c, 1.0, 0.0)

    for fn in (solver.backwardPass, lambda: lqr_backward(F, f, C, c, gamma=1.0), raw):  # warm-up
        for _ in range(50):
            fn()
    croc, mine, bare = [], [], []
    for _ in range(args.rounds):
        croc.append(median_us(solver.backwardPass, args.runs))
        mine.append(median_us(lambda: lqr_backward(F, f, C, c, gamma=1.0), args.runs))
        bare.append(median_us(raw, args.runs))
    m_croc, m_mine, m_bare = float(np.median(croc)), float(np.median(mine)), float(np.median(bare))
    print(f"medians over {args.rounds} alternating rounds of {args.runs} calls (range of the round medians):")
    print(f"  crocoddyl SolverDDP.backwardPass   {m_croc:8.1f} us  ({min(croc):.1f}-{max(croc):.1f})")
    print(f"  adaptmpc.core.lqr_backward         {m_mine:8.1f} us  ({min(mine):.1f}-{max(mine):.1f})")
    print(f"  adaptmpc._core.lqr_backward (raw)  {m_bare:8.1f} us  ({min(bare):.1f}-{max(bare):.1f})")
    print(f"ours is {m_croc / m_mine:.2f}x faster than crocoddyl's backward pass ({m_croc / m_bare:.2f}x the raw call)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Do two builds of the core compute the same estimator steps and plans, on
the inputs of recorded episodes? For a change of the kernels (or of the
compiler, or of the target), which should change rounding only.

Two commands, run with two builds of the package (a second build can be
installed with ``pip install --target DIR`` and put first on PYTHONPATH):

    python bench/check_core_agreement.py record --out runs/core-steps.npz [--data data]
    OTHER_PYTHON bench/check_core_agreement.py replay runs/core-steps.npz

``record`` runs ours-adapt-nn2, ours-nn2-only and adapt-linear episodes on
development seeds (the network priors shipped; the linear prior fitted
hold-one-out to DATA) and stores, for every k-th control step, the
estimator's state before the step (mu_hat, D, beta, N), its inputs (the tuple
p and the prior's Phi, mu0, m, n0) and what it returned (Fxu, fc, the noise
covariance, beta, N, rho), and the planner's problem (the state, the stacks
of models, the warm start, the cost) with the plan it returned (u, K).

``replay`` starts an estimator of its own build from each recorded state,
steps it on the recorded inputs, solves each recorded planning problem with
its own iLQR, and prints the largest relative differences against the
recording, per method. The estimator must agree to 1e-10; the planner,
whose line search and active set switch at thresholds, to 1e-8.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

from adaptmpc import __file__ as package_file, core


def describe_build() -> str:
    try:
        from adaptmpc.build import build_info
    except ImportError:  # a build from before the core's variants
        return f"the build at {package_file} (before adaptmpc.build)"
    return build_info().summary()


METHODS = ("ours-adapt-nn2", "ours-nn2-only", "adapt-linear")
ORDERS = ("paper", "predict-first")


def record(data: Path, out: Path, seeds: list[int], every: int) -> int:
    from adaptmpc.envs import TASKS, make
    from adaptmpc.experiments.episodes import controller_seed
    from adaptmpc.experiments.methods import make_controller

    rows: dict[str, list[np.ndarray]] = {}

    def keep(**arrays: object) -> None:
        for k, v in arrays.items():
            rows.setdefault(k, []).append(np.asarray(v, dtype=float))

    class Recorder:
        """Stands in for an object, forwarding every attribute, and records
        every k-th call of one method."""

        def __init__(self, target: object, name: str, on_call) -> None:  # type: ignore[no-untyped-def]
            self._target, self._name, self._on_call, self._count = target, name, on_call, 0

        def __getattr__(self, attr: str) -> object:
            value = getattr(self._target, attr)
            if attr != self._name:
                return value

            def call(*args):  # type: ignore[no-untyped-def]
                self._count += 1
                return self._on_call(value, args, self._count % every == 0)

            return call

    for method in METHODS:
        for task in TASKS:
            env = make(task)
            controller = make_controller(method, env, data)
            mpc = controller.mpc
            est, solver = mpc.estimator, mpc.planner.solver
            o = mpc.forgetting
            options = [o.eta0, o.nu0, *o.beta_bounds, *o.n_bounds, o.ridge, ORDERS.index(o.order)]

            def step(fn, args, record, est=est, method=method, options=options):  # type: ignore[no-untyped-def]
                p, Phi, mu0, m, n0 = args
                state = (est.mean, est.second_moment, est.beta, est.N)
                out = fn(*args)
                if record:
                    keep(method=METHODS.index(method), options=options, mean=state[0], D=state[1], beta=state[2],
                         N=state[3], p=p, Phi=Phi, mu0=mu0, m=m, n0=n0, Fxu=out.dynamics.Fxu, fc=out.dynamics.fc,
                         cov=out.dynamics.cov,
                         forgetting=[out.forgetting.beta, out.forgetting.N, out.forgetting.rho])
                return out

            def solve(fn, args, record, method=method, solver=solver):  # type: ignore[no-untyped-def]
                x, F, f, cost, u_init = args
                result = fn(*args)
                if record:
                    H = solver.horizon
                    Fs = np.broadcast_to(F, (H, *np.shape(F)[-2:])) if np.ndim(F) == 2 else F
                    fs = np.broadcast_to(f, (H, np.shape(f)[-1])) if np.ndim(f) == 1 else f
                    keep(plan_method=METHODS.index(method), plan_x=x, plan_F=Fs, plan_f=fs,
                         plan_targets=cost.targets, plan_R=cost.R, plan_Q=cost.Q, plan_points=cost.point_index,
                         plan_cost=[cost.w, cost.v, cost.alpha, cost.terminal_weight],
                         plan_solver=[solver.gamma, solver.max_iter], plan_limits=[solver.u_min, solver.u_max],
                         plan_u_init=u_init, plan_u=result.u, plan_K=result.K)
                return result

            mpc.estimator = Recorder(est, "step", step)
            mpc.planner.solver = Recorder(solver, "solve", solve)
            for seed in seeds:
                x, _ = env.reset(seed=seed)
                controller.reset(x, seed=controller_seed(env))
                truncated = False
                while not truncated:
                    x, _, _, truncated, _ = env.step(controller.act(x))
            env.close()
        count = sum(1 for m in rows.get("method", []) if int(m) == METHODS.index(method))
        plans = sum(1 for m in rows.get("plan_method", []) if int(m) == METHODS.index(method))
        print(f"{method}: {count} estimator steps and {plans} plans recorded")
    out.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(out, **{k: np.stack(v) for k, v in rows.items()})
    print(f"recorded with {describe_build()}")
    print(f"wrote {out}")
    return 0


def replay_step(r: dict[str, np.ndarray], i: int) -> tuple[np.ndarray, ...]:
    eta0, nu0, b_lo, b_hi, n_lo, n_hi, ridge, order = r["options"][i]
    options = core.ForgettingOptions(eta0=eta0, nu0=nu0, beta_bounds=(b_lo, b_hi), n_bounds=(n_lo, n_hi),
                                     ridge=ridge, order=ORDERS[int(order)])
    options = dataclasses.replace(options, beta_init=float(r["beta"][i]), n_init=float(r["N"][i]))
    dx = r["fc"].shape[1]
    est = core.AdaptiveEstimator(dx, r["p"].shape[1] - 2 * dx, options)
    est._impl.reset(r["mean"][i], r["D"][i])  # the recorded moments exactly
    out = est.step(r["p"][i], r["Phi"][i], r["mu0"][i], float(r["m"][i]), float(r["n0"][i]))
    f = out.forgetting
    return out.dynamics.Fxu, out.dynamics.fc, out.dynamics.cov, np.array([f.beta, f.N, f.rho])


def replay_plan(r: dict[str, np.ndarray], i: int) -> tuple[np.ndarray, np.ndarray]:
    H, dx, n = r["plan_F"][i].shape
    du = n - dx
    w, v, alpha, terminal = r["plan_cost"][i]
    cost = core.EndEffectorCost(dx, du, [int(k) for k in r["plan_points"][i]], r["plan_targets"][i], r["plan_R"][i],
                                w=w, v=v, alpha=alpha, Q=r["plan_Q"][i], terminal_weight=terminal)
    gamma, max_iter = r["plan_solver"][i]
    u_min, u_max = r["plan_limits"][i]
    solver = core.ILQR(H, dx, du, u_min=u_min, u_max=u_max, gamma=gamma, max_iter=int(max_iter))
    result = solver.solve(r["plan_x"][i], r["plan_F"][i], r["plan_f"][i], cost, r["plan_u_init"][i])
    return result.u, result.K


def relative(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / max(1.0, float(np.max(np.abs(b)))))


def replay(path: Path) -> int:
    with np.load(path) as z:
        r = {k: z[k] for k in z.files}
    print(f"replayed with {describe_build()}")
    names = ("Fxu", "fc", "noise cov", "beta, N, rho")
    worst = {m: np.zeros(len(names)) for m in METHODS}
    counts = dict.fromkeys(METHODS, 0)
    for i in range(len(r["p"])):
        method = METHODS[int(r["method"][i])]
        got = replay_step(r, i)
        want = (r["Fxu"][i], r["fc"][i], r["cov"][i], r["forgetting"][i])
        worst[method] = np.maximum(worst[method], [relative(g, w) for g, w in zip(got, want)])
        counts[method] += 1
    print(f"largest relative difference of AdaptiveEstimator.step against the recording, over {len(r['p'])} "
          "recorded steps (relative to max(1, the largest entry)):")
    print(f"{'method':14s} {'steps':>6s} " + " ".join(f"{n:>14s}" for n in names))
    for m in METHODS:
        print(f"{m:14s} {counts[m]:6d} " + " ".join(f"{v:14.2e}" for v in worst[m]))
    overall = max(float(w.max()) for w in worst.values())
    print(f"estimator, overall {overall:.2e}: {'within' if overall <= 1e-10 else 'BEYOND'} 1e-10")

    plan_worst = {m: np.zeros(2) for m in METHODS}
    plan_counts = dict.fromkeys(METHODS, 0)
    for i in range(len(r["plan_x"])):
        method = METHODS[int(r["plan_method"][i])]
        u, K = replay_plan(r, i)
        plan_worst[method] = np.maximum(plan_worst[method], [relative(u, r["plan_u"][i]), relative(K, r["plan_K"][i])])
        plan_counts[method] += 1
    print(f"\nlargest relative difference of ILQR.solve against the recording, over {len(r['plan_x'])} recorded "
          "planning problems:")
    print(f"{'method':14s} {'plans':>6s} {'planned u':>14s} {'gains K':>14s}")
    for m in METHODS:
        print(f"{m:14s} {plan_counts[m]:6d} " + " ".join(f"{v:14.2e}" for v in plan_worst[m]))
    plan_overall = max(float(w.max()) for w in plan_worst.values())
    # The plan is a piecewise-smooth function of its inputs (the line search's
    # accepted step and the box-QP's active set switch at thresholds), so
    # round-off is amplified near a switch: its tolerance is looser.
    print(f"planner, overall {plan_overall:.2e}: {'within' if plan_overall <= 1e-8 else 'BEYOND'} 1e-8")
    return 0 if overall <= 1e-10 and plan_overall <= 1e-8 else 1


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    rec = sub.add_parser("record")
    rec.add_argument("--data", type=Path, default=Path("data"))
    rec.add_argument("--out", type=Path, default=Path("runs/core-steps.npz"))
    rec.add_argument("--seeds", default="100,101", help="development seeds, comma-separated")
    rec.add_argument("--every", type=int, default=10, help="record every k-th step")
    rep = sub.add_parser("replay")
    rep.add_argument("path", type=Path)
    args = parser.parse_args()
    if args.command == "record":
        return record(args.data, args.out, [int(s) for s in args.seeds.split(",")], args.every)
    return replay(args.path)


if __name__ == "__main__":
    sys.exit(main())

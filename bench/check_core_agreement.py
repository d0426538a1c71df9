"""Do the estimator step (the C++ AdaptiveEstimator) and the planner (iLQR)
of this build agree with an earlier build's, on the inputs of recorded
episodes?

Two commands, run with two builds of the package:

    python bench/check_core_agreement.py record --data data --out runs/core-steps.npz
    OLD_PYTHON bench/check_core_agreement.py replay runs/core-steps.npz

``record`` (a build with ``adaptmpc.core.AdaptiveEstimator``) runs
adapt-linear, adapt-gmm, adapt-gp and adapt-nn2 episodes on development seeds
(each prior fitted hold-one-out to DATA, or shipped) and stores, for every
k-th control step, the estimator's state before the step (mu_hat, D, beta,
N), its inputs (the tuple p and the prior's Phi, mu0, m, n0) and what the
fused step returned (Fxu, fc, the noise covariance, beta, N, rho). It also
stores the prior's own model (``condition_gaussian(mu0, Phi / n0)``, what the
non-adaptive twins plan under), and the planner's problem of the same step
(the state, the local model, the warm start, the cost's targets) with the
plan it returned.

``replay`` (the build before AdaptiveEstimator: it has ``OnlineNIW.dynamics``
and the keyword form of ``adapt_forgetting``) starts from each recorded
state, runs the old sequence (update, mean/cov, adapt_forgetting, dynamics)
on the recorded inputs, solves the recorded planning problem with its own
iLQR (the model repeated over the horizon, as it took it), and prints the
largest relative differences against the recorded outputs, per method, over
all steps. The estimator must agree to 1e-10; the planner, whose line search
and active set switch at thresholds, to 1e-8.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from adaptmpc import core

METHODS = ("adapt-linear", "adapt-gmm", "adapt-gp", "adapt-nn2")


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
            est = mpc.estimator

            def step(fn, args, record, est=est, mpc=mpc, method=method):  # type: ignore[no-untyped-def]
                p, Phi, mu0, m, n0 = args
                state = (est.mean, est.second_moment, est.beta, est.N)
                out = fn(*args)
                if record:
                    prior_model = core.condition_gaussian(mu0, np.asarray(Phi) / n0, mpc.dx + mpc.du,
                                                          mpc.forgetting.ridge)
                    keep(method=METHODS.index(method), mean=state[0], D=state[1], beta=state[2], N=state[3],
                         p=p, Phi=Phi, mu0=mu0, m=m, n0=n0, Fxu=out.dynamics.Fxu, fc=out.dynamics.fc,
                         cov=out.dynamics.cov, beta_out=out.forgetting.beta, N_out=out.forgetting.N,
                         rho=out.forgetting.rho, prior_Fxu=prior_model.Fxu, prior_fc=prior_model.fc)
                return out

            def solve(fn, args, record, method=method):  # type: ignore[no-untyped-def]
                x, F, f, cost, u_init = args
                result = fn(*args)
                if record:
                    keep(plan_method=METHODS.index(method), plan_x=x, plan_F=F, plan_f=f, plan_targets=cost.targets,
                         plan_R=cost.R, plan_Q=cost.Q, plan_u_init=u_init, plan_u=result.u, plan_K=result.K)
                return result

            mpc.estimator = Recorder(est, "step", step)
            mpc.planner.solver = Recorder(mpc.planner.solver, "solve", solve)
            for seed in seeds:
                x, _ = env.reset(seed=seed)
                controller.reset(x, seed=controller_seed(env))
                truncated = False
                while not truncated:
                    x, _, _, truncated, _ = env.step(controller.act(x))
            env.close()
        print(f"{method}: {sum(1 for m in rows['method'] if int(m) == METHODS.index(method))} estimator steps and "
              f"{sum(1 for m in rows['plan_method'] if int(m) == METHODS.index(method))} plans recorded")
    out.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(out, **{k: np.stack(v) for k, v in rows.items()})
    print(f"wrote {out}")
    return 0


def old_step(r: dict[str, np.ndarray], i: int, options: dict[str, object]) -> tuple[np.ndarray, ...]:
    """The pre-AdaptiveEstimator sequence of calls, from the recorded state."""
    d = r["mean"].shape[1]
    n_in = r["Fxu"].shape[2]
    est = core.OnlineNIW(d)
    est.reset(r["mean"][i], r["D"][i])
    p = r["p"][i]
    est.update(p, float(r["beta"][i]))
    fr = core.adapt_forgetting(est.mean, est.cov, r["mu0"][i], r["Phi"][i], float(r["n0"][i]), p[:n_in], p[n_in:],
                               **options)
    Fxu, fc, cov = est.dynamics(r["Phi"][i], r["mu0"][i], float(r["m"][i]), float(r["n0"][i]), fr.N, n_in, 1e-6)
    prior = core.condition_gaussian(r["mu0"][i], r["Phi"][i] / float(r["n0"][i]), n_in, 1e-6)
    return Fxu, fc, cov, np.array([fr.beta, fr.N, fr.rho]), prior[0], prior[1]


def old_plan(r: dict[str, np.ndarray], i: int, solver: object) -> tuple[np.ndarray, np.ndarray]:
    """The recorded planning problem solved by this build's iLQR."""
    horizon = r["plan_u_init"].shape[1]
    points = [14, 17, 20]
    cost = core.EndEffectorCost(32, 7, points, r["plan_targets"][i], r["plan_R"][i], w=1.0, v=0.01, alpha=1e-5,
                                Q=r["plan_Q"][i])
    F = np.repeat(r["plan_F"][i][None], horizon, axis=0)
    f = np.repeat(r["plan_f"][i][None], horizon, axis=0)
    result = solver.solve(r["plan_x"][i], F, f, cost, r["plan_u_init"][i])  # type: ignore[attr-defined]
    return result.u, result.K


def relative(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / max(1.0, float(np.max(np.abs(b)))))


def replay(path: Path) -> int:
    if not hasattr(core.OnlineNIW, "dynamics"):
        raise SystemExit("replay needs the build before AdaptiveEstimator (OnlineNIW.dynamics)")
    options = dict(eta0=8.0, nu0=1.0, beta_bounds=(0.1, 0.99), n_bounds=(0.1, 1e4), ridge=1e-6)
    with np.load(path) as z:
        r = {k: z[k] for k in z.files}
    names = ("Fxu", "fc", "noise cov", "beta, N, rho", "prior's Fxu", "prior's fc")
    worst = {m: np.zeros(len(names)) for m in METHODS}
    counts = dict.fromkeys(METHODS, 0)
    for i in range(len(r["p"])):
        method = METHODS[int(r["method"][i])]
        got = old_step(r, i, options)
        want = (r["Fxu"][i], r["fc"][i], r["cov"][i], np.array([r["beta_out"][i], r["N_out"][i], r["rho"][i]]),
                r["prior_Fxu"][i], r["prior_fc"][i])
        worst[method] = np.maximum(worst[method], [relative(g, w) for g, w in zip(got, want)])
        counts[method] += 1
    print(f"largest relative difference, old call sequence against AdaptiveEstimator.step, over {len(r['p'])} "
          "recorded steps (relative to max(1, the largest entry)):")
    print(f"{'method':14s} {'steps':>6s} " + " ".join(f"{n:>14s}" for n in names))
    for m in METHODS:
        print(f"{m:14s} {counts[m]:6d} " + " ".join(f"{v:14.2e}" for v in worst[m]))
    overall = max(float(w.max()) for w in worst.values())
    print(f"estimator, overall {overall:.2e}: {'within' if overall <= 1e-10 else 'BEYOND'} 1e-10")

    limits = np.array([30.0, 30.0, 30.0, 30.0, 10.0, 10.0, 10.0])  # the arm's torque limits
    solver = core.ILQR(r["plan_u_init"].shape[1], 32, 7, u_min=-limits, u_max=limits, gamma=0.95, max_iter=3)
    plan_worst = {m: np.zeros(2) for m in METHODS}
    plan_counts = dict.fromkeys(METHODS, 0)
    for i in range(len(r["plan_x"])):
        method = METHODS[int(r["plan_method"][i])]
        u, K = old_plan(r, i, solver)
        plan_worst[method] = np.maximum(plan_worst[method], [relative(u, r["plan_u"][i]), relative(K, r["plan_K"][i])])
        plan_counts[method] += 1
    print(f"\nlargest relative difference, the old iLQR against this build's, over {len(r['plan_x'])} recorded "
          "planning problems (the same local model over the horizon, warm start, cost):")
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

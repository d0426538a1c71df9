"""The forgetting rule's inputs, step by step, for a method on development
seeds: the squared one-step errors of the prior, the empirical moments and
the model planned under at the previous step (the posterior, or the prior's
own model where the divergence guard acted), and their ratios to the
prior's (with RHO_GUARD, as the rule forms rho), in free motion, in contact
and at contact onsets; then the medians of the errors around the first
contact of each episode.

    python bench/research/prediction_errors.py --method adapt-nn2-honest-along-plan --seeds 100-103
    python bench/research/prediction_errors.py --eta0 8 --guard none   # the rule before 2026-12-15
"""
from __future__ import annotations

import sys

import numpy as np
from _common import dev_args, dev_parser, seen_contacts, with_rule
from adaptmpc.core import RHO_GUARD
from adaptmpc.envs import make
from adaptmpc.experiments.episodes import run_episode


def _episode(method: str, task: str, seed: int, eta0: float | None, guard: str) -> dict[str, np.ndarray]:
    env = make(task)
    ctl = with_rule(method, env, eta0, None, guard)
    mpc = ctl.mpc
    post: list[float] = []
    act = mpc.act

    def probed(x: np.ndarray) -> np.ndarray:  # the previous step's model predicts x before the step sees it
        if mpc.model is not None and mpc.x_prev is not None:
            xu = np.concatenate([mpc.x_prev, mpc.u_prev])
            post.append(float(np.sum((mpc.model.Fxu @ xu + mpc.model.fc - x) ** 2)))
        else:
            post.append(np.nan)
        return act(x)

    mpc.act = probed
    r = run_episode(env, ctl, seed)
    contact = seen_contacts(r)
    return {"emp": np.array(r.diagnostics["err_emp"], float), "prior": np.array(r.diagnostics["err_prior"], float),
            "post": np.array(post), "contact": contact, "success": np.array(r.success)}


def main() -> int:
    parser = dev_parser(__doc__, seeds="100-103")
    parser.add_argument("--eta0", type=float, default=None, help="eta0 of the rule (default: the method's)")
    parser.add_argument("--guard", default="method", help="the divergence guard's ratio, 'none' or 'method'")
    args, seeds = dev_args(parser)
    windows = []
    for task in args.tasks.split(","):
        runs = [_episode(args.method, task, seed, args.eta0, args.guard) for seed in seeds]
        cat = {k: np.concatenate([r[k] for r in runs]) for k in ("emp", "prior", "post", "contact")}
        contact = cat["contact"]
        onset = np.concatenate([np.r_[False, r["contact"][1:] & ~r["contact"][:-1]] for r in runs])
        ok = np.isfinite(cat["emp"]) & np.isfinite(cat["post"])
        print(f"{args.method} on {task}: {sum(int(r['success']) for r in runs)}/{len(seeds)} successes")
        for name, mask in (("free", ok & ~contact), ("contact", ok & contact), ("onsets", ok & onset)):
            if not mask.any():
                continue
            q = {k: np.percentile(((cat[k] + RHO_GUARD) / (cat["prior"] + RHO_GUARD))[mask], [10, 50, 90])
                 for k in ("emp", "post")}
            print(f"  {name:8s} {mask.sum():5d} steps; median error prior {np.median(cat['prior'][mask]):.3g}, "
                  f"moments {np.median(cat['emp'][mask]):.3g}, planned {np.median(cat['post'][mask]):.3g}; "
                  f"ratio to the prior (10/50/90 %) moments {'/'.join(f'{v:.2g}' for v in q['emp'])}, "
                  f"planned {'/'.join(f'{v:.2g}' for v in q['post'])}")
        for r in runs:
            c = r["contact"]
            if c[3:].any():  # the first contact after the first steps, as in beta_floor.py
                tc = 3 + int(np.argmax(c[3:]))
                windows.append(np.array([[r[k][t] if 0 <= t < len(c) else np.nan for t in range(tc - 4, tc + 10)]
                                         for k in ("prior", "post", "emp")]))
    if windows:
        W = np.array(windows)
        print(f"around the first contact ({len(W)} episodes), median squared errors: step  prior  planned  moments")
        for i in range(W.shape[2]):
            print(f"  {i - 4:+3d}  " + "  ".join(f"{np.nanmedian(W[:, k, i]):.3g}" for k in range(3)))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""How good are the local models the adaptive controller plans under, in
its own closed loop? Runs episodes of a method on development seeds and, at
every step, compares the model used (the adapted posterior, or the prior's
own for a non-adaptive method) and the prior's own model with the
simulator's linearisation at the same (x_t, u_t): the relative Jacobian
errors A (state) and B (torque) of prior_report, and the one-step prediction
error of x_{t+1} per state group, split by whether the object touches the
fixture. Scales come from REPORT (prior data never trained on).

    python bench/research/closed_loop_models.py --method adapt-nn2 --seeds 100-103 --report DIR
"""
from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

import numpy as np

from adaptmpc.controllers.oracle import OracleMPC
from adaptmpc.data import TransitionDataset
from adaptmpc.envs import TASKS, make
from adaptmpc.experiments.methods import make_controller
from adaptmpc.experiments.prior_report import ARM_GROUPS, jacobian_errors, prior_model
from adaptmpc.experiments.variants import use_variants

use_variants(Path(__file__).with_name("variants.toml"))  # the project's variants, by name


def embedding(env, x: np.ndarray) -> np.ndarray:
    E = np.zeros((x.shape[0], 14))
    for j in range(14):
        sp, sm = x[:14].copy(), x[:14].copy()
        sp[j] += 1e-6
        sm[j] -= 1e-6
        E[:, j] = (env.set_joint_state(sp[:7], sp[7:]) - env.set_joint_state(sm[:7], sm[7:])) / 2e-6
    return E


def run(method: str, task: str, seed: int, data: Path | None, scales) -> dict[str, list]:
    env = make(task)
    side = make(task)  # for the embedding (it moves its arm)
    ctl = make_controller(method, env, data)
    x, _ = env.reset(seed=seed)
    ctl.reset(x, seed=seed)
    oracle = OracleMPC(env, linearize="current")
    mpc = ctl.mpc
    out: dict[str, list] = {k: [] for k in ("post_A", "post_B", "prior_A", "prior_B", "contact", "post_err", "prior_err",
                                            "change")}
    done = False
    x_prev = u_prev = None
    while not done:
        u = np.asarray(ctl.act(x), float)
        u_applied = np.clip(u, -env.torque_limits, env.torque_limits)
        model = mpc.model
        Fp, fp = prior_model(mpc.prior, x_prev, u_prev, x, u_applied)
        F_true, _ = oracle.linearize(x, u_applied)
        truth = (F_true[:, :14], F_true[:, 32:], embedding(side, x))
        x_next, _, _, done, _ = env.step(u)
        z = np.concatenate([x, u_applied])
        out["contact"].append(env.data.ncon > 0)
        out["change"].append(x_next - x)
        for name, (F, f) in (("post", (model.Fxu, model.fc) if model is not None else (Fp, fp)), ("prior", (Fp, fp))):
            a, b = jacobian_errors(F, truth, *scales)
            out[f"{name}_A"].append(a)
            out[f"{name}_B"].append(b)
            out[f"{name}_err"].append(F @ z + f - x_next)
        x_prev, u_prev, x = x, u_applied, x_next
    out["success"] = [bool(np.all(env.distances() < env.task.success_threshold))]
    return out


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--method", default="adapt-nn2")
    ap.add_argument("--seeds", default="100-103")
    ap.add_argument("--tasks", default=",".join(TASKS))
    ap.add_argument("--data", type=Path, default=None)
    ap.add_argument("--report", type=Path, required=True, help="a report data folder (adaptmpc collect --seed 90000 ...)")
    args = ap.parse_args()
    logging.disable(logging.WARNING)
    lo, hi = (int(v) for v in args.seeds.split("-"))
    rep = TransitionDataset.load(args.report)
    scales = (1.0 / (np.std(rep.x_next - rep.x, axis=0) + 1e-12), np.std(rep.x[:, :14], axis=0), np.std(rep.u, axis=0))
    allr: dict[str, list] = {}
    for task in args.tasks.split(","):
        for seed in range(lo, hi + 1):
            r = run(args.method, task, seed, args.data, scales)
            for k, v in r.items():
                allr.setdefault(k, []).extend(v)
    contact = np.array(allr["contact"])
    change = np.array(allr["change"])
    print(f"{args.method}, tasks {args.tasks}, seeds {args.seeds}: {sum(allr['success'])}/{len(allr['success'])} "
          f"successes; {contact.mean():.0%} of steps in contact")
    for where, mask in (("free", ~contact), ("contact", contact)):
        if not mask.any():
            continue
        row = []
        for name in ("post", "prior"):
            err = np.array(allr[f"{name}_err"])[mask]
            groups = " ".join(f"{g} {np.sqrt(np.mean(err[:, s] ** 2)) / np.sqrt(np.mean(change[mask][:, s] ** 2)):.2f}"
                              for g, s in ARM_GROUPS.items())
            row.append(f"{name}: A {np.median(np.array(allr[f'{name}_A'])[mask]):.2f} "
                       f"B {np.median(np.array(allr[f'{name}_B'])[mask]):.2f} | one-step {groups}")
        print(f"  {where:8s} " + "\n           ".join(row))
    return 0


if __name__ == "__main__":
    sys.exit(main())

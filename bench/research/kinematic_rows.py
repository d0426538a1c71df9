"""A prototype: the plan's models with the points' rows made consistent
with the joints' rows through the arm's known kinematics. The state's
points are the forward kinematics of q and their velocities J_site(q) dq
(ArmTaskEnv.state), so at every plan step k, with J the three sites'
Jacobians (9 x 7) at the nominal's next configuration,

    p' = FK(q_n) + J (q' - q_n),   v' = J dq',

with q' and dq' the model's own rows for the joints; the learned rows for
the points are dropped. It measures whether the priors' error in the
points' response (the kinematics) is what costs successes.

    python bench/research/kinematic_rows.py --method adapt-nn2-tv --seeds 100-131
"""
from __future__ import annotations

import argparse
import logging
import sys
from typing import Any

import mujoco
import numpy as np
from adaptmpc.envs import make
from adaptmpc.experiments.cli import _parse_seeds as parse_seeds
from adaptmpc.experiments.episodes import run_episode
from adaptmpc.experiments.evaluate import single_threaded
from adaptmpc.experiments.methods import make_controller


def kinematic(mpc: Any, env: Any) -> None:
    """Replaces the points' rows of the controller's plan-step models."""
    model, data = env.model, mujoco.MjData(env.model)
    qpos, dof, sites = env.built.joint_qpos, env.built.joint_dof, env.built.point_sites
    jac = np.zeros((3, model.nv))
    along = mpc._along_plan

    def kin(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        data.qpos[qpos] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        J = np.empty((9, 7))
        for i, s in enumerate(sites):
            mujoco.mj_jacSite(model, data, jac, None, s)
            J[3 * i:3 * i + 3] = jac[:, dof]
        return data.site_xpos[sites].ravel().copy(), J

    def models(x: np.ndarray, m: Any) -> tuple[np.ndarray, np.ndarray, str]:
        F, f, tag = along(x, m)
        H = mpc.planner.U.shape[0]
        if F.ndim == 2:
            F, f = np.repeat(F[None], H, axis=0), np.repeat(f[None], H, axis=0)
        F, f = F.copy(), f.copy()
        X = np.empty((H + 1, mpc.dx))
        X[0] = x
        for k in range(H):  # the nominal under the plan's own models
            X[k + 1] = F[k] @ np.concatenate([X[k], mpc.planner.U[k]]) + f[k]
        for k in range(H):
            q_n = X[k + 1][:7]
            if not np.all(np.isfinite(q_n)):
                return along(x, m)
            p_n, J = kin(q_n)
            F[k, 14:23] = J @ F[k, 0:7]
            f[k, 14:23] = p_n - J @ q_n + J @ f[k, 0:7]
            F[k, 23:32] = J @ F[k, 7:14]
            f[k, 23:32] = J @ f[k, 7:14]
        return F, f, tag

    if not mpc.time_varying:
        raise SystemExit("use a method with a model per plan step (time_varying)")
    mpc._along_plan = models


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--method", default="adapt-nn2-tv")
    parser.add_argument("--tasks", default="insert-cylinder,insert-cross,stack-cylinder,stack-square")
    parser.add_argument("--seeds", default="100-131")
    args = parser.parse_args()
    seeds = parse_seeds(args.seeds)
    if min(seeds) < 100:
        parser.error("use development seeds (>= 100)")
    single_threaded(True)
    logging.disable(logging.WARNING)
    counts = []
    for task in args.tasks.split(","):
        successes = 0
        for seed in seeds:
            env = make(task)
            ctl = make_controller(args.method, env)
            kinematic(ctl.mpc, env.unwrapped if hasattr(env, "unwrapped") else env)  # type: ignore[attr-defined]
            successes += run_episode(env, ctl, seed).success
        counts.append(successes)
        print(f"  {task}: {successes}/{len(seeds)}", flush=True)
    print(f"{args.method} with kinematic point rows: {' / '.join(map(str, counts))} = {sum(counts)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

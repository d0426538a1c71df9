"""How wrong the planned model's torque Jacobian is while the peg presses on
the fixture, against the simulator's (finite differences): for a method on
development seeds, at every step, the relative error of the torque columns
of the prior's linearisation and of the model planned under (the
posterior, or the prior's model where the guard acted), on the rows of the
points' velocities (each torque column scaled by its limit), in contact and free.

    python bench/research/contact_jacobians.py --method adapt-nn2-honest-along-plan --tasks insert-cross --seeds 132-135
"""
from __future__ import annotations

import sys

import numpy as np
from _common import dev_args, dev_parser
from adaptmpc.controllers.oracle import OracleMPC
from adaptmpc.envs import make
from adaptmpc.experiments.episodes import controller_seed
from adaptmpc.experiments.methods import make_controller, method
from adaptmpc.priors.base import PriorContext

# rows of the 32-dim state: q 0-6, dq 7-13, the three points 14-22, their velocities 23-31
ROWS = {"point velocities": slice(23, 32), "joint velocities": slice(7, 14)}


def _rel(B: np.ndarray, B_true: np.ndarray, scale: np.ndarray, rows: slice) -> float:
    """Relative error on some rows, each torque column scaled by its limit
    (the response to a full-range torque)."""
    D = (B - B_true)[rows] * scale
    return float(np.linalg.norm(D) / max(float(np.linalg.norm(B_true[rows] * scale)), 1e-300))


def main() -> int:
    args, seeds = dev_args(dev_parser(__doc__, tasks="insert-cross", seeds="132-135"))
    if "," in args.tasks:
        raise SystemExit("one task at a time")
    options = method(args.method).options
    if options is not None and options.kinematic_rows:
        raise SystemExit("the planned model is read before the kinematic rows; use a method without them")
    args.task = args.tasks
    rows: dict[tuple[str, str], list[tuple[float, float, float]]] = {
        (phase, group): [] for phase in ("contact", "free") for group in ROWS}
    for seed in seeds:
        env = make(args.task)
        ctl = make_controller(args.method, env)
        mpc = ctl.mpc  # type: ignore[attr-defined]
        truth = OracleMPC(env)
        x, info = env.reset(seed=seed)
        ctl.reset(x, seed=controller_seed(env))
        contact, success = False, False
        for _ in range(env.max_steps if hasattr(env, "max_steps") else 200):
            x_prev, u_prev = mpc.x_prev, mpc.u_prev
            u = np.asarray(ctl.act(x), dtype=float)
            dx = mpc.dx
            B_true = truth.linearize(x, np.clip(u, -env.torque_limits, env.torque_limits))[0][:, dx:]
            _, J = mpc.prior.linearize(PriorContext(x=x, u=u, x_prev=x_prev, u_prev=u_prev))
            B_plan = mpc.model.Fxu[:, dx:]
            # the change the data made to the torque response, relative to the prior's
            lim = env.torque_limits
            for group, r in ROWS.items():
                rows[("contact" if contact else "free", group)].append(
                    (_rel(J[:, dx:], B_true, lim, r), _rel(B_plan, B_true, lim, r), _rel(B_plan, J[:, dx:], lim, r)))
            x, _, terminated, truncated, info = env.step(u)
            contact, success = bool(info.get("contact", False)), bool(info["success"])
            if terminated or truncated:
                break
        print(f"  seed {seed}: {'success' if success else 'failure'}, final distance {info['distance'] * 100:.1f} cm",
              flush=True)
    for (phase, group), r in rows.items():
        a = np.array(r)
        print(f"{args.method} on {args.task}, {phase} ({len(a)} steps): torque Jacobian's relative error on the "
              f"{group}, median (10-90 %): prior {np.median(a[:, 0]):.2f} ({np.percentile(a[:, 0], 10):.2f}-"
              f"{np.percentile(a[:, 0], 90):.2f}), planned {np.median(a[:, 1]):.2f} ({np.percentile(a[:, 1], 10):.2f}-"
              f"{np.percentile(a[:, 1], 90):.2f}); the data's change to it (relative to the prior's) {np.median(a[:, 2]):.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

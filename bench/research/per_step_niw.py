"""A prototype of the other combination deliverable 3 names: at every step k
of the nominal trajectory, the NIW MAP posterior of the same empirical
moments (mean, covariance, N of the current step) under the prior
linearised at step k, conditioned on [x; u] into that step's model, instead
of the current posterior's offset from the prior carried along the plan
(Fxu + J_k - J_0). Where the divergence guard acts the plan keeps the
prior's own models. NumPy, one conditioning per plan step, for success
rates only (slower than the shipped variant).

    python bench/research/per_step_niw.py --method adapt-nn2-honest-along-plan --seeds 100-131
"""
from __future__ import annotations

import sys
from typing import Any

import numpy as np
from _common import dev_args, dev_parser, success_counts
from adaptmpc import _reference as ref
from adaptmpc.priors.base import niw_from_linearization


def per_step(mpc: Any) -> None:
    """Replaces the controller's plan-step models by the per-step posteriors."""
    along, prior_model = mpc._along_plan, mpc._prior_model
    state = {"guard": False}

    def flagged(params: Any, tag: str = "") -> Any:
        state["guard"] = state["guard"] or tag == "guard"
        return prior_model(params, tag)

    def models(x: np.ndarray, model: Any) -> tuple[np.ndarray, np.ndarray, str]:
        F, f, tag = along(x, model)
        guarded, state["guard"] = state["guard"], False
        if tag or guarded:
            return F, f, tag
        H, dx, du = mpc.planner.U.shape[0], mpc.dx, mpc.du
        U = mpc.planner.U
        X = np.empty((H, dx))
        X[0] = x
        for k in range(H - 1):
            X[k + 1] = model.Fxu[:, :dx] @ X[k] + model.Fxu[:, dx:] @ U[k] + model.fc
        X_prev, U_prev = np.vstack([mpc.x_prev if mpc.x_prev is not None else x, X[:-1]]), \
            np.vstack([mpc.u_prev if mpc.u_prev is not None else np.zeros(du), U[:-1]])
        fk, J = mpc.prior.linearize_along(X_prev, U_prev, X, U)
        est, p = mpc.estimator, mpc.prior
        mean, cov, N = est.mean, est.cov, est.N
        F, f = np.empty((H, dx, dx + du)), np.empty((H, dx))
        try:
            for k in range(H):
                params = niw_from_linearization(X[k], U[k], fk[k], J[k], p.alpha, p.S_res, p.n0, p.m)
                mu, Sigma = ref.niw_map(mean, cov, N, params.Phi, params.mu0, params.m, params.n0)
                F[k], f[k], _ = ref.condition_gaussian(mu, Sigma, dx + du, mpc.forgetting.ridge)
        except np.linalg.LinAlgError:
            return along(x, model)
        return F, f, ""

    mpc._along_plan, mpc._prior_model = models, flagged


def main() -> int:
    args, seeds = dev_args(dev_parser(__doc__))
    counts = success_counts(args.method, args.tasks, seeds, lambda ctl, env: per_step(ctl.mpc))
    print(f"{args.method} with per-step posteriors: {' / '.join(map(str, counts))} = {sum(counts)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

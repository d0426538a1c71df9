"""Which free-motion steps hold the prediction error? Labels every free-motion
transition by replaying it (recorded q, dq, u) in the insert-cylinder scene:
"contact" (the held object touched the fixture in a substep), "limit" (a joint
limit was active), else "clean"; then reports the relative one-step dq error
(RMSE / RMS one-step change) per label for the shipped priors and for a plain
MLP trained on free motion (held out: the last 10 free episodes).

    python bench/research/event_steps.py DATA [--epochs 60]
"""
from __future__ import annotations

import argparse
import sys

import mujoco
import numpy as np
import torch

from adaptmpc.data import TransitionDataset
from adaptmpc.envs import make
from adaptmpc.priors.dynamics_net import network_inputs
from adaptmpc.priors.serialization import load_network, shipped_prior


def labels(d: TransitionDataset) -> np.ndarray:
    env = make("insert-cylinder")
    env.reset(seed=0)
    m, dat = env.model, env.data
    out = np.empty(len(d), dtype=object)
    for i in range(len(d)):
        dat.qpos[env.built.joint_qpos] = d.x[i, :7]
        dat.qvel[env.built.joint_dof] = d.x[i, 7:14]
        mujoco.mj_forward(m, dat)
        dat.ctrl[:] = d.u[i]
        contact = limit = False
        for _ in range(5):
            mujoco.mj_step(m, dat)
            contact |= dat.ncon > 0
            limit |= bool(np.any(dat.efc_type == mujoco.mjtConstraint.mjCNSTR_LIMIT_JOINT))
        out[i] = "contact" if contact else ("limit" if limit else "clean")
    return out


def rel(pred: np.ndarray, d: TransitionDataset, mask: np.ndarray, ref: float) -> float:
    return float(np.sqrt(np.mean((pred[mask] - d.x_next[mask, 7:14]) ** 2)) / ref)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("data")
    ap.add_argument("--epochs", type=int, default=60)
    args = ap.parse_args()
    torch.manual_seed(0)
    torch.set_num_threads(2)
    data = TransitionDataset.load(args.data)
    free = data.select(data.task == "free")
    eps = np.unique(free.episode)
    test = np.isin(free.episode, eps[-10:])
    lab = labels(free)
    dv = free.x_next[:, 7:14] - free.x[:, 7:14]
    ref = float(np.sqrt(np.mean(dv[test] ** 2)))  # one reference for every label: shares of one total
    print("share of held-out free steps:", {k: f"{np.mean(lab[test] == k):.1%}" for k in ("clean", "contact", "limit")})

    def report(name: str, pred: np.ndarray) -> None:
        row = [f"all {rel(pred, free, test, ref):.3f}"]
        for k in ("clean", "contact", "limit"):
            mask = test & (lab == k)
            sq = np.sum((pred[mask] - free.x_next[mask, 7:14]) ** 2)
            share = sq / np.sum((pred[test] - free.x_next[test, 7:14]) ** 2)
            row.append(f"{k} {float(np.sqrt(np.mean((pred[mask] - free.x_next[mask, 7:14]) ** 2)) / ref):.3f} "
                       f"({share:.0%} of sq. err)")
        print(f"{name:28s} " + "  ".join(row))

    for arch in ("nn1", "nn2"):
        net, _ = load_network(shipped_prior(arch, "stack-square"))
        with torch.no_grad():
            pred = net(torch.from_numpy(network_inputs(free, context=arch == "nn2"))).numpy()[:, 7:14]
        report(f"shipped {arch} w/o stack-square", pred)

    # A plain MLP on (q, dq, u) -> dv, trained on clean steps and all steps.
    X = np.hstack([free.x[:, :14], free.u])
    for train_on in ("all", "clean"):
        tr = ~test & ((lab == "clean") if train_on == "clean" else True)
        Xm, Xs = X[tr].mean(0), X[tr].std(0) + 1e-6
        Ym, Ys = dv[tr].mean(0), dv[tr].std(0) + 1e-6
        Xt = torch.tensor((X - Xm) / Xs, dtype=torch.float32)
        Yt = torch.tensor((dv - Ym) / Ys, dtype=torch.float32)
        net = torch.nn.Sequential(torch.nn.Linear(21, 128), torch.nn.SiLU(), torch.nn.Linear(128, 128), torch.nn.SiLU(),
                                  torch.nn.Linear(128, 7))
        opt = torch.optim.Adam(net.parameters(), lr=1e-3)
        sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, args.epochs)
        idx = torch.nonzero(torch.tensor(tr)).squeeze(1)
        for _ in range(args.epochs):
            perm = idx[torch.randperm(len(idx))]
            for i in range(0, len(perm), 256):
                b = perm[i:i + 256]
                opt.zero_grad()
                loss = ((net(Xt[b]) - Yt[b]) ** 2).mean()
                loss.backward()
                opt.step()
            sched.step()
        with torch.no_grad():
            pred = net(Xt).numpy() * Ys + Ym + free.x[:, 7:14]
        report(f"MLP 128-128 SiLU, {train_on}", pred)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""How well can a network predict the one-step velocity change dv of free
motion from (q, dq, u)? Trains on the free episodes but the last 10 and
reports the relative dv error (RMSE / RMS dv) on the held-out clean steps
(no contact, no joint limit; labels by replay as in event_steps.py) and on
all held-out steps, plus the relative error of d dv / d u (the torque
Jacobian) against finite differences of the simulator on 100 held-out clean steps.

    python bench/research/fit_free_dv.py DATA --arch mlp|affine [--hidden 128] [--epochs 60]
                                         [--act silu|relu] [--feat raw|sincos] [--train all|clean]
"""
from __future__ import annotations

import argparse
import sys
import time

import mujoco
import numpy as np
import torch

from adaptmpc.data import TransitionDataset
from adaptmpc.envs import make

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from event_steps import labels  # noqa: E402


def features(q: np.ndarray, dq: np.ndarray, feat: str) -> np.ndarray:
    if feat == "sincos":
        return np.hstack([np.sin(q), np.cos(q), dq])
    return np.hstack([q, dq])


class Affine(torch.nn.Module):
    """dv = A(q, dq) u + b(q, dq): control-affine, as the rigid-body dynamics are."""

    def __init__(self, n_in: int, hidden: int, act: type[torch.nn.Module]) -> None:
        super().__init__()
        self.body = torch.nn.Sequential(torch.nn.Linear(n_in, hidden), act(), torch.nn.Linear(hidden, hidden), act())
        self.A = torch.nn.Linear(hidden, 49)
        self.b = torch.nn.Linear(hidden, 7)

    def forward(self, s: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        h = self.body(s)
        return (self.A(h).view(-1, 7, 7) @ u.unsqueeze(-1)).squeeze(-1) + self.b(h)


class MLP(torch.nn.Module):
    def __init__(self, n_in: int, hidden: int, act: type[torch.nn.Module]) -> None:
        super().__init__()
        self.net = torch.nn.Sequential(torch.nn.Linear(n_in + 7, hidden), act(), torch.nn.Linear(hidden, hidden), act(),
                                       torch.nn.Linear(hidden, 7))

    def forward(self, s: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat([s, u], -1))


def sim_B(free: TransitionDataset, idx: np.ndarray) -> np.ndarray:
    """d dq' / d u by central differences of the simulator (no contacts: clean steps)."""
    env = make("insert-cylinder")
    env.reset(seed=0)
    m, dat = env.model, env.data
    out = []
    for i in idx:
        B = np.zeros((7, 7))
        for j in range(7):
            res = []
            for s in (+1, -1):
                dat.qpos[env.built.joint_qpos] = free.x[i, :7]
                dat.qvel[env.built.joint_dof] = free.x[i, 7:14]
                mujoco.mj_forward(m, dat)
                u = free.u[i].copy()
                u[j] += s * 1e-3 * env.torque_limits[j]
                dat.ctrl[:] = u
                mujoco.mj_step(m, dat, nstep=5)
                res.append(dat.qvel[env.built.joint_dof].copy())
            B[:, j] = (res[0] - res[1]) / (2e-3 * env.torque_limits[j])
        out.append(B)
    return np.array(out)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("data")
    ap.add_argument("--arch", default="mlp", choices=["mlp", "affine"])
    ap.add_argument("--hidden", type=int, default=128)
    ap.add_argument("--epochs", type=int, default=60)
    ap.add_argument("--act", default="silu", choices=["silu", "relu", "tanh"])
    ap.add_argument("--feat", default="raw", choices=["raw", "sincos"])
    ap.add_argument("--train", default="all", choices=["all", "clean"])
    ap.add_argument("--lr", type=float, default=1e-3)
    args = ap.parse_args()
    torch.manual_seed(0)
    torch.set_num_threads(2)
    data = TransitionDataset.load(args.data)
    free = data.select(data.task == "free")
    eps = np.unique(free.episode)
    test = np.isin(free.episode, eps[-10:])
    lab = labels(free)
    clean = lab == "clean"
    S = features(free.x[:, :7], free.x[:, 7:14], args.feat)
    U = free.u
    dv = free.x_next[:, 7:14] - free.x[:, 7:14]
    tr = ~test & (clean if args.train == "clean" else True)
    Sm, Ss = S[tr].mean(0), S[tr].std(0) + 1e-6
    Um, Us = U[tr].mean(0), U[tr].std(0) + 1e-6
    Ym, Ys = dv[tr].mean(0), dv[tr].std(0) + 1e-6
    St = torch.tensor((S - Sm) / Ss, dtype=torch.float32)
    Ut = torch.tensor((U - Um) / Us, dtype=torch.float32)
    Yt = torch.tensor((dv - Ym) / Ys, dtype=torch.float32)
    act = {"silu": torch.nn.SiLU, "relu": torch.nn.ReLU, "tanh": torch.nn.Tanh}[args.act]
    net = (Affine if args.arch == "affine" else MLP)(S.shape[1], args.hidden, act)
    opt = torch.optim.Adam(net.parameters(), lr=args.lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, args.epochs)
    idx = torch.nonzero(torch.tensor(tr)).squeeze(1)
    t0 = time.time()
    for _ in range(args.epochs):
        perm = idx[torch.randperm(len(idx))]
        for i in range(0, len(perm), 256):
            b = perm[i:i + 256]
            opt.zero_grad()
            loss = ((net(St[b], Ut[b]) - Yt[b]) ** 2).mean()
            loss.backward()
            opt.step()
        sched.step()
    with torch.no_grad():
        pred = net(St, Ut).numpy() * Ys + Ym
    ref = float(np.sqrt(np.mean(dv[test] ** 2)))
    e_all = float(np.sqrt(np.mean((pred[test] - dv[test]) ** 2))) / ref
    e_clean = float(np.sqrt(np.mean((pred[test & clean] - dv[test & clean]) ** 2))) / ref
    # torque Jacobian d dv/du of the net (autograd) against the simulator's
    rng = np.random.default_rng(0)
    pick = rng.choice(np.nonzero(test & clean)[0], 100, replace=False)
    Bsim = sim_B(free, pick)
    s_in = St[pick].clone()
    u_in = Ut[pick].clone().requires_grad_(True)
    out = net(s_in, u_in) * torch.tensor(Ys, dtype=torch.float32)
    Bnet = np.zeros((len(pick), 7, 7))
    for k in range(7):
        g, = torch.autograd.grad(out[:, k].sum(), u_in, retain_graph=True)
        Bnet[:, k, :] = g.numpy() / Us  # d dv_k / d u (physical units)
    berr = np.linalg.norm(Bnet - Bsim, axis=(1, 2)) / np.linalg.norm(Bsim, axis=(1, 2))
    print(f"arch={args.arch} hidden={args.hidden} act={args.act} feat={args.feat} train={args.train} "
          f"epochs={args.epochs} ({time.time() - t0:.0f} s): dv rel err all {e_all:.3f}, clean {e_clean:.3f}; "
          f"torque Jacobian rel err median {np.median(berr):.3f} (p90 {np.percentile(berr, 90):.3f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())

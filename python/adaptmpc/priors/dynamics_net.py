"""Neural-network dynamics models for the network priors (docs/method.md,
"Priors as NIW parameters").

Three architectures (``ARCH_SPECS``): the paper's two, with two ReLU hidden
layers of 60 and 40 units, and ours, nn2s, with two SiLU layers of 128; each
outputs the accelerations of the positions (the 7 joint angles and the 9
point coordinates), integrated semi-implicitly over one control step of n
simulator substeps, with the acceleration held over the step::

    v' = v + a dt,   p' = p + v dt + c a dt^2,   c = (n + 1) / (2 n)

With n = 1 this is the plain semi-implicit step v' = v + a dt, p' = p + v' dt
(c = 1).
The arm's simulator takes n = 5 semi-implicit substeps per control step
(c = 0.6); the one-substep form would contradict it by 0.4 a dt^2 in every
position, which no single acceleration can reconcile with the velocity, and
it doubled the networks' one-step position errors.

``decoupled`` networks output an acceleration per state row instead, one for
each velocity and one for each position (p' = p + v dt + c a_p dt^2,
v' = v + a_v dt): a robot driven by stiff position servos changes its
acceleration within a control step (the servo acts through the substeps),
so no single acceleration per joint explains both its angle and its
velocity (on Menagerie's UR5e the held-acceleration integration misses the
angle's step by 41 % r.m.s., on the package's torque-driven arm by 10 %).

* network #1 ("nn1") reads (x_t, u_t);
* network #2 ("nn2", contextual) reads (x_{t-1}, u_{t-1}, x_t, u_t): the
  previous torque against the acceleration it produced tells a contact from
  free motion, which a single state cannot (the scene is not in the state).

Inputs are normalised inside the module (training-set mean and standard
deviation), and so are the accelerations. ``linearize`` returns the predicted
next state and its Jacobian with respect to the current (x_t, u_t), computed
in closed form (the ReLU masks select the active rows of each layer), so one
call costs three small matrix products and no autograd.

Training (``train_network``) minimises the squared error of the whole next
state, each coordinate divided by the standard deviation of its one-step
change (so that positions, which move little per step, weigh as much as
velocities), with AdamW (the architecture's decoupled weight decay, 1 by
default, ``ArchSpec.weight_decay``; Adam where it is 0), a validation split
by episode, early stopping and a fixed seed.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable

import numpy as np
import torch
from torch import Tensor, nn

from adaptmpc.data import TransitionDataset

HIDDEN = (60, 40)
ACTIVATIONS = ("relu", "silu", "tanh")


def activate(z: Tensor, name: str) -> Tensor:
    """The activation ``name`` (one of :data:`ACTIVATIONS`) at z (TorchScript-compatible)."""
    if name == "silu":
        return z * torch.sigmoid(z)
    if name == "tanh":
        return torch.tanh(z)
    return torch.relu(z)


def activate_grad(z: Tensor, name: str) -> Tensor:
    """Its derivative at z."""
    if name == "silu":
        s = torch.sigmoid(z)
        return s * (1.0 + z * (1.0 - s))
    if name == "tanh":
        t = torch.tanh(z)
        return 1.0 - t * t
    return (z > 0).to(z.dtype)


@dataclass(frozen=True)
class ArchSpec:
    """A named network architecture: whether it reads the previous step
    (x_{t-1}, u_{t-1}), its two hidden layers' widths, its activation, and
    the decoupled weight decay it is trained with by default (AdamW; 0:
    Adam without decay)."""

    context: bool
    hidden: tuple[int, int]
    activation: str
    weight_decay: float


# nn1 and nn2 are the paper's networks #1 and #2 (two ReLU layers of 60 and
# 40 units). nn2s is ours: network #2's inputs with two SiLU layers of 128,
# whose Jacobian varies smoothly with the state (a ReLU network's jumps
# between linear regions). All three train with weight decay 1 (the paper
# does not state its networks' regularisation): a smoother fit, whose
# validation error on the training tasks is higher but which predicts the
# held-out task far better in the closed loop (docs/notebook.md, 2026-12-14 and 2026-12-17).
ARCH_SPECS: dict[str, ArchSpec] = {
    "nn1": ArchSpec(False, HIDDEN, "relu", 1.0),
    "nn2": ArchSpec(True, HIDDEN, "relu", 1.0),
    "nn2s": ArchSpec(True, (128, 128), "silu", 1.0),
}
ARCHS = tuple(ARCH_SPECS)


def arm_layout(dx: int = 32) -> tuple[list[int], list[int]]:
    """Position and velocity indices of the tasks' state of a robot with n
    joints, dX = 2 n + 18: joint angles (0..n-1) and point coordinates
    (2n..2n+8); joint (n..2n-1) and point (2n+9..2n+17) velocities (on the
    package's arm, n = 7: 0..6 and 14..22; 7..13 and 23..31)."""
    if dx < 20 or (dx - 18) % 2:
        raise ValueError(f"the tasks' layout has dX = 2 n + 18 for n >= 1 joints, got {dx}")
    n = (dx - 18) // 2
    return (list(range(0, n)) + list(range(2 * n, 2 * n + 9)),
            list(range(n, 2 * n)) + list(range(2 * n + 9, 2 * n + 18)))


class DynamicsNet(nn.Module):
    """x' = integrate(x, a(inputs)); see the module docstring.

    Args:
        dx, du: state and action sizes.
        context: False for network #1 (inputs x_t, u_t), True for network #2
            (inputs x_{t-1}, u_{t-1}, x_t, u_t).
        pos_index, vel_index: which state coordinates are positions and
            which their velocities (same order; together every coordinate once).
        dt: the control step (s).
        substeps: n, the simulator's semi-implicit substeps per control step.
        hidden: the two hidden layers' widths (the paper: 60 and 40).
        activation: "relu" (the paper's) or a smooth one, "silu" or "tanh",
            whose Jacobian varies continuously with the state.
    """

    if TYPE_CHECKING:  # the registered buffers, declared for the type checker only
        pos_index: Tensor
        vel_index: Tensor
        in_mean: Tensor
        in_std: Tensor
        acc_mean: Tensor
        acc_std: Tensor
        base: Tensor
        gain: Tensor

    def __init__(self, dx: int, du: int, context: bool, pos_index: list[int], vel_index: list[int],
                 dt: float = 0.05, substeps: int = 1, hidden: tuple[int, int] = HIDDEN,
                 activation: str = "relu", decoupled: bool = False) -> None:
        super().__init__()
        if activation not in ACTIVATIONS:
            raise ValueError(f"activation must be one of {ACTIVATIONS}, got {activation!r}")
        self.activation = activation
        if len(pos_index) != len(vel_index) or sorted(pos_index + vel_index) != list(range(dx)):
            raise ValueError("pos_index and vel_index must have equal lengths and together cover 0..dx-1 once")
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be positive, got {dt}")
        if substeps < 1:
            raise ValueError(f"substeps must be >= 1, got {substeps}")
        self.dx, self.du, self.context, self.dt = dx, du, context, float(dt)
        self.substeps = int(substeps)
        self.c = (substeps + 1) / (2.0 * substeps)
        self.decoupled = bool(decoupled)
        # The outputs: an acceleration per joint (or point coordinate), or
        # (decoupled) one per velocity row, then one per position row.
        self.n_acc = (2 if decoupled else 1) * len(pos_index)
        self.n_in = (2 if context else 1) * (dx + du)
        self.l1 = nn.Linear(self.n_in, hidden[0])
        self.l2 = nn.Linear(hidden[0], hidden[1])
        self.l3 = nn.Linear(hidden[1], self.n_acc)
        self.register_buffer("pos_index", torch.tensor(pos_index, dtype=torch.long))
        self.register_buffer("vel_index", torch.tensor(vel_index, dtype=torch.long))
        self.register_buffer("in_mean", torch.zeros(self.n_in))
        self.register_buffer("in_std", torch.ones(self.n_in))
        self.register_buffer("acc_mean", torch.zeros(self.n_acc))
        self.register_buffer("acc_std", torch.ones(self.n_acc))
        self.register_buffer("base", torch.zeros(dx, dx + du))
        self.register_buffer("gain", torch.zeros(dx, self.n_acc))
        self.rebuild_integration()

    @torch.jit.unused
    def rebuild_integration(self) -> None:
        """Fills ``base`` (d x' / d [x; u] of the integration alone, the
        accelerations held fixed) and ``gain`` (how an acceleration enters
        each next-state coordinate) in the buffers' dtype from the exact
        step; call it again after a dtype change (``.double()``), which
        would otherwise keep the float32 rounding of dt."""
        pos, vel = self.pos_index.tolist(), self.vel_index.tolist()
        with torch.no_grad():
            self.base.zero_()
            self.gain.zero_()
            shift = len(pos) if self.decoupled else 0
            for k, (p, v) in enumerate(zip(pos, vel)):
                self.base[v, v] = 1.0
                self.base[p, p] = 1.0
                self.base[p, v] = self.dt
                self.gain[v, k] = self.dt
                self.gain[p, k + shift] = self.c * self.dt * self.dt

    def set_normalisation(self, in_mean: Tensor, in_std: Tensor, acc_mean: Tensor, acc_std: Tensor) -> None:
        with torch.no_grad():
            self.in_mean.copy_(in_mean)
            self.in_std.copy_(in_std)
            self.acc_mean.copy_(acc_mean)
            self.acc_std.copy_(acc_std)

    def act(self, z: Tensor) -> Tensor:
        return activate(z, self.activation)

    def act_grad(self, z: Tensor) -> Tensor:
        """The activation's derivative at z."""
        return activate_grad(z, self.activation)

    def accelerations(self, inputs: Tensor) -> Tensor:
        z = (inputs - self.in_mean) / self.in_std
        h = self.act(self.l1(z))
        h = self.act(self.l2(h))
        a: Tensor = self.l3(h) * self.acc_std + self.acc_mean
        return a

    def integrate(self, x: Tensor, a: Tensor) -> Tensor:
        """v' = v + a dt, p' = p + v dt + c a dt^2 (x: (..., dx)); decoupled:
        x' = base_x x + gain a, each row its own acceleration."""
        if self.decoupled:
            out: Tensor = x @ self.base.narrow(1, 0, self.dx).t() + a @ self.gain.t()
            return out
        v0 = x.index_select(-1, self.vel_index)
        v = v0 + a * self.dt
        p = x.index_select(-1, self.pos_index) + v0 * self.dt + a * (self.c * self.dt * self.dt)
        out = torch.empty_like(x)
        out = out.index_copy(x.dim() - 1, self.vel_index, v)
        return out.index_copy(x.dim() - 1, self.pos_index, p)

    def forward(self, inputs: Tensor) -> Tensor:
        """Next states for a batch of inputs (B, n_in); the current x_t is the
        last dx + du block's first dx entries."""
        off = self.n_in - (self.dx + self.du)
        x = inputs.narrow(inputs.dim() - 1, off, self.dx)
        return self.integrate(x, self.accelerations(inputs))

    @torch.jit.export
    def linearize(self, x_prev: Tensor, u_prev: Tensor, x: Tensor, u: Tensor) -> tuple[Tensor, Tensor]:
        """(x', J): the predicted next state (dx,) and d x' / d [x_t; u_t]
        (dx, dx + du), in closed form. Network #1 ignores x_prev and u_prev."""
        if self.context:
            inputs = torch.cat([x_prev, u_prev, x, u])
        else:
            inputs = torch.cat([x, u])
        z = (inputs - self.in_mean) / self.in_std
        z1 = self.l1(z)
        h1 = self.act(z1)
        z2 = self.l2(h1)
        h2 = self.act(z2)
        a = self.l3(h2) * self.acc_std + self.acc_mean
        off = self.n_in - (self.dx + self.du)
        w1 = self.l1.weight[:, off:] / self.in_std[off:]          # (H1, dx + du)
        g1 = self.act_grad(z1).unsqueeze(1) * w1                  # (for ReLU: the active rows of layer 1)
        g2 = self.act_grad(z2).unsqueeze(1) * (self.l2.weight @ g1)
        da = self.acc_std.unsqueeze(1) * (self.l3.weight @ g2)    # (n_acc, dx + du)
        return self.integrate(x, a), self.base + self.gain @ da


def network_inputs(data: TransitionDataset, context: bool) -> np.ndarray:
    """The network inputs of every tuple: [x; u] or [x_prev; u_prev; x; u]."""
    if not context:
        return np.hstack([data.x, data.u])
    x_prev, u_prev = data.previous()
    return np.hstack([x_prev, u_prev, data.x, data.u])


@dataclass
class TrainResult:
    model: DynamicsNet
    train_loss: list[float]
    val_loss: list[float]
    best_epoch: int
    val_rmse: float  # root mean squared next-state error on the validation split, normalised units
    residual_cov: np.ndarray  # S': covariance of x' - prediction on the training split
    seconds: float
    n_train: int
    n_val: int
    extra: dict[str, float] = field(default_factory=dict)
    weight_decay: float = 1.0  # the decoupled weight decay it was trained with


def train_network(data: TransitionDataset, arch: str, *, pos_index: list[int] | None = None,
                  vel_index: list[int] | None = None, dt: float = 0.05, substeps: int = 5, seed: int = 0, max_epochs: int = 300,
                  patience: int = 15, batch_size: int = 512, lr: float = 2e-3, val_fraction: float = 0.1,
                  time_limit: float = 240.0, progress: bool = True, hidden: tuple[int, int] | None = None,
                  activation: str | None = None, schedule: str = "constant", weight_decay: float | None = None,
                  log: Callable[[str], None] | None = None, decoupled: bool = False) -> TrainResult:
    """Trains network ``arch`` (one of :data:`ARCHS`) on ``data``.

    Episodes (not single tuples) are split into training and validation, so
    that neighbouring steps of one episode never sit on both sides. Training
    stops when the validation loss has not improved for ``patience`` epochs,
    after ``max_epochs`` or after ``time_limit`` seconds, and keeps the best
    validation epoch's weights. ``hidden`` and ``activation`` override the
    architecture's (:data:`ARCH_SPECS`); ``schedule`` "cosine" anneals
    the learning rate to 0 over ``max_epochs``; ``weight_decay`` (default:
    the architecture's) > 0 uses AdamW, 0 Adam; ``decoupled`` gives each
    state row its own acceleration (see the module docstring).
    """
    if arch not in ARCHS:
        raise ValueError(f"arch must be one of {ARCHS}, got {arch!r}")
    if len(data) < 10:
        raise ValueError(f"need at least 10 transitions to train, got {len(data)}")
    if not 0 < val_fraction < 1:
        raise ValueError(f"val_fraction must be in (0, 1), got {val_fraction}")
    spec = ARCH_SPECS[arch]
    hidden = spec.hidden if hidden is None else hidden
    activation = spec.activation if activation is None else activation
    weight_decay = spec.weight_decay if weight_decay is None else weight_decay
    if schedule not in ("constant", "cosine"):
        raise ValueError(f"schedule must be 'constant' or 'cosine', got {schedule!r}")
    if activation not in ACTIVATIONS:
        raise ValueError(f"activation must be one of {ACTIVATIONS}, got {activation!r}")
    if isinstance(weight_decay, bool) or not isinstance(weight_decay, (int, float)) \
            or not (math.isfinite(weight_decay) and weight_decay >= 0):
        raise ValueError(f"weight_decay must be finite and >= 0, got {weight_decay!r}")
    dx, du = data.x.shape[1], data.u.shape[1]
    if pos_index is None or vel_index is None:
        pos_index, vel_index = arm_layout(dx)
    context = spec.context
    start = time.perf_counter()
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)

    inputs = network_inputs(data, context)
    keys = np.array([f"{t}/{e}" for t, e in zip(data.task, data.episode)])
    episodes = np.unique(keys)
    val_eps = set(rng.choice(episodes, size=max(1, int(round(val_fraction * len(episodes)))), replace=False).tolist())
    if len(val_eps) == len(episodes):  # a single episode: split its steps instead
        val = np.zeros(len(data), bool)
        val[rng.choice(len(data), size=max(1, int(val_fraction * len(data))), replace=False)] = True
    else:
        val = np.array([k in val_eps for k in keys])
    tr = ~val

    model = DynamicsNet(dx, du, context, pos_index, vel_index, dt=dt, substeps=substeps, hidden=hidden,
                        activation=activation, decoupled=decoupled)
    vel = np.asarray(vel_index)
    acc = (data.x_next[:, vel] - data.x[:, vel]) / dt
    if decoupled:  # the positions' own accelerations: p' = p + v dt + c a_p dt^2
        pos = np.asarray(pos_index)
        acc_p = (data.x_next[:, pos] - data.x[:, pos] - data.x[:, vel] * dt) / (model.c * dt * dt)
        acc = np.hstack([acc, acc_p])
    in_mean, in_std = inputs[tr].mean(0), inputs[tr].std(0) + 1e-6
    acc_mean, acc_std = acc[tr].mean(0), acc[tr].std(0) + 1e-6
    delta_std = (data.x_next - data.x)[tr].std(0) + 1e-6

    def as_t(a: np.ndarray) -> Tensor:
        return torch.as_tensor(a, dtype=torch.float32)

    model.set_normalisation(as_t(in_mean), as_t(in_std), as_t(acc_mean), as_t(acc_std))
    X_tr, Y_tr = as_t(inputs[tr]), as_t(data.x_next[tr])
    X_va, Y_va = as_t(inputs[val]), as_t(data.x_next[val])
    scale = as_t(1.0 / delta_std)

    def loss_of(X: Tensor, Y: Tensor) -> Tensor:
        prediction: Tensor = model(X)
        return (((prediction - Y) * scale) ** 2).mean()

    opt = torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=weight_decay) if weight_decay > 0 \
        else torch.optim.Adam(model.parameters(), lr=lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, max_epochs) if schedule == "cosine" else None
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=max_epochs, unit="epoch", desc=f"train {arch}", dynamic_ncols=True)
    train_curve: list[float] = []
    val_curve: list[float] = []
    best = (math.inf, 0, {k: v.clone() for k, v in model.state_dict().items()})
    gen = torch.Generator().manual_seed(seed)
    n = X_tr.shape[0]
    for epoch in range(max_epochs):
        model.train()
        perm = torch.randperm(n, generator=gen)
        total = 0.0
        for i in range(0, n, batch_size):
            idx = perm[i : i + batch_size]
            opt.zero_grad()
            loss = loss_of(X_tr[idx], Y_tr[idx])
            loss.backward()  # type: ignore[no-untyped-call]
            opt.step()
            total += loss.item() * idx.numel()
        if sched is not None:
            sched.step()
        model.eval()
        with torch.no_grad():
            v = float(loss_of(X_va, Y_va))
        train_curve.append(total / n)
        val_curve.append(v)
        if v < best[0]:
            best = (v, epoch, {k: t.clone() for k, t in model.state_dict().items()})
        if bar is not None:
            bar.update(1)
            bar.set_postfix(train=f"{total / n:.4f}", val=f"{v:.4f}")
        if epoch - best[1] >= patience or time.perf_counter() - start > time_limit:
            break
    if bar is not None:
        bar.close()
    model.load_state_dict(best[2])
    model.eval()
    with torch.no_grad():
        resid = (Y_tr - model(X_tr)).double().numpy()
    S = np.cov(resid.T, bias=True)
    S = 0.5 * (S + S.T)
    return TrainResult(model=model, train_loss=train_curve, val_loss=val_curve, best_epoch=best[1],
                       val_rmse=float(math.sqrt(best[0])), residual_cov=S, seconds=time.perf_counter() - start,
                       n_train=int(tr.sum()), n_val=int(val.sum()), weight_decay=float(weight_decay))


__all__ = ["ARCHS", "ARCH_SPECS", "ArchSpec", "DynamicsNet", "activate", "activate_grad", "TrainResult", "arm_layout", "network_inputs", "train_network"]

"""The neural-network prior (docs/method.md, "Priors as NIW parameters"): a
trained dynamics network
(:mod:`adaptmpc.priors.dynamics_net`, saved as data:
:mod:`adaptmpc.priors.serialization`) linearised at every step. torch is
imported when a prior is loaded."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from adaptmpc._checks import float64
from adaptmpc.priors.base import DEFAULT_NETWORK_ALPHA, LinearisedPrior, PriorContext


def _core_network(module: Any, dx: int, du: int, activation: str) -> Any:
    """The core's evaluator of a loaded network's module (its weights, as
    float64 arrays)."""
    from adaptmpc import _core

    def arr(t: Any) -> np.ndarray:
        return np.ascontiguousarray(t.detach().numpy(), dtype=np.float64)

    return _core.DynamicsMLP(dx, du, bool(module.context), activation, arr(module.l1.weight), arr(module.l1.bias),
                             arr(module.l2.weight), arr(module.l2.bias), arr(module.l3.weight), arr(module.l3.bias),
                             arr(module.in_mean), arr(module.in_std), arr(module.acc_mean), arr(module.acc_std),
                             arr(module.base), arr(module.gain))


class NetworkPrior(LinearisedPrior):
    """A neural-network dynamics model as the prior (docs/method.md): at every
    step the network is linearised at the current (x_t, u_t) (network
    #2 also reads x_{t-1}, u_{t-1}), x' ~ f + J ([x; u] - [x_t; u_t]), and

        mu_bar    = [x_t; u_t; f],
        Sigma_bar = [[alpha I, alpha J^T], [alpha J, alpha J J^T + S']],

    Phi = n0 Sigma_bar, mu0 = mu_bar, m = n0 = 1, with S' the covariance of
    the network's residuals on its training data (from the saved file).
    ``alpha`` is the prior's spread in [x; u]: how far from the linearisation
    point the prior vouches for its Jacobian, and so its weight against the
    recent data in every direction they do not cover.

    Before the first transition (no x_{t-1}) the context is (x_t, 0), the
    arm at rest, as in training.

    Args:
        path: a network prior written by ``adaptmpc train-prior`` (any of
            its files: the weights, ``NAME.safetensors``, with the JSON
            manifest beside them).
        alpha: the strength parameter (see above).
        trust_code: read a prior of an earlier version (TorchScript only)
            that the package does not ship; loading TorchScript runs the
            code the file holds (:func:`~adaptmpc.priors.serialization.load_network`).
    """

    def __init__(self, path: str | Path, alpha: float = DEFAULT_NETWORK_ALPHA, n0: float = 1.0, m: float = 1.0, *,
                 trust_code: bool = False) -> None:
        self._load(path, alpha, n0, m, trust_code)

    def _load(self, path: str | Path, alpha: float, n0: float, m: float, trust_code: bool,
              digest: str | None = None) -> None:
        import torch

        from adaptmpc.priors.serialization import load_network, network_digest

        if not (np.isfinite(alpha) and alpha > 0):
            raise ValueError(f"alpha must be finite and > 0, got {alpha}")
        self.path = path
        self.trust_code = trust_code
        self.module, self.manifest = load_network(path, trust_code=trust_code)
        self.digest = network_digest(self.manifest)  # of the files as read (records carry it)
        if digest is not None and self.digest != digest:
            raise ValueError(f"{path}: the network prior changed since it was first loaded ({digest}, now "
                             f"{self.digest}); a copy of a prior reads the same files")
        self._torch = torch
        self.dx, self.du = int(self.manifest["dx"]), int(self.manifest["du"])
        self.dim = 2 * self.dx + self.du
        self.alpha, self.n0, self.m = float(alpha), float(n0), float(m)
        self.S_res = np.asarray(self.module.get_buffer("residual_cov").numpy(), float)
        self.mean = np.asarray(self.module.get_buffer("tuple_mean").numpy(), float)
        self.cov = np.asarray(self.module.get_buffer("tuple_cov").numpy(), float)
        self.arch = str(self.manifest["arch"])
        self._activation = str(self.module.activation)
        self.excluded_task: str | None = self.manifest.get("excluded_task")  # None: trained on every task
        self._mlp = _core_network(self.module, self.dx, self.du, self._activation)

    def __getstate__(self) -> dict[str, Any]:
        # A copy reloads from the file, by its absolute path, and refuses
        # files that changed since (a worker must run the prior its records name).
        return {"path": str(Path(self.path).absolute()), "alpha": self.alpha, "n0": self.n0, "m": self.m,
                "trust_code": self.trust_code, "digest": self.digest}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self._load(Path(state["path"]), state["alpha"], state["n0"], state["m"],
                   bool(state.get("trust_code", False)), state.get("digest"))

    def linearize(self, context: PriorContext) -> tuple[np.ndarray, np.ndarray]:
        """(f, J) of the network at the context: the predicted x_{t+1} and
        d x_{t+1} / d [x_t; u_t], in the core (one C++ call; the module's
        own ``linearize`` is its reference)."""
        x, u = self._current(context)
        if context.x_prev is None or context.u_prev is None:
            xp, up = x, np.zeros(self.du)
        else:
            xp, up = np.asarray(context.x_prev, float), np.asarray(context.u_prev, float)
        f, J = self._mlp.linearize(xp[None], up[None], x[None], u[None])
        return f[0], J[0]

    def linearize_along(self, X_prev: np.ndarray, U_prev: np.ndarray, X: np.ndarray,
                        U: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(f (T, dX), J (T, dX, dX + dU)): the network and its Jacobian at T
        contexts at once, in the core (each row equal to :meth:`linearize`
        of its context). The arguments are checked first (shapes, finite
        values)."""
        X_prev, U_prev, X, U = self._trajectory(X_prev, U_prev, X, U)
        f, J = self._mlp.linearize(X_prev, U_prev, X, U)
        return f, J

    def models_along(self, x: np.ndarray, U: np.ndarray, Fxu: np.ndarray, fc: np.ndarray,
                     first: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray] | None:
        """The plan's models per step from the local model (Fxu, fc) and this
        network linearised along the nominal (the warm start U rolled out
        from x under the local model), in one call of the core; ``first`` is
        the linearisation (f, J) at the step's own context. None when the
        nominal or the network along it is not finite. (What
        :class:`~adaptmpc.controllers.stages.AlongPlan` computes with
        :meth:`linearize_along` for any prior.)"""
        if not (isinstance(first, tuple) and len(first) == 2):
            raise TypeError(f"first must be the pair (f, J) of the step's own linearisation, got {type(first).__name__}")
        args = [float64(name, a) for name, a in (("x", x), ("U", U), ("Fxu", Fxu), ("fc", fc), ("first's f", first[0]),
                                                  ("first's J", first[1]))]
        out: tuple[np.ndarray, np.ndarray] | None = self._mlp.along_plan(*args)
        return out

    def torch_linearize_along(self, X_prev: np.ndarray, U_prev: np.ndarray, X: np.ndarray,
                              U: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The same by the torch module's weights, batched in closed form:
        the reference of :meth:`linearize_along` (the tests hold the two
        together)."""
        from adaptmpc.priors.dynamics_net import activate, activate_grad

        X_prev, U_prev, X, U = self._trajectory(X_prev, U_prev, X, U)
        torch = self._torch
        mod, act = self.module, self._activation
        with torch.inference_mode():
            x, u = torch.from_numpy(X), torch.from_numpy(U)
            if mod.context:
                inputs = torch.cat([torch.from_numpy(X_prev), torch.from_numpy(U_prev), x, u], dim=1)
            else:
                inputs = torch.cat([x, u], dim=1)
            z = (inputs - mod.in_mean) / mod.in_std
            W1, W2, W3 = mod.l1.weight, mod.l2.weight, mod.l3.weight
            z1 = torch.addmm(mod.l1.bias, z, W1.t())
            z2 = torch.addmm(mod.l2.bias, activate(z1, act), W2.t())
            a = torch.addmm(mod.l3.bias, activate(z2, act), W3.t()) * mod.acc_std + mod.acc_mean
            off = int(mod.n_in) - (self.dx + self.du)
            w1 = W1[:, off:] / mod.in_std[off:]                       # (H1, dx + du)
            # From the output side (the 16 accelerations are fewer than the
            # 39 inputs): (T, n_acc, H2) -> (T, n_acc, H1) -> (T, n_acc, dx + du).
            a3 = (mod.acc_std.unsqueeze(1) * W3).unsqueeze(0) * activate_grad(z2, act).unsqueeze(1)
            a2 = torch.matmul(a3, W2) * activate_grad(z1, act).unsqueeze(1)
            da = torch.matmul(a2, w1)                                  # (T, n_acc, dx + du)
            f = mod.integrate(x, a)
            J = mod.base + torch.matmul(mod.gain, da)
        return f.numpy(), J.numpy()

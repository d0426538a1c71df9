"""NumPy reference twins of the C++ core, written for clarity, not speed.

Each function mirrors one routine of :mod:`adaptmpc.core` step by step (same
conventions, schedules and tolerances) so that the tests can hold the two
together on random problems, and the benchmarks can show what the C++ buys.
Nothing in the package's control path imports this module.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

REG_MIN, REG_FACTOR, REG_MAX = 1e-6, 10.0, 1e10


def _sym(A: np.ndarray) -> np.ndarray:
    return 0.5 * (A + A.T)


# ----------------------------------------------------------------------------- LQR


def lqr_backward(F, f, C, c, gamma=1.0, reg=0.0):
    """Twin of :func:`adaptmpc.core.lqr_backward`; returns (K, k, Quu, Vxx, Vx, reg)."""
    while True:
        try:
            return (*_lqr_pass(F, f, C, c, gamma, reg), reg)
        except np.linalg.LinAlgError:
            reg = max(REG_MIN, REG_FACTOR * reg)
            if reg > REG_MAX:
                raise


def _lqr_pass(F, f, C, c, gamma, reg):
    T, dX, n = F.shape
    dU = n - dX
    K = np.zeros((T, dU, dX))
    k = np.zeros((T, dU))
    Quu_out = np.zeros((T, dU, dU))
    Vxx_out = np.zeros((T, dX, dX))
    Vx_out = np.zeros((T, dX))
    Vxx = np.zeros((dX, dX))
    Vx = np.zeros(dX)
    for t in reversed(range(T)):
        Q = _sym(C[t]) + gamma * F[t].T @ Vxx @ F[t]
        q = c[t] + gamma * F[t].T @ (Vx + Vxx @ f[t])
        Quu = Q[dX:, dX:] + reg * np.eye(dU)
        Qux = Q[dX:, :dX]
        np.linalg.cholesky(Quu)  # raises LinAlgError when not positive definite
        K[t] = -np.linalg.solve(Quu, Qux)
        k[t] = -np.linalg.solve(Quu, q[dX:])
        Vxx = _sym(Q[:dX, :dX] + Qux.T @ K[t])
        Vx = q[:dX] + Qux.T @ k[t]
        Quu_out[t], Vxx_out[t], Vx_out[t] = Quu, Vxx, Vx
    return K, k, Quu_out, Vxx_out, Vx_out


# ----------------------------------------------------------------------------- cost


@dataclass
class EndEffectorCost:
    """Twin of :class:`adaptmpc.core.EndEffectorCost`."""

    dx: int
    du: int
    point_index: Sequence[int]
    targets: np.ndarray
    R: np.ndarray
    w: float = 1.0
    v: float = 0.01
    alpha: float = 1e-5
    Q: np.ndarray | None = None
    x_ref: np.ndarray | None = None
    terminal_weight: float = 1.0
    _idx: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        self._idx = np.concatenate([np.arange(i, i + 3) for i in self.point_index])
        self.targets = np.asarray(self.targets, dtype=float).reshape(-1, 3)
        if self.Q is None:
            self.Q = np.zeros((self.dx, self.dx))
        if self.x_ref is None:
            self.x_ref = np.zeros(self.dx)

    def error(self, x):
        return x[self._idx] - self.targets.ravel()

    def state_value(self, x):
        e = self.error(x)
        d2 = e @ e
        r = x - self.x_ref
        return self.w * d2 + self.v * np.log(d2 + self.alpha) + 0.5 * r @ self.Q @ r

    def stage(self, x, u):
        return self.state_value(x) + 0.5 * u @ self.R @ u

    def terminal(self, x):
        return self.terminal_weight * self.state_value(x)

    def state_gradient(self, x):
        e = self.error(x)
        s = e @ e + self.alpha
        g = self.Q @ (x - self.x_ref)
        g[self._idx] += 2.0 * (self.w + self.v / s) * e
        return g

    def state_hessian_exact(self, x):
        e = self.error(x)
        s = e @ e + self.alpha
        H = self.Q.copy()
        H[np.ix_(self._idx, self._idx)] += 2.0 * (self.w + self.v / s) * np.eye(e.size) - 4.0 * self.v * np.outer(e, e) / s**2
        return H

    def state_hessian(self, x):
        """The exact Hessian with its curvature along e clipped at zero."""
        e = self.error(x)
        d2 = e @ e
        s = d2 + self.alpha
        a = 2.0 * (self.w + self.v / s)
        lam = max(0.0, 2.0 * self.w + 2.0 * self.v * (self.alpha - d2) / s**2)
        b = (lam - a) / d2 if d2 > 0 else 0.0
        H = self.Q.copy()
        H[np.ix_(self._idx, self._idx)] += a * np.eye(e.size) + b * np.outer(e, e)
        return H

    def expand(self, x, u):
        n = self.dx + self.du
        g = np.zeros(n)
        H = np.zeros((n, n))
        g[: self.dx] = self.state_gradient(x)
        g[self.dx :] = self.R @ u
        H[: self.dx, : self.dx] = self.state_hessian(x)
        H[self.dx :, self.dx :] = self.R
        return g, H

    def terminal_expand(self, x):
        return self.terminal_weight * self.state_gradient(x), self.terminal_weight * self.state_hessian(x)


# ----------------------------------------------------------------------------- box QP


def box_qp(H, g, lo, hi, x0, max_iter=100, min_grad=1e-8, min_rel_improve=1e-8, step_dec=0.6, min_step=1e-22, armijo=0.1):
    """Twin of :func:`adaptmpc.core.box_qp`; returns (x, status, free, L_free)."""

    def value(x):
        return 0.5 * x @ H @ x + g @ x

    def classify(x):
        grad = g + H @ x
        clamped = ((x <= lo) & (grad > 0)) | ((x >= hi) & (grad < 0))
        return grad, ~clamped

    x = np.clip(x0, lo, hi)
    val = value(x)
    status = 0
    factored = None
    L = None
    for _ in range(max_iter):
        grad, free = classify(x)
        if factored is None or np.any(free != factored):
            factored = free.copy()
            if free.any():
                try:
                    L = np.linalg.cholesky(H[np.ix_(free, free)])
                except np.linalg.LinAlgError:
                    return x, -1, free, None
        if not free.any():
            status = 1
            break
        if np.linalg.norm(grad[free]) < min_grad:
            status = 2
            break
        direction = np.zeros_like(x)
        direction[free] = -np.linalg.solve(H[np.ix_(free, free)], grad[free])
        sdotg = direction @ grad
        step = 1.0
        accepted = False
        while step >= min_step:
            xt = np.clip(x + step * direction, lo, hi)
            vt = value(xt)
            if vt - val <= armijo * step * sdotg:
                accepted = True
                break
            step *= step_dec
        if not accepted:
            status = 4
            break
        improvement = val - vt
        x, val = xt, vt
        if improvement < min_rel_improve * abs(val):
            status = 3
            break
    grad, free = classify(x)
    if factored is None or np.any(free != factored):
        if free.any():
            try:
                L = np.linalg.cholesky(H[np.ix_(free, free)])
            except np.linalg.LinAlgError:
                return x, -1, free, None
    return x, status, free, L


# ----------------------------------------------------------------------------- iLQR


@dataclass
class ILQRResult:
    x: np.ndarray
    u: np.ndarray
    K: np.ndarray
    k: np.ndarray
    Quu: np.ndarray
    costs: list
    iterations: int
    status: int
    reg: float


def ilqr(x0, F, f, cost, u_init, u_min=None, u_max=None, gamma=1.0, max_iter=20, tol=1e-4,
         reg_init=0.0, reg_min=1e-6, reg_max=1e10, reg_factor=10.0, line_search_steps=10, armijo=1e-4):
    """Twin of :meth:`adaptmpc.core.ILQR.solve` (same schedule and tests)."""
    T, dX, n = F.shape
    dU = n - dX
    bounded = u_min is not None
    lo_u = np.asarray(u_min, float) if bounded else np.full(dU, -np.inf)
    hi_u = np.asarray(u_max, float) if bounded else np.full(dU, np.inf)

    def rollout(X, U, K, k, alpha):
        Xn = np.zeros((T + 1, dX))
        Un = np.zeros((T, dU))
        x = np.array(x0, float)
        J = 0.0
        disc = 1.0
        for t in range(T):
            u = U[t] + alpha * k[t] + K[t] @ (x - X[t])
            if bounded:
                u = np.clip(u, lo_u, hi_u)
            Xn[t], Un[t] = x, u
            J += disc * cost.stage(x, u)
            x = F[t] @ np.concatenate([x, u]) + f[t]
            disc *= gamma
        Xn[T] = x
        J += disc * cost.terminal(x)
        return Xn, Un, J

    def backward(X, U, k_warm, reg):
        K = np.zeros((T, dU, dX))
        k = np.zeros((T, dU))
        Quu_out = np.zeros((T, dU, dU))
        Vx, Vxx = cost.terminal_expand(X[T])
        dV1 = dV2 = 0.0
        for t in reversed(range(T)):
            c, C = cost.expand(X[t], U[t])
            Q = C + gamma * F[t].T @ Vxx @ F[t]
            q = c + gamma * F[t].T @ Vx
            Qxx, Qux, Quu = Q[:dX, :dX], Q[dX:, :dX], Q[dX:, dX:]
            qx, qu = q[:dX], q[dX:]
            Hreg = Quu + reg * np.eye(dU)
            if bounded:
                kt, status, free, _ = box_qp(Hreg, qu, lo_u - U[t], hi_u - U[t], k_warm[t])
                if status == -1:
                    return None
                Kt = np.zeros((dU, dX))
                if free.any():
                    Kt[free] = -np.linalg.solve(Hreg[np.ix_(free, free)], Qux[free])
            else:
                try:
                    np.linalg.cholesky(Hreg)
                except np.linalg.LinAlgError:
                    return None
                kt = -np.linalg.solve(Hreg, qu)
                Kt = -np.linalg.solve(Hreg, Qux)
            K[t], k[t], Quu_out[t] = Kt, kt, Hreg
            Vx = qx + Kt.T @ Quu @ kt + Kt.T @ qu + Qux.T @ kt
            Vxx = Qxx + Kt.T @ Quu @ Kt + Kt.T @ Qux + Qux.T @ Kt
            Vxx = _sym(Vxx)
            dV1 = kt @ qu + gamma * dV1
            dV2 = 0.5 * kt @ Quu @ kt + gamma * dV2
        return K, k, Quu_out, dV1, dV2

    def backward_regularised(X, U, k_warm, reg):
        while True:
            out = backward(X, U, k_warm, reg)
            if out is not None:
                return out, reg
            reg = max(reg_min, reg * reg_factor)
            if reg > reg_max:
                return None, reg

    reg = reg_init
    K = np.zeros((T, dU, dX))
    k = np.zeros((T, dU))
    X, U, J = rollout(np.zeros((T + 1, dX)), np.asarray(u_init, float), K, k, 0.0)
    costs = [J]
    Quu = np.zeros((T, dU, dU))
    if not np.isfinite(J):
        return ILQRResult(X, U, K, k, Quu, costs, 0, 4, reg)
    status = 0
    iterations = 0
    gains_current = False
    for _ in range(max_iter):
        out, reg = backward_regularised(X, U, k, reg)
        if out is None:
            return ILQRResult(X, U, K, k, Quu, costs, iterations, 3, reg)
        K, k, Quu, dV1, dV2 = out
        gains_current = True
        if -(dV1 + dV2) <= tol * abs(J):
            status = 1
            break
        accepted = False
        alpha = 1.0
        for _s in range(line_search_steps):
            Xn, Un, Jn = rollout(X, U, K, k, alpha)
            expected = -(alpha * dV1 + alpha * alpha * dV2)
            if np.isfinite(Jn) and Jn < J and (J - Jn) >= armijo * expected:
                accepted = True
                break
            alpha *= 0.5
        iterations += 1
        if not accepted:
            reg = max(reg_min, reg * reg_factor)
            if reg > reg_max:
                status = 2
                break
            continue
        improvement = J - Jn
        X, U, J = Xn, Un, Jn
        costs.append(J)
        gains_current = False
        reg /= reg_factor
        if reg < reg_min:
            reg = 0.0
        if improvement < tol * abs(J):
            status = 1
            break
    if not gains_current:
        k = np.zeros_like(k)  # the nominal already contains the last step
    return ILQRResult(X, U, K, k, Quu, costs, iterations, status, reg)


# ----------------------------------------------------------------------------- NIW


class OnlineNIW:
    """Twin of :class:`adaptmpc.core.OnlineNIW`."""

    def __init__(self, dim):
        self.mean = np.zeros(dim)
        self.second_moment = np.zeros((dim, dim))

    def reset(self, mean, second_moment):
        self.mean = np.array(mean, float)
        self.second_moment = _sym(np.array(second_moment, float))

    def update(self, p, beta):
        self.mean = beta * self.mean + (1 - beta) * p
        self.second_moment = beta * self.second_moment + (1 - beta) * np.outer(p, p)

    @property
    def cov(self):
        return self.second_moment - np.outer(self.mean, self.mean)


def niw_map(mu_hat, S_hat, N, Phi, mu0, m, n0):
    """Twin of :func:`adaptmpc.core.niw_map`."""
    diff = mu_hat - mu0
    Sigma = (Phi + N * S_hat + (N * m / (N + m)) * np.outer(diff, diff)) / (N + n0)
    mu = (m * mu0 + N * mu_hat) / (m + N)
    return mu, _sym(Sigma)


def condition_gaussian(mu, Sigma, n_in, ridge=1e-6):
    """Twin of :func:`adaptmpc.core.condition_gaussian`."""
    Saa = Sigma[:n_in, :n_in] + ridge * np.eye(n_in)
    Sba = Sigma[n_in:, :n_in]
    Fxu = np.linalg.solve(Saa, Sba.T).T
    fc = mu[n_in:] - Fxu @ mu[:n_in]
    F = _sym(Sigma[n_in:, n_in:] - Fxu @ Saa @ Fxu.T)
    return Fxu, fc, F


def predict(mu, Sigma, n_in, a, scale=1.0, ridge=1e-6):
    """E[b | a] under N(mu, scale * Sigma) with the ridge on the a block."""
    Saa = scale * Sigma[:n_in, :n_in] + ridge * np.eye(n_in)
    return mu[n_in:] + scale * Sigma[n_in:, :n_in] @ np.linalg.solve(Saa, a - mu[:n_in])


def adapt_forgetting(mu_hat, S_hat, mu0, Phi, n0, xu_prev, x, eta0=8.0, nu0=1.0,
                     beta_bounds=(0.1, 0.99), n_bounds=(0.1, 1e4), ridge=1e-6, eps=1e-12):
    """Twin of :func:`adaptmpc.core.adapt_forgetting`."""
    n_in = xu_prev.shape[0]
    e_emp = float(np.sum((predict(mu_hat, S_hat, n_in, xu_prev, 1.0, ridge) - x) ** 2))
    e_pri = float(np.sum((predict(mu0, Phi, n_in, xu_prev, 1.0 / n0, ridge) - x) ** 2))
    rho = (e_emp + eps) / (e_pri + eps)
    beta = float(np.clip(1.0 - eta0 * rho, *beta_bounds))
    N = float(np.clip(nu0 / rho, *n_bounds))
    return beta, N, rho, e_emp, e_pri

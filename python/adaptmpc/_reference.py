"""NumPy reference twins of the C++ core, written for clarity, not speed.

Each function mirrors one routine of :mod:`adaptmpc.core` step by step (same
conventions, schedules and tolerances) so that the tests can hold the two
together on random problems, and the benchmarks can show what the C++ buys.
Nothing in the package's control path imports this module.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np
from numpy.typing import NDArray

from adaptmpc.core import REG_FACTOR, REG_MAX, REG_MIN, RHO_GUARD, ForgettingOptions

A = NDArray[Any]  # the twins are written for clarity; their arrays are float64


def _sym(M: A) -> A:
    out: A = 0.5 * (M + M.T)
    return out


# ----------------------------------------------------------------------------- LQR


def lqr_backward(F: A, f: A, C: A, c: A, gamma: float = 1.0, reg: float = 0.0) -> tuple[A, A, A, A, A, float]:
    """Twin of :func:`adaptmpc.core.lqr_backward`; returns (K, k, Quu, Vxx, Vx, reg)."""
    while True:
        try:
            K, k, Quu, Vxx, Vx = _lqr_pass(F, f, C, c, gamma, reg)
            return K, k, Quu, Vxx, Vx, reg
        except np.linalg.LinAlgError:
            reg = max(REG_MIN, REG_FACTOR * reg)
            if reg > REG_MAX:
                raise


def _lqr_pass(F: A, f: A, C: A, c: A, gamma: float, reg: float) -> tuple[A, A, A, A, A]:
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
    targets: A
    R: A
    w: float = 1.0
    v: float = 0.01
    alpha: float = 1e-5
    Q: A | None = None
    x_ref: A | None = None
    terminal_weight: float = 1.0
    _idx: NDArray[np.intp] = field(init=False, repr=False)
    _Q: A = field(init=False, repr=False)
    _xr: A = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self._idx = np.concatenate([np.arange(i, i + 3) for i in self.point_index])
        self.targets = np.asarray(self.targets, dtype=float).reshape(-1, 3)
        self._Q = np.zeros((self.dx, self.dx)) if self.Q is None else np.asarray(self.Q, float)
        self._xr = np.zeros(self.dx) if self.x_ref is None else np.asarray(self.x_ref, float)

    def error(self, x: A) -> A:
        out: A = x[self._idx] - self.targets.ravel()
        return out

    def state_value(self, x: A) -> float:
        e = self.error(x)
        d2 = e @ e
        r = x - self._xr
        return float(self.w * d2 + self.v * np.log(d2 + self.alpha) + 0.5 * r @ self._Q @ r)

    def stage(self, x: A, u: A) -> float:
        return float(self.state_value(x) + 0.5 * u @ self.R @ u)

    def terminal(self, x: A) -> float:
        return self.terminal_weight * self.state_value(x)

    def state_gradient(self, x: A) -> A:
        e = self.error(x)
        s = e @ e + self.alpha
        g: A = self._Q @ (x - self._xr)
        g[self._idx] += 2.0 * (self.w + self.v / s) * e
        return g

    def state_hessian_exact(self, x: A) -> A:
        e = self.error(x)
        s = e @ e + self.alpha
        H = self._Q.copy()
        H[np.ix_(self._idx, self._idx)] += 2.0 * (self.w + self.v / s) * np.eye(e.size) - 4.0 * self.v * np.outer(e, e) / s**2
        return H

    def state_hessian(self, x: A) -> A:
        """The exact Hessian with its curvature along e clipped at zero."""
        e = self.error(x)
        d2 = float(e @ e)
        s = d2 + self.alpha
        a = 2.0 * (self.w + self.v / s)
        lam = max(0.0, 2.0 * self.w + 2.0 * self.v * (self.alpha - d2) / s**2)
        b = (lam - a) / d2 if d2 > 0 else 0.0
        H = self._Q.copy()
        H[np.ix_(self._idx, self._idx)] += a * np.eye(e.size) + b * np.outer(e, e)
        return H

    def expand(self, x: A, u: A) -> tuple[A, A]:
        n = self.dx + self.du
        g = np.zeros(n)
        H = np.zeros((n, n))
        g[: self.dx] = self.state_gradient(x)
        g[self.dx :] = self.R @ u
        H[: self.dx, : self.dx] = self.state_hessian(x)
        H[self.dx :, self.dx :] = self.R
        return g, H

    def terminal_expand(self, x: A) -> tuple[A, A]:
        return self.terminal_weight * self.state_gradient(x), self.terminal_weight * self.state_hessian(x)


# ----------------------------------------------------------------------------- box QP


def box_qp(H: A, g: A, lo: A, hi: A, x0: A, max_iter: int = 100, min_grad: float = 1e-8, min_rel_improve: float = 1e-8,
           step_dec: float = 0.6, min_step: float = 1e-22, armijo: float = 0.1) -> tuple[A, int, NDArray[np.bool_], A | None]:
    """Twin of :func:`adaptmpc.core.box_qp`; returns (x, status, free, L_free).
    Refuses, as the core does, a lower bound of +inf or an upper one of -inf
    (no x meets it)."""
    for name, bound, bad in (("lower", lo, np.inf), ("upper", hi, -np.inf)):
        hit = np.flatnonzero(np.asarray(bound) == bad)
        if hit.size:
            raise ValueError(f"{name} must be {'< +inf' if bad > 0 else '> -inf'} in every coordinate, got "
                             f"{name}[{hit[0]}] = {bad}")

    def value(x: A) -> float:
        return float(0.5 * x @ H @ x + g @ x)

    def classify(x: A) -> tuple[A, NDArray[np.bool_]]:
        grad = g + H @ x
        clamped = ((x <= lo) & (grad > 0)) | ((x >= hi) & (grad < 0))
        return grad, ~clamped

    x = np.clip(x0, lo, hi)
    val = value(x)
    status = 0
    factored: NDArray[np.bool_] | None = None
    L: A | None = None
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
        direction: A = np.zeros_like(x)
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
    costs: list[float]
    iterations: int
    status: int
    reg: float


def ilqr(x0: A, F: A, f: A, cost: EndEffectorCost, u_init: A, u_min: A | None = None, u_max: A | None = None,
         gamma: float = 1.0, max_iter: int = 20, tol: float = 1e-4, reg_init: float = 0.0, line_search_steps: int = 10,
         armijo: float = 1e-4) -> ILQRResult:
    """Twin of :meth:`adaptmpc.core.ILQR.solve` (same schedule and tests)."""
    T, dX, n = F.shape
    dU = n - dX
    bounded = u_min is not None
    lo_u = np.asarray(u_min, float) if bounded else np.full(dU, -np.inf)
    hi_u = np.asarray(u_max, float) if bounded else np.full(dU, np.inf)

    def rollout(X: A, U: A, K: A, k: A, alpha: float) -> tuple[A, A, float]:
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

    def backward(X: A, U: A, k_warm: A, reg: float) -> tuple[A, A, A, float, float] | None:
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
            dV1 = float(kt @ qu + gamma * dV1)
            dV2 = float(0.5 * kt @ Quu @ kt + gamma * dV2)
        return K, k, Quu_out, dV1, dV2

    def backward_regularised(X: A, U: A, k_warm: A, reg: float) -> tuple[tuple[A, A, A, float, float] | None, float]:
        while True:
            out = backward(X, U, k_warm, reg)
            if out is not None:
                return out, reg
            reg = max(REG_MIN, reg * REG_FACTOR)
            if reg > REG_MAX:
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
            reg = max(REG_MIN, reg * REG_FACTOR)
            if reg > REG_MAX:
                status = 2
                break
            continue
        improvement = J - Jn
        X, U, J = Xn, Un, Jn
        costs.append(J)
        gains_current = False
        reg /= REG_FACTOR
        if reg < REG_MIN:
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

    def __init__(self, dim: int) -> None:
        self.mean: A = np.zeros(dim)
        self.second_moment: A = np.zeros((dim, dim))

    def reset(self, mean: A, second_moment: A) -> None:
        self.mean = np.array(mean, float)
        self.second_moment = _sym(np.array(second_moment, float))

    def update(self, p: A, beta: float) -> None:
        self.mean = beta * self.mean + (1 - beta) * p
        self.second_moment = beta * self.second_moment + (1 - beta) * np.outer(p, p)

    @property
    def cov(self) -> A:
        out: A = self.second_moment - np.outer(self.mean, self.mean)
        return out


def niw_map(mu_hat: A, S_hat: A, N: float, Phi: A, mu0: A, m: float, n0: float) -> tuple[A, A]:
    """Twin of :func:`adaptmpc.core.niw_map`."""
    diff = mu_hat - mu0
    Sigma = (Phi + N * S_hat + (N * m / (N + m)) * np.outer(diff, diff)) / (N + n0)
    mu = (m * mu0 + N * mu_hat) / (m + N)
    return mu, _sym(Sigma)


def condition_gaussian(mu: A, Sigma: A, n_in: int, ridge: float = 1e-6) -> tuple[A, A, A]:
    """Twin of :func:`adaptmpc.core.condition_gaussian` (raises
    ``numpy.linalg.LinAlgError`` where it raises DegenerateCovarianceError)."""
    Saa = Sigma[:n_in, :n_in] + ridge * np.eye(n_in)
    np.linalg.cholesky(Saa)
    Sba = Sigma[n_in:, :n_in]
    Fxu = np.linalg.solve(Saa, Sba.T).T
    fc = mu[n_in:] - Fxu @ mu[:n_in]
    cov = _sym(Sigma[n_in:, n_in:] - Fxu @ Saa @ Fxu.T)
    if np.any(np.diag(cov) < -1e-9 * np.maximum(1.0, np.abs(np.diag(Sigma[n_in:, n_in:])))):
        raise np.linalg.LinAlgError("Sigma is not positive semi-definite")
    return Fxu, fc, cov


def predict(mu: A, Sigma: A, n_in: int, a: A, scale: float = 1.0, ridge: float = 1e-6) -> A:
    """E[b | a] under N(mu, scale * Sigma) with the ridge on the a block."""
    Saa = scale * Sigma[:n_in, :n_in] + ridge * np.eye(n_in)
    np.linalg.cholesky(Saa)
    out: A = mu[n_in:] + scale * Sigma[n_in:, :n_in] @ np.linalg.solve(Saa, a - mu[:n_in])
    return out


def adapt_forgetting(mu_hat: A, S_hat: A, mu0: A, Phi: A, n0: float, xu_prev: A, x: A,
                     options: ForgettingOptions = ForgettingOptions()) -> tuple[float, float, float, float, float]:
    """Twin of :func:`adaptmpc.core.adapt_forgetting`."""
    n_in = xu_prev.shape[0]
    e_emp = float(np.sum((predict(mu_hat, S_hat, n_in, xu_prev, 1.0, options.ridge) - x) ** 2))
    e_pri = float(np.sum((predict(mu0, Phi, n_in, xu_prev, 1.0 / n0, options.ridge) - x) ** 2))
    rho = (e_emp + RHO_GUARD) / (e_pri + RHO_GUARD)
    beta = float(np.clip(1.0 - options.eta0 * rho, *options.beta_bounds))
    N = float(np.clip(options.nu0 / rho, *options.n_bounds))
    return beta, N, rho, e_emp, e_pri


class AdaptiveEstimator:
    """Twin of :class:`adaptmpc.core.AdaptiveEstimator`: the moments, the
    forgetting rule and the posterior, one step at a time."""

    def __init__(self, dx: int, du: int, options: ForgettingOptions = ForgettingOptions()) -> None:
        self.dx, self.du, self.options = dx, du, options
        self.moments = OnlineNIW(2 * dx + du)
        self.beta, self.N = options.beta_init, options.n_init
        self.last: tuple[float, float, float, float, float] = (self.beta, self.N, np.nan, np.nan, np.nan)
        self.fell_back = False

    def reset(self, mean: A, cov: A) -> None:
        self.moments.reset(mean, cov + np.outer(mean, mean))
        self.beta, self.N = self.options.beta_init, self.options.n_init
        self.last = (self.beta, self.N, np.nan, np.nan, np.nan)
        self.fell_back = False

    def step(self, p: A, Phi: A, mu0: A, m: float, n0: float) -> tuple[A, A, A]:
        n_in = self.dx + self.du
        first = self.options.order == "predict-first"
        if not first:  # the paper's order: the moments see p_t before they predict x_t
            self.moments.update(p, self.beta)
        try:
            self.last = adapt_forgetting(self.moments.mean, self.moments.cov, mu0, Phi, n0, p[:n_in], p[n_in:],
                                         self.options)
            self.beta, self.N = self.last[0], self.last[1]
            self.fell_back = False
        except np.linalg.LinAlgError:
            self.beta, self.N = self.options.beta_bounds[0], self.options.n_bounds[0]
            self.last = (self.beta, self.N, np.nan, np.nan, np.nan)
            self.fell_back = True
        if first:  # an honest prediction: p_t joins with the beta it has just set
            self.moments.update(p, self.beta)
        return self._dynamics(Phi, mu0, m, n0)

    def posterior(self, Phi: A, mu0: A, m: float, n0: float) -> tuple[A, A, A]:
        self.last = (self.beta, self.N, np.nan, np.nan, np.nan)
        self.fell_back = False
        return self._dynamics(Phi, mu0, m, n0)

    def _dynamics(self, Phi: A, mu0: A, m: float, n0: float) -> tuple[A, A, A]:
        mu, Sigma = niw_map(self.moments.mean, self.moments.cov, self.N, Phi, mu0, m, n0)
        return condition_gaussian(mu, Sigma, self.dx + self.du, self.options.ridge)


# ----------------------------------------------------------------------------- the plan's models


def rollout(x0: A, F: A, f: A, U: A) -> A | None:
    """X (T+1, dX) under one model or a stack (None when a state is not finite)."""
    T, dx = U.shape[0], x0.shape[0]
    F = np.broadcast_to(F, (T, *F.shape[-2:])) if F.ndim == 2 else F
    f = np.broadcast_to(f, (T, f.shape[-1])) if f.ndim == 1 else f
    X = np.empty((T + 1, dx))
    X[0] = x0
    with np.errstate(all="ignore"):
        for t in range(T):
            X[t + 1] = F[t, :, :dx] @ X[t] + F[t, :, dx:] @ U[t] + f[t]
            if not np.all(np.isfinite(X[t + 1])):
                return None
    return X


def shift_along(Fxu: A, fc: A, fk: A, J: A, X: A, U: A) -> tuple[A, A]:
    """F_t = Fxu + (J_t - J_0), f_t = fc + (c_t - c_0), c_t = fk_t - J_t [X_t; U_t]."""
    c = fk - np.einsum("tij,tj->ti", J, np.concatenate([X, U], axis=1))
    return Fxu + (J - J[0]), fc + (c - c[0])


def points_rows(layout: tuple[int, int, int, int, int, int], F: A, f: A, Qn: A, P: A, J: A) -> tuple[A, A]:
    """The points' rows from the kinematics (see adaptmpc.core.plan.points_rows)."""
    q0, dq0, nq, p0, v0, npt = layout
    if npt % 3:
        raise ValueError(f"layout: 3P, the points' coordinates, must be a multiple of 3, got {tuple(layout)}")
    q, dq, pts, vel = slice(q0, q0 + nq), slice(dq0, dq0 + nq), slice(p0, p0 + npt), slice(v0, v0 + npt)
    out_F, out_f = F.copy(), f.copy()
    out_F[:, pts] = np.einsum("tpq,tqz->tpz", J, F[:, q])
    out_f[:, pts] = P - np.einsum("tpq,tq->tp", J, Qn) + np.einsum("tpq,tq->tp", J, f[:, q])
    out_F[:, vel] = np.einsum("tpq,tqz->tpz", J, F[:, dq])
    out_f[:, vel] = np.einsum("tpq,tq->tp", J, f[:, dq])
    return out_F, out_f

"""Tolerances for holding the core to its NumPy twins, from the problem's
conditioning (a helper of the tests, not a test).

The core and its twin run the same algorithm with different rounding (the
core built with FMA or without, Eigen's vector widths, NumPy's BLAS): each
is backward stable, its result the exact one of inputs perturbed by a few
units in the last place, so the two differ by about eps times the problem's
condition number, and by no fixed amount: a fixed rtol holds on the CPU it
was tuned on (an AVX2 build moved a step of the estimator by 1.5e-7 against
an rtol of 1e-8). The rule here::

    tol = C * eps * steps * kappa

- kappa of a solve (Cholesky, LU) is np.linalg.cond of the matrix solved
  against, the largest of them; the results are compared normwise
  (max |got - want| <= tol * max |want|), which is what that bound is
  about: one small entry of a result may have a large relative error.
- a sum or product with no solve (A z + b, D - mu mu^T) has the
  componentwise condition number sum |terms| / |sum|: each entry's error is
  bounded relative to the absolute values of its terms, so its tolerance is
  C * eps * (|A| |z| + |b|), an absolute one entry by entry (an entry whose
  terms cancel gets the size of its terms, not its own).
- steps counts the operations chained (a horizon, the iterations of an
  iLQR solve, a run of estimator steps), each adding its rounding to what
  it is given.
- where the routine's own arithmetic amplifies rounding beyond a solve,
  kappa says so: the forgetting rule's squared errors |pred - x|^2 cancel
  (:func:`forgetting_tol`; its predictions to the effective conditioning
  of their right-hand sides), the end-effector cost's derivatives are sharp
  near the target (:func:`cost_sharpness`, a factor of an iLQR solve's
  kappa), the affine terms of LQR cancel (:func:`lqr_tolerances`).
- C = 1e3 covers the dimension factors of the bounds (n eps for a dot
  product of n terms, n <= 40 here) and leaves a margin: over 800 examples
  per routine (tests/core/test_properties.py and the twin tests, Hypothesis'
  "thorough" profile, twice) the largest error seen was 4 % of its
  tolerance, most below 0.3 %; and a tolerance stays far below the error a
  wrong formula makes (a twin changed by 1e-9 relative fails them).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

EPS = float(np.finfo(np.float64).eps)
C = 1e3
GAMMA = C * EPS  # the unit of the forward error bounds (C eps per rounding, |terms| each)


def cond(*matrices: Any) -> float:
    """The largest 2-norm condition number of the matrices (a stack (..., n, n)
    counts each of its matrices); at least 1."""
    worst = 1.0
    for M in matrices:
        M = np.asarray(M, dtype=float)
        if M.size:
            worst = max(worst, float(np.max(np.linalg.cond(M.reshape(-1, *M.shape[-2:])))))
    return worst


def solve_tol(*matrices: Any, steps: float = 1) -> float:
    """C eps steps kappa for results of solves against ``matrices``."""
    return C * EPS * max(1, steps) * cond(*matrices)


def sum_tol(magnitude: Any, steps: float = 1) -> np.ndarray:
    """C eps steps |terms|: entry-by-entry tolerances of sums whose terms
    have the absolute values ``magnitude`` (summed entry by entry)."""
    return C * EPS * max(1, steps) * np.abs(np.asarray(magnitude, dtype=float))


def assert_twin(got: Any, want: Any, rtol: float = 0.0, atol: Any = 0.0, *, scale: float = 0.0,
                err_msg: str = "") -> None:
    """|got - want| <= atol + rtol * max(max |want|, scale), entry by entry
    (normwise in rtol; ``atol`` may be an array of per-entry tolerances)."""
    got, want = np.asarray(got, dtype=float), np.asarray(want, dtype=float)
    assert got.shape == want.shape, f"{err_msg}: shapes {got.shape} and {want.shape}"
    nan = np.isnan(want)
    np.testing.assert_array_equal(np.isnan(got), nan, err_msg=f"{err_msg}: NaN in one and not the other")
    got, want = np.where(nan, 0.0, got), np.where(nan, 0.0, want)
    size = max(float(np.max(np.abs(want), initial=0.0)), scale)
    bound = np.asarray(atol, dtype=float) + rtol * size
    excess = np.abs(got - want) - bound
    if np.any(excess > 0):
        i = np.unravel_index(int(np.argmax(excess)), excess.shape) if excess.ndim else ()
        raise AssertionError(f"{err_msg}: |got - want| = {abs(got[i] - want[i]):.3g} at {i} exceeds the "
                             f"conditioning's tolerance {np.broadcast_to(bound, excess.shape)[i]:.3g} "
                             f"(rtol {rtol:.3g} of {size:.3g})")


# ----------------------------------------------------------------------------- the estimator's forgetting rule


def _prediction(mu: np.ndarray, Sigma: np.ndarray, n_in: int, a: np.ndarray, scale: float,
                ridge: float) -> tuple[np.ndarray, float]:
    """E[b | a] = mu_b + G (a - mu_a), G = Sba A^-1, A = scale Saa + ridge I,
    under N(mu, scale Sigma), and the size its rounding is relative to.

    A backward stable solve is exact for A + dA, |dA| <= eps |A|, which
    moves the prediction by G dA w (w = A^-1 (a - mu_a)): the size is
    |mu_b| + |G| (|A| |w| + |a| + |mu_a|) (2-norms). This is the solve's
    conditioning for this right-hand side (its effective condition number):
    cond(A) |G| |a - mu_a| bounds it, but a right-hand side in the
    directions the data span (A's large eigenvalues), as the tuples are,
    leaves |A| |w| near |a - mu_a| however small A's smallest eigenvalue
    (the ridge) is."""
    A = scale * Sigma[:n_in, :n_in] + ridge * np.eye(n_in)
    G = np.linalg.solve(A, scale * Sigma[n_in:, :n_in].T).T
    w = np.linalg.solve(A, a - mu[:n_in])
    pred = mu[n_in:] + G @ (a - mu[:n_in])
    size = float(np.linalg.norm(mu[n_in:]) + np.linalg.norm(G, 2) * (np.linalg.norm(A, 2) * np.linalg.norm(w)
                                                                        + np.linalg.norm(a) + np.linalg.norm(mu[:n_in])))
    return pred, size


def forgetting_tol(mu_hat: Any, S_hat: Any, mu0: Any, Phi: Any, n0: float, xu_prev: Any, x: Any, options: Any,
                   steps: float = 1) -> np.ndarray:
    """Tolerances of (beta, N, rho, err_emp, err_prior) of
    :func:`adaptmpc.core.adapt_forgetting`, from its two predictions and
    the cancellation in the squared errors |pred - x|^2: a prediction off by
    delta (C eps steps times its size and |x|; steps > 1 for inputs that
    carry the rounding of earlier steps) moves its error by up to
    2 |pred - x| delta + delta^2 and rho by the relative changes of both
    (err + RHO_GUARD); beta = clip(1 - eta0 rho) and N = clip(nu0/rho) move
    by what that interval of rho gives them (nothing where both ends clip)."""
    from adaptmpc.core import RHO_GUARD

    mu_hat, S_hat, mu0, Phi = (np.asarray(a, dtype=float) for a in (mu_hat, S_hat, mu0, Phi))
    xu_prev, x = np.asarray(xu_prev, dtype=float), np.asarray(x, dtype=float)
    n_in = xu_prev.shape[0]
    err, d_err = [], []
    for mu, Sigma, scale in ((mu_hat, S_hat, 1.0), (mu0, Phi, 1.0 / n0)):
        pred, size = _prediction(mu, Sigma, n_in, xu_prev, scale, options.ridge)
        delta = C * EPS * max(1, steps) * (size + float(np.linalg.norm(x)))
        dist = float(np.linalg.norm(pred - x))
        err.append(dist * dist)
        d_err.append(2.0 * dist * delta + delta * delta + C * EPS * dist * dist)
    rel = d_err[0] / (err[0] + RHO_GUARD) + d_err[1] / (err[1] + RHO_GUARD) + C * EPS
    rel *= 1.0 + rel  # a first-order bound, widened while rel is not small
    rho = (err[0] + RHO_GUARD) / (err[1] + RHO_GUARD)
    lo, hi = rho * max(1.0 - rel, 0.0), rho * (1.0 + rel)
    (b_lo, b_hi), (n_lo, n_hi) = options.beta_bounds, options.n_bounds

    def beta(r: float) -> float:
        return min(max(1.0 - options.eta0 * r, b_lo), b_hi)

    def N(r: float) -> float:
        return min(max(options.nu0 / r, n_lo), n_hi) if r > 0 else n_hi

    return np.array([beta(lo) - beta(hi) + C * EPS, N(lo) - N(hi) + C * EPS * N(rho), rho * rel, d_err[0], d_err[1]])


# ----------------------------------------------------------------------------- a run of estimator steps


class StepTolerance(NamedTuple):
    """Tolerances of one :meth:`adaptmpc.core.AdaptiveEstimator.step`
    against its twin: rtol of the dynamics (Fxu, fc, cov), compared
    normwise at the sizes ``scales`` (fc: what it sums; cov: the posterior
    Sigma, of which it is a Schur complement), and the forgetting tuple's
    absolute tolerances."""

    rtol: float
    scales: tuple[float, float, float]
    forgetting: np.ndarray


def estimator_twin_step(twin: Any, steps: int, carried: float, p: Any, Phi: Any, mu0: Any, m: float,
                        n0: float) -> tuple[tuple[np.ndarray, np.ndarray, np.ndarray], StepTolerance, float]:
    """Runs ``twin.step`` (an :class:`adaptmpc._reference.AdaptiveEstimator`)
    and returns its dynamics, their tolerances and what the run carries
    after it.

    The run's rounding adds up over its ``steps``: each step's rule to its
    own predictions' conditioning (:func:`forgetting_tol`), its dynamics
    through the posterior's kappa (Sigma_aa + ridge I is solved against;
    cov, a Schur complement, is as good as the whole Sigma), with this
    step's N off by its tolerance and the moments off by ``carried``: the
    betas' tolerances so far, summed (0 at the start; a beta off by d moves
    the moments by d times their terms). That perturbation of the moments
    is not fed back into the later steps' rules: bounded in absolute values
    step after step it compounds geometrically (each step's cancellation
    amplifies the last one's bound), to 1e10 times the errors seen after
    twelve steps and to overflow in some runs, where the core and its twin
    agree to rounding at every step."""
    import copy

    from adaptmpc._reference import niw_map

    p = np.asarray(p, dtype=float)
    n_in = twin.dx + twin.du
    options = twin.options
    moments = copy.deepcopy(twin.moments)  # what the rule predicts with
    if options.order != "predict-first":
        moments.update(p, twin.beta)
    want = twin.step(p, Phi, mu0, m, n0)
    if twin.fell_back:
        forgetting = np.zeros(5)  # beta and N at their bounds in both, rho and the errors NaN
    else:
        forgetting = forgetting_tol(moments.mean, moments.cov, mu0, Phi, n0, p[:n_in], p[n_in:], options, steps)
    mu, Sigma = niw_map(twin.moments.mean, twin.moments.cov, twin.N, np.asarray(Phi, float), np.asarray(mu0, float),
                        m, n0)
    Sigma[:n_in, :n_in] += options.ridge * np.eye(n_in)
    carried += float(forgetting[0])
    rtol = cond(Sigma) * (C * EPS * steps + carried + float(forgetting[1]) / max(twin.N, 1e-300))
    Fxu = want[0]
    fc_size = float(np.max(np.abs(mu[n_in:])) + np.max(np.abs(Fxu) @ np.abs(mu[:n_in])))
    return want, StepTolerance(rtol, (0.0, fc_size, float(np.max(np.abs(Sigma)))), forgetting), carried


# ----------------------------------------------------------------------------- LQR and iLQR


def lqr_tolerances(F: Any, f: Any, C_: Any, c: Any, gamma: float, reg: float,
                   twin: tuple[Any, ...]) -> tuple[float, dict[str, float]]:
    """rtol and the sizes to compare :func:`adaptmpc.core.lqr_backward`'s
    K, k, Quu, Vxx and Vx at, from the twin's (K, k, Quu, Vxx, Vx, reg).

    Every step solves against Quu_t, the control block of
    Q_t = C_t + gamma F_t^T V_{t+1} F_t, and V_t is Q_t's Schur complement:
    kappa is the largest cond(Q_t) (reg on its control block), over T steps.
    The affine terms cancel (Vx_t = q_x + Qux^T k_t, k_t = -Quu^-1 q_u with
    q = c + gamma F^T (Vx + Vxx f)), so k and Vx are compared at the size of
    their terms, not their own."""
    F, f, C_, c = (np.asarray(a, dtype=float) for a in (F, f, C_, c))
    K, k, Quu, Vxx, Vx = (np.asarray(a, dtype=float) for a in twin[:5])
    T, dx, n = F.shape
    Q = np.empty((T, n, n))
    k_size = Vx_size = 0.0
    for t in range(T):
        V, v = (Vxx[t + 1], Vx[t + 1]) if t + 1 < T else (np.zeros((dx, dx)), np.zeros(dx))
        Q[t] = 0.5 * (C_[t] + C_[t].T) + gamma * F[t].T @ V @ F[t]
        Q[t, dx:, dx:] += reg * np.eye(n - dx)
        q_terms = np.abs(c[t]) + gamma * np.abs(F[t]).T @ (np.abs(v) + np.abs(V) @ np.abs(f[t]))
        k_size = max(k_size, float(np.linalg.norm(np.linalg.inv(Q[t, dx:, dx:]), 2) * np.max(q_terms[dx:])))
        Vx_size = max(Vx_size, float(np.max(q_terms[:dx] + np.abs(Q[t, dx:, :dx]).T @ np.abs(k[t]))))
    return solve_tol(Q, steps=T), {"K": 0.0, "k": k_size, "Quu": 0.0, "Vxx": 0.0, "Vx": Vx_size}


def cost_sharpness(twin_cost: Any, X: Any) -> float:
    """How much the end-effector cost's derivatives move, relatively, when a
    state on the nominal X (T+1, dX) moves by its rounding: its Hessian
    2 (w + v/s) I + b e e^T (s = |e|^2 + alpha) changes by about
    |x| / sqrt(s) relative, and its clipped direction e/|e| by |x| / |e|
    (|x| the points' and targets' size). 1 + the largest over X: a factor
    of the kappa of an iLQR solve (which differentiates the cost at nominals
    it computed)."""
    X = np.atleast_2d(np.asarray(X, dtype=float))
    size = np.max(np.abs(X[:, twin_cost._idx]), axis=1) + float(np.max(np.abs(twin_cost.targets)))
    worst = 0.0
    for x, sz in zip(X, size):
        e = twin_cost.error(x)
        d2 = float(e @ e)
        s = d2 + twin_cost.alpha
        w, v = twin_cost.w, twin_cost.v
        clipped = 2.0 * w + 2.0 * v * (twin_cost.alpha - d2) / s**2 < 0.0
        worst = max(worst, float(sz / math.sqrt(s)), float(sz / math.sqrt(d2)) if clipped and d2 > 0 else 0.0)
    return 1.0 + worst


# ----------------------------------------------------------------------------- forward error bounds of sums


def rollout_bound(x0: np.ndarray, F: np.ndarray, f: np.ndarray, U: np.ndarray) -> np.ndarray:
    """Entry-by-entry forward error bound of X[t+1] = F_t [X_t; U_t] + f_t:
    the error carried through F_t's state columns plus this step's
    rounding, relative to its terms |F_t| |z_t| + |f_t| (in units of GAMMA
    times those terms; U exact)."""
    T, dx = U.shape[0], x0.shape[0]
    F = np.broadcast_to(F, (T, *F.shape[-2:]))
    f = np.broadcast_to(f, (T, f.shape[-1]))
    from adaptmpc._reference import rollout

    X = rollout(x0, F, f, U)
    dX = np.zeros_like(X)
    for t in range(T):
        z = np.concatenate([X[t], U[t]])
        dX[t + 1] = np.abs(F[t, :, :dx]) @ dX[t] + GAMMA * (np.abs(F[t]) @ np.abs(z) + np.abs(f[t]) + np.abs(X[t + 1]))
    return dX


def shift_bound(Fxu: Any, fc: Any, fk: Any, J: Any, X: Any, U: Any, dfk: Any = 0.0, dJ: Any = 0.0,
                dX: Any = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Forward error bounds of shift_along's F and f: its sums entry by entry
    (c_t = fk_t - J_t z_t, F_t = Fxu + J_t - J_0, f_t = fc + c_t - c_0),
    with the errors dfk, dJ, dX its inputs already carry."""
    Z = np.abs(np.concatenate([X, U], axis=1))
    dZ = np.zeros_like(Z) + np.pad(np.broadcast_to(dX, X.shape), ((0, 0), (0, U.shape[1])))
    dJ = np.broadcast_to(dJ, J.shape)
    c_terms = np.abs(fk) + np.einsum("tij,tj->ti", np.abs(J), Z)
    dc = dfk + np.einsum("tij,tj->ti", dJ, Z) + np.einsum("tij,tj->ti", np.abs(J), dZ) + GAMMA * c_terms
    dF = dJ + dJ[0] + GAMMA * (np.abs(Fxu) + np.abs(J) + np.abs(J[0]))
    df = dc + dc[0] + GAMMA * (np.abs(fc) + c_terms + c_terms[0])
    return dF, df


def cost_bounds(twin: Any, x: np.ndarray, u: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Forward error bounds of the stage value, its gradient and Hessian
    (entry by entry), from e = x_points - targets (which cancels), through
    d^2, s = d^2 + alpha, log s, the coefficients a = 2 (w + v/s), lam and
    b = (lam - a)/d^2, and the quadratic terms."""
    w, v, alpha = twin.w, twin.v, twin.alpha
    idx, Q, R = twin._idx, twin._Q, twin.R
    e = twin.error(x)
    de = GAMMA * (np.abs(x[idx]) + np.abs(twin.targets.ravel()))
    d2 = float(e @ e)
    dd2 = 2 * np.abs(e) @ de + GAMMA * d2
    s = d2 + alpha
    ds = dd2 + GAMMA * s
    r = x - twin._xr
    dr = GAMMA * (np.abs(x) + np.abs(twin._xr))
    aQ, ar = np.abs(Q), np.abs(r)
    value = (w * dd2 + v * (ds / s) + ar @ aQ @ dr
             + GAMMA * (w * d2 + v * abs(math.log(s)) + 0.5 * ar @ aQ @ ar + 0.5 * np.abs(u) @ np.abs(R) @ np.abs(u)))
    a = 2 * (w + v / s)
    da = 2 * v * ds / s**2 + GAMMA * a
    grad = np.zeros(x.size + u.size)
    grad[: x.size] = aQ @ dr + GAMMA * aQ @ ar
    grad[idx] += a * de + np.abs(e) * da + GAMMA * a * np.abs(e)
    grad[x.size:] = GAMMA * np.abs(R) @ np.abs(u)
    lam = 2 * w + 2 * v * (alpha - d2) / s**2
    dlam = 2 * v * (dd2 / s**2 + 2 * abs(alpha - d2) * ds / s**3) + GAMMA * abs(lam)
    n = x.size + u.size
    hess = np.zeros((n, n))
    hess[: x.size, : x.size] = GAMMA * aQ
    Hp = da * np.eye(idx.size)
    if d2 > 0:
        b = (max(lam, 0.0) - a) / d2
        db = (dlam + da) / d2 + abs(b) * dd2 / d2 + GAMMA * abs(b)
        ae = np.abs(e)
        Hp += db * np.outer(ae, ae) + abs(b) * (np.outer(de, ae) + np.outer(ae, de)) + GAMMA * abs(b) * np.outer(ae, ae)
    hess[np.ix_(idx, idx)] += Hp
    hess[x.size:, x.size:] = GAMMA * np.abs(R)
    return value, grad, hess


def network_bound(net: Any, inputs: np.ndarray, d_in: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, float]:
    """Forward error bounds (entry by entry) of the network's f and J at one
    context, by layers: each layer's rounding relative to its terms
    (|W| |h| + |b|) plus the error it is given through |W| and the
    activation's slope (and, for J, its curvature); ``d_in`` the errors the
    inputs already carry. Returns (df, dJ, margin): margin, for ReLU, the
    smallest |pre-activation| over its error (below 1 a unit might switch)."""
    import torch

    from adaptmpc.priors.dynamics_net import activate, activate_grad

    p = {k: v.detach().numpy() for k, v in net.state_dict().items()}
    smooth = net.activation != "relu"
    slope, curve = (1.1, 1.0) if smooth else (1.0, 0.0)
    dx, du = net.dx, net.du
    zin = (inputs - p["in_mean"]) / p["in_std"]
    dz = GAMMA * (np.abs(inputs) + np.abs(p["in_mean"])) / p["in_std"] + GAMMA * np.abs(zin)
    if d_in is not None:
        dz = dz + d_in / p["in_std"]
    W1, W2, W3 = p["l1.weight"], p["l2.weight"], p["l3.weight"]
    z1 = W1 @ zin + p["l1.bias"]
    dz1 = np.abs(W1) @ dz + GAMMA * (np.abs(W1) @ np.abs(zin) + np.abs(p["l1.bias"]))
    h1 = activate(torch.from_numpy(z1), net.activation).numpy()
    dh1 = slope * dz1 + GAMMA * np.abs(h1)
    z2 = W2 @ h1 + p["l2.bias"]
    dz2 = np.abs(W2) @ dh1 + GAMMA * (np.abs(W2) @ np.abs(h1) + np.abs(p["l2.bias"]))
    h2 = activate(torch.from_numpy(z2), net.activation).numpy()
    dh2 = slope * dz2 + GAMMA * np.abs(h2)
    acc_std, base, gain = p["acc_std"], p["base"], p["gain"]
    a = (W3 @ h2 + p["l3.bias"]) * acc_std + p["acc_mean"]
    da = acc_std * (np.abs(W3) @ dh2 + GAMMA * (np.abs(W3) @ np.abs(h2) + np.abs(p["l3.bias"]))) + GAMMA * np.abs(a)
    off = net.n_in - (dx + du)
    xu = inputs[off:]
    dxu = np.zeros(dx + du) if d_in is None else d_in[off:]
    df = np.abs(base) @ dxu + np.abs(gain) @ da + GAMMA * (np.abs(base) @ np.abs(xu) + np.abs(gain) @ np.abs(a))
    g1 = np.abs(activate_grad(torch.from_numpy(z1), net.activation).numpy())
    g2 = np.abs(activate_grad(torch.from_numpy(z2), net.activation).numpy())
    w1 = np.abs(W1[:, off:] / p["in_std"][off:])
    A3 = np.abs(gain) @ (acc_std[:, None] * np.abs(W3))
    chain = A3 @ (g2[:, None] * np.abs(W2)) @ (g1[:, None] * w1)
    curvature = A3 @ ((curve * dz2)[:, None] * np.abs(W2)) @ (g1[:, None] * w1) \
        + A3 @ (g2[:, None] * np.abs(W2)) @ ((curve * dz1)[:, None] * w1)
    dJ = GAMMA * (np.abs(base) + chain) + curvature
    margin = math.inf if smooth else float(min(np.min(np.abs(z1) / dz1), np.min(np.abs(z2) / dz2)))
    return df, dJ, margin


def points_rows_bound(layout: Any, F: Any, f: Any, Qn: Any, P: Any, J: Any) -> tuple[np.ndarray, np.ndarray]:
    """Forward error bounds of points_rows' F and f (layout (q0, dq0, nq,
    p0, v0, 3P)): the points' rows J F_q and P - J Qn + J f_q, their
    velocities' J F_dq and J f_dq, to their terms; the other rows copied (0)."""
    q0, dq0, nq, p0, v0, npt = layout
    q, dq, pts, vel = slice(q0, q0 + nq), slice(dq0, dq0 + nq), slice(p0, p0 + npt), slice(v0, v0 + npt)
    aJ, aF, af = np.abs(J), np.abs(np.asarray(F, dtype=float)), np.abs(np.asarray(f, dtype=float))
    dF, df = np.zeros_like(aF), np.zeros_like(af)
    dF[:, pts] = sum_tol(np.einsum("tpq,tqz->tpz", aJ, aF[:, q]))
    dF[:, vel] = sum_tol(np.einsum("tpq,tqz->tpz", aJ, aF[:, dq]))
    df[:, pts] = sum_tol(np.abs(P) + np.einsum("tpq,tq->tp", aJ, np.abs(Qn) + af[:, q]))
    df[:, vel] = sum_tol(np.einsum("tpq,tq->tp", aJ, af[:, dq]))
    return dF, df


def niw_map_bound(mu_hat: Any, S_hat: Any, N: float, Phi: Any, mu0: Any, m: float,
                  n0: float) -> tuple[np.ndarray, np.ndarray]:
    """Forward error bounds of niw_map's mu and Sigma (sums, no solve), to
    their terms: (m |mu0| + N |mu_hat|)/(m + N) and
    (|Phi| + N |S_hat| + N m/(N + m) |diff| |diff|^T)/(N + n0), where
    diff = mu_hat - mu0 cancels (to |mu_hat| + |mu0|)."""
    mu_hat, mu0 = np.abs(np.asarray(mu_hat, dtype=float)), np.abs(np.asarray(mu0, dtype=float))
    diff = mu_hat + mu0
    Sigma = (np.abs(Phi) + N * np.abs(S_hat) + N * m / (N + m) * np.outer(diff, diff)) / (N + n0)
    return sum_tol((m * mu0 + N * mu_hat) / (m + N)), sum_tol(Sigma)


def conditioning_tolerances(mu: Any, Sigma: Any, n_in: int, ridge: float,
                            Fxu: Any) -> tuple[float, tuple[float, float, float]]:
    """rtol and sizes of condition_gaussian's (Fxu, fc, cov): Sigma_aa +
    ridge I is solved against, and cov, a Schur complement, is as good as
    the whole Sigma (ridge on its a block) is conditioned, at Sigma's size;
    fc = mu_b - Fxu mu_a at the size of its terms."""
    mu, ridged = np.asarray(mu, dtype=float), np.array(Sigma, dtype=float)
    ridged[:n_in, :n_in] += ridge * np.eye(n_in)
    fc_size = float(np.max(np.abs(mu[n_in:]) + np.abs(Fxu) @ np.abs(mu[:n_in])))
    return solve_tol(ridged), (0.0, fc_size, float(np.max(np.abs(ridged))))


def chain_bound(m: Any, Q: Any) -> tuple[float, float]:
    """Absolute tolerances of a kinematic tree's points and Jacobians
    (MuJoCo model m, the held coordinates Q): rotations compose to entries
    of size one, so a point's error is the rounding of every offset on its
    way, at most GAMMA (bodies + joints + 1) times the tree's reach (all
    its offsets, slides and references)."""
    reach = float(np.sum(np.linalg.norm(m.body_pos, axis=1)) + np.sum(np.linalg.norm(m.jnt_pos, axis=1))
                  + np.sum(np.linalg.norm(m.site_pos, axis=1)) + np.sum(np.abs(Q)) + np.sum(np.abs(m.qpos0)))
    depth = m.nbody + m.njnt
    return GAMMA * depth * reach, GAMMA * depth * max(reach, 1.0)

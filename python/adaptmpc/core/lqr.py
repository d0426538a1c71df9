"""The discounted finite-horizon LQR backward pass in absolute coordinates
(:func:`lqr_backward`) and the regularisation schedule of Quu it shares
with the iLQR solver."""

from __future__ import annotations

from dataclasses import dataclass

from numpy.typing import ArrayLike

from adaptmpc import _core
from adaptmpc._checks import FloatArray, float64, real

# The regularisation schedule of Quu (the LQR backward pass and iLQR): raised
# to max(REG_MIN, REG_FACTOR * reg) on a failed factorisation, given up past REG_MAX.
REG_MIN: float = _core.REG_MIN
REG_FACTOR: float = _core.REG_FACTOR
REG_MAX: float = _core.REG_MAX

@dataclass(frozen=True)
class LQRSolution:
    """Result of :func:`lqr_backward`.

    Attributes:
        K: feedback gains, (T, dU, dX); the policy is u_t = K_t x_t + k_t.
        k: feed-forward terms, (T, dU).
        Quu: control Hessians of the Q-function as factorised, i.e. including
            ``reg`` on the diagonal, (T, dU, dU).
        Vxx: value Hessians V_t, (T, dX, dX), symmetric.
        Vx: value gradients, (T, dX).
        reg: the regularisation finally used.
    """

    K: FloatArray
    k: FloatArray
    Quu: FloatArray
    Vxx: FloatArray
    Vx: FloatArray
    reg: float


def lqr_backward(
    F: ArrayLike,
    f: ArrayLike,
    C: ArrayLike,
    c: ArrayLike,
    gamma: float = 1.0,
    reg: float = 0.0,
) -> LQRSolution:
    """Discounted finite-horizon LQR backward pass in absolute coordinates.

    Dynamics x_{t+1} = F_t z_t + f_t with z_t = [x_t; u_t]; stage cost
    1/2 z^T C_t z + z^T c_t; objective sum_t gamma^t cost_t; V_T = 0. The
    recursion (docs/method.md, LQR in absolute coordinates) is::

        Q_t = C_t + gamma F_t^T Vxx_{t+1} F_t
        q_t = c_t + gamma F_t^T (Vx_{t+1} + Vxx_{t+1} f_t)
        K_t = -Quu^{-1} Qux,  k_t = -Quu^{-1} q_u
        Vxx_t = Qxx + Qux^T K_t,  Vx_t = q_x + Qux^T k_t

    Only the symmetric part of each C_t matters (it is a quadratic form), so
    C_t is used as (C_t + C_t^T)/2. ``reg`` is added to the diagonal of every
    Quu. When a Cholesky factorisation fails, reg becomes
    ``max(REG_MIN, REG_FACTOR * reg)`` (1e-6, x10) and the whole pass restarts;
    past ``REG_MAX`` (1e10) :class:`NotPositiveDefiniteError` is raised.

    Args:
        F: (T, dX, dX+dU) dynamics matrices.
        f: (T, dX) dynamics offsets.
        C: (T, dX+dU, dX+dU) cost Hessians.
        c: (T, dX+dU) cost gradients.
        gamma: discount in (0, 1].
        reg: initial regularisation, >= 0.
    """
    K, k, Quu, Vxx, Vx, used = _core.lqr_backward(
        float64("F", F), float64("f", f), float64("C", C), float64("c", c), real("gamma", gamma), real("reg", reg)
    )
    return LQRSolution(K=K, k=k, Quu=Quu, Vxx=Vxx, Vx=Vx, reg=used)


__all__ = ["LQRSolution", "REG_FACTOR", "REG_MAX", "REG_MIN", "lqr_backward"]

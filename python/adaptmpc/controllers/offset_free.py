"""Offset-free MPC's disturbance estimate: the standard remedy a controls
engineer reaches for when a model is biased (an unknown payload, a constant
pull on the tool), here as the peer the online adaptation must beat.

The plan's model is taken to miss a constant *input* disturbance d, a
generalised force that enters as the actions do: x' = F_x x + F_u (u + d) + f.
After each step the residual of the model the last plan applied, bias
included, e = x_t - (F_x x_{t-1} + F_u (u_{t-1} + d) + f), is mapped to the
input space by least squares on the model's F_u over the rows that an
input force moves directly (the joint velocities, when the state's layout is
known; else every row), and integrated: d <- d + gain * argmin |F_u,r w - e_r|
(the estimate stops moving when the biased model predicts those rows). Every
plan step's affine term then carries F_u d, so the plan compensates.

Estimating an input disturbance, rather than adding the raw residual to every
row, keeps the estimate a force: a residual that is mostly contact (the model
is good except where the object meets the fixture) is not fed forward into the
points' rows, where it destabilised a first, naive version. The estimate is
bounded by the actions' limits (anti-windup): a disturbance beyond what the
actuators can cancel is not integrated further. A residual that is not finite
is skipped.
"""

from __future__ import annotations

import math

import numpy as np

from adaptmpc.core import FloatArray


class InputDisturbance:
    """The estimate d (dU,) (see the module docstring).

    Args:
        du: the action's size.
        gain: the integration gain in (0, 1].
        bound: |d| <= bound elementwise (the actions' range).
        rows: the state rows the residual is read on (None: every row).
    """

    def __init__(self, du: int, gain: float, bound: FloatArray | float, rows: slice | None = None) -> None:
        if not (isinstance(gain, (int, float)) and not isinstance(gain, bool) and math.isfinite(gain)
                and 0 < gain <= 1):
            raise ValueError(f"gain must be a number in (0, 1], got {gain!r}")
        self.du, self.gain, self.rows = du, float(gain), rows
        self.bound = np.broadcast_to(np.asarray(bound, dtype=float), (du,)).copy()
        self.d: FloatArray = np.zeros(du)

    def reset(self) -> None:
        self.d = np.zeros(self.du)

    def update(self, x_prev: FloatArray, u_prev: FloatArray, x: FloatArray, F: FloatArray, f: FloatArray) -> None:
        """Integrates the residual of the model (F, f) that the last plan
        applied (its bias included) for the transition (x_prev, u_prev) -> x."""
        dx = F.shape[0]
        with np.errstate(all="ignore"):
            e = x - (F @ np.concatenate([x_prev, u_prev]) + f)
            B = F[:, dx:]
            rows = slice(None) if self.rows is None else self.rows
            Br, er = B[rows], e[rows]
            if not (np.all(np.isfinite(Br)) and np.all(np.isfinite(er))):
                return
            w, *_ = np.linalg.lstsq(Br, er, rcond=None)
        if np.all(np.isfinite(w)):
            self.d = np.clip(self.d + self.gain * w, -self.bound, self.bound)

    def shift(self, F: FloatArray, f: FloatArray) -> FloatArray:
        """The affine terms with the disturbance: f + F_u d (one model or a stack)."""
        dx = F.shape[-2]
        shifted: FloatArray = f + F[..., dx:] @ self.d
        return shifted


__all__ = ["InputDisturbance"]

"""The points' rows of a plan's models from the arm's known kinematics.

A state of the form [q; dq; points; point velocities], where the points are
the forward kinematics of q and their velocities J(q) dq (J the points'
Jacobian), has rows that a learned model need not learn: given its rows for
q' and dq', the points follow. At every plan step k, with q_n the joint
configuration of the nominal's next state and J = J(q_n),

    p' = FK(q_n) + J (q' - q_n),    v' = J dq',

both linear in [x; u] through the model's rows for q' and dq'; the learned
rows for the points are dropped (exact to first order in q' - q_n; v'
leaves out the change of J between q_n and q', (dJ/dq)(q' - q_n) dq'). The arm's kinematics are known for
any real robot (its kinematic model and the held object's tip points); the
dynamics of the joints, contact included, stay learned and adapted.

Why: the network prior's response of the points to the torques is far more
wrong in the closed loop than its joints' (docs/notebook.md, 2026-12-15 and
2026-12-17), and these rows need no learning.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from adaptmpc.core import FloatArray
from adaptmpc.core.plan import points_rows


@dataclass(frozen=True)
class StateLayout:
    """Where the joints, the points and their velocities sit in the state:
    four slices of nq, nq, 3P and 3P entries."""

    q: slice
    dq: slice
    points: slice
    point_velocities: slice

    def check(self, dx: int) -> tuple[int, int]:
        """(nq, 3P) for a state of dx entries; ValueError when the slices do
        not fit it (each a contiguous range within [0, dx), q and dq of one
        length, points and their velocities of one length, a multiple of 3)."""
        slices = (self.q, self.dq, self.points, self.point_velocities)
        for s in slices:
            if not (isinstance(s, slice) and isinstance(s.start, int) and isinstance(s.stop, int)
                    and s.step in (None, 1) and 0 <= s.start < s.stop <= dx):
                raise ValueError(f"the layout's slices must be contiguous ranges within a state of {dx}; got {s!r}")
        ranges = sorted((s.start, s.stop) for s in slices)
        if any(b[0] < a[1] for a, b in zip(ranges, ranges[1:])):
            raise ValueError(f"the layout's slices must not overlap; got {self!r}")
        lengths = [s.stop - s.start for s in slices]
        nq, _, npt, _ = lengths
        if lengths[1] != nq or lengths[3] != npt or npt % 3:
            raise ValueError(f"the layout's slices must give q and dq of one length and points and their "
                             f"velocities of one length, a multiple of 3; got lengths {lengths}")
        return nq, npt


class KinematicsNotFinite(ValueError):
    """The kinematics returned NaN or inf (a numerical failure: the
    controller falls back to the model's own rows)."""


class PointKinematics(Protocol):
    """The arm's kinematics: ``kinematics(q)`` gives the points' positions
    (3P,) and their Jacobian (3P, nq) at configuration q; ``layout`` says
    where they sit in the state. A kinematics may also have
    ``batch(Q)``: the same at the T rows of Q, (T, 3P) and (T, 3P, nq), in
    one call (:func:`kinematic_rows` uses it where there is one)."""

    layout: StateLayout

    def __call__(self, q: FloatArray) -> tuple[FloatArray, FloatArray]: ...


def kinematic_rows(F: FloatArray, f: FloatArray, X_next: FloatArray,
                   kinematics: PointKinematics) -> tuple[FloatArray, FloatArray]:
    """The stacks (F (T, dX, dX + dU), f (T, dX)) with the points' rows
    replaced (see the module docstring); X_next (T, dX) holds the nominal's
    next state of every step (its q is where J is taken). New arrays; the
    inputs are not changed. ValueError for shapes that do not fit or a
    kinematics that returns the wrong shapes; :class:`KinematicsNotFinite`
    (a ValueError) for values that are not finite."""
    F, f, X_next = np.asarray(F, dtype=float), np.asarray(f, dtype=float), np.asarray(X_next, dtype=float)
    if F.ndim != 3 or f.shape != F.shape[:2] or X_next.shape != F.shape[:2]:
        raise ValueError(f"F must be (T, dX, dX + dU) with f and X_next (T, dX); got {F.shape}, {f.shape}, "
                         f"{X_next.shape}")
    layout = kinematics.layout
    nq, npt = layout.check(F.shape[1])
    T = F.shape[0]
    batch = getattr(kinematics, "batch", None)
    if callable(batch):
        P, J = (np.asarray(a, dtype=float) for a in batch(X_next[:, layout.q]))
        if P.shape != (T, npt) or J.shape != (T, npt, nq):
            raise ValueError(f"the kinematics' batch must return positions ({T}, {npt}) and Jacobians ({T}, {npt}, "
                             f"{nq}); got {P.shape} and {J.shape}")
    else:
        P, J = np.empty((T, npt)), np.empty((T, npt, nq))
        for k in range(T):
            p, Jk = kinematics(X_next[k, layout.q])
            p, Jk = np.asarray(p, dtype=float), np.asarray(Jk, dtype=float)
            if p.shape != (npt,) or Jk.shape != (npt, nq):
                raise ValueError(f"the kinematics must return positions ({npt},) and a Jacobian ({npt}, {nq}); "
                                 f"got {p.shape} and {Jk.shape}")
            P[k], J[k] = p, Jk
    if not (np.isfinite(P).all() and np.isfinite(J).all()):
        raise KinematicsNotFinite("the kinematics returned values that are not finite")
    return points_rows(layout_view(layout), F, f, X_next[:, layout.q], P, J)


def layout_view(layout: StateLayout) -> tuple[int, int, int, int, int, int]:
    """(q0, dq0, nq, p0, v0, 3P): where the layout's slices start and how long they are."""
    return (layout.q.start, layout.dq.start, layout.q.stop - layout.q.start, layout.points.start,
            layout.point_velocities.start, layout.points.stop - layout.points.start)


__all__ = ["KinematicsNotFinite", "PointKinematics", "StateLayout", "kinematic_rows", "layout_view"]

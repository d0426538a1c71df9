"""What every controller offers the episode runner (:class:`Controller`),
and the zero-torque baseline."""

from __future__ import annotations

from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike

from adaptmpc.core import FloatArray


class Controller(Protocol):
    """``reset`` at the start of an episode (nothing may be carried over from
    an earlier one; ``seed`` seeds whatever the controller draws at random),
    then ``act`` at every control step."""

    def reset(self, x0: FloatArray, *, seed: int | None = None) -> None: ...

    def act(self, x: FloatArray) -> ArrayLike: ...


class ZeroController:
    """Applies no torque: the baseline that must never succeed.

    Args:
        du: the number of torques.
    """

    def __init__(self, du: int = 7) -> None:
        if isinstance(du, bool) or not isinstance(du, int) or du < 1:
            raise ValueError(f"du must be an integer >= 1, got {du!r}")
        self.du = du

    def reset(self, x0: FloatArray, *, seed: int | None = None) -> None:
        pass

    def act(self, x: FloatArray) -> FloatArray:
        return np.zeros(self.du)


__all__ = ["Controller", "ZeroController"]

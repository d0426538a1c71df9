"""The latency of a control loop as a real-time user judges it: the median
and the tail (99th and 99.9th percentiles, the worst step) of the control
step's time, and how many steps missed a deadline (:class:`StepLatency`);
and :func:`steady_heap`, which keeps Python's cyclic garbage collector from
walking every long-lived object (the network's module, MuJoCo's model, the
priors) inside a control step.

Python's collector runs when allocations outnumber deallocations by a
threshold, at whatever step that happens; its oldest generation holds every
object the process made before the loop, so one full collection inside a
step costs as much as walking them all. ``gc.freeze()`` after the set-up moves
those objects out of the collector's reach: later collections walk only
what the loop itself allocates. bench/bench_latency.py measures the tail
with and without it.
"""

from __future__ import annotations

import gc
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

DEFAULT_DEADLINE = 0.05  # seconds: one control step at the tasks' 20 Hz


@dataclass(frozen=True)
class StepLatency:
    """Summary of control-step times (seconds)."""

    steps: int
    p50: float
    p99: float
    p999: float
    max: float
    deadline: float
    over_deadline: int

    @classmethod
    def of(cls, times: Sequence[float], deadline: float = DEFAULT_DEADLINE) -> StepLatency:
        """The summary of ``times`` (at least one); ``deadline`` > 0 in seconds."""
        t = np.asarray(times, dtype=float)
        if t.ndim != 1 or t.size == 0 or not np.all(np.isfinite(t)):
            raise ValueError("times must be a non-empty sequence of finite durations")
        if not (np.isfinite(deadline) and deadline > 0):
            raise ValueError(f"deadline must be a finite number of seconds > 0, got {deadline!r}")
        p50, p99, p999 = np.percentile(t, [50, 99, 99.9])
        return cls(steps=int(t.size), p50=float(p50), p99=float(p99), p999=float(p999), max=float(t.max()),
                   deadline=float(deadline), over_deadline=int(np.count_nonzero(t > deadline)))

    def line(self) -> str:
        """One line: "control step 0.93 ms median, p99 1.40, p99.9 2.10, max 3.02 ms over 200 steps; 0 over
        the 50 ms deadline"."""
        ms = 1e3
        return (f"control step {self.p50 * ms:.2f} ms median, p99 {self.p99 * ms:.2f}, p99.9 {self.p999 * ms:.2f}, "
                f"max {self.max * ms:.2f} ms over {self.steps} steps; {self.over_deadline} over the "
                f"{self.deadline * ms:g} ms deadline")


@contextmanager
def steady_heap() -> Iterator[None]:
    """Inside: the objects that exist on entry are frozen out of the cyclic
    collector (after one full collection, so that no garbage is frozen);
    on exit they are returned to it. Collections still run inside, over what
    the loop allocates."""
    gc.collect()
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()


__all__ = ["DEFAULT_DEADLINE", "StepLatency", "steady_heap"]

"""The control-step latency summary and the frozen heap around a loop."""

from __future__ import annotations

import gc

import numpy as np
import pytest

from adaptmpc.experiments.latency import StepLatency, steady_heap


def test_summary_of_step_times():
    times = np.r_[np.full(998, 1e-3), 0.02, 0.07]  # two slow steps, one past the deadline
    s = StepLatency.of(times, deadline=0.05)
    assert (s.steps, s.over_deadline) == (1000, 1)
    assert s.p50 == pytest.approx(1e-3) and s.max == pytest.approx(0.07)
    assert s.p99 == pytest.approx(1e-3) and 0.02 < s.p999 < 0.07
    line = s.line()
    assert "1.00 ms median" in line and "max 70.00 ms over 1000 steps; 1 over the 50 ms deadline" in line


@pytest.mark.parametrize("times", [[], [1e-3, float("nan")], [[1e-3]]])
def test_bad_times_are_refused(times):
    with pytest.raises(ValueError, match="times must be"):
        StepLatency.of(times)


@pytest.mark.parametrize("deadline", [0.0, -1.0, float("inf")])
def test_bad_deadline_is_refused(deadline):
    with pytest.raises(ValueError, match="deadline"):
        StepLatency.of([1e-3], deadline)


def test_steady_heap_freezes_what_exists_and_thaws_it():
    keep = [{"a": i} for i in range(1000)]
    before = gc.get_freeze_count()
    with steady_heap():
        assert gc.get_freeze_count() >= before + len(keep)
        gc.collect()  # walks only what was made inside
    assert gc.get_freeze_count() == before == 0
    with pytest.raises(RuntimeError), steady_heap():
        raise RuntimeError("a failing loop still thaws the heap")
    assert gc.get_freeze_count() == 0

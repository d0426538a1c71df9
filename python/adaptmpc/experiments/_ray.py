"""What ``eval`` and ``collect`` share when they run on Ray: starting a
local instance (or joining a cluster) unless one is running, and running a
function on each job as a Ray task, the results yielded as they finish."""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from typing import Any, TypeVar

J = TypeVar("J")


def start(address: str | None, workers: int) -> bool:
    """Ray initialised: the cluster at ``address``, else a local instance
    of ``workers`` CPUs; True if this call started it (and so should shut
    it down: :func:`stop`)."""
    import ray

    if ray.is_initialized():
        return False
    ray.init(address=address, num_cpus=None if address else workers, include_dashboard=False,
             log_to_driver=False, configure_logging=False)
    return True


def stop(started: bool) -> None:
    if started:
        import ray

        ray.shutdown()


def as_completed(fn: Callable[[J], Any], jobs: Sequence[J]) -> Iterator[tuple[J, Any]]:
    """``(job, fn(job))`` for each job, run as Ray tasks of one CPU each,
    in the order they finish; the tasks not yet done are cancelled when the
    iterator is closed."""
    import ray

    remote = ray.remote(num_cpus=1)(fn)
    pending = {remote.remote(job): job for job in jobs}
    try:
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            job = pending.pop(done[0])
            yield job, ray.get(done[0])
    finally:
        for ref in pending:
            ray.cancel(ref, force=True)

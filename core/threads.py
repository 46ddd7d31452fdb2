"""Threads for the compiled kernels that release the GIL (Q-learning repairs, the B-spline's
clearance checks): how many a call may use, and kept pools to run them on.

``workers=None`` in the public functions means every core this process may use, capped by an
enclosing :func:`threads_cap` (the experiment sweep runs each process-pool or Dask job under
``threads_cap(1)``, so that N worker processes on N cores do not each start N threads). Work split
over threads gives the same results for any count.
"""

from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from contextvars import ContextVar

import numpy as np

__all__ = ["resolve_workers", "threads_cap", "kept_pool", "cores"]

_CAP: ContextVar[int | None] = ContextVar("threads_cap", default=None)


def cores() -> int:
    """Cores this process may use (``os.sched_getaffinity``, else ``os.cpu_count()``)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


@contextmanager
def threads_cap(n: int):
    """Within the block (this thread / context only), ``workers=None`` means at most ``n``
    threads. An explicit ``workers`` is kept."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"n must be an int >= 1, got {n!r}")
    token = _CAP.set(int(n))
    try:
        yield
    finally:
        _CAP.reset(token)


def resolve_workers(workers: int | None) -> int:
    """``workers`` itself (an int >= 1), or for None :func:`cores`, at most the cap of an enclosing
    :func:`threads_cap`. ValueError for anything else."""
    if workers is None:
        cap = _CAP.get()
        return cores() if cap is None else min(cap, cores())
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise ValueError(f"workers must be an int >= 1 or None (every core), got {workers!r}")
    return int(workers)


_POOLS: dict[int, ThreadPoolExecutor] = {}
_POOLS_LOCK = threading.Lock()


def kept_pool(n: int) -> ThreadPoolExecutor:
    """A kept pool of ``n`` threads (starting threads per call costs milliseconds on a busy machine)."""
    with _POOLS_LOCK:
        pool = _POOLS.get(n)
        if pool is None:
            pool = _POOLS[n] = ThreadPoolExecutor(max_workers=n, thread_name_prefix="spraypath-kernel")
        return pool


def _forget_pools() -> None:
    """After a fork the child has none of the parent's threads: start new pools when asked."""
    global _POOLS_LOCK
    _POOLS.clear()
    _POOLS_LOCK = threading.Lock()


os.register_at_fork(after_in_child=_forget_pools)

"""The worker threads of the compiled kernels: how a step is split, and the pool that runs it.

The kernels release the GIL (``nogil=True``). A part is a contiguous [lo, hi) range of
ensembles (or of one ensemble's rows); each part is computed by one thread in a fixed order,
so results do not depend on the number of threads.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any

__all__ = ["PARALLEL_ROWS", "THREADS", "in_threads", "parts", "split"]

#: Threads for large steps (env ARMLIB_THREADS, default: the CPUs this process may use).
THREADS = int(os.environ.get("ARMLIB_THREADS") or len(os.sched_getaffinity(0)))
#: From this many rows (batch x members) on, a step is split over THREADS threads. Below, the
#: hand-over costs more than it saves.
PARALLEL_ROWS = 4096

_POOL: ThreadPoolExecutor | None = None


def split(n_items: int) -> list[tuple[int, int]]:
    """[lo, hi) parts of range(n_items), one per thread that is worth using."""
    parts = max(1, min(THREADS, n_items))  # THREADS < 1 (a bad ARMLIB_THREADS): one part
    return [(p * n_items // parts, (p + 1) * n_items // parts) for p in range(parts)]


def parts(n_items: int, rows: int, threshold: int = PARALLEL_ROWS) -> list[tuple[int, int]]:
    """``split(n_items)`` if the work has at least ``threshold`` rows, else one part: a step's
    items (ensembles, or one ensemble's members) over the threads only where it pays."""
    return split(n_items) if rows >= threshold else [(0, n_items)]


def in_threads(fn: Callable[[int, int], Any], parts: list[tuple[int, int]]) -> list[Any]:
    """[fn(lo, hi) for every part], the first in this thread, the others in the pool."""
    global _POOL
    if len(parts) == 1:
        return [fn(*parts[0])]
    if _POOL is None:
        _POOL = ThreadPoolExecutor(max(1, THREADS - 1), thread_name_prefix="armlib-compiled")
    futures = [_POOL.submit(fn, lo, hi) for lo, hi in parts[1:]]
    first = fn(*parts[0])
    return [first] + [f.result() for f in futures]

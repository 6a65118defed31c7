"""The worker threads that run the ``nogil`` compiled kernels over a batch.

The kernels are compiled with ``nogil=True``, so plain Python threads run them on all
cores; no numba parallel (``prange``) variant is compiled and no threading layer is
involved. One pool per process, created at the first batched call that needs it.
"""

from __future__ import annotations

import itertools
import os

__all__ = ["worker_threads", "spread"]

_POOL = None


def worker_threads() -> int:
    """Worker threads for batched calls: the cores this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def spread(kernel, args, B: int, parallel: bool, dynamic: bool = False) -> None:
    """Run ``kernel(*args, start, step)`` over B items on the worker threads.

    The kernels are compiled with ``nogil=True``, so plain Python threads run them on all
    cores; no numba parallel (``prange``) variant is compiled and no threading layer is
    involved. ``dynamic=False``: items interleaved, one call per thread (for many small
    items). ``dynamic=True``: every thread takes the next item when it has finished one
    (one call per item, ``step = B``), so a thread that gets less CPU on a shared machine
    does fewer items instead of holding up the whole batch (for items of milliseconds,
    such as trials).

    Parameters
    ----------
    kernel : callable
        A ``nogil`` compiled kernel taking ``(*args, start, step)``.
    args : tuple
        Its leading arguments.
    B : int
        Number of items.
    parallel : bool
        Use the worker threads (False: this thread only).
    dynamic : bool
        Hand out items one at a time instead of interleaving them.
    """
    global _POOL
    T = min(worker_threads(), B) if parallel else 1
    if T <= 1:
        kernel(*args, 0, 1)
        return
    if _POOL is None or _POOL._max_workers < T:
        from concurrent.futures import ThreadPoolExecutor

        _POOL = ThreadPoolExecutor(max_workers=T, thread_name_prefix="exo-ilc-kernels")
    if dynamic:
        items = itertools.count()  # next() is atomic under the GIL

        def work(_):
            for s in items:
                if s >= B:
                    return
                kernel(*args, s, B)  # item s only

        futures = [_POOL.submit(work, t) for t in range(1, T)]
        work(0)
    else:
        futures = [_POOL.submit(kernel, *args, t, T) for t in range(1, T)]
        kernel(*args, 0, T)
    for f in futures:
        f.result()

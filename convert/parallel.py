"""Threads for whole-take array work.

numpy's ufuncs and LAPACK release the GIL on large arrays, so independent
pieces of a conversion (the root's subtrees, halves of a batched SVD, the
Euler angles of each joint) run on several cores from plain threads, without
copying the take to other processes.  Small inputs (the live preview's single
frames) stay on the calling thread, where a pool would cost more than it
saves.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from typing import Callable, Iterable, TypeVar

T = TypeVar("T")
R = TypeVar("R")

# At most this many threads: the machines dancecap targets have two to four cores,
# and beyond that memory bandwidth, not arithmetic, limits these loops.
MAX_THREADS = 4
# Below this many frames the work runs on the calling thread.
MIN_FRAMES = 4096


def workers(frames: int) -> int:
    """How many threads to use for work on ``frames`` frames."""
    if frames < MIN_FRAMES:
        return 1
    return max(1, min(MAX_THREADS, os.cpu_count() or 1))


def thread_map(fn: Callable[[T], R], items: Iterable[T], frames: int) -> list[R]:
    """``[fn(item) for item in items]``, over :func:`workers` threads; results in order.

    Submitting the largest pieces first balances the threads best.  An
    exception in any piece is raised here.
    """
    items = list(items)
    n = min(workers(frames), len(items))
    if n < 2:
        return [fn(item) for item in items]
    with ThreadPoolExecutor(max_workers=n) as pool:
        return list(pool.map(fn, items))

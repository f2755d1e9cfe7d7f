"""Threads for whole-take array work: the one thread policy of the convert layer.

numpy's ufuncs and LAPACK release the GIL on large arrays, so independent
pieces of a conversion (the joints of a skeleton once their parent is solved,
halves of a batched SVD, the Euler angles of each joint, the blocks of a BVH
file's text) run on several cores from plain threads, without copying the
take to other processes.  Small inputs (the live preview's single frames)
stay on the calling thread, where a pool would cost more than it saves.
"""

from __future__ import annotations

import os
from collections import deque
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from typing import Callable, Iterable, Iterator, TypeVar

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

    An exception in any piece is raised here.
    """
    items = list(items)
    n = min(workers(frames), len(items))
    if n < 2:
        return [fn(item) for item in items]
    with ThreadPoolExecutor(max_workers=n) as pool:
        return list(pool.map(fn, items))


def thread_imap(fn: Callable[[T], R], items: Iterable[T], frames: int, *,
                ahead: int = 2) -> Iterator[R]:
    """``fn(item)`` for each item, in order, as the caller takes them, over :func:`workers` threads.

    At most ``ahead`` pieces per thread are computed before the caller takes
    them, so the results of a long sequence (the text of an hour-long BVH
    file) are never all in memory at once.  An exception in a piece is raised
    when its result is taken.
    """
    items = list(items)
    n = min(workers(frames), len(items))
    if n < 2:
        yield from map(fn, items)
        return
    with ThreadPoolExecutor(max_workers=n) as pool:
        pending: deque = deque()
        for item in items:
            pending.append(pool.submit(fn, item))
            if len(pending) > ahead * n:
                yield pending.popleft().result()
        while pending:
            yield pending.popleft().result()


def run_tree(task: Callable[[int, R | None], R], parents, frames: int) -> None:
    """Call ``task(j, result of j's parent)`` for every node j of a forest.

    ``parents[j]`` is j's parent, negative for a root, which gets None.  A node
    runs once its parent has finished; the children of a finished node run in
    parallel on :func:`workers` threads, the one with the longest chain below
    it first (so the critical path starts early).  A result is held only until
    the node's children have started with it.  On one thread the nodes run
    depth first, children in index order.  An exception in any node is raised
    here, after the nodes already running have finished.
    """
    parents = [int(p) for p in parents]
    children: list[list[int]] = [[] for _ in parents]
    for j, p in enumerate(parents):
        if p >= 0:
            children[p].append(j)
    roots = [j for j, p in enumerate(parents) if p < 0]
    if workers(frames) < 2:
        # Depth first with a stack, not recursion: a hierarchy may be thousands deep.
        stack = [(root, None) for root in reversed(roots)]
        while stack:
            j, inherited = stack.pop()
            result = task(j, inherited)
            stack.extend((c, result) for c in reversed(children[j]))
        return
    height = _heights(roots, children)
    with ThreadPoolExecutor(max_workers=workers(frames)) as pool:
        pending = {pool.submit(task, root, None): root for root in roots}
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                j = pending.pop(future)
                result = future.result()
                for c in sorted(children[j], key=height.__getitem__, reverse=True):
                    pending[pool.submit(task, c, result)] = c


def _heights(roots: list[int], children: list[list[int]]) -> list[int]:
    """For every node, the length of the longest chain of descendants below it
    (computed leaves first, without recursion)."""
    order = list(roots)
    for j in order:  # grows as it goes: breadth first from the roots
        order.extend(children[j])
    height = [0] * len(children)
    for j in reversed(order):
        height[j] = max((1 + height[c] for c in children[j]), default=0)
    return height

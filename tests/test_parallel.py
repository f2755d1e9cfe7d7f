"""Threads for whole-take array work (convert.parallel)."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from convert import parallel
from convert.parallel import MIN_FRAMES, run_tree, thread_map, workers


def test_results_come_back_in_order_and_large_work_uses_threads(monkeypatch):
    monkeypatch.setattr(parallel.os, "cpu_count", lambda: 2)
    threads = set()

    def piece(k):
        threads.add(threading.get_ident())
        return int(np.sum(np.arange(k * 1000)))

    assert thread_map(piece, range(8), MIN_FRAMES) == [int(np.sum(np.arange(k * 1000))) for k in range(8)]
    assert threading.get_ident() not in threads


def test_small_work_stays_on_the_calling_thread(monkeypatch):
    monkeypatch.setattr(parallel.os, "cpu_count", lambda: 4)
    threads = set()
    thread_map(lambda k: threads.add(threading.get_ident()), range(4), MIN_FRAMES - 1)
    assert threads == {threading.get_ident()}


def test_worker_count_follows_the_machine(monkeypatch):
    monkeypatch.setattr(parallel.os, "cpu_count", lambda: None)
    assert workers(10**6) == 1
    monkeypatch.setattr(parallel.os, "cpu_count", lambda: 64)
    assert workers(10**6) == parallel.MAX_THREADS
    assert workers(1) == 1


def failing_at(bad: int):
    """A piece that returns its item, except for item ``bad``, where it raises."""
    def piece(k):
        if k == bad:
            raise ValueError(f"piece {bad}")
        return k
    return piece


def test_an_exception_in_a_piece_is_raised(monkeypatch):
    monkeypatch.setattr(parallel.os, "cpu_count", lambda: 2)
    with pytest.raises(ValueError, match="piece 3"):
        thread_map(failing_at(3), range(6), MIN_FRAMES)


# A forest: 0 -> (1 -> (2, 3), 4), 5 -> 6
PARENTS = [-1, 0, 1, 1, 0, -1, 5]


@pytest.mark.parametrize("cpus", [1, 2])
def test_run_tree_gives_each_node_its_parents_result(monkeypatch, cpus):
    monkeypatch.setattr(parallel.os, "cpu_count", lambda: cpus)
    done, got = [], {}
    lock = threading.Lock()

    def task(j, inherited):
        with lock:
            got[j] = inherited
            done.append(j)
        return f"r{j}"

    parallel.run_tree(task, PARENTS, MIN_FRAMES)
    assert sorted(done) == list(range(len(PARENTS)))
    for j, p in enumerate(PARENTS):
        assert got[j] == (None if p < 0 else f"r{p}")
        if p >= 0:
            assert done.index(p) < done.index(j)
    if cpus == 1:
        assert done == [0, 1, 2, 3, 4, 5, 6]  # depth first, on the calling thread


def test_run_tree_raises_a_nodes_exception_and_skips_its_children(monkeypatch):
    monkeypatch.setattr(parallel.os, "cpu_count", lambda: 2)
    ran = []

    def task(j, inherited):
        ran.append(j)
        if j == 1:
            raise RuntimeError("node 1")
        return j

    with pytest.raises(RuntimeError, match="node 1"):
        parallel.run_tree(task, PARENTS, MIN_FRAMES)
    assert not {2, 3} & set(ran)


def test_thread_imap_gives_results_in_order_and_runs_only_a_few_ahead(monkeypatch):
    monkeypatch.setattr(parallel.os, "cpu_count", lambda: 2)
    started = []
    lock = threading.Lock()

    def piece(k):
        with lock:
            started.append(k)
        return k * k

    results = parallel.thread_imap(piece, range(40), MIN_FRAMES, ahead=2)
    assert started == []  # nothing runs before the first result is asked for
    assert next(results) == 0
    # Two threads, two pieces each ahead of the caller (plus the one just taken).
    assert len(started) <= 2 * 2 + 1
    assert [0, *results] == [k * k for k in range(40)]


def test_thread_imap_on_small_work_stays_on_the_calling_thread(monkeypatch):
    monkeypatch.setattr(parallel.os, "cpu_count", lambda: 4)
    threads = set()
    list(parallel.thread_imap(lambda k: threads.add(threading.get_ident()), range(4), MIN_FRAMES - 1))
    assert threads == {threading.get_ident()}


def test_thread_imap_raises_a_piece_s_exception_when_its_result_is_taken(monkeypatch):
    monkeypatch.setattr(parallel.os, "cpu_count", lambda: 2)
    results = parallel.thread_imap(failing_at(5), range(10), MIN_FRAMES)
    assert [next(results) for _ in range(5)] == [0, 1, 2, 3, 4]
    with pytest.raises(ValueError, match="piece 5"):
        next(results)


def test_a_chain_thousands_deep_runs_without_recursion():
    """A 1,200-joint chain (a hostile BVH's hierarchy) on one thread and on several."""
    import sys

    n = 5 * sys.getrecursionlimit()
    parents = [-1] + list(range(n - 1))
    for frames in (1, 10**6):  # one worker, then the pool
        seen = []
        run_tree(lambda j, inherited: seen.append((j, inherited)) or j, parents, frames)
        assert [j for j, _ in seen] == list(range(n))
        assert all(inherited == (None if j == 0 else j - 1) for j, inherited in seen)

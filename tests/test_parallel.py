"""Threads for whole-take array work (convert.parallel)."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from convert import parallel
from convert.parallel import MIN_FRAMES, thread_map, workers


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


def test_an_exception_in_a_piece_is_raised(monkeypatch):
    monkeypatch.setattr(parallel.os, "cpu_count", lambda: 2)

    def piece(k):
        if k == 3:
            raise ValueError("piece 3")
        return k

    with pytest.raises(ValueError, match="piece 3"):
        thread_map(piece, range(6), MIN_FRAMES)

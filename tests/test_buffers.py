"""LatestFrame and FrameQueue: put never blocks and counts what it loses; put_wait waits for room."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from convert.motion import Motion
from convert.skeleton import JointSet
from kinect.buffers import FrameQueue, LatestFrame

ONE_JOINT = JointSet.custom("one_joint", ["Root"], [-1])


def frames(n: int):
    motion = Motion.from_positions(ONE_JOINT, np.zeros((n, 1, 3), np.float32))
    return [motion.frame(i) for i in range(n)]


def test_latest_frame_is_empty_until_put():
    assert LatestFrame().get() is None


def test_latest_frame_keeps_newest_and_counts_overwritten():
    latest = LatestFrame()
    f = frames(4)
    assert latest.put(f[0]) is True
    assert latest.get() == (f[0], 1)
    assert latest.put(f[1]) and latest.put(f[2]) and latest.put(f[3])
    frame, serial = latest.get()
    assert frame is f[3] and serial == 4 == latest.serial
    # f[1] and f[2] were replaced unread; f[0] was read and f[3] is read now.
    assert latest.overwritten == 2
    assert latest.get() == (f[3], 4)
    assert latest.overwritten == 2


def test_latest_frame_every_put_is_read_or_counted_across_threads():
    latest = LatestFrame()
    f = frames(1)[0]
    total = 20_000
    seen = set()
    done = threading.Event()

    def produce():
        for _ in range(total):
            latest.put(f)
        done.set()

    producer = threading.Thread(target=produce)
    producer.start()
    while not done.is_set():
        got = latest.get()
        if got is not None:
            seen.add(got[1])
    producer.join()
    seen.add(latest.get()[1])
    assert len(seen) + latest.overwritten == total


def test_frame_queue_is_fifo():
    q = FrameQueue(8)
    f = frames(3)
    assert all(q.put(x) for x in f)
    assert len(q) == 3
    assert [q.get(timeout=0) for _ in range(3)] == f
    assert q.dropped == 0


def test_frame_queue_full_drops_and_counts_without_blocking():
    q = FrameQueue(2)
    f = frames(5)
    # Nobody reads: a put that waited for room would never return.
    accepted = [q.put(x) for x in f]
    assert accepted == [True, True, False, False, False]
    assert q.dropped == 3
    assert q.drain() == f[:2]
    assert len(q) == 0
    assert q.put(f[4])


def test_put_wait_waits_for_room_and_never_drops():
    q = FrameQueue(2)
    f = frames(5)
    stop = threading.Event()
    done = []

    def writer():
        for x in f:
            done.append(q.put_wait(x, stop))

    thread = threading.Thread(target=writer)
    thread.start()
    received = []
    while len(received) < 5:
        frame = q.get(timeout=5.0)
        assert frame is not None, "the writer did not go on once there was room"
        received.append(frame)
    thread.join(5.0)
    assert received == f and done == [True] * 5
    assert q.dropped == 0


@pytest.mark.parametrize("release", ["stop", "close"])
def test_put_wait_on_a_full_queue_gives_up_on_stop_or_close(release):
    q = FrameQueue(1)
    f = frames(2)
    stop = threading.Event()
    assert q.put_wait(f[0], stop)
    result = []
    thread = threading.Thread(target=lambda: result.append(q.put_wait(f[1], stop)))
    thread.start()
    stop.set() if release == "stop" else q.close()
    thread.join(10.0)
    assert not thread.is_alive() and result == [False]
    assert q.dropped == 0
    assert q.drain() == [f[0]]


def test_frame_queue_get_times_out_with_none():
    q = FrameQueue(2)
    start = time.perf_counter()
    assert q.get(timeout=0.05) is None
    assert time.perf_counter() - start >= 0.04


def test_frame_queue_close_ends_a_blocked_reader_after_the_queued_frames():
    q = FrameQueue(10)
    f = frames(3)
    received = []

    def reader():
        while (frame := q.get()) is not None:
            received.append(frame)

    thread = threading.Thread(target=reader)
    thread.start()
    for x in f:
        q.put(x)
    q.close()
    thread.join(1.0)
    assert not thread.is_alive()
    assert received == f
    assert q.closed


def test_frame_queue_refuses_frames_after_close_without_counting_drops():
    q = FrameQueue(4)
    f = frames(2)
    q.put(f[0])
    q.close()
    assert q.put(f[1]) is False
    assert q.dropped == 0
    assert q.get() is f[0]
    assert q.get() is None


def test_frame_queue_is_lossless_and_ordered_across_threads_while_it_has_room():
    f = frames(5000)
    q = FrameQueue(len(f))
    received = []
    reader = threading.Thread(target=lambda: received.extend(iter(q.get, None)))
    reader.start()
    for x in f:
        assert q.put(x)
    q.close()
    reader.join(2.0)
    assert not reader.is_alive()
    assert [x.index for x in received] == list(range(len(f)))
    assert q.dropped == 0


def test_frame_queue_needs_room_for_a_frame():
    with pytest.raises(ValueError, match="maxsize"):
        FrameQueue(0)

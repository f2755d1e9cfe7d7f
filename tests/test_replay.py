"""ReplaySource timing and control, who waits for whom, and the FrameSource thread contract.

Timing is tested on a fake clock (:mod:`tests.fakeclock`): the test moves
time, the source thread sleeps on it, and every assertion is about the rule
(frame n goes at the first clock reading at or after its due time), so a
loaded machine makes these tests slower, never wrong.  One real-time test
checks generous bounds only; precise real-time figures are printed by
``benchmarks/bench_replay.py``.
"""

from __future__ import annotations

import logging
import threading
import time

import numpy as np
import pytest

from convert.motion import Motion
from convert.skeleton import JointSet
from kinect.buffers import FrameQueue, LatestFrame
from kinect.errors import KinectError
from kinect.replay import LOOP_GAP_S, ReplaySource
from kinect.source import FrameSource, SourceState
from tests.fakeclock import FakeClock

ONE_JOINT = JointSet.custom("one_joint", ["Root"], [-1])
FPS = 30.0


X_PER_FRAME = 64


def make_motion(n_frames: int, times_s=None) -> Motion:
    """One body, one joint; the x coordinate is the frame index in 1/64 m (exact in
    float32, and within the 20 m a take accepts for 1,280 frames)."""
    p = np.zeros((n_frames, 1, 3), np.float32)
    p[:, 0, 0] = np.arange(n_frames) / X_PER_FRAME
    return Motion.from_positions(ONE_JOINT, p, times_s, fps_nominal=FPS)


class Recorder:
    """A consumer noting when (on ``clock``, on the source thread) each frame came.

    With ``keep_frames=False`` it keeps only indices and times, so that a long
    replay does not grow the heap.
    """

    def __init__(self, keep_frames: bool = True, clock=time.perf_counter):
        self.at: list[float] = []
        self.frames = []
        self.indices: list[int] = []
        self.keep_frames = keep_frames
        self.clock = clock
        self.arrived = threading.Condition()

    def put(self, frame) -> bool:
        now = self.clock()
        with self.arrived:
            self.at.append(now)
            self.indices.append(frame.index)
            if self.keep_frames:
                self.frames.append(frame)
            self.arrived.notify_all()
        return True

    def wait_for(self, count: int, timeout: float = 20.0) -> None:
        with self.arrived:
            assert self.arrived.wait_for(lambda: len(self.indices) >= count, timeout), \
                f"only {len(self.indices)} of {count} frames arrived"

    @property
    def times_s(self) -> np.ndarray:
        return np.array([f.time_s for f in self.frames])


def wait_for_state(source: FrameSource, state: SourceState, timeout: float = 20.0) -> None:
    deadline = time.perf_counter() + timeout
    while source.status.state is not state:
        assert time.perf_counter() < deadline, f"state {source.status} after {timeout} s"
        time.sleep(0.005)


def play_to_end(motion: Motion, timeout: float = 20.0, keep_frames: bool = True,
                **kwargs) -> tuple[ReplaySource, Recorder]:
    source = ReplaySource(motion, **kwargs)
    recorder = Recorder(keep_frames)
    source.add_consumer(recorder)
    source.start()
    wait_for_state(source, SourceState.FINISHED, timeout)
    assert source.stop()
    return source, recorder


def on_fake_clock(motion: Motion, keep_frames: bool = True, **kwargs):
    """A replay on a fake clock, started; frame 0 is due at once, so it has
    been handed over and the source sleeps towards frame 1 when this returns.

    Returns (clock, source, recorder, start): ``start`` is the clock reading
    the schedule is anchored to (frame 0's delivery).
    """
    clock = FakeClock()
    source = ReplaySource(motion, clock=clock, wait_until=clock.wait_until, **kwargs)
    recorder = Recorder(keep_frames, clock=clock)
    source.add_consumer(recorder)
    start = clock()
    source.start()
    clock.wait_idle()
    return clock, source, recorder, start


def due_s(motion: Motion, start: float, speed: float = 1.0) -> np.ndarray:
    """When each frame of one pass is due, on the clock, for a schedule anchored at ``start``."""
    return start + (motion.times_s - motion.times_s[0]) / speed


# -- timing, on a fake clock -------------------------------------------------------------


def test_ten_minute_take_goes_on_schedule_without_drift_however_the_clock_is_read():
    motion = make_motion(18_000)  # 10 minutes at 30 fps
    speed = 100.0
    clock, source, recorder, start = on_fake_clock(motion, keep_frames=False, speed=speed)
    due = due_s(motion, start, speed)
    # The clock is read at irregular moments, up to three frames apart, and
    # now and then after a 50 ms stall (150 frames due at once: caught up).
    rng = np.random.default_rng(7)
    readings = [start]
    while clock() < due[-1]:
        dt = 0.05 if rng.random() < 0.002 else rng.uniform(0, 3 / FPS / speed)
        clock.advance(dt)
        readings.append(clock())
        clock.wait_idle() if clock() < due[-1] else wait_for_state(source, SourceState.FINISHED)
    source.stop()
    assert recorder.indices == list(range(18_000))
    at = np.array(recorder.at)
    readings = np.array(readings)
    # Never early, and handed over at the first reading at or after the due
    # time: an accumulating schedule would drift off that along the take.
    assert np.all(at >= due)
    np.testing.assert_array_equal(at, readings[np.searchsorted(readings, due)])
    status = source.status
    assert (status.frames_delivered, status.frames_dropped) == (18_000, 0)
    # Late means more than one nominal frame period (33 ms) after the due time.
    assert status.frames_late == np.count_nonzero(at - due > 1 / FPS) > 0


def test_a_gap_in_the_timestamps_is_a_pause_in_delivery():
    times_s = np.arange(20) / FPS
    times_s[10:] += 2.0
    motion = make_motion(20, times_s)
    clock, source, recorder, start = on_fake_clock(motion)
    for _ in range(18):
        clock.skip_to_next()
    clock.advance_to(clock.wait_idle())  # the last frame's due time: then the end
    wait_for_state(source, SourceState.FINISHED)
    source.stop()
    assert recorder.indices == list(range(20))
    np.testing.assert_allclose(recorder.at, due_s(motion, start), rtol=0, atol=1e-9)
    assert recorder.at[10] - recorder.at[9] == pytest.approx(2.0 + 1 / FPS, abs=1e-9)
    # The source slept towards each due time, the gap in one wait.
    np.testing.assert_allclose(clock.deadlines[:19], due_s(motion, start)[1:], rtol=0, atol=1e-9)


def test_loop_seam_is_a_gap_of_loop_gap_s_in_time_and_in_the_schedule():
    motion = make_motion(10)
    clock, source, recorder, start = on_fake_clock(motion, loop=True)
    for _ in range(24):
        clock.skip_to_next()
    source.stop()
    assert source.status.state is SourceState.STOPPED
    assert recorder.indices[:25] == list(range(10)) * 2 + list(range(5))
    times_s = recorder.times_s[:25]
    steps = np.diff(times_s)
    seams = [9, 19]
    np.testing.assert_allclose(np.delete(steps, seams), 1 / FPS)
    np.testing.assert_allclose(steps[seams], 1 / FPS + LOOP_GAP_S)
    assert LOOP_GAP_S > 0.5  # longer than the converter's max_gap_s: never interpolated across
    # The first frame of the next pass comes LOOP_GAP_S after the end of this one.
    assert times_s[10] == pytest.approx(motion.times_s[0] + motion.duration_s + LOOP_GAP_S)
    # The display pauses as long: delivery follows the same timeline.
    np.testing.assert_allclose(np.array(recorder.at[:25]) - start, times_s - times_s[0],
                               rtol=0, atol=1e-9)
    assert source.loop_count == 2


def test_loop_at_speed_none_marks_the_seam_in_time_too():
    motion = make_motion(10)
    source = ReplaySource(motion, speed=None, loop=True)
    queue = FrameQueue(25)
    source.add_consumer(queue)
    with source:
        while len(queue) < 25:
            time.sleep(0.005)
    times_s = np.array([f.time_s for f in queue.drain()])
    steps = np.diff(times_s)
    np.testing.assert_allclose(steps[[9, 19]], 1 / FPS + LOOP_GAP_S)
    np.testing.assert_allclose(np.delete(steps, [9, 19]), 1 / FPS)


def test_seek_delivers_the_target_at_once_and_continues_on_schedule():
    clock, source, recorder, _ = on_fake_clock(make_motion(300))
    clock.skip_to_next()
    clock.skip_to_next()
    asked = clock()
    source.seek(200)
    clock.wait_idle()
    assert recorder.indices == [0, 1, 2, 200]
    assert recorder.at[-1] == asked
    clock.skip_to_next()
    clock.skip_to_next()
    source.stop()
    assert recorder.indices[3:] == [200, 201, 202]
    np.testing.assert_allclose(recorder.at[3:], asked + np.arange(3) / FPS, rtol=0, atol=1e-9)
    assert source.position == 202


def test_seek_time_picks_the_frame_at_or_before_the_offset():
    source = ReplaySource(make_motion(300))
    source.seek_time(1.0 + 0.5 / FPS)
    assert source.position == 30
    source.seek_time(-3.0)
    assert source.position == 0
    source.seek_time(1e6)
    assert source.position == 299
    with pytest.raises(IndexError):
        source.seek(300)


def test_pause_holds_delivery_and_resume_keeps_the_time_already_waited():
    clock, source, recorder, start = on_fake_clock(make_motion(300))
    clock.skip_to_next()
    clock.skip_to_next()  # frame 2 went at start + 2/FPS
    clock.advance(0.4 / FPS)
    clock.wait_idle()
    source.pause()
    assert clock.wait_idle() == float("inf")  # asleep until resumed
    clock.advance(10.0)
    assert clock.wait_idle() == float("inf")
    assert recorder.indices == [0, 1, 2] and source.paused
    resumed = clock()
    source.resume()
    # 0.6 of a frame period was still to wait for frame 3 when paused.
    assert clock.wait_idle() == pytest.approx(resumed + 0.6 / FPS, abs=1e-9)
    clock.skip_to_next()
    clock.skip_to_next()
    source.stop()
    assert recorder.indices == [0, 1, 2, 3, 4]
    np.testing.assert_allclose(recorder.at[3:], resumed + np.array([0.6, 1.6]) / FPS,
                               rtol=0, atol=1e-9)


def test_set_speed_changes_the_rate_without_skipping():
    clock, source, recorder, _ = on_fake_clock(make_motion(3000))
    clock.skip_to_next()
    clock.advance(0.5 / FPS)  # half way to frame 2
    clock.wait_idle()
    changed = clock()
    source.set_speed(10.0)
    # The half period left of recorded time takes a tenth as long.
    assert clock.wait_idle() == pytest.approx(changed + 0.05 / FPS, abs=1e-9)
    for _ in range(20):
        clock.skip_to_next()
    source.stop()
    assert recorder.indices == list(range(22))
    np.testing.assert_allclose(recorder.at[2:], changed + (0.5 + np.arange(20)) / FPS / 10,
                               rtol=0, atol=1e-9)
    assert source.speed == 10.0
    with pytest.raises(ValueError, match="speed"):
        source.set_speed(0)


def test_set_speed_none_delivers_the_rest_without_waiting_for_the_clock():
    clock, source, recorder, _ = on_fake_clock(make_motion(3000))
    clock.skip_to_next()
    source.set_speed(None)
    wait_for_state(source, SourceState.FINISHED)
    source.stop()
    assert recorder.indices == list(range(3000))
    assert source.status.frames_late == 0


def test_start_paused_holds_at_start_frame_until_resumed():
    clock = FakeClock()
    source = ReplaySource(make_motion(300), start_frame=100, clock=clock,
                          wait_until=clock.wait_until)
    recorder = Recorder(clock=clock)
    source.add_consumer(recorder)
    source.pause()
    with source:
        assert clock.wait_idle() == float("inf")
        clock.advance(5.0)
        assert clock.wait_idle() == float("inf")
        assert not recorder.frames
        resumed = clock()
        source.resume()
        clock.skip_to_next()
    assert recorder.indices == [100, 101]
    np.testing.assert_allclose(recorder.at, [resumed, resumed + 1 / FPS], rtol=0, atol=1e-9)


def test_start_after_the_end_plays_again_from_start_frame():
    motion = make_motion(10)
    source, recorder = play_to_end(motion, speed=None, start_frame=7)
    assert recorder.indices == [7, 8, 9]
    assert source.position == 9
    source.start()
    wait_for_state(source, SourceState.FINISHED)
    source.stop()
    assert recorder.indices == [7, 8, 9, 7, 8, 9]


# -- on the real clock: generous bounds only ---------------------------------------------------


def test_real_time_replay_is_never_early_and_keeps_pace():
    motion = make_motion(30)
    before = time.perf_counter()
    _, recorder = play_to_end(motion)
    assert recorder.indices == list(range(30))
    at = np.array(recorder.at)
    # Nothing goes before its due time, on any machine; a loaded one may be late.
    assert np.all(at >= due_s(motion, before) - 1e-6)
    assert at[-1] - before < motion.times_s[-1] + 2.0


# -- who waits for whom ----------------------------------------------------------------------


class SlowReader(threading.Thread):
    """Reads ``queue`` only while it is full (or the source is done), so every put finds it full."""

    def __init__(self, queue: FrameQueue, source: FrameSource):
        super().__init__(name="slow reader")
        self.queue, self.source, self.frames = queue, source, []

    def run(self):
        while True:
            while len(self.queue) < self.queue.maxsize and self.source.running:
                time.sleep(0.0005)
            frame = self.queue.get(timeout=0.05)
            if frame is None and not self.source.running and not len(self.queue):
                return
            if frame is not None:
                self.frames.append(frame)


class Burst(FrameSource):
    """A live-like source: hands the frames of ``motion`` (one joint) over back
    to back, as a sensor would; ``meta`` is what it says about the capture."""

    def __init__(self, motion: Motion, meta: dict | None = None):
        super().__init__(name="burst")
        self.motion = motion
        self._meta = dict(meta or {"sensor": "fake"})

    joint_set = property(lambda self: ONE_JOINT)
    meta = property(lambda self: dict(self._meta))
    max_bodies = property(lambda self: 1)
    fps_nominal = property(lambda self: FPS)

    def _run(self):
        self._set_state(SourceState.RUNNING)
        for i in range(self.motion.n_frames):
            self._deliver(self.motion.frame(i))


def test_a_replay_waits_for_a_slow_consumer_and_delivers_every_frame():
    source = ReplaySource(make_motion(200), speed=None)
    queue = FrameQueue(5)
    source.add_consumer(queue)
    reader = SlowReader(queue, source)
    source.start()
    reader.start()
    wait_for_state(source, SourceState.FINISHED)
    source.stop()
    reader.join(20.0)
    assert [f.index for f in reader.frames] == list(range(200))
    assert queue.dropped == source.status.frames_dropped == 0
    assert source.status.frames_delivered == 200


def test_a_live_source_drops_into_a_full_consumer_and_counts_it():
    source = Burst(make_motion(200))
    queue = FrameQueue(5)
    source.add_consumer(queue)
    source.start()
    wait_for_state(source, SourceState.FINISHED)  # nobody read: the sensor did not wait
    source.stop()
    assert [f.index for f in queue.drain()] == list(range(5))
    assert queue.dropped == source.status.frames_dropped == 195
    assert source.status.frames_delivered == 200


def test_a_replay_never_waits_for_the_display():
    latest = LatestFrame()
    source = ReplaySource(make_motion(50), speed=None)
    source.add_consumer(latest)
    source.start()
    wait_for_state(source, SourceState.FINISHED)
    source.stop()
    assert latest.get()[1] == 50 and latest.overwritten == 49
    assert source.status.frames_dropped == 0


def test_speed_none_is_lossless_into_a_queue_with_room():
    motion = make_motion(18_000)
    queue = FrameQueue(18_000)
    source = ReplaySource(motion, speed=None)
    recorder = Recorder()
    source.add_consumer(queue)
    source.add_consumer(recorder)
    source.start()
    wait_for_state(source, SourceState.FINISHED)
    source.stop()
    assert [f.index for f in queue.drain()] == recorder.indices == list(range(18_000))
    assert queue.dropped == 0
    assert source.status.frames_dropped == 0
    assert source.status.frames_late == 0


# -- stopping and the thread contract ------------------------------------------------------


@pytest.mark.parametrize("case", ["playing", "sleeping-in-a-gap", "paused", "waiting-for-room"])
def test_stop_ends_any_wait(case):
    """stop() interrupts every wait: a 60 s gap, a pause, a full consumer
    nobody reads; waiting those out would take far longer than the timeout."""
    times_s = np.arange(600) / FPS
    if case == "sleeping-in-a-gap":
        times_s[5:] += 60.0
    source = ReplaySource(make_motion(600, times_s), speed=None if case == "waiting-for-room" else 1)
    recorder = Recorder()
    source.add_consumer(recorder)
    queue = FrameQueue(5)
    if case == "waiting-for-room":
        source.add_consumer(queue)
    source.start()
    # With a queue of 5, the sixth frame reaches the recorder, then waits for room.
    recorder.wait_for(6 if case == "waiting-for-room" else 5)
    if case == "paused":
        source.pause()
    assert source.stop(timeout=10.0)
    assert not source.running
    assert source.status.state is SourceState.STOPPED
    assert source.status.frames_dropped == 0
    if case == "waiting-for-room":
        assert len(recorder.frames) == 6 and len(queue) == 5  # no seventh: it waited


def test_frames_are_read_only_views_with_the_motion_index_and_time():
    motion = make_motion(5, np.array([10.0, 10.1, 10.2, 10.3, 10.4]))
    _, recorder = play_to_end(motion, timeout=5.0, speed=None)
    for i, frame in enumerate(recorder.frames):
        assert frame.index == i
        assert frame.time_s == motion.times_s[i]
        assert frame.positions_m[0, 0, 0] * X_PER_FRAME == i
        assert not frame.positions_m.flags.writeable
        assert not frame.states.flags.writeable
        assert np.shares_memory(frame.positions_m, motion.positions_m)


def test_status_listener_sees_each_state_from_the_source_thread():
    source = ReplaySource(make_motion(5), speed=None, name="replay-under-test")
    seen = []
    source.add_status_listener(lambda s: seen.append((s.state, threading.current_thread().name)))
    source.start()
    wait_for_state(source, SourceState.FINISHED, timeout=5.0)
    source.stop()
    assert seen == [(SourceState.STARTING, "replay-under-test"),
                    (SourceState.RUNNING, "replay-under-test"),
                    (SourceState.FINISHED, "replay-under-test")]


def test_a_failing_status_listener_is_logged_and_the_replay_goes_on(caplog):
    def broken(status):
        raise RuntimeError("widget gone")

    source = ReplaySource(make_motion(5), speed=None)
    source.add_status_listener(broken)
    recorder = Recorder()
    source.add_consumer(recorder)
    with caplog.at_level(logging.ERROR, logger="kinect.source"):
        source.start()
        wait_for_state(source, SourceState.FINISHED, timeout=5.0)
        source.stop()
    assert len(recorder.frames) == 5
    assert "widget gone" in caplog.text


def test_a_consumer_that_raises_fails_the_source_with_the_reason(caplog):
    class DiskFull:
        def put(self, frame):
            if frame.index == 5:
                raise OSError("no space left on device")
            return True

        def __repr__(self):
            return "DiskFull()"

    source = ReplaySource(make_motion(100), speed=None)
    source.add_consumer(DiskFull())
    states = []
    source.add_status_listener(lambda s: states.append(s.state))
    with caplog.at_level(logging.ERROR, logger="kinect.source"):
        source.start()
        wait_for_state(source, SourceState.FAILED, timeout=5.0)
        source.stop()
    status = source.status
    assert "DiskFull()" in status.reason
    assert "frame 5" in status.reason
    assert "OSError: no space left on device" in status.reason
    assert status.frames_delivered == 5
    assert states[-1] is SourceState.FAILED
    assert "no space left on device" in caplog.text
    assert not source.running


def test_remove_consumer_stops_delivery_to_it():
    source = ReplaySource(make_motion(5), speed=None)
    kept, removed = Recorder(), Recorder()
    source.add_consumer(kept)
    source.add_consumer(removed)
    source.remove_consumer(removed)
    source.remove_consumer(removed)  # a second removal is harmless
    source.start()
    wait_for_state(source, SourceState.FINISHED, timeout=5.0)
    source.stop()
    assert len(kept.frames) == 5 and not removed.frames


def test_remove_status_listener_takes_a_bound_method():
    class Panel:
        def __init__(self):
            self.states = []

        def on_status(self, status):
            self.states.append(status.state)

    panel = Panel()
    source = ReplaySource(make_motion(5), speed=None)
    source.add_status_listener(panel.on_status)
    source.remove_status_listener(panel.on_status)
    source.start()
    wait_for_state(source, SourceState.FINISHED, timeout=5.0)
    source.stop()
    assert panel.states == []


def test_display_and_recorder_consumers_together():
    source = ReplaySource(make_motion(300), speed=None)
    latest, queue = LatestFrame(), FrameQueue(30 * 60)
    written = []
    source.add_consumer(latest)
    source.add_consumer(queue)
    writer = threading.Thread(target=lambda: written.extend(iter(queue.get, None)))
    writer.start()
    source.start()
    wait_for_state(source, SourceState.FINISHED, timeout=5.0)
    source.stop()
    queue.close()
    writer.join(1.0)
    assert [f.index for f in written] == list(range(300))
    frame, serial = latest.get()
    assert frame.index == 299 and serial == 300


def test_starting_twice_is_refused_and_stop_before_start_is_harmless():
    baseline = threading.active_count()
    source = ReplaySource(make_motion(300))
    assert source.stop()
    with source:
        assert threading.active_count() == baseline + 1
        with pytest.raises(RuntimeError, match="already running"):
            source.start()
    assert threading.active_count() == baseline
    assert not source.running


def test_an_empty_motion_cannot_be_replayed():
    with pytest.raises(KinectError, match="no frames"):
        ReplaySource(make_motion(0))


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match="speed"):
        ReplaySource(make_motion(3), speed=-1.0)
    with pytest.raises(IndexError):
        ReplaySource(make_motion(3), start_frame=3)


class FlakySensor(FrameSource):
    """A stand-in for a live backend: unplugged once, then back."""

    def __init__(self, fail_with: Exception | None = None):
        super().__init__(name="flaky-sensor")
        self.fail_with = fail_with
        self.frame = make_motion(1).frame(0)

    joint_set = property(lambda self: ONE_JOINT)
    meta = property(lambda self: {"sensor": "fake"})
    max_bodies = property(lambda self: 1)
    fps_nominal = property(lambda self: FPS)

    def _run(self):
        if self.fail_with is not None:
            raise self.fail_with
        self._set_state(SourceState.RUNNING)
        self._deliver(self.frame)
        self._set_state(SourceState.DISCONNECTED, "USB device removed")
        self._wait(0.01)
        self._set_state(SourceState.RUNNING)
        while not self._stopping:
            self._deliver(self.frame, due=time.perf_counter())
            self._wait(1 / FPS)


def test_a_live_source_reports_disconnection_with_the_reason_and_recovers():
    sensor = FlakySensor()
    seen = []
    sensor.add_status_listener(lambda s: seen.append((s.state, s.reason)))
    recorder = Recorder()
    sensor.add_consumer(recorder)
    with sensor:
        recorder.wait_for(3)
    assert seen == [(SourceState.STARTING, ""), (SourceState.RUNNING, ""),
                    (SourceState.DISCONNECTED, "USB device removed"), (SourceState.RUNNING, ""),
                    (SourceState.STOPPED, "")]
    assert sensor.status.frames_late == 0


@pytest.mark.parametrize("error, reason", [
    (RuntimeError("sensor exploded"), "RuntimeError: sensor exploded"),
    (KinectError("device not found", where="usb 1-2"), "usb 1-2: device not found"),
])
def test_an_exception_in_run_is_failed_with_the_reason(error, reason, caplog):
    sensor = FlakySensor(fail_with=error)
    with caplog.at_level(logging.ERROR, logger="kinect.source"):
        sensor.start()
        wait_for_state(sensor, SourceState.FAILED, timeout=5.0)
        sensor.stop()
    assert sensor.status.reason == reason
    assert reason in caplog.text
    assert not sensor.running

"""ReplaySource timing and control, and the FrameSource thread contract.

Delivery times are read with perf_counter inside the consumer, i.e. on the
source thread, so the test thread being descheduled does not count.  The
schedule's start is estimated as the earliest ``delivered_n - t_n / speed``:
no frame is delivered before it is due, so that is the source's anchor to
within microseconds, and one late first frame does not shift every error.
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
from kinect.replay import ReplaySource
from kinect.source import FrameSource, SourceState

ONE_JOINT = JointSet.custom("one_joint", ["Root"], [-1])
TOLERANCE_S = 0.005
FPS = 30.0


def make_motion(n_frames: int, times_s=None) -> Motion:
    """One body, one joint; the x coordinate is the frame index."""
    p = np.zeros((n_frames, 1, 3), np.float32)
    p[:, 0, 0] = np.arange(n_frames)
    return Motion.from_positions(ONE_JOINT, p, times_s, fps_nominal=FPS)


class Recorder:
    """A consumer noting when (perf_counter, on the source thread) each frame came.

    With ``keep_frames=False`` it keeps only indices and times, so that a long
    replay does not grow the heap and trigger slow full garbage collections
    on the source thread.
    """

    def __init__(self, keep_frames: bool = True):
        self.at: list[float] = []
        self.frames = []
        self.indices: list[int] = []
        self.keep_frames = keep_frames
        self.arrived = threading.Condition()

    def put(self, frame) -> bool:
        now = time.perf_counter()
        with self.arrived:
            self.at.append(now)
            self.indices.append(frame.index)
            if self.keep_frames:
                self.frames.append(frame)
            self.arrived.notify_all()
        return True

    def wait_for(self, count: int, timeout: float = 5.0) -> None:
        with self.arrived:
            assert self.arrived.wait_for(lambda: len(self.indices) >= count, timeout), \
                f"only {len(self.indices)} of {count} frames arrived"

    @property
    def times_s(self) -> np.ndarray:
        return np.array([f.time_s for f in self.frames])


def wait_for_state(source: FrameSource, state: SourceState, timeout: float) -> None:
    deadline = time.perf_counter() + timeout
    while source.status.state is not state:
        assert time.perf_counter() < deadline, f"state {source.status} after {timeout} s"
        time.sleep(0.005)


def play_to_end(motion: Motion, timeout: float, keep_frames: bool = True,
                **kwargs) -> tuple[ReplaySource, Recorder]:
    source = ReplaySource(motion, **kwargs)
    recorder = Recorder(keep_frames)
    source.add_consumer(recorder)
    source.start()
    wait_for_state(source, SourceState.FINISHED, timeout)
    assert source.stop()
    return source, recorder


def schedule_errors_s(recorder: Recorder, motion: Motion, speed: float) -> np.ndarray:
    """Delivery time minus due time, per frame, in seconds."""
    offsets_s = (motion.times_s - motion.times_s[0]) / speed
    delivered_s = np.array(recorder.at)
    start = np.min(delivered_s - offsets_s)
    return delivered_s - (start + offsets_s)


# -- timing --------------------------------------------------------------------------


def test_ten_minute_take_at_speed_100_is_on_schedule_without_drift():
    motion = make_motion(18_000)  # 10 minutes at 30 fps
    source, recorder = play_to_end(motion, timeout=30.0, keep_frames=False, speed=100.0)
    assert recorder.indices == list(range(18_000))
    status = source.status
    assert (status.frames_delivered, status.frames_dropped) == (18_000, 0)
    errors_s = schedule_errors_s(recorder, motion, 100.0)
    # Drift would make the error grow along the take: the typical error at
    # the end is that of the start.
    assert abs(np.median(errors_s[-1800:])) < 0.001
    assert abs(np.median(errors_s[:1800])) < 0.001
    # Not "every frame": at 3000 frames/s the thread never sleeps, and this
    # shared 2-vCPU VM takes the CPU away (host steal time, or another
    # thread's long GIL hold in a busy test process) for 5-15 ms a few times a
    # minute; the ~15-45 frames due then are late by the stall, and the source
    # catches up.  So stalls are checked, not frames: each run of late frames
    # is caught up within 50 ms (150 frames at this speed), and they add up to
    # a small part of the take.  Drift or a systematic oversleep would make
    # most frames late.
    late = np.abs(errors_s) > TOLERANCE_S
    edges = np.diff(np.concatenate([[0], late.astype(np.int8), [0]]))
    runs = np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)
    assert runs.max(initial=0) <= 150, f"a stall of {runs.max()} late frames was not caught up"
    assert late.mean() <= 0.05, f"{late.sum()} frames off by more than 5 ms"
    assert np.abs(errors_s).max() < 0.05


def test_real_time_replay_is_on_schedule():
    motion = make_motion(60)
    _, recorder = play_to_end(motion, timeout=5.0)
    assert recorder.indices == list(range(60))
    assert np.abs(schedule_errors_s(recorder, motion, 1.0)).max() <= TOLERANCE_S


def test_a_gap_in_the_timestamps_is_a_pause_in_delivery():
    times_s = np.arange(20) / FPS
    times_s[10:] += 2.0
    motion = make_motion(20, times_s)
    _, recorder = play_to_end(motion, timeout=6.0)
    assert recorder.at[10] - recorder.at[9] == pytest.approx(2.0 + 1 / FPS, abs=TOLERANCE_S)
    assert np.abs(schedule_errors_s(recorder, motion, 1.0)).max() <= TOLERANCE_S


def test_speed_none_is_fast_and_lossless():
    motion = make_motion(18_000)
    queue = FrameQueue(18_000)
    source = ReplaySource(motion, speed=None)
    recorder = Recorder()
    source.add_consumer(queue)
    source.add_consumer(recorder)
    start = time.perf_counter()
    source.start()
    wait_for_state(source, SourceState.FINISHED, timeout=10.0)
    elapsed = time.perf_counter() - start
    source.stop()
    assert elapsed < 5.0  # 10 minutes of recording
    assert [f.index for f in queue.drain()] == recorder.indices == list(range(18_000))
    assert queue.dropped == 0
    assert source.status.frames_dropped == 0
    assert source.status.frames_late == 0


def test_a_full_consumer_drops_and_the_source_counts_it():
    queue = FrameQueue(10)
    source = ReplaySource(make_motion(50), speed=None)
    source.add_consumer(queue)
    source.start()
    wait_for_state(source, SourceState.FINISHED, timeout=5.0)
    source.stop()
    assert queue.dropped == source.status.frames_dropped == 40
    assert source.status.frames_delivered == 50


# -- looping, seeking, pausing, speed ---------------------------------------------------


def test_loop_wraps_with_one_frame_period_and_monotonic_times():
    motion = make_motion(10)
    source = ReplaySource(motion, speed=10.0, loop=True)
    recorder = Recorder()
    source.add_consumer(recorder)
    with source:
        recorder.wait_for(35)
        assert source.status.state is SourceState.RUNNING
    assert source.status.state is SourceState.STOPPED
    assert recorder.indices[:35] == list(range(10)) * 3 + list(range(5))
    times_s = recorder.times_s
    assert np.all(np.diff(times_s) > 0)
    np.testing.assert_allclose(np.diff(times_s), 1 / FPS)
    assert recorder.frames[10].time_s == pytest.approx(motion.duration_s)
    assert recorder.at[10] - recorder.at[9] == pytest.approx(1 / FPS / 10, abs=TOLERANCE_S)
    assert source.loop_count >= 3


def test_seek_delivers_the_target_at_once_and_continues_on_schedule():
    motion = make_motion(300)
    source = ReplaySource(motion)
    recorder = Recorder()
    source.add_consumer(recorder)
    with source:
        recorder.wait_for(3)
        source.seek(200)
        asked = time.perf_counter()
        first_after = len(recorder.frames)
        recorder.wait_for(first_after + 3)
    indices = recorder.indices
    k = indices.index(200)
    assert k <= first_after + 1  # at most one frame was already on its way
    assert indices[k:k + 3] == [200, 201, 202]
    assert recorder.at[k] - asked < 0.05
    assert recorder.at[k + 1] - recorder.at[k] == pytest.approx(1 / FPS, abs=TOLERANCE_S)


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


def test_pause_holds_delivery_and_resume_continues_in_order():
    source = ReplaySource(make_motion(300))
    recorder = Recorder()
    source.add_consumer(recorder)
    with source:
        recorder.wait_for(3)
        source.pause()
        held = len(recorder.frames)
        time.sleep(0.3)
        assert len(recorder.frames) <= held + 1  # one may have been on its way
        assert source.paused
        held = len(recorder.frames)
        source.resume()
        recorder.wait_for(held + 3)
    assert recorder.indices == list(range(len(recorder.frames)))
    assert recorder.at[held + 2] - recorder.at[held + 1] == pytest.approx(1 / FPS, abs=TOLERANCE_S)


def test_set_speed_changes_the_rate_without_skipping():
    source = ReplaySource(make_motion(3000))
    recorder = Recorder()
    source.add_consumer(recorder)
    with source:
        recorder.wait_for(3)
        source.set_speed(10.0)
        changed = len(recorder.frames)
        recorder.wait_for(changed + 20)
    assert recorder.indices == list(range(len(recorder.frames)))
    at = np.array(recorder.at[changed + 2:changed + 20])
    np.testing.assert_allclose(np.diff(at), 1 / FPS / 10, atol=TOLERANCE_S)
    assert source.speed == 10.0
    with pytest.raises(ValueError, match="speed"):
        source.set_speed(0)


def test_set_speed_none_delivers_the_rest_at_once():
    source = ReplaySource(make_motion(3000))
    recorder = Recorder()
    source.add_consumer(recorder)
    source.start()
    recorder.wait_for(3)
    source.set_speed(None)
    wait_for_state(source, SourceState.FINISHED, timeout=5.0)
    source.stop()
    assert recorder.indices == list(range(3000))


def test_start_paused_holds_at_start_frame_until_resumed():
    source = ReplaySource(make_motion(300), start_frame=100)
    recorder = Recorder()
    source.add_consumer(recorder)
    source.pause()
    with source:
        time.sleep(0.1)
        assert not recorder.frames
        source.resume()
        recorder.wait_for(2)
    assert recorder.indices[:2] == [100, 101]


def test_start_after_the_end_plays_again_from_start_frame():
    motion = make_motion(10)
    source, recorder = play_to_end(motion, timeout=5.0, speed=None, start_frame=7)
    assert recorder.indices == [7, 8, 9]
    assert source.position == 9
    source.start()
    wait_for_state(source, SourceState.FINISHED, timeout=5.0)
    source.stop()
    assert recorder.indices == [7, 8, 9, 7, 8, 9]


# -- stopping and the thread contract ------------------------------------------------------


@pytest.mark.parametrize("gap_s, paused", [(0.0, False), (60.0, False), (0.0, True)],
                         ids=["playing", "sleeping-in-a-gap", "paused"])
def test_stop_returns_within_200_ms(gap_s, paused):
    times_s = np.arange(600) / FPS
    times_s[5:] += gap_s
    source = ReplaySource(make_motion(600, times_s))
    recorder = Recorder()
    source.add_consumer(recorder)
    source.start()
    recorder.wait_for(5)
    if paused:
        source.pause()
    start = time.perf_counter()
    assert source.stop(timeout=1.0)
    assert time.perf_counter() - start < 0.2
    assert not source.running
    assert source.status.state is SourceState.STOPPED


def test_frames_are_read_only_views_with_the_motion_index_and_time():
    motion = make_motion(5, np.array([10.0, 10.1, 10.2, 10.3, 10.4]))
    _, recorder = play_to_end(motion, timeout=5.0, speed=None)
    for i, frame in enumerate(recorder.frames):
        assert frame.index == i
        assert frame.time_s == motion.times_s[i]
        assert frame.positions_m[0, 0, 0] == i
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

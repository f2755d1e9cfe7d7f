"""The Recorder: who waits for a slow disk, what a take says about itself."""

from __future__ import annotations

import threading
import time
from datetime import datetime

import numpy as np
import pytest

import kinect.recorder as recorder_module
from kinect.recorder import Recorder
from kinect.recordings import open_recording
from kinect.replay import LOOP_GAP_S, ReplaySource
from kinect.source import SourceState
from kinect.take import TakeWriter, open_take
from tests.test_replay import FPS, X_PER_FRAME, Burst, make_motion


LIVE_META = {"sensor": "fake sensor", "start_time": "2020-01-01T00:00:00+00:00"}


def wait_until(condition, timeout_s: float = 20.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.002)


@pytest.fixture
def stalled_disk(monkeypatch):
    """The recorder's writer stalls on its first frame until ``gate`` is set."""
    gate = threading.Event()

    class StalledWriter(TakeWriter):
        def append(self, frame):
            gate.wait(30.0)
            super().append(frame)

    monkeypatch.setattr(recorder_module, "TakeWriter", StalledWriter)
    return gate


def test_a_replay_recorded_onto_a_stalled_disk_keeps_every_frame(tmp_path, stalled_disk):
    source = ReplaySource(make_motion(300), speed=None)
    recorder = Recorder(source, tmp_path / "copy.ktake", queue_s=5 / FPS)  # room for 5 frames
    recorder.start()
    source.start()
    # The writer holds one frame and the queue five: the replay waits for room.
    wait_until(lambda: source.status.frames_delivered >= 6)
    assert source.status.state is SourceState.RUNNING and source.running
    stalled_disk.set()
    wait_until(lambda: source.status.state is SourceState.FINISHED)
    source.stop()
    recorder.stop()
    assert recorder.error is None
    assert recorder.dropped == source.status.frames_dropped == 0
    with open_take(tmp_path / "copy.ktake") as take:
        assert take.frames == 300
        np.testing.assert_array_equal(take.motion.positions_m[:, 0, 0, 0] * X_PER_FRAME, np.arange(300))


def test_a_live_source_recorded_onto_a_stalled_disk_drops_and_counts(tmp_path, stalled_disk):
    source = Burst(make_motion(300), LIVE_META)
    recorder = Recorder(source, tmp_path / "live.ktake", queue_s=5 / FPS)
    recorder.start()
    source.start()
    # The sensor does not wait: it is done while the disk still stalls.
    wait_until(lambda: source.status.state is SourceState.FINISHED)
    stalled_disk.set()
    source.stop()
    recorder.stop()
    assert recorder.error is None
    written = recorder.frames_written
    # A full queue, and the frame the writer held if it had taken one before the burst.
    assert written in (5, 6)
    assert recorder.dropped == source.status.frames_dropped == 300 - written
    with open_take(tmp_path / "live.ktake") as take:
        assert take.frames == written


def test_a_recorder_that_ends_by_itself_releases_a_replay_waiting_for_room(tmp_path, stalled_disk):
    source = ReplaySource(make_motion(300), speed=None, loop=True)
    recorder = Recorder(source, tmp_path / "short.ktake", queue_s=5 / FPS, max_duration_s=2.0)
    recorder.start()
    source.start()
    wait_until(lambda: source.status.frames_delivered >= 6)
    stalled_disk.set()
    recorder.finished.wait(20.0)
    assert recorder.finished.is_set()
    # The replay goes on for the display: nothing is left waiting on the closed queue.
    delivered = source.status.frames_delivered
    wait_until(lambda: source.status.frames_delivered > delivered + 100)
    assert source.stop()
    assert recorder.frames_written == 60


def test_a_take_recorded_from_the_demo_has_its_own_start_time_and_keeps_the_credits_apart(tmp_path):
    from resources import DEMO_TAKE

    demo = open_recording(DEMO_TAKE)
    assert demo.meta["start_time"] is None and demo.meta["notes"]
    source = ReplaySource(demo, speed=None)
    path = tmp_path / "from-demo.ktake"
    recorder = Recorder(source, path, meta={"dancer": "Ana", "dance": "Salsa",
                                            "body_names": ["Ana", "Ben"],
                                            "start_time": "1999-01-01T00:00:00+00:00"})
    before = datetime.now().astimezone()
    recorder.start()
    source.start()
    wait_until(lambda: source.status.state is SourceState.FINISHED)
    source.stop()
    recorder.stop()
    after = datetime.now().astimezone()
    with open_take(path) as take:
        meta = take.motion.meta
        assert take.frames == demo.n_frames
    # The capture clock's start time: local wall time with its offset.
    start = datetime.fromisoformat(meta["start_time"])
    assert start.utcoffset() == before.utcoffset() and before <= start <= after
    # What the demo says about itself is kept under recorded_from, never as the take's own.
    origin = meta["recorded_from"]
    assert origin["notes"] == demo.meta["notes"] and origin["title"] == demo.meta["title"]
    assert origin["format"] == "ktake" and "start_time" not in origin
    assert "notes" not in meta and "title" not in meta
    assert (meta["dancer"], meta["dance"], meta["body_names"]) == ("Ana", "Salsa", ["Ana", "Ben"])


def test_a_live_source_meta_is_the_take_own_but_not_its_start_time(tmp_path):
    source = Burst(make_motion(3), LIVE_META)
    path = tmp_path / "live.ktake"
    recorder = Recorder(source, path, meta={"title": "Warm-up"})
    recorder.start()
    source.start()
    wait_until(lambda: source.status.state is SourceState.FINISHED)
    source.stop()
    recorder.stop()
    with open_take(path) as take:
        meta = take.motion.meta
    assert meta["sensor"] == "fake sensor" and meta["title"] == "Warm-up"
    assert meta["start_time"] != "2020-01-01T00:00:00+00:00" and "recorded_from" not in meta


def test_a_take_recorded_across_the_demo_loop_point_marks_the_seam_as_a_gap(tmp_path):
    from resources import DEMO_TAKE

    demo = open_recording(DEMO_TAKE)
    source = ReplaySource(demo, speed=None, loop=True, start_frame=demo.n_frames - 30)
    path = tmp_path / "seam.ktake"
    recorder = Recorder(source, path, max_duration_s=3.0)
    recorder.start()
    source.start()
    assert recorder.finished.wait(20.0)
    source.stop()
    recorder.stop()
    with open_take(path) as take:
        steps = np.diff(take.motion.times_s)
    gaps = steps[steps > 0.5]
    assert len(gaps) == 1 and gaps[0] == pytest.approx(demo.frame_time_s + LOOP_GAP_S)


def test_a_writer_that_fails_at_the_first_frame_is_an_error_not_a_type_error(tmp_path, monkeypatch):
    def full_disk(*args, **kwargs):
        raise OSError(28, "No space left on device", str(tmp_path / "full.ktake"))

    monkeypatch.setattr(recorder_module, "TakeWriter", full_disk)
    source = ReplaySource(make_motion(30), speed=None)
    recorder = Recorder(source, tmp_path / "full.ktake")
    recorder.start()
    source.start()
    assert recorder.finished.wait(20.0)
    source.stop()
    recorder.stop()
    assert isinstance(recorder.error, OSError)
    assert recorder.recorded_s == 0.0 and recorder.frames_written == 0


def test_a_dangling_symlink_is_a_taken_name(tmp_path):
    from kinect.errors import KinectError
    out = tmp_path / "x.ktake"
    out.symlink_to(tmp_path / "nowhere.ktake")
    with pytest.raises(KinectError, match=r"x\.ktake: already exists as a link to .*nowhere\.ktake, "
                                          r"which does not; choose another name"):
        Recorder(ReplaySource(make_motion(30), speed=None), out).start()


@pytest.mark.parametrize("fps", [1e9, float("nan"), 0.0, 30.0])
def test_the_queue_is_never_sized_from_an_absurd_rate(fps):
    from kinect.recorder import MAX_QUEUE_FPS, queue_frames
    assert 1 <= queue_frames(fps, 60.0) <= MAX_QUEUE_FPS * 60
    assert queue_frames(30.0, 60.0) == 1800


def test_two_recorders_racing_for_one_name_keep_one_take_and_fail_the_other(tmp_path):
    # Both pass the name check at start; the take file is created exclusively at the first
    # frame, so the second is an error naming the file, and the first take is untouched.
    from kinect.errors import KinectError

    path = tmp_path / "x.ktake"
    first_source = ReplaySource(make_motion(30), speed=None)
    second_source = ReplaySource(make_motion(30), speed=None)
    first, second = Recorder(first_source, path), Recorder(second_source, path)
    first.start()
    second.start()
    first_source.start()
    wait_until(lambda: first_source.status.state is SourceState.FINISHED)
    first_source.stop()
    first.stop()
    second_source.start()
    assert second.finished.wait(20.0)
    second_source.stop()
    second.stop()
    assert first.error is None and first.frames_written == 30
    assert isinstance(second.error, KinectError) and "x.ktake" in str(second.error)
    assert "exists" in str(second.error) and second.frames_written == 0
    with open_take(path) as take:
        assert take.frames == 30
        take.verify()

"""Video beside a take: names, the writer's timestamps and drops, a kill, errors, and the
reader's frame at a skeleton time (no drift over ten minutes)."""

from __future__ import annotations

import errno
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import kinect.video as video_module
from convert.motion import Motion
from kinect.errors import KinectError
from kinect.images import COLOR, DEPTH, WEBCAM, CameraModel
from kinect.recorder import Recorder
from kinect.source import FrameSource, SourceState
from kinect.take import open_take
from kinect.video import VideoReader, VideoRecorder, video_path, video_paths
from tests.test_replay import FPS, ONE_JOINT, make_motion
from tests.test_take import sigkill_child_after
from tests.video_fixtures import ImageFeed, code_image, image, read_code

CHILD = Path(__file__).with_name("video_writer_child.py")
CAMERA = CameraModel(160, 120, 1.0226, 0.7966, mirrored=True)


def wait_until(condition, timeout_s: float = 30.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.002)


def one_line(error: BaseException, path) -> str:
    text = str(error)
    assert "\n" not in text and str(path) in text, text
    return text


def record(tmp_path, kind, times_s, *, camera=None, live=False, **kwargs) -> VideoRecorder:
    """Record bar-code frames at ``times_s`` through a feed, and wait for the file."""
    feed = ImageFeed(live=live, camera=camera)
    recorder = VideoRecorder(feed, tmp_path / "take.ktake", kind, **kwargs)
    recorder.start()
    for i, t in enumerate(times_s):
        feed.deliver(image(kind, i, t, code_image(kind, i)))
    recorder.stop()
    assert recorder.finished.is_set() and recorder.error is None, recorder.error
    return recorder


def device_times(n: int, *, start_s: float = 1234.0, gap_after: int | None = None,
                 gap_s: float = 3.0, seed: int = 0) -> np.ndarray:
    """A 30 fps device clock in whole microseconds with up to ±3 ms of jitter."""
    rng = np.random.default_rng(seed)
    t = start_s + np.arange(n) / FPS + rng.uniform(-0.003, 0.003, n)
    if gap_after is not None:
        t[gap_after + 1:] += gap_s
    return np.round(t, 6)


# -- names ------------------------------------------------------------------------------

def test_a_takes_videos_are_named_after_it(tmp_path):
    take = tmp_path / "Salsa 3.ktake"
    assert video_path(take, COLOR) == tmp_path / "Salsa 3.color.mp4"
    assert video_path(take, WEBCAM) == tmp_path / "Salsa 3.webcam.mp4"
    assert video_path(take, DEPTH) == tmp_path / "Salsa 3.depth.mkv"
    with pytest.raises(ValueError, match="no video for image kind"):
        video_path(take, "thermal")
    assert video_paths(take) == {}
    video_path(take, DEPTH).write_bytes(b"")
    (tmp_path / "Salsa 3.color.mp4.part").write_bytes(b"")
    assert video_paths(take) == {DEPTH: tmp_path / "Salsa 3.depth.mkv"}


# -- the clock ----------------------------------------------------------------------------

@pytest.mark.parametrize("kind", [COLOR, DEPTH])
def test_every_frames_sensor_time_comes_back_across_a_gap(tmp_path, kind):
    times = device_times(120, gap_after=50)
    recorder = record(tmp_path, kind, times, camera=CAMERA)
    assert recorder.frames_written == 120 and recorder.skipped == 0 == recorder.dropped
    with VideoReader(recorder.path) as reader:
        assert reader.kind == kind and len(reader) == 120
        assert (reader.width, reader.height) == (160, 120)
        assert reader.camera == CAMERA
        # Exact to the container's tick: 1 µs in MP4 (so exact here), 1 ms in Matroska.
        assert reader.tick_s == (1e-6 if kind == COLOR else 1e-3)
        assert np.max(np.abs(reader.times_s - times)) <= reader.tick_s / 2 + 1e-9
        assert reader.times_s[0] == times[0]
        # The frame recorded with each skeleton frame is the one shown at its time.
        for i in [0, 1, 2, 49, 50, 51, 52, 119, 7, 3]:
            shown = reader.frame_at(times[i])
            assert shown.index == i and read_code(shown.pixels) == i
            assert reader.frame_at(times[i] - 0.002).index == i - 1 if i else True
        # In the gap the last frame before it stays; before the first, nothing.
        assert reader.frame_at(times[50] + 2.0).index == 50
        assert reader.frame_at(times[0] - 0.01) is None
        assert reader.frame_at(times[-1] + 60).index == 119


def test_depth_is_lossless(tmp_path):
    from tests.video_fixtures import depth_scene
    feed = ImageFeed(live=False)
    recorder = VideoRecorder(feed, tmp_path / "take.ktake", DEPTH)
    recorder.start()
    scenes = [depth_scene(i, 160, 120) for i in range(10)]
    for i, pixels in enumerate(scenes):
        feed.deliver(image(DEPTH, i, 10 + i / FPS, pixels))
    recorder.stop()
    with VideoReader(recorder.path) as reader:
        for i in (0, 9, 4, 5):
            frame = reader.frame(i)
            assert frame.pixels.dtype == np.uint16 and not frame.pixels.flags.writeable
            np.testing.assert_array_equal(frame.pixels, scenes[i])


def test_a_closed_depth_video_is_listed_from_its_cues_as_from_its_packets(tmp_path, monkeypatch):
    times = device_times(200, gap_after=120)
    recorder = record(tmp_path, DEPTH, times)
    listed = []
    demuxed = VideoReader._demuxed
    monkeypatch.setattr(VideoReader, "_demuxed", lambda self: listed.append(1) or demuxed(self))
    with VideoReader(recorder.path) as reader:
        from_cues = reader.times_s.copy()
        assert read_code(reader.frame_at(times[150]).pixels) == 150
    assert listed == [], "a closed depth video needs no pass over its packets"
    monkeypatch.setattr(VideoReader, "_indexed", lambda self: None)
    with VideoReader(recorder.path) as reader:
        np.testing.assert_array_equal(reader.times_s, from_cues)
    assert listed == [1]


def test_a_frame_not_after_the_previous_one_is_skipped_and_reported(tmp_path):
    times = [5.0, 5.0333, 5.0333, 5.02, 5.0666]
    recorder = record(tmp_path, COLOR, times)
    assert recorder.frames_written == 3 and recorder.skipped == 2
    assert len(recorder.warnings) == 1 and "2 of 5 color images" in recorder.warnings[0]
    with VideoReader(recorder.path) as reader:
        assert reader.times_s.tolist() == [5.0, 5.0333, 5.0666]
        assert [read_code(reader.frame(i).pixels) for i in range(3)] == [0, 1, 4]


# -- the sources' rule: images drop, skeletons never ----------------------------------------

class WithImages(FrameSource):
    """A source with a colour stream: per skeleton frame, first its image (same time)."""

    def __init__(self, motion: Motion, *, live: bool):
        super().__init__(name="with images")
        self.live = live
        self.motion = motion

    joint_set = property(lambda self: ONE_JOINT)
    meta = property(lambda self: {"sensor": "fake"})
    max_bodies = property(lambda self: 1)
    fps_nominal = property(lambda self: FPS)
    image_kinds = property(lambda self: (COLOR, DEPTH))

    def camera(self, kind):
        return CAMERA

    def _run(self):
        self._set_state(SourceState.RUNNING)
        for i in range(self.motion.n_frames):
            if self._stopping:
                return
            frame = self.motion.frame(i)
            self._deliver_image(image(DEPTH, i, frame.time_s, code_image(DEPTH, i)))
            self._deliver_image(image(COLOR, i, frame.time_s, code_image(COLOR, i)))
            self._deliver(frame)


@pytest.fixture
def stalled_video(monkeypatch):
    """Video writers stall on their first frame until ``gate`` is set."""
    gate = threading.Event()
    write = VideoRecorder._write

    def stalled(self, img):
        gate.wait(30.0)
        write(self, img)

    monkeypatch.setattr(VideoRecorder, "_write", stalled)
    return gate


def test_a_live_source_drops_images_for_a_stalled_video_and_never_a_skeleton_frame(
        tmp_path, stalled_video):
    source = WithImages(make_motion(300), live=True)
    take = tmp_path / "live.ktake"
    recorder = Recorder(source, take)
    video = VideoRecorder(source, take, COLOR, queue_s=5 / FPS)  # room for 5 images
    recorder.start()
    video.start()
    source.start()
    wait_until(lambda: source.status.state is SourceState.FINISHED)
    stalled_video.set()
    source.stop()
    recorder.stop()
    video.stop()
    assert recorder.error is None and video.error is None
    # The depth images went past: only colour images are this recorder's.
    assert video.frames_written in (5, 6)
    assert video.dropped == source.images_dropped == 300 - video.frames_written
    assert source.status.frames_dropped == 0 and recorder.dropped == 0
    with open_take(take) as t:
        assert t.frames == 300
    with VideoReader(video.path) as reader:
        codes = [read_code(reader.frame(i).pixels) for i in range(len(reader))]
        assert len(codes) == video.frames_written and codes == sorted(codes)
        np.testing.assert_allclose(reader.times_s, source.motion.times_s[codes], rtol=0,
                                   atol=reader.tick_s / 2)


def test_a_replay_waits_for_a_stalled_video_and_keeps_every_image(tmp_path, stalled_video):
    source = WithImages(make_motion(200), live=False)
    video = VideoRecorder(source, tmp_path / "copy.ktake", DEPTH, queue_s=5 / FPS)
    video.start()
    source.start()
    wait_until(lambda: source.status.frames_delivered >= 5)
    assert source.status.state is SourceState.RUNNING
    stalled_video.set()
    wait_until(lambda: source.status.state is SourceState.FINISHED)
    source.stop()
    video.stop()
    assert video.error is None and video.dropped == source.images_dropped == 0
    with VideoReader(video.path) as reader:
        assert len(reader) == 200
        assert [read_code(reader.frame(i).pixels) for i in (0, 199, 100)] == [0, 199, 100]


# -- a kill keeps everything up to the last second ---------------------------------------------

def load_child():
    import importlib.util
    spec = importlib.util.spec_from_file_location("video_writer_child", CHILD)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.slow
@pytest.mark.skipif(not hasattr(signal, "SIGKILL"), reason="needs SIGKILL")
@pytest.mark.parametrize("kind", [COLOR, DEPTH])
def test_sigkill_while_recording_keeps_the_video_up_to_the_last_second(tmp_path, kind):
    take = tmp_path / "killed.ktake"
    reported = sigkill_child_after([str(CHILD), str(take), kind], 150)
    frame_time_s = load_child().frame_time_s
    with VideoReader(video_path(take, kind)) as reader:
        # A second of frames (a keyframe's fragment or cluster) and the one the encoder holds.
        assert len(reader) >= reported + 1 - int(FPS) - 1
        want = np.array([frame_time_s(i) for i in range(len(reader))])
        assert np.max(np.abs(reader.times_s - want)) <= reader.tick_s / 2 + 1e-9
        for i in [0, 45, 46, len(reader) - 1, 10]:
            shown = reader.frame_at(frame_time_s(i))
            assert shown.index == i and read_code(shown.pixels) == i


# -- errors end the video, never the take ----------------------------------------------------

def test_a_missing_folder_or_an_existing_file_is_one_line_in_error(tmp_path):
    feed = ImageFeed()
    missing = VideoRecorder(feed, tmp_path / "no such folder" / "t.ktake", COLOR)
    missing.start()
    assert missing.finished.is_set() and feed.consumers == []
    assert "folder does not exist" in one_line(missing.error, tmp_path / "no such folder")
    video_path(tmp_path / "t.ktake", COLOR).write_bytes(b"someone's")
    existing = VideoRecorder(feed, tmp_path / "t.ktake", COLOR)
    existing.start()
    assert "already exists" in one_line(existing.error, existing.path)
    assert existing.path.read_bytes() == b"someone's"
    existing.stop()


class FillingDisk:
    """A file on a disk with ``room`` bytes left: a write beyond it fails with ENOSPC."""

    def __init__(self, path, room: int):
        self._file = open(path, "xb", buffering=0)
        self.room = room

    def write(self, data) -> int:
        if len(data) > self.room:
            raise OSError(errno.ENOSPC, "No space left on device")
        self.room -= len(data)
        return self._file.write(data)

    def __getattr__(self, name):
        return getattr(self._file, name)


def test_a_full_disk_ends_the_video_with_one_line_and_the_take_records_on(tmp_path, monkeypatch):
    monkeypatch.setattr(video_module, "_open_file", lambda path: FillingDisk(path, 12_000))
    source = WithImages(make_motion(300), live=False)
    take = tmp_path / "full.ktake"
    recorder = Recorder(source, take)
    video = VideoRecorder(source, take, COLOR)
    recorder.start()
    video.start()
    source.start()
    wait_until(lambda: source.status.state is SourceState.FINISHED)
    source.stop()
    recorder.stop()
    video.stop()
    assert video.finished.is_set()
    assert "the disk is full" in one_line(video.error, video.path)
    assert recorder.error is None and source.status.state is SourceState.FINISHED
    with open_take(take) as t:
        assert t.frames == 300
    # What reached the disk before it filled is a readable video of the first frames.
    with VideoReader(video.path) as reader:
        assert 0 < len(reader) < 300
        assert [read_code(reader.frame(i).pixels) for i in range(len(reader))] == list(
            range(len(reader)))


def test_a_video_without_a_single_image_leaves_no_file(tmp_path):
    recorder = VideoRecorder(ImageFeed(), tmp_path / "t.ktake", DEPTH)
    recorder.start()
    assert recorder.path.exists()
    recorder.stop()
    assert recorder.error is None and not recorder.path.exists()
    assert recorder.warnings == [f"{recorder.path}: no depth image arrived: no video was written"]
    assert video_paths(tmp_path / "t.ktake") == {}


def test_an_odd_sized_colour_image_is_an_error_not_a_crash(tmp_path):
    feed = ImageFeed(live=False)
    recorder = VideoRecorder(feed, tmp_path / "t.ktake", COLOR)
    recorder.start()
    feed.deliver(image(COLOR, 0, 1.0, np.zeros((121, 161, 3), np.uint8)))
    wait_until(recorder.finished.is_set)
    assert "needs even sizes" in one_line(recorder.error, recorder.path)
    recorder.stop()
    assert not recorder.path.exists()


# -- untrusted files -------------------------------------------------------------------------

def test_a_file_that_is_not_a_video_is_one_line(tmp_path):
    for name, data in [("empty.color.mp4", b""), ("junk.color.mp4", b"\x00junk" * 1000),
                       ("text.depth.mkv", b"hello, world\n")]:
        path = tmp_path / name
        path.write_bytes(data)
        with pytest.raises(KinectError) as excinfo:
            VideoReader(path)
        one_line(excinfo.value, path)
    with pytest.raises(KinectError, match="not a readable video"):
        VideoReader(tmp_path / "missing.color.mp4")


@pytest.mark.parametrize("kind", [COLOR, DEPTH])
def test_a_video_cut_short_reads_up_to_the_cut(tmp_path, kind):
    times = device_times(90)
    recorder = record(tmp_path, kind, times)
    data = recorder.path.read_bytes()
    cut = tmp_path / f"cut{recorder.path.suffix}"
    cut.write_bytes(data[:int(len(data) * 0.6)])
    with VideoReader(cut) as reader:
        assert 0 < len(reader) < 90
        last = reader.frame(len(reader) - 1)
        assert read_code(last.pixels) == len(reader) - 1
        np.testing.assert_allclose(reader.times_s, times[:len(reader)], atol=reader.tick_s)


def test_a_damaged_tag_is_one_line(tmp_path):
    feed = ImageFeed(live=False)
    recorder = VideoRecorder(feed, tmp_path / "t.ktake", COLOR)
    recorder._meta = lambda: {"version": 99}
    recorder.start()
    feed.deliver(image(COLOR, 0, 1.0, code_image(COLOR, 0)))
    recorder.stop()
    with pytest.raises(KinectError, match="unknown version") as excinfo:
        VideoReader(recorder.path)
    one_line(excinfo.value, recorder.path)


# -- review: no drift over ten minutes -----------------------------------------------------------

def drifting_take(minutes: float, seed: int):
    """Skeleton times of a take (30 fps, ±3 ms jitter, a 2.5 s gap) and the video
    frames recorded with them: 1 % of frames dropped at random."""
    n = int(minutes * 60 * FPS)
    skeleton_s = device_times(n, gap_after=n // 3, gap_s=2.5, seed=seed)
    rng = np.random.default_rng(seed + 1)
    recorded = np.flatnonzero(rng.random(n) >= 0.01)
    return skeleton_s, recorded


@pytest.mark.parametrize("kind, minutes", [(COLOR, 10.0), (DEPTH, 1.0)])
def test_review_shows_the_right_frame_over_a_long_take(tmp_path, kind, minutes):
    skeleton_s, recorded = drifting_take(minutes, seed=7)
    feed = ImageFeed(live=False)
    recorder = VideoRecorder(feed, tmp_path / "long.ktake", kind)
    recorder.start()
    for i in recorded:
        feed.deliver(image(kind, int(i), float(skeleton_s[i]), code_image(kind, int(i))))
    recorder.stop()
    assert recorder.error is None and recorder.frames_written == len(recorded)

    def expected(t: float) -> int | None:
        """The sensor frame the video shows at skeleton time t: the last recorded at or before."""
        k = np.searchsorted(skeleton_s[recorded], t, side="right") - 1
        return None if k < 0 else int(recorded[k])

    with VideoReader(recorder.path) as reader:
        seeks = []
        seek = reader._seek
        reader._seek = lambda index: (seeks.append(index), seek(index))
        # Playback: the review clock at every skeleton frame, then between them at 1.5x.
        for t in skeleton_s:
            shown = reader.frame_at(float(t))
            want = expected(t)
            assert read_code(shown.pixels) == want, f"at {t:.6f} s"
        assert len(seeks) == 1, "playing forward must not seek"
        # Between skeleton frames a time within a tick of a video frame's may show either
        # neighbour (Matroska keeps milliseconds); anywhere else exactly the right frame.
        def right(t: float) -> set:
            return {expected(t - reader.tick_s), expected(t + reader.tick_s)}

        for t in np.arange(skeleton_s[0], skeleton_s[-1], 1.5 / FPS)[::7]:
            assert read_code(reader.frame_at(float(t)).pixels) in right(t), f"at {t:.6f} s"
        # Scrubbing: random jumps both ways across the whole take.
        rng = np.random.default_rng(3)
        for t in rng.uniform(skeleton_s[0], skeleton_s[-1], 300):
            assert read_code(reader.frame_at(float(t)).pixels) in right(t), f"at {t:.6f} s"

"""The webcam as a reference camera: its clock mapped onto the skeleton clock, a missing
device, a camera that stops, and its images recorded as video.

There is no webcam here: FFmpeg's ``lavfi`` test source goes through the same PyAV
demuxing and decoding as ``v4l2`` (``dshow``, ``avfoundation``) capture does.
"""

from __future__ import annotations

import os
import threading
import time

import numpy as np
import pytest

import kinect.webcam as webcam_module
from kinect.buffers import FrameQueue
from kinect.errors import KinectError
from kinect.images import WEBCAM
from kinect.video import VideoReader, VideoRecorder
from kinect.webcam import ClockLink, Webcam, WebcamSource, list_webcams

TEST_PATTERN = "testsrc2=size=160x120:rate=30"


def wait_until(condition, timeout_s: float = 30.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.002)


class ScriptedClock:
    """A host clock whose k-th reading by the webcam's thread is ``webcam(k)`` and by any
    other thread (the skeleton source's) ``others(k)``: each its own script, whatever
    the two threads' interleaving."""

    def __init__(self, webcam, others):
        self._scripts = {True: webcam, False: others}
        self._counts = {True: 0, False: 0}
        self._lock = threading.Lock()

    def __call__(self) -> float:
        mine = threading.current_thread().name.startswith("webcam ")
        with self._lock:
            k = self._counts[mine]
            self._counts[mine] += 1
        return self._scripts[mine](k)


def jitter_s(k: int, most_s: float = 0.01) -> float:
    """Arrival jitter of frame k: none for every 100th frame, else up to ``most_s``."""
    return 0.0 if k % 100 == 0 else float(np.random.default_rng(k).uniform(0, most_s))


class SkeletonFrame:
    def __init__(self, time_s: float):
        self.time_s = time_s


class SkeletonSource:
    """The part of a frame source the webcam uses: its consumers."""

    def __init__(self):
        self.consumers = []

    def add_consumer(self, consumer) -> None:
        self.consumers.append(consumer)

    def remove_consumer(self, consumer) -> None:
        self.consumers = [c for c in self.consumers if c is not consumer]

    def deliver(self, time_s: float) -> None:
        for consumer in self.consumers:
            assert consumer.put(SkeletonFrame(time_s))


# -- the clock link ----------------------------------------------------------------------

def test_the_link_takes_the_smallest_delay_and_removes_arrival_jitter():
    link = ClockLink()
    assert link.offset_s is None and link.to_host(1.0) is None and link.from_host(1.0) is None
    rng = np.random.default_rng(0)
    own = 50.0 + np.arange(300) / 30
    latency = 0.030 + rng.uniform(0, 0.015, 300)
    latency[17] = 0.030
    for o, lat in zip(own, latency):
        link.observe(o, o + 7000.0 + lat)
    assert link.offset_s == pytest.approx(7000.030, abs=1e-9)
    assert link.to_host(60.0) == pytest.approx(7060.030, abs=1e-9)
    assert link.from_host(7060.030) == pytest.approx(60.0, abs=1e-9)


def test_the_link_follows_a_drifting_clock_through_its_window():
    link = ClockLink(window_s=10.0)
    rng = np.random.default_rng(1)
    errors = []
    for k in range(30 * 300):  # five minutes at 30 fps, the own clock 100 ppm fast
        host = 1000.0 + k / 30
        own = 3.0 + (host - 1000.0) * (1 + 100e-6)
        link.observe(own, host + rng.uniform(0.0, 0.012))
        errors.append(link.to_host(own) - host)
    # The window's minimum lags the drift by at most 10 s * 100 ppm = 1 ms.
    assert max(np.abs(errors[300:])) < 0.0015


def test_an_own_clock_that_goes_back_starts_the_link_afresh():
    link = ClockLink()
    for k in range(60):
        link.observe(10 + k / 30, 500 + k / 30 + 0.02)
    link.observe(0.0, 520.0)  # a replay looped: its clock starts again
    assert link.offset_s == pytest.approx(520.0)


# -- the webcam on the skeleton clock -------------------------------------------------------

def test_webcam_images_carry_skeleton_times():
    """Skeleton frames 100 + j/30 s arrive 40 ms (plus jitter) after host 5000 + j/30;
    the camera's frames k/30 arrive 20 ms (plus jitter) after host 5000.5 + k/30:
    webcam frame k was made at skeleton time 100.48 + k/30, less its latency (10 ms)."""
    clock = ScriptedClock(webcam=lambda k: 5000.5 + k / 30 + 0.020 + jitter_s(k),
                          others=lambda j: 5000 + j / 30 + 0.040 + jitter_s(j))
    skeleton = SkeletonSource()
    webcam = WebcamSource(TEST_PATTERN, format="lavfi", skeleton_source=skeleton,
                          latency_s=0.010, clock=clock)
    queue = FrameQueue(100)
    webcam.add_image_consumer(queue)
    webcam.start()
    try:
        assert len(skeleton.consumers) == 1
        # Before a skeleton frame has arrived there is no skeleton time to give.
        wait_until(lambda: webcam.images_unsynced > 0)
        assert webcam.images_delivered == 0
        for j in range(30):
            skeleton.deliver(100 + j / 30)
        wait_until(lambda: len(queue) >= 100)
    finally:
        assert webcam.stop()
    assert skeleton.consumers == [] and webcam.error is None
    images = queue.drain()
    own_frames = (np.array([im.time_s for im in images]) - 100.47) * 30
    # Each image sits exactly on its own frame's time: the camera's own clock, not the
    # arrival jitter, places it, and consecutive images are consecutive camera frames.
    np.testing.assert_allclose(own_frames, np.round(own_frames), rtol=0, atol=1e-6)
    np.testing.assert_array_equal(np.diff(np.round(own_frames)), 1)
    assert own_frames[0] >= webcam.images_unsynced - 1
    assert [im.index for im in images] == list(range(len(images)))
    assert all(im.kind == WEBCAM and im.pixels.shape == (120, 160, 3) for im in images)
    assert webcam.fps_nominal == 30.0


def test_without_a_skeleton_source_images_carry_the_host_clock():
    webcam = WebcamSource(TEST_PATTERN, format="lavfi",
                          clock=ScriptedClock(webcam=lambda k: 20.0 + k / 30 + (k % 2) * 0.005,
                                              others=None))
    queue = FrameQueue(100)
    webcam.add_image_consumer(queue)
    with webcam:
        wait_until(lambda: len(queue) >= 10)
    times = [im.time_s for im in queue.drain()]
    np.testing.assert_allclose(times[:10], 20.0 + np.arange(10) / 30, rtol=0, atol=1e-9)


def test_a_full_consumer_drops_images_and_counts_them():
    webcam = WebcamSource(TEST_PATTERN, format="lavfi")
    queue = FrameQueue(3)
    webcam.add_image_consumer(queue)
    with webcam:
        wait_until(lambda: webcam.images_dropped >= 5)
    assert len(queue) == 3 and queue.dropped == webcam.images_dropped
    assert webcam.images_delivered >= 8


# -- devices ------------------------------------------------------------------------------

@pytest.mark.skipif(os.path.exists("/dev/video0"), reason="this machine has a /dev/video0")
def test_a_missing_camera_is_one_line():
    webcam = WebcamSource("/dev/video0", format="v4l2")
    with pytest.raises(KinectError) as excinfo:
        webcam.start()
    assert str(excinfo.value) == "no camera at /dev/video0"
    assert not webcam.running


def test_a_camera_that_stops_sending_ends_with_one_line():
    webcam = WebcamSource("testsrc2=size=160x120:rate=30:duration=0.5", format="lavfi")
    webcam.start()
    wait_until(lambda: not webcam.running)
    assert "stopped sending images" in str(webcam.error) and "\n" not in str(webcam.error)
    assert webcam.images_delivered == 15


def test_the_webcams_are_listed_by_ffmpeg(monkeypatch):
    class Info:
        def __init__(self, name, description, media_types):
            self.name, self.description, self.media_types = name, description, media_types

    asked = []

    def enumerate_input_devices(fmt):
        asked.append(fmt)
        return [Info("/dev/video0", "Logitech C920", ["video"]),
                Info("hw:1", "microphone", ["audio"])]

    monkeypatch.setattr(webcam_module.av, "enumerate_input_devices", enumerate_input_devices)
    monkeypatch.setattr(webcam_module.sys, "platform", "linux")
    assert list_webcams() == [Webcam("/dev/video0", "Logitech C920", "v4l2")]
    monkeypatch.setattr(webcam_module.sys, "platform", "win32")
    list_webcams()
    assert asked == ["v4l2", "dshow"]

    def cannot(fmt):
        raise webcam_module.av.FFmpegError(-38, "Function not implemented")

    monkeypatch.setattr(webcam_module.av, "enumerate_input_devices", cannot)
    assert list_webcams() == []


def test_a_webcam_has_a_camera_model_only_with_its_field_of_view():
    with WebcamSource(TEST_PATTERN, format="lavfi") as plain:
        with pytest.raises(KinectError, match="field of view is not known"):
            plain.camera(WEBCAM)
    with WebcamSource(TEST_PATTERN, format="lavfi", fov_h_deg=70.0) as known:
        camera = known.camera(WEBCAM)
    assert (camera.width, camera.height) == (160, 120)
    assert camera.fov_h_rad == pytest.approx(np.radians(70.0))
    assert np.tan(camera.fov_v_rad / 2) == pytest.approx(np.tan(np.radians(35.0)) * 0.75)


# -- recorded as video ------------------------------------------------------------------------

def test_a_webcam_is_recorded_beside_the_take_and_reads_back_in_step(tmp_path):
    # Paced as a camera is (the pattern alone comes as fast as it is read).
    webcam = WebcamSource(TEST_PATTERN + ",realtime", format="lavfi")
    shown = FrameQueue(1000)
    webcam.add_image_consumer(shown)
    webcam.start()
    video = VideoRecorder(webcam, tmp_path / "duet.ktake", WEBCAM)
    video.start()
    try:
        wait_until(lambda: video.frames_written >= 60)
    finally:
        video.stop()
        webcam.stop()
    assert video.error is None and video.path == tmp_path / "duet.webcam.mp4"
    delivered = shown.drain()
    delivered_s = np.array([im.time_s for im in delivered])

    def error(a, b) -> float:
        return float(np.abs(a.pixels.astype(int) - b.pixels.astype(int)).mean())

    with VideoReader(video.path) as reader:
        assert reader.kind == WEBCAM and len(reader) == video.frames_written
        for i in (1, len(reader) // 2, len(reader) - 2):
            frame = reader.frame(i)
            j = int(np.argmin(np.abs(delivered_s - frame.time_s)))
            assert abs(delivered_s[j] - frame.time_s) <= reader.tick_s / 2 + 1e-9
            # Lossy, but the camera's image of that instant, not its neighbour's.
            own = error(frame, delivered[j])
            assert own < error(frame, delivered[j - 1]) and own < error(frame, delivered[j + 1])

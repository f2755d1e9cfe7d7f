"""A webcam as a reference camera: its images on the skeleton clock, recordable as video.

:class:`WebcamSource` captures a camera through PyAV (FFmpeg's ``v4l2`` on
Linux, ``dshow`` on Windows, ``avfoundation`` on macOS; :func:`list_webcams`
lists them) on its own thread and hands ``ImageFrame(kind="webcam")`` to
image consumers as a live sensor does (``put`` only: a full consumer costs a
counted dropped image, never a wait).  It has no skeletons; it is an image
source beside the skeleton source, and :class:`kinect.video.VideoRecorder`
records it like any other (``VideoRecorder(webcam, take_path, "webcam")``).

The clocks.  A webcam stamps frames on its own clock, and the skeleton
source on the sensor's; neither knows the other.  Both are tied to the
host's monotonic clock (``clock``, read as each frame arrives) by a
:class:`ClockLink`: a frame arrives after it was made, never before, so the
smallest ``arrival - own time`` over a sliding window (10 s) is the offset
between the two clocks plus the smallest latency, and it follows a slow
drift.  A webcam frame's skeleton time is then::

    host_s     = webcam_link.to_host(own_s)          # when it was made, jitter removed
    skeleton_s = skeleton_link.from_host(host_s - latency_s)

The skeleton link is fed by a consumer on the skeleton source that reads
the host clock as each skeleton frame arrives.  What remains unknown is the
difference between the two devices' smallest latencies: ``latency_s`` (how
much longer the webcam takes than the sensor to deliver a frame, default 0)
calibrates it; a webcam without its own timestamps uses its arrival times.
Until a skeleton frame has arrived there is no skeleton time: images wait
for the first (counted in :attr:`WebcamSource.images_unsynced`).  Without a
skeleton source the images carry the host clock.

A missing device is one line: ``no camera at /dev/video0``.
There is no webcam on the build machine: the tests capture FFmpeg's
``lavfi`` test source, which goes through the same demuxing and decoding.
"""

from __future__ import annotations

import collections
import logging
import sys
import threading
import time
from dataclasses import dataclass
from fractions import Fraction
from typing import Callable

import av
import numpy as np

from kinect.errors import KinectError
from kinect.images import WEBCAM, CameraModel, ImageFrame

log = logging.getLogger(__name__)

#: FFmpeg's capture format on each platform.
PLATFORM_FORMAT = {"linux": "v4l2", "win32": "dshow", "darwin": "avfoundation"}
CLOCK_WINDOW_S = 10.0
# How long the device may send nothing before the capture counts as failed.
_READ_TIMEOUT_S = 5.0


@dataclass(frozen=True)
class Webcam:
    """A camera FFmpeg can open: ``av.open(device, format=format)``."""

    device: str
    description: str
    format: str


def platform_format() -> str | None:
    return next((fmt for prefix, fmt in PLATFORM_FORMAT.items()
                 if sys.platform.startswith(prefix)), None)


def list_webcams() -> list[Webcam]:
    """The video capture devices of this machine (none when FFmpeg cannot list them)."""
    fmt = platform_format()
    if fmt is None:
        return []
    try:
        devices = av.enumerate_input_devices(fmt)
    except (av.FFmpegError, ValueError, OSError) as exc:
        log.info("cannot list %s devices: %s", fmt, exc)
        return []
    return [Webcam(d.name, d.description or d.name, fmt) for d in devices
            if not d.media_types or "video" in d.media_types]


class ClockLink:
    """Maps readings of one clock onto the host clock (see the module docstring).

    ``observe(own_s, host_s)`` as each frame arrives; the offset is the
    smallest ``host_s - own_s`` among the observations of the last
    ``window_s`` (of the own clock), kept with a monotonic deque (O(1) each).
    An own clock that goes back (a replay looping, a device reset) starts
    the link afresh.  Thread-safe: one thread observes, another maps.
    """

    def __init__(self, window_s: float = CLOCK_WINDOW_S):
        self.window_s = window_s
        self._lock = threading.Lock()
        self._minima: collections.deque[tuple[float, float]] = collections.deque()

    def observe(self, own_s: float, host_s: float) -> None:
        delay = host_s - own_s
        with self._lock:
            minima = self._minima
            if minima and own_s < minima[-1][0]:
                minima.clear()
            while minima and minima[-1][1] >= delay:
                minima.pop()
            minima.append((own_s, delay))
            while minima[0][0] < own_s - self.window_s:
                minima.popleft()

    @property
    def offset_s(self) -> float | None:
        """host - own, or None before the first observation."""
        with self._lock:
            return self._minima[0][1] if self._minima else None

    def to_host(self, own_s: float) -> float | None:
        offset = self.offset_s
        return None if offset is None else own_s + offset

    def from_host(self, host_s: float) -> float | None:
        offset = self.offset_s
        return None if offset is None else host_s - offset


class _ArrivalObserver:
    """A skeleton-frame consumer that only notes when each frame arrived (never full)."""

    def __init__(self, link: ClockLink, clock: Callable[[], float]):
        self._link = link
        self._clock = clock

    def put(self, frame) -> bool:
        self._link.observe(frame.time_s, self._clock())
        return True

    def __repr__(self) -> str:
        return "<webcam clock link>"


class WebcamSource:
    """Captures ``device`` (see :func:`list_webcams`) and delivers webcam images on
    the clock of ``skeleton_source`` (see the module docstring).

    ``options`` go to FFmpeg's capture (``{"video_size": "640x480",
    "framerate": "30"}``); ``fov_h_deg`` (the camera's horizontal field of
    view, from its data sheet) gives :meth:`camera` a model, otherwise it has
    none.  ``start()`` opens the device and raises one :class:`KinectError`
    line if it cannot; a capture that fails later ends with the reason in
    :attr:`error`.  ``clock`` is the host's monotonic clock the skeleton
    source is measured against.
    """

    live = True
    image_kinds = (WEBCAM,)

    def __init__(self, device: str, *, format: str | None = None, options: dict | None = None,
                 skeleton_source=None, latency_s: float = 0.0, fov_h_deg: float | None = None,
                 clock: Callable[[], float] = time.perf_counter,
                 read_timeout_s: float = _READ_TIMEOUT_S):
        self.device = device
        self.format = format or platform_format()
        self.options = dict(options or {})
        self.skeleton_source = skeleton_source
        self.latency_s = latency_s
        self.fov_h_deg = fov_h_deg
        self._clock = clock
        self._read_timeout_s = read_timeout_s
        self._webcam_link = ClockLink()
        self._skeleton_link = ClockLink() if skeleton_source is not None else None
        self._observer = (None if skeleton_source is None
                          else _ArrivalObserver(self._skeleton_link, clock))
        self._lock = threading.Lock()
        self._consumers: tuple[tuple[object, Callable], ...] = ()
        self._delivered = 0
        self._dropped = 0
        self._unsynced = 0
        self._size: tuple[int, int] | None = None
        self._fps = float(Fraction(str(self.options.get("framerate", 30))))
        self._container = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.error: KinectError | None = None

    # -- what it delivers ---------------------------------------------------------------

    @property
    def fps_nominal(self) -> float:
        """The camera's frame rate (as opened; the requested one before)."""
        return self._fps

    def camera(self, kind: str) -> CameraModel:
        if kind != WEBCAM or self.fov_h_deg is None or self._size is None:
            raise KinectError(f"{self.device}: no camera model for {kind} images "
                              "(a webcam's field of view is not known)")
        width, height = self._size
        fov_h = np.radians(self.fov_h_deg)
        fov_v = 2 * np.arctan(np.tan(fov_h / 2) * height / width)
        return CameraModel(width, height, float(fov_h), float(fov_v))

    def add_image_consumer(self, consumer) -> None:
        with self._lock:
            self._consumers = (*self._consumers, (consumer, consumer.put))

    def remove_image_consumer(self, consumer) -> None:
        with self._lock:
            self._consumers = tuple(c for c in self._consumers if c[0] is not consumer)

    @property
    def images_delivered(self) -> int:
        with self._lock:
            return self._delivered

    @property
    def images_dropped(self) -> int:
        """Images a full consumer refused (the camera never waits)."""
        with self._lock:
            return self._dropped

    @property
    def images_unsynced(self) -> int:
        """Images that came before the first skeleton frame (no skeleton time yet)."""
        with self._lock:
            return self._unsynced

    # -- control ------------------------------------------------------------------------

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def start(self) -> None:
        """Opens the camera (KinectError if it cannot) and starts capturing."""
        if self.running:
            raise RuntimeError(f"{self.device} is already capturing")
        self.error = None
        self._stop.clear()
        self._container = self._open()
        stream = self._container.streams.video[0]
        self._size = (stream.codec_context.width, stream.codec_context.height)
        if stream.average_rate:
            self._fps = float(stream.average_rate)
        if self._observer is not None:
            self.skeleton_source.add_consumer(self._observer)
        self._thread = threading.Thread(target=self._run, name=f"webcam {self.device}")
        self._thread.start()

    def stop(self, timeout: float = 2.0) -> bool:
        """Stops capturing; True once the capture thread has ended."""
        self._stop.set()
        if self._observer is not None:
            self.skeleton_source.remove_consumer(self._observer)
        if self._thread is not None:
            self._thread.join(timeout)
            return not self._thread.is_alive()
        return True

    def __enter__(self):
        self.start()
        return self

    def __exit__(self, *exc_info):
        self.stop()

    # -- the capture thread -------------------------------------------------------------

    def _open(self):
        if self.format is None:
            raise KinectError(f"no camera capture on {sys.platform}")
        try:
            container = av.open(self.device, format=self.format, options=self.options,
                                timeout=(self._read_timeout_s, self._read_timeout_s))
        except (FileNotFoundError, av.FileNotFoundError) as exc:
            raise KinectError(f"no camera at {self.device}") from exc
        except (av.FFmpegError, OSError, ValueError) as exc:
            reason = getattr(exc, "strerror", None) or str(exc)
            raise KinectError(f"cannot open the camera at {self.device}: {reason}") from exc
        if not container.streams.video:
            container.close()
            raise KinectError(f"{self.device} gives no video")
        return container

    def _run(self) -> None:
        container = self._container
        index = 0
        try:
            for frame in container.decode(video=0):
                if self._stop.is_set():
                    break
                arrival_s = self._clock()
                time_s = self._skeleton_time(frame.time, arrival_s)
                if time_s is None:
                    with self._lock:
                        self._unsynced += 1
                    continue
                pixels = frame.to_ndarray(format="rgb24")
                pixels.flags.writeable = False
                self._deliver(ImageFrame(kind=WEBCAM, time_s=time_s, index=index, pixels=pixels))
                index += 1
            if not self._stop.is_set():
                # A camera never ends by itself: it was unplugged or its driver gave up.
                self.error = KinectError(f"the camera at {self.device} stopped sending images",
                                         where=f"after image {index}")
        except (av.FFmpegError, OSError) as exc:
            if not self._stop.is_set():
                reason = getattr(exc, "strerror", None) or str(exc)
                self.error = KinectError(f"the camera at {self.device} stopped: {reason}",
                                         where=f"image {index}")
        finally:
            container.close()
            if self.error is not None:
                log.warning("%s", self.error)

    def _skeleton_time(self, own_s: float | None, arrival_s: float) -> float | None:
        if own_s is None:
            host_s = arrival_s
        else:
            self._webcam_link.observe(own_s, arrival_s)
            host_s = self._webcam_link.to_host(own_s)
        host_s -= self.latency_s
        if self._skeleton_link is None:
            return host_s
        return self._skeleton_link.from_host(host_s)

    def _deliver(self, image: ImageFrame) -> None:
        dropped = 0
        for consumer, put in self._consumers:
            dropped += not put(image)
        with self._lock:
            self._delivered += 1
            self._dropped += dropped

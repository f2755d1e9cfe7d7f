"""Video beside a take: the sensor's colour or depth images (or a webcam's), written while
the take records and read back in step with it.

Files.  A take ``NAME.ktake`` gets one video per image kind, named by
:func:`video_path` (the one place that knows the names; the app's rename,
delete and export import it, and :func:`video_paths` lists a take's videos)::

    NAME.color.mp4    the sensor's colour stream   H.264 (libx264, yuv420p) in fragmented MP4
    NAME.webcam.mp4   a reference webcam           the same
    NAME.depth.mkv    the sensor's depth stream    FFV1 gray16le (lossless, millimetres) in Matroska

Clock.  Every frame keeps the sensor timestamp it came with
(:attr:`kinect.images.ImageFrame.time_s`, the skeleton frames' clock) in the
video's own presentation timestamps: no sidecar to lose or to move with the
take.  The writer sets frame k's pts to ``round((time_s[k] - time_s[0]) /
tick)`` (variable frame rate: a gap or a dropped frame is a longer step, not
a shifted timeline) and keeps ``time_s[0]`` exactly, with the stream's
camera model, in the container's ``dancecap_video`` tag (JSON, written in
the file's header, so a killed file has it too).  The reader gives back
``time_s[0] + (pts[k] - pts[0]) * tick``; subtracting ``pts[0]`` cancels
any shift a muxer applies to the whole timeline.  The tick is 1 µs in MP4
(the device clocks count microseconds, so colour times come back exactly)
and 1 ms in Matroska, whose FFmpeg muxer knows no finer scale: a depth
frame's time comes back to within 0.5 ms, a sixty-sixth of a frame, and
:meth:`VideoReader.frame_at` allows that half tick so the frame recorded
with a skeleton frame is the one shown at its time.  A frame whose time
would not come after the previous one's tick is skipped and counted
(:attr:`VideoRecorder.skipped`).

Crash safety.  The file is written through an unbuffered file the recorder
opens itself; FFmpeg flushes every packet (``flush_packets``), so a SIGKILL
loses only what the muxer still holds: MP4 is fragmented
(``frag_keyframe+empty_moov+default_base_moof``, a keyframe every
``keyframe_s`` = 1 s, no B-frames and no lookahead so the encoder holds at
most one frame), Matroska closes a cluster every second and FFV1 codes each
frame on its own (``g=1``, ``slicecrc``: the archival settings).  Either way
a kill keeps everything up to the last second; the writer also fsyncs once
a second against a power loss.

Costs (``benchmarks/bench_video.py --seconds 60``, 640×480 at 30 fps, one
core of this 2-core machine).  Colour, libx264 ``veryfast``: 3.6 ms of CPU
a frame and 8.4 MB a minute (0.5 GB an hour) on FFmpeg's test pattern with
camera noise; ``faster`` and ``fast`` cost 1.6 and 2.4 times the CPU for no
smaller file, ``ultrafast`` doubles the size.  Depth, FFV1: 9.2 ms a frame
to encode, 12 ms to decode (two threads), 240 MB a minute (14 GB an hour)
on a synthetic dancer in a room with the Kinect's noise and its
quantisation growing with distance: lossless 16-bit depth is what a studio
that needs the depth itself keeps; for the record of the dance, colour is
the video to keep.  Opening a video lists its frames: from a closed depth
file's cues (8 ms), else from the packets (16 ms a minute of colour).  The
NiTE user map is not stored: review projects the skeleton instead.

For the app (engineer N)::

    from kinect.video import VideoRecorder, VideoReader, video_path, video_paths

    # recording: started right after the take's Recorder, stopped after it
    video = VideoRecorder(source, take_path, "color")   # or "depth"
    # a reference camera (kinect.webcam), on the skeleton source's clock:
    #   webcam = WebcamSource(list_webcams()[0].device, skeleton_source=source); webcam.start()
    #   VideoRecorder(webcam, take_path, "webcam")
    video.start()            # never raises for I/O: a problem ends up in video.error
    ...                      # video.frames_written, video.dropped (queue full), video.skipped
    video.stop()             # writes what is queued, closes the file; video.finished is set
    if video.error: notice(str(video.error))     # one line; the take is unaffected
    for w in video.warnings: notice(w)
    record_written(take_path, video.path, "video")   # when video.path exists

    # review: one reader per video, used from one thread (the GUI's)
    for kind, path in video_paths(take_path).items():
        reader = VideoReader(path)      # KinectError (one line) if unreadable
        reader.camera                   # CameraModel or None, to project the skeleton
        image = reader.frame_at(clock_time_s)   # ImageFrame shown at that skeleton time, or None
        ...
        reader.close()

``frame_at`` keeps the last frame decoded: asking again for the same
instant costs nothing, playing forward decodes only the frames in between,
and a scrub seeks to the keyframe before the target and decodes from there.
"""

from __future__ import annotations

import bisect
import errno
import json
import logging
import math
import os
import threading
import time
from fractions import Fraction
from pathlib import Path
from typing import Callable, Protocol

import av
import numpy as np

from kinect.buffers import FrameQueue
from kinect.errors import KinectError
from kinect.images import COLOR, DEPTH, WEBCAM, CameraModel, ImageFrame

log = logging.getLogger(__name__)

#: The container tag holding the first frame's time and the camera (JSON).
META_TAG = "dancecap_video"
META_VERSION = 1

_SUFFIXES = {COLOR: ".color.mp4", WEBCAM: ".webcam.mp4", DEPTH: ".depth.mkv"}
TAKE_SUFFIX = ".ktake"


def video_path(take: str | os.PathLike, kind: str) -> Path:
    """Where the ``kind`` video of the take at ``take`` goes: ``NAME.color.mp4``,
    ``NAME.webcam.mp4`` or ``NAME.depth.mkv`` beside ``NAME.ktake``."""
    if kind not in _SUFFIXES:
        raise ValueError(f"no video for image kind {kind!r} (one of {', '.join(_SUFFIXES)})")
    take = Path(take)
    stem = take.name[:-len(TAKE_SUFFIX)] if take.name.endswith(TAKE_SUFFIX) else take.name
    return take.with_name(stem + _SUFFIXES[kind])


def video_paths(take: str | os.PathLike) -> dict[str, Path]:
    """The videos that exist beside the take at ``take``, by image kind."""
    paths = {kind: video_path(take, kind) for kind in _SUFFIXES}
    return {kind: path for kind, path in paths.items() if path.is_file()}


class ImageSource(Protocol):
    """What a :class:`VideoRecorder` records from: a :class:`kinect.source.FrameSource`
    with images, or a :class:`kinect.webcam.WebcamSource`."""

    live: bool
    fps_nominal: float

    def camera(self, kind: str) -> CameraModel: ...
    def add_image_consumer(self, consumer) -> None: ...
    def remove_image_consumer(self, consumer) -> None: ...


# -- the encoders -----------------------------------------------------------------------

class _Encoding:
    """How one image kind is written: container, codec and their options."""

    def __init__(self, kind: str, container_format: str, container_options: dict, codec: str,
                 codec_options: dict, pix_fmt: str, input_format: str, tick: Fraction):
        self.kind = kind
        self.container_format = container_format
        self.container_options = container_options
        self.codec = codec
        self.codec_options = codec_options
        self.pix_fmt = pix_fmt
        self.input_format = input_format
        self.tick = tick


def _encoding(kind: str, fps: float, keyframe_s: float, preset: str) -> _Encoding:
    if kind == DEPTH:
        # FFV1 level 3, every frame a keyframe, a CRC per slice: the archival settings;
        # four slices let a reader decode on two threads.
        return _Encoding(kind, "matroska", {"cluster_time_limit": str(round(keyframe_s * 1000)),
                                            "flush_packets": "1"},
                         "ffv1", {"level": "3", "g": "1", "slicecrc": "1", "slices": "4",
                                  "threads": "1"},
                         "gray16le", "gray16le", Fraction(1, 1000))
    gop = max(1, int(fps * keyframe_s))
    return _Encoding(kind, "mp4", {"movflags": "frag_keyframe+empty_moov+default_base_moof"
                                               "+use_metadata_tags",
                                   "flush_packets": "1"},
                     "libx264", {"preset": preset, "g": str(gop), "threads": "1",
                                 # No B-frames and no lookahead: the encoder holds at most one
                                 # frame, so a kill loses no more than the open fragment.
                                 "x264-params": f"bframes=0:rc-lookahead=0:keyint={gop}"},
                     "yuv420p", "rgb24", Fraction(1, 1_000_000))


def _open_file(path: Path):
    """The video's file, created (never an existing one) and unbuffered, so every
    byte FFmpeg flushes is in the operating system's hands at once."""
    return open(path, "xb", buffering=0)


# -- the recorder -----------------------------------------------------------------------

class _KindFilter:
    """An image consumer that passes only ``kind`` images on to the queue."""

    def __init__(self, kind: str, queue: FrameQueue):
        self.kind = kind
        self.queue = queue

    def put(self, image: ImageFrame) -> bool:
        return image.kind != self.kind or self.queue.put(image)

    def put_wait(self, image: ImageFrame, stop: threading.Event) -> bool:
        return image.kind != self.kind or self.queue.put_wait(image, stop)

    def __repr__(self) -> str:
        return f"<video recorder of {self.kind} images>"


class VideoRecorder:
    """Writes the ``kind`` images ``source`` delivers to the video beside ``take_path``.

    The source thread only puts images into a bounded queue of ``queue_s``
    seconds (at ``source.fps_nominal``): a live source that finds it full
    drops the image (counted in :attr:`dropped`), a replay waits.  The
    skeleton frames take another path and never meet this queue.  The
    recorder's own thread encodes and writes; ``start``/``stop``,
    :attr:`finished`, :attr:`error` and :attr:`warnings` are as
    :class:`kinect.recorder.Recorder`'s, except that nothing here raises for
    a file problem: a bad folder, an existing file, a full disk or an
    unwritable frame ends the video with one :class:`KinectError` in
    :attr:`error`, and what was written stays readable.

    ``preset`` is libx264's (colour): ``veryfast`` keeps 640×480 at 30 fps
    near 4 ms a frame on one core.  ``keyframe_s`` bounds what a kill can
    lose and how far a seek decodes.
    """

    def __init__(self, source: ImageSource, take_path: str | os.PathLike, kind: str, *,
                 queue_s: float = 2.0, preset: str = "veryfast", keyframe_s: float = 1.0,
                 sync_every_s: float = 1.0, clock: Callable[[], float] = time.monotonic):
        self.source = source
        self.kind = kind
        self.path = video_path(take_path, kind)
        fps = float(source.fps_nominal)
        self._encoding = _encoding(kind, fps, keyframe_s, preset)
        self._fps = fps
        self._queue = FrameQueue(max(2, int(math.ceil(fps * queue_s))))
        self._consumer = _KindFilter(kind, self._queue)
        self._sync_every_s = sync_every_s
        self._clock = clock
        self._thread = threading.Thread(target=self._run, name=f"video {self.path.name}")
        self._stop = threading.Event()
        self.finished = threading.Event()
        self.error: KinectError | None = None
        self.warnings: list[str] = []
        self._written = 0
        self._skipped = 0
        self._file = None
        self._container = None
        self._stream = None
        self._camera: CameraModel | None = None
        self._t0_s: float | None = None
        self._shape: tuple[int, ...] | None = None
        self._last_pts = -1
        self._last_sync = 0.0

    # -- control --------------------------------------------------------------------

    def start(self) -> None:
        """Subscribes to the source and starts the writing thread; a path that cannot
        be written ends the video at once, in :attr:`error` (never raised)."""
        if self._thread.ident is not None:
            raise RuntimeError(f"{self.path.name}: a video recorder starts once")
        try:
            self._camera = self.source.camera(self.kind)
        except KinectError:
            self._camera = None
        try:
            if not self.path.parent.is_dir():
                raise KinectError("folder does not exist", path=self.path.parent)
            self._file = _open_file(self.path)
        except FileExistsError:
            self._fail(KinectError("already exists; videos are never overwritten", path=self.path))
            return
        except OSError as exc:
            self._fail(KinectError(f"cannot create the video: {exc.strerror or exc}", path=self.path))
            return
        except KinectError as exc:
            self._fail(exc)
            return
        self.source.add_image_consumer(self._consumer)
        self._thread.start()

    def stop(self, timeout: float | None = 10.0) -> None:
        """Unsubscribes, writes what is still queued and closes the video (removed
        again, with a warning, if no image came)."""
        self.source.remove_image_consumer(self._consumer)
        self._stop.set()
        self._queue.close()
        if self._thread.is_alive():
            self._thread.join(timeout)

    @property
    def frames_written(self) -> int:
        """Frames handed to the encoder (a kill can lose the last second of them)."""
        return self._written

    @property
    def dropped(self) -> int:
        """Images a live source lost because the writer fell ``queue_s`` behind."""
        return self._queue.dropped

    @property
    def skipped(self) -> int:
        """Images not written: time not after the previous frame's, or a changed size."""
        return self._skipped

    # -- the writing thread ----------------------------------------------------------

    def _fail(self, error: KinectError) -> None:
        self.error = error
        self.finished.set()

    def _run(self) -> None:
        image = None
        try:
            while True:
                image = self._queue.get(timeout=0.1)
                if image is None:
                    if self._stop.is_set():
                        break
                    self._sync_if_due()
                    continue
                self._write(image)
                self._sync_if_due()
            self._flush_encoder()
        except KinectError as exc:
            self.error = exc
        except OSError as exc:
            self.error = KinectError(_os_reason(exc), path=self.path,
                                     where=None if image is None else f"frame at {image.time_s:.6f} s")
        except (av.FFmpegError, ValueError) as exc:
            self.error = KinectError(f"cannot encode: {exc}", path=self.path,
                                     where=None if image is None else f"frame at {image.time_s:.6f} s")
        finally:
            self.source.remove_image_consumer(self._consumer)
            self._queue.close()
            self._close()
            if self._skipped:
                self.warnings.append(
                    f"{self.path}: {self._skipped} of {self._skipped + self._written} {self.kind} "
                    "images not recorded (a time not after the previous image's, or a changed size)")
            self.finished.set()

    def _open_container(self, image: ImageFrame) -> None:
        enc = self._encoding
        self._t0_s = float(image.time_s)
        self._shape = image.pixels.shape
        if enc.pix_fmt == "yuv420p" and (image.width % 2 or image.height % 2):
            raise KinectError(f"a {image.width}×{image.height} image: H.264 needs even sizes",
                              path=self.path)
        container = av.open(self._file, "w", format=enc.container_format,
                            options=enc.container_options)
        self._container = container
        container.metadata[META_TAG] = json.dumps(self._meta())
        stream = container.add_stream(enc.codec, options=enc.codec_options)
        stream.width, stream.height, stream.pix_fmt = image.width, image.height, enc.pix_fmt
        stream.time_base = enc.tick
        stream.codec_context.time_base = enc.tick
        stream.codec_context.framerate = Fraction(self._fps).limit_denominator(1001)
        self._stream = stream

    def _meta(self) -> dict:
        cam = self._camera
        return {"version": META_VERSION, "kind": self.kind, "t0_s": self._t0_s,
                "camera": None if cam is None else {
                    "width": cam.width, "height": cam.height, "fov_h_rad": cam.fov_h_rad,
                    "fov_v_rad": cam.fov_v_rad, "mirrored": cam.mirrored}}

    def _write(self, image: ImageFrame) -> None:
        if self._container is None:
            self._open_container(image)
        pts = round((float(image.time_s) - self._t0_s) / self._encoding.tick)
        if pts <= self._last_pts or image.pixels.shape != self._shape:
            self._skipped += 1
            return
        frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(image.pixels),
                                           format=self._encoding.input_format)
        frame.pts = pts
        frame.time_base = self._encoding.tick
        for packet in self._stream.encode(frame):
            self._container.mux(packet)
        self._last_pts = pts
        self._written += 1

    def _flush_encoder(self) -> None:
        if self._stream is not None:
            for packet in self._stream.encode(None):
                self._container.mux(packet)

    def _sync_if_due(self) -> None:
        now = self._clock()
        if self._file is not None and now - self._last_sync >= self._sync_every_s:
            os.fsync(self._file.fileno())
            self._last_sync = now

    def _close(self) -> None:
        """Closes the container (its index) and the file; a failure here is an
        error only if nothing failed before."""
        try:
            if self._container is not None:
                self._container.close()
        except (OSError, av.FFmpegError) as exc:
            self.error = self.error or KinectError(f"cannot finish the video: {_os_reason(exc)}",
                                                   path=self.path)
        finally:
            self._container = None
            if self._file is not None:
                try:
                    os.fsync(self._file.fileno())
                    self._file.close()
                except OSError as exc:
                    self.error = self.error or KinectError(_os_reason(exc), path=self.path)
                self._file = None
                if self._written == 0:
                    # A file without a frame would only look like a video beside the take.
                    self.path.unlink(missing_ok=True)
                    if self.error is None:
                        self.warnings.append(f"{self.path}: no {self.kind} image arrived: "
                                             "no video was written")


def _os_reason(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.errno == errno.ENOSPC:
        return "the disk is full: the video ends here (the take goes on)"
    if isinstance(exc, OSError) and exc.strerror:
        return f"cannot write the video: {exc.strerror}"
    return f"cannot write the video: {exc}"


# -- the reader -------------------------------------------------------------------------

# A jump forward of more frames than this seeks instead of decoding the frames between.
_FORWARD_MAX = 8
# How far before a Matroska file's end its cues may stop and still be the whole index.
_INDEX_SLACK_S = 0.1


class VideoReader:
    """A video beside a take, read for review (see the module docstring).

    :attr:`times_s` ``(frames,)`` float64 holds every frame's time on the
    skeleton clock, in presentation order; :meth:`frame_at` gives the frame
    shown at a skeleton time.  One thread at a time; the arrays returned are
    read-only.  A video written by another program (no ``dancecap_video``
    tag) reads with its own timestamps and no camera.
    """

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self.warnings: list[str] = []
        try:
            self._container = av.open(os.fspath(self.path))
        except (av.FFmpegError, OSError) as exc:
            raise KinectError(f"not a readable video: {_av_reason(exc)}", path=self.path) from exc
        try:
            if not self._container.streams.video:
                raise KinectError("has no video stream", path=self.path)
            self._stream = self._container.streams.video[0]
            self._stream.thread_type = "SLICE"
            meta = self._read_meta()
            self.kind: str = meta.get("kind") or (DEPTH if self.path.suffix == ".mkv" else COLOR)
            self.camera: CameraModel | None = _camera(meta.get("camera"), self.path)
            self._scan(meta)
        except BaseException:
            self._container.close()
            raise
        self._decoded: tuple[int, ImageFrame] | None = None
        self._frames = None  # the decode-forward generator, from the last seek

    # -- what the file holds ------------------------------------------------------------

    def _read_meta(self) -> dict:
        # Matroska tags come back upper-cased.
        tags = {k.lower(): v for k, v in self._container.metadata.items()}
        text = tags.get(META_TAG)
        if text is None:
            return {}
        try:
            meta = json.loads(text)
        except ValueError as exc:
            raise KinectError(f"damaged {META_TAG} tag: {exc}", path=self.path) from exc
        if not isinstance(meta, dict) or meta.get("version") != META_VERSION:
            raise KinectError(f"{META_TAG} tag of an unknown version", path=self.path)
        return meta

    def _scan(self, meta: dict) -> None:
        """Every frame's pts and whether it is a keyframe: from the index of a depth video
        this recorder closed, else from the packets (no decoding)."""
        listed = self._indexed() if meta.get("kind") == DEPTH else None
        pts, keys = listed or self._demuxed()
        if not pts:
            raise KinectError("has no frames", path=self.path)
        order = np.argsort(np.asarray(pts, dtype=np.int64), kind="stable")
        self._pts = np.asarray(pts, dtype=np.int64)[order]
        self._keyframes = np.flatnonzero(np.asarray(keys, dtype=bool)[order])
        if self._keyframes.size == 0 or self._keyframes[0] != 0:
            self._keyframes = np.union1d([0], self._keyframes)
        tick = self._stream.time_base
        self.tick_s = float(tick)
        steps_s = (self._pts - self._pts[0]).astype(np.float64) * float(tick)
        t0_s = meta.get("t0_s")
        start_s = float(t0_s) if t0_s is not None else float(self._pts[0] * tick)
        self.times_s = start_s + steps_s
        self.times_s.flags.writeable = False
        self._index_of_pts = {int(p): i for i, p in enumerate(self._pts)}
        self._container.seek(int(self._pts[0]), stream=self._stream, backward=True)

    def _indexed(self) -> tuple[list, list] | None:
        """The frames a closed Matroska file lists in its cues (every frame of a depth
        video, each a keyframe), so opening does not read 240 MB a minute through.
        A killed or cut file has no cues, or cues that do not reach its duration (a
        killed file knows none): None, and the packets are listed instead."""
        duration = self._container.duration  # microseconds, None until the file is closed
        if duration is None:
            return None
        self._container.seek(0, stream=self._stream, backward=True)
        entries = self._stream.index_entries
        if len(entries) < 2:
            return None
        span_s = float((entries[len(entries) - 1].timestamp - entries[0].timestamp)
                       * self._stream.time_base)
        # The cues of a whole file reach its last frame: within three frame periods of the end.
        if span_s < duration / 1e6 - _INDEX_SLACK_S:
            return None
        return [e.timestamp for e in entries], [e.is_keyframe for e in entries]

    def _demuxed(self) -> tuple[list, list]:
        pts, keys = [], []
        corrupt = 0
        try:
            for packet in self._container.demux(self._stream):
                if packet.pts is None or packet.size == 0:
                    continue
                if packet.is_corrupt:
                    # The torn end of a file cut by a kill (or damage): not a frame to show.
                    corrupt += 1
                    continue
                pts.append(packet.pts)
                keys.append(packet.is_keyframe)
        except av.FFmpegError as exc:
            self.warnings.append(f"{self.path}: the video ends early after {len(pts)} frames "
                                 f"({_av_reason(exc)})")
        if corrupt:
            self.warnings.append(f"{self.path}: {corrupt} damaged frames left out (a file cut "
                                 "short ends in one)")
        return pts, keys

    @property
    def frame_count(self) -> int:
        return len(self.times_s)

    def __len__(self) -> int:
        return len(self.times_s)

    @property
    def width(self) -> int:
        return self._stream.codec_context.width

    @property
    def height(self) -> int:
        return self._stream.codec_context.height

    # -- frames -------------------------------------------------------------------------

    def index_at(self, time_s: float) -> int | None:
        """The index of the frame shown at skeleton time ``time_s``: the latest whose
        time (as stored, to half a tick) is not after it; None before the first."""
        i = int(np.searchsorted(self.times_s, time_s + self.tick_s / 2, side="right")) - 1
        return i if i >= 0 else None

    def frame_at(self, time_s: float) -> ImageFrame | None:
        """The frame shown at skeleton time ``time_s`` (None before the first frame;
        the last frame after the end)."""
        i = self.index_at(time_s)
        return None if i is None else self.frame(i)

    def frame(self, index: int) -> ImageFrame:
        """Frame ``index`` (0 .. frame_count - 1), decoded as cheaply as the last
        decoded frame allows (the module docstring says how)."""
        if not 0 <= index < len(self.times_s):
            raise IndexError(f"{self.path.name}: frame {index} of {len(self.times_s)}")
        if self._decoded is not None:
            current = self._decoded[0]
            if current == index:
                return self._decoded[1]
            key = self._keyframes[bisect.bisect_right(self._keyframes, index) - 1]
            if not (current < index and (key <= current or index - current <= _FORWARD_MAX)):
                self._frames = None
        if self._frames is None:
            self._seek(index)
        image = self._decode_until(index)
        self._decoded = (image.index, image)
        return image

    def _seek(self, index: int) -> None:
        key = self._keyframes[bisect.bisect_right(self._keyframes, index) - 1]
        self._container.seek(int(self._pts[key]), stream=self._stream, backward=True)
        self._stream.codec_context.flush_buffers()
        self._frames = self._decode_all()

    def _decode_all(self):
        """Decoded frames from the current file position on, as (index, av frame)."""
        packets = self._container.demux(self._stream)
        while True:
            try:
                packet = next(packets)
            except StopIteration:
                return
            except av.FFmpegError as exc:
                # The torn end of a killed file: the frames before it were given.
                log.debug("%s: reading stops: %s", self.path, exc)
                return
            if packet.is_corrupt:
                continue
            try:
                frames = packet.decode()
            except av.FFmpegError as exc:
                log.debug("%s: a packet at pts %s does not decode: %s", self.path, packet.pts, exc)
                continue
            for frame in frames:
                i = self._index_of_pts.get(frame.pts)
                if i is not None:
                    yield i, frame

    def _decode_until(self, index: int) -> ImageFrame:
        found = None
        for i, frame in self._frames:
            if i > index:
                # A frame that did not decode (damage): show the next one there is.
                found = (i, frame)
                break
            if i == index:
                found = (i, frame)
                break
        if found is None:
            self._frames = None
            if self._decoded is not None and self._decoded[0] < index:
                return self._decoded[1]
            raise KinectError("frame cannot be decoded", path=self.path, where=f"frame {index}")
        return self._image(*found)

    def _image(self, index: int, frame) -> ImageFrame:
        if self.kind == DEPTH:
            pixels = frame.to_ndarray(format="gray16le")
        else:
            pixels = frame.to_ndarray(format="rgb24")
        pixels.flags.writeable = False
        return ImageFrame(kind=self.kind, time_s=float(self.times_s[index]), index=index,
                          pixels=pixels)

    def close(self) -> None:
        self._frames = None
        self._container.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc_info):
        self.close()


def _camera(data, path: Path) -> CameraModel | None:
    if data is None:
        return None
    try:
        return CameraModel(int(data["width"]), int(data["height"]), float(data["fov_h_rad"]),
                           float(data["fov_v_rad"]), bool(data.get("mirrored", False)))
    except (KeyError, TypeError, ValueError) as exc:
        raise KinectError(f"damaged camera in the {META_TAG} tag: {exc!r}", path=path) from exc


def _av_reason(exc: BaseException) -> str:
    return getattr(exc, "strerror", None) or str(exc)

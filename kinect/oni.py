"""OpenNI2 recordings (``.oni``) played through libOpenNI2's own file driver.

Why a Dummy-device recording played no frame.  OpenNI2's ``Recorder``
writes, when a stream is attached, the stream's properties as records
(``xnMapOutputMode``, ``oniPixelFormat``, ... and, only where the stream
supports them, ``xnCropping``, ``xnFOV`` and ``xnMirror``).  The file
driver's ``PlayerStream::OnNewDataCallback`` (Source/Drivers/OniFile/
PlayerStream.cpp) reads the video mode, the stride and the *cropping* of
its source for every frame, and returns without a word when any of them
is missing.  OpenNI2's Dummy device supports none of cropping, field of
view, mirroring or max value (``is_property_supported`` is False for all
of them), so its recording has no ``xnCropping`` record and the player
drops every frame: the player thread reads the file and even sleeps to
each frame's timestamp (32 ms per frame under gdb), the frames just never
reach the stream.  Playback speed -1 is not "as fast as possible" but
manual stepping (``XN_PLAYBACK_SPEED_MANUAL``; 0 is the fastest), and
changes nothing.  Evidence: the same recording with one 12-byte
``xnCropping`` record (cropping off) spliced in before its data plays all
its frames, pixel for pixel (``tests/test_oni.py``).  The ``Recorder``
must also be destroyed (``oniRecorderDestroy``, the openni package's
``Recorder.close()``): only then are the seek table, the frame count and
the end record written (without it: 82 KB for 30 frames at 320x240, frame
count -1; with it: 165 KB, zero-padded after the end record).  A recording
of a real sensor (PS1080: Kinect v1, Xtion) carries ``xnCropping``, so
:func:`read_oni_layout` refuses a file without it with that reason rather
than playing nothing.

Frames: the recorder renumbers them from 1 and rebases each stream's
timestamps to 0 at its first recorded frame (microseconds); frames the
device delivered before ``Recorder.start`` took effect (it is handled on the
recorder's own thread) are not in the file.

The shutdown crash is contained by reading the file in a child process
(``python -m kinect.oni PATH``, :func:`_child_main`), which writes the
streams' facts and then every frame to a pipe.  The file driver itself exits
cleanly (exit status 0 in every run of ``tests/test_oni.py``), but the file
is untrusted input to C++ code, and a crash of the child is one
KinectError line naming the file, never the end of the app.  The child
reads in OpenNI2's manual mode (speed -1: the next frame only after the
last was read), so no frame is lost however slow the reader; the pipe
holds it back, and :class:`OniSource` paces frames on its own clock.
"""

from __future__ import annotations

import dataclasses
import json
import os
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import BinaryIO, Callable

import numpy as np

from convert.motion import NOT_TRACKED, Frame
from convert.skeleton import NITE2, JointSet
from kinect.errors import KinectError
from kinect.images import COLOR, DEPTH, CameraModel, ImageFrame
from kinect.playback import PlaybackClock, check_speed
from kinect.source import FrameSource, SourceState, WaitUntil

# -- the file format (OpenNI2 Source/Drivers/OniFile/DataRecords.h) -----------------------------

ONI_MAGIC = b"NI10"
# File header: magic, version (XnVersion, 8 bytes), max timestamp (u64), max node id (u32).
FILE_HEADER = struct.Struct("<4s8sQI")
# Record header: magic, type, node id, size of header and fields, payload size, undo position.
RECORD_MAGIC = b"NIR\x00"
RECORD_HEADER = struct.Struct("<4sIIIIQ")
RECORD_INT_PROPERTY = 0x03
RECORD_REAL_PROPERTY = 0x04
RECORD_STRING_PROPERTY = 0x05
RECORD_GENERAL_PROPERTY = 0x06
RECORD_NODE_REMOVED = 0x07
RECORD_NODE_DATA_BEGIN = 0x08
RECORD_NODE_STATE_READY = 0x09
RECORD_NEW_DATA = 0x0A
RECORD_END = 0x0B
RECORD_NODE_ADDED = 0x0D
RECORD_SEEK_TABLE = 0x0E
PROPERTY_RECORDS = (RECORD_INT_PROPERTY, RECORD_REAL_PROPERTY, RECORD_STRING_PROPERTY,
                    RECORD_GENERAL_PROPERTY)
# XnProductionNodeType values of the image nodes the player turns into streams.
NODE_TYPE_KINDS = {2: DEPTH, 3: COLOR}  # XN_NODE_TYPE_DEPTH, XN_NODE_TYPE_IMAGE
CROPPING_PROPERTY = "xnCropping"

FPS = 30.0
# How long the child waits for the next frame before it takes the file as ended.
_FRAME_TIMEOUT_S = 2.0
# The streams and their properties come before the first frame, well within this.
_LAYOUT_BYTES = 1 << 20
# How long a child that sent its last message gets to exit by itself.
_EXIT_WAIT_S = 5.0
# The child's frame message: JSON header length (u32), payload length (u64).
_MESSAGE = struct.Struct("<IQ")


@dataclasses.dataclass(frozen=True)
class OniRecord:
    """One record of an ``.oni``: where it starts, its header and, for a property, its name."""

    offset: int
    type: int
    node_id: int
    fields_size: int
    payload_size: int
    undo_offset: int
    name: str = ""

    @property
    def end(self) -> int:
        return self.offset + self.fields_size + self.payload_size


def iter_oni_records(data: bytes, *, path: str | os.PathLike | None = None,
                     stop_at_data: bool = False):
    """The records of an ``.oni`` held in ``data``, in file order, up to its end record.

    With ``stop_at_data`` the walk stops before the first frame.  A record
    that does not start with the record magic or runs past the end of
    ``data`` is a KinectError naming ``path`` and the offset.
    """
    offset = FILE_HEADER.size
    while offset < len(data):
        if offset + RECORD_HEADER.size > len(data):
            raise KinectError("truncated record header", path=path, where=f"byte {offset}")
        magic, rtype, node_id, fields_size, payload_size, undo = RECORD_HEADER.unpack_from(data, offset)
        if magic != RECORD_MAGIC or fields_size < RECORD_HEADER.size:
            raise KinectError("not an OpenNI2 record (damaged file?)", path=path, where=f"byte {offset}")
        if rtype == RECORD_NEW_DATA and stop_at_data:
            return
        record = OniRecord(offset, rtype, node_id, fields_size, payload_size, undo)
        if record.end > len(data):
            raise KinectError("record runs past the end of the file (truncated?)", path=path,
                              where=f"byte {offset}")
        if rtype in PROPERTY_RECORDS or rtype == RECORD_NODE_ADDED:
            (length,) = struct.unpack_from("<I", data, offset + RECORD_HEADER.size)
            start = offset + RECORD_HEADER.size + 4
            record = dataclasses.replace(record, name=data[start:start + max(length - 1, 0)]
                                         .decode("latin-1"))
        yield record
        if rtype == RECORD_END:
            return
        offset = record.end


@dataclasses.dataclass(frozen=True)
class OniNode:
    """An image stream of an ``.oni`` as its records declare it, before any frame."""

    node_id: int
    name: str
    kind: str
    properties: frozenset[str]


def read_oni_layout(path: str | os.PathLike) -> list[OniNode]:
    """The image streams of the ``.oni`` at ``path`` (read with Python, not libOpenNI2).

    Raises a KinectError naming the file when it is not an OpenNI2
    recording, is damaged before its first frame, has no depth or colour
    stream, or lacks a stream's cropping record (the file driver would then
    drop every frame: see the module docstring).
    """
    try:
        with open(path, "rb") as f:
            head = f.read(_LAYOUT_BYTES)
    except OSError as exc:
        raise KinectError(f"cannot read: {exc.strerror or exc}", path=path) from None
    if len(head) < FILE_HEADER.size or not head.startswith(ONI_MAGIC):
        raise KinectError("not an OpenNI2 recording (no NI10 header)", path=path)
    nodes: dict[int, tuple[str, str]] = {}
    properties: dict[int, set[str]] = {}
    try:
        for record in iter_oni_records(head, path=path, stop_at_data=True):
            if record.type == RECORD_NODE_ADDED:
                (length,) = struct.unpack_from("<I", head, record.offset + RECORD_HEADER.size)
                (node_type,) = struct.unpack_from("<I", head, record.offset + RECORD_HEADER.size
                                                  + 4 + length)
                if node_type in NODE_TYPE_KINDS:
                    nodes[record.node_id] = (record.name, NODE_TYPE_KINDS[node_type])
            elif record.type in PROPERTY_RECORDS:
                properties.setdefault(record.node_id, set()).add(record.name)
    except struct.error:
        raise KinectError("damaged stream record", path=path) from None
    if not nodes:
        raise KinectError("no depth or colour stream in the recording", path=path)
    layout = [OniNode(node_id, name, kind, frozenset(properties.get(node_id, ())))
              for node_id, (name, kind) in sorted(nodes.items())]
    for node in layout:
        if CROPPING_PROPERTY not in node.properties:
            raise KinectError(f"the {node.kind} stream has no cropping record, so libOpenNI2's file "
                              "player would drop every frame (recorded from a device without "
                              "cropping, such as OpenNI2's Dummy device)", path=path)
    return layout


# -- the child process that runs libOpenNI2 ---------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class OniStream:
    """What libOpenNI2 reports of one stream of a file: size, rate, field of view, mirroring."""

    kind: str
    width: int
    height: int
    fps: float
    fov_h_rad: float | None
    fov_v_rad: float | None
    mirrored: bool
    n_frames: int | None

    @property
    def camera(self) -> CameraModel | None:
        if self.fov_h_rad is None or self.fov_v_rad is None:
            return None
        return CameraModel(self.width, self.height, self.fov_h_rad, self.fov_v_rad, self.mirrored)


def _child_env() -> dict:
    root = str(Path(__file__).resolve().parents[1])
    paths = [root, *[p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]]
    return {**os.environ, "PYTHONPATH": os.pathsep.join(paths)}


class _Child:
    """One run of ``python -m kinect.oni``: its streams, then its frames, read from its stdout."""

    def __init__(self, path: Path, openni_dir: str | None, *, info_only: bool = False):
        self.path = path
        args = [sys.executable, "-m", "kinect.oni", os.fspath(path)]
        if openni_dir:
            args += ["--openni-dir", openni_dir]
        if info_only:
            args.append("--info")
        try:
            self._process = subprocess.Popen(args, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                             stderr=subprocess.PIPE, env=_child_env())
        except OSError as exc:
            raise KinectError(f"cannot start the OpenNI2 reader: {exc}", path=path) from None
        self._out: BinaryIO = self._process.stdout
        message = self.next()
        if message is None:
            raise self.failure("libOpenNI2 reported no streams")
        self.streams = [OniStream(**s) for s in message[0]["streams"]]

    def next(self) -> tuple[dict, bytes] | None:
        """The next message ``(header, payload)``; None at the end of the file.

        A message ``{"error": ...}`` or a child that dies is a KinectError naming the file.
        """
        head = self._out.read(_MESSAGE.size)
        if len(head) < _MESSAGE.size:
            raise self.failure("libOpenNI2 ended without a word")
        header_size, payload_size = _MESSAGE.unpack(head)
        header = json.loads(self._out.read(header_size))
        payload = self._out.read(payload_size)
        if len(payload) < payload_size:
            raise self.failure("libOpenNI2 ended in the middle of a frame")
        if "error" in header:
            self.close(wait_s=_EXIT_WAIT_S)
            raise KinectError(header["error"], path=self.path)
        if header.get("end"):
            self.close(wait_s=_EXIT_WAIT_S)
            return None
        return header, payload

    @property
    def returncode(self) -> int | None:
        return self._process.returncode

    def failure(self, what: str) -> KinectError:
        """The error for a child that broke off: ``what``, with its exit status and last words."""
        try:
            self._process.wait(_EXIT_WAIT_S)
        except subprocess.TimeoutExpired:
            self._process.kill()
            self._process.wait()
        try:
            err = self._process.stderr.read()
        except ValueError:  # closed by stop() meanwhile
            err = b""
        self.close()
        code = self._process.returncode
        err = err.decode(errors="replace").strip().splitlines()
        why = f"signal {-code}" if code is not None and code < 0 else f"exit status {code}"
        detail = f": {err[-1]}" if err else ""
        return KinectError(f"{what} ({why}{detail})", path=self.path)

    def close(self, wait_s: float = 0.0) -> None:
        """End the child: after ``wait_s`` seconds for it to leave by itself, kill it."""
        try:
            self._process.wait(wait_s)
        except subprocess.TimeoutExpired:
            self._process.kill()
            self._process.wait()
        self._out.close()
        self._process.stderr.close()


def _send(out: BinaryIO, header: dict, payload: bytes = b"") -> None:
    data = json.dumps(header).encode()
    out.write(_MESSAGE.pack(len(data), len(payload)))
    out.write(data)
    out.write(payload)
    out.flush()


def _child_main(argv: list[str]) -> int:
    """Play the ``.oni`` named in ``argv`` through libOpenNI2 and write it to stdout.

    First ``{"streams": [...]}`` (:class:`OniStream` fields), then one
    message per frame (``kind``, ``index``, ``timestamp_us``, ``shape``,
    ``dtype``; the pixels as payload), then ``{"end": true}``; a failure is
    ``{"error": "..."}`` and exit status 2.  ``--info`` stops after the streams.
    """
    import argparse

    parser = argparse.ArgumentParser(prog="python -m kinect.oni")
    parser.add_argument("path")
    parser.add_argument("--openni-dir")
    parser.add_argument("--info", action="store_true")
    args = parser.parse_args(argv)
    out = sys.stdout.buffer
    try:
        return _play_to(out, args.path, args.openni_dir, args.info)
    except BrokenPipeError:
        return 0  # the reader stopped listening: nothing more to do
    except Exception as exc:  # noqa: BLE001 - reported to the parent as one line
        _send(out, {"error": f"{type(exc).__name__}: {exc}"})
        return 2


def _play_to(out: BinaryIO, path: str, openni_dir: str | None, info_only: bool) -> int:
    try:
        from openni import openni2
        from openni.utils import InitializationError
    except ImportError as exc:
        _send(out, {"error": f"the openni package is not installed ({exc})"})
        return 2
    from kinect.discovery import OPENNI_ENV, runtime_folders

    folders = [openni_dir] if openni_dir else runtime_folders(OPENNI_ENV)
    try:
        openni2.initialize(folders)
    except InitializationError:
        _send(out, {"error": "OpenNI2 runtime not found: install libopenni2-0 or set OPENNI2_REDIST64 "
                             f"(looked for libOpenNI2.so in {', '.join(folders)})"})
        return 2
    try:
        device = openni2.Device.open_file(os.fsencode(path))
    except Exception as exc:  # noqa: BLE001 - OpenNIError: not a recording libOpenNI2 can open
        _send(out, {"error": f"libOpenNI2 cannot open it: {exc}"})
        return 2
    device.playback.set_repeat_enabled(False)
    device.playback.set_speed(-1.0)  # manual: each frame only once the last was read
    streams, facts = [], []
    for kind, sensor in ((DEPTH, openni2.SENSOR_DEPTH), (COLOR, openni2.SENSOR_COLOR)):
        if not device.has_sensor(sensor):
            continue
        stream = device.create_stream(sensor)
        mode = stream.get_video_mode()
        facts.append(dataclasses.asdict(OniStream(
            kind=kind, width=int(mode.resolutionX), height=int(mode.resolutionY), fps=float(mode.fps),
            fov_h_rad=_optional(stream.get_horizontal_fov), fov_v_rad=_optional(stream.get_vertical_fov),
            mirrored=bool(_optional(stream.get_mirroring_enabled) or False),
            n_frames=_frame_count(stream))))
        streams.append((kind, stream, _pixel_reader(kind, mode.pixelFormat, openni2)))
    _send(out, {"streams": facts})
    if info_only or not streams:
        _send(out, {"end": True})
        return 0
    for _, stream, _ in streams:
        stream.start()
    remaining = {kind: f["n_frames"] for (kind, _, _), f in zip(streams, facts)}
    handles = [s for _, s, _ in streams]
    while any(n is None or n > 0 for n in remaining.values()):
        ready = openni2.wait_for_any_stream(handles, timeout=_FRAME_TIMEOUT_S)
        if ready is None:
            break
        kind, stream, to_pixels = next(entry for entry in streams if entry[1] is ready)
        frame = stream.read_frame()
        pixels = to_pixels(frame)
        _send(out, {"kind": kind, "index": int(frame.frameIndex), "timestamp_us": int(frame.timestamp),
                    "shape": list(pixels.shape), "dtype": pixels.dtype.str}, pixels.tobytes())
        if remaining[kind] is not None:
            remaining[kind] -= 1
    _send(out, {"end": True})
    return 0


def _optional(getter):
    """A stream property, or None where the recording has none."""
    try:
        return float(getter())
    except Exception:  # noqa: BLE001 - OpenNIError: the property was not recorded
        return None


def _frame_count(stream) -> int | None:
    n = _optional(stream.get_number_of_frames)
    return int(n) if n is not None and n > 0 else None


def _pixel_reader(kind: str, pixel_format, openni2) -> Callable:
    """A function from an OpenNI2 frame to its pixels as :mod:`kinect.images` stores them."""
    fmt = openni2.c_api.OniPixelFormat
    if kind == DEPTH and pixel_format in (fmt.ONI_PIXEL_FORMAT_DEPTH_1_MM, fmt.ONI_PIXEL_FORMAT_DEPTH_100_UM):
        per_mm = 10 if pixel_format == fmt.ONI_PIXEL_FORMAT_DEPTH_100_UM else 1

        def depth(frame):
            a = np.frombuffer(frame.get_buffer_as_uint16(), np.uint16)[:frame.height * frame.width]
            a = a.reshape(frame.height, frame.width)
            return a // per_mm if per_mm != 1 else a
        return depth
    if kind == COLOR and pixel_format == fmt.ONI_PIXEL_FORMAT_RGB888:
        def color(frame):
            a = np.frombuffer(frame.get_buffer_as_uint8(), np.uint8)[:frame.height * frame.width * 3]
            return a.reshape(frame.height, frame.width, 3)
        return color
    raise KinectError(f"{kind} pixel format {pixel_format} is not supported (depth in mm or 100 um, "
                      "colour RGB888)")


# -- the frame source ---------------------------------------------------------------------------------

class OniSource(FrameSource):
    """Plays an OpenNI2 recording: its depth (and colour) images, and skeleton frames.

    The images are :class:`kinect.images.ImageFrame` with ``time_s`` the
    stream's timestamp in seconds; ``camera(kind)`` comes from the field of
    view and mirroring the file's stream reports.  NiTE2 is not here, so
    the skeleton frames (one per depth frame, same index and time) hold
    ``max_bodies`` empty body slots; where NiTE2 is installed,
    ``kinect.nite.NiteSource(device_uri=path)`` tracks the recorded dancers
    instead, with the same images.

    A replay (``live = False``): a full consumer makes it wait, never drop.
    ``speed`` as for :class:`kinect.replay.ReplaySource` (None: no pacing);
    ``loop`` plays the file again from the start, each pass one nominal
    frame period after the end of the last, on a timeline that goes on.
    Opening checks the file (:func:`read_oni_layout`) and asks libOpenNI2
    for its streams, so a file it cannot play is one KinectError here.
    """

    live = False

    def __init__(self, path: str | os.PathLike, *, speed: float | None = 1.0, loop: bool = False,
                 max_bodies: int = 2, openni_dir: str | os.PathLike | None = None,
                 clock: Callable[[], float] = time.perf_counter, wait_until: WaitUntil | None = None,
                 name: str | None = None):
        super().__init__(name=name or "OniSource", clock=clock, wait_until=wait_until)
        if speed is not None:
            check_speed(speed)
        self._path = Path(path)
        self._speed = speed
        self._loop = bool(loop)
        self._max_bodies = max_bodies
        self._openni_dir = None if openni_dir is None else os.fspath(openni_dir)
        self._layout = read_oni_layout(self._path)
        probe = _Child(self._path, self._openni_dir, info_only=True)
        try:
            while probe.next() is not None:
                pass
        finally:
            probe.close()
        self._streams = {s.kind: s for s in probe.streams}
        if not self._streams:
            raise KinectError("libOpenNI2 found no depth or colour stream", path=self._path)
        self._child_lock = threading.Lock()
        self._child: _Child | None = None

    # -- FrameSource ------------------------------------------------------------------

    @property
    def joint_set(self) -> JointSet:
        return NITE2

    @property
    def meta(self) -> dict:
        return {"sensor": "openni2", "source_file": self._path.name, "source_format": "oni"}

    @property
    def max_bodies(self) -> int:
        return self._max_bodies

    @property
    def fps_nominal(self) -> float:
        stream = self._streams.get(DEPTH) or next(iter(self._streams.values()))
        return stream.fps or FPS

    @property
    def image_kinds(self) -> tuple[str, ...]:
        return tuple(self._streams)

    def camera(self, kind: str) -> CameraModel:
        stream = self._streams.get(kind)
        if stream is None:
            return super().camera(kind)
        if stream.camera is None:
            raise KinectError(f"the {kind} stream has no field of view recorded", path=self._path)
        return stream.camera

    @property
    def streams(self) -> dict[str, OniStream]:
        """What libOpenNI2 reports of each stream of the file, by kind."""
        return dict(self._streams)

    def stop(self, timeout: float = 1.0) -> bool:
        # The thread may be blocked reading the child's pipe: ending the child ends the read.
        with self._child_lock:
            child = self._child
        if child is not None:
            self._stop_event.set()
            child.close()
        return super().stop(timeout)

    # -- the source thread ---------------------------------------------------------------

    def _run(self) -> None:
        pass_offset_s = 0.0
        playback = PlaybackClock(self._clock, speed=self._speed or 1.0)
        started = False
        while not self._stopping:
            last_s = self._play_once(playback, pass_offset_s, started)
            started = True
            if last_s is None or not self._loop:
                return
            pass_offset_s = last_s + 1.0 / self.fps_nominal

    def _play_once(self, playback: PlaybackClock, offset_s: float, resumed: bool) -> float | None:
        """One pass over the file; the timeline time of its last frame (None if stopped or empty)."""
        child = _Child(self._path, self._openni_dir)
        with self._child_lock:
            self._child = child
        last_s = None
        try:
            if self._stopping:
                return None
            if not resumed:
                self._set_state(SourceState.RUNNING)
            while not self._stopping:
                message = child.next()
                if message is None:
                    return last_s
                header, payload = message
                t_s = header["timestamp_us"] * 1e-6 + offset_s
                if last_s is None and not resumed:
                    playback.seek(t_s)
                    playback.resume()
                due = None if self._speed is None else playback.due(t_s)
                if due is not None and self._clock() < due:
                    self._wait_until(due)
                if self._stopping:
                    return None
                self._hand_over(header, payload, t_s, due)
                last_s = t_s
            return None
        except KinectError:
            if self._stopping:
                return None  # the child was ended by stop()
            raise
        finally:
            with self._child_lock:
                self._child = None
            child.close()

    def _hand_over(self, header: dict, payload: bytes, t_s: float, due: float | None) -> None:
        pixels = np.frombuffer(payload, dtype=np.dtype(header["dtype"])).reshape(header["shape"])
        kind, index = header["kind"], int(header["index"])
        self._deliver_image(ImageFrame(kind=kind, time_s=t_s, index=index, pixels=pixels))
        if kind == DEPTH or DEPTH not in self._streams:
            self._deliver(self._empty_frame(index, t_s), due)

    def _empty_frame(self, index: int, t_s: float) -> Frame:
        b, j = self._max_bodies, len(NITE2)
        positions = np.full((b, j, 3), np.nan, dtype=np.float32)
        states = np.full((b, j), NOT_TRACKED, dtype=np.int8)
        body_ids = np.zeros(b, dtype=np.uint64)
        for a in (positions, states, body_ids):
            a.flags.writeable = False
        return Frame(index=index, time_s=t_s, positions_m=positions, states=states, body_ids=body_ids)


if __name__ == "__main__":
    sys.exit(_child_main(sys.argv[1:]))

"""The ``.ktake`` take file: append-only, crash-safe, read without copying.

A recording is written as it happens, so a crash, a kill or a full disk costs
nothing already appended and a power loss at most the last second (the writer
fsyncs at least once a second).  Reading maps the file into memory: the
arrays of :attr:`Take.motion` are views into it, so a one-hour take opens in
milliseconds.

File layout (version 1, all numbers little-endian)::

    offset  size  what
    0       8     magic b"KTAKE\\r\\n\\x1a" (like PNG's, it shows line-ending mangling)
    8       2     u16 format version (1)
    10      4     u32 length L of the JSON header
    14      L     JSON header, UTF-8 (see below)
    14+L    4     u32 CRC32 of bytes 0 .. 14+L
    ...           zeros up to data_offset, the next multiple of 4096
    data_offset   fixed-size frame records, one after another

The JSON header holds ``format`` ("ktake"), ``version``, ``joint_set``
(:meth:`JointSet.to_json`), ``max_bodies``, ``arrays`` (which optional arrays
the records carry: ``orientations_abs``, ``orientations_hier``,
``floor_planes``), ``gravity`` ([x, y, z] in g, or null), ``fps_nominal``,
``frame_values`` (names of the per-frame float64 extras), ``record_size`` and
``layout`` (the record's numpy dtype descr, so that a reader can check it
agrees) and ``meta`` (sensor, title, dancer, dance, notes, ``start_time``
in ISO 8601 with the UTC offset, ``body_names`` (a name per body slot, ""
for unnamed), ``recorded_from`` (what a replayed recording said about
itself), anything JSON-able).  :func:`update_meta` rewrites the header of
a finished take and leaves its records byte for byte as they were.

A record, for B = max_bodies, J = joints and V = frame values, with every
field at an offset that is a multiple of its size (the record size is a
multiple of 8 and data_offset of 4096, so the arrays read are aligned)::

    sync               u32          RECORD_MARKER, to find torn or shifted records
    index              u32          frame number, 0, 1, 2, ...
    time_s             f64          device clock, seconds
    body_ids           u64 (B,)     0 = no body in the slot
    values             f64 (V,)     only if V > 0
    positions_m        f32 (B,J,3)  metres, NaN where missing
    orientations_abs   f32 (B,J,4)  only if present in the header
    orientations_hier  f32 (B,J,4)  only if present in the header
    floor_planes       f32 (4,)     only if present in the header
    states             i8  (B,J)
    pad                zero bytes up to a multiple of 8 with the CRC
    crc                u32          CRC32 of all the record's preceding bytes

Opening checks the header, every record's sync marker and index (one
vectorised pass) and the checksum of the last record.  A torn tail (a record
cut off by a kill, zeros or garbage left by a power loss) is dropped and
counted in :attr:`Take.dropped_bytes`.  Damage before valid records is not a
torn tail and is an error.  The checksums of the other records are checked by
:meth:`Take.verify` and by :meth:`Take.read_frame`, or at opening, for every
record, with ``open_take(path, damaged="refuse")`` (what reading a take as a
recording does) or ``damaged="skip"`` (damaged frames left out and listed).

The file is untrusted: its clock and values keep the bounds of
:mod:`convert.limits` (finite, non-decreasing times, jumps of at most an
hour, ``fps_nominal`` 0.1..10,000; positions within 20 m, states 0..2), else
opening is an error naming the frame and its offset.  Jumps of over 1000
frame times are kept and listed in :attr:`Take.gaps`.
"""

from __future__ import annotations

import json
import math
import mmap
import numbers
import os
import struct
import time
import zlib
from datetime import datetime
from typing import Callable

import numpy as np

from convert import limits
from convert.errors import ConvertError
from convert.fileio import atomic_write, fsync_directory, open_input
from convert.motion import Frame, Motion
from convert.skeleton import JointSet
from kinect.errors import DamagedTake, KinectError

try:
    import fcntl
except ImportError:  # not POSIX: a take being written cannot be told apart
    fcntl = None

TAKE_SUFFIX = ".ktake"  # what dancecap names its takes; the content, not the name, identifies one
MAGIC = b"KTAKE\r\n\x1a"
VERSION = 1
RECORD_MARKER = 0x4D52464B  # b"KFRM" as a little-endian u32
HEADER_ALIGN = 4096
SYNC_INTERVAL_S = 1.0
MAX_BODIES = 255
# Far above any skeleton; bounds the work a damaged header can cause.
MAX_JOINTS = 1024

_PREFIX = struct.Struct("<8sHI")  # magic, version, JSON length
_CRC = struct.Struct("<I")
# A header is a few kilobytes; a larger length field is damage, not a header.
_MAX_HEADER_JSON = 16 * 2**20
# append_motion builds and writes this many records at a time (about 2 MB
# for two Kinect v1 bodies), bounding memory for any length of motion.
_WRITE_CHUNK = 4096
_OPTIONAL_ARRAYS = ("orientations_abs", "orientations_hier", "floor_planes")
# update_meta copies the records in pieces of this size (bounded memory).
_COPY_CHUNK = 1 << 20


def wall_time_iso() -> str:
    """Now as local wall time, ISO 8601 with the UTC offset (``2026-12-15T09:30:12.345+01:00``)."""
    return datetime.now().astimezone().isoformat(timespec="milliseconds")


def record_dtype(n_joints: int, max_bodies: int, *, orientations_abs: bool = False,
                 orientations_hier: bool = False, floor_planes: bool = False,
                 n_values: int = 0) -> np.dtype:
    """The numpy structured dtype of one frame record (see the module docstring)."""
    b, j = max_bodies, n_joints
    fields = [("sync", "<u4"), ("index", "<u4"), ("time_s", "<f8"), ("body_ids", "<u8", (b,))]
    if n_values:
        fields.append(("values", "<f8", (n_values,)))
    fields.append(("positions_m", "<f4", (b, j, 3)))
    for name, present in (("orientations_abs", orientations_abs),
                          ("orientations_hier", orientations_hier)):
        if present:
            fields.append((name, "<f4", (b, j, 4)))
    if floor_planes:
        fields.append(("floor_planes", "<f4", (4,)))
    fields.append(("states", "i1", (b, j)))
    size = np.dtype(fields).itemsize
    pad = -(size + 4) % 8
    if pad:
        fields.append(("pad", "u1", (pad,)))
    fields.append(("crc", "<u4"))
    return np.dtype(fields)


def _layout_json(dtype: np.dtype) -> list:
    """The dtype descr as JSON gives it back (tuples become lists)."""
    return json.loads(json.dumps(dtype.descr))


_ORIENTATIONS = ("orientations_abs", "orientations_hier")


def _orientation_problem(name: str, Q: np.ndarray, joint_set: JointSet) -> tuple[int, str] | None:
    """(frame, message) of the first quaternion of ``Q`` (frames, bodies, joints, 4) that is
    neither none nor a unit quaternion, or None."""
    bad = limits.bad_orientation(Q)
    if bad is None:
        return None
    (k, body, joint), norm = bad
    return k, (f"body slot {body + 1}, joint {joint_set.names[joint]}: {name} quaternion of "
               f"norm {norm:.4g}, not a unit quaternion or none")


def joint_set_problem(joint_set: JointSet) -> str | None:
    """Why a take cannot hold ``joint_set``, or None (a recorder asks before it starts)."""
    if len(joint_set) > MAX_JOINTS:
        return f"a take holds at most {MAX_JOINTS} joints, the source has {len(joint_set)}"
    return None


def _check_meta(meta: dict, max_bodies: int, path: str) -> None:
    """KinectError unless the meta keys the take format defines are well formed."""
    names = meta.get("body_names")
    if names is not None and not (isinstance(names, list) and len(names) <= max_bodies
                                  and all(isinstance(n, str) for n in names)):
        raise KinectError(f"body_names must be a list of at most {max_bodies} strings "
                          f"(one per body slot), got {names!r:.80}", path=path)


def _encode_header(header: dict, path: str) -> bytes:
    """The file's first ``data_offset`` bytes: prefix, JSON header, CRC, zero padding."""
    try:
        text = json.dumps(header, ensure_ascii=False, allow_nan=False).encode("utf-8")
    except (TypeError, ValueError) as exc:
        raise KinectError(f"metadata is not JSON-able: {exc}", path=path) from None
    if len(text) > _MAX_HEADER_JSON:
        raise KinectError(f"metadata is too large ({len(text)} bytes of JSON)", path=path)
    head = _PREFIX.pack(MAGIC, VERSION, len(text)) + text
    head += _CRC.pack(zlib.crc32(head))
    return head + bytes(-len(head) % HEADER_ALIGN)


class TakeWriter:
    """Records frames into a new ``.ktake`` file.

    ``TakeWriter(path, joint_set, max_bodies=2, ...)`` creates ``path``
    exclusively: an existing file is never overwritten.  Frames hold up to
    ``max_bodies`` body slots of ``len(joint_set)`` joints; the optional arrays
    named True here are stored, and ``frame_values`` names per-frame float64
    extras (a dataset's action id, say).  ``gravity`` is (3,) in g.  ``meta``
    is any JSON-able dict; its ``start_time`` defaults to now (local wall
    time with the UTC offset, :func:`wall_time_iso`), ``None`` meaning
    unknown; ``body_names``, if given, is a list of at most ``max_bodies``
    strings.

    Every append goes straight to the OS, so a killed process loses nothing
    appended.  The file is fsynced when :data:`SYNC_INTERVAL_S` has passed on
    ``clock`` (monotonic seconds) since the last sync, checked on every
    append; a capture loop that may stall calls :meth:`sync_if_due` while
    idle.  While open, the file holds an advisory lock, so that
    :func:`update_meta` refuses a take being written.  Use from one thread;
    use as a context manager, or call :meth:`close`.
    """

    def __init__(self, path: str | os.PathLike, joint_set: JointSet, *, max_bodies: int = 2,
                 fps_nominal: float = 30.0, meta: dict | None = None,
                 orientations_abs: bool = False, orientations_hier: bool = False,
                 floor_planes: bool = False, gravity=None, frame_values=(),
                 clock: Callable[[], float] = time.monotonic):
        self.path = os.fspath(path)
        self.joint_set = joint_set
        self._clock = clock
        if (isinstance(max_bodies, bool) or not isinstance(max_bodies, numbers.Integral)
                or not 1 <= max_bodies <= MAX_BODIES):
            raise KinectError(f"max_bodies must be 1..{MAX_BODIES}, got {max_bodies!r}",
                              path=self.path)
        if not isinstance(fps_nominal, numbers.Real) or limits.fps_problem(fps_nominal):
            raise KinectError(f"fps_nominal must be a rate of {1 / limits.MAX_FRAME_TIME_S:g}.."
                              f"{1 / limits.MIN_FRAME_TIME_S:g} fps, got {fps_nominal!r}",
                              path=self.path)
        if gravity is not None:
            gravity = np.asarray(gravity, dtype=np.float32)
            if gravity.shape != (3,) or not np.isfinite(gravity).all():
                raise KinectError("gravity must be 3 finite numbers", path=self.path)
        self.value_names = tuple(frame_values)
        if (not all(isinstance(n, str) for n in self.value_names)
                or len(set(self.value_names)) != len(self.value_names)):
            raise KinectError("frame_values must be distinct strings", path=self.path)
        if joint_set_problem(joint_set):
            raise KinectError(joint_set_problem(joint_set), path=self.path)
        self.max_bodies = max_bodies = int(max_bodies)
        self.arrays = {"orientations_abs": bool(orientations_abs),
                       "orientations_hier": bool(orientations_hier),
                       "floor_planes": bool(floor_planes)}
        self.dtype = record_dtype(len(joint_set), max_bodies, n_values=len(self.value_names),
                                  **self.arrays)
        meta = dict(meta or {})
        meta.setdefault("start_time", wall_time_iso())
        _check_meta(meta, max_bodies, self.path)
        header = {
            "format": "ktake", "version": VERSION, "joint_set": joint_set.to_json(),
            "max_bodies": max_bodies, "arrays": self.arrays,
            "gravity": None if gravity is None else gravity.tolist(),
            "fps_nominal": float(fps_nominal), "frame_values": list(self.value_names),
            "record_size": self.dtype.itemsize, "layout": _layout_json(self.dtype), "meta": meta,
        }
        # Encode before creating the file, so bad metadata leaves no file behind.
        head = _encode_header(header, self.path)
        self.data_offset = len(head)

        # One record is filled in place and written; blank holds the padding
        # values of a missing body slot (NaN, state 0, id 0).
        self._blank = np.zeros(1, self.dtype)
        for name in ("positions_m", "values", *_OPTIONAL_ARRAYS):
            if name in self.dtype.names:
                self._blank[name] = np.nan
        self._blank["sync"] = RECORD_MARKER
        self._record = self._blank.copy()
        self._record_bytes = self._record.view(np.uint8)
        self._fields = {name: self._record[name] for name in self.dtype.names}
        self._value_index = {n: i for i, n in enumerate(self.value_names)}
        self._frames = 0
        self._last_time_s = -math.inf
        self._fd: int | None = None
        self._broken: str | None = None

        flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0)
        try:
            self._fd = os.open(self.path, flags, 0o666)
        except FileExistsError:
            raise KinectError("file exists; a take is never overwritten", path=self.path) from None
        except OSError as exc:
            raise KinectError(f"cannot create: {exc.strerror}", path=self.path) from None
        try:
            if fcntl is not None:
                # A file just created exclusively: nobody else can hold its lock.
                fcntl.flock(self._fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            self._write(head, 0)
            os.fsync(self._fd)
            fsync_directory(os.path.dirname(os.path.abspath(self.path)))
        except (OSError, KinectError) as exc:
            # Nothing is recorded yet: remove the file rather than leave half a header.
            os.close(self._fd)
            self._fd = None
            os.unlink(self.path)
            if isinstance(exc, KinectError):
                raise
            raise KinectError(f"cannot create: {exc.strerror}", path=self.path) from None
        self._size = self.data_offset
        self._last_sync = self._clock()

    @property
    def frames_written(self) -> int:
        """How many frames the file holds."""
        return self._frames

    def append(self, frame: Frame) -> None:
        """Append one frame.

        ``frame.positions_m`` is (B', J, 3) metres, ``states`` (B', J),
        ``body_ids`` (B',), orientations (B', J, 4), ``floor_plane`` (4,), with
        B' <= max_bodies; the slots from B' on are stored as missing.  An
        optional array the take has but the frame lacks is stored as NaN, a
        missing frame value as NaN.  ``frame.index`` is not stored: records
        are numbered 0, 1, 2, ... in the order appended.
        """
        self._check_writable()
        where = f"frame {self._frames}"
        pos = np.asarray(frame.positions_m)
        b, j = len(pos) if pos.ndim else -1, len(self.joint_set)
        if pos.shape != (b, j, 3) or b > self.max_bodies:
            raise KinectError(f"positions_m must be (<= {self.max_bodies}, {j}, 3), "
                              f"got {pos.shape}", path=self.path, where=where)
        expect = {"states": (b, j), "body_ids": (b,), "orientations_abs": (b, j, 4),
                  "orientations_hier": (b, j, 4), "floor_plane": (4,)}
        arrays = {}
        for name, shape in expect.items():
            a = getattr(frame, name)
            if a is None:
                continue
            field = "floor_planes" if name == "floor_plane" else name
            if field not in self.dtype.names:
                raise KinectError(f"the take was created without {field}", path=self.path,
                                  where=where)
            a = np.asarray(a)
            if a.shape != shape:
                raise KinectError(f"{name} must be {shape}, got {a.shape}", path=self.path,
                                  where=where)
            arrays[field] = a
        for field in ("states", "body_ids"):
            if field not in arrays:
                raise KinectError(f"frame has no {field}", path=self.path, where=where)
        unknown = set(frame.values) - set(self._value_index)
        if unknown:
            raise KinectError(f"frame values {sorted(unknown)} were not declared", path=self.path,
                              where=where)
        time_s = float(frame.time_s)
        self._check_time(time_s, where)
        self._check_values(pos[None], arrays["states"][None], self._frames,
                           arrays["floor_planes"][None] if "floor_planes" in arrays else None,
                           {name: arrays[name][None] for name in _ORIENTATIONS if name in arrays})

        self._record[...] = self._blank
        f = self._fields
        f["index"][0] = self._frames
        f["time_s"][0] = time_s
        f["positions_m"][0, :b] = pos
        for field, a in arrays.items():
            if field == "floor_planes":
                f[field][0] = a
            else:
                f[field][0, :b] = a
        for name, value in frame.values.items():
            f["values"][0, self._value_index[name]] = value
        f["crc"][0] = zlib.crc32(self._record_bytes[:-4])
        self._write(self._record_bytes, 1)
        self._last_time_s = time_s
        self.sync_if_due()

    def append_motion(self, motion: Motion) -> None:
        """Append every frame of ``motion`` (vectorised; same file as appending frame by frame).

        ``motion`` has this take's joint set and at most ``max_bodies`` bodies;
        its optional arrays and frame values must have been declared.
        """
        self._check_writable()
        where = f"frame {self._frames}"
        if motion.joint_set != self.joint_set:
            raise KinectError(f"motion has joint set {motion.joint_set.name!r}, the take "
                              f"{self.joint_set.name!r}", path=self.path, where=where)
        b = motion.n_bodies
        if b > self.max_bodies:
            raise KinectError(f"motion has {b} bodies, the take at most {self.max_bodies}",
                              path=self.path, where=where)
        for name in _OPTIONAL_ARRAYS:
            if getattr(motion, name) is not None and name not in self.dtype.names:
                raise KinectError(f"the take was created without {name}", path=self.path,
                                  where=where)
        unknown = set(motion.frame_values) - set(self._value_index)
        if unknown:
            raise KinectError(f"frame values {sorted(unknown)} were not declared", path=self.path,
                              where=where)
        n = motion.n_frames
        if n == 0:
            return
        self._check_time(float(motion.times_s[0]), where)
        problem = limits.clock_problem(motion.times_s, median=False)
        if problem is not None:
            raise KinectError(problem[1], path=self.path, where=f"frame {self._frames + problem[0]}")
        self._check_values(motion.positions_m, motion.states, self._frames, motion.floor_planes,
                           {name: getattr(motion, name) for name in _ORIENTATIONS
                            if getattr(motion, name) is not None})

        for start in range(0, n, _WRITE_CHUNK):
            stop = min(start + _WRITE_CHUNK, n)
            block = np.repeat(self._blank, stop - start)
            block["index"] = np.arange(self._frames, self._frames + stop - start)
            block["time_s"] = motion.times_s[start:stop]
            block["positions_m"][:, :b] = motion.positions_m[start:stop]
            block["states"][:, :b] = motion.states[start:stop]
            block["body_ids"][:, :b] = motion.body_ids[start:stop]
            for name in _OPTIONAL_ARRAYS:
                a = getattr(motion, name)
                if a is None:
                    continue
                if name == "floor_planes":
                    block[name] = a[start:stop]
                else:
                    block[name][:, :b] = a[start:stop]
            for name, a in motion.frame_values.items():
                block["values"][:, self._value_index[name]] = a[start:stop]
            data = memoryview(block.view(np.uint8))
            size = self.dtype.itemsize
            block["crc"] = [zlib.crc32(data[k:k + size - 4]) for k in range(0, len(data), size)]
            self._write(data, stop - start)
            self.sync_if_due()
        self._last_time_s = float(motion.times_s[-1])

    def sync(self) -> None:
        """Flush everything appended to the disk (os.fsync)."""
        self._check_open()
        try:
            os.fsync(self._fd)
        except OSError as exc:
            raise KinectError(f"sync failed: {exc.strerror}", path=self.path) from None
        self._last_sync = self._clock()

    def sync_if_due(self) -> None:
        """Sync if SYNC_INTERVAL_S has passed since the last sync."""
        if self._clock() - self._last_sync >= SYNC_INTERVAL_S:
            self.sync()

    def close(self) -> None:
        """Sync and close the file; closing twice is harmless."""
        if self._fd is None:
            return
        try:
            self.sync()
        finally:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> "TakeWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _check_open(self) -> None:
        if self._fd is None:
            raise KinectError("take writer is closed", path=self.path)

    def _check_writable(self) -> None:
        self._check_open()
        if self._broken:
            raise KinectError(f"cannot append after a failed write ({self._broken})",
                              path=self.path)

    def _check_time(self, time_s: float, where: str) -> None:
        if (not math.isfinite(time_s) or time_s < self._last_time_s
                or (self._frames and time_s - self._last_time_s > limits.MAX_JUMP_S)):
            raise KinectError(f"time {time_s} s is not finite, goes back or jumps more than "
                              f"{limits.MAX_JUMP_S:g} s (last frame at {self._last_time_s} s)",
                              path=self.path, where=where)

    def _check_values(self, positions_m: np.ndarray, states: np.ndarray, first: int,
                      floor_planes: np.ndarray | None = None,
                      orientations: dict[str, np.ndarray] | None = None) -> None:
        """Refuse what the reader would refuse (:mod:`convert.limits`): a take never holds
        positions beyond 20 m, states outside 0..2, a floor plane that is none or an
        orientation that is no unit quaternion.  Arrays are (frames, bodies, joints, ...) and
        (frames, 4), the first one being frame ``first``."""
        plane = None if floor_planes is None else limits.bad_floor_plane(floor_planes)
        if plane is not None:
            raise KinectError(plane[1], path=self.path, where=f"frame {first + plane[0]}")
        for name, Q in (orientations or {}).items():
            problem = _orientation_problem(name, Q, self.joint_set)
            if problem is not None:
                raise KinectError(problem[1], path=self.path, where=f"frame {first + problem[0]}")
        far = limits.far_position(positions_m)
        if far is not None:
            (k, body, joint), distance = far
            raise KinectError(f"body slot {body + 1}, joint {self.joint_set.names[joint]}: "
                              f"{limits.far_message(distance)}", path=self.path,
                              where=f"frame {first + k}")
        state = limits.bad_state(states)
        if state is not None:
            k, body, joint = state
            raise KinectError(f"body slot {body + 1}, joint {self.joint_set.names[joint]}: "
                              f"tracking state {states[k, body, joint]} is not 0, 1 or 2",
                              path=self.path, where=f"frame {first + k}")

    def _write(self, data, n_frames: int) -> None:
        """Write all of ``data`` (holding ``n_frames`` records) at the end of the file."""
        view = memoryview(data).cast("B")
        done = 0
        try:
            while done < len(view):
                done += os.write(self._fd, view[done:])
        except OSError as exc:
            # Cut a partial record off, so that the records stay aligned for
            # the reader; the writer refuses further appends either way.
            self._broken = exc.strerror
            if n_frames:
                try:
                    os.ftruncate(self._fd, self._size)
                except OSError:
                    pass  # the reader drops the partial record as a torn tail
            raise KinectError(f"write failed: {exc.strerror}", path=self.path,
                              where=f"frame {self._frames}") from None
        if n_frames:
            self._frames += n_frames
            self._size += len(view)


def write_take(path: str | os.PathLike, motion: Motion, **meta_overrides) -> None:
    """Write ``motion`` as a new take; ``meta_overrides`` update ``motion.meta``.

    The start time is the motion's own ``start_time`` (None, unknown, if it
    has none), not the time of writing.
    """
    meta = {"start_time": None, **motion.meta, **meta_overrides}
    with TakeWriter(path, motion.joint_set, max_bodies=motion.n_bodies,
                    fps_nominal=motion.fps_nominal, meta=meta,
                    orientations_abs=motion.orientations_abs is not None,
                    orientations_hier=motion.orientations_hier is not None,
                    floor_planes=motion.floor_planes is not None, gravity=motion.gravity,
                    frame_values=tuple(motion.frame_values)) as writer:
        writer.append_motion(motion)


class Take:
    """An open take file; see :func:`open_take`.

    ``motion`` is a :class:`Motion` whose arrays are read-only views into the
    mapped file, ``frames`` its frame count, ``dropped_bytes`` the size of the
    torn tail left out, ``header`` the JSON header, ``joint_set`` the motion's,
    ``data_offset`` and ``record_size`` where the records are.  The arrays of
    a record whose checksum fails hold whatever the damage left: call
    :meth:`verify` before trusting ``motion`` as a whole, or open with
    ``damaged="refuse"`` or ``"skip"``.  ``skipped_frames`` (indices in the
    file) are the damaged frames ``damaged="skip"`` left out of ``motion``
    (a copy then, not views); ``gaps`` are the frames of ``motion`` that
    follow a gap in the clock (:func:`convert.limits.clock_gaps`).
    """

    def __init__(self, path: str, header: dict, joint_set: JointSet, data_offset: int,
                 dtype: np.dtype):
        self.path = path
        self.header = header
        self.joint_set = joint_set
        self.data_offset = data_offset
        self.record_size = dtype.itemsize
        self._map: mmap.mmap | None = None
        self._bytes: memoryview | None = None
        self._records: np.ndarray | None = None
        self.frames = 0
        self.dropped_bytes = 0
        self.skipped_frames = np.zeros(0, dtype=np.int64)
        self.gaps = np.zeros(0, dtype=np.int64)
        self.motion: Motion | None = None

    def read_frame(self, i: int) -> Frame:
        """Frame ``i`` (views into the file), after checking its checksum.

        Raises KinectError naming the offset if the record is damaged, and
        IndexError if there is no frame ``i``.
        """
        if self._records is None:
            raise KinectError("take is closed", path=self.path)
        if not -self.frames <= i < self.frames:
            raise IndexError(f"frame {i} out of range (0..{self.frames - 1})")
        i %= self.frames
        if not self._crc_ok(i):
            raise self._error(i, "checksum mismatch")
        return self.motion.frame(i)

    def verify(self) -> None:
        """Check every record's checksum; raises KinectError at the first damaged one."""
        if self._records is None:
            raise KinectError("take is closed", path=self.path)
        damaged = self._damaged_frames(self.frames)
        if damaged.size:
            raise self._damage_error(damaged)

    def close(self) -> None:
        """Release the file.  The mapping stays alive while arrays of
        ``motion`` are referenced elsewhere."""
        self.motion = None
        self._records = None
        if self._bytes is not None:
            self._bytes.release()
            self._bytes = None
        if self._map is not None:
            try:
                self._map.close()
            except BufferError:
                pass  # arrays still use it; it is unmapped when they go
            self._map = None

    def __enter__(self) -> "Take":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _damaged_frames(self, n: int) -> np.ndarray:
        """The records among the first ``n`` whose checksum fails (indices)."""
        size, data, start = self.record_size, self._bytes, self.data_offset
        stored = self._records["crc"]
        crc32 = zlib.crc32
        return np.fromiter((i for i in range(n)
                            if crc32(data[start + i * size:start + (i + 1) * size - 4])
                            != stored[i]), dtype=np.int64)

    def _damage_error(self, damaged: np.ndarray) -> KinectError:
        more = f" ({len(damaged)} damaged frames in all)" if len(damaged) > 1 else ""
        return self._error(int(damaged[0]), f"checksum mismatch{more}", DamagedTake)

    def _crc_ok(self, i: int) -> bool:
        offset = self.data_offset + i * self.record_size
        crc = zlib.crc32(self._bytes[offset:offset + self.record_size - 4])
        return crc == self._records["crc"][i]

    def _error(self, i: int, message: str, kind: type[KinectError] = KinectError) -> KinectError:
        return kind(message, path=self.path,
                    where=f"offset {self.data_offset + i * self.record_size} (frame {i})")

    def _map_records(self, f, size: int, dtype: np.dtype, damaged: str) -> None:
        """Map the complete records, find the torn tail, build the motion."""
        n = (size - self.data_offset) // self.record_size
        self._map = mmap.mmap(f.fileno(), self.data_offset + n * self.record_size,
                              access=mmap.ACCESS_READ)
        self._bytes = memoryview(self._map)
        self._records = np.frombuffer(self._map, dtype, count=n, offset=self.data_offset)
        records = self._records
        sound = (records["sync"] == RECORD_MARKER) & (records["index"] == np.arange(n))
        bad = np.flatnonzero(~sound)
        first_bad = int(bad[0]) if bad.size else n
        # Walk back over records that look whole but whose checksum fails: a
        # power loss can extend the file before its last pages reach the disk.
        good = first_bad
        while good > 0 and not self._crc_ok(good - 1):
            good -= 1
        if good < n:
            for i in first_bad + np.flatnonzero(sound[first_bad:]):
                if self._crc_ok(int(i)):
                    if good < first_bad:
                        reason = "checksum mismatch"
                    elif records["sync"][good] != RECORD_MARKER:
                        reason = "bad record marker"
                    else:
                        reason = f"frame number {records['index'][good]}, expected {good}"
                    raise self._error(good, f"{reason}, and valid frames follow: the file "
                                            f"is damaged, not cut off")
        self.frames = good
        self.dropped_bytes = size - (self.data_offset + good * self.record_size)
        kept = np.arange(good)
        if damaged != "keep":
            bad = self._damaged_frames(good)
            if bad.size and damaged == "refuse":
                raise self._damage_error(bad)
            self.skipped_frames = bad
            if bad.size:
                kept = np.setdiff1d(kept, bad)
        self._build_motion(records[:good] if len(kept) == good else records[kept], kept)

    def _build_motion(self, records: np.ndarray, kept: np.ndarray) -> None:
        """The motion of ``records``, the file's records ``kept`` (indices), after
        checking their clock and values (module docstring)."""
        h = self.header
        times_s = records["time_s"]

        def check(problem: tuple[int, str] | None) -> None:
            if problem is None:
                return
            k, message = problem
            i = int(kept[k])
            # A value broken by damage is reported as the damage it is.
            around = [int(kept[k - 1])] if k and message.startswith("time") else []
            if not all(self._crc_ok(j) for j in (*around, i)):
                raise self._error(i, "checksum mismatch", DamagedTake)
            raise self._error(i, message)

        check(limits.clock_problem(times_s, median=False))
        far = limits.far_position(records["positions_m"])
        if far is not None:
            (k, body, joint), distance = far
            check((k, f"body slot {body + 1}, joint {self.joint_set.names[joint]}: "
                      f"{limits.far_message(distance)}"))
        state = limits.bad_state(records["states"])
        if state is not None:
            k, body, joint = state
            check((k, f"body slot {body + 1}, joint {self.joint_set.names[joint]}: tracking "
                      f"state {records['states'][k, body, joint]} is not 0, 1 or 2"))
        if "floor_planes" in records.dtype.names:
            check(limits.bad_floor_plane(records["floor_planes"]))
        for name in _ORIENTATIONS:
            if name in records.dtype.names:
                check(_orientation_problem(name, records[name], self.joint_set))
        self.gaps = limits.clock_gaps(times_s)
        arrays = {name: records[name] for name in _OPTIONAL_ARRAYS if name in records.dtype.names}
        values = {name: records["values"][:, k] for k, name in enumerate(h["frame_values"])}
        gravity = None if h["gravity"] is None else np.asarray(h["gravity"], dtype=np.float32)
        self.motion = Motion(self.joint_set, records["positions_m"], records["states"], times_s,
                             records["body_ids"], fps_nominal=h["fps_nominal"], gravity=gravity,
                             frame_values=values, meta={**h["meta"], "format": "ktake"}, **arrays)


DAMAGED = ("keep", "refuse", "skip")


def open_take(path: str | os.PathLike, *, damaged: str = "keep") -> Take:
    """Open a take file for reading; see :class:`Take`.

    A take cut off while being written opens with every complete frame.  A
    damaged or foreign file raises KinectError naming the file and the offset.
    ``damaged`` says what becomes of frames whose checksum fails: ``"keep"``
    them in ``motion`` as the damage left them (for a caller that checks with
    :meth:`Take.verify`, such as ``info``), ``"refuse"`` the take (KinectError
    naming the first such frame and its offset; every checksum is checked),
    or ``"skip"`` them (left out of ``motion``, listed in ``skipped_frames``).
    """
    path = os.fspath(path)
    if damaged not in DAMAGED:
        raise ValueError(f"damaged must be one of {DAMAGED}, got {damaged!r}")
    with _open_to_read(path) as f:
        try:
            size = os.fstat(f.fileno()).st_size
            header, data_offset = _read_header(path, f, size)
            joint_set, dtype = _check_header(path, header)
            take = Take(path, header, joint_set, data_offset, dtype)
            take._map_records(f, size, dtype, damaged)
        except OSError as exc:
            raise KinectError(f"cannot read: {exc.strerror}", path=path) from None
    return take


def update_meta(path: str | os.PathLike, **changes) -> None:
    """Change a finished take's metadata: ``update_meta("t.ktake", body_names=["Ana", ""])``.

    Each keyword sets that ``meta`` key; None removes it.  Only the header is
    rewritten: the frame records (a torn tail too) are copied byte for byte,
    in pieces, into a new file beside the take that then replaces it
    (:func:`convert.fileio.atomic_write`), so a crash or an error at any
    point leaves the take as it was.  The file keeps its modification time;
    its mode is what a new file gets under the umask.

    Refuses, with a KinectError naming the file, a take still being written
    (its writer holds the lock) and a damaged take (any record failing its
    checksum: it is for ``open_take`` to say where, not for a rewrite to
    carry on).
    """
    path = os.fspath(path)
    with _open_to_read(path) as f:
        if fcntl is not None:
            try:
                # Held until the new file is in place: no writer, no second update.
                fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                raise KinectError("is being recorded; change its details once the recording "
                                  "has ended", path=path) from None
        with open_take(path) as take:
            take.verify()
            header, data_offset = take.header, take.data_offset
        meta = dict(header["meta"])
        for key, value in changes.items():
            if value is None:
                meta.pop(key, None)
            else:
                meta[key] = value
        _check_meta(meta, header["max_bodies"], path)
        head = _encode_header({**header, "meta": meta}, path)
        stat = os.fstat(f.fileno())
        f.seek(data_offset)
        left = stat.st_size - data_offset
        # Through a symbolic link, the take it points to is the one rewritten.
        target = os.path.realpath(path)
        try:
            with atomic_write(target, overwrite=True) as out:
                out.write(head)
                while left > 0:
                    chunk = f.read(min(_COPY_CHUNK, left))
                    if not chunk:
                        raise KinectError("the take got shorter while it was copied", path=path)
                    out.write(chunk)
                    left -= len(chunk)
            os.utime(target, ns=(stat.st_atime_ns, stat.st_mtime_ns))
        except OSError as exc:
            raise KinectError(f"cannot rewrite the header: {exc.strerror or exc}",
                              path=path) from None


def _open_to_read(path: str):
    """The take's file, open to read: a regular file only (:func:`convert.fileio.open_input`)."""
    try:
        return open_input(path)
    except ConvertError as exc:
        raise KinectError(exc.message, path=path) from None


def _read_header(path: str, f, size: int) -> tuple[dict, int]:
    """The JSON header and the data offset, after checking magic, version and CRC."""
    def fail(offset, message):
        return KinectError(message, path=path, where=f"offset {offset}")

    if size == 0:
        raise fail(0, "empty file, not a take")
    prefix = f.read(_PREFIX.size)
    if not prefix.startswith(MAGIC):
        if MAGIC.startswith(prefix):
            raise fail(len(prefix), "file ends inside the header")
        if prefix.startswith(MAGIC[:5]):
            raise fail(5, "not a take: its line endings were converted (copied as text?)")
        raise fail(0, "not a take file")
    if len(prefix) < _PREFIX.size:
        raise fail(len(prefix), "file ends inside the header")
    _, version, json_size = _PREFIX.unpack(prefix)
    if version != VERSION:
        raise fail(8, f"take format version {version} is not supported (this dancecap "
                      f"reads version {VERSION})")
    if json_size > _MAX_HEADER_JSON:
        raise fail(10, f"header length {json_size} is implausible")
    end = _PREFIX.size + json_size + _CRC.size
    data_offset = end + -end % HEADER_ALIGN
    if size < data_offset:
        raise fail(size, f"file ends inside the header ({data_offset} bytes)")
    blob = f.read(json_size + _CRC.size)
    if len(blob) < json_size + _CRC.size:
        raise fail(_PREFIX.size + len(blob), "file ends inside the header")
    text, (crc,) = blob[:json_size], _CRC.unpack(blob[json_size:])
    if zlib.crc32(text, zlib.crc32(prefix)) != crc:
        raise fail(_PREFIX.size + json_size, "header checksum mismatch")
    try:
        header = json.loads(text.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise fail(_PREFIX.size + exc.start, "header is not UTF-8") from None
    except json.JSONDecodeError as exc:
        at = len(exc.doc[:exc.pos].encode("utf-8"))
        raise fail(_PREFIX.size + at, f"header is not JSON: {exc.msg}") from None
    except RecursionError:
        raise fail(_PREFIX.size, "header JSON is nested too deeply") from None
    return header, data_offset


def _check_header(path: str, header) -> tuple[JointSet, np.dtype]:
    """Check the JSON header's fields; returns its joint set and record dtype."""
    def fail(message):
        return KinectError(f"header: {message}", path=path, where=f"offset {_PREFIX.size}")

    def get(key, kinds, ok=lambda v: True):
        value = header.get(key)
        try:
            # bool is an int to Python, never to the header.
            good = isinstance(value, kinds) and not isinstance(value, bool) and ok(value)
        except (KeyError, TypeError, ValueError, OverflowError):
            good = False
        if not good:
            raise fail(f"bad or missing {key!r}: {repr(value):.60}")
        return value

    if not isinstance(header, dict):
        raise fail("not a JSON object")
    get("format", str, lambda v: v == "ktake")
    get("version", int, lambda v: v == VERSION)
    description = get("joint_set", dict, lambda v: len(v["names"]) <= MAX_JOINTS)
    try:
        joint_set = JointSet.from_json(description)
    except ConvertError as exc:
        raise fail(exc.message) from None
    except (TypeError, ValueError, OverflowError):
        raise fail("bad joint set description") from None
    max_bodies = get("max_bodies", int, lambda v: 1 <= v <= MAX_BODIES)
    arrays = get("arrays", dict, lambda v: all(isinstance(v.get(k), bool)
                                              for k in _OPTIONAL_ARRAYS))
    get("gravity", (list, type(None)), lambda v: v is None or (
        len(v) == 3 and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)))
    get("fps_nominal", (int, float), lambda v: limits.fps_problem(v) is None)
    names = get("frame_values", list, lambda v: all(isinstance(x, str) for x in v)
                and len(set(v)) == len(v))
    get("meta", dict)
    dtype = record_dtype(len(joint_set), max_bodies, n_values=len(names),
                         **{k: arrays[k] for k in _OPTIONAL_ARRAYS})
    if header.get("layout") != _layout_json(dtype) or header.get("record_size") != dtype.itemsize:
        raise fail("the record layout does not match the one this dancecap writes")
    return joint_set, dtype

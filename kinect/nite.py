"""Live skeletons from OpenNI2 + NiTE2 as a frame source.

NiTE2's user tracker segments people in the depth image, calibrates a
skeleton for each user it is asked to track and reports per frame, per user,
the 15 joints of :data:`convert.skeleton.NITE2` (in ``nite::JointType``
order, so no reordering) with a position in millimetres, an orientation
quaternion and a confidence for each.  :class:`NiteSource` turns those into
:class:`convert.motion.Frame` objects; :class:`OpenNIBackend` reaches the
libraries through the ``openni`` package (``openni.openni2``,
``openni.nite2``), imported only when a sensor is opened.

Coordinates.  NiTE2 joints are in OpenNI2 "real world" coordinates of the
depth stream NiTE reads: X grows with the depth image column, Y up, Z the
depth (OpenNI2's ``CoordinateConverter::convertDepthToWorld``:
``x = (u / width - 0.5) * z * tan(hfov / 2) * 2``, ``y = (0.5 - v / height) *
z * ...``).  OpenNI2 streams are mirrored by default, so the image column,
and X, grow to the sensor's left, which is the user's right as PrimeSense's
NITE notes put it ("+X points to the right of the [user facing the sensor],
+Y points up, +Z points in the direction of increasing depth", a right-handed
frame).  That is dancecap's camera space (X to the sensor's left, Y up, Z
away), so :data:`NITE_TO_CAMERA` is the identity and only millimetres become
metres.  Were NiTE's stream not mirrored, X would point the other way and
the matrix would be ``diag(-1, 1, 1)``: :func:`nite_to_camera` converts
positions with ``p' = M p`` and orientations with ``R' = M R M^T``, which is
a proper rotation for a mirror ``M`` too (``det M = -1`` twice), so that
change alone would stay consistent.  To be confirmed on a real Kinect: a
dancer raising the right hand towards the sensor's left must get positive X.

Confidence to state: ``>= 0.5`` TRACKED, ``> 0`` INFERRED, ``0`` NOT_TRACKED
with a NaN position.  An orientation with confidence 0 (or a zero
quaternion) is NaN.  The floor is NiTE's floor plane (a point and a unit
normal) as ``(A, B, C, D)`` in metres, NaN while its confidence is 0.

Users.  A user whose state has the NEW bit gets ``start_skeleton_tracking``
once.  A user takes a body slot, the lowest free one, when its skeleton
starts calibrating or is tracked, keeps it while NiTE reports it (through
calibration again after a loss of tracking) and frees it on the LOST bit or
when it is no longer listed; the slot is free for others from the next
frame.  ``body_ids`` holds NiTE user ids (0 = empty slot).  A calibrating
user's slot has its id and no joints; only a TRACKED skeleton gives joints.
Users beyond ``max_bodies`` are ignored and counted once each in
:attr:`NiteSource.users_ignored`.

The user state bits are NiteCTypes.h's (VISIBLE 1, NEW 2, LOST 4): openni
2.3.0's ``NiteUserState.NITE_USER_STATE_NEW`` is 3, and its
``UserData.is_visible()`` compares with ``==`` (and
``UserTracker.is_tracking()`` returns None), so neither is used here.

Timing.  ``time_s`` is the NiTE timestamp (microseconds) relative to the
first frame of the run; ``index`` is NiTE's frame index.  After a reconnect
(or a device clock that jumps back) the new timestamps are re-anchored so
that the first new frame comes the wall-clock gap after the last old one:
times never decrease, which a take requires.  Frame indices restart with
the device.

Images.  Besides skeletons the source delivers the sensor's depth image
(the very depth frame NiTE tracked, so its timestamp is the skeleton
frame's, with NiTE's user map turned into body slots: 0 nobody, k the
dancer in slot k - 1) and, where the device has one, its colour image, as
:class:`kinect.images.ImageFrame`.  Both are on the skeleton clock: the
device timestamp plus the same offset as the skeleton frames.  A colour
frame is taken only if one is ready when NiTE's frame has been read, so
images never hold up skeletons, and a full image consumer costs a counted
image, never a skeleton frame.  The Kinect v1 gives both at 640x480 and
30 fps: :class:`OpenNIBackend` asks for that mode (the depth stream it
opens for it shares the sensor with NiTE's, so NiTE tracks at 640x480 too,
to be confirmed on a real Kinect).  :meth:`NiteSource.camera` is the
stream's own field of view and mirroring once a sensor is open, and the
Kinect v1's (:data:`KINECT_V1_CAMERAS`) before.  Colour is not registered
to depth: the colour camera sits about 2.5 cm beside the depth camera, so
joints drawn on it are off by that parallax (a few pixels at 2 m).
"""

from __future__ import annotations

import ctypes
import functools
import logging
import os
import threading
import time
from dataclasses import dataclass
from typing import Callable, Protocol

import numpy as np

from convert import limits
from convert.motion import INFERRED, NOT_TRACKED, TRACKED, Frame
from convert.rotations import matrix_to_quat, quat_to_matrix
from convert.skeleton import NITE2, JointSet
from kinect.errors import KinectError
from kinect.images import COLOR, DEPTH, CameraModel, ImageFrame
from kinect.source import FrameSource, SourceState, WaitUntil

log = logging.getLogger(__name__)

# NiTE's real-world axes to dancecap camera axes (see the module docstring).
NITE_TO_CAMERA = np.eye(3)
MM_TO_M = 1e-3

# NiteCTypes.h NiteUserState bits.
USER_STATE_VISIBLE = 1
USER_STATE_NEW = 2
USER_STATE_LOST = 4
# NiteCTypes.h NiteSkeletonState values used here.
SKELETON_CALIBRATING = 1
SKELETON_TRACKED = 2

TRACKED_CONFIDENCE = 0.5
FPS = 30.0
# How long one read may block, so that stop() returns within 200 ms.
_READ_TIMEOUT_S = 0.1
# The Kinect v1's streams as OpenNI2's PS1080 driver reports them (mirrored
# by default): what a NiteSource tells before its sensor is open.
KINECT_V1_FOV_RAD = (1.0225999, 0.79661566)
KINECT_V1_CAMERAS = {kind: CameraModel(640, 480, *KINECT_V1_FOV_RAD, mirrored=True)
                     for kind in (DEPTH, COLOR)}
IMAGE_WIDTH, IMAGE_HEIGHT = 640, 480


class SensorUnavailable(KinectError):
    """No sensor to open now (none plugged in, or it went away); retrying may succeed."""


class NiteFrame(Protocol):
    """What a tracker's ``read_frame`` returns: an ``openni.nite2.UserTrackerFrame``.

    ``users`` are ``openni.nite2.UserData`` (``id``, ``state``, ``skeleton``
    with ``state`` and 15 ``joints``); ``timestamp`` in microseconds;
    ``frameIndex``; ``floor`` (``point`` in mm, unit ``normal``) and
    ``floorConfidence``.  ``close()`` releases NiTE's buffer.
    """

    users: list
    timestamp: int
    frameIndex: int
    floorConfidence: float

    def close(self) -> None: ...


@dataclass(frozen=True)
class SensorImage:
    """An image as a tracker hands it over: the device's frame index and timestamp
    (microseconds), the pixels (copied; as :class:`kinect.images.ImageFrame`) and,
    for depth, NiTE's user id per pixel ((H, W) int16, 0 = nobody) or None."""

    kind: str
    index: int
    timestamp_us: int
    pixels: np.ndarray
    user_ids: np.ndarray | None = None


class NiteTracker(Protocol):
    """An open sensor with a running user tracker; used by the source thread only.

    ``cameras`` are the image streams it delivers, by kind (empty: none).
    """

    device_meta: dict
    cameras: dict[str, CameraModel]

    def images(self, nite_frame: NiteFrame) -> list[SensorImage]:
        """The depth image of ``nite_frame`` and any colour image ready now, copied
        (``nite_frame`` is closed afterwards); never waits."""

    def read_frame(self, timeout_s: float) -> NiteFrame | None:
        """The next frame, or None if none came within ``timeout_s`` seconds."""

    def start_skeleton_tracking(self, user_id: int) -> None: ...

    def close(self) -> None: ...


class NiteBackend(Protocol):
    """Opens sensors; ``cameras`` are the image streams expected before one is open."""

    cameras: dict[str, CameraModel]

    def open(self) -> NiteTracker:
        """Open the sensor and start the user tracker.

        Raises :class:`SensorUnavailable` when there is no sensor (the source
        retries) and :class:`KinectError` when the runtime is missing (the
        source fails).
        """


class NiteSource(FrameSource):
    """Skeletons of up to ``max_bodies`` dancers from a sensor through NiTE2.

    Without ``backend``, :class:`OpenNIBackend` with ``openni_dir`` (the
    folder holding ``libOpenNI2.so``), ``nite_dir`` (holding ``libNiTE2.so``)
    and ``device_uri`` (None: any sensor).  A missing runtime makes the run
    FAILED with the reason.  With no sensor, or when the sensor fails or
    delivers nothing for ``stall_timeout_s`` (unplugged), the state becomes
    DISCONNECTED with the reason, the handles are closed and opening is
    retried every ``reconnect_interval_s`` until stopped; once the sensor is
    back the state is RUNNING again.  Consumers get no frames meanwhile, so a
    recording keeps everything before and after the gap.  NiTE restarts its
    user ids with the tracker, so the id-to-slot map starts empty after a
    reconnect.

    A sensor does not wait (``live``): a full consumer drops and is counted
    (see :mod:`kinect.source`).  ``clock`` and ``wait_until`` time the stall
    timeout and the reconnect interval (as for
    :class:`kinect.source.FrameSource`); each read blocks at most
    :data:`_READ_TIMEOUT_S` of real time, so stop() is never held up longer.
    """

    def __init__(self, *, openni_dir: str | os.PathLike | None = None,
                 nite_dir: str | os.PathLike | None = None, device_uri: str | None = None,
                 max_bodies: int = 2, backend: NiteBackend | None = None,
                 reconnect_interval_s: float = 1.0, stall_timeout_s: float = 2.0,
                 clock: Callable[[], float] = time.perf_counter,
                 wait_until: WaitUntil | None = None, name: str | None = None,
                 gravity_reader: Callable[[], np.ndarray] | None = None):
        super().__init__(name=name or "NiteSource", clock=clock, wait_until=wait_until)
        self._gravity_reader = gravity_reader
        if max_bodies < 1:
            raise ValueError(f"max_bodies must be at least 1, got {max_bodies}")
        self._backend = backend or OpenNIBackend(openni_dir=openni_dir, nite_dir=nite_dir,
                                                 device_uri=device_uri)
        self._max_bodies = max_bodies
        self._reconnect_interval_s = reconnect_interval_s
        self._stall_timeout_s = stall_timeout_s
        self._counts_lock = threading.Lock()
        self._missed = 0
        self._ignored = 0
        self._device_meta: dict = {}
        self._cameras: dict[str, CameraModel] = dict(self._backend.cameras)
        # Per connection (reset by _connect), used by the source thread only.
        self._slot_of: dict[int, int] = {}
        self._tracking_started: set[int] = set()
        self._refused: set[int] = set()
        self._last_index: int | None = None
        self._last_timestamp_us: int | None = None
        # Per run (reset by _run).
        self._time_offset_s = 0.0
        self._last_time_s: float | None = None
        self._last_frame_clock = 0.0

    # -- FrameSource ------------------------------------------------------------------

    @property
    def joint_set(self) -> JointSet:
        return NITE2

    @property
    def meta(self) -> dict:
        return {"sensor": "openni2", "tracker": "NiTE2", **self._device_meta}

    @property
    def max_bodies(self) -> int:
        return self._max_bodies

    @property
    def fps_nominal(self) -> float:
        return FPS

    @property
    def image_kinds(self) -> tuple[str, ...]:
        with self._counts_lock:
            return tuple(self._cameras)

    def camera(self, kind: str) -> CameraModel:
        """The ``kind`` stream's camera: the open sensor's, else the one expected."""
        with self._counts_lock:
            camera = self._cameras.get(kind)
        return camera if camera is not None else super().camera(kind)

    @property
    def gravity(self) -> np.ndarray | None:
        """The sensor's gravity vector now, (3,) float32 in g, or None.

        Read afresh each time (the recorder asks at the start of every take)
        from the Kinect's accelerometer when a reader was given; a USB failure
        is logged and gives None, so it never stops a recording.
        """
        if self._gravity_reader is None:
            return None
        try:
            return np.asarray(self._gravity_reader(), dtype=np.float32)
        except KinectError as exc:
            log.warning("gravity not recorded: %s", exc)
            return None

    # -- counters (any thread; they restart with each run) ------------------------------

    @property
    def frames_missed(self) -> int:
        """Frames the device numbered but the source never read (gaps in ``frameIndex``)."""
        with self._counts_lock:
            return self._missed

    @property
    def users_ignored(self) -> int:
        """Users who wanted a body slot while all ``max_bodies`` were taken, each counted once."""
        with self._counts_lock:
            return self._ignored

    # -- the source thread -----------------------------------------------------------------

    def _run(self) -> None:
        with self._counts_lock:
            self._missed = self._ignored = 0
        self._last_time_s = None
        while not self._stopping:
            tracker = self._connect()
            if tracker is None:
                return
            try:
                reason = self._capture(tracker)
            finally:
                _close_quietly(tracker)
            if reason is not None:
                self._set_state(SourceState.DISCONNECTED, reason)
                self._wait(self._reconnect_interval_s)

    def _connect(self) -> NiteTracker | None:
        """Open the sensor, retrying while it is unavailable; None once stopping."""
        while not self._stopping:
            try:
                tracker = self._backend.open()
            except SensorUnavailable as exc:
                self._set_state(SourceState.DISCONNECTED, str(exc))
                self._wait(self._reconnect_interval_s)
                continue
            self._device_meta = dict(tracker.device_meta)
            with self._counts_lock:
                self._cameras = dict(tracker.cameras) or self._cameras
            self._slot_of.clear()
            self._tracking_started.clear()
            self._refused.clear()
            self._last_index = self._last_timestamp_us = None
            self._set_state(SourceState.RUNNING)
            return tracker
        return None

    def _capture(self, tracker: NiteTracker) -> str | None:
        """Deliver frames until stopping (returns None) or the sensor fails (returns why)."""
        period_s = 1.0 / FPS
        last_seen = self._clock()
        while not self._stopping:
            try:
                nite_frame = tracker.read_frame(_READ_TIMEOUT_S)
            except Exception as exc:  # noqa: BLE001 - any device error means the sensor is gone
                return f"sensor lost: {type(exc).__name__}: {exc}"
            now = self._clock()
            if nite_frame is None:
                if now - last_seen > self._stall_timeout_s:
                    return f"sensor lost: no frames for {self._stall_timeout_s:g} s"
                continue
            try:
                frame, new_users = self._convert(nite_frame, now)
                try:
                    images = tracker.images(nite_frame)
                except Exception as exc:  # noqa: BLE001 - as for read_frame
                    return f"sensor lost: {type(exc).__name__}: {exc}"
            finally:
                nite_frame.close()
            for user_id in new_users:
                try:
                    tracker.start_skeleton_tracking(user_id)
                except Exception as exc:  # noqa: BLE001 - as for read_frame
                    return f"sensor lost: {type(exc).__name__}: {exc}"
            gap = 1 if self._last_index is None else max(frame.index - self._last_index, 1)
            due = None if self._last_index is None else self._last_frame_clock + gap * period_s
            with self._counts_lock:
                self._missed += gap - 1
            self._last_index = frame.index
            self._last_frame_clock = last_seen = now
            self._deliver(frame, due)
            for image in images:
                self._deliver_image(self._image_frame(image, frame.body_ids))
        return None

    def _image_frame(self, image: SensorImage, body_ids: np.ndarray) -> ImageFrame:
        """``image`` on the skeleton clock, its user ids turned into body slots + 1."""
        user_map = None
        if image.user_ids is not None:
            ids = np.clip(image.user_ids, 0, None)
            slot_of_id = np.zeros(max(int(ids.max(initial=0)), int(body_ids.max(initial=0))) + 1,
                                  dtype=np.uint8)
            slots = np.flatnonzero(body_ids)
            slot_of_id[body_ids[slots].astype(np.intp)] = slots + 1
            slot_of_id[0] = 0
            user_map = _read_only(slot_of_id[ids])
        return ImageFrame(kind=image.kind, time_s=image.timestamp_us * 1e-6 + self._time_offset_s,
                          index=image.index, pixels=_read_only(image.pixels), user_map=user_map)

    def _convert(self, nite_frame: NiteFrame, now: float) -> tuple[Frame, list[int]]:
        """Copy one NiTE frame into a :class:`Frame`; also returns the users to start tracking."""
        b, j = self._max_bodies, len(NITE2)
        p_mm = np.full((b, j, 3), np.nan)
        conf = np.zeros((b, j))
        q_nite = np.full((b, j, 4), np.nan)
        q_conf = np.zeros((b, j))
        body_ids = np.zeros(b, dtype=np.uint64)
        new_users, listed, lost = [], set(), set()
        for user in nite_frame.users:
            user_id, state, skeleton = int(user.id), int(user.state), user.skeleton
            listed.add(user_id)
            if state & USER_STATE_NEW and user_id not in self._tracking_started:
                self._tracking_started.add(user_id)
                new_users.append(user_id)
            if state & USER_STATE_LOST:
                lost.add(user_id)
                continue
            slot = self._slot_for(user_id, int(skeleton.state))
            if slot is None:
                continue
            body_ids[slot] = user_id
            if int(skeleton.state) == SKELETON_TRACKED:
                for k, joint in enumerate(skeleton.joints):
                    pos, rot = joint.position, joint.orientation
                    p_mm[slot, k] = pos.x, pos.y, pos.z
                    conf[slot, k] = joint.positionConfidence
                    q_nite[slot, k] = rot.x, rot.y, rot.z, rot.w
                    q_conf[slot, k] = joint.orientationConfidence
        for user_id in [u for u in self._slot_of if u in lost or u not in listed]:
            del self._slot_of[user_id]
        states = np.where(conf >= TRACKED_CONFIDENCE, TRACKED,
                          np.where(conf > 0, INFERRED, NOT_TRACKED)).astype(np.int8)
        p_mm[states == NOT_TRACKED] = np.nan
        q_nite[q_conf <= 0] = np.nan
        positions_m, orientations = nite_to_camera(p_mm, q_nite)
        floor = nite_floor_plane(nite_frame.floor, float(nite_frame.floorConfidence))
        frame = Frame(index=int(nite_frame.frameIndex),
                      time_s=self._time_s(int(nite_frame.timestamp), now),
                      positions_m=_read_only(positions_m.astype(np.float32)),
                      states=_read_only(states), body_ids=_read_only(body_ids),
                      orientations_abs=_read_only(orientations.astype(np.float32)),
                      floor_plane=_read_only(floor.astype(np.float32)))
        return frame, new_users

    def _slot_for(self, user_id: int, skeleton_state: int) -> int | None:
        """The user's body slot, taking the lowest free one once its skeleton is under way."""
        slot = self._slot_of.get(user_id)
        if slot is not None or skeleton_state not in (SKELETON_CALIBRATING, SKELETON_TRACKED):
            return slot
        free = sorted(set(range(self._max_bodies)) - set(self._slot_of.values()))
        if not free:
            if user_id not in self._refused:
                self._refused.add(user_id)
                with self._counts_lock:
                    self._ignored += 1
            return None
        self._slot_of[user_id] = free[0]
        return free[0]

    def _time_s(self, timestamp_us: int, now: float) -> float:
        """Seconds since the run's first frame, re-anchored as the module docstring says."""
        if self._last_time_s is None:
            self._time_offset_s = -timestamp_us * 1e-6
        elif self._last_timestamp_us is None or timestamp_us <= self._last_timestamp_us:
            gap_s = max(now - self._last_frame_clock, 1.0 / FPS)
            self._time_offset_s = self._last_time_s + gap_s - timestamp_us * 1e-6
        self._last_timestamp_us = timestamp_us
        self._last_time_s = timestamp_us * 1e-6 + self._time_offset_s
        return self._last_time_s


def nite_to_camera(p_mm: np.ndarray, Q_nite: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """NiTE positions (..., 3) mm and xyzw orientations (..., 4) to camera space.

    Returns positions in metres, ``M p``, and orientations ``M R M^T`` with
    ``M`` = :data:`NITE_TO_CAMERA`; NaN stays NaN.  A quaternion that is not
    finite or has no length (NiTE's "no orientation") becomes NaN.
    """
    M = NITE_TO_CAMERA
    positions_m = np.asarray(p_mm, dtype=np.float64) @ M.T * MM_TO_M
    Q = np.asarray(Q_nite, dtype=np.float64)
    norm = np.linalg.norm(Q, axis=-1)
    valid = np.isfinite(norm) & (norm > 0.5)
    out = np.full(Q.shape, np.nan)
    if valid.any():
        R = quat_to_matrix(Q[valid] / norm[valid][:, None])
        out[valid] = matrix_to_quat(M @ R @ M.T)
    return positions_m, out


def nite_floor_plane(floor, confidence: float) -> np.ndarray:
    """(4,) ``(A, B, C, D)``, ``A x + B y + C z + D = 0`` in camera space metres,
    from a NiTE plane (``point`` mm, unit ``normal``); NaN when ``confidence`` is 0 or
    the plane is none (:func:`convert.limits.bad_floor_plane`)."""
    if not confidence > 0:
        return np.full(4, np.nan)
    point_m = NITE_TO_CAMERA @ [floor.point.x, floor.point.y, floor.point.z] * MM_TO_M
    normal = NITE_TO_CAMERA @ [floor.normal.x, floor.normal.y, floor.normal.z]
    with np.errstate(all="ignore"):
        normal = normal / np.linalg.norm(normal)
        plane = np.append(normal, -normal @ point_m)
    # A plane the take could not keep (a zero normal, a point kilometres away) is no floor.
    return np.full(4, np.nan) if limits.bad_floor_plane(plane[None]) else plane


def _read_only(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


def _close_quietly(tracker: NiteTracker) -> None:
    # A sensor that was pulled out may fail to close; the handles are gone either way.
    try:
        tracker.close()
    except Exception:  # noqa: BLE001 - logged, and nothing else can be done
        log.warning("closing the NiTE tracker failed", exc_info=True)


# -- the real libraries -----------------------------------------------------------------------

class OpenNIBackend:
    """Opens a sensor through OpenNI2 and starts NiTE2's user tracker on it.

    ``openni_dir`` is the folder holding ``libOpenNI2.so`` (default:
    $OPENNI2_REDIST64, then /usr/lib/<arch>-linux-gnu, where Debian's
    libopenni2 puts it); ``nite_dir`` the one holding ``libNiTE2.so`` and its
    ``NiTE2`` data folder (default: $NITE2_REDIST64).  ``device_uri`` picks a
    sensor (None: the first one).  Both libraries are process-wide: they are
    initialised once and shut down at exit by the ``openni`` package.
    """

    cameras = KINECT_V1_CAMERAS

    def __init__(self, *, openni_dir: str | os.PathLike | None = None,
                 nite_dir: str | os.PathLike | None = None, device_uri: str | None = None):
        # The same search as `dancecap devices` (kinect.discovery), so the two agree.
        from kinect.discovery import NITE_ENV, OPENNI_ENV, runtime_folders

        self.openni_dirs = ([os.fspath(openni_dir)] if openni_dir is not None
                            else runtime_folders(OPENNI_ENV))
        self.nite_dirs = [os.fspath(nite_dir)] if nite_dir is not None else runtime_folders(NITE_ENV)
        self.device_uri = device_uri

    def open(self) -> "_OpenNITracker":
        try:
            from openni import nite2, openni2
            from openni.utils import InitializationError
        except ImportError as exc:
            raise KinectError(f"the openni package is not installed ({exc})") from None
        # Runtimes before the sensor: a missing one is reported even with no sensor plugged in.
        try:
            openni2.initialize(self.openni_dirs)
        except InitializationError:
            raise KinectError("OpenNI2 runtime not found: install libopenni2-0 or set "
                              f"OPENNI2_REDIST64 (looked for libOpenNI2.so in "
                              f"{', '.join(self.openni_dirs)})") from None
        try:
            nite2.initialize(self.nite_dirs)
        except InitializationError:
            raise KinectError("NiTE2 runtime not found: set NITE2_REDIST64 to the folder holding "
                              "libNiTE2.so and its NiTE2 data folder (looked in "
                              f"{', '.join(self.nite_dirs)})") from None
        uri = None if self.device_uri is None else self.device_uri.encode()
        if not openni2.Device.enumerate_uris() and uri is None:
            raise SensorUnavailable("no depth sensor found: is the Kinect plugged in and powered?")
        try:
            device = openni2.Device(uri)
        except Exception as exc:  # noqa: BLE001 - OpenNIError, or the sensor went away meanwhile
            which = "depth sensor" if uri is None else f"depth sensor {self.device_uri}"
            raise SensorUnavailable(f"{which} could not be opened: {exc}") from None
        try:
            return _OpenNITracker(openni2, nite2, device)
        except Exception as exc:  # noqa: BLE001 - NiteError from a sensor NiTE cannot use
            device.close()
            raise SensorUnavailable(f"NiTE2 user tracker could not start: {exc}") from None


class _OpenNITracker:
    """A device, its depth and colour streams and its user tracker; frames are
    awaited on NiTE's ready callback."""

    def __init__(self, openni2, nite2, device):
        info = device.get_device_info()
        self.device_meta = {"device": info.name.decode(errors="replace"),
                            "vendor": info.vendor.decode(errors="replace"),
                            "device_uri": info.uri.decode(errors="replace")}
        self._openni2 = openni2
        self._device = device
        formats = openni2.c_api.OniPixelFormat
        # Opened before NiTE's own depth stream: the two share the sensor, and its mode.
        self._depth = _open_stream(device, openni2.SENSOR_DEPTH, formats.ONI_PIXEL_FORMAT_DEPTH_1_MM)
        self._color = None
        self.cameras = {DEPTH: _stream_camera(self._depth)}
        if device.has_sensor(openni2.SENSOR_COLOR):
            self._color = _open_stream(device, openni2.SENSOR_COLOR, formats.ONI_PIXEL_FORMAT_RGB888)
            self.cameras[COLOR] = _stream_camera(self._color)
        self._tracker = nite2.UserTracker(device)
        self._ready = threading.Event()
        ready = self._ready

        class Listener(nite2.UserTrackerListener):
            def on_ready_for_next_frame(self):
                ready.set()  # called on NiTE's thread

        self._listener = Listener(self._tracker)

    def read_frame(self, timeout_s: float):
        if not self._ready.wait(timeout_s):
            return None
        self._ready.clear()
        return self._tracker.read_frame()

    def start_skeleton_tracking(self, user_id: int) -> None:
        self._tracker.start_skeleton_tracking(user_id)

    def images(self, nite_frame) -> list[SensorImage]:
        found = []
        depth = nite_frame.pDepthFrame
        if depth:
            # NiTE owns this frame (no reference of ours to release): copy it now.
            found.append(SensorImage(DEPTH, int(depth[0].frameIndex), int(depth[0].timestamp),
                                     _copy_pixels(depth[0], np.uint16, ()),
                                     _copy_user_map(nite_frame.userMap)))
        if self._color is not None and self._openni2.wait_for_any_stream([self._color], timeout=0):
            frame = self._color.read_frame()
            try:
                found.append(SensorImage(COLOR, int(frame.frameIndex), int(frame.timestamp),
                                         _copy_pixels(frame, np.uint8, (3,))))
            finally:
                frame.close()
        return found

    def close(self) -> None:
        try:
            self._listener.close()
            self._tracker.close()
        finally:
            try:
                for stream in (self._color, self._depth):
                    if stream is not None:
                        stream.stop()
                        stream.close()
            finally:
                self._device.close()


def _open_stream(device, sensor, pixel_format):
    """A started stream of ``sensor`` in the Kinect v1's 640x480 at 30 fps where it has that
    mode (a recording, ``.oni``, keeps the mode it was recorded in)."""
    stream = device.create_stream(sensor)
    wanted = (IMAGE_WIDTH, IMAGE_HEIGHT, int(FPS), pixel_format)

    def key(mode):
        return mode.resolutionX, mode.resolutionY, mode.fps, mode.pixelFormat

    if not device.is_file() and key(stream.get_video_mode()) != wanted:
        for mode in stream.get_sensor_info().videoModes:
            if key(mode) == wanted:
                stream.set_video_mode(mode)
                break
    stream.start()
    return stream


def _stream_camera(stream) -> CameraModel:
    """The stream's camera from its video mode, its field of view and its mirroring."""
    mode = stream.get_video_mode()
    try:
        fov = (float(stream.get_horizontal_fov()), float(stream.get_vertical_fov()))
    except Exception:  # noqa: BLE001 - OpenNIError: a device that does not say (Dummy)
        fov = KINECT_V1_FOV_RAD
    try:
        mirrored = bool(stream.get_mirroring_enabled())
    except Exception:  # noqa: BLE001 - as above; OpenNI2's default is mirrored
        mirrored = True
    return CameraModel(int(mode.resolutionX), int(mode.resolutionY), *fov, mirrored=mirrored)


def _copy_pixels(frame, dtype, channels: tuple[int, ...]) -> np.ndarray:
    """A copy of an OpenNI2 frame's pixels (``frame``: an OniFrame or VideoFrame),
    (H, W, *channels), honouring the row stride."""
    row_items = frame.stride // np.dtype(dtype).itemsize
    buffer = (ctypes.c_uint8 * (frame.stride * frame.height)).from_address(frame.data)
    rows = np.frombuffer(buffer, dtype=dtype).reshape(frame.height, row_items)
    width_items = frame.width * (channels[0] if channels else 1)
    return rows[:, :width_items].reshape(frame.height, frame.width, *channels).copy()


def _copy_user_map(user_map) -> np.ndarray | None:
    """A copy of NiTE's user map ((H, W) int16 user ids), or None when it has no pixels."""
    if not user_map.pixels or user_map.width <= 0:
        return None
    row_items = user_map.stride // 2
    buffer = (ctypes.c_int16 * (row_items * user_map.height)).from_address(
        ctypes.addressof(user_map.pixels.contents))
    ids = np.frombuffer(buffer, dtype=np.int16).reshape(user_map.height, row_items)
    return ids[:, :user_map.width].copy()


def open_device_source(*, openni_dir=None, nite_dir=None, report=None) -> NiteSource:
    """A NiteSource for the Kinect plugged in, or a KinectError saying what is missing.

    Checks with :func:`kinect.discovery.discover` first (or the ``report``
    given), so that a missing sensor or runtime is one actionable line rather
    than a source that fails once started.
    """
    from kinect.discovery import discover

    report = report or discover(openni_dirs=[openni_dir] if openni_dir else None,
                                nite_dirs=[nite_dir] if nite_dir else None)
    if report.fixes:
        raise KinectError(f"Kinect not ready: {report.fixes[0]}"
                          + (f" (and {len(report.fixes) - 1} more: see dancecap devices)"
                             if len(report.fixes) > 1 else ""))
    def folder(status):
        return os.path.dirname(status.path) if status.path else None

    motors = [k.motor for k in report.kinects if k.motor is not None]
    gravity_reader = None
    if motors:
        from kinect.usb import KinectMotor, read_gravity

        gravity_reader = functools.partial(read_gravity, KinectMotor(motors[0]))
    return NiteSource(openni_dir=openni_dir or folder(report.openni),
                      nite_dir=nite_dir or folder(report.nite), gravity_reader=gravity_reader)

"""NiteSource without hardware: a scripted sensor whose frames are the openni
package's own ctypes structures (NiteUserData, NiteSkeletonJoint, ...) wrapped
by its own ``nite2.UserTrackerFrame``, as the real tracker delivers them."""

from __future__ import annotations

import ctypes
import queue
import threading
import time

import numpy as np
import pytest

from convert import rotations
from convert.motion import INFERRED, NOT_TRACKED, TRACKED
from convert.skeleton import NITE2
from kinect import nite
from kinect.buffers import FrameQueue
from kinect.errors import KinectError
from kinect.images import COLOR, DEPTH, CameraModel
from kinect.nite import (USER_STATE_LOST, USER_STATE_NEW, USER_STATE_VISIBLE, NiteSource,
                         SensorUnavailable)
from kinect.recorder import Recorder
from kinect.source import SourceState
from kinect.take import open_take
from tests.fakeclock import FakeClock

openni_nite2 = pytest.importorskip("openni.nite2", reason="the openni package is not installed")
c_nite = pytest.importorskip("openni._nite2")

NEW = USER_STATE_NEW | USER_STATE_VISIBLE
SEEN = USER_STATE_VISIBLE
CALIBRATING = c_nite.NiteSkeletonState.NITE_SKELETON_CALIBRATING
TRACKING = c_nite.NiteSkeletonState.NITE_SKELETON_TRACKED
NONE = c_nite.NiteSkeletonState.NITE_SKELETON_NONE


@pytest.fixture(autouse=True)
def no_nite_runtime(monkeypatch):
    """UserTrackerFrame takes a reference on NiTE's buffer; our buffers are ours."""
    monkeypatch.setattr(c_nite, "niteUserTrackerFrameAddRef", lambda tracker, pframe: None)


# -- building frames from the package's structures -----------------------------------------

def joint_positions_mm(offset_mm=(0.0, 0.0, 0.0)) -> np.ndarray:
    """(15, 3) distinct positions in mm: joint k at (10 k, 1000 - 50 k, 2000 + k) + offset."""
    k = np.arange(len(NITE2), dtype=np.float64)
    return np.stack([10 * k, 1000 - 50 * k, 2000 + k], axis=1) + offset_mm


def user(user_id, state, skeleton_state, *, positions_mm=None, confidence=1.0,
         quaternion=(0.0, 0.0, 0.0, 1.0), orientation_confidence=1.0):
    u = c_nite.NiteUserData()
    u.id = user_id
    u.state = state
    u.skeleton.state = skeleton_state
    p = joint_positions_mm() if positions_mm is None else positions_mm
    conf = np.broadcast_to(confidence, (len(NITE2),))
    q_conf = np.broadcast_to(orientation_confidence, (len(NITE2),))
    for k in range(len(NITE2)):
        j = u.skeleton.joints[k]
        j.jointType = k
        j.position = c_nite.NitePoint3f(*p[k])
        j.positionConfidence = conf[k]
        j.orientation = c_nite.NiteQuaternion(*quaternion)
        j.orientationConfidence = q_conf[k]
    return u


_BUFFERS: list = []


def tracker_frame(users, index, *, timestamp_us=None, floor=None, floor_confidence=0.0):
    """An ``openni.nite2.UserTrackerFrame`` around a filled-in NiteUserTrackerFrame."""
    users_c = (c_nite.NiteUserData * max(len(users), 1))(*users)
    f = c_nite.NiteUserTrackerFrame()
    f.userCount = len(users)
    f.pUser = ctypes.cast(users_c, ctypes.POINTER(c_nite.NiteUserData))
    f.timestamp = 33_333 * index if timestamp_us is None else timestamp_us
    f.frameIndex = index
    f.floorConfidence = floor_confidence
    if floor is not None:
        point, normal = floor
        f.floor = c_nite.NitePlane(c_nite.NitePoint3f(*point), c_nite.NitePoint3f(*normal))
    pf = ctypes.pointer(f)
    # UserData views into these buffers: keep them until the tests end.
    _BUFFERS.append((users_c, pf))
    return openni_nite2.UserTrackerFrame(pf, None)


class ScriptedSensor:
    """A backend: each ``open`` pops the next entry of ``opens`` (an exception to
    raise, or None for success; success once the list is empty).  Trackers read
    from :attr:`frames`: a frame, or an exception to raise (the unplug).  Their
    images for NiTE frame index i are ``images[i]`` (a list of SensorImage, or an
    exception to raise); their cameras ``tracker_cameras``, the backend's ``cameras``."""

    def __init__(self, opens=(), *, cameras=None, tracker_cameras=None):
        self.opens = list(opens)
        self.cameras = dict(cameras or {})
        self.tracker_cameras = dict(tracker_cameras or {})
        self.images: dict = {}
        self.frames: queue.Queue = queue.Queue()
        self.open_count = 0
        self.started: list[int] = []
        self.closed = 0
        self.reading = threading.Event()
        self.read_timeouts: list[float] = []

    def open(self):
        self.open_count += 1
        if self.opens:
            failure = self.opens.pop(0)
            if failure is not None:
                raise failure
        return ScriptedTracker(self)


class ScriptedTracker:
    device_meta = {"device": "scripted"}

    def __init__(self, sensor: ScriptedSensor):
        self.sensor = sensor
        self.cameras = sensor.tracker_cameras

    def images(self, nite_frame):
        found = self.sensor.images.get(int(nite_frame.frameIndex), [])
        if isinstance(found, Exception):
            raise found
        return found

    def read_frame(self, timeout_s):
        self.sensor.read_timeouts.append(timeout_s)
        self.sensor.reading.set()
        try:
            item = self.sensor.frames.get(timeout=timeout_s)
        except queue.Empty:
            return None
        if isinstance(item, Exception):
            raise item
        return item

    def start_skeleton_tracking(self, user_id):
        self.sensor.started.append(user_id)

    def close(self):
        self.sensor.closed += 1


def wait_until(condition, timeout=20.0):
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.002)


def capture(frames, *, max_bodies=2, sensor=None, image_consumer=None, **kwargs):
    """Run a source over ``frames``; returns (delivered frames, source, sensor)."""
    sensor = sensor or ScriptedSensor()
    source = NiteSource(backend=sensor, max_bodies=max_bodies, **kwargs)
    q = FrameQueue(1000)
    source.add_consumer(q)
    if image_consumer is not None:
        source.add_image_consumer(image_consumer)
    source.start()
    try:
        for f in frames:
            sensor.frames.put(f)
        got = [q.get(timeout=2.0) for _ in frames]
    finally:
        assert source.stop()
    assert None not in got
    return got, source, sensor


# -- mapping ------------------------------------------------------------------------------

def test_known_skeleton_maps_to_metres_in_camera_axes():
    floor = ((0.0, -800.0, 2500.0), (0.0, 1.0, 0.0))
    [frame], source, _ = capture([tracker_frame([user(3, NEW, TRACKING)], 7, timestamp_us=5_000_000,
                                                floor=floor, floor_confidence=0.9)])
    assert frame.positions_m.dtype == np.float32 and frame.positions_m.shape == (2, 15, 3)
    # NiTE's axes already are dancecap's (mirrored OpenNI2 stream): mm -> m only.
    np.testing.assert_allclose(frame.positions_m[0], joint_positions_mm() / 1000, atol=1e-6)
    assert np.isnan(frame.positions_m[1]).all()
    assert (frame.states[0] == TRACKED).all() and (frame.states[1] == NOT_TRACKED).all()
    assert frame.body_ids.tolist() == [3, 0]
    assert frame.index == 7 and frame.time_s == 0.0
    # Floor 0.8 m below the sensor, normal up: y + 0.8 = 0.
    np.testing.assert_allclose(frame.floor_plane, [0, 1, 0, 0.8], atol=1e-6)
    assert not frame.positions_m.flags.writeable and not frame.floor_plane.flags.writeable
    assert source.joint_set is NITE2 and source.meta["device"] == "scripted"


def test_orientation_rotates_vectors_as_nite_does():
    # 90 degrees about Y in NiTE space: x -> -z.
    q = rotations.quat_from_axis_angle(np.array([0.0, 1.0, 0.0]), np.pi / 2)
    [frame], _, _ = capture([tracker_frame([user(1, NEW, TRACKING, quaternion=q)], 1)])
    v = np.array([1.0, 0.0, 0.0])
    rotated = rotations.quat_apply(frame.orientations_abs[0, 0].astype(np.float64), nite.NITE_TO_CAMERA @ v)
    np.testing.assert_allclose(rotated, nite.NITE_TO_CAMERA @ [0.0, 0.0, -1.0], atol=1e-6)
    assert np.isnan(frame.orientations_abs[1]).all()


def test_a_mirror_axis_change_keeps_orientations_consistent(monkeypatch):
    """Should NiTE's X ever need flipping, ``M R M`` keeps 'rotate, then map' equal to
    'map, then rotate' and the result a proper rotation."""
    M = np.diag([-1.0, 1.0, 1.0])
    monkeypatch.setattr(nite, "NITE_TO_CAMERA", M)
    Q = rotations.quat_from_axis_angle(rotations.normalize(np.array([1.0, 2.0, 3.0]))[0], 0.7)
    p_m, Q_cam = nite.nite_to_camera(np.array([100.0, 200.0, 3000.0]), Q)
    np.testing.assert_allclose(p_m, [-0.1, 0.2, 3.0])
    v = np.array([0.3, -0.5, 0.8])
    np.testing.assert_allclose(rotations.quat_apply(Q_cam, M @ v), M @ rotations.quat_apply(Q, v),
                               atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(Q_cam), 1.0)


def test_confidence_gives_the_joint_state():
    conf = np.zeros(15)
    conf[:5], conf[5:10] = 1.0, 0.25
    q_conf = np.ones(15)
    q_conf[[6, 7]] = 0.0
    [frame], _, _ = capture([tracker_frame([user(1, NEW, TRACKING, confidence=conf,
                                                 orientation_confidence=q_conf)], 1)])
    states = frame.states[0]
    assert (states[:5] == TRACKED).all() and (states[5:10] == INFERRED).all()
    assert (states[10:] == NOT_TRACKED).all()
    assert np.isfinite(frame.positions_m[0, :10]).all() and np.isnan(frame.positions_m[0, 10:]).all()
    # A NaN position keeps its (separately confident) orientation; confidence 0 gives NaN.
    assert np.isnan(frame.orientations_abs[0, [6, 7]]).all()
    assert np.isfinite(frame.orientations_abs[0, 10:]).all()


def test_zero_quaternion_and_unknown_floor_are_nan():
    [frame], _, _ = capture([tracker_frame([user(1, NEW, TRACKING, quaternion=(0, 0, 0, 0))], 1,
                                           floor=((0, -800, 2500), (0, 1, 0)), floor_confidence=0.0)])
    assert np.isnan(frame.orientations_abs).all()
    assert np.isnan(frame.floor_plane).all()


def test_tilted_floor_plane_in_metres():
    normal = np.array([0.0, np.cos(0.2), np.sin(0.2)])
    point_mm = np.array([100.0, -900.0, 3000.0])
    [frame], _, _ = capture([tracker_frame([], 1, floor=(point_mm, normal), floor_confidence=1.0)])
    A, B, C, D = frame.floor_plane.astype(np.float64)
    np.testing.assert_allclose([A, B, C], normal, atol=1e-6)
    assert abs(normal @ (point_mm / 1000) + D) < 1e-6


# -- users --------------------------------------------------------------------------------

def test_calibrating_user_holds_a_slot_without_joints():
    frames, _, sensor = capture([tracker_frame([user(4, NEW, CALIBRATING)], 1),
                                 tracker_frame([user(4, SEEN, TRACKING)], 2)])
    assert frames[0].body_ids.tolist() == [4, 0]
    assert (frames[0].states == NOT_TRACKED).all() and np.isnan(frames[0].positions_m).all()
    assert frames[1].body_ids.tolist() == [4, 0] and (frames[1].states[0] == TRACKED).all()


def test_new_user_starts_skeleton_tracking_once():
    _, _, sensor = capture([tracker_frame([user(2, NEW, NONE)], 1),
                            tracker_frame([user(2, NEW, CALIBRATING)], 2),
                            tracker_frame([user(2, SEEN, TRACKING)], 3)])
    assert sensor.started == [2]


def test_user_without_a_skeleton_takes_no_slot():
    [frame], _, sensor = capture([tracker_frame([user(9, NEW, NONE)], 1)])
    assert frame.body_ids.tolist() == [0, 0] and sensor.started == [9]


def test_lost_user_frees_the_slot_after_the_frame():
    frames, _, _ = capture([tracker_frame([user(1, NEW, TRACKING)], 1),
                            tracker_frame([user(1, USER_STATE_LOST, TRACKING), user(2, NEW, TRACKING)], 2),
                            tracker_frame([user(2, SEEN, TRACKING), user(3, NEW, TRACKING)], 3)])
    assert frames[0].body_ids.tolist() == [1, 0]
    # Lost: no joints from user 1; user 2 cannot take slot 0 in the frame that frees it.
    assert frames[1].body_ids.tolist() == [0, 2] and (frames[1].states[0] == NOT_TRACKED).all()
    assert frames[2].body_ids.tolist() == [3, 2]


def test_two_dancers_keep_their_slots():
    a, b = joint_positions_mm(), joint_positions_mm((500.0, 0.0, 0.0))
    frames, _, sensor = capture([
        tracker_frame([user(5, NEW, TRACKING, positions_mm=a), user(8, NEW, TRACKING, positions_mm=b)], 1),
        # NiTE may list them in another order: slots follow ids, not list positions.
        tracker_frame([user(8, SEEN, TRACKING, positions_mm=b), user(5, SEEN, TRACKING, positions_mm=a)], 2),
        # The first dancer leaves (no longer listed): the second keeps slot 1.
        tracker_frame([user(8, SEEN, TRACKING, positions_mm=b)], 3),
        tracker_frame([user(8, SEEN, TRACKING, positions_mm=b), user(11, NEW, CALIBRATING)], 4),
    ])
    assert [f.body_ids.tolist() for f in frames] == [[5, 8], [5, 8], [0, 8], [11, 8]]
    np.testing.assert_allclose(frames[1].positions_m[1], b / 1000, atol=1e-6)
    np.testing.assert_allclose(frames[1].positions_m[0], a / 1000, atol=1e-6)
    assert sensor.started == [5, 8, 11]


def test_users_beyond_the_slots_are_ignored_and_counted():
    crowd = [user(i, NEW, TRACKING) for i in (1, 2, 3, 4)]
    frames, source, _ = capture([tracker_frame(crowd, 1),
                                 tracker_frame([user(i, SEEN, TRACKING) for i in (1, 2, 3, 4)], 2)])
    assert frames[1].body_ids.tolist() == [1, 2]
    assert source.users_ignored == 2


# -- the capture thread ---------------------------------------------------------------------

def test_status_counters_and_missed_frames():
    frames, source, _ = capture([tracker_frame([], i) for i in (1, 2, 5, 6)])
    assert [f.index for f in frames] == [1, 2, 5, 6]
    np.testing.assert_allclose([f.time_s for f in frames], np.array([0, 1, 4, 5]) * 0.033333)
    assert source.status.frames_delivered == 4 and source.status.frames_dropped == 0
    assert source.frames_missed == 2
    assert source.status.state is SourceState.STOPPED


def test_full_consumer_counts_drops():
    sensor = ScriptedSensor()
    source = NiteSource(backend=sensor)
    small = FrameQueue(1)
    source.add_consumer(small)
    with source:
        for i in (1, 2, 3):
            sensor.frames.put(tracker_frame([], i))
        wait_until(lambda: source.status.frames_delivered == 3)
    assert source.status.frames_dropped == 2


def test_stop_is_never_held_up_longer_than_one_bounded_read():
    sensor = ScriptedSensor()
    source = NiteSource(backend=sensor)
    source.start()
    assert sensor.reading.wait(20.0)
    wait_until(lambda: source.status.state is SourceState.RUNNING)
    # The rule: no read blocks longer than 100 ms, and stop is seen between reads.
    assert source.stop(timeout=10.0)
    assert sensor.read_timeouts and max(sensor.read_timeouts) <= 0.1
    assert sensor.closed == 1


def test_no_sensor_is_disconnected_with_the_reason_and_retried_every_interval():
    clock = FakeClock()
    sensor = ScriptedSensor(opens=[SensorUnavailable("no depth sensor found")] * 1000)
    source = NiteSource(backend=sensor, reconnect_interval_s=5.0, clock=clock,
                        wait_until=clock.wait_until)
    states = []
    source.add_status_listener(states.append)
    with source:
        clock.wait_idle()
        assert sensor.open_count == 1
        assert source.status.state is SourceState.DISCONNECTED
        assert source.status.reason == "no depth sensor found"
        clock.advance(4.9)
        clock.wait_idle()
        assert sensor.open_count == 1
        clock.advance(0.1)
        clock.wait_idle()
        assert sensor.open_count == 2
        clock.skip_to_next()
        assert sensor.open_count == 3
    assert [s.state for s in states] == [SourceState.STARTING, SourceState.DISCONNECTED,
                                         SourceState.STOPPED]


def test_stop_ends_a_long_wait_before_reconnecting():
    sensor = ScriptedSensor(opens=[SensorUnavailable("no depth sensor found")] * 1000)
    source = NiteSource(backend=sensor, reconnect_interval_s=600.0)
    source.start()
    wait_until(lambda: source.status.state is SourceState.DISCONNECTED)
    assert source.stop(timeout=10.0)  # not the 10 minutes to the next try
    assert sensor.open_count == 1 and source.status.state is SourceState.STOPPED


def test_missing_runtime_fails_the_run():
    from kinect.errors import KinectError

    sensor = ScriptedSensor(opens=[KinectError("NiTE2 runtime not found: set NITE2_REDIST64")])
    source = NiteSource(backend=sensor)
    source.start()
    wait_until(lambda: not source.running)
    assert source.status.state is SourceState.FAILED
    assert source.status.reason.startswith("NiTE2 runtime not found")
    assert source.stop()


def test_silent_sensor_counts_as_unplugged_after_the_stall_timeout_on_its_clock():
    clock = FakeClock()
    sensor = ScriptedSensor()
    source = NiteSource(backend=sensor, stall_timeout_s=2.0, reconnect_interval_s=1.0,
                        clock=clock, wait_until=clock.wait_until)
    with source:
        sensor.frames.put(tracker_frame([], 1))
        wait_until(lambda: source.status.frames_delivered == 1)
        clock.advance(1.9)
        reads = len(sensor.read_timeouts)
        wait_until(lambda: len(sensor.read_timeouts) >= reads + 2)  # empty reads since
        assert source.status.state is SourceState.RUNNING
        clock.advance(0.2)
        wait_until(lambda: source.status.state is SourceState.DISCONNECTED)
        assert "no frames for 2 s" in source.status.reason
        assert sensor.open_count == 1
        clock.advance_to(clock.wait_idle())  # the reconnect interval
        wait_until(lambda: source.status.state is SourceState.RUNNING and sensor.open_count == 2)


def test_unplugged_mid_take_keeps_the_recording_and_reconnects(tmp_path):
    sensor = ScriptedSensor()
    source = NiteSource(backend=sensor, reconnect_interval_s=0.01)
    seen = []
    source.add_status_listener(lambda s: seen.append((s.state, s.reason)))
    recorder = Recorder(source, tmp_path / "take.ktake")
    source.start()
    recorder.start()
    try:
        for i in range(1, 6):
            sensor.frames.put(tracker_frame([user(1, NEW if i == 1 else SEEN, TRACKING)], i))
        sensor.opens = [SensorUnavailable("no depth sensor found")] * 2
        sensor.frames.put(OSError("USB device went away"))
        wait_until(lambda: sensor.open_count == 4)
        # NiTE starts again: frame numbers, clock and user ids restart.
        for i in range(1, 6):
            sensor.frames.put(tracker_frame([user(1, NEW if i == 1 else SEEN, TRACKING)], i))
        wait_until(lambda: source.status.frames_delivered == 10)
    finally:
        recorder.stop()
        assert source.stop()
    assert recorder.error is None
    states = [s for s, _ in seen]
    assert states[:4] == [SourceState.STARTING, SourceState.RUNNING, SourceState.DISCONNECTED,
                          SourceState.DISCONNECTED]
    assert seen[2][1] == "sensor lost: OSError: USB device went away"
    assert seen[3][1] == "no depth sensor found"
    assert states[4:] == [SourceState.RUNNING, SourceState.STOPPED]
    assert sensor.started == [1, 1]
    with open_take(tmp_path / "take.ktake") as take:
        assert take.frames == 10
        times = take.motion.times_s
        assert np.all(np.diff(times) > 0)
        np.testing.assert_allclose(np.diff(times[:5]), 0.033333)
        assert (take.motion.body_ids[:, 0] == 1).all()


# -- headless capture -----------------------------------------------------------------------

def test_record_from_the_device_headless(tmp_path, monkeypatch, capsys):
    from app.cli import main

    sensor = ScriptedSensor()
    monkeypatch.setattr("kinect.nite.open_device_source",
                        lambda **_: NiteSource(backend=sensor, reconnect_interval_s=0.01))

    # Two seconds of frames by their timestamps: --seconds counts the frames' own time.
    for i in range(1, 61):
        sensor.frames.put(tracker_frame([user(1, NEW if i == 1 else SEEN, TRACKING)], i))
    out = tmp_path / "live.ktake"
    assert main(["record", "--source", "device", "--seconds", "1", "-o", str(out)]) == 0
    err = capsys.readouterr().err
    assert "recorded 30 frames" in err
    with open_take(out) as take:
        assert take.frames == 30 and take.joint_set.name == "nite2"
        assert (take.motion.body_ids[:, 0] == 1).all()


def test_record_from_the_device_without_one_says_what_is_missing(tmp_path):
    from tests.test_cli import run_cli

    out = tmp_path / "none.ktake"
    rc, _, err = run_cli("record", "--source", "device", "--seconds", "1", "-o", str(out))
    assert rc == 2 and "Kinect not ready" in err and err.count("\n") == 1
    assert not out.exists()


@pytest.mark.parametrize("reading", ["ok", "unplugged"])
def test_gravity_is_read_at_the_start_of_each_take(tmp_path, reading):
    def reader():
        if reading == "unplugged":
            raise KinectError("usb 1:5 (Kinect motor 045e:02b0): the Kinect was unplugged")
        return np.array([0.02, 0.99, -0.05])

    sensor = ScriptedSensor()
    source = NiteSource(backend=sensor, gravity_reader=reader)
    recorder = Recorder(source, tmp_path / "take.ktake")
    source.start()
    recorder.start()
    try:
        for i in range(1, 4):
            sensor.frames.put(tracker_frame([user(1, NEW if i == 1 else SEEN, TRACKING)], i))
        wait_until(lambda: recorder.frames_written == 3)
    finally:
        recorder.stop()
        assert source.stop()
    with open_take(tmp_path / "take.ktake") as take:
        assert take.frames == 3
        if reading == "ok":
            np.testing.assert_allclose(take.motion.gravity, [0.02, 0.99, -0.05], rtol=1e-6)
        else:
            assert take.motion.gravity is None


# -- images beside the skeletons --------------------------------------------------------------

DEPTH_CAMERA = CameraModel(640, 480, 1.0, 0.8, mirrored=True)
COLOR_CAMERA = CameraModel(640, 480, 1.1, 0.85, mirrored=True)


def depth_image(index, timestamp_us, user_ids=None):
    pixels = np.full((4, 6), 1000 + index, dtype=np.uint16)
    return nite.SensorImage(DEPTH, index, timestamp_us, pixels, user_ids)


def color_image(index, timestamp_us):
    return nite.SensorImage(COLOR, index, timestamp_us, np.full((4, 6, 3), index, dtype=np.uint8))


def run_with_images(sensor, frames, *, images=1000, **kwargs):
    """Run a source over ``frames``; (skeleton frames, images, source) once all are delivered
    (a frame's images are handed over before the source looks at stop again)."""
    shown = FrameQueue(images)
    got, source, _ = capture(frames, sensor=sensor, image_consumer=shown, **kwargs)
    return got, shown.drain(), source


def test_depth_image_comes_on_the_skeleton_clock_with_body_slots_for_users():
    ids = np.zeros((4, 6), dtype=np.int16)
    ids[0, :2], ids[1, :2], ids[2, :2] = 5, 8, 9  # 9: a user without a slot
    sensor = ScriptedSensor(tracker_cameras={DEPTH: DEPTH_CAMERA})
    sensor.images = {1: [depth_image(40, 5_000_000, ids)],
                     2: [depth_image(41, 5_033_333, ids), color_image(17, 5_043_333)]}
    users = [user(5, NEW, TRACKING), user(8, NEW, TRACKING)]
    frames, images, source = run_with_images(sensor, [
        tracker_frame(users, 1, timestamp_us=5_000_000),
        tracker_frame([user(5, SEEN, TRACKING), user(8, SEEN, TRACKING)], 2, timestamp_us=5_033_333)])
    assert [(i.kind, i.index) for i in images] == [(DEPTH, 40), (DEPTH, 41), (COLOR, 17)]
    # The depth image is NiTE's frame: the skeleton frame's time; colour on the same clock.
    assert images[0].time_s == frames[0].time_s == 0.0
    assert images[1].time_s == pytest.approx(frames[1].time_s)
    assert images[2].time_s == pytest.approx(frames[1].time_s + 0.010)
    assert frames[0].body_ids.tolist() == [5, 8]
    user_map = images[0].user_map
    assert user_map.dtype == np.uint8
    assert user_map[0, :2].tolist() == [1, 1] and user_map[1, :2].tolist() == [2, 2]
    assert (user_map[2] == 0).all() and (user_map[3] == 0).all()
    assert images[2].user_map is None and images[2].pixels.shape == (4, 6, 3)
    assert not images[0].pixels.flags.writeable and not user_map.flags.writeable


def test_cameras_are_the_sensors_once_open_and_the_expected_ones_before():
    sensor = ScriptedSensor(cameras={DEPTH: nite.KINECT_V1_CAMERAS[DEPTH]},
                            tracker_cameras={DEPTH: DEPTH_CAMERA, COLOR: COLOR_CAMERA})
    source = NiteSource(backend=sensor)
    assert source.image_kinds == (DEPTH,) and source.camera(DEPTH) == nite.KINECT_V1_CAMERAS[DEPTH]
    with pytest.raises(KinectError, match="no color image"):
        source.camera(COLOR)
    with source:
        wait_until(lambda: source.status.state is SourceState.RUNNING)
        assert source.image_kinds == (DEPTH, COLOR)
        assert source.camera(COLOR) == COLOR_CAMERA and source.camera(DEPTH) == DEPTH_CAMERA


def test_the_kinect_backend_expects_depth_and_colour_at_640_by_480():
    cameras = nite.OpenNIBackend(openni_dir="/nowhere", nite_dir="/nowhere").cameras
    assert set(cameras) == {DEPTH, COLOR}
    assert all((c.width, c.height, c.mirrored) == (640, 480, True) for c in cameras.values())


def test_a_full_image_consumer_drops_images_never_skeleton_frames():
    sensor = ScriptedSensor()
    sensor.images = {i: [depth_image(i, 33_333 * i), color_image(i, 33_333 * i)] for i in range(1, 6)}
    frames, images, source = run_with_images(sensor, [tracker_frame([], i) for i in range(1, 6)],
                                             images=1)
    assert [f.index for f in frames] == [1, 2, 3, 4, 5]
    assert len(images) == 1 and source.images_dropped == 9
    assert source.status.frames_dropped == 0


def test_images_failing_is_a_lost_sensor_and_it_reconnects():
    sensor = ScriptedSensor()
    sensor.images = {2: OSError("USB device went away")}
    source = NiteSource(backend=sensor, reconnect_interval_s=0.01)
    seen = []
    source.add_status_listener(lambda s: seen.append(s.reason))
    with source:
        sensor.frames.put(tracker_frame([], 1))
        sensor.frames.put(tracker_frame([], 2))
        wait_until(lambda: sensor.open_count >= 2)
    assert "sensor lost: OSError: USB device went away" in seen
    assert source.status.frames_delivered == 1


def test_pixels_are_copied_row_by_row_with_the_stride():
    # An OniFrame-like view: 3 rows of 4 uint16 pixels, each row padded to 6 pixels.
    rows = np.arange(18, dtype=np.uint16).reshape(3, 6)

    class View:
        width, height, stride, data = 4, 3, 12, rows.ctypes.data

    copied = nite._copy_pixels(View, np.uint16, ())
    np.testing.assert_array_equal(copied, rows[:, :4])
    rows[:] = 0
    assert copied[2, 3] == 15  # a copy, not a view of the device's buffer


def test_nite_user_map_is_copied_with_its_stride():
    ids = np.zeros((2, 5), dtype=np.int16)
    ids[1, 2] = 3
    user_map = c_nite.NiteUserMap()
    user_map.pixels = ids.ctypes.data_as(ctypes.POINTER(ctypes.c_short))
    user_map.width, user_map.height, user_map.stride = 4, 2, 10
    copied = nite._copy_user_map(user_map)
    assert copied.shape == (2, 4) and copied[1, 2] == 3 and copied.sum() == 3
    assert nite._copy_user_map(c_nite.NiteUserMap()) is None

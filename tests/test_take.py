"""The .ktake take file: round trips, crash recovery, damaged and foreign files."""

from __future__ import annotations

import contextlib
import errno
import importlib.util
import json
import os
import signal
import struct
import subprocess
import sys
import re
import tempfile
import zlib
from dataclasses import replace
from datetime import datetime, timedelta
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import kinect.take as take_module
from convert.motion import Frame, Motion
from convert.skeleton import KINECT_V1, KINECT_V2, NITE2
from kinect.errors import KinectError
from kinect.take import (HEADER_ALIGN, MAGIC, RECORD_MARKER, TakeWriter, open_take,
                         record_dtype, update_meta, write_take)
from tests.fakeclock import FakeClock

REPO = Path(__file__).resolve().parents[1]
CHILD = Path(__file__).with_name("take_writer_child.py")
JOINT_SETS = (KINECT_V1, KINECT_V2, NITE2)
OPTIONAL = ("orientations_abs", "orientations_hier", "floor_planes")


def make_motion(joint_set=KINECT_V1, frames=3, bodies=2, *, seed=0, optional=(),
                gravity=None, values=(), meta=None) -> Motion:
    """A synthetic motion: random positions with a missing joint, the optional arrays asked for."""
    rng = np.random.default_rng(seed)
    j = len(joint_set)
    positions_m = rng.normal(size=(frames, bodies, j, 3)).astype(np.float32)
    positions_m[:, -1, 0] = np.nan
    arrays = {}
    for name in OPTIONAL:
        if name in optional:
            shape = (frames, 4) if name == "floor_planes" else (frames, bodies, j, 4)
            a = rng.normal(size=shape)
            if name != "floor_planes":  # orientations are unit quaternions (convert.limits)
                a /= np.linalg.norm(a, axis=-1, keepdims=True)
            arrays[name] = a.astype(np.float32)
    return Motion.from_positions(
        joint_set, positions_m, np.arange(frames) / 30.0 + 12.5,
        gravity=None if gravity is None else np.asarray(gravity, dtype=np.float32),
        frame_values={name: rng.normal(size=frames) for name in values},
        meta=dict(meta or {"title": "test"}), **arrays)


def assert_same_arrays(got: Motion, want: Motion) -> None:
    """Equal bit for bit (NaNs included), with the dtypes Motion wants."""
    for name in ("positions_m", "states", "times_s", "body_ids", "gravity", *OPTIONAL):
        a, b = getattr(got, name), getattr(want, name)
        assert (a is None) == (b is None), name
        if a is not None:
            assert a.dtype == b.dtype and a.shape == b.shape, name
            assert a.tobytes() == b.tobytes(), name
    assert list(got.frame_values) == list(want.frame_values)
    for name, a in want.frame_values.items():
        assert got.frame_values[name].tobytes() == np.asarray(a, dtype=np.float64).tobytes()
    assert got.joint_set == want.joint_set
    assert got.fps_nominal == want.fps_nominal


def flip_byte(path: Path, offset: int) -> None:
    data = bytearray(path.read_bytes())
    data[offset] ^= 0x5A
    path.write_bytes(bytes(data))


def rewrite_record(path: Path, i: int, **fields) -> None:
    """Change fields of record ``i`` and give it a valid checksum again."""
    with open_take(path) as take:
        offset, dtype = take.data_offset + i * take.record_size, take._records.dtype
        take.motion = None
    data = bytearray(path.read_bytes())
    record = np.frombuffer(data, dtype, count=1, offset=offset).copy()
    for name, value in fields.items():
        record[name] = value
    raw = record.view(np.uint8)
    record["crc"] = zlib.crc32(raw[:-4])
    data[offset:offset + dtype.itemsize] = raw.tobytes()
    path.write_bytes(bytes(data))


def header_file(header: dict | bytes, *, version: int = 1, magic: bytes = MAGIC,
                records: bytes = b"") -> bytes:
    """A take written by hand from the spec, to pin the format and craft bad headers."""
    text = header if isinstance(header, bytes) else json.dumps(header).encode()
    head = struct.pack("<8sHI", magic, version, len(text)) + text
    head += struct.pack("<I", zlib.crc32(head))
    return head + bytes(-len(head) % HEADER_ALIGN) + records


def one_line_error(excinfo, path: Path) -> str:
    message = str(excinfo.value)
    assert path.name in message and "\n" not in message
    return message


# Round trips


def test_write_and_open_small_take(tmp_path):
    motion = make_motion(optional=OPTIONAL, gravity=[0.0, -1.0, 0.1], values=("action",),
                         meta={"title": "Tango", "dancer": "Zoë", "sensor": "kinect_v1",
                               "start_time": "2024-05-01T18:30:00+02:00"})
    path = tmp_path / "tango.ktake"
    write_take(path, motion, notes="first try")
    with open_take(path) as take:
        assert take.frames == 3 and take.dropped_bytes == 0
        assert take.data_offset % HEADER_ALIGN == 0 and take.record_size % 8 == 0
        assert path.stat().st_size == take.data_offset + 3 * take.record_size
        assert_same_arrays(take.motion, motion)
        assert take.motion.meta == {**motion.meta, "notes": "first try", "format": "ktake"}
        assert take.motion.joint_set is KINECT_V1
        assert take.header["version"] == 1 and take.header["max_bodies"] == 2
        assert take.header["frame_values"] == ["action"]
        frame = take.read_frame(-1)
        assert frame.index == 2 and frame.time_s == motion.times_s[2]
        assert frame.values == {"action": motion.frame_values["action"][2]}
        np.testing.assert_array_equal(frame.floor_plane, motion.floor_planes[2])


def test_motion_arrays_are_read_only_views_of_the_file(tmp_path):
    path = tmp_path / "a.ktake"
    write_take(path, make_motion(frames=5))
    with open_take(path) as take:
        p = take.motion.positions_m
        assert not p.flags.writeable and not p.flags.owndata
        assert p.base is not None and take.motion.states.base is not None
        with pytest.raises(ValueError):
            p[0, 0, 0, 0] = 1.0


def test_layout_matches_the_documented_record(tmp_path):
    """A reader written from the module docstring finds the frames."""
    motion = make_motion(frames=2, values=("a",))
    path = tmp_path / "a.ktake"
    write_take(path, motion)
    data = path.read_bytes()
    assert data[:8] == b"KTAKE\r\n\x1a"
    version, length = struct.unpack_from("<HI", data, 8)
    header = json.loads(data[14:14 + length])
    assert version == 1 and header["format"] == "ktake"
    assert struct.unpack_from("<I", data, 14 + length)[0] == zlib.crc32(data[:14 + length])
    offset = -(-(18 + length) // 4096) * 4096
    size = header["record_size"]
    for i in range(2):
        record = data[offset + i * size:offset + (i + 1) * size]
        sync, index, time_s = struct.unpack_from("<IId", record)
        assert (sync, index, time_s) == (RECORD_MARKER, i, motion.times_s[i])
        assert struct.unpack_from("<I", record, size - 4)[0] == zlib.crc32(record[:-4])


def test_empty_take(tmp_path):
    path = tmp_path / "empty.ktake"
    TakeWriter(path, NITE2, max_bodies=1).close()
    with open_take(path) as take:
        assert take.frames == 0 and take.motion.n_frames == 0 and take.dropped_bytes == 0
        assert take.motion.positions_m.shape == (0, 1, 15, 3)
        take.verify()


json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-2**63, 2**63) | st.text()
    | st.floats(allow_nan=False, allow_infinity=False),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(), inner, max_size=3),
    max_leaves=8)


@st.composite
def orientations(draw, shape: tuple[int, ...]):
    """float32 xyzw quaternions of ``shape`` (..., 4) a take keeps: unit, or all NaN (none)."""
    Q = draw(hnp.arrays(np.float64, shape, elements=st.floats(-1, 1)))
    norm = np.linalg.norm(Q, axis=-1, keepdims=True)
    with np.errstate(all="ignore"):
        Q = np.where(norm > 0.1, Q / norm, np.nan)
    Q[draw(hnp.arrays(np.bool_, shape[:-1]))] = np.nan
    return Q.astype(np.float32)


@st.composite
def floor_planes(draw, frames: int | None = None):
    """(frames, 4) float32 floor planes a take keeps: each all NaN (none) or four numbers
    within 20 (convert.limits); (4,) when ``frames`` is None."""
    n = 1 if frames is None else frames
    planes = draw(hnp.arrays(np.float32, (n, 4), elements=st.floats(-20, 20, width=32)))
    planes[draw(hnp.arrays(np.bool_, n))] = np.nan
    return planes[0] if frames is None else planes


@st.composite
def motions(draw):
    joint_set = draw(st.sampled_from(JOINT_SETS))
    frames = draw(st.integers(0, 5))
    bodies = draw(st.integers(1, 3))
    j = len(joint_set)
    # Positions within 20 m of the sensor (|x|, |y|, |z| <= 11), states 0..2 and
    # jumps of at most an hour: the bounds of convert.limits, which takes keep.
    coordinate = st.floats(-11, 11, width=32) | st.just(np.float32(np.nan))
    positions = draw(hnp.arrays(np.float32, (frames, bodies, j, 3), elements=coordinate))
    states = draw(hnp.arrays(np.int8, (frames, bodies, j), elements=st.integers(0, 2)))
    body_ids = draw(hnp.arrays(np.uint64, (frames, bodies)))
    start = draw(st.floats(-1e9, 1e9))
    steps = draw(hnp.arrays(np.float64, frames, elements=st.floats(0, 3600)))
    times = start + np.cumsum(steps)
    arrays = {}
    for name in OPTIONAL:
        if draw(st.booleans()):
            if name == "floor_planes":
                arrays[name] = draw(floor_planes(frames))
            else:
                arrays[name] = draw(orientations((frames, bodies, j, 4)))
    gravity = draw(st.none() | hnp.arrays(np.float32, 3, elements=st.floats(-2, 2, width=32)))
    names = draw(st.lists(st.text(), max_size=3, unique=True))
    values = {n: draw(hnp.arrays(np.float64, frames)) for n in names}
    meta = draw(st.dictionaries(st.text(), json_values, max_size=4))
    fps = draw(st.floats(0.5, 1000))
    return Motion(joint_set, positions, states, times, body_ids, fps_nominal=fps,
                  gravity=gravity, frame_values=values, meta=meta, **arrays)


@settings(max_examples=60, deadline=None)
@given(motions())
def test_round_trip_property(motion):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "take.ktake"
        write_take(path, motion)
        with open_take(path) as take:
            assert take.frames == motion.n_frames and take.dropped_bytes == 0
            assert_same_arrays(take.motion, motion)
            assert take.motion.meta == {"start_time": None, **motion.meta, "format": "ktake"}
            take.verify()
            for i in range(take.frames):
                assert take.read_frame(i).positions_m.tobytes() == motion.positions_m[i].tobytes()


@st.composite
def frame_lists(draw):
    """(writer options, frames) with fewer bodies and fewer arrays than the take allows."""
    joint_set = draw(st.sampled_from(JOINT_SETS))
    max_bodies = draw(st.integers(1, 4))
    options = {name: draw(st.booleans()) for name in OPTIONAL}
    names = tuple(draw(st.lists(st.sampled_from("abc"), unique=True)))
    frames = []
    for i in range(draw(st.integers(0, 4))):
        b, j = draw(st.integers(0, max_bodies)), len(joint_set)
        arrays = {}
        for name, field in (("orientations_abs", "orientations_abs"),
                            ("orientations_hier", "orientations_hier"),
                            ("floor_plane", "floor_planes")):
            if options[field] and draw(st.booleans()):
                arrays[name] = draw(floor_planes()) if name == "floor_plane" else \
                    draw(orientations((b, j, 4)))
        frames.append(Frame(
            index=100 + i, time_s=float(i),
            positions_m=draw(hnp.arrays(np.float32, (b, j, 3), elements=st.floats(-11, 11, width=32))),
            states=draw(hnp.arrays(np.int8, (b, j), elements=st.integers(0, 2))),
            body_ids=draw(hnp.arrays(np.uint64, b)),
            values={n: draw(st.floats()) for n in names if draw(st.booleans())}, **arrays))
    return joint_set, max_bodies, options, names, frames


@settings(max_examples=60, deadline=None)
@given(frame_lists())
def test_append_pads_missing_slots_and_arrays(case):
    joint_set, max_bodies, options, names, frames = case
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "take.ktake"
        with TakeWriter(path, joint_set, max_bodies=max_bodies, frame_values=names,
                        **options) as writer:
            for frame in frames:
                writer.append(frame)
            assert writer.frames_written == len(frames)
        with open_take(path) as take:
            assert take.frames == len(frames)
            for i, want in enumerate(frames):
                got = take.read_frame(i)
                b = len(want.body_ids)
                assert got.index == i and got.time_s == want.time_s
                assert got.positions_m.tobytes()[:want.positions_m.nbytes] == \
                    want.positions_m.tobytes()
                assert np.isnan(got.positions_m[b:]).all()
                assert (got.states[b:] == 0).all() and (got.body_ids[b:] == 0).all()
                np.testing.assert_array_equal(got.states[:b], want.states)
                np.testing.assert_array_equal(got.body_ids[:b], want.body_ids)
                for name in ("orientations_abs", "orientations_hier", "floor_plane"):
                    a, given_a = getattr(got, name), getattr(want, name)
                    if given_a is None:
                        assert a is None or np.isnan(a).all()
                    elif name == "floor_plane":
                        np.testing.assert_array_equal(a, given_a)
                    else:
                        np.testing.assert_array_equal(a[:b], given_a)
                        assert np.isnan(a[b:]).all()
                for n in names:
                    assert got.values[n] == pytest.approx(want.values.get(n, np.nan), nan_ok=True)


def test_append_motion_writes_the_same_bytes_as_append(tmp_path, monkeypatch):
    monkeypatch.setattr(take_module, "_WRITE_CHUNK", 3)
    first = make_motion(frames=4, bodies=1, optional=("floor_planes",), values=("v",))
    later = make_motion(frames=10, bodies=1, seed=1, optional=("floor_planes",), values=("v",))
    later = replace(later, times_s=later.times_s + 1.0)
    options = dict(max_bodies=2, floor_planes=True, frame_values=("v",),
                   meta={"start_time": "2024-01-01T00:00:00Z"})
    with TakeWriter(tmp_path / "a.ktake", KINECT_V1, **options) as writer:
        writer.append_motion(first)
        writer.append_motion(later)
        assert writer.frames_written == 14
    with TakeWriter(tmp_path / "b.ktake", KINECT_V1, **options) as writer:
        for motion in (first, later):
            for i in range(motion.n_frames):
                writer.append(motion.frame(i))
    assert (tmp_path / "a.ktake").read_bytes() == (tmp_path / "b.ktake").read_bytes()


# The writer


def test_an_existing_file_is_never_overwritten(tmp_path):
    path = tmp_path / "take.ktake"
    path.write_bytes(b"an earlier take")
    with pytest.raises(KinectError, match="never overwritten") as excinfo:
        TakeWriter(path, KINECT_V1)
    one_line_error(excinfo, path)
    with pytest.raises(KinectError):
        write_take(path, make_motion())
    assert path.read_bytes() == b"an earlier take"


def test_bad_metadata_leaves_no_file(tmp_path):
    path = tmp_path / "take.ktake"
    for meta in ({"when": object()}, {"x": float("nan")}, {"bad": "\udcff"}):
        with pytest.raises(KinectError, match="JSON"):
            TakeWriter(path, KINECT_V1, meta=meta)
        assert not path.exists()


@pytest.mark.parametrize("options", [dict(max_bodies=0), dict(max_bodies=256),
                                     dict(max_bodies=True), dict(fps_nominal=0.0),
                                     dict(fps_nominal=float("nan")), dict(gravity=[0, 1]),
                                     dict(frame_values=("a", "a"))])
def test_writer_rejects_bad_options(tmp_path, options):
    with pytest.raises(KinectError):
        TakeWriter(tmp_path / "take.ktake", KINECT_V1, **options)
    assert not (tmp_path / "take.ktake").exists()


def good_frame(i=0, bodies=2, joints=20, **changes):
    frame = dict(index=i, time_s=float(i), positions_m=np.zeros((bodies, joints, 3), np.float32),
                 states=np.zeros((bodies, joints), np.int8),
                 body_ids=np.ones(bodies, np.uint64))
    return Frame(**{**frame, **changes})


@pytest.mark.parametrize("frame, message", [
    (good_frame(joints=25), "positions_m"),
    (good_frame(bodies=3), "positions_m"),
    (good_frame(states=np.zeros((2, 19), np.int8)), "states"),
    (good_frame(body_ids=np.ones(1, np.uint64)), "body_ids"),
    (good_frame(orientations_abs=np.zeros((2, 20, 4), np.float32)), "without orientations_abs"),
    (good_frame(values={"nope": 1.0}), "not declared"),
    (good_frame(time_s=-1.0), "goes back"),
    (good_frame(time_s=float("nan")), "not finite"),
])
def test_writer_rejects_bad_frames_and_stays_usable(tmp_path, frame, message):
    path = tmp_path / "take.ktake"
    with TakeWriter(path, KINECT_V1) as writer:
        writer.append(good_frame(0))
        with pytest.raises(KinectError, match=message) as excinfo:
            writer.append(frame)
        assert "frame 1" in one_line_error(excinfo, path)
        writer.append(good_frame(1))
    with open_take(path) as take:
        assert take.frames == 2
        take.verify()


def test_append_motion_rejects_what_the_take_cannot_hold(tmp_path):
    with TakeWriter(tmp_path / "take.ktake", KINECT_V1, max_bodies=1) as writer:
        for motion, message in ((make_motion(bodies=2), "bodies"),
                                (make_motion(NITE2, bodies=1), "joint set"),
                                (make_motion(bodies=1, optional=("floor_planes",)), "without"),
                                (make_motion(bodies=1, values=("x",)), "not declared")):
            with pytest.raises(KinectError, match=message):
                writer.append_motion(motion)
        writer.append_motion(make_motion(bodies=1))
        with pytest.raises(KinectError, match="goes back"):
            writer.append_motion(make_motion(bodies=1))
        assert writer.frames_written == 3


def test_syncs_once_the_interval_has_passed_on_its_clock(tmp_path, monkeypatch):
    synced = []
    real_fsync = os.fsync
    monkeypatch.setattr(take_module.os, "fsync", lambda fd: synced.append(fd) or real_fsync(fd))
    clock = FakeClock()
    with TakeWriter(tmp_path / "take.ktake", KINECT_V1, clock=clock) as writer:
        after_create = len(synced)
        writer.append(good_frame(0))
        clock.advance(take_module.SYNC_INTERVAL_S - 0.001)
        writer.append(good_frame(1))
        writer.sync_if_due()
        assert len(synced) == after_create
        clock.advance(0.001)
        writer.append(good_frame(2))
        assert len(synced) == after_create + 1
        writer.sync_if_due()
        assert len(synced) == after_create + 1
        clock.advance(take_module.SYNC_INTERVAL_S)
        writer.sync_if_due()  # while idle: nothing appended, still synced on time
        assert len(synced) == after_create + 2
    assert len(synced) == after_create + 3


def test_start_time_defaults_to_local_wall_time_with_its_offset(tmp_path):
    before = datetime.now().astimezone()
    with TakeWriter(tmp_path / "take.ktake", KINECT_V1):
        pass
    after = datetime.now().astimezone()
    with open_take(tmp_path / "take.ktake") as take:
        text = take.motion.meta["start_time"]
    start = datetime.fromisoformat(text)
    assert start.utcoffset() == before.utcoffset()
    assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\.\d{3}[+-]\d\d:\d\d", text)
    assert before - timedelta(milliseconds=1) <= start <= after


@pytest.mark.parametrize("names", [["Ana", "Ben", "Cy"], "Ana", [1, 2], ["Ana", None]])
def test_body_names_must_be_a_name_per_slot(tmp_path, names):
    path = tmp_path / "take.ktake"
    with pytest.raises(KinectError, match="body_names") as excinfo:
        TakeWriter(path, KINECT_V1, max_bodies=2, meta={"body_names": names})
    one_line_error(excinfo, path)
    assert not path.exists()


def test_disk_full_keeps_the_frames_before(tmp_path, monkeypatch):
    path = tmp_path / "full.ktake"
    real_write = os.write
    writer = TakeWriter(path, KINECT_V1)
    writer.append(good_frame(0))
    calls = []

    def full_disk(fd, data):
        if fd != writer._fd:
            return real_write(fd, data)
        calls.append(len(data))
        if len(calls) > 1:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real_write(fd, bytes(data)[:len(data) // 2])

    monkeypatch.setattr(take_module.os, "write", full_disk)
    with pytest.raises(KinectError, match="write failed") as excinfo:
        writer.append(good_frame(1))
    assert "frame 1" in one_line_error(excinfo, path)
    with pytest.raises(KinectError, match="after a failed write"):
        writer.append(good_frame(2))
    monkeypatch.undo()
    writer.close()
    assert writer.frames_written == 1
    with open_take(path) as take:
        assert take.frames == 1 and take.dropped_bytes == 0
        take.verify()


def test_closed_writer_and_take_refuse_work(tmp_path):
    path = tmp_path / "take.ktake"
    writer = TakeWriter(path, KINECT_V1)
    writer.close()
    writer.close()
    with pytest.raises(KinectError, match="closed"):
        writer.append(good_frame())
    take = open_take(path)
    take.close()
    with pytest.raises(KinectError, match="closed"):
        take.verify()


# Changing a finished take's metadata


def records_of(path: Path) -> bytes:
    with open_take(path) as take:
        offset = take.data_offset
    return path.read_bytes()[offset:]


def test_update_meta_renames_body_slots_and_leaves_the_records_byte_identical(tmp_path):
    path = tmp_path / "duet.ktake"
    write_take(path, make_motion(frames=50, optional=OPTIONAL, values=("v",)),
               notes="old notes", title="Duet")
    records = records_of(path)
    old_time = 1_500_000_000.123456789
    os.utime(path, ns=(int(old_time * 1e9),) * 2)
    mtime_ns = path.stat().st_mtime_ns
    update_meta(path, body_names=["Ana", ""], notes=None, dance="Tango")
    with open_take(path) as take:
        take.verify()
        assert take.frames == 50 and take.dropped_bytes == 0
        meta = take.motion.meta
    assert meta["body_names"] == ["Ana", ""] and meta["dance"] == "Tango"
    assert "notes" not in meta and meta["title"] == "Duet"
    assert records_of(path) == records
    assert path.stat().st_mtime_ns == mtime_ns
    assert [p.name for p in tmp_path.iterdir()] == ["duet.ktake"]  # no temporary file left


@pytest.mark.skipif(not hasattr(os, "symlink") or os.name != "posix", reason="needs symlinks")
def test_update_meta_through_a_link_rewrites_the_take_it_points_to(tmp_path):
    path = tmp_path / "take.ktake"
    write_take(path, make_motion(frames=5))
    link = tmp_path / "link.ktake"
    link.symlink_to(path.name)
    update_meta(link, title="through the link")
    assert link.is_symlink()
    with open_take(path) as take:
        assert take.motion.meta["title"] == "through the link"


def test_update_meta_moves_the_records_when_the_header_grows_past_a_page(tmp_path):
    path = tmp_path / "take.ktake"
    write_take(path, make_motion(frames=20))
    records = records_of(path)
    update_meta(path, notes="ü" * 5000)
    with open_take(path) as take:
        assert take.data_offset == 3 * HEADER_ALIGN
        take.verify()
        assert take.motion.meta["notes"] == "ü" * 5000
    assert records_of(path) == records


def test_update_meta_keeps_a_torn_tail_as_it_was(tmp_path):
    path = tmp_path / "cut.ktake"
    write_take(path, make_motion(frames=10))
    with open(path, "r+b") as f:
        f.truncate(path.stat().st_size - 7)
    tail = records_of(path)
    update_meta(path, title="Recovered")
    with open_take(path) as take:
        assert take.frames == 9 and take.dropped_bytes > 0
        assert take.motion.meta["title"] == "Recovered"
    assert records_of(path) == tail


def test_update_meta_failing_mid_copy_leaves_the_take_untouched(tmp_path, monkeypatch):
    path = tmp_path / "take.ktake"
    write_take(path, make_motion(frames=200))
    before = path.read_bytes()
    monkeypatch.setattr(take_module, "_COPY_CHUNK", 4096)
    real_atomic_write = take_module.atomic_write

    class DyingFile:
        """The temporary file; the process 'dies' after two pieces of records."""

        def __init__(self, f):
            self.f, self.writes = f, 0

        def write(self, data):
            self.writes += 1
            if self.writes == 4:
                raise KeyboardInterrupt  # as a kill would stop it, mid-copy
            return self.f.write(data)

    @contextlib.contextmanager
    def dying(path, overwrite):
        with real_atomic_write(path, overwrite=overwrite) as f:
            yield DyingFile(f)

    monkeypatch.setattr(take_module, "atomic_write", dying)
    with pytest.raises(KeyboardInterrupt):
        update_meta(path, title="never")
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["take.ktake"]


@pytest.mark.skipif(os.name != "posix", reason="umask is POSIX")
def test_update_meta_gives_the_mode_the_umask_allows(tmp_path):
    path = tmp_path / "take.ktake"
    write_take(path, make_motion())
    old = os.umask(0o027)
    try:
        update_meta(path, title="x")
    finally:
        os.umask(old)
    assert path.stat().st_mode & 0o777 == 0o640


@pytest.mark.skipif(take_module.fcntl is None, reason="needs POSIX advisory locks")
def test_update_meta_refuses_a_take_being_written(tmp_path):
    path = tmp_path / "live.ktake"
    with TakeWriter(path, KINECT_V1) as writer:
        writer.append(good_frame(0))
        before = path.read_bytes()
        with pytest.raises(KinectError, match="being recorded") as excinfo:
            update_meta(path, title="too early")
        one_line_error(excinfo, path)
        assert path.read_bytes() == before
        writer.append(good_frame(1))
    update_meta(path, title="after")
    with open_take(path) as take:
        assert take.frames == 2 and take.motion.meta["title"] == "after"


def test_update_meta_refuses_damaged_and_foreign_files(tmp_path):
    path = tmp_path / "damaged.ktake"
    write_take(path, make_motion(frames=5))
    with open_take(path) as take:
        offset = take.data_offset + 2 * take.record_size + 20
    flip_byte(path, offset)
    before = path.read_bytes()
    with pytest.raises(KinectError, match="checksum mismatch") as excinfo:
        update_meta(path, title="x")
    assert "frame 2" in one_line_error(excinfo, path)
    assert path.read_bytes() == before
    foreign = tmp_path / "notes.txt"
    foreign.write_text("hello")
    with pytest.raises(KinectError, match="not a take"):
        update_meta(foreign, title="x")
    assert foreign.read_text() == "hello"
    good = tmp_path / "good.ktake"
    write_take(good, make_motion(frames=5))
    before = good.read_bytes()
    with pytest.raises(KinectError, match="body_names"):
        update_meta(good, body_names="Ana")
    with pytest.raises(KinectError, match="JSON"):
        update_meta(good, notes=object())
    assert good.read_bytes() == before
    with pytest.raises(KinectError, match="no such file|cannot open"):
        update_meta(tmp_path / "nope.ktake", title="x")


# Crashes: killed writers, cut-off files, torn tails


def load_child():
    spec = importlib.util.spec_from_file_location("take_writer_child", CHILD)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.slow
@pytest.mark.skipif(not hasattr(signal, "SIGKILL"), reason="needs SIGKILL")
def sigkill_child_after(args: list[str], count: int) -> int:
    """Run ``python ARGS`` (a writer that prints each frame number it has appended), SIGKILL
    it once it has reported ``count``; returns the last number it reported."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, (
        str(REPO), os.environ.get("PYTHONPATH"))))}
    child = subprocess.Popen([sys.executable, *args], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, env=env, cwd=REPO)
    try:
        reported = -1
        for line in child.stdout:
            reported = int(line)
            if reported >= count:
                break
        assert reported >= count, child.stderr.read().decode()
        child.send_signal(signal.SIGKILL)
    finally:
        child.kill()
        child.wait(timeout=10)
        child.stdout.close()
        child.stderr.close()
    assert child.returncode == -signal.SIGKILL
    return reported


def test_sigkill_while_writing_loses_no_appended_frame(tmp_path):
    path = tmp_path / "killed.ktake"
    reported = sigkill_child_after([str(CHILD), str(path)], 500)
    synthetic_frame = load_child().synthetic_frame
    with open_take(path) as take:
        assert take.frames >= reported + 1
        assert take.dropped_bytes < take.record_size
        take.verify()
        assert take.motion.meta["title"] == "killed mid-take"
        for i in range(take.frames):
            got, want = take.read_frame(i), synthetic_frame(i)
            assert got.time_s == want.time_s and got.values == want.values
            assert got.positions_m.tobytes() == want.positions_m.tobytes()
            assert got.states.tobytes() == want.states.tobytes()
            assert got.body_ids.tobytes() == want.body_ids.tobytes()


def test_truncation_at_every_byte(tmp_path):
    whole = tmp_path / "whole.ktake"
    motion = make_motion(frames=3, values=("v",), meta={"title": "cut ✂"})
    write_take(whole, motion)
    data = whole.read_bytes()
    with open_take(whole) as take:
        data_offset, size = take.data_offset, take.record_size
    cut = tmp_path / "cut.ktake"
    for length in range(len(data) + 1):
        cut.write_bytes(data[:length])
        if length < data_offset:
            with pytest.raises(KinectError) as excinfo:
                open_take(cut)
            message = one_line_error(excinfo, cut)
            assert "offset" in message
            continue
        with open_take(cut) as take:
            frames = (length - data_offset) // size
            assert take.frames == frames
            assert take.dropped_bytes == (length - data_offset) % size
            assert take.motion.positions_m.tobytes() == motion.positions_m[:frames].tobytes()


@pytest.mark.parametrize("tail", [bytes(4096), bytes(10), b"\xff" * 5000,
                                  np.random.default_rng(1).bytes(3000)])
def test_torn_tail_is_dropped_and_counted(tmp_path, tail):
    path = tmp_path / "power_loss.ktake"
    write_take(path, make_motion(frames=4))
    whole = path.stat().st_size
    with open(path, "ab") as f:
        f.write(tail)
    with open_take(path) as take:
        assert take.frames == 4 and take.dropped_bytes == len(tail)
        assert take.data_offset + 4 * take.record_size + take.dropped_bytes == whole + len(tail)
        take.verify()


def test_last_records_with_bad_checksums_are_a_torn_tail(tmp_path):
    """Whole-looking records whose pages never reached the disk."""
    path = tmp_path / "power_loss.ktake"
    write_take(path, make_motion(frames=5))
    with open_take(path) as take:
        start, size = take.data_offset, take.record_size
    flip_byte(path, start + 4 * size + 40)
    flip_byte(path, start + 3 * size + 40)
    with open_take(path) as take:
        assert take.frames == 3 and take.dropped_bytes == 2 * size


# Damaged and foreign files


def test_damaged_middle_record_is_reported_by_verify_and_read_frame(tmp_path):
    path = tmp_path / "take.ktake"
    write_take(path, make_motion(frames=4))
    with open_take(path) as take:
        offset = take.data_offset + take.record_size
    flip_byte(path, offset + 100)
    with open_take(path) as take:
        assert take.frames == 4
        take.read_frame(0)
        with pytest.raises(KinectError) as excinfo:
            take.verify()
        assert str(excinfo.value) == f"{path}: offset {offset} (frame 1): checksum mismatch"
        with pytest.raises(KinectError, match=f"offset {offset} \\(frame 1\\)"):
            take.read_frame(1)
        take.read_frame(2)


@pytest.mark.parametrize("field, at", [("sync", 0), ("index", 4)])
def test_damage_followed_by_valid_frames_is_an_error(tmp_path, field, at):
    path = tmp_path / "take.ktake"
    write_take(path, make_motion(frames=4))
    with open_take(path) as take:
        offset = take.data_offset + 2 * take.record_size
    flip_byte(path, offset + at)
    with pytest.raises(KinectError, match="damaged, not cut off") as excinfo:
        open_take(path)
    assert f"offset {offset} (frame 2)" in one_line_error(excinfo, path)


def test_time_going_back_is_an_error(tmp_path):
    path = tmp_path / "take.ktake"
    write_take(path, make_motion(frames=4))
    rewrite_record(path, 2, time_s=0.0)
    with pytest.raises(KinectError, match=r"\(frame 2\): time 0.000000 s goes back") as excinfo:
        open_take(path)
    one_line_error(excinfo, path)


def test_every_header_byte_damaged(tmp_path):
    good = tmp_path / "good.ktake"
    write_take(good, make_motion(frames=2))
    data = good.read_bytes()
    header_end = 18 + struct.unpack_from("<I", data, 10)[0]
    bad = tmp_path / "bad.ktake"
    for offset in range(header_end):
        damaged = bytearray(data)
        damaged[offset] ^= 0x01
        bad.write_bytes(bytes(damaged))
        with pytest.raises(KinectError) as excinfo:
            open_take(bad)
        assert "offset" in one_line_error(excinfo, bad)


PNG = bytes.fromhex("89504e470d0a1a0a0000000d49484452000000010000000108060000001f15c489")


@pytest.mark.parametrize("content, message", [
    (b"", "offset 0: empty file"),
    (PNG, "offset 0: not a take file"),
    (b"HipCenter 0.1 0.2 0.3\n" * 50, "offset 0: not a take file"),
    (b"KTAKE\n\x1a\x01\x00", "line endings were converted"),
    (b"KTAK", "offset 4: file ends inside the header"),
    (MAGIC + b"\x01", "offset 9: file ends inside the header"),
])
def test_foreign_files(tmp_path, content, message):
    path = tmp_path / "foreign.ktake"
    path.write_bytes(content)
    with pytest.raises(KinectError, match=message) as excinfo:
        open_take(path)
    one_line_error(excinfo, path)


def test_take_copied_as_text(tmp_path):
    path = tmp_path / "take.ktake"
    write_take(path, make_motion())
    path.write_bytes(path.read_bytes().replace(b"\r\n", b"\n"))
    with pytest.raises(KinectError, match="line endings"):
        open_take(path)


def test_missing_file_and_directory(tmp_path):
    for path in (tmp_path / "nowhere.ktake", tmp_path):
        with pytest.raises(KinectError) as excinfo:
            open_take(path)
        one_line_error(excinfo, path)


def valid_header() -> dict:
    dtype = record_dtype(20, 2)
    return {"format": "ktake", "version": 1, "joint_set": KINECT_V1.to_json(), "max_bodies": 2,
            "arrays": {name: False for name in OPTIONAL}, "gravity": None, "fps_nominal": 30.0,
            "frame_values": [], "record_size": dtype.itemsize,
            "layout": json.loads(json.dumps(dtype.descr)), "meta": {}}


def test_hand_written_header_opens(tmp_path):
    path = tmp_path / "hand.ktake"
    path.write_bytes(header_file(valid_header()))
    with open_take(path) as take:
        assert take.frames == 0 and take.motion.joint_set is KINECT_V1


def changed(**changes):
    return {**valid_header(), **changes}


def without(key):
    header = valid_header()
    del header[key]
    return header


@pytest.mark.parametrize("file, message", [
    (header_file(valid_header(), version=2), "offset 8: take format version 2 is not supported"),
    (header_file(b"[1, 2]"), "not a JSON object"),
    (header_file(b"{\"a\": "), "not JSON"),
    (header_file(b"\xff\xfe{}"), "offset 14: header is not UTF-8"),
    (header_file(b"[" * 100_000 + b"]" * 100_000), "nested too deeply"),
    (header_file(without("joint_set")), "'joint_set'"),
    (header_file(changed(joint_set={"name": "x", "names": ["a"], "parents": [5],
                                    "mirror": [0]})), "index out of range"),
    (header_file(changed(joint_set={"name": "x", "names": 5})), "joint_set"),
    (header_file(changed(format="png")), "'format'"),
    (header_file(changed(version=2)), "'version'"),
    (header_file(changed(max_bodies=0)), "'max_bodies'"),
    (header_file(changed(max_bodies=True)), "'max_bodies'"),
    (header_file(changed(max_bodies="2")), "'max_bodies'"),
    (header_file(changed(arrays={"orientations_abs": 1})), "'arrays'"),
    (header_file(changed(gravity=[0, "1", 0])), "'gravity'"),
    (header_file(changed(fps_nominal=-30)), "'fps_nominal'"),
    (header_file(changed(fps_nominal=10**400)), "'fps_nominal'"),
    (header_file(changed(frame_values=["a", "a"])), "'frame_values'"),
    (header_file(changed(meta=[])), "'meta'"),
    (header_file(changed(record_size=1)), "record layout"),
    (header_file(changed(layout=[])), "record layout"),
    (struct.pack("<8sHI", MAGIC, 1, 2**31) + bytes(100), "offset 10: header length"),
    (struct.pack("<8sHI", MAGIC, 1, 1000) + bytes(100), "ends inside the header"),
])
def test_malformed_headers(tmp_path, file, message):
    path = tmp_path / "bad.ktake"
    path.write_bytes(file)
    with pytest.raises(KinectError, match=message) as excinfo:
        open_take(path)
    one_line_error(excinfo, path)


@pytest.fixture(scope="module")
def small_take() -> bytes:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "small.ktake"
        write_take(path, make_motion(frames=3, optional=("floor_planes",), values=("v",)))
        return path.read_bytes()


@settings(max_examples=200, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.data())
def test_damaged_files_raise_only_kinect_errors(small_take, data):
    content = bytearray(small_take)
    for _ in range(data.draw(st.integers(1, 4))):
        content[data.draw(st.integers(0, len(content) - 1))] = data.draw(st.integers(0, 255))
    content = content[:data.draw(st.integers(0, len(content)))]
    content += data.draw(st.binary(max_size=700))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "fuzzed.ktake"
        path.write_bytes(bytes(content))
        try:
            with open_take(path) as take:
                for i in range(take.frames):
                    try:
                        take.read_frame(i)
                    except KinectError as exc:
                        assert f"(frame {i})" in str(exc)
                take.verify()
        except KinectError as exc:
            one_line_error_text = str(exc)
            assert path.name in one_line_error_text and "\n" not in one_line_error_text

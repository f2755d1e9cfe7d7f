"""Issue 13: the dataset readers and take files against broken and hostile files.

Each test names the reproduction of ../shared/repro-hostile/README.md it pins.
Every error is one line naming the file; nothing damaged passes as good.
"""

from __future__ import annotations

import dataclasses
import os
import warnings
from pathlib import Path

import numpy as np
import pytest

from convert import limits
from convert.motion import Motion
from convert.skeleton import KINECT_V1
from kinect.datasets import read_dataset
from kinect.errors import KinectError
from kinect.recordings import open_recording
from kinect.take import TakeWriter, open_take, write_take
from tests.test_take import rewrite_record

REPRO = Path(__file__).resolve().parents[2] / "shared" / "repro-hostile"
DATA = Path(__file__).resolve().parents[2] / "shared" / "data"


def repro(name: str) -> Path:
    path = REPRO / name
    if not path.is_file():
        pytest.skip(f"reproduction {name} not found in {REPRO}")
    return path


def data(name: str) -> Path:
    path = DATA / name
    if not path.is_file():
        pytest.skip(f"dataset file {name} not found in {DATA}")
    return path


def one_line_error(excinfo, path) -> str:
    text = str(excinfo.value)
    assert "\n" not in text and "\r" not in text
    assert str(path) in text
    return text


# -- takes: R03, R04, R18, R21 -----------------------------------------------------------------

def test_r03_nan_time_with_valid_checksum_is_located():
    path = repro("r03_time_nan.ktake")
    with pytest.raises(KinectError, match=r"\(frame 89\): time nan is not a finite number") as e:
        open_recording(path)
    one_line_error(e, path)


def test_r03_absurd_nominal_rate_is_refused():
    path = repro("r03_fps_1e-300.ktake")
    with pytest.raises(KinectError, match="fps_nominal.*1e-300") as e:
        open_recording(path)
    one_line_error(e, path)


def test_writer_refuses_a_rate_the_reader_would_refuse(tmp_path):
    for fps in (1e-300, 0.01, 1e5, float("nan")):
        with pytest.raises(KinectError, match="fps_nominal"):
            TakeWriter(tmp_path / "t.ktake", KINECT_V1, fps_nominal=fps)
    assert not (tmp_path / "t.ktake").exists()


def test_r04_damaged_frame_is_refused_naming_frame_and_offset():
    path = repro("r04_damaged_frame6.ktake")
    with pytest.raises(KinectError, match=r"offset 7552 \(frame 6\): checksum mismatch") as e:
        open_recording(path)
    one_line_error(e, path)
    with pytest.raises(KinectError, match=r"\(frame 6\): checksum mismatch"):
        open_take(path, damaged="refuse")
    # The file level still opens it, for info to say what is wrong.
    with open_take(path) as take:
        assert take.frames == 90


def test_r04_skip_damaged_leaves_the_frame_out_and_says_so(tmp_path):
    path = repro("r04_damaged_frame6.ktake")
    lines = []
    motion = open_recording(path, skip_damaged=True, report=lines.append)
    assert motion.n_frames == 89 and motion.meta["damaged_frames_skipped"] == 1
    assert len(lines) == 1 and str(path) in lines[0] and "frame 6 at offset 7552" in lines[0]
    with open_take(path) as take:
        whole = take.motion
        assert not np.isin(whole.times_s[6], motion.times_s)
        np.testing.assert_array_equal(motion.times_s, np.delete(whole.times_s, 6))
    # A copy has a gap where the damaged frame was, with fresh checksums for good frames only.
    copy = tmp_path / "copy.ktake"
    write_take(copy, motion)
    with open_take(copy, damaged="refuse") as take:
        assert take.frames == 89
        assert take.motion.meta["damaged_frames_skipped"] == 1
        np.testing.assert_array_equal(take.motion.times_s, motion.times_s)


def test_r18_far_position_in_a_take_names_file_frame_and_joint():
    path = repro("r18_pos_1e38.ktake")
    with pytest.raises(KinectError, match=r"\(frame 43\): body slot 1, joint \w+: position "
                                          r".* beyond 20 m") as e:
        open_recording(path)
    one_line_error(e, path)


def _motion(positions_m=None, states=None, times_s=None, frames=4):
    p = np.zeros((frames, 1, len(KINECT_V1), 3), np.float32) + 1 if positions_m is None \
        else positions_m
    return Motion(KINECT_V1, p, np.full(p.shape[:3], 2, np.int8) if states is None else states,
                  np.arange(frames) / 30.0 if times_s is None else times_s,
                  np.ones((frames, 1), np.uint64))


def test_r21_take_writer_refuses_far_positions_and_bad_states(tmp_path):
    far = _motion()
    far.positions_m[2, 0, 5] = (0, 0, 25)
    with pytest.raises(KinectError, match=r"frame 2: body slot 1, joint \w+: position 25 m"):
        write_take(tmp_path / "far.ktake", far)
    for state in (7, -1):
        bad = _motion()
        bad.states[1, 0, 3] = state
        with pytest.raises(KinectError, match=f"frame 1: .*tracking state {state} is not 0, 1 or 2"):
            write_take(tmp_path / f"s{state}.ktake", bad)
    assert not list(tmp_path.glob("*.ktake.*"))


@pytest.mark.parametrize("field, value, message", [
    ("states", 7, r"joint \w+: tracking state 7 is not 0, 1 or 2"),
    ("states", -1, r"joint \w+: tracking state -1 is not 0, 1 or 2"),
    ("positions_m", 1e20, r"joint \w+: position .* beyond 20 m"),
    ("positions_m", np.inf, r"joint \w+: a coordinate is not a finite number"),
])
def test_r21_take_with_values_out_of_bounds_is_refused(tmp_path, field, value, message):
    path = tmp_path / "t.ktake"
    write_take(path, _motion())
    rewrite_record(path, 1, **{field: value})
    with pytest.raises(KinectError, match=r"\(frame 1\): body slot 1, " + message) as e:
        open_recording(path)
    one_line_error(e, path)
    # Flipped by damage rather than written so, the same value is a checksum mismatch.
    damaged = tmp_path / "d.ktake"
    write_take(damaged, _motion())
    with open_take(damaged) as take:
        at = take.data_offset + take.record_size + take._records.dtype.fields["states"][1]
    raw = bytearray(damaged.read_bytes())
    raw[at] = 7
    damaged.write_bytes(bytes(raw))
    with pytest.raises(KinectError, match=r"\(frame 1\): checksum mismatch"):
        open_recording(damaged)


def test_take_clock_jump_over_an_hour_is_refused(tmp_path):
    times = np.array([0, 1 / 30, 2 / 30, 4000.0])
    with pytest.raises(KinectError, match="frame 3"):
        write_take(tmp_path / "t.ktake", _motion(times_s=times))


def test_take_gap_is_reported_not_refused(tmp_path):
    path = tmp_path / "gap.ktake"
    times = np.concatenate([np.arange(10) / 30.0, 100 + np.arange(10) / 30.0])
    write_take(path, _motion(times_s=times, frames=20))
    lines = []
    motion = open_recording(path, report=lines.append)
    assert motion.n_frames == 20
    assert len(lines) == 1 and "1 gap" in lines[0] and "before frame 10" in lines[0]


# -- file kinds: R05, R06 ----------------------------------------------------------------------

@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs on this system")
@pytest.mark.parametrize("fmt", [None, "ktake", "utkinect"])
def test_r05_fifo_is_one_line_without_blocking(tmp_path, fmt):
    path = tmp_path / "x.ktake"
    os.mkfifo(path)
    with pytest.raises(KinectError, match="FIFO") as e:
        open_recording(path, fmt=fmt)
    one_line_error(e, path)
    with pytest.raises(KinectError, match="FIFO"):
        open_take(path)
    with pytest.raises(KinectError, match="FIFO"):
        read_dataset(path)


@pytest.mark.skipif(not os.path.exists("/dev/zero"), reason="no /dev/zero")
def test_r06_symlink_to_a_device_is_refused(tmp_path):
    path = tmp_path / "z.txt"
    path.symlink_to("/dev/zero")
    for read in (open_recording, open_take, read_dataset):
        with pytest.raises(KinectError, match="device") as e:
            read(path)
        one_line_error(e, path)


def test_folder_is_one_line(tmp_path):
    for read in (open_recording, open_take, read_dataset):
        with pytest.raises(KinectError, match="folder") as e:
            read(tmp_path)
        one_line_error(e, tmp_path)


def test_limits_clock_rules():
    assert limits.clock_problem(np.arange(5) / 30.0) is None
    assert limits.clock_problem(np.array([0, 1, np.nan]))[0] == 2
    assert limits.clock_problem(np.array([0, 1, 0.5]))[0] == 2
    assert limits.clock_problem(np.array([0, 1, 1e9]))[0] == 2
    assert "median" in limits.clock_problem(np.arange(5) * 1e-9)[1]
    assert limits.clock_problem(np.arange(5) * 1e-9, median=False) is None
    np.testing.assert_array_equal(limits.clock_gaps(np.array([0, .1, .2, 500, 500.1])), [3])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert limits.far_position(np.array([[[1e308, 1e308, 0]]]))[0] == (0, 0)
        assert limits.far_position(np.array([[[np.nan, 0, 0], [1, 2, 3]]])) is None


def test_demo_take_passes_every_bound():
    path = Path(__file__).resolve().parents[1] / "resources" / "demo_salsa.ktake"
    if not path.is_file():
        pytest.skip("resources/demo_salsa.ktake not found")
    lines = []
    motion = open_recording(path, report=lines.append)
    assert motion.n_frames > 0 and not lines


def test_healthy_repro_take_opens():
    path = repro("r_demo3s.ktake")
    assert open_recording(path).n_frames == 90


# -- dataset files: R02, R08, R11, R21 ---------------------------------------------------------

def test_r02_frame_index_jump_is_located():
    path = repro("r02_utk_index_jump.txt")
    with pytest.raises(KinectError, match=r":560: time jumps .* more than 3600 s") as e:
        open_recording(path)
    one_line_error(e, path)


@pytest.mark.parametrize("name, message", [
    ("r11_utk_1e308.txt", r":6: joint HipCenter: position 1e\+308 m from the sensor"),
    ("r11_keraal_quat_1e308.txt", r":6: joint 1: quaternion norm inf is not 1"),
])
def test_r11_huge_numbers_are_located_without_numpy_warnings(name, message):
    path = repro(name)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(KinectError, match=message) as e:
            open_recording(path)
    one_line_error(e, path)


def _utk_lines(path: Path, n: int = 40) -> list[str]:
    return path.read_text().splitlines()[:n]


@pytest.mark.parametrize("token, message", [
    ("1_000", r"'_' is not part of a number"),
    ("１２", r"'１' is not part of a number"),
    ("1e20", r"position 1e\+20 m from the sensor, beyond 20 m"),
    ("25", r"position 25.* m from the sensor, beyond 20 m"),
    ("inf", r"'inf' is not a finite number"),
    ("nan", r"'nan' is not a finite number"),
    ("1e308", r"position 1e\+308 m"),
])
def test_r21_odd_numbers_are_one_rule_in_every_text_reader(tmp_path, token, message):
    utk = data("utkinect-action3d/joints_s01_e01.txt") if (
        DATA / "utkinect-action3d/joints_s01_e01.txt").is_file() else None
    msr = data("msr-action3d/a01_s01_e01_skeleton3D.txt")
    cases = []
    if utk is not None:
        lines = _utk_lines(utk)
        fields = lines[10].split()
        fields[2] = token
        lines[10] = " ".join(fields)
        cases.append(("utk.txt", lines, 11))
    lines = msr.read_text().splitlines()[:200]
    fields = lines[30].split()
    fields[1] = token
    lines[30] = " ".join(fields)
    cases.append(("msr.txt", lines, 31))
    for name, lines, line in cases:
        path = tmp_path / name
        path.write_text("\n".join(lines) + "\n", encoding="utf-8")
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            with pytest.raises(KinectError, match=message) as e:
                open_recording(path)
        assert f"{path}:{line}:" in one_line_error(e, path)


def test_r08_byte_order_mark_is_accepted(tmp_path):
    source = data("msrc-12/P1_1_1_p06.csv")
    path = tmp_path / "bom.csv"
    path.write_bytes(b"\xef\xbb\xbf" + source.read_bytes())
    assert open_recording(path).n_frames == open_recording(source).n_frames


def test_dataset_gap_is_reported(tmp_path):
    source = data("msrc-12/P1_1_1_p06.csv")
    lines = source.read_text().splitlines()
    fields = [line.split() for line in lines]
    for row in fields[500:]:
        row[0] = str(int(row[0]) + 120_000_000)  # two minutes later
    path = tmp_path / "gap.csv"
    path.write_text("\n".join(" ".join(row) for row in fields) + "\n")
    found = []
    motion = open_recording(path, report=found.append)
    assert motion.n_frames == len(lines)
    assert any("1 gap" in line and "before frame 500" in line for line in found)


# -- a sensor's floor plane is a plane or none ---------------------------------------------------

@pytest.mark.parametrize("plane, ok", [
    ((0, 1, 0, 0.95), True), ((0, 0, 0, 0), True), ((np.nan,) * 4, True),
    ((0, 0.999, 0.04, -1.2), True), ((1e30, 1, 0, 0.95), False), ((0, 1, 0, 25), False),
    ((0, np.inf, 0, 0), False), ((0, 1, np.nan, 0), False), ((0, -21, 0, 0), False),
])
def test_limits_floor_plane_rule(plane, ok):
    planes = np.array([(0, 1, 0, 1), plane], dtype=np.float32)
    found = limits.bad_floor_plane(planes)
    assert (found is None) == ok
    if not ok:
        assert found[0] == 1 and "floor plane" in found[1]


def _with_floor(frames=4):
    m = _motion(frames=frames)
    return dataclasses.replace(m, floor_planes=np.tile(np.float32([0, 1, 0, 0.95]), (frames, 1)))


def test_take_with_a_floor_plane_that_is_none_is_refused_at_its_frame(tmp_path):
    bad = _with_floor()
    bad.floor_planes[2] = (1e30, 1, 0, 0.95)
    with pytest.raises(KinectError, match=r"frame 2: floor plane \(1e\+30, 1, 0, 0.95\): not four"):
        write_take(tmp_path / "w.ktake", bad)
    path = tmp_path / "t.ktake"
    write_take(path, _with_floor())
    rewrite_record(path, 2, floor_planes=(0, 1, 0, 1e30))
    with pytest.raises(KinectError, match=r"\(frame 2\): floor plane \(0, 1, 0, 1e\+30\)") as e:
        open_recording(path)
    one_line_error(e, path)


def test_a_live_floor_plane_that_is_none_becomes_nan():
    from types import SimpleNamespace

    from kinect.nite import nite_floor_plane

    def plane(point, normal):
        xyz = lambda v: SimpleNamespace(x=v[0], y=v[1], z=v[2])  # noqa: E731
        return SimpleNamespace(point=xyz(point), normal=xyz(normal))

    good = nite_floor_plane(plane((0, -950, 2000), (0, 1, 0)), 1.0)
    assert np.isfinite(good).all() and abs(good[3]) < 2
    assert np.isnan(nite_floor_plane(plane((0, -1e9, 0), (0, 1, 0)), 1.0)).all()
    assert np.isnan(nite_floor_plane(plane((0, -950, 0), (0, 0, 0)), 1.0)).all()


# -- an orientation is a unit quaternion or none -------------------------------------------------

def _with_orientations(frames=4):
    m = _motion(frames=frames)
    Q = np.zeros(m.positions_m.shape[:3] + (4,), np.float32)
    Q[..., 3] = 1
    Q[:, :, 4] = np.nan  # a joint without an orientation
    return dataclasses.replace(m, orientations_abs=Q)


@pytest.mark.parametrize("q, message", [
    ((1e30, 0, 0, 1), r"norm 1e\+30"), ((0, 0, 0, 0), "norm 0,"), ((0.5, 0, 0, 0.5), "norm 0.7071"),
    ((np.nan, 0, 0, 1), "norm nan"),
])
def test_take_orientation_that_is_no_unit_quaternion_is_refused(tmp_path, q, message):
    bad = _with_orientations()
    bad.orientations_abs[1, 0, 7] = q
    pattern = r"frame 1: body slot 1, joint \w+: orientations_abs quaternion of " + message
    with pytest.raises(KinectError, match=pattern):
        write_take(tmp_path / "w.ktake", bad)
    path = tmp_path / "t.ktake"
    write_take(path, _with_orientations())
    with open_take(path) as take:
        Q = take.motion.orientations_abs[1].copy()
    Q[0, 7] = q
    rewrite_record(path, 1, orientations_abs=Q)
    with pytest.raises(KinectError, match=r"\(frame 1\): body slot 1, joint \w+: orientations_abs"
                                          r" quaternion of " + message) as e:
        open_recording(path)
    one_line_error(e, path)


def test_limits_orientation_rule():
    Q = np.array([[0, 0, 0, 1], [np.nan] * 4, [0, 0.6, 0, 0.8], [0, 0, 0, 1.0005]])
    assert limits.bad_orientation(Q) is None
    assert limits.bad_orientation(np.vstack([Q, [0, 0, 0, 1.01]]))[0] == (4,)

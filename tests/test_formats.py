"""Export formats: the tidy CSV, C3D (read back by the c3d package and by ezc3d), the raw copy."""

from __future__ import annotations

import csv
import hashlib
import io
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from convert.errors import OutputExists
from convert.motion import INFERRED, NOT_TRACKED, TRACKED, Motion
from convert.pipeline import Cancelled
from convert.skeleton import JointSet
from convert.timing import dancers
from kinect.errors import KinectError
from kinect.library.formats import (C3D_UNITS, CSV_COLUMNS, MAX_POSITION_M, _fixed6, c3d_frames,
                                    copy_raw, write_c3d, write_csv)
from kinect.recordings import open_recording
from resources import DEMO_TAKE

STATE_WORDS = {TRACKED: "tracked", INFERRED: "inferred", NOT_TRACKED: "missing"}


@pytest.fixture(scope="module")
def demo() -> Motion:
    return open_recording(DEMO_TAKE)


@pytest.fixture(scope="module")
def msrc12(data_dir) -> Motion:
    """A real Kinect v1 recording with a 2 s hole and uneven frame times."""
    return open_recording(data_dir / "msrc-12" / "P1_1_1_p06.csv")


def _three_slot_motion() -> Motion:
    """Slot 0 empty throughout, slots 1 and 2 dancers; missing, inferred and absent frames;
    a joint name that needs quoting in CSV."""
    names = ("Root", "Spine", 'Hand, "left"')
    js = JointSet("test", names, np.array([-1, 0, 1]), np.array([0, 1, 2]))
    frames = 6
    rng = np.random.default_rng(3)
    p = rng.uniform(-3, 3, size=(frames, 3, 3, 3)).astype(np.float32)
    p[:, 0] = np.nan
    states = np.full((frames, 3, 3), TRACKED, dtype=np.int8)
    states[:, 0] = NOT_TRACKED
    p[2, 1, 2] = np.nan
    states[2, 1, 2] = NOT_TRACKED
    states[3, 2, 1] = INFERRED
    p[4, 2, 0] = [-0.0000004, 1e-7, -2.5]  # rounds to -0.000000: written 0.000000
    body_ids = np.array([[0, 7, 9]] * frames, dtype=np.uint64)
    body_ids[5, 2] = 0  # dancer 2 leaves for the last frame
    times = np.arange(frames) * 0.0333 + 12.5
    return Motion(js, p, states, times, body_ids)


def _read_csv(path: Path) -> list[dict]:
    with open(path, newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def _expected_rows(motion: Motion):
    """(time_s, body, joint, position or None, state) in the CSV's order."""
    for f in range(motion.n_frames):
        for k, slot in enumerate(dancers(motion), 1):
            if motion.body_ids[f, slot] == 0:
                continue
            for j, name in enumerate(motion.joint_set.names):
                p = motion.positions_m[f, slot, j]
                s = int(motion.states[f, slot, j])
                seen = bool(np.isfinite(p).all()) and s != NOT_TRACKED
                yield (motion.times_s[f], k, name, p if seen else None,
                       STATE_WORDS[s] if seen else "missing")


def _check_csv(motion: Motion, path: Path) -> int:
    header = path.read_bytes().split(b"\n", 1)[0].decode()
    assert header == ",".join(CSV_COLUMNS) == "time_s,body,joint,x_m,y_m,z_m,state"
    rows = _read_csv(path)
    expected = list(_expected_rows(motion))
    assert len(rows) == len(expected)
    for row, (t, k, name, p, state) in zip(rows, expected):
        assert abs(float(row["time_s"]) - t) <= 5e-7
        assert row["body"] == str(k) and row["joint"] == name and row["state"] == state
        if p is None:
            assert row["x_m"] == row["y_m"] == row["z_m"] == ""
        else:
            got = np.array([float(row[c]) for c in ("x_m", "y_m", "z_m")])
            np.testing.assert_allclose(got, p.astype(np.float64), rtol=0, atol=5.01e-7)
    return len(rows)


def test_csv_rows_exact_on_a_synthetic_take(tmp_path):
    motion = _three_slot_motion()
    written = write_csv(motion, tmp_path / "t.csv")
    n = _check_csv(motion, tmp_path / "t.csv")
    # 6 frames of dancer 1 and 5 of dancer 2 (slot 0 never held a dancer), 3 joints each.
    assert n == (6 + 5) * 3
    data = (tmp_path / "t.csv").read_bytes()
    assert written.size == len(data) and written.sha256 == hashlib.sha256(data).hexdigest()
    rows = _read_csv(tmp_path / "t.csv")
    # Slot 1 is dancer 1, slot 2 dancer 2, as the BVH files number them.
    assert [r["body"] for r in rows[:6]] == ["1"] * 3 + ["2"] * 3
    assert rows[2 * 6 + 2]["state"] == "missing"  # frame 2, dancer 1, the hand
    assert rows[3 * 6 + 3 + 1]["state"] == "inferred"  # frame 3, dancer 2, the spine
    assert b'"Hand, ""left"""' in data
    assert b"-0.000000" not in data and b"\r" not in data and data.endswith(b"\n")


def test_csv_of_the_demo_and_a_real_recording(tmp_path, demo, msrc12):
    for name, motion in (("demo", demo), ("msrc12", msrc12)):
        write_csv(motion, tmp_path / f"{name}.csv")
        n_rows = _check_csv(motion, tmp_path / f"{name}.csv")
        # A row per joint of each frame a dancer is in: MSRC-12 loses its dancer for 20 frames.
        present = (motion.body_ids[:, dancers(motion)] != 0).sum()
        assert n_rows == present * len(motion.joint_set)
    assert present < msrc12.n_frames


def test_csv_reads_with_pandas_as_is(tmp_path, demo):
    pd = pytest.importorskip("pandas", reason="pandas (a test dependency: pip install -e .[test]) is missing")
    write_csv(_three_slot_motion(), tmp_path / "t.csv")
    df = pd.read_csv(tmp_path / "t.csv")
    assert list(df.columns) == list(CSV_COLUMNS)
    assert df["x_m"].dtype == np.float64 and df["x_m"].isna().sum() == 1
    assert set(df["state"]) == {"tracked", "inferred", "missing"}


def test_a_damaged_position_is_missing_and_said(tmp_path):
    motion = _three_slot_motion()
    motion.positions_m[1, 1, 0] = [2e7, 0, 0]
    lines = []
    write_csv(motion, tmp_path / "t.csv", report=lines.append)
    row = _read_csv(tmp_path / "t.csv")[6]  # frame 1, dancer 1, Root
    assert (row["joint"], row["x_m"], row["state"]) == ("Root", "", "missing")
    assert len(lines) == 1 and "t.csv" in lines[0] and "1 joint positions" in lines[0]
    assert f"{MAX_POSITION_M:g} m" in lines[0]


def test_csv_cancelled_writes_nothing(tmp_path, demo):
    with pytest.raises(Cancelled):
        write_csv(demo, tmp_path / "t.csv", cancelled=lambda: True)
    assert list(tmp_path.iterdir()) == []


def test_csv_never_overwrites_unasked(tmp_path, demo):
    (tmp_path / "t.csv").write_text("mine")
    with pytest.raises(OutputExists):
        write_csv(demo, tmp_path / "t.csv")
    assert (tmp_path / "t.csv").read_text() == "mine"
    write_csv(demo, tmp_path / "t.csv", overwrite=True)
    assert (tmp_path / "t.csv").read_text().startswith("time_s,")


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(min_value=-999_999.0, max_value=999_999.0, width=32), min_size=1,
                max_size=50))
def test_fixed6_is_the_value_to_a_micrometre(values):
    v = np.array(values, dtype=np.float32)
    text = _fixed6(v)
    for value, row in zip(v, text):
        s = bytes(row[row != 0]).decode()
        assert s.count(".") == 1 and len(s.split(".")[1]) == 6
        assert abs(float(s) - float(value)) <= 5e-7 + abs(float(value)) * 1e-15


def test_no_dancer_nothing_to_export(tmp_path):
    motion = _three_slot_motion()
    motion.body_ids[:] = 0
    for write in (write_csv, write_c3d):
        with pytest.raises(KinectError, match="no dancer"):
            write(motion, tmp_path / "x")


# -- C3D ----------------------------------------------------------------------------------------

def test_c3d_frames_placed_by_time():
    slot, kept = c3d_frames(np.array([0.0, 0.033, 0.034, 0.1, 0.2, 0.2]), 30.0)
    assert slot.tolist() == [0, 1, 1, 3, 6, 6]
    # 0.033 is nearer 1/30 than 0.034; of two equal times the first stays.
    assert kept.tolist() == [True, True, False, True, True, False]


def _read_with_c3d_package(path: Path):
    import c3d

    with open(path, "rb") as f, warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "no analog data": there is none, by design
        reader = c3d.Reader(f)
        frames = np.array([points for _, points, _ in reader.read_frames()])
        return (reader.point_rate, [label.strip() for label in reader.point_labels],
                reader.get("POINT:UNITS").string_value.strip(), frames)


def _expected_c3d(motion: Motion):
    """(labels, (frames, points, 3) mm with NaN for missing) as the module docstring says."""
    bodies = dancers(motion)
    slot, kept = c3d_frames(motion.times_s, motion.fps_nominal)
    names = motion.joint_set.names
    labels = [f"dancer{k}:{n}" for k in range(1, len(bodies) + 1) for n in names]
    expected = np.full((slot.max() + 1, len(bodies) * len(names), 3), np.nan)
    for k, body in enumerate(bodies):
        for f in np.flatnonzero(kept & (motion.body_ids[:, body] != 0)):
            for j in range(len(names)):
                p = motion.positions_m[f, body, j]
                if np.isfinite(p).all() and motion.states[f, body, j] != NOT_TRACKED:
                    expected[slot[f], k * len(names) + j] = p.astype(np.float64) * 1000.0
    return labels, expected


@pytest.mark.parametrize("which", ["demo", "msrc12"])
def test_c3d_read_back_by_both_libraries(tmp_path, which, request):
    import ezc3d

    motion = request.getfixturevalue(which)
    lines = []
    written = write_c3d(motion, tmp_path / "t.c3d", report=lines.append, software="dancecap 9")
    assert written.sha256 == hashlib.sha256((tmp_path / "t.c3d").read_bytes()).hexdigest()
    labels, expected = _expected_c3d(motion)
    missing = np.isnan(expected[..., 0])
    if which == "msrc12":
        # The 2 s hole is frames of missing points, not stretched or interpolated.
        assert missing.all(axis=1).sum() >= 55
    rate, got_labels, units, frames = _read_with_c3d_package(tmp_path / "t.c3d")
    assert rate == motion.fps_nominal and got_labels == labels and units == C3D_UNITS == "mm"
    assert frames.shape[:2] == expected.shape[:2]
    assert (frames[..., 3][missing] == -1).all() and (frames[..., 3][~missing] == 0).all()
    np.testing.assert_allclose(frames[..., :3][~missing], expected[~missing], rtol=1e-6, atol=1e-3)

    c3d = ezc3d.c3d(str(tmp_path / "t.c3d"))
    params = c3d["parameters"]
    assert params["POINT"]["RATE"]["value"][0] == motion.fps_nominal
    assert params["POINT"]["UNITS"]["value"] == ["mm"]
    assert params["POINT"]["LABELS"]["value"] == labels
    assert params["SUBJECTS"]["LABEL_PREFIXES"]["value"] == [
        f"dancer{k}:" for k in range(1, len(dancers(motion)) + 1)]
    assert params["MANUFACTURER"]["SOFTWARE"]["value"] == ["dancecap 9"]
    assert params["DANCECAP"]["FIRST_TIME_S"]["value"][0] == pytest.approx(motion.times_s[0])
    points = c3d["data"]["points"][:3].transpose(2, 1, 0)  # (frames, points, 3)
    assert np.isnan(points[missing]).all()
    # float32 in the file: equal to the float32 of the millimetres.
    np.testing.assert_array_equal(points[~missing],
                                  expected[~missing].astype(np.float32).astype(np.float64))
    assert (c3d["data"]["meta_points"]["residuals"][0].T[missing] == -1).all()


def test_c3d_says_frames_left_out(tmp_path):
    motion = _three_slot_motion()
    times = motion.times_s.copy()
    times[3] = times[2] + 0.001  # two frames on one C3D frame
    motion = Motion(motion.joint_set, motion.positions_m, motion.states, times, motion.body_ids)
    lines = []
    write_c3d(motion, tmp_path / "t.c3d", report=lines.append)
    assert len(lines) == 1 and "t.c3d: 1 recorded frames share a C3D frame" in lines[0]


def test_c3d_never_overwrites_unasked_and_leaves_no_temporary_file(tmp_path, demo):
    (tmp_path / "t.c3d").write_text("mine")
    with pytest.raises(OutputExists):
        write_c3d(demo, tmp_path / "t.c3d")
    write_c3d(demo, tmp_path / "u.c3d")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.c3d", "u.c3d"]
    assert (tmp_path / "t.c3d").read_text() == "mine"


def test_c3d_export_removes_the_ezc3d_file_a_killed_export_left(tmp_path, demo):
    from tests.test_fileio import _dead_pid

    left = tmp_path / f".u.c3d.{_dead_pid()}-0123abcd.tmp.c3d"
    left.write_bytes(b"half a C3D file")
    write_c3d(demo, tmp_path / "u.c3d")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["u.c3d"]


# -- raw ----------------------------------------------------------------------------------------

def test_raw_copy_is_byte_for_byte(tmp_path):
    original = DEMO_TAKE.read_bytes()
    digest = hashlib.sha256(original).hexdigest()
    lines = []
    written = copy_raw(DEMO_TAKE, tmp_path / "copy.ktake", recorded_sha256=digest,
                       report=lines.append)
    assert (tmp_path / "copy.ktake").read_bytes() == original
    assert (written.sha256, written.size) == (digest, len(original)) and lines == []
    with pytest.raises(OutputExists):
        copy_raw(DEMO_TAKE, tmp_path / "copy.ktake")


def test_raw_copy_of_a_take_changed_since_recording_says_so(tmp_path):
    copy_raw(DEMO_TAKE, tmp_path / "copy.ktake", recorded_sha256="0" * 64,
             report=(lines := []).append)
    assert len(lines) == 1 and str(DEMO_TAKE) in lines[0] and "no longer matches" in lines[0]


def test_raw_copy_of_a_missing_take_is_one_line(tmp_path):
    with pytest.raises(KinectError) as info:
        copy_raw(tmp_path / "gone.ktake", tmp_path / "copy.ktake")
    assert "gone.ktake" in str(info.value) and "\n" not in str(info.value)
    assert not (tmp_path / "copy.ktake").exists()


def test_csv_text_is_utf8_without_bom(tmp_path):
    motion = _three_slot_motion()
    motion = Motion(JointSet("t", ("Cadera", "Espalda", "Mañeca"), np.array([-1, 0, 1]),
                             np.array([0, 1, 2])),
                    motion.positions_m, motion.states, motion.times_s, motion.body_ids)
    write_csv(motion, tmp_path / "t.csv")
    text = (tmp_path / "t.csv").read_bytes()
    assert not text.startswith(b"\xef\xbb\xbf")
    assert "Mañeca" in io.TextIOWrapper(io.BytesIO(text), encoding="utf-8").read()


def test_c3d_of_a_clock_that_jumps_is_refused(tmp_path):
    motion = _three_slot_motion()
    times = motion.times_s.copy()
    times[-1] = times[0] + 86_400.0  # a day later: 2.6 million empty frames
    motion = Motion(motion.joint_set, motion.positions_m, motion.states, times, motion.body_ids)
    with pytest.raises(KinectError, match="mostly empty frames; not written"):
        write_c3d(motion, tmp_path / "t.c3d")
    assert list(tmp_path.iterdir()) == []

"""kinect.datasets: the real recordings in ../shared/data, and broken or synthetic files."""

from __future__ import annotations

import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

from convert.motion import INFERRED, NOT_TRACKED, TRACKED
from convert.rotations import quat_valid
from convert.skeleton import KINECT_V1
from kinect.datasets import FORMATS, read_dataset, sniff_format
from kinect.errors import KinectError

# (file, format, frames) from the folders' READMEs.
REAL = [
    ("utkinect-action3d/joints_s01_e01.txt", "utkinect", 560),
    ("utkinect-action3d/joints_s02_e01.txt", "utkinect", 597),
    ("utkinect-action3d/joints_s05_e02.txt", "utkinect", 534),
    ("msrc-12/P1_1_1_p06.csv", "msrc12", 1027),
    ("msrc-12/P1_1_1_p19.csv", "msrc12", 1320),
    ("msrc-12/P1_1_1_p22.csv", "msrc12", 943),
    ("msr-action3d/a01_s01_e01_skeleton3D.txt", "msr_action3d", 54),
    ("msr-action3d/a05_s03_e01_skeleton3D.txt", "msr_action3d", 34),
    ("msr-action3d/a10_s02_e02_skeleton3D.txt", "msr_action3d", 25),
    ("msr-action3d/a13_s09_e02_skeleton3D.txt", "msr_action3d", 38),
    ("msr-action3d/a14_s05_e01_skeleton3D.txt", "msr_action3d", 27),
    ("msr-action3d/a16_s06_e01_skeleton3D.txt", "msr_action3d", 38),
    ("msr-action3d/a19_s07_e01_skeleton3D.txt", "msr_action3d", 44),
    ("msr-action3d/a20_s08_e02_skeleton3D.txt", "msr_action3d", 54),
    ("precog-2016/Seq1_1.csv", "precog", 232),
    ("precog-2016/Seq2_1.csv", "precog", 147),
    ("precog-2016/Seq2_10.csv", "precog", 206),
    ("precog-2016/Seq3_5.csv", "precog", 142),
    ("precog-2016/Seq5_12.csv", "precog", 204),
    ("precog-2016/Seq6_9.csv", "precog", 317),
    ("keraal/G3-Kinect-CTK-P1T1-Unknown-C-0.txt", "keraal", 197),
    ("keraal/G3-Kinect-ELK-P1T1-Unknown-C-0.txt", "keraal", 193),
    ("keraal/positions_only/Assis1Maxime_SkeletonSequence1.txt", "keraal", 317),
    ("keraal/G3-Vicon-CTK-P1T1-Unknown-C-0.txt", "keraal_vicon", 390),
    ("keraal/G3-Vicon-ELK-P1T1-Unknown-C-0.txt", "keraal_vicon", 385),
    ("labanotation-kinect2/joints.csv", "labanotation", 371),
    ("labanotation-kinect2/Ges01_wavehand.csv", "labanotation", 154),
    ("labanotation-kinect2/Ges02_balancinghands.csv", "labanotation", 161),
    ("labanotation-kinect2/Ges03_drawlines.csv", "labanotation", 213),
    ("labanotation-kinect2/Ges04_comehere.csv", "labanotation", 172),
]
EMPTY_TAKES = {"msr-action3d/a13_s09_e02_skeleton3D.txt", "precog-2016/Seq2_10.csv"}
SENSORS = {"utkinect": "kinect_v1", "msrc12": "kinect_v1", "msr_action3d": "kinect_v1",
           "precog": "kinect_v1", "keraal": "kinect_v2", "keraal_vicon": "vicon",
           "labanotation": "kinect_v2"}
NOT_RECORDINGS = [
    "README.md", "utkinect-action3d/README.md", "utkinect-action3d/actionLabel.txt",
    "msr-action3d/files_used_in_cvpr12_paper.txt", "keraal/README.md",
    "cmu-bvh-subject131/131_01.bvh", "cmu-bvh-subject131/131_02.bvh",
    "cmu-bvh-salsa-scaled/60_10_scaled.bvh", "cmu-bvh-salsa-scaled/61_10_scaled.bvh",
]
KINECT_FILES = [r for r in REAL if r[1] != "keraal_vicon" and r[0] not in EMPTY_TAKES]


def _ids(rows):
    return [r[0].split("/")[-1] for r in rows]


@pytest.fixture(scope="module")
def motions(data_dir):
    """Every real file, read once."""
    return {name: read_dataset(data_dir / name) for name, _, _ in REAL}


# ------------------------------------------------------------ real files

@pytest.mark.parametrize("name, fmt, frames", REAL, ids=_ids(REAL))
def test_real_file_loads(data_dir, motions, name, fmt, frames):
    assert sniff_format(data_dir / name) == fmt
    m = motions[name]
    assert m.n_frames == frames and m.n_bodies == 1
    assert m.meta["format"] == fmt and m.meta["sensor"] == SENSORS[fmt]
    assert m.meta["source"] == str(data_dir / name)
    assert m.times_s[0] == 0 and np.all(np.diff(m.times_s) >= 0)
    missing = np.isnan(m.positions_m).any(axis=-1)
    assert np.array_equal(missing, m.states == NOT_TRACKED)
    assert not np.any(m.positions_m == 0, axis=-1).all(axis=-1).any(), "zeros must become NaN"
    assert set(np.unique(m.body_ids)) <= {0, 1}
    assert np.array_equal(m.body_ids[:, 0] == 1, (~missing[:, 0]).any(axis=1))
    if name in EMPTY_TAKES:
        assert missing.all() and not m.body_ids.any()


@pytest.mark.parametrize("name", NOT_RECORDINGS)
def test_not_a_recording(data_dir, name):
    path = data_dir / name
    assert sniff_format(path) is None
    with pytest.raises(KinectError, match="not a recognised recording") as err:
        read_dataset(path)
    assert str(err.value).startswith(f"{path}:")
    assert all(fmt in str(err.value) for fmt in FORMATS)


@pytest.mark.parametrize("name, fmt, frames", KINECT_FILES, ids=_ids(KINECT_FILES))
def test_kinect_skeleton_is_plausible(motions, name, fmt, frames):
    m = motions[name]
    p = m.positions_m[:, 0].astype(np.float64)
    js = m.joint_set

    def at(joint):
        return p[:, js.index(joint)]

    thigh = np.linalg.norm(at("KneeLeft") - at("HipLeft"), axis=-1)
    # The early MSR tracker and MSRC-12 place the hips high: thighs up to 0.62 m.
    assert 0.28 < np.nanmedian(thigh) < 0.65
    # Facing the sensor, the subject's left is at smaller x; the head is on top.
    assert np.nanmedian(at("ShoulderLeft")[:, 0] - at("ShoulderRight")[:, 0]) < -0.1
    assert np.nanmedian(at("HipLeft")[:, 0] - at("HipRight")[:, 0]) < -0.05
    assert np.nanmedian(at("Head")[:, 1] - at("FootLeft")[:, 1]) > 1.0
    assert 0.5 < np.nanmedian(p[..., 2]) < 4.5


def test_utkinect_duplicates_and_frame_index(data_dir, motions):
    for name, distinct, first, last in (("joints_s01_e01.txt", 545, 190, 2290),
                                        ("joints_s02_e01.txt", 587, 174, 3490),
                                        ("joints_s05_e02.txt", 526, 114, 3038)):
        m = motions[f"utkinect-action3d/{name}"]
        index = m.frame_values["frame_index"]
        assert len(np.unique(index)) == distinct
        assert m.meta["duplicate_frames"] == m.n_frames - distinct
        assert (index[0], index[-1]) == (first, last)
        np.testing.assert_allclose(m.times_s, (index - first) / 30)
        assert m.meta["timing"] == "assumed 30 fps"
    slow = read_dataset(data_dir / "utkinect-action3d/joints_s01_e01.txt", fps_in=15)
    normal = motions["utkinect-action3d/joints_s01_e01.txt"]
    np.testing.assert_allclose(slow.times_s, 2 * normal.times_s)
    assert slow.fps_nominal == 15 and slow.meta["timing"] == "assumed 15 fps"


def test_msrc12_gap_and_leading_zero_frames(motions):
    for name, leading in (("P1_1_1_p06.csv", 20), ("P1_1_1_p19.csv", 20), ("P1_1_1_p22.csv", 26)):
        m = motions[f"msrc-12/{name}"]
        assert not m.body_ids[:leading].any() and m.body_ids[leading:].all()
        assert (m.states[:leading] == NOT_TRACKED).all()
        assert (m.states[leading:] == TRACKED).all()
        assert m.meta["timing"] == "timestamps"
        assert 0.030 < np.median(np.diff(m.times_s)) < 0.036
    m = motions["msrc-12/P1_1_1_p06.csv"]
    steps = np.diff(m.times_s)
    assert steps.argmax() == 334  # between file lines 335 and 336
    assert steps.max() == pytest.approx(2.03, abs=0.01)
    assert m.times_s[-1] == pytest.approx(37.133717)
    assert m.meta["first_timestamp"] == 642926216


def test_msrc12_fps_in_sets_only_nominal_rate(data_dir, motions):
    m = read_dataset(data_dir / "msrc-12/P1_1_1_p22.csv", fps_in=25)
    assert m.fps_nominal == 25
    np.testing.assert_array_equal(m.times_s, motions["msrc-12/P1_1_1_p22.csv"].times_s)


def _raw_msr(path):
    return np.array(path.read_text().split(), dtype=np.float64).reshape(-1, 20, 4)


def test_msr_action3d_reorder_and_confidence(data_dir, motions):
    name = "msr-action3d/a01_s01_e01_skeleton3D.txt"
    raw, m = _raw_msr(data_dir / name), motions[name]
    # MSR joint 20 is the head, 7 the hip centre.
    head, hip = KINECT_V1.index("Head"), KINECT_V1.index("HipCenter")
    np.testing.assert_allclose(m.positions_m[:, 0, head], raw[:, 19, :3], atol=1e-6)
    np.testing.assert_allclose(m.positions_m[:, 0, hip], raw[:, 6, :3], atol=1e-6)
    assert np.array_equal(m.states[:, 0, head], np.where(raw[:, 19, 3] > 0, TRACKED, INFERRED))
    # The MSR tracker fits fixed bone lengths: a wrong reorder would make them vary.
    p = m.positions_m[:, 0].astype(np.float64)
    bones = KINECT_V1.bones
    lengths = np.linalg.norm(p[:, bones[:, 1]] - p[:, bones[:, 0]], axis=-1)
    assert lengths.std(axis=0).max() < 0.015


def test_msr_action3d_zero_joints_are_missing_whatever_the_confidence(data_dir, motions):
    name = "msr-action3d/a20_s08_e02_skeleton3D.txt"
    raw, m = _raw_msr(data_dir / name), motions[name]
    zero = (raw[..., :3] == 0).all(axis=-1)
    assert zero.any()
    assert np.count_nonzero(m.states == NOT_TRACKED) == np.count_nonzero(zero)
    assert m.state_fractions()["inferred"].sum() > 0


def test_precog_action_ids(motions):
    expected = {"Seq1_1.csv": [1, 2, 5, 6, 3], "Seq2_1.csv": [1, 6, 2, 5, 3],
                "Seq3_5.csv": [1, 4, 6, 7, 3], "Seq5_12.csv": [7, 5, 1, 4, 6],
                "Seq6_9.csv": [7, 5, 3, 8, 6], "Seq2_10.csv": [1, 6, 2, 5, 3]}
    for name, ids in expected.items():
        action = motions[f"precog-2016/{name}"].frame_values["action_id"]
        runs = action[np.r_[True, np.diff(action) != 0]]
        assert runs[runs != 0].tolist() == ids


def test_precog_columns_follow_the_header(tmp_path, data_dir, motions):
    lines = (data_dir / "precog-2016/Seq1_1.csv").read_text().split("\n")
    order = np.random.default_rng(1).permutation(20)

    def shuffle(line, sep):
        fields = [f.strip() for f in line.split(";")]
        return sep.join([fields[k] for k in order] + fields[20:])

    path = tmp_path / "shuffled.csv"
    shuffled = [shuffle(lines[0], "; ")] + [shuffle(line, ";") for line in lines[1:]]
    path.write_text("\n".join(shuffled))
    m, original = read_dataset(path), motions["precog-2016/Seq1_1.csv"]
    np.testing.assert_array_equal(m.positions_m, original.positions_m)
    np.testing.assert_array_equal(m.frame_values["action_id"], original.frame_values["action_id"])


def test_keraal_quaternions_turn_y_onto_the_bone(motions):
    for exercise in ("CTK", "ELK"):
        m = motions[f"keraal/G3-Kinect-{exercise}-P1T1-Unknown-C-0.txt"]
        Q, p = m.orientations_abs[:, 0], m.positions_m[:, 0].astype(np.float64)
        parent, child = m.joint_set.bones.T
        bone = p[:, child] - p[:, parent]
        bone /= np.linalg.norm(bone, axis=-1, keepdims=True)
        seen = np.isfinite(Q[:, child]).all(axis=-1)
        # The SDK gives no orientation for the head, feet, hand tips and thumbs.
        end_joints = [m.joint_set.index(j) for j in ("Head", "FootLeft", "FootRight", "HandTipLeft",
                                                     "ThumbLeft", "HandTipRight", "ThumbRight")]
        assert np.isnan(Q[:, end_joints]).all()
        assert quat_valid(Q[:, child][seen]).all()
        y = Rotation.from_quat(Q[:, child][seen]).apply([0.0, 1.0, 0.0])
        assert np.mean(np.sum(y * bone[seen], axis=-1)) > 0.9


def test_keraal_positions_only_has_no_orientations(motions):
    m = motions["keraal/positions_only/Assis1Maxime_SkeletonSequence1.txt"]
    assert m.orientations_abs is None


def test_keraal_vicon(motions):
    for exercise in ("CTK", "ELK"):
        m = motions[f"keraal/G3-Vicon-{exercise}-P1T1-Unknown-C-0.txt"]
        js, p, Q = m.joint_set, m.positions_m[:, 0].astype(np.float64), m.orientations_abs[:, 0]
        assert len(js) == 17 and js.names[js.roots[0]] == "Hips"
        assert js.names[js.mirror[js.index("LeftForearm")]] == "RightForearm"
        assert m.meta["timing"] == "assumed 30 fps"

        def at(target):
            return p[:, js.index(target)]

        # Metres, Y up: the head about 1.2 m above the feet, which stand near y = 0.12.
        assert 1.0 < np.median(at("Head")[:, 1] - at("LeftFoot")[:, 1]) < 1.4
        assert 0.05 < np.median(at("LeftFoot")[:, 1]) < 0.2
        assert 0.3 < np.median(np.linalg.norm(at("LeftTibia") - at("LeftThigh"), axis=-1)) < 0.55
        assert quat_valid(Q).all()
        # Read as (x, y, z, w), a forearm-to-hand direction stays fixed in the
        # forearm's frame while the arm moves; the other order makes it drift.
        for forearm, hand in (("LeftForearm", "LeftHand"), ("RightForearm", "RightHand")):
            bone = at(hand) - at(forearm)
            bone /= np.linalg.norm(bone, axis=-1, keepdims=True)
            local = Rotation.from_quat(Q[:, js.index(forearm)]).inv().apply(bone)
            assert np.linalg.norm(local.mean(axis=0)) > 0.9
            assert np.linalg.norm(bone.mean(axis=0)) < 0.8


def test_labanotation_timestamps_and_states(data_dir, motions):
    counts = {"joints.csv": (12.4, 6324, 2951), "Ges01_wavehand.csv": (5.2, 3837, 13),
              "Ges02_balancinghands.csv": (5.4, 4020, 5), "Ges03_drawlines.csv": (7.2, 5308, 17),
              "Ges04_comehere.csv": (5.9, 4291, 9)}
    for name, (duration_s, tracked, inferred) in counts.items():
        m = motions[f"labanotation-kinect2/{name}"]
        assert m.times_s[-1] == pytest.approx(duration_s, abs=0.05)
        assert np.count_nonzero(m.states == TRACKED) == tracked
        assert np.count_nonzero(m.states == INFERRED) == inferred
        assert m.meta["timing"] == "timestamps" and m.meta["timestamp_unit_s"] == 1e-7
    m = read_dataset(data_dir / "labanotation-kinect2/joints.csv", fps_in=15)
    assert m.fps_nominal == 15 and m.times_s[-1] == pytest.approx(12.4, abs=0.05)


def test_format_override_beats_sniffing(data_dir):
    path = data_dir / "utkinect-action3d/joints_s01_e01.txt"
    with pytest.raises(KinectError) as err:
        read_dataset(path, fmt="msr_action3d")
    assert str(err.value).startswith(f"{path}:1: expected 4 numbers, got 61")


# ------------------------------------------------------------ broken files

UT_LINE = " ".join(["190"] + ["0.5"] * 60)
MSRC_LINE = " ".join(["642926216"] + ["0.5 0.5 2.0 1.0"] * 20)
MSR_LINE = "0.1 0.2 2.5 1.0"
PRECOG_HEADER = "; ".join(KINECT_V1.names)
PRECOG_LINE = ";".join(["0.1 0.2 2.9"] * 20 + ["0"])
KERAAL_LINE = " ".join(["0.1 0.2 2.9 1 0 0 0"] * 25) + " "
VICON_LINE = " ".join(["600 200 900 0 0 0 1"] * 17) + " "
LABAN_LINE = ",".join(["31867373716"] + ["0.1,0.2,0.9,2"] * 25) + ","


BROKEN = [
    # (name, fmt or None, lines, line with the problem, message fragment)
    ("ut_cut", None, [UT_LINE] * 4 + [UT_LINE[:50]], 5, "expected 61 numbers, got"),
    ("ut_letters", None, [UT_LINE] * 2 + [UT_LINE.replace("0.5", "0.x5", 3)], 3,
     "'0.x5' is not a number"),
    ("ut_nan", None, [UT_LINE] * 2 + [UT_LINE.replace("0.5", "nan", 1)], 3, "not a finite number"),
    ("ut_backwards", None, [UT_LINE, UT_LINE.replace("190", "180", 1)], 2,
     "lower than the previous"),
    ("ut_fraction", "utkinect", [UT_LINE.replace("190", "190.5", 1)], 1, "is not an integer"),
    ("msrc_extra", None, [MSRC_LINE] * 3 + [MSRC_LINE + " 1"], 4, "expected 81 numbers, got 82"),
    ("msr_truncated", None, [MSR_LINE] * 33, 33, "truncated frame: 13 of its 20"),
    ("msr_three", None, [MSR_LINE] * 5 + ["0.1 0.2 2.5"], 6, "expected 4 numbers, got 3"),
    ("precog_header", "precog", [PRECOG_HEADER.replace("Spine;", "Spline;"), PRECOG_LINE], 1,
     "'Spline' is not a Kinect v1 joint name"),
    ("precog_fields", None, [PRECOG_HEADER, PRECOG_LINE, PRECOG_LINE[:-2]], 3,
     "expected 21 fields separated by ';', got 20"),
    ("precog_xy", None, [PRECOG_HEADER, PRECOG_LINE.replace("0.1 0.2 2.9;", "0.1 0.2;2.9 ", 1)], 2,
     "field 1 (HipCenter): expected 'x y z'"),
    ("precog_id", None, [PRECOG_HEADER, PRECOG_LINE[:-1] + "2.5"], 2,
     "action id 2.5 is not an integer"),
    ("precog_no_data", "precog", [PRECOG_HEADER], 1, "no data lines after the header"),
    ("keraal_quat", None, [KERAAL_LINE] * 2 + [KERAAL_LINE.replace("1 0 0 0", "0.5 0 0 0", 1)], 3,
     "joint 1: quaternion norm 0.5 is not 1"),
    ("vicon_short", None, [VICON_LINE] * 2 + [VICON_LINE[:-30]], 3, "expected 119 numbers"),
    ("laban_state", None, [LABAN_LINE, LABAN_LINE.replace(",2,", ",3,", 1)], 2,
     "joint 1: tracking state 3 is not 0, 1 or 2"),
    ("laban_empty_field", None, [LABAN_LINE, LABAN_LINE.replace(",0.2,", ",,", 1)], 2,
     "'' is not a number"),
    ("laban_fields", None, [LABAN_LINE, LABAN_LINE[:-10]], 2,
     "expected 101 comma-separated fields"),
    ("blank_then_cut", None, ["", UT_LINE, "", UT_LINE[:-20]], 4, "expected 61 numbers"),
    ("unknown", None, ["hello world"], 1, "not a recognised recording"),
    ("empty", None, [], 1, "empty file"),
    ("blank", None, ["  ", "", "\t"], 1, "empty file"),
    ("empty_fmt", "keraal", [], 1, "empty file"),
]


@pytest.mark.parametrize("name, fmt, lines, line, message", BROKEN, ids=[b[0] for b in BROKEN])
def test_broken_file_names_the_line(tmp_path, name, fmt, lines, line, message):
    path = tmp_path / f"{name}.txt"
    path.write_text("\n".join(lines))
    with pytest.raises(KinectError) as err:
        read_dataset(path, fmt=fmt)
    assert str(err.value).startswith(f"{path}:{line}: ")
    assert message in str(err.value)


@pytest.mark.parametrize("fmt", [None, *FORMATS])
def test_binary_garbage(tmp_path, fmt):
    path = tmp_path / "garbage.bin"
    path.write_bytes(b"0.1 0.2\n0.3\n" + bytes(range(256)) * 4)
    with pytest.raises(KinectError) as err:
        read_dataset(path, fmt=fmt)
    assert str(err.value).startswith(f"{path}:3: binary data")
    assert sniff_format(path) is None


def test_bad_arguments(tmp_path):
    path = tmp_path / "take.txt"
    path.write_text(UT_LINE)
    with pytest.raises(KinectError, match="unknown format 'bvh'"):
        read_dataset(path, fmt="bvh")
    with pytest.raises(KinectError, match="fps_in: frame rate 0 fps is outside"):
        read_dataset(path, fps_in=0)
    with pytest.raises(KinectError, match="cannot open"):
        read_dataset(tmp_path / "missing.txt")


def test_sniff_reads_only_the_head(tmp_path):
    path = tmp_path / "long.txt"
    path.write_text("\n".join([UT_LINE] * 100 + ["garbage"]))
    assert sniff_format(path) == "utkinect"
    with pytest.raises(KinectError, match=f"^{path}:101: expected 61 numbers, got 1"):
        read_dataset(path)


def test_crlf_and_missing_final_newline(tmp_path):
    path = tmp_path / "crlf.txt"
    path.write_bytes(("\r\n".join([KERAAL_LINE] * 3)).encode())
    m = read_dataset(path)
    assert m.meta["format"] == "keraal" and m.n_frames == 3
    np.testing.assert_allclose(m.orientations_abs[0, 0, 0], [0, 0, 0, 1])


# ------------------------------------------------------------ round trips

# Non-zero coordinates: (0, 0, 0) would mean "not tracked".
coordinates = st.floats(1e-3, 3.0) | st.floats(-3.0, -1e-3)


@settings(max_examples=40, deadline=None)
@given(data=st.data(), frames=st.integers(1, 12))
def test_labanotation_round_trip(tmp_path_factory, data, frames):
    positions = data.draw(arrays(np.float64, (frames, 25, 3), elements=coordinates))
    states = data.draw(arrays(np.int64, (frames, 25), elements=st.integers(0, 2)))
    # Repeated stamps, or steps of 0.1 ms to 1 s (convert.limits' bounds on a frame time).
    steps = data.draw(arrays(np.int64, frames - 1,
                             elements=st.just(0) | st.integers(1000, 10_000_000)))
    stamps = 31_867_373_716 + np.cumsum([0, *steps])
    path = tmp_path_factory.mktemp("laban") / "take.csv"
    path.write_text("".join(
        f"{stamp}," + "".join(f"{x:.7g},{y:.7g},{z:.7g},{s}," for (x, y, z), s in zip(p, row))
        + "\n" for stamp, p, row in zip(stamps, positions, states)))

    m = read_dataset(path)
    assert m.meta["format"] == "labanotation" and m.n_frames == frames
    np.testing.assert_allclose(m.times_s, (stamps - stamps[0]) * 1e-7)
    np.testing.assert_array_equal(m.states[:, 0], states)
    seen = states > 0
    np.testing.assert_allclose(m.positions_m[:, 0][seen], positions[seen], rtol=1e-6)
    assert np.isnan(m.positions_m[:, 0][~seen]).all()
    np.testing.assert_array_equal(m.body_ids[:, 0], seen.any(axis=1))


@settings(max_examples=40, deadline=None)
@given(data=st.data(), frames=st.integers(1, 8))
def test_msr_action3d_round_trip(tmp_path_factory, data, frames):
    sdk = data.draw(arrays(np.float64, (frames, 20, 3), elements=coordinates))
    confidence = data.draw(arrays(np.float64, (frames, 20),
                                  elements=st.sampled_from([0.0, 0.25, 1.0])))
    # The README's mapping: SDK joint j is MSR line msr_for_sdk[j] of a frame.
    msr_for_sdk = np.array([7, 4, 3, 20, 1, 8, 10, 12, 2, 9, 11, 13,
                            5, 14, 16, 18, 6, 15, 17, 19]) - 1
    rows = np.empty((frames, 20, 4))
    rows[:, msr_for_sdk, :3] = sdk
    rows[:, msr_for_sdk, 3] = confidence
    path = tmp_path_factory.mktemp("msr") / "a01_s01_e01_skeleton3D.txt"
    path.write_text("".join(f"{x:.6f} {y:.6f} {z:.6f} {c:.6f}\n"
                            for x, y, z, c in rows.reshape(-1, 4)))

    m = read_dataset(path)
    assert m.meta["format"] == "msr_action3d" and m.n_frames == frames
    np.testing.assert_allclose(m.positions_m[:, 0], sdk, atol=1e-6)
    np.testing.assert_array_equal(m.states[:, 0], np.where(confidence > 0, TRACKED, INFERRED))
    np.testing.assert_allclose(m.times_s, np.arange(frames) / 30)


@settings(max_examples=200, deadline=None)
@given(start=st.sampled_from(["", UT_LINE, MSRC_LINE, MSR_LINE, PRECOG_HEADER, LABAN_LINE]),
       rest=st.binary(max_size=300) | st.text(" \n\r\t;,.-+e0123456789nax", max_size=300))
def test_any_content_gives_a_motion_or_a_located_error(tmp_path_factory, start, rest):
    path = tmp_path_factory.mktemp("fuzz") / "take.txt"
    path.write_bytes(start.encode() + b"\n" + (rest if isinstance(rest, bytes) else rest.encode()))
    try:
        read_dataset(path)
    except KinectError as err:
        assert re.match(rf"{re.escape(str(path))}:\d+: ", str(err))

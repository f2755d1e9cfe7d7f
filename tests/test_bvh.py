"""The BVH reader and forward kinematics: real CMU files, exact synthetic cases,
malformed and truncated input, and a hypothesis round trip through text."""

from __future__ import annotations

import itertools
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from convert.bvh import CHANNEL_NAMES, bvh_to_motion, forward_kinematics, parse_bvh, read_bvh
from convert.errors import ConvertError
from convert.motion import TRACKED

ORDERS = ["".join(p) for p in itertools.permutations("XYZ")]

CMU_FILES = [  # folder, file, joints, channels, frames, end sites
    ("cmu-bvh-subject131", "131_01.bvh", 31, 96, 994, 7),
    ("cmu-bvh-subject131", "131_02.bvh", 31, 96, 1247, 7),
    ("cmu-bvh-salsa-scaled", "60_10_scaled.bvh", 43, 132, 1197, 14),
    ("cmu-bvh-salsa-scaled", "61_10_scaled.bvh", 43, 132, 1197, 14),
]


def make_text(names, parents, offsets, channels, motion, *, end_sites=None, frame_time="0.033333",
              newline="\n", indent="\t"):
    """A test-side BVH writer: depth-first, one joint per (names, parents, ...) row."""
    end_sites = end_sites or {}
    lines = ["HIERARCHY"]

    def emit(j, depth):
        tab = indent * depth
        lines.append(f"{tab}{'ROOT' if parents[j] < 0 else 'JOINT'} {names[j]}")
        lines.append(tab + "{")
        lines.append(f"{tab}{indent}OFFSET " + " ".join(repr(float(v)) for v in offsets[j]))
        lines.append(f"{tab}{indent}CHANNELS {len(channels[j])} " + " ".join(channels[j]))
        for child in [c for c in range(len(names)) if parents[c] == j]:
            emit(child, depth + 1)
        if j in end_sites:
            lines.extend([f"{tab}{indent}End Site", f"{tab}{indent}{{",
                          f"{tab}{indent * 2}OFFSET " + " ".join(repr(float(v)) for v in end_sites[j]),
                          f"{tab}{indent}}}"])
        lines.append(tab + "}")

    for root in [j for j in range(len(names)) if parents[j] < 0]:
        emit(root, 0)
    lines += ["MOTION", f"Frames: {len(motion)}", f"Frame Time: {frame_time}"]
    lines += [" ".join(repr(float(v)) for v in row) for row in motion]
    return newline.join(lines) + newline


# --- real files ---------------------------------------------------------------------------------

@pytest.mark.parametrize("folder, name, joints, channels, frames, ends", CMU_FILES)
def test_cmu_files_parse(data_dir, folder, name, joints, channels, frames, ends):
    bvh = read_bvh(data_dir / folder / name)
    sk = bvh.skeleton
    assert (sk.n_joints, sk.n_channels, bvh.n_frames, sk.n_end_sites) == (joints, channels, frames, ends)
    assert bvh.motion.shape == (frames, channels)
    assert sk.parents[0] == -1 and np.all(sk.parents[1:] < np.arange(1, joints))
    assert sk.channels(0) == ["Xposition", "Yposition", "Zposition", "Zrotation", "Yrotation", "Xrotation"]
    assert sk.rotation_orders[0] == "ZYX"
    assert bvh.frame_time_s == pytest.approx(1 / 120, rel=1e-3)
    assert bvh.path.endswith(name)


def test_cmu_mixed_channel_orders(data_dir):
    sk = read_bvh(data_dir / "cmu-bvh-subject131" / "131_01.bvh").skeleton
    orders = dict(zip(sk.names, sk.rotation_orders))
    assert orders["LeftHip"] == "ZYX" and orders["LeftShoulder"] == "ZXY" and orders["RThumb"] == "ZXY"
    first = read_bvh(data_dir / "cmu-bvh-subject131" / "131_01.bvh")
    # Column numbers run through the joints in file order.
    assert np.array_equal(np.sort(first.skeleton.channel_index[first.skeleton.channel_index >= 0]),
                          np.arange(96))


@pytest.mark.parametrize("folder, name", [(f, n) for f, n, *_ in CMU_FILES])
def test_cmu_forward_kinematics_is_plausible(data_dir, folder, name):
    bvh = read_bvh(data_dir / folder / name)
    sk = bvh.skeleton
    positions, ends = forward_kinematics(bvh)
    assert positions.shape == ends.shape == (bvh.n_frames, sk.n_joints, 3)
    assert np.isfinite(positions).all()
    assert np.isfinite(ends[:, np.isfinite(sk.end_sites[:, 0])]).all()
    assert np.isnan(ends[:, ~np.isfinite(sk.end_sites[:, 0])]).all()
    # Bones keep their rest length in every frame (joints without position channels).
    child = np.flatnonzero(sk.parents >= 0)
    lengths = np.linalg.norm(positions[:, child] - positions[:, sk.parents[child]], axis=-1)
    np.testing.assert_allclose(lengths, np.broadcast_to(np.linalg.norm(sk.offsets[child], axis=-1),
                                                        lengths.shape), atol=1e-9)
    site = np.isfinite(sk.end_sites[:, 0])
    site_lengths = np.linalg.norm(ends[:, site] - positions[:, site], axis=-1)
    np.testing.assert_allclose(site_lengths, np.broadcast_to(np.linalg.norm(sk.end_sites[site], axis=-1),
                                                             site_lengths.shape), atol=1e-9)
    # Y is up: the head is above the hips and feet always, and among the highest joints
    # (raised hands aside) in most frames; a foot is the lowest joint in most frames.
    head = [i for i, n in enumerate(sk.names) if n.lower() == "head"][0]
    feet = [i for i, n in enumerate(sk.names) if n.lower() in ("lfoot", "rfoot", "lefttoe", "righttoe")]
    height_rank = np.argsort(np.argsort(-positions[..., 1], axis=1), axis=1)
    assert np.all(positions[:, head, 1] > positions[:, [0] + feet, 1].max(axis=1))
    assert np.mean(height_rank[:, head] < 3) > 0.5
    assert np.mean(np.isin(np.argmin(positions[..., 1], axis=1), feet)) > 0.8


def test_cmu_bvh_to_motion(data_dir):
    bvh = read_bvh(data_dir / "cmu-bvh-salsa-scaled" / "60_10_scaled.bvh")
    motion = bvh_to_motion(bvh, scale=2.0)
    assert motion.positions_m.shape == (1197, 1, 43, 3) and motion.positions_m.dtype == np.float32
    assert motion.joint_set.name == "bvh" and motion.joint_set.names == bvh.skeleton.names
    assert np.array_equal(motion.joint_set.parents, bvh.skeleton.parents)
    assert motion.joint_set.mirror[motion.joint_set.index("lShldr")] == motion.joint_set.index("rShldr")
    np.testing.assert_allclose(motion.positions_m[:, 0], 2 * forward_kinematics(bvh)[0], rtol=1e-6)
    assert motion.fps_nominal == pytest.approx(1 / 0.008333)
    assert motion.times_s[10] == pytest.approx(10 * 0.008333)
    assert (motion.states == TRACKED).all() and (motion.body_ids == 1).all()
    assert motion.meta == {"format": "bvh", "source": bvh.path, "sensor": "bvh"}


# --- exact synthetic cases ----------------------------------------------------------------------

@pytest.mark.parametrize("order", ORDERS)
def test_every_rotation_order_matches_scipy(order):
    rng = np.random.default_rng(ORDERS.index(order))
    offsets = np.array([[1.0, 2.0, 3.0], [0.0, 5.0, 0.0], [2.0, 0.0, 1.0]])
    end = np.array([0.0, 0.0, 4.0])
    rot_channels = [f"{a}rotation" for a in order]
    channels = [["Xposition", "Yposition", "Zposition", *rot_channels], rot_channels, rot_channels]
    motion = rng.uniform(-180, 180, (5, 12))
    text = make_text(["a", "b", "c"], [-1, 0, 1], offsets, channels, motion, end_sites={2: end})
    bvh = parse_bvh(text)
    assert bvh.skeleton.rotation_orders == (order,) * 3
    positions, ends = forward_kinematics(bvh)

    for f in range(5):
        R0, R1, R2 = (Rotation.from_euler(order, motion[f, 3 + 3 * j:6 + 3 * j], degrees=True)
                      for j in range(3))
        expect_a = motion[f, :3]
        expect_b = expect_a + R0.apply(offsets[1])
        expect_c = expect_b + (R0 * R1).apply(offsets[2])
        expect_end = expect_c + (R0 * R1 * R2).apply(end)
        np.testing.assert_allclose(positions[f], [expect_a, expect_b, expect_c], atol=1e-9)
        np.testing.assert_allclose(ends[f, 2], expect_end, atol=1e-9)
        assert np.isnan(ends[f, :2]).all()


def _small():
    names, parents = ["hips", "spine", "head"], [-1, 0, 1]
    offsets = np.array([[0.5, 1.0, 0.0], [0.0, 1.0, 0.0], [0.0, 1.5, 0.25]])
    channels = [["Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation"],
                ["Zrotation", "Xrotation", "Yrotation"], ["Yrotation", "Xrotation", "Zrotation"]]
    motion = np.arange(24, dtype=float).reshape(2, 12) * 1.5
    return names, parents, offsets, channels, motion


@pytest.mark.parametrize("newline, indent", [("\r\n", "\t"), ("\r", "\t"), ("\n", "  "), ("\r", " \t ")])
def test_line_ends_and_indentation_do_not_matter(newline, indent):
    names, parents, offsets, channels, motion = _small()
    reference = parse_bvh(make_text(names, parents, offsets, channels, motion))
    other = parse_bvh(make_text(names, parents, offsets, channels, motion, newline=newline,
                                indent=indent))
    _assert_same(reference, other)


def test_keyword_case_braces_on_name_line_and_blank_lines():
    text = ("hierarchy\n\nroot Hips {\n  offset 0 0 0\n  channels 3 XPOSITION yPosition zposition\n"
            "  end site\n  {\n    OFFSET 0 1 0\n  }\n}\nmotion\nframes:2\nframe time: 0.5\n"
            "1 2 3\n\n4 5 6\n\n")
    bvh = parse_bvh(text)
    assert bvh.skeleton.names == ("Hips",)
    assert bvh.skeleton.channels(0) == ["Xposition", "Yposition", "Zposition"]
    assert bvh.skeleton.rotation_orders == ("",)
    np.testing.assert_array_equal(bvh.motion, [[1, 2, 3], [4, 5, 6]])
    assert bvh.frame_time_s == 0.5
    np.testing.assert_array_equal(forward_kinematics(bvh)[1][:, 0], [[1, 3, 3], [4, 6, 6]])


def test_name_with_spaces_is_joined_like_blender():
    text = "HIERARCHY\nROOT Left  Upper Arm\n{\nOFFSET 0 0 0\nCHANNELS 0\n}\nMOTION\nFrames: 0\nFrame Time: 1\n"
    assert parse_bvh(text).skeleton.names == ("Left_Upper_Arm",)


def test_several_roots():
    names, parents = ["a", "a1", "b", "b1"], [-1, 0, -1, 2]
    offsets = np.array([[0, 0, 0], [1, 0, 0], [5, 0, 0], [0, 2, 0]], dtype=float)
    channels = [["Xposition", "Yposition", "Zposition", "Yrotation"], ["Yrotation"],
                ["Zrotation"], []]
    motion = np.array([[1, 0, 0, 90, 90, 90], [0, 0, 0, 0, 0, 0]], dtype=float)
    bvh = parse_bvh(make_text(names, parents, offsets, channels, motion))
    np.testing.assert_array_equal(bvh.skeleton.parents, [-1, 0, -1, 2])
    positions, _ = forward_kinematics(bvh)
    # b is a ROOT without position channels: it sits at its OFFSET, rotated about Z by 90 deg.
    np.testing.assert_allclose(positions[0], [[1, 0, 0], [1, 0, -1], [5, 0, 0], [3, 0, 0]], atol=1e-12)
    np.testing.assert_allclose(positions[1], [[0, 0, 0], [1, 0, 0], [5, 0, 0], [5, 2, 0]], atol=1e-12)


def test_position_channels_on_a_child_replace_its_offset():
    names, parents = ["root", "slider", "tip"], [-1, 0, 1]
    offsets = np.array([[0, 0, 0], [9, 9, 9], [0, 1, 0]], dtype=float)
    channels = [["Zrotation"], ["Xposition", "Zposition", "Zrotation"], []]
    motion = np.array([[90, 2, 3, 0], [0, 2, 3, -90]], dtype=float)
    bvh = parse_bvh(make_text(names, parents, offsets, channels, motion))
    assert bvh.skeleton.channels(1) == ["Xposition", "Zposition", "Zrotation"]
    positions, _ = forward_kinematics(bvh)
    # The absent Yposition counts as 0 and the OFFSET (9, 9, 9) is ignored, as in Blender.
    np.testing.assert_allclose(positions[0, 1], [0, 2, 3], atol=1e-12)
    np.testing.assert_allclose(positions[0, 2], [-1, 2, 3], atol=1e-12)
    np.testing.assert_allclose(positions[1, 1:], [[2, 0, 3], [3, 0, 3]], atol=1e-12)


def test_no_frames_and_no_channels():
    text = "HIERARCHY\nROOT r\n{\nOFFSET 1 2 3\nCHANNELS 0\n}\nMOTION\nFrames: 0\nFrame Time: 0.1\n"
    bvh = parse_bvh(text)
    assert bvh.motion.shape == (0, 0) and bvh.frame_time_s == 0.1
    assert forward_kinematics(bvh)[0].shape == (0, 1, 3)
    assert bvh_to_motion(bvh).n_frames == 0
    # A pose without a clock is refused where it is read, not when it is used.
    error = _error(text.replace("Frame Time: 0.1", "Frame Time: 0"))
    assert error.line == 9 and "outside 0.0001 to 10 s" in error.message


def _assert_same(a, b):
    for field in ("names", "rotation_orders"):
        assert getattr(a.skeleton, field) == getattr(b.skeleton, field)
    for field in ("parents", "offsets", "end_sites", "channel_index"):
        np.testing.assert_array_equal(getattr(a.skeleton, field), getattr(b.skeleton, field))
    np.testing.assert_array_equal(a.motion, b.motion)
    assert a.frame_time_s == b.frame_time_s


# --- malformed and truncated input --------------------------------------------------------------

GOOD = make_text(*_small(), end_sites={2: np.array([0.0, 0.5, 0.0])})


def _error(text, path="bad.bvh") -> ConvertError:
    with pytest.raises(ConvertError) as info:
        parse_bvh(text, path=path)
    error = info.value
    assert error.path == path and isinstance(error.line, int) and error.line >= 1
    assert str(error).startswith(f"{path}:{error.line}: ")
    return error


def _replace_line(text, number, new):
    lines = text.split("\n")
    lines[number - 1] = new
    return "\n".join(lines)


@pytest.mark.parametrize("line, new, message", [
    (1, "HIERARCH", "expected 'HIERARCHY'"),
    (2, "ROOT", "ROOT without a name"),
    (3, "\tOFFSET 0 0 0", "expected '{'"),
    (4, "\tOFFSET 0.5 x 0", "'x' is not a number"),
    (4, "\tOFFSET 0.5 1", "OFFSET needs 3 numbers, got 2"),
    (5, "\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Wrotation", "bad channel name"),
    (5, "\tCHANNELS 5 Xposition Yposition Zposition Zrotation Xrotation Yrotation", "lists 6 channels"),
    (5, "\tCHANNELS 2 Xrotation Xrotation", "listed twice"),
    (5, "\tCHANNELS x", "needs a count"),
    (6, "\tJOIN spine", "unknown keyword 'JOIN'"),
    (8, "\t\tOFFSET 0 1 0 7", "OFFSET needs 3 numbers, got 4"),
])
def test_malformed_header_names_the_line(line, new, message):
    error = _error(_replace_line(GOOD, line, new))
    assert message in error.message
    assert error.line == line


def test_missing_and_extra_braces():
    lines = GOOD.split("\n")
    closing = len(lines) - 1 - lines[::-1].index("}")   # the ROOT's closing brace
    error = _error("\n".join(lines[:closing] + lines[closing + 1:]))
    assert "missing '}'" in error.message and error.line == closing + 1
    error = _error("\n".join(lines[:closing + 1] + ["}"] + lines[closing + 1:]))
    assert "expected 'ROOT' or 'MOTION'" in error.message and error.line == closing + 2


def test_joint_header_problems():
    assert "has no OFFSET" in _error(GOOD.replace("\tOFFSET 0.0 1.0 0.0\n", "", 1)).message
    assert "has no CHANNELS" in _error(GOOD.replace("\t\tCHANNELS 3 Zrotation Xrotation Yrotation\n",
                                                    "", 1)).message
    twice = GOOD.replace("\tOFFSET 0.5 1.0 0.0\n", "\tOFFSET 0.5 1.0 0.0\n\tOFFSET 0 0 0\n")
    assert "second OFFSET" in _error(twice).message
    two_sites = GOOD.replace("\t\tEnd Site", "\t\tEnd Site\n\t\t{\n\t\tOFFSET 1 1 1\n\t\t}\n\t\tEnd Site")
    assert "second End Site" in _error(two_sites).message
    assert "used twice" in _error(GOOD.replace("JOINT head", "JOINT spine")).message
    assert "JOINT outside a joint" in _error(GOOD.replace("ROOT hips", "JOINT hips")).message


def test_motion_problems_name_the_line():
    lines = GOOD.rstrip("\n").split("\n")
    first = lines.index("MOTION") + 4   # line number of frame 0
    error = _error("\n".join(lines[:first - 1] + ["1 2 3"] + lines[first:]) + "\n")
    assert error.line == first and "3 values, expected 12" in error.message and error.where == "frame 0"
    bad = lines[first].split()
    bad[5] = "1.2.3"
    error = _error("\n".join(lines[:first] + [" ".join(bad)]) + "\n")
    assert error.line == first + 1 and "'1.2.3' is not a number" in error.message
    nan = lines[first].replace(lines[first].split()[0], "nan", 1)
    assert _error("\n".join(lines[:first] + [nan]) + "\n").line == first + 1
    error = _error("\n".join(lines + [lines[-1]]) + "\n")
    assert "more motion lines" in error.message and error.line == len(lines) + 1
    error = _error("\n".join(lines[:-1]) + "\n")
    assert "file ends after 1 of 2 frames" in error.message and error.line == len(lines) - 1
    assert "Frames:" in _error(GOOD.replace("Frames: 2", "Frames: two")).message
    assert "Frame Time" in _error(GOOD.replace("Frame Time: 0.033333", "Frame Time:")).message
    assert "outside" in _error(GOOD.replace("Frame Time: 0.033333", "Frame Time: -1")).message


def test_empty_and_unreadable_files(tmp_path):
    assert _error("").message == "empty file"
    assert _error(" \r\n\t\n").line == 1
    with pytest.raises(ConvertError, match="cannot open"):
        read_bvh(tmp_path / "missing.bvh")


def _cut_points(data: bytes, rng) -> list[int]:
    header_end = data.index(b"MOTION")
    line_ends = [i for i, b in enumerate(data) if b in b"\r\n"]
    return sorted(set(line_ends + [i + 1 for i in line_ends]
                      + list(range(0, header_end, 7))
                      + rng.integers(0, len(data), 300).tolist()))


def _forty_frames(path) -> tuple[bytes, int]:
    """The file with its first 40 frames (so that many cuts run fast), every header
    line kept; and where its first frame line starts."""
    lines = path.read_bytes().splitlines(keepends=True)
    motion_at = next(i for i, line in enumerate(lines) if line.strip() == b"MOTION")
    frames_line = lines[motion_at + 1]
    newline = frames_line[len(frames_line.rstrip()):]
    head = lines[:motion_at + 1] + [b"Frames: 40" + newline, lines[motion_at + 2]]
    data = b"".join(head + lines[motion_at + 3:motion_at + 43])
    assert parse_bvh(data).n_frames == 40
    return data, len(b"".join(head))


def _cut_in_last_number(data: bytes, cut: int) -> bool:
    """A cut inside the very last number leaves a shorter number: nothing to detect."""
    last_token_at = len(data.rstrip()) - len(data.rstrip().split()[-1])
    kept_of_last = data[last_token_at:cut].strip().decode()
    return cut > last_token_at and re.fullmatch(r"-?\d*\.?\d+|-?\d+\.", kept_of_last) is not None


@pytest.mark.parametrize("folder, name", [("cmu-bvh-subject131", "131_01.bvh"),
                                          ("cmu-bvh-salsa-scaled", "61_10_scaled.bvh")])
def test_truncated_real_files_always_fail_with_a_line(data_dir, folder, name):
    data, _ = _forty_frames(data_dir / folder / name)
    for cut in _cut_points(data, np.random.default_rng(1)):
        head = data[:cut]
        if _cut_in_last_number(data, cut):
            assert parse_bvh(head).n_frames == 40
            continue
        with pytest.raises(ConvertError) as info:
            parse_bvh(head, path=name)
        assert info.value.line is not None, cut
        assert 1 <= info.value.line <= len(re.split(rb"\r\n|\r|\n", head)), cut


_LINE_END = rb"\r\n|\r|\n"


@pytest.mark.parametrize("newline", [None, b"\r\n", b"\r"])
@pytest.mark.parametrize("folder, name", [("cmu-bvh-subject131", "131_01.bvh"),
                                          ("cmu-bvh-salsa-scaled", "61_10_scaled.bvh")])
def test_truncated_real_files_keep_their_complete_frames_when_not_strict(data_dir, folder, name,
                                                                         newline):
    data, frames_at = _forty_frames(data_dir / folder / name)
    if newline is not None:
        frames_at = len(re.sub(_LINE_END, newline, data[:frames_at]))
        data = re.sub(_LINE_END, newline, data)
    whole = parse_bvh(data)
    header_lines = len(re.findall(_LINE_END, data[:frames_at]))
    for cut in _cut_points(data, np.random.default_rng(1)):
        head = data[:cut]
        reported: list[str] = []
        if cut < frames_at or not re.search(_LINE_END, head[frames_at:]):
            # Cut in the header, or before the first frame line has ended.
            with pytest.raises(ConvertError) as info:
                parse_bvh(head, path=name, strict=False, report=reported.append)
            assert info.value.line is not None and reported == [], cut
            continue
        bvh = parse_bvh(head, path=name, strict=False, report=reported.append)
        # The frames whose line has ended are complete: they are kept, exactly.
        complete = len(re.findall(_LINE_END, head[frames_at:]))
        if _cut_in_last_number(data, cut) or complete == 40:
            assert bvh.n_frames == 40 and reported == [], cut
            continue
        assert bvh.n_frames == complete, cut
        np.testing.assert_array_equal(bvh.motion, whole.motion[:complete])
        # The report names the file's last line: the cut one, if anything is left of it.
        cut_line = re.split(_LINE_END, head[frames_at:])[-1].strip() != b""
        last_line = header_lines + complete + cut_line
        assert reported == [f"{name}:{last_line}: the file ends after {complete} of 40 frames: "
                            "loaded the complete ones"], cut


def test_corrupted_bytes_never_leak_other_errors(data_dir):
    data = bytearray((data_dir / "cmu-bvh-subject131" / "131_01.bvh").read_bytes()[:20000])
    rng = np.random.default_rng(2)
    for _ in range(200):
        broken = bytearray(data)
        for at in rng.integers(0, len(broken), 3):
            broken[at] = int(rng.integers(0, 256))
        try:
            parse_bvh(bytes(broken))
        except ConvertError as error:
            assert error.line is not None


# --- hypothesis: random hierarchies through text ------------------------------------------------

@st.composite
def hierarchies(draw):
    """Joints numbered depth-first (as a file lists them), with random channels."""
    n = draw(st.integers(1, 8))
    parents = [-1]
    for j in range(1, n):
        # The parent is the previous joint or one of its ancestors, or none (a new ROOT).
        path = [j - 1]
        while parents[path[-1]] >= 0:
            path.append(parents[path[-1]])
        parents.append(draw(st.sampled_from(path + [-1])))
    finite = st.floats(-1e3, 1e3, allow_nan=False, width=32)
    offsets = np.array([[draw(finite) for _ in range(3)] for _ in range(n)], dtype=float)
    channels = []
    for _ in range(n):
        chosen = draw(st.permutations(CHANNEL_NAMES))
        channels.append(list(chosen[:draw(st.sampled_from([0, 1, 2, 3, 3, 6, 6]))]))
    sites = {j: np.array([draw(finite) for _ in range(3)]) for j in range(n) if draw(st.booleans())}
    frames = draw(st.integers(0, 4))
    width = sum(len(c) for c in channels)
    motion = np.array([[draw(finite) for _ in range(width)] for _ in range(frames)]).reshape(frames, width)
    return [f"j{j}" for j in range(n)], parents, offsets, channels, motion, sites


@settings(max_examples=60, deadline=None)
@given(hierarchies(), st.sampled_from(["\n", "\r\n", "\r"]))
def test_random_hierarchies_round_trip_through_text(h, newline):
    names, parents, offsets, channels, motion, sites = h
    bvh = parse_bvh(make_text(names, parents, offsets, channels, motion, end_sites=sites,
                              newline=newline))
    sk = bvh.skeleton
    assert sk.names == tuple(names)
    np.testing.assert_array_equal(sk.parents, parents)
    np.testing.assert_array_equal(sk.offsets, offsets)
    np.testing.assert_array_equal(bvh.motion, motion)
    columns = np.cumsum([0] + [len(c) for c in channels])
    for j in range(len(names)):
        assert sk.channels(j) == channels[j]
        assert sorted(sk.channel_index[j][sk.channel_index[j] >= 0]) == list(range(columns[j], columns[j + 1]))
        assert sk.rotation_orders[j] == "".join(c[0] for c in channels[j] if c.endswith("rotation"))
        if j in sites:
            np.testing.assert_array_equal(sk.end_sites[j], sites[j])
        else:
            assert np.isnan(sk.end_sites[j]).all()
    positions, ends = forward_kinematics(bvh)
    assert positions.shape == ends.shape == (len(motion), len(names), 3)
    assert np.isfinite(positions).all()

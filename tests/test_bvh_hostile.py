"""The BVH reader and writer against broken and hostile files (issue 13).

Each test pins one reproduction of ``../shared/repro-hostile/README.md``:
the file is refused in one line naming the file and the line, quickly and
without reading or allocating more than the file justifies, or read
correctly when it is only unusual (a BOM, a deep hierarchy, a non-ASCII
joint name).
"""

from __future__ import annotations

import os
import re

import numpy as np
import pytest

from convert.bvh import (MAX_FRAME_TIME_S, MIN_FRAME_TIME_S, format_bvh, forward_kinematics,
                         joint_name_problem, parse_bvh, read_bvh, skeleton_span, write_bvh)
from convert.errors import ConvertError
from convert.rig import Rig
from convert.skeleton import JointSet
from tests.conftest import SHARED_DATA

CMU_131 = SHARED_DATA / "cmu-bvh-subject131" / "131_01.bvh"
REPRO = SHARED_DATA.parent / "repro-hostile"


@pytest.fixture
def cmu_text() -> str:
    if not CMU_131.exists():
        pytest.skip(f"needs {CMU_131}")
    # Its header mixes CRLF and LF; one kind of line end keeps line arithmetic simple.
    return CMU_131.read_bytes().decode("ascii").replace("\r\n", "\n")


def _refused(path, match: str, **kwargs) -> ConvertError:
    """read_bvh's error for ``path``: one line, naming the file (and a line when given)."""
    with pytest.raises(ConvertError) as info:
        read_bvh(path, **kwargs)
    text = str(info.value)
    assert "\n" not in text and text.startswith(os.fspath(path)), text
    assert re.search(match, info.value.message), text
    return info.value


def _with_frame_time(text: str, value: str) -> str:
    return re.sub(r"Frame Time: \S+", f"Frame Time: {value}", text, count=1)


# --- R02, R19: the file's clock ---------------------------------------------------------------

@pytest.mark.parametrize("value", ["3600", "1e308", "1e30", "1e-9", "0", "11", "-0.01", "1e400",
                                   "nan", "inf"])
def test_frame_time_outside_bounds_is_a_located_error(tmp_path, cmu_text, value):
    path = tmp_path / "F.bvh"
    path.write_text(_with_frame_time(cmu_text, value))
    line = cmu_text[:cmu_text.index("Frame Time")].count("\n") + 1
    error = _refused(path, r"outside 0\.0001 to 10 s|not a number|out of range")
    assert error.line == line


def test_frame_time_at_the_bounds_is_read(tmp_path, cmu_text):
    for value in (MIN_FRAME_TIME_S, MAX_FRAME_TIME_S):
        path = tmp_path / "F.bvh"
        path.write_text(_with_frame_time(cmu_text, repr(value)))
        assert read_bvh(path).frame_time_s == value


# --- R05, R06: only regular files are read ------------------------------------------------------

def test_fifo_device_and_folder_are_one_line_without_reading(tmp_path):
    fifo = tmp_path / "x.bvh"
    os.mkfifo(fifo)   # no writer: an open that could block would hang this test
    _refused(fifo, "FIFO")
    zero = tmp_path / "z.bvh"
    zero.symlink_to("/dev/zero")
    _refused(zero, "device")
    folder = tmp_path / "d.bvh"
    folder.mkdir()
    _refused(folder, "folder")
    _refused(tmp_path / "missing.bvh", "cannot open")


# --- R08: a byte order mark ---------------------------------------------------------------------

def test_utf8_bom_is_accepted(tmp_path, cmu_text):
    path = tmp_path / "bom.bvh"
    path.write_bytes(b"\xef\xbb\xbf" + cmu_text.encode("ascii"))
    with_bom = read_bvh(path)
    plain = read_bvh(CMU_131)
    assert with_bom.skeleton.names == plain.skeleton.names
    np.testing.assert_array_equal(with_bom.motion, plain.motion)
    # Line numbers still count from the file's first line.
    bad = b"\xef\xbb\xbf" + cmu_text.replace("OFFSET 0 0 0", "OFFSET 0 0", 1).encode("ascii")
    path.write_bytes(bad)
    assert _refused(path, "OFFSET needs 3 numbers").line == 8


# --- R07: joint names ---------------------------------------------------------------------------

def test_non_ascii_joint_name_is_read_and_written(tmp_path, cmu_text):
    path = tmp_path / "umlaut.bvh"
    path.write_text(cmu_text.replace("JOINT LeftHip", "JOINT LHüfte", 1), encoding="utf-8")
    bvh = read_bvh(path)
    assert "LHüfte" in bvh.skeleton.names
    sk = bvh.skeleton
    rig = Rig(sk.joint_set(), "test", sk.names, sk.parents, sk.offsets,
              np.full_like(sk.offsets, np.nan), np.arange(sk.n_joints), np.full(sk.n_joints, -1))
    out = tmp_path / "out.bvh"
    write_bvh(out, rig, np.zeros((2, 3)), np.zeros((2, sk.n_joints, 3)), 1 / 30)
    assert read_bvh(out).skeleton.names == sk.names


@pytest.mark.parametrize("name, problem", [
    ("L\x1bHip", "control"), ("L\u202eHip", "control"), ("a{b", "brace"), ("x" * 257, "257 characters"),
])
def test_unprintable_or_odd_joint_names_are_refused_where_read(name, problem):
    text = f"HIERARCHY\nROOT {name}\n{{\nOFFSET 0 0 0\nCHANNELS 0\n}}\nMOTION\nFrames: 1\nFrame Time: 0.1\n\n"
    with pytest.raises(ConvertError) as info:
        parse_bvh(text, "n.bvh")
    assert info.value.line == 2 and problem in info.value.message
    assert "\x1b" not in str(info.value) and "\u202e" not in str(info.value)
    # The writer applies the same rule, so it never meets a name it cannot write.
    assert problem in joint_name_problem(name)


def test_latin1_joint_name_is_read_as_latin1():
    text = b"HIERARCHY\nROOT LH\xfcfte\n{\nOFFSET 0 0 0\nCHANNELS 0\n}\nMOTION\nFrames: 1\nFrame Time: 0.1\n\n"
    assert parse_bvh(text).skeleton.names == ("LHüfte",)


# --- R09: deep hierarchies ----------------------------------------------------------------------

def _chain(depth: int) -> str:
    lines = ["HIERARCHY", "ROOT r", "{", "OFFSET 0 0 0",
             "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"]
    for j in range(depth):
        lines += [f"JOINT j{j}", "{", "OFFSET 0 1 0", "CHANNELS 3 Zrotation Xrotation Yrotation"]
    lines += ["End Site", "{", "OFFSET 0 1 0", "}"] + ["}"] * (depth + 1)
    values = " ".join(["0"] * (6 + 3 * depth))
    return "\n".join(lines + ["MOTION", "Frames: 2", "Frame Time: 0.1", values, values]) + "\n"


def test_deep_hierarchy_is_read_walked_and_written(tmp_path):
    path = REPRO / "r09_chain1200.bvh"
    bvh = read_bvh(path) if path.exists() else parse_bvh(_chain(1200))
    n = bvh.skeleton.n_joints
    assert n == 1201
    positions, _ = forward_kinematics(bvh)
    assert np.isfinite(positions).all()
    assert skeleton_span(bvh) > 0
    sk = bvh.skeleton
    rig = Rig(sk.joint_set(), "test", sk.names, sk.parents, sk.offsets, sk.end_sites,
              np.arange(n), np.full(n, -1))
    again = parse_bvh(format_bvh(rig, np.zeros((2, 3)), np.zeros((2, n, 3)), 1 / 30))
    assert again.skeleton.names == sk.names
    np.testing.assert_array_equal(again.skeleton.parents, sk.parents)


def test_deeper_than_the_recursion_limit():
    bvh = parse_bvh(_chain(5000))
    assert bvh.skeleton.n_joints == 5001 and forward_kinematics(bvh)[0].shape == (2, 5001, 3)


# --- R21: numbers as BVH writes them, not as Python reads them ---------------------------------

@pytest.mark.parametrize("word", ["1_000", "１２", "١٢", "0x10", "inf", "nan", "1e400"])
def test_numbers_are_plain_ascii_decimals(cmu_text, word):
    lines = cmu_text.split("\n")
    first = lines.index("MOTION") + 3          # 0-based index of frame 0's line
    offset_line = next(i for i, t in enumerate(lines) if "OFFSET" in t)
    for index, replace in ((first, lambda t: t.replace(t.split()[3], word, 1)),
                           (offset_line, lambda t: t.replace("0.00000", word, 1))):
        mutated = list(lines)
        mutated[index] = replace(mutated[index])
        with pytest.raises(ConvertError) as info:
            parse_bvh("\n".join(mutated), "n.bvh")
        assert info.value.line == index + 1, str(info.value)
        assert re.search("not a number|out of range", info.value.message), str(info.value)


@pytest.mark.parametrize("header", ["Frames: １２", "Frames: ²", "Frames: 1_0"])
def test_counts_are_ascii_digits(cmu_text, header):
    with pytest.raises(ConvertError, match="not a whole number"):
        parse_bvh(re.sub(r"Frames: \d+", header, cmu_text), "n.bvh")
    with pytest.raises(ConvertError, match="needs a count"):
        parse_bvh(cmu_text.replace("CHANNELS 3", "CHANNELS " + header.split()[1], 1), "n.bvh")


# --- R21: values no skeleton has, judged in the file's unit ------------------------------------

def _motion_first_line(text: str) -> int:
    """1-based line of frame 0."""
    return text.split("\n").index("MOTION") + 4


@pytest.mark.parametrize("value", ["1e20", "1e38", "-4e5"])
def test_absurd_offsets_are_located_errors(cmu_text, value):
    lines = cmu_text.split("\n")
    knee = next(i for i, t in enumerate(lines) if "OFFSET 2.49329" in t)
    lines[knee] = f"\t\t\t\tOFFSET {value} -6.85026 0.00000"
    with pytest.raises(ConvertError) as info:
        parse_bvh("\n".join(lines), "big.bvh")
    assert info.value.line == knee + 1 and "beyond the 20 m of a bone" in info.value.message
    assert "LeftKnee" in info.value.message


@pytest.mark.parametrize("column, value, message", [
    (0, "1e20", "beyond the 1000 m any dancer is from the origin"),
    (2, "-1e38", "beyond the 1000 m any dancer is from the origin"),
    (7, "1e38", "degrees any rotation channel holds"),
])
def test_absurd_channel_values_are_located_errors(cmu_text, column, value, message):
    lines = cmu_text.split("\n")
    frame = 5
    index = _motion_first_line(cmu_text) - 1 + frame
    words = lines[index].split()
    words[column] = value
    lines[index] = " ".join(words)
    with pytest.raises(ConvertError) as info:
        parse_bvh("\n".join(lines), "big.bvh")
    error = info.value
    assert error.line == index + 1 and error.where == f"frame {frame}", str(error)
    assert message in error.message and f"value {column} " in error.message


def test_units_are_guessed_or_given_and_bound_the_values(tmp_path, cmu_text):
    guessed = read_bvh(CMU_131).units
    assert guessed.name == "cmu" and guessed.span > 0
    assert read_bvh(CMU_131, units="cm").units.metres_per_unit == 0.01
    _refused(CMU_131, "unknown BVH units 'furlong'", units="furlong")
    # A 25-unit bone is a giant in metres and an ordinary thigh in centimetres.
    path = tmp_path / "thigh.bvh"
    path.write_text(cmu_text.replace("OFFSET 2.49329 -6.85026 0.00000", "OFFSET 0 -25 0", 1))
    assert "beyond the 20 m of a bone" in _refused(path, "m read as metres", units="m").message
    assert read_bvh(path, units="cm").units.name == "cm"


# --- counts against what the file can hold -----------------------------------------------------

@pytest.mark.parametrize("frames", [10**6, 10**15, 10**30])
def test_frame_counts_beyond_the_file_are_refused_before_allocating(cmu_text, frames):
    text = re.sub(r"Frames: \d+", f"Frames: {frames}", cmu_text)
    with pytest.raises(ConvertError) as info:
        parse_bvh(text, "many.bvh")
    assert "more than a file of" in info.value.message
    assert info.value.line == text.split("\n").index(f"Frames: {frames}") + 1


def test_frame_count_of_a_file_without_channels_is_bounded():
    text = "HIERARCHY\nROOT r\n{\nOFFSET 0 0 0\nCHANNELS 0\n}\nMOTION\nFrames: N\nFrame Time: 0.1\n"
    assert parse_bvh(text.replace("Frames: N", "Frames: 3")).n_frames == 3
    with pytest.raises(ConvertError, match="more than a file of"):
        parse_bvh(text.replace("Frames: N", f"Frames: {10**12}"))

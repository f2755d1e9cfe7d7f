"""kinect.textrows and the dataset readers' chunked reading: numpy's parse decides nothing the
exact one would decide otherwise, chunk ends change nothing, and errors keep their line."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import fuzz_corpus
from convert.rotations import R_ZUP_TO_YUP
from kinect import textrows
from kinect.datasets import FORMATS, read_dataset
from kinect.errors import KinectError

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
REAL = {fmt: fuzz_corpus.SOURCES[fmt][0][0] for fmt in FORMATS}


def outcome(path: Path, **kwargs):
    """The motion's arrays, or the error message: what a reader decided."""
    try:
        m = read_dataset(path, **kwargs)
    except KinectError as exc:
        return str(exc)
    arrays = [m.positions_m, m.states, m.times_s, m.body_ids,
              *(m.frame_values[k] for k in sorted(m.frame_values))]
    if m.orientations_abs is not None:
        arrays.append(m.orientations_abs)
    meta = {k: v for k, v in m.meta.items() if k != "source"}
    return [np.asarray(a) for a in arrays], meta


def same(a, b) -> bool:
    if isinstance(a, str) or isinstance(b, str):
        return a == b
    return a[1] == b[1] and len(a[0]) == len(b[0]) and all(
        x.shape == y.shape and np.array_equal(x, y, equal_nan=True) for x, y in zip(a[0], b[0]))


def need(fmt: str) -> Path:
    path = DATA / REAL[fmt]
    if not path.is_file():
        pytest.skip(f"{path} is not in ../shared/data")
    return path


@pytest.mark.parametrize("fmt", FORMATS)
def test_numpy_parse_agrees_with_the_exact_parser_on_every_mutant(tmp_path, fmt):
    need(fmt)
    disagree = []
    for k, mutant in enumerate(fuzz_corpus.mutants(fmt, 40, seed=5)):
        path = tmp_path / f"{k}_{mutant.name}"
        path.write_bytes(mutant.data)
        fast, exact = outcome(path), outcome(path, fast=False)
        if not same(fast, exact):
            disagree.append((mutant.mutation, fast if isinstance(fast, str) else "a motion",
                             exact if isinstance(exact, str) else "a motion"))
    assert not disagree


@pytest.mark.parametrize("fmt", FORMATS)
@pytest.mark.parametrize("chunk_bytes", [1, 97, 4096])
def test_chunk_ends_change_nothing(tmp_path, monkeypatch, fmt, chunk_bytes):
    source = need(fmt)
    lines = source.read_bytes().splitlines(keepends=True)
    # Blank lines, a CRLF and no final newline: the line numbers must still hold.
    text = b"".join(lines[:2]) + b"\n  \n" + b"".join(lines[2:60]).replace(b"\n", b"\r\n", 3)
    path = tmp_path / source.name
    path.write_bytes(text.rstrip(b"\r\n"))
    whole = outcome(path)
    assert not isinstance(whole, str), whole
    monkeypatch.setattr(textrows, "CHUNK_BYTES", chunk_bytes)
    assert same(outcome(path), whole)
    assert same(outcome(path, fast=False), whole)


@pytest.mark.parametrize("chunk_bytes", [97, 1 << 22])
def test_an_error_in_a_later_chunk_names_its_line(tmp_path, monkeypatch, chunk_bytes):
    source = need("msrc12")
    lines = source.read_text().splitlines()
    lines.insert(3, "")
    bad = lines[700].split()
    bad[5] = "1e9"  # the x of joint 2 (Spine): a timestamp, then x y z w per joint
    lines[700] = " ".join(bad)
    path = tmp_path / "far.csv"
    path.write_text("\n".join(lines) + "\n")
    monkeypatch.setattr(textrows, "CHUNK_BYTES", chunk_bytes)
    with pytest.raises(KinectError, match=r"far\.csv:701: joint Spine: position 1e\+09 m"):
        read_dataset(path)


def test_a_frame_cut_by_a_chunk_end_waits_for_its_rows(tmp_path, monkeypatch):
    source = need("msr_action3d")
    whole = outcome(source)
    for chunk_bytes in (33, 500, 1023):  # a joint line is about 35 bytes
        monkeypatch.setattr(textrows, "CHUNK_BYTES", chunk_bytes)
        assert same(outcome(source), whole)
    lines = source.read_text().splitlines()[:47]
    path = tmp_path / "cut.txt"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(KinectError, match=r"cut\.txt:47: truncated frame: 7 of its 20 joint lines"):
        read_dataset(path)


def test_a_line_longer_than_a_chunk_is_read_whole(monkeypatch):
    source = need("keraal")  # lines of about 1,600 bytes
    whole = outcome(source)
    monkeypatch.setattr(textrows, "CHUNK_BYTES", 64)
    assert same(outcome(source), whole)


def test_one_byte_order_mark_is_text_a_second_is_not(tmp_path):
    source = need("utkinect")
    one, two = tmp_path / "one.txt", tmp_path / "two.txt"
    one.write_bytes(b"\xef\xbb\xbf" + source.read_bytes())
    two.write_bytes(b"\xef\xbb\xbf" * 2 + source.read_bytes())
    assert same(outcome(one), outcome(source))
    with pytest.raises(KinectError, match=r"two\.txt:1: '\\ufeff' is not part of a number"):
        read_dataset(two, fmt="utkinect")


def test_binary_data_in_a_later_chunk_is_located(tmp_path, monkeypatch):
    source = need("labanotation")
    data = bytearray(source.read_bytes())
    line_start = [0] + [i + 1 for i, b in enumerate(data) if b == 10]
    data[line_start[99] + 3] = 0xFF
    path = tmp_path / "bin.csv"
    path.write_bytes(bytes(data))
    monkeypatch.setattr(textrows, "CHUNK_BYTES", 200)
    with pytest.raises(KinectError, match=r"bin\.csv:100: binary data"):
        read_dataset(path)


def test_the_file_is_read_only_to_the_size_it_had_when_opened(tmp_path):
    path = tmp_path / "grows.txt"
    path.write_bytes(b"1 2 3\n4 5 6\n")
    read = []
    for first_line, chunk, n_lines in textrows.chunks(path):
        read.append(chunk)
        with path.open("ab") as f:  # a writer appending as it is read
            f.write(b"7 8 9\n" * 1000)
    assert b"".join(read) == b"1 2 3\n4 5 6\n"


def test_vicon_quaternions_are_the_matrix_turned_into_y_up(tmp_path):
    source = need("keraal_vicon")
    m = read_dataset(source)
    raw = np.loadtxt(source, ndmin=2)[:, :119].reshape(-1, 17, 7)[..., 3:]
    seen = np.isfinite(m.orientations_abs[:, 0]).all(axis=-1)
    assert seen.sum() > 1000
    expected = Rotation.from_matrix(R_ZUP_TO_YUP @ Rotation.from_quat(raw[seen]).as_matrix())
    got = Rotation.from_quat(m.orientations_abs[:, 0][seen].astype(np.float64))
    assert np.degrees((expected.inv() * got).magnitude()).max() < 0.01


# -- the BVH reader converts its motion block and its forward kinematics in chunks too --------

BVH = DATA / "cmu-bvh-subject131" / "131_01.bvh"


@pytest.mark.parametrize("chunk_bytes", [1, 333, 1 << 22])
def test_bvh_motion_chunks_change_nothing(monkeypatch, chunk_bytes):
    if not BVH.is_file():
        pytest.skip(f"{BVH} is not in ../shared/data")
    from convert import bvh as bvh_module

    whole = bvh_module.read_bvh(BVH)
    monkeypatch.setattr(bvh_module, "_CHUNK_BYTES", chunk_bytes)
    monkeypatch.setattr(bvh_module, "_FK_CHUNK_FRAMES", 7)
    chunked = bvh_module.read_bvh(BVH)
    assert np.array_equal(chunked.motion, whole.motion)
    monkeypatch.undo()
    reference = bvh_module.bvh_to_motion(whole).positions_m
    monkeypatch.setattr(bvh_module, "_FK_CHUNK_FRAMES", 7)
    assert np.array_equal(bvh_module.bvh_to_motion(chunked).positions_m, reference)


def test_bvh_bad_value_in_a_later_chunk_is_located(tmp_path, monkeypatch):
    if not BVH.is_file():
        pytest.skip(f"{BVH} is not in ../shared/data")
    from convert import bvh as bvh_module
    from convert.errors import ConvertError

    lines = BVH.read_text().splitlines()
    motion = next(i for i, line in enumerate(lines) if line.strip() == "MOTION")
    bad = motion + 3 + 900
    words = lines[bad].split()
    words[4] = "x"
    lines[bad] = " ".join(words)
    path = tmp_path / "bad.bvh"
    path.write_text("\n".join(lines) + "\n")
    monkeypatch.setattr(bvh_module, "_CHUNK_BYTES", 4096)
    with pytest.raises(ConvertError, match=rf"bad\.bvh:{bad + 1}: .*value 4: 'x' is not a number"):
        bvh_module.read_bvh(path)

"""open_recording: what it mends without refusing reaches ``report``; BVH units are inferred."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from convert.bvh import BVH_UNITS, guess_bvh_units, read_bvh
from convert.errors import ConvertError, DancecapError
from convert.pipeline import convert_to_bvh_files
from convert.timing import resample_body
from kinect.datasets import read_dataset
from kinect.recordings import open_recording
from kinect.take import open_take
from resources import DEMO_TAKE

CMU = "cmu-bvh-subject131/131_01.bvh"


def opened(path, **options):
    """(motion, the lines reported) of open_recording."""
    lines: list[str] = []
    motion = open_recording(path, report=lines.append, **options)
    return motion, lines


def test_a_torn_take_says_how_many_bytes_were_dropped(tmp_path):
    whole = open_take(DEMO_TAKE)
    torn = tmp_path / "take.ktake"
    data = DEMO_TAKE.read_bytes()
    cut = whole.record_size - 288  # the last record keeps all but 288 of its bytes
    torn.write_bytes(data[:len(data) - cut])
    motion, lines = opened(torn)
    assert lines == [f"{torn}: {whole.record_size - cut} incomplete bytes at the end were dropped "
                     "(a cut-off recording; every complete frame was kept)"]
    assert motion.n_frames == whole.frames - 1


def test_a_whole_take_reports_nothing():
    motion, lines = opened(DEMO_TAKE)
    assert lines == [] and motion.n_frames > 0


def test_repeated_dataset_frames_are_reported_as_kept(data_dir):
    path = data_dir / "utkinect-action3d/joints_s01_e01.txt"
    repeated = read_dataset(path).meta["duplicate_frames"]
    assert repeated > 0
    motion, lines = opened(path)
    assert lines == [f"{path}: {repeated} frames repeat the frame index of the line before: kept as "
                     "extra frames at the same time"]
    assert np.count_nonzero(np.diff(motion.times_s) == 0) == repeated


def test_a_dataset_file_without_repeats_reports_nothing(data_dir):
    _, lines = opened(data_dir / "msrc-12/P1_1_1_p06.csv")
    assert lines == []


def cut_after_frames(src, dst, complete: int, extra: bytes = b"") -> int:
    """``src`` up to the end of frame line ``complete`` (1-based), then ``extra``;
    returns the number of header lines."""
    lines = src.read_bytes().splitlines(keepends=True)
    first_frame = next(i for i, line in enumerate(lines) if line.lower().startswith(b"frame time")) + 1
    dst.write_bytes(b"".join(lines[:first_frame + complete]) + extra)
    return first_frame


@pytest.mark.parametrize("extra", [b"", b"  ", b"12.5 -3.25 0.", b"1e"])
def test_a_cut_off_bvh_loads_its_complete_frames_when_not_strict(data_dir, tmp_path, extra):
    src = data_dir / CMU
    cut = tmp_path / "walk.bvh"
    header_lines = cut_after_frames(src, cut, 120, extra)
    with pytest.raises(ConvertError):
        open_recording(cut)
    motion, lines = opened(cut, strict=False)
    whole = read_bvh(src)
    assert motion.n_frames == 120
    last_line = header_lines + 120 + (1 if extra.strip() else 0)
    assert lines[0] == (f"{cut}:{last_line}: the file ends after 120 of {whole.n_frames} frames: "
                        "loaded the complete ones")
    assert lines[1].startswith(f"{cut}: units look like CMU motion capture units")
    np.testing.assert_array_equal(read_bvh(cut, strict=False).motion, whole.motion[:120])


def test_a_bvh_cut_in_its_hierarchy_is_refused_either_way(data_dir, tmp_path):
    data = (data_dir / CMU).read_bytes()
    cut = tmp_path / "walk.bvh"
    cut.write_bytes(data[:data.index(b"MOTION") - 50])
    for strict in (True, False):
        with pytest.raises(DancecapError) as info:
            open_recording(cut, strict=strict)
        assert info.value.line is not None and "unexpected end of file" in str(info.value)


@pytest.mark.parametrize("relpath, units", [(CMU, "cmu"), ("cmu-bvh-subject131/131_02.bvh", "cmu"),
                                            ("cmu-bvh-salsa-scaled/60_10_scaled.bvh", "m"),
                                            ("cmu-bvh-salsa-scaled/61_10_scaled.bvh", "m")])
def test_the_units_of_every_shared_bvh_are_inferred_and_reported(data_dir, relpath, units):
    path = data_dir / relpath
    guess = guess_bvh_units(read_bvh(path))
    assert guess.name == units
    motion, lines = opened(path)
    assert lines == [f"{path}: {guess.finding()}"]
    assert motion.meta["bvh_units"] == units
    # A person: the hips stand between 0.5 and 1.2 m above the feet in metres.
    p = motion.positions_m[:, 0]
    hips_above_feet = np.median(p[:, 0, 1] - np.min(p[:, :, 1], axis=1))
    assert 0.5 < hips_above_feet < 1.2, hips_above_feet


def test_every_shared_bvh_is_read_at_a_human_size(data_dir):
    files = sorted(data_dir.rglob("*.bvh"))
    assert len(files) >= 4
    for path in files:
        motion, lines = opened(path)
        guess = guess_bvh_units(read_bvh(path))
        # Hand to foot along the bones: 1.8-2.5 m for the dancers measured.
        assert 1.5 < guess.span_m < 3.0, (path, guess)
        assert BVH_UNITS[motion.meta["bvh_units"]] == guess.metres_per_unit


def test_cmu_units_are_cmus_published_scale(data_dir):
    guess = guess_bvh_units(read_bvh(data_dir / CMU))
    assert guess.metres_per_unit == pytest.approx(0.056444, abs=1e-6)
    assert guess.finding() == ("units look like CMU motion capture units (skeleton 39.3 units = "
                               "2.22 m end to end along its bones); read as such")


def test_given_units_are_used_and_not_reported(data_dir):
    path = data_dir / CMU
    guessed, _ = opened(path)
    motion, lines = opened(path, bvh_units="in")
    assert lines == [] and motion.meta["bvh_units"] == "in"
    np.testing.assert_allclose(motion.positions_m, guessed.positions_m * (0.0254 / BVH_UNITS["cmu"]),
                               rtol=1e-5)
    with pytest.raises(DancecapError, match="unknown BVH units 'ft'"):
        open_recording(path, bvh_units="ft")


@pytest.mark.parametrize("units", ["cm", "m"])
@pytest.mark.parametrize("profile", ["motionbuilder", "kinect"])
def test_our_own_bvh_reads_back_at_the_take_s_positions(tmp_path, units, profile):
    take = open_take(DEMO_TAKE).motion
    for converted in convert_to_bvh_files(take, tmp_path, name="duet", units=units, profile=profile,
                                           clean=False):
        motion, lines = opened(converted.path)
        assert motion.meta["bvh_units"] == units
        span = guess_bvh_units(read_bvh(converted.path)).span
        said = {"cm": f"centimetres (skeleton {span:.0f} cm", "m": f"metres (skeleton {span:.3g} m"}
        assert lines == [f"{converted.path}: units look like {said[units]} end to end along its bones); "
                         "read as such"]
        grid = resample_body(take, converted.body, fps=30.0)
        # BVH space to camera space: X and Z negated.
        p_m = motion.positions_m[:, 0].astype(np.float64) * [-1.0, 1.0, -1.0]
        at_source = converted.rig.joint_of_source
        have = at_source >= 0
        error_m = np.linalg.norm(p_m[:, at_source[have]] - grid.positions_m[:, have], axis=-1)
        valid = grid.valid[:, have]
        root = int(take.joint_set.roots[0])
        assert np.max(error_m[:, list(np.flatnonzero(have)).index(root)]) < 1e-3
        # The bones are the take's median lengths: a few mm off on average.
        assert error_m[valid].mean() < 0.01


def test_a_skeleton_without_size_is_read_in_metres_and_said_so(tmp_path):
    flat = tmp_path / "flat.bvh"
    flat.write_text("HIERARCHY\nROOT a\n{\n OFFSET 0 0 0\n CHANNELS 3 Xposition Yposition Zposition\n"
                    " JOINT b\n {\n  OFFSET 0 0 0\n  CHANNELS 1 Xrotation\n }\n}\n"
                    "MOTION\nFrames: 2\nFrame Time: 0.1\n1 2 3 0\n1 2 3 0\n")
    motion, lines = opened(flat)
    assert motion.meta["bvh_units"] == "m"
    assert lines == [f"{flat}: units unknown (the skeleton has no size); read as metres"]


def test_position_channels_below_the_root_count_as_bones(tmp_path):
    # Joint b is placed by its channels (its OFFSET is ignored): a 150 cm bone each frame.
    path = tmp_path / "channels.bvh"
    path.write_text("HIERARCHY\nROOT a\n{\n OFFSET 0 0 0\n CHANNELS 3 Xposition Yposition Zposition\n"
                    " JOINT b\n {\n  OFFSET 0 0 0\n  CHANNELS 3 Xposition Yposition Zposition\n"
                    "  End Site\n  {\n   OFFSET 0 70 0\n  }\n }\n}\n"
                    "MOTION\nFrames: 2\nFrame Time: 0.1\n0 0 0 0 150 0\n0 0 0 150 0 0\n")
    guess = guess_bvh_units(read_bvh(path))
    assert guess.span == pytest.approx(220.0) and guess.name == "cm"


def test_the_cmu_file_is_no_longer_a_giant(data_dir, tmp_path):
    # The issue: read as metres, CMU 131 stood about 20 m tall off screen.
    shutil.copy(data_dir / CMU, tmp_path / "131.bvh")
    motion, _ = opened(tmp_path / "131.bvh")
    p = motion.positions_m[:, 0]
    height_m = np.median(np.max(p[:, :, 1], axis=1) - np.min(p[:, :, 1], axis=1))
    assert 1.0 < height_m < 2.0, height_m

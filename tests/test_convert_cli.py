"""dancecap convert and check, end to end, on the real recordings and the demo."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from convert.bvh import read_bvh
from kinect.recordings import open_recording
from tests.test_cli import run_cli

KINECT_FILES = [
    "msrc-12/P1_1_1_p06.csv",
    "utkinect-action3d/joints_s01_e01.txt",
    "msr-action3d/a20_s08_e02_skeleton3D.txt",
    "precog-2016/Seq1_1.csv",
    "keraal/G3-Kinect-CTK-P1T1-Unknown-C-0.txt",
    "labanotation-kinect2/joints.csv",
]


@pytest.mark.parametrize("relpath", KINECT_FILES)
@pytest.mark.parametrize("profile", ["motionbuilder", "kinect"])
def test_convert_then_check_meets_the_exact_targets(tmp_path, data_dir, relpath, profile):
    src = data_dir / relpath
    out = tmp_path / "out.bvh"
    rc, _, err = run_cli("convert", str(src), "-o", str(out), "--profile", profile, check_rc=0)
    assert f"wrote {out}" in err
    text = out.read_text()
    frames = int(re.search(r"Frames:\s*(\d+)", text).group(1))
    frame_time = re.search(r"Frame Time:\s*(\S+)", text).group(1)
    motion_lines = text.split("Frame Time:")[1].strip().splitlines()[1:]
    assert frames == len(motion_lines)
    assert len(frame_time.replace("0.", "", 1).lstrip("0")) >= 7
    motion = open_recording(src)
    assert abs(frames * float(frame_time) - motion.duration_s) <= float(frame_time) + 1e-9

    rc, out_json, _ = run_cli("check", str(out), "--against", str(src), "--json", check_rc=0)
    report = json.loads(out_json)
    overall = report["overall"]
    assert overall["mean"] <= 0.1 and overall["p99"] <= 0.5, overall
    assert report["flips"] == 0 and report["euler_jumps"] == 0
    assert abs(report["duration_diff_s"]) <= float(frame_time) + 1e-9


def test_paper_method_is_measured_not_tuned(tmp_path, data_dir):
    src = data_dir / "msrc-12/P1_1_1_p06.csv"
    results = {}
    for method in ("exact", "paper"):
        out = tmp_path / f"{method}.bvh"
        run_cli("convert", str(src), "-o", str(out), "--method", method, check_rc=0)
        _, out_json, _ = run_cli("check", str(out), "--against", str(src), "--json", check_rc=0)
        results[method] = json.loads(out_json)["overall"]["mean"]
    assert np.isfinite(results["paper"])
    assert results["exact"] < results["paper"]


def test_two_dancers_give_two_files_and_check_finds_each(tmp_path):
    rc, _, err = run_cli("convert", "demo", "-o", str(tmp_path), "--units", "m", check_rc=0)
    files = sorted(p.name for p in tmp_path.glob("*.bvh"))
    assert files == ["demo_salsa_dancer1.bvh", "demo_salsa_dancer2.bvh"]
    roots = []
    for name in files:
        bvh = read_bvh(tmp_path / name)
        roots.append(bvh.motion[:, :3])
        _, out_json, _ = run_cli("check", str(tmp_path / name), "--against", "demo", "--json", check_rc=0)
        report = json.loads(out_json)
        assert report["overall"]["p99"] <= 0.5
    # Metres, and two different dancers about a metre apart.
    gap = np.linalg.norm(roots[0][:, [0, 2]] - roots[1][:, [0, 2]], axis=1)
    assert 0.2 < np.median(gap) < 2.0


def test_rotation_order_and_units_are_written(tmp_path, data_dir):
    src = data_dir / "precog-2016/Seq1_1.csv"
    out = tmp_path / "yxz.bvh"
    run_cli("convert", str(src), "-o", str(out), "--rotation-order", "YXZ", "--units", "m", check_rc=0)
    text = out.read_text()
    assert "CHANNELS 6 Xposition Yposition Zposition Yrotation Xrotation Zrotation" in text
    assert "CHANNELS 3 Yrotation Xrotation Zrotation" in text
    bvh = read_bvh(out)
    lengths = np.linalg.norm(bvh.skeleton.offsets, axis=1)
    assert 0.05 < np.max(lengths) < 1.0          # metres, not centimetres


def test_existing_output_is_kept_unless_forced(tmp_path, data_dir):
    src = data_dir / "precog-2016/Seq1_1.csv"
    out = tmp_path / "x.bvh"
    out.write_text("precious")
    rc, _, err = run_cli("convert", str(src), "-o", str(out))
    assert rc == 2 and "already exists" in err and out.read_text() == "precious"
    run_cli("convert", str(src), "-o", str(out), "--force", check_rc=0)
    assert out.read_text().startswith("HIERARCHY")


@pytest.mark.parametrize("relpath", ["msr-action3d/a13_s09_e02_skeleton3D.txt", "precog-2016/Seq2_10.csv"])
def test_a_take_without_a_skeleton_is_a_clear_error(tmp_path, data_dir, relpath):
    rc, _, err = run_cli("convert", str(data_dir / relpath), "-o", str(tmp_path / "x.bvh"))
    assert rc == 2 and "no usable skeleton" in err and err.count("\n") == 1
    assert not (tmp_path / "x.bvh").exists()


@pytest.mark.parametrize("args, fragment", [
    (["--rotation-order", "XXY"], "rotation order"),
    (["--fps", "0"], "positive"),
    (["--method", "magic"], "invalid choice"),
])
def test_bad_options_are_one_line(tmp_path, data_dir, args, fragment):
    rc, _, err = run_cli("convert", str(data_dir / "precog-2016/Seq1_1.csv"), "-o",
                         str(tmp_path / "x.bvh"), *args)
    assert rc == 2 and fragment in err and err.count("\n") == 1


def test_convert_body_reports_the_time_of_each_step(data_dir):
    from convert.pipeline import convert_body
    from kinect.datasets import read_dataset

    motion = read_dataset(data_dir / "msrc-12" / "P1_1_1_p06.csv")
    timings: dict[str, float] = {}
    converted = convert_body(motion, 0, timings=timings)
    assert set(timings) == {"cleanup", "resample", "rig", "solve", "euler"}
    assert all(seconds > 0 for seconds in timings.values())
    raw_timings: dict[str, float] = {}
    convert_body(motion, 0, clean=False, timings=raw_timings)
    assert raw_timings["cleanup"] < 0.01 < timings["cleanup"]
    assert converted.euler_deg.shape == (converted.frames, len(converted.rig), 3)


def test_cleanup_is_on_by_default_and_off_is_the_exact_conversion(tmp_path, data_dir):
    src = data_dir / "precog-2016/Seq1_1.csv"
    on, off = tmp_path / "on.bvh", tmp_path / "off.bvh"
    _, _, err_on = run_cli("convert", str(src), "-o", str(on), check_rc=0)
    _, _, err_off = run_cli("convert", str(src), "-o", str(off), "--clean", "off", check_rc=0)
    assert "; cleanup: " in err_on and "swaps undone" in err_on
    assert "no cleanup" in err_off
    # check measures each file against what it was made from, and keeps cleanup's
    # corrections apart from the solver's error.
    _, text, _ = run_cli("check", str(on), "--against", str(src), check_rc=0)
    assert "cleanup (not the solver's error):" in text and "joints moved" in text
    _, j_on, _ = run_cli("check", str(on), "--against", str(src), "--json", check_rc=0)
    _, j_off, _ = run_cli("check", str(off), "--against", str(src), "--json", "--clean", "off",
                          check_rc=0)
    on_report, off_report = json.loads(j_on), json.loads(j_off)
    assert on_report["overall"]["mean"] <= 0.1 and off_report["overall"]["mean"] <= 0.1
    assert off_report["cleanup"] is None
    moved = on_report["cleanup"]["moved"]
    assert moved["samples"] > 0 and moved["mean_mm"] > 0
    # The cleaned BVH against the raw recording: the corrections show up as error there.
    _, j_mixed, _ = run_cli("check", str(on), "--against", str(src), "--json", "--clean", "off",
                            check_rc=0)
    assert json.loads(j_mixed)["overall"]["mean"] > on_report["overall"]["mean"]


def test_clean_takes_on_or_off_only(tmp_path, data_dir):
    src = data_dir / "msrc-12/P1_1_1_p06.csv"
    rc, _, err = run_cli("convert", str(src), "-o", str(tmp_path / "x.bvh"), "--clean", "maybe")
    assert rc == 2 and "expected on or off" in err and "\n" not in err.strip()

"""The dancecap command line: info and record, exit codes, one-line errors."""

from __future__ import annotations

import json
import os
import pty
import re
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from app.cli import main
from convert.motion import Motion
from convert.skeleton import KINECT_V1
from kinect.replay import LOOP_GAP_S
from kinect.take import open_take, write_take

REPO = Path(__file__).resolve().parents[1]

DATA_FILES = [
    "utkinect-action3d/joints_s01_e01.txt",
    "msrc-12/P1_1_1_p06.csv",
    "msr-action3d/a01_s01_e01_skeleton3D.txt",
    "msr-action3d/a13_s09_e02_skeleton3D.txt",
    "precog-2016/Seq1_1.csv",
    "precog-2016/Seq2_10.csv",
    "keraal/G3-Kinect-CTK-P1T1-Unknown-C-0.txt",
    "keraal/G3-Vicon-CTK-P1T1-Unknown-C-0.txt",
    "keraal/positions_only/Assis1Maxime_SkeletonSequence1.txt",
    "labanotation-kinect2/joints.csv",
    "cmu-bvh-subject131/131_01.bvh",
    "cmu-bvh-salsa-scaled/60_10_scaled.bvh",
]


def run_cli(*args, check_rc=None):
    """Runs the installed entry point the way a user does; returns (rc, stdout, stderr)."""
    exe = Path(sys.executable).with_name("dancecap")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "app.cli"]
    result = subprocess.run(cmd + list(args), capture_output=True, text=True, cwd=REPO, timeout=120)
    if check_rc is not None:
        assert result.returncode == check_rc, result.stderr
    return result.returncode, result.stdout, result.stderr


def _small_take(path: Path, frames=90) -> Motion:
    rng = np.random.default_rng(1)
    base = rng.normal(scale=0.3, size=(1, 1, 20, 3)).astype(np.float32) + np.float32([0, 0, 2.5])
    drift = np.linspace(0, 0.5, frames, dtype=np.float32)[:, None, None, None]
    motion = Motion.from_positions(KINECT_V1, base + drift, meta={"title": "test", "dancer": "A"})
    write_take(path, motion)
    return motion


@pytest.mark.parametrize("relpath", DATA_FILES)
def test_info_json_on_every_kind_of_real_file(data_dir, relpath):
    rc, out, err = run_cli("info", str(data_dir / relpath), "--json", check_rc=0)
    info = json.loads(out)
    for key in ("format", "joint_set", "frames", "duration_s", "bodies"):
        assert key in info
    assert info["frames"] > 0
    assert info["duration_s"] > 0.5
    assert info["bodies"] in (0, 1)
    fractions = info["joint_states"]
    for f in fractions.values():
        assert f["tracked"] + f["inferred"] + f["missing"] == pytest.approx(1.0, abs=1e-3)


def test_every_file_in_shared_data_gives_figures_or_one_line(data_dir):
    for path in sorted(p for p in data_dir.rglob("*") if p.is_file()):
        rc, out, err = run_cli("info", str(path), "--json")
        if rc == 0:
            info = json.loads(out)
            assert info["frames"] > 0, path
        else:
            assert rc == 2, (path, err)
            assert "Traceback" not in err
            assert len(err.strip().splitlines()) == 1 and str(path) in err, (path, err)


def test_info_text_lists_joint_fractions(data_dir):
    rc, out, _ = run_cli("info", str(data_dir / "msrc-12/P1_1_1_p06.csv"), check_rc=0)
    assert "frames:       1027" in out
    assert "HipCenter" in out and "FootRight" in out
    assert "gaps:" in out


def test_info_on_the_demo():
    rc, out, _ = run_cli("info", "demo", "--json", check_rc=0)
    info = json.loads(out)
    assert info["format"] == "ktake" and info["joint_set"] == "kinect_v1" and info["bodies"] == 2


@pytest.mark.parametrize("content, fragment", [
    (b"", "not a recording"),
    (b"hello world\n", "not a recording"),
    (b"\x89PNG\r\n\x1a\n" + bytes(range(256)), "not a recording"),
])
def test_info_rejects_bad_input_with_one_line(tmp_path, content, fragment):
    bad = tmp_path / "bad.txt"
    bad.write_bytes(content)
    rc, out, err = run_cli("info", str(bad))
    assert rc == 2 and out == ""
    assert err.count("\n") == 1 and str(bad) in err and fragment in err


def test_info_missing_file_and_bad_option(tmp_path):
    rc, _, err = run_cli("info", str(tmp_path / "nope.ktake"))
    assert rc == 2 and "nope.ktake" in err and err.count("\n") == 1
    rc, _, err = run_cli("record", "--source", "demo", "-o", str(tmp_path / "x.ktake"), "--speed", "fast")
    assert rc == 2 and "speed" in err and err.count("\n") == 1


def test_info_reports_a_cut_off_take(tmp_path):
    path = tmp_path / "cut.ktake"
    _small_take(path)
    size = path.stat().st_size
    with open(path, "r+b") as f:
        f.truncate(size - 7)
    rc, out, _ = run_cli("info", str(path), "--json", check_rc=0)
    info = json.loads(out)
    assert info["frames"] == 89 and info["dropped_bytes"] > 0


def test_record_from_a_take_at_max_speed(tmp_path):
    src, out = tmp_path / "src.ktake", tmp_path / "out.ktake"
    motion = _small_take(src)
    rc, _, err = run_cli("record", "--source", str(src), "--speed", "max", "-o", str(out),
                         "--title", "Jota", "--dancer", "Ana", "--dance", "Jota aragonesa",
                         "--notes", "warm-up", check_rc=0)
    assert "recorded 90 frames" in err and ", 0 dropped" in err
    with open_take(out) as take:
        assert take.frames == 90 and take.dropped_bytes == 0
        recorded = take.motion
        meta = recorded.meta
        assert (meta["title"], meta["dancer"], meta["dance"], meta["notes"]) == (
            "Jota", "Ana", "Jota aragonesa", "warm-up")
        assert meta["recorded_from"]["title"] == "test" and meta["start_time"]
        np.testing.assert_array_equal(recorded.positions_m, motion.positions_m)
        np.testing.assert_allclose(recorded.times_s, motion.times_s)


def test_info_text_names_the_dance_the_bodies_and_the_source_apart(tmp_path):
    path = tmp_path / "duet.ktake"
    rng = np.random.default_rng(2)
    positions = rng.normal(scale=0.3, size=(30, 2, 20, 3)).astype(np.float32) + np.float32([0, 0, 2.5])
    write_take(path, Motion.from_positions(KINECT_V1, positions), title="Duet", dance="Tango",
               body_names=["Ana", ""], start_time="2026-12-15T09:30:12.345+01:00",
               recorded_from={"title": "Salsa (CMU)", "notes": "mocap.cs.cmu.edu credits"})
    _, out, err = run_cli("info", str(path), check_rc=0)
    lines = dict(line.split(":", 1) for line in out.splitlines() if ":" in line and line[0] != " ")
    assert lines["title"].strip() == "Duet" and lines["dance"].strip() == "Tango"
    assert lines["dancers"].strip() == "Ana"
    assert lines["recorded at"].strip() == "2026-12-15T09:30:12.345+01:00"
    assert lines["source"].strip() == "Salsa (CMU)"
    assert lines["credits"].strip() == "mocap.cs.cmu.edu credits"
    assert "notes" not in lines and err == ""


def test_info_shows_and_warns_about_what_a_reader_mended(tmp_path, data_dir):
    path = tmp_path / "cut.ktake"
    _small_take(path)
    with open(path, "r+b") as f:
        f.truncate(path.stat().st_size - 7)
    _, out, err = run_cli("info", str(path), check_rc=0)
    assert "recovered:" in out and "incomplete bytes at the end were dropped" in out
    assert err.startswith("dancecap: warning: ") and str(path) in err and err.count("\n") == 1
    utk = data_dir / "utkinect-action3d/joints_s01_e01.txt"
    _, out, err = run_cli("info", str(utk), check_rc=0)
    assert "duplicates:   15 frames repeat" in out
    assert err.startswith("dancecap: warning: ") and "15 frames repeat" in err


def test_every_option_has_help(tmp_path):
    _, record, _ = run_cli("record", "--help", check_rc=0)
    for option, words in (("--title", "title"), ("--dancer", "who dances"),
                          ("--dance", "the dance"), ("--notes", "anything else")):
        assert option in record and words in record
    _, devices, _ = run_cli("devices", "--help", check_rc=0)
    assert "OpenNI2" in devices and "what to" in devices
    _, check, _ = run_cli("check", "--help", check_rc=0)
    assert "OUT.bvh" in check and "the BVH file to measure" in check
    _, convert, _ = run_cli("convert", "--help", check_rc=0)
    for choice in ("{exact,paper}", "{motionbuilder,kinect}", "{cm,m}", "XYZ, XZY, YXZ, YZX, ZXY, ZYX"):
        assert choice in convert


def test_convert_to_a_folder_with_a_trailing_slash_creates_it(tmp_path):
    out = tmp_path / "new" / "bvh"
    rc, _, err = run_cli("convert", "demo", "-o", f"{out}/", check_rc=0)
    assert f"created folder {out}" in err
    assert sorted(p.name for p in out.iterdir()) == ["demo_salsa_dancer1.bvh", "demo_salsa_dancer2.bvh"]
    assert not (tmp_path / "new" / "bvh.bvh").exists()
    # Into a folder that exists now, the files are there: one line, with the CLI's own hint.
    rc, _, err = run_cli("convert", "demo", "-o", str(out))
    assert rc == 2 and err.count("\n") == 1
    assert err.strip().endswith("already exists (use --force to replace it)")
    assert "created folder" not in err


def test_convert_of_a_bad_input_creates_no_folder(tmp_path):
    bad = tmp_path / "bad.bvh"
    bad.write_text("HIERARCHY\n")
    out = tmp_path / "new"
    rc, _, err = run_cli("convert", str(bad), "-o", f"{out}/")
    assert rc == 2 and err.count("\n") == 1 and "bad.bvh" in err
    assert not out.exists()


def test_convert_several_inputs_want_a_folder(tmp_path):
    rc, _, err = run_cli("convert", "demo", "demo", "-o", str(tmp_path / "x"))
    assert rc == 2 and "must be a folder" in err and err.count("\n") == 1
    assert not (tmp_path / "x").exists()


def test_the_app_takes_folder_must_not_be_a_file(tmp_path, capsys):
    not_a_folder = tmp_path / "file.txt"
    not_a_folder.write_text("x")
    assert main(["--output", str(not_a_folder)]) == 2
    err = capsys.readouterr().err
    assert err == f"dancecap: {not_a_folder}: not a folder\n"


def test_record_seconds_loops_a_short_source_with_a_gap_at_the_seam(tmp_path):
    src, out = tmp_path / "src.ktake", tmp_path / "out.ktake"
    _small_take(src, frames=30)
    run_cli("record", "--source", str(src), "--speed", "max", "--seconds", "2.5", "-o", str(out),
            check_rc=0)
    # One pass (1 s), the loop gap (1 s), half a second of the next pass.
    with open_take(out) as take:
        assert take.frames == 30 + 15
        steps = np.diff(take.motion.times_s)
        assert np.all(steps > 0)
        np.testing.assert_allclose(steps[29], 1 / 30 + LOOP_GAP_S)
    _, info, _ = run_cli("info", str(out), "--json", check_rc=0)
    gaps = json.loads(info)["gaps"]
    assert gaps["count"] == 1 and gaps["longest_s"] > 0.5  # never interpolated across


@pytest.fixture
def two_busy_loops():
    """Two processes spinning on the CPU, as on a loaded 2-core CI machine."""
    loops = [subprocess.Popen([sys.executable, "-c", "while 1: pass"]) for _ in range(2)]
    try:
        yield
    finally:
        for loop in loops:
            loop.kill()
            loop.wait(timeout=10)


def hour_of_two_dancers(path: Path) -> Motion:
    """One hour at 30 fps (108,000 frames), Kinect v1, two dancers that move every frame."""
    n = 108_000
    rng = np.random.default_rng(3)
    base = rng.normal(scale=0.3, size=(1, 2, 20, 3)).astype(np.float32) + np.float32([0, 0, 2.5])
    sway = np.sin(np.arange(n, dtype=np.float32) / 30)[:, None, None, None] * np.float32(0.2)
    motion = Motion.from_positions(KINECT_V1, base + sway, meta={"title": "an hour"})
    write_take(path, motion)
    return motion


def test_record_an_hour_at_max_speed_on_a_loaded_machine_keeps_every_frame(tmp_path, two_busy_loops):
    src, out = tmp_path / "hour.ktake", tmp_path / "copy.ktake"
    hour_of_two_dancers(src)
    rc, _, err = run_cli("record", "--source", str(src), "--speed", "max", "-o", str(out),
                         check_rc=0)
    assert "recorded 108000 frames" in err and ", 0 dropped" in err and "warning" not in err
    with open_take(out) as copy, open_take(src) as original:
        assert copy.frames == 108_000 and copy.dropped_bytes == 0
        assert copy.motion.positions_m.tobytes() == original.motion.positions_m.tobytes()
        np.testing.assert_array_equal(copy.motion.times_s, original.motion.times_s)


def test_record_never_overwrites(tmp_path):
    src = tmp_path / "src.ktake"
    _small_take(src)
    before = src.read_bytes()
    rc, _, err = run_cli("record", "--source", str(src), "--speed", "max", "-o", str(src))
    assert rc == 2 and "exists" in err
    assert src.read_bytes() == before


def test_record_prints_progress_and_ctrl_c_keeps_the_take(tmp_path):
    # Progress is for a terminal: one line rewritten in place ("\r"); stderr is a pty here.
    out = tmp_path / "live.ktake"
    exe = Path(sys.executable).with_name("dancecap")
    master, slave = pty.openpty()
    proc = subprocess.Popen([str(exe), "record", "--source", "demo", "--seconds", "60", "-o", str(out)],
                            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=slave,
                            cwd=REPO)
    os.close(slave)
    seen = b""
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        if select.select([master], [], [], 1.0)[0]:
            seen += os.read(master, 4096)
        counts = re.findall(rb"\rrecorded (\d+) frames", seen)
        if counts and int(counts[-1]) >= 45:
            break
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=20) == 0
    while True:
        try:
            chunk = os.read(master, 4096)
        except OSError:  # EIO: the child closed its end
            break
        if not chunk:
            break
        seen += chunk
    os.close(master)
    assert len(re.findall(rb"\rrecorded \d+ frames", seen)) >= 3
    assert b"stopped by Ctrl+C" in seen
    with open_take(out) as take:
        assert take.frames >= 45 and take.dropped_bytes == 0
        take.verify()


def test_record_to_a_pipe_prints_only_the_summary(tmp_path):
    rc, _, err = run_cli("record", "--source", "demo", "--seconds", "1", "--speed", "max", "-o",
                         str(tmp_path / "x.ktake"))
    assert rc == 0, err
    (line,) = err.splitlines()
    assert line.startswith("recorded 30 frames (") and "x.ktake, 0 dropped" in line
    assert "\r" not in err


def test_main_returns_2_without_traceback(tmp_path, capsys):
    assert main(["info", os.fspath(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.count("\n") == 1


def test_devices_lists_sensors_and_runtimes_with_fixes():
    rc, out, err = run_cli("devices", check_rc=0)
    assert out.startswith("USB:") and "OpenNI2:" in out and "NiTE2:" in out
    # Nothing is plugged in here and NiTE2 is not in Debian: each gets a line saying what to do.
    fixes = out.split("To fix:")[1].strip().splitlines()
    assert any("Kinect" in line for line in fixes) and any("NITE2_REDIST64" in line for line in fixes)
    assert all(line.startswith("- ") for line in fixes)

"""The CLI against hostile input (issue 13): one line and exit 2, never a
traceback; Ctrl+C is exit 130; no write replaces an input; a killed or
interrupted conversion leaves no temporary file and can be completed; a full
disk leaves nothing behind.  Signals and exit codes are checked on the CLI in
a child process, the way a user runs it."""

from __future__ import annotations

import dataclasses
import json
import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from convert.bvh import read_bvh
from kinect.recordings import open_recording
from kinect.take import write_take
from tests.test_cli import REPO, run_cli

REPRO = Path(__file__).resolve().parents[2] / "shared" / "repro-hostile"
CMU = "cmu-bvh-subject131/131_01.bvh"


def one_line(err: str) -> str:
    """The one error line of a failed run (warnings and progress apart), with no traceback."""
    assert "Traceback" not in err, err
    errors = [line for line in err.splitlines()
              if line.startswith("dancecap") and not line.startswith("dancecap: warning:")]
    assert len(errors) == 1, err
    return errors[0]


def only_line(err: str) -> str:
    """The error line of a failed run whose stderr holds nothing else but warnings."""
    line = one_line(err)
    others = [x for x in err.splitlines() if x != line and not x.startswith("dancecap: warning:")]
    assert not others, err
    return line


def temp_files(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".tmp"))


def repro(name: str) -> Path:
    path = REPRO / name
    if not path.is_file():
        pytest.skip(f"reproduction {path} not found")
    return path


def cli_command(*args) -> list[str]:
    exe = Path(sys.executable).with_name("dancecap")
    return ([str(exe)] if exe.exists() else [sys.executable, "-m", "app.cli"]) + list(args)


@pytest.fixture(scope="module")
def long_duet(tmp_path_factory) -> Path:
    """The two-dancer demo played 24 times over (8 minutes): long enough to
    interrupt a conversion between its dancers."""
    demo = open_recording(REPO / "resources" / "demo_salsa.ktake")
    n, repeats = demo.n_frames, 24
    tiled = {}
    for field in ("positions_m", "states", "body_ids", "orientations_abs", "orientations_hier",
                  "floor_planes"):
        a = getattr(demo, field)
        if a is not None:
            tiled[field] = np.concatenate([a] * repeats)
    step = demo.duration_s + 1.0
    tiled["times_s"] = np.concatenate([demo.times_s + k * step for k in range(repeats)])
    tiled["frame_values"] = {k: np.concatenate([v] * repeats) for k, v in demo.frame_values.items()}
    motion = dataclasses.replace(demo, **tiled)
    assert motion.n_frames == n * repeats
    path = tmp_path_factory.mktemp("long") / "duet.ktake"
    write_take(path, motion)
    return path


# -- R01: record failing at its first frame -------------------------------------------------

def test_record_to_a_dangling_symlink_is_one_line(tmp_path):
    out = tmp_path / "x.ktake"
    out.symlink_to(tmp_path / "nowhere" / "x.ktake")
    rc, _, err = run_cli("record", "--source", "demo", "--seconds", "1", "--speed", "max",
                         "-o", str(out))
    assert rc == 2
    assert "x.ktake" in one_line(err)


def test_record_with_a_title_that_is_not_utf8_is_one_line(tmp_path):
    out = tmp_path / "x.ktake"
    result = subprocess.run(cli_command("record", "--source", "demo", "--seconds", "1", "--speed",
                                        "max", "--title", os.fsdecode(b"bad\xff"), "-o", str(out)),
                            capture_output=True, text=True, cwd=REPO, timeout=120)
    assert result.returncode == 2
    assert "--title" in one_line(result.stderr)
    assert not out.exists()


def test_record_onto_a_full_disk_is_one_line_and_no_traceback(tmp_path):
    out = tmp_path / "x.ktake"
    result = _run_with_file_size_limit(tmp_path, 4096, "record", "--source", "demo", "--seconds",
                                       "5", "--speed", "max", "-o", str(out))
    assert result.returncode == 2, result.stderr
    assert "x.ktake" in only_line(result.stderr)


def test_record_from_a_source_of_too_many_joints_is_one_line_before_any_file(tmp_path):
    out = tmp_path / "x.ktake"
    rc, _, err = run_cli("record", "--source", str(repro("r09_chain1200.bvh")), "--seconds", "1",
                         "--speed", "max", "-o", str(out))
    assert rc == 2
    assert only_line(err).endswith("x.ktake: a take holds at most 1024 joints, the source has 1201")
    assert not out.exists() and not list(tmp_path.iterdir())


def _run_with_file_size_limit(cwd: Path, max_bytes: int, *args) -> subprocess.CompletedProcess:
    """The CLI with every file limited to ``max_bytes``: a full disk (EFBIG) without a real one."""

    def limit():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (max_bytes, max_bytes))

    return subprocess.run(cli_command(*args), capture_output=True, text=True, cwd=REPO,
                          timeout=300, preexec_fn=limit)


# -- R02, R03, R19: a clock the frames cannot justify -------------------------------------------

def _bvh_with_frame_time(data_dir: Path, tmp_path: Path, frame_time: str) -> Path:
    text = (data_dir / CMU).read_text()
    path = tmp_path / "F.bvh"
    lines = [f"Frame Time: {frame_time}" if line.startswith("Frame Time:") else line
             for line in text.splitlines()]
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.parametrize("frame_time", ["3600", "1e308", "1e30", "1e-9"])
def test_convert_refuses_a_bvh_frame_time_out_of_bounds(data_dir, tmp_path, frame_time):
    src = _bvh_with_frame_time(data_dir, tmp_path, frame_time)
    out = tmp_path / "x.bvh"
    rc, _, err = run_cli("convert", str(src), "--profile", "kinect", "-o", str(out))
    assert rc == 2
    assert "F.bvh" in one_line(err)
    assert not out.exists()


@pytest.mark.parametrize("name", ["r02_utk_index_jump.txt", "r03_fps_1e-300.ktake",
                                  "r03_time_nan.ktake"])
def test_convert_refuses_a_clock_the_frames_cannot_justify(tmp_path, name):
    src = repro(name)
    out = tmp_path / "x.bvh"
    rc, _, err = run_cli("convert", str(src), "-o", str(out))
    assert rc == 2
    assert name in one_line(err)
    assert list(tmp_path.iterdir()) == []


def test_info_json_of_a_nan_time_is_one_line_not_invalid_json():
    rc, out, err = run_cli("info", str(repro("r03_time_nan.ktake")), "--json")
    assert rc == 2
    assert out == ""
    assert "r03_time_nan.ktake" in one_line(err)


def test_record_from_a_bvh_of_a_billion_fps_ends_in_one_line(data_dir, tmp_path):
    src = _bvh_with_frame_time(data_dir, tmp_path, "1e-9")
    out = tmp_path / "x.ktake"
    rc, _, err = run_cli("record", "--source", str(src), "--seconds", "2", "--speed", "max",
                         "-o", str(out))
    assert rc == 2
    assert "F.bvh" in one_line(err)
    assert not out.exists()


# -- R16: no write replaces an input -------------------------------------------------------------

@pytest.mark.parametrize("target", [None, "walk.bvh", "link.bvh"])
def test_convert_force_never_writes_over_its_own_input(data_dir, tmp_path, target):
    src = tmp_path / "walk.bvh"
    src.write_bytes((data_dir / CMU).read_bytes())
    before = src.read_bytes()
    (tmp_path / "link.bvh").symlink_to(src)
    args = ["convert", str(src), "--profile", "kinect", "--force"]
    if target is not None:
        args += ["-o", str(tmp_path / target)]
    rc, _, err = run_cli(*args)
    assert rc == 2
    assert "input" in one_line(err)
    assert src.read_bytes() == before


# -- R10, R13: Ctrl+C, SIGKILL and a full disk during a conversion --------------------------------

def _start_convert(src: Path, out: Path) -> subprocess.Popen:
    return subprocess.Popen(cli_command("convert", str(src), "-o", f"{out}{os.sep}", "--clean",
                                        "off"),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO)


def _wait_for(condition, process: subprocess.Popen, timeout_s: float = 240.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert process.poll() is None, process.communicate()
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.005)


def test_ctrl_c_during_convert_is_one_line_exit_130_and_keeps_the_finished_dancer(long_duet,
                                                                                   tmp_path):
    out = tmp_path / "out"
    process = _start_convert(long_duet, out)
    first = out / "duet_dancer1.bvh"
    _wait_for(first.exists, process)
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=120)
    assert process.returncode == 130, err
    assert "Ctrl+C" in one_line(err)
    assert temp_files(out) == []
    assert read_bvh(first).n_frames > 0
    assert not (out / "duet_dancer2.bvh").exists()
    # The interrupted set is completed by the same command again, without --force.
    rc, _, err = run_cli("convert", str(long_duet), "-o", f"{out}{os.sep}", "--clean", "off")
    assert rc == 0, err
    assert sorted(p.name for p in out.iterdir()) == ["duet_dancer1.bvh", "duet_dancer2.bvh"]


def test_ctrl_c_while_a_file_is_written_leaves_no_temporary_file(long_duet, tmp_path):
    out = tmp_path / "out"
    process = _start_convert(long_duet, out)
    _wait_for(lambda: out.is_dir() and temp_files(out), process)
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=120)
    assert process.returncode == 130, err
    one_line(err)
    assert temp_files(out) == []


def test_a_conversion_killed_between_dancers_is_completed_by_the_next_run(long_duet, tmp_path):
    out = tmp_path / "out"
    process = _start_convert(long_duet, out)
    first = out / "duet_dancer1.bvh"
    _wait_for(first.exists, process)
    process.kill()
    process.communicate(timeout=60)
    assert not (out / "duet_dancer2.bvh").exists()
    # Without --force: the killed run's own dancer 1 is replaced, nothing else.
    rc, _, err = run_cli("convert", str(long_duet), "-o", f"{out}{os.sep}", "--clean", "off")
    assert rc == 0, err
    assert sorted(p.name for p in out.iterdir()) == ["duet_dancer1.bvh", "duet_dancer2.bvh"]
    # Once complete, the set is not replaced again without --force.
    rc, _, err = run_cli("convert", str(long_duet), "-o", f"{out}{os.sep}", "--clean", "off")
    assert rc == 2
    assert "already exists" in one_line(err)


def test_a_conversion_killed_while_writing_leaves_a_temp_the_next_run_removes(long_duet, tmp_path):
    out = tmp_path / "out"
    process = _start_convert(long_duet, out)
    _wait_for(lambda: out.is_dir() and temp_files(out), process)
    process.kill()
    process.communicate(timeout=60)
    left = temp_files(out)
    if not left:
        pytest.skip("the child finished its write before the kill landed")
    rc, _, err = run_cli("convert", str(long_duet), "-o", f"{out}{os.sep}", "--clean", "off")
    assert rc == 0, err
    assert temp_files(out) == []
    assert sorted(p.name for p in out.iterdir()) == ["duet_dancer1.bvh", "duet_dancer2.bvh"]


def test_convert_onto_a_full_disk_is_one_line_and_leaves_no_file(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    result = _run_with_file_size_limit(tmp_path, 100_000, "convert", "demo", "-o", f"{out}{os.sep}")
    assert result.returncode == 2, result.stderr
    assert "demo_salsa_dancer1.bvh" in one_line(result.stderr)
    assert list(out.iterdir()) == []


# -- R04: a damaged take ------------------------------------------------------------------------

@pytest.mark.parametrize("command", ["convert", "check", "record"])
def test_a_damaged_take_is_refused_by_default_and_skipped_when_asked(tmp_path, command):
    src = repro("r04_damaged_frame6.ktake")
    against = repro("r_demo3s.ktake")
    run_cli("convert", str(against), "-o", str(tmp_path / "good.bvh"), check_rc=0)
    bvh = sorted(tmp_path.glob("good*.bvh"))[0]
    out = tmp_path / ("x.ktake" if command == "record" else "x.bvh")
    args = {"convert": ["convert", str(src), "-o", str(out)],
            "check": ["check", str(bvh), "--against", str(src)],
            "record": ["record", "--source", str(src), "--speed", "max", "-o", str(out)]}[command]
    rc, _, err = run_cli(*args)
    assert rc == 2
    line = one_line(err)
    assert "r04_damaged_frame6.ktake: offset 7552 (frame 6): checksum mismatch" in line
    assert line.endswith("(--skip-damaged reads the take without its damaged frames)")
    assert not out.exists()
    rc, _, err = run_cli(*args, "--skip-damaged")
    assert rc == 0, err
    assert "damaged" in err


def test_info_of_a_damaged_take_names_the_damage_and_with_skip_damaged_describes_the_rest():
    src = repro("r04_damaged_frame6.ktake")
    rc, _, err = run_cli("info", str(src))
    assert rc == 2 and "frame 6): checksum mismatch (--skip-damaged" in only_line(err)
    rc, out, err = run_cli("info", str(src), "--skip-damaged")
    assert rc == 0, err
    assert "1 damaged frame (checksum mismatch) left out, the first frame 6" in err
    assert "frames:       89" in out
    assert "damaged:      1 frame with a checksum mismatch, left out of this summary" in out
    rc, out, err = run_cli("info", str(src), "--skip-damaged", "--json")
    assert rc == 0 and json.loads(out)["damaged_frames_skipped"] == 1


# -- R15: BVH input units ----------------------------------------------------------------------

def test_units_in_overrides_the_guess_of_a_bvh_input(tmp_path):
    out = tmp_path / "demo.bvh"
    run_cli("convert", "demo", "-o", str(out), "--units", "cm", check_rc=0)
    first = tmp_path / "demo_dancer1.bvh"
    _, guessed, err_guessed = run_cli("info", str(first), "--json", check_rc=0)
    assert "units look like centimetres" in err_guessed
    _, given, err_given = run_cli("info", str(first), "--json", "--units-in", "cm", check_rc=0)
    assert "units look like" not in err_given
    _, metres, _ = run_cli("info", str(first), "--json", "--units-in", "m", check_rc=0)
    assert '"bvh_units": "cm"' in given and '"bvh_units": "m"' in metres


# -- numpy's warnings ------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["r11_utk_1e308.txt", "r11_keraal_quat_1e308.txt"])
def test_no_numpy_warning_reaches_the_terminal(name):
    _, _, err = run_cli("info", str(repro(name)))
    assert "RuntimeWarning" not in err
    assert "Traceback" not in err


# -- control characters ------------------------------------------------------------------------

def test_control_characters_in_an_error_line_are_escaped(tmp_path):
    name = tmp_path / "bad\x1b[2Jname\r.bvh"
    name.write_text("not a bvh\n")
    rc, _, err = run_cli("convert", str(name), "-o", str(tmp_path / "x.bvh"))
    assert rc == 2
    line = one_line(err)
    assert "\x1b" not in line and "\r" not in line
    assert "bad\\x1b[2Jname\\x0d.bvh" in line


def test_r17_a_title_with_control_characters_is_shown_escaped():
    rc, out, err = run_cli("info", str(repro("r17_title_escapes.ktake")))
    assert rc == 0, err
    title = next(line for line in out.splitlines() if line.startswith("title:"))
    assert title.startswith("title:        ../../etc/x\\x00\\x0a\\r\\x1b[31mRED")
    assert not any(c in out for c in "\x00\r\x1b")

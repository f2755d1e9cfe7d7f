"""OpenNI2 recordings through the real libOpenNI2: recorded from its Dummy device
by its own Recorder, played back by its own file driver (kinect.oni)."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from convert.motion import NOT_TRACKED
from convert.skeleton import NITE2
from kinect import oni
from kinect.buffers import FrameQueue
from kinect.errors import KinectError
from kinect.oni import OniSource, read_oni_layout
from kinect.source import SourceState
from tests.fakeclock import FakeClock
from tests.oni_child import OPENNI_DIR, REPO, add_sensor_properties, openni_available, record_dummy_oni

missing = openni_available()
needs_openni = pytest.mark.skipif(missing is not None, reason=missing or "")


@pytest.fixture(scope="module")
def depth_oni(tmp_path_factory):
    """A 30-frame depth recording of the Dummy device, made playable, and what was read."""
    if missing:
        pytest.skip(missing)
    path = tmp_path_factory.mktemp("oni") / "dummy.oni"
    found = record_dummy_oni(path, frames=30)
    return path, found


@pytest.fixture(scope="module")
def color_oni(tmp_path_factory):
    if missing:
        pytest.skip(missing)
    path = tmp_path_factory.mktemp("oni") / "dummy_color.oni"
    return path, record_dummy_oni(path, frames=12, color=True)


@pytest.fixture(scope="module")
def raw_oni(tmp_path_factory):
    """The Recorder's file as it wrote it: no cropping, field of view or mirroring records."""
    if missing:
        pytest.skip(missing)
    path = tmp_path_factory.mktemp("oni") / "raw.oni"
    result = subprocess.run([sys.executable, str(REPO / "tests" / "oni_child.py"), str(path),
                             "--frames", "30"], capture_output=True, text=True, timeout=120, cwd=REPO)
    assert path.is_file(), result.stderr[-2000:]
    return path


def play(path, **kwargs):
    """Every image and skeleton frame of ``path`` played as fast as taken; and the source."""
    source = OniSource(path, speed=None, **kwargs)
    images, frames = FrameQueue(10_000), FrameQueue(10_000)
    source.add_image_consumer(images)
    source.add_consumer(frames)
    source.start()
    deadline = time.monotonic() + 60
    while source.running:
        assert time.monotonic() < deadline, source.status
        time.sleep(0.01)
    assert source.stop()
    return images.drain(), frames.drain(), source


def assert_recorded(images, read_pixels, read_us) -> int:
    """Every frame the recording child read while the file was being recorded plays
    back pixel for pixel at its own time (the device's timestamp less the first
    recorded one's); returns how many.  The file may hold frames the child did not
    read: OpenNI2 keeps only a stream's newest frame for a reader busy with another."""
    played_us = np.array([round(i.time_s * 1e6) for i in images])
    first = next((i, j) for i in range(len(images)) for j in range(len(read_pixels))
                 if np.array_equal(images[i].pixels, read_pixels[j]))
    t0_us = read_us[first[1]] - played_us[first[0]]
    by_time = {int(t): image for t, image in zip(played_us, images)}
    matched = 0
    for pixels, t_us in zip(read_pixels, read_us):
        t = int(t_us - t0_us)
        if 0 <= t <= played_us[-1]:
            assert t in by_time, f"the frame read at {t} us is not in the file"
            assert np.array_equal(by_time[t].pixels, pixels), f"the frame at {t} us differs"
            matched += 1
    return matched


# -- why the Recorder's own file played nothing ---------------------------------------------------

@needs_openni
def test_the_recorders_file_lacks_the_cropping_record_and_plays_no_frame(raw_oni):
    # 165 KB for 30 frames, as the issue found: the recorder was destroyed, its end record written.
    data = raw_oni.read_bytes()
    records = list(oni.iter_oni_records(data, path=raw_oni))
    assert records[-1].type == oni.RECORD_END
    properties = {r.name for r in records if r.type in oni.PROPERTY_RECORDS}
    assert "xnMapOutputMode" in properties and "xnCropping" not in properties
    with pytest.raises(KinectError, match="raw.oni: the depth stream has no cropping record"):
        read_oni_layout(raw_oni)
    # Straight through libOpenNI2 (the check above bypassed): its player drops every frame.
    child = oni._Child(raw_oni, str(OPENNI_DIR))
    assert child.streams[0].kind == "depth" and child.streams[0].n_frames > 0
    assert child.next() is None  # the end, after the child's wait for a frame that never came
    assert child.returncode == 0


@needs_openni
def test_the_same_file_with_a_cropping_record_plays(raw_oni, tmp_path):
    fixed = tmp_path / "fixed.oni"
    shutil.copyfile(raw_oni, fixed)
    add_sensor_properties(fixed)
    child = oni._Child(fixed, str(OPENNI_DIR))
    n = child.streams[0].n_frames
    count = 0
    while child.next() is not None:
        count += 1
    assert count == n > 0
    # The file driver leaves cleanly: the child's shutdown is not the Dummy device's crash.
    assert child.returncode == 0


# -- the round trip -----------------------------------------------------------------------------------

@needs_openni
def test_round_trip_keeps_every_recorded_frame(depth_oni):
    path, found = depth_oni
    images, frames, source = play(path)
    read = found["read"]
    n = source.streams["depth"].n_frames
    # The recorder starts on its own thread: the frames read before that are not in the file.
    assert 28 <= n <= 30 and len(images) == len(frames) == n
    assert all(i.kind == "depth" and i.pixels.shape == (240, 320) and i.pixels.dtype == np.uint16
               for i in images)
    assert assert_recorded(images, read["depth"], read["depth_us"]) >= n - 2
    # Timestamps: increasing, rebased to 0 by the recorder, the device's spacing (33 ms) kept.
    t_us = np.array([round(i.time_s * 1e6) for i in images])
    assert t_us[0] == 0 and (np.diff(t_us) > 0).all() and (t_us % 33_000 == 0).all()
    assert [i.index for i in images] == list(range(1, n + 1))
    assert source.status.state is SourceState.FINISHED and source.status.frames_dropped == 0
    assert not images[0].pixels.flags.writeable


@needs_openni
def test_skeleton_frames_come_at_the_depth_rate_with_no_bodies(depth_oni):
    path, _ = depth_oni
    images, frames, source = play(path, max_bodies=3)
    assert [f.index for f in frames] == [i.index for i in images]
    assert [f.time_s for f in frames] == [i.time_s for i in images]
    f = frames[0]
    assert f.positions_m.shape == (3, len(NITE2), 3) and np.isnan(f.positions_m).all()
    assert (f.states == NOT_TRACKED).all() and (f.body_ids == 0).all()
    assert source.joint_set is NITE2 and source.fps_nominal == 30.0


@needs_openni
def test_camera_comes_from_the_streams_field_of_view(depth_oni):
    path, _ = depth_oni
    source = OniSource(path)
    assert source.image_kinds == ("depth",)
    camera = source.camera("depth")
    assert (camera.width, camera.height, camera.mirrored) == (320, 240, True)
    assert camera.fov_h_rad == pytest.approx(1.0225999) and camera.fov_v_rad == pytest.approx(0.79661566)
    with pytest.raises(KinectError, match="no color image"):
        source.camera("color")


@needs_openni
def test_colour_and_depth_both_play(color_oni):
    path, found = color_oni
    images, frames, source = play(path)
    assert source.image_kinds == ("depth", "color")
    color = [i for i in images if i.kind == "color"]
    depth = [i for i in images if i.kind == "depth"]
    assert len(color) == source.streams["color"].n_frames and len(frames) == len(depth)
    assert color[0].pixels.shape == (240, 320, 3) and color[0].pixels.dtype == np.uint8
    assert assert_recorded(color, found["read"]["color"], found["read"]["color_us"]) >= len(color) // 2
    assert assert_recorded(depth, found["read"]["depth"], found["read"]["depth_us"]) >= len(depth) // 2
    assert source.camera("color").width == 320


# -- timing ---------------------------------------------------------------------------------------------

@needs_openni
def test_frames_go_at_their_recorded_times_on_the_sources_clock(depth_oni):
    path, _ = depth_oni
    clock = FakeClock()
    source = OniSource(path, speed=2.0, clock=clock, wait_until=clock.wait_until)
    frames = FrameQueue(1000)
    source.add_consumer(frames)
    start = clock()
    source.start()
    n = source.streams["depth"].n_frames
    deadlines = []
    for _ in range(n - 1):
        deadline = clock.wait_idle()
        deadlines.append(deadline)
        assert len(frames) == len(deadlines)  # nothing before its time
        clock.advance_to(deadline)
    deadline = time.monotonic() + 30
    while source.running:
        assert time.monotonic() < deadline
        time.sleep(0.01)
    got = frames.drain()
    assert len(got) == n
    np.testing.assert_allclose(deadlines, [start + f.time_s / 2.0 for f in got[1:]], atol=1e-9)


@needs_openni
def test_a_loop_goes_on_in_time(depth_oni):
    path, _ = depth_oni
    source = OniSource(path, speed=None, loop=True)
    n = source.streams["depth"].n_frames
    frames = FrameQueue(10 * n)
    source.add_consumer(frames)
    source.start()
    got = [frames.get(timeout=30) for _ in range(2 * n + 1)]
    assert source.stop(timeout=10)
    times = np.array([f.time_s for f in got])
    assert (np.diff(times) > 0).all()
    assert times[n] == pytest.approx(times[n - 1] + 1 / 30)
    assert [f.index for f in got[n:n + 2]] == [1, 2]


@needs_openni
def test_stop_ends_the_child_mid_file(depth_oni):
    path, _ = depth_oni
    source = OniSource(path, speed=0.01)  # 100 times slower: ~100 s for the file
    frames = FrameQueue(100)
    source.add_consumer(frames)
    source.start()
    assert frames.get(timeout=30) is not None
    assert source.stop(timeout=10)
    assert source.status.state is SourceState.STOPPED


# -- files that cannot be played --------------------------------------------------------------------

def test_a_file_that_is_not_an_oni_is_one_line(tmp_path):
    path = tmp_path / "notes.oni"
    path.write_text("hello")
    with pytest.raises(KinectError, match=r"notes.oni: not an OpenNI2 recording \(no NI10 header\)"):
        OniSource(path)
    with pytest.raises(KinectError, match="missing.oni: cannot read"):
        OniSource(tmp_path / "missing.oni")


@needs_openni
def test_a_truncated_or_damaged_oni_names_the_file_and_place(depth_oni, tmp_path):
    path, _ = depth_oni
    data = path.read_bytes()
    cut = tmp_path / "cut.oni"
    cut.write_bytes(data[:200])
    with pytest.raises(KinectError, match=r"cut.oni: byte \d+: record runs past the end"):
        OniSource(cut)
    bad = bytearray(data)
    second = list(oni.iter_oni_records(data))[1].offset
    bad[second:second + 4] = b"XXXX"
    broken = tmp_path / "broken.oni"
    broken.write_bytes(bytes(bad))
    with pytest.raises(KinectError, match=f"broken.oni: byte {second}: not an OpenNI2 record"):
        OniSource(broken)


@needs_openni
def test_missing_libopenni2_is_one_line_naming_the_file(depth_oni, tmp_path):
    path, _ = depth_oni
    with pytest.raises(KinectError, match=r"dummy.oni: OpenNI2 runtime not found"):
        OniSource(path, openni_dir=tmp_path)


@needs_openni
def test_a_child_that_dies_fails_the_run_with_the_file_named(depth_oni):
    path, _ = depth_oni
    source = OniSource(path, speed=0.01)
    frames = FrameQueue(100)
    source.add_consumer(frames)
    source.start()
    assert frames.get(timeout=30) is not None
    source._child._process.kill()  # as a crash in libOpenNI2 would end it
    deadline = time.monotonic() + 30
    while source.running:
        assert time.monotonic() < deadline
        time.sleep(0.01)
    assert source.status.state is SourceState.FAILED
    assert source.status.reason.startswith(f"{path}: libOpenNI2 ended") and "signal 9" in source.status.reason
    assert source.stop()


# -- projection against OpenNI2's own converter -----------------------------------------------------------

def world_to_depth(path, points_mm) -> np.ndarray:
    """OpenNI2's convertWorldToDepth on the depth stream of ``path``, in a child."""
    code = textwrap.dedent(f"""
        import json, os
        from openni import openni2
        openni2.initialize({str(OPENNI_DIR)!r})
        device = openni2.Device.open_file({str(path)!r}.encode())
        stream = device.create_depth_stream()
        uv = [openni2.convert_world_to_depth(stream, *p)[:2] for p in {points_mm!r}]
        print(json.dumps(uv), flush=True)
    """)
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr[-2000:]
    return np.array(json.loads(result.stdout.splitlines()[-1]))


@needs_openni
@pytest.mark.parametrize("mirrored", [True, False])
def test_camera_projection_agrees_with_openni2s_world_to_depth(raw_oni, tmp_path, mirrored):
    """OpenNI2's converter ignores mirroring: its world X grows with the image column.
    Camera X (to the sensor's left) is world X on a mirrored stream (kinect.nite's
    NITE_TO_CAMERA) and -X on an unmirrored one; CameraModel(mirrored) then agrees."""
    path = tmp_path / "fov.oni"
    shutil.copyfile(raw_oni, path)
    add_sensor_properties(path, mirrored=mirrored)
    camera = OniSource(path).camera("depth")
    assert camera.mirrored is mirrored
    rng = np.random.default_rng(3)
    world_mm = np.column_stack([rng.uniform(-1500, 1500, 20), rng.uniform(-1000, 1000, 20),
                                rng.uniform(800, 4500, 20)])
    expected = world_to_depth(path, world_mm.tolist())
    camera_m = world_mm / 1000 * ([1, 1, 1] if mirrored else [-1, 1, 1])
    np.testing.assert_allclose(camera.project(camera_m), expected, atol=1e-3)
    assert math.isclose(camera.focal_px[0], 160 / math.tan(1.0225999 / 2), rel_tol=1e-6)


def test_module_runs_as_a_child_with_a_usage_line():
    result = subprocess.run([sys.executable, "-m", "kinect.oni"], capture_output=True, text=True,
                            cwd=REPO, timeout=60)
    assert result.returncode == 2 and "usage: python -m kinect.oni" in result.stderr



def test_dancecap_record_from_an_oni_keeps_its_depth_as_a_video_beside_the_take(
        tmp_path, color_oni, depth_oni, capsys):
    """The command line records an .oni as the app does: the take (empty skeletons
    without NiTE2) and the recording's images as a video, checksummed in the journal."""
    from app.cli import main
    from kinect.library import journal
    from kinect.take import open_take
    from kinect.video import VideoReader, video_paths

    path, _ = color_oni
    out = tmp_path / "from_oni.ktake"
    assert main(["record", "--source", str(path), "--speed", "max", "-o", str(out),
                 "--video", "depth"]) == 0
    with open_take(out) as take:
        assert take.frames > 0
    videos = video_paths(out)
    assert set(videos) == {"depth"}
    reader = VideoReader(videos["depth"])
    try:
        assert reader.camera is not None and len(reader.times_s) > 0
    finally:
        reader.close()
    assert journal.read(out).files[videos["depth"].name].kind == "video"
    # A kind the source does not have is one line, before anything is recorded.
    depth_only = depth_oni[0]
    capsys.readouterr()
    assert main(["record", "--source", str(depth_only), "-o", str(tmp_path / "x.ktake"),
                 "--video", "color", "--speed", "max"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(depth_only) in err and "has no color images" in err
    assert not (tmp_path / "x.ktake").exists()

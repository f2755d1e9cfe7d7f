"""OpenNI2 for real: Debian's libopenni2 through the openni package, no sensor.

Each check runs in a child process: the libraries are process-wide, and
OpenNI2's Dummy device crashes the process at shutdown once a stream has
started, so the child prints its findings as one JSON line before it exits
and its exit status is not judged.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

pytest.importorskip("openni", reason="the openni package is not installed")
OPENNI_DIR = Path(f"/usr/lib/{platform.machine()}-linux-gnu")
if not (OPENNI_DIR / "libOpenNI2.so").is_file():
    pytest.skip(f"libOpenNI2.so not in {OPENNI_DIR}: install libopenni2-dev (tools/install.sh does)",
                allow_module_level=True)


def run_child(code: str) -> dict:
    """Run ``code`` in a fresh interpreter; the last JSON line it printed."""
    result = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], cwd=REPO,
                            capture_output=True, text=True, timeout=60,
                            env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    lines = [line for line in result.stdout.splitlines() if line.startswith("{")]
    assert lines, f"child printed no result (exit {result.returncode}):\n{result.stderr[-2000:]}"
    return json.loads(lines[-1])


def test_no_sensor_is_listed():
    found = run_child(f"""
        import json
        from openni import openni2
        openni2.initialize({str(OPENNI_DIR)!r})
        print(json.dumps({{"version": str(openni2.get_version()),
                           "uris": [u.decode() for u in openni2.Device.enumerate_uris()]}}), flush=True)
    """)
    assert found["uris"] == []
    assert "major = 2" in found["version"]


def test_nite_source_reports_why_it_has_no_skeletons():
    found = run_child(f"""
        import json, time
        from kinect.nite import NiteSource
        from kinect.source import SourceState
        source = NiteSource(openni_dir={str(OPENNI_DIR)!r}, reconnect_interval_s=0.05)
        source.start()
        deadline = time.monotonic() + 20
        while source.status.state in (SourceState.STARTING, SourceState.RUNNING):
            assert time.monotonic() < deadline, source.status
            time.sleep(0.01)
        status = source.status
        stopped = source.stop()
        print(json.dumps({{"state": status.state.value, "reason": status.reason,
                           "stopped": stopped}}), flush=True)
    """)
    assert found["stopped"]
    if found["state"] == "failed":  # no NiTE2 here (it is not in Debian)
        assert found["reason"].startswith("NiTE2 runtime not found: set NITE2_REDIST64")
    else:  # NiTE2 installed, but no sensor plugged in
        assert found == {"state": "disconnected", "stopped": True,
                         "reason": "no depth sensor found: is the Kinect plugged in and powered?"}


def test_dummy_device_delivers_a_depth_frame():
    found = run_child(f"""
        import json
        from openni import openni2
        openni2.initialize({str(OPENNI_DIR)!r})
        device = openni2.Device(b"Dummy")
        stream = device.create_depth_stream()
        stream.start()
        ready = openni2.wait_for_any_stream([stream], timeout=5)
        frame = stream.read_frame()
        depth = frame.get_buffer_as_uint16()
        print(json.dumps({{"ready": ready is not None, "width": frame.width, "height": frame.height,
                           "pixels": len(depth), "index": frame.frameIndex}}), flush=True)
    """)
    assert found["ready"] and found["pixels"] == found["width"] * found["height"] > 0
    assert found["index"] >= 1


def test_the_device_streams_are_copied_as_images():
    """kinect.nite's stream helpers on the Dummy device: its 320x240 modes (it has no
    640x480), its frames copied pixel for pixel, and the Kinect's field of view where
    the device reports none."""
    found = run_child(f"""
        import json
        import numpy as np
        from openni import openni2
        from kinect import nite
        openni2.initialize({str(OPENNI_DIR)!r})
        device = openni2.Device(b"Dummy")
        fmt = openni2.c_api.OniPixelFormat
        out = {{}}
        for kind, sensor, pixel_format, dtype, channels, get in (
                ("depth", openni2.SENSOR_DEPTH, fmt.ONI_PIXEL_FORMAT_DEPTH_1_MM, np.uint16, (), "get_buffer_as_uint16"),
                ("color", openni2.SENSOR_COLOR, fmt.ONI_PIXEL_FORMAT_RGB888, np.uint8, (3,), "get_buffer_as_uint8")):
            stream = nite._open_stream(device, sensor, pixel_format)
            camera = nite._stream_camera(stream)
            openni2.wait_for_any_stream([stream], timeout=5)
            frame = stream.read_frame()
            copied = nite._copy_pixels(frame, dtype, channels)
            raw = np.frombuffer(getattr(frame, get)(), dtype)
            out[kind] = {{"shape": list(copied.shape), "equal": bool(np.array_equal(copied.ravel(), raw)),
                          "distinct": int(np.unique(copied).size),
                          "camera": [camera.width, camera.height, camera.fov_h_rad, camera.mirrored]}}
        print(json.dumps(out), flush=True)
    """)
    assert found["depth"]["shape"] == [240, 320] and found["color"]["shape"] == [240, 320, 3]
    assert found["depth"]["equal"] and found["color"]["equal"]
    assert found["depth"]["distinct"] > 1
    assert found["depth"]["camera"] == [320, 240, pytest.approx(1.0225999), True]


def test_a_recordings_streams_keep_their_mode(tmp_path):
    """kinect.nite opens an .oni's streams as recorded (its file driver refuses a mode change),
    with the camera the file reports."""
    from tests.oni_child import record_dummy_oni

    path = tmp_path / "take.oni"
    record_dummy_oni(path, frames=5)
    found = run_child(f"""
        import json
        from openni import openni2
        from kinect import nite
        openni2.initialize({str(OPENNI_DIR)!r})
        device = openni2.Device({str(path)!r}.encode())
        stream = nite._open_stream(device, openni2.SENSOR_DEPTH,
                                   openni2.c_api.OniPixelFormat.ONI_PIXEL_FORMAT_DEPTH_1_MM)
        camera = nite._stream_camera(stream)
        ready = openni2.wait_for_any_stream([stream], timeout=5)
        print(json.dumps({{"camera": [camera.width, camera.height, camera.mirrored],
                           "ready": ready is not None}}), flush=True)
    """)
    assert found == {"camera": [320, 240, True], "ready": True}

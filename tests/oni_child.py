"""``.oni`` fixtures recorded by the real libOpenNI2 from its Dummy device.

``python tests/oni_child.py OUT.oni --frames N [--color] [--playable]``
records the Dummy device's depth stream (and its colour stream) with
OpenNI2's own ``Recorder``, destroys the recorder so that the seek table and
the end record are written, saves every frame it read to ``OUT.npz``
(``depth``, ``depth_us``, ``color``, ``color_us``), prints one JSON line
and leaves with ``os._exit`` (the Dummy device crashes the process at
shutdown once a stream has started).

The Dummy device supports no cropping, field of view or mirroring, so its
recording lacks the records a real sensor writes and libOpenNI2's player
drops every frame (see :mod:`kinect.oni`).  :func:`add_sensor_properties`
splices in the records a Kinect v1 recording has (cropping off, its field
of view, mirroring), moving every offset after them, so that the real
file driver plays it (``--playable`` does it in the child).
:func:`record_dummy_oni` does both from a test.
"""

from __future__ import annotations

import json
import os
import platform
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from kinect.oni import (RECORD_GENERAL_PROPERTY, RECORD_HEADER, RECORD_INT_PROPERTY,  # noqa: E402
                        RECORD_MAGIC, RECORD_NODE_ADDED, RECORD_NODE_STATE_READY,
                        RECORD_SEEK_TABLE, iter_oni_records)

OPENNI_DIR = Path(f"/usr/lib/{platform.machine()}-linux-gnu")
# What OpenNI2's PS1080 driver reports for a Kinect v1 depth stream, in radians.
KINECT_V1_FOV_RAD = (1.0225999, 0.79661566)
# A seek table entry: timestamp (u64), configuration id (u32), file offset (u64).
_SEEK_ENTRY = struct.Struct("<QIQ")


def openni_available() -> str | None:
    """Why the real libOpenNI2 cannot be used here, or None if it can."""
    try:
        import openni  # noqa: F401
    except ImportError:
        return "the openni package is not installed"
    if not (OPENNI_DIR / "libOpenNI2.so").is_file():
        return f"libOpenNI2.so not in {OPENNI_DIR}: install libopenni2-dev (tools/install.sh does)"
    return None


def record_dummy_oni(path: Path, *, frames: int = 30, color: bool = False,
                     fov_rad=KINECT_V1_FOV_RAD, mirrored: bool = True) -> dict:
    """Record ``path`` from the Dummy device in a child, then make it playable.

    Returns the child's JSON line plus ``"read"``: the frames the child read
    from the device (``OUT.npz``, see the module docstring).
    """
    args = [sys.executable, __file__, os.fspath(path), "--frames", str(frames)]
    if color:
        args.append("--color")
    result = subprocess.run(args, capture_output=True, text=True, timeout=120, cwd=REPO)
    lines = [line for line in result.stdout.splitlines() if line.startswith("{")]
    assert lines, f"recording child printed nothing (exit {result.returncode}):\n{result.stderr[-2000:]}"
    found = json.loads(lines[-1])
    found["raw_size"] = path.stat().st_size
    add_sensor_properties(path, fov_rad=fov_rad, mirrored=mirrored)
    with np.load(path.with_suffix(".npz")) as read:
        found["read"] = {k: read[k] for k in read.files}
    return found


def property_record(node_id: int, name: str, payload: bytes, *, integer: bool = False) -> bytes:
    """One property record as OpenNI2's recorder writes it (name with its length, data with its size)."""
    raw_name = name.encode() + b"\0"
    fields = struct.pack("<I", len(raw_name)) + raw_name + struct.pack("<I", len(payload)) + payload
    rtype = RECORD_INT_PROPERTY if integer else RECORD_GENERAL_PROPERTY
    return RECORD_HEADER.pack(RECORD_MAGIC, rtype, node_id, RECORD_HEADER.size + len(fields), 0, 0) + fields


def add_sensor_properties(path: Path, *, fov_rad=KINECT_V1_FOV_RAD, mirrored: bool = True) -> None:
    """Insert cropping (off), field of view and mirroring records for every image
    node before the first state-ready record, and move every offset after them."""
    data = path.read_bytes()
    records = list(iter_oni_records(data, path=path))
    nodes = [r.node_id for r in records if r.type == RECORD_NODE_ADDED]
    at = next(r.offset for r in records if r.type == RECORD_NODE_STATE_READY)
    extra = b"".join(
        property_record(node, "xnCropping", struct.pack("<iHHHH", 0, 0, 0, 0, 0))
        + property_record(node, "xnFOV", struct.pack("<dd", *fov_rad))
        + property_record(node, "xnMirror", struct.pack("<Q", int(mirrored)), integer=True)
        for node in nodes)

    def moved(offset: int) -> int:
        return offset + len(extra) if offset >= at else offset

    out = bytearray(data[:at] + extra + data[at:records[-1].end])
    for r in records:
        start = moved(r.offset)
        if r.undo_offset:
            struct.pack_into("<Q", out, start + 20, moved(r.undo_offset))
        if r.type == RECORD_NODE_ADDED:
            (name_size,) = struct.unpack_from("<I", out, start + RECORD_HEADER.size)
            # name, then type, codec, frame count (u32 each), min and max timestamp (u64 each)
            seek_at = start + RECORD_HEADER.size + 4 + name_size + 12 + 16
            (seek_table,) = struct.unpack_from("<Q", out, seek_at)
            struct.pack_into("<Q", out, seek_at, moved(seek_table) if seek_table else 0)
        if r.type == RECORD_SEEK_TABLE:
            for k in range(r.payload_size // _SEEK_ENTRY.size):
                at_entry = start + r.fields_size + k * _SEEK_ENTRY.size
                t_us, config, offset = _SEEK_ENTRY.unpack_from(out, at_entry)
                _SEEK_ENTRY.pack_into(out, at_entry, t_us, config, moved(offset) if offset else 0)
    path.write_bytes(bytes(out))


def _record(out: Path, n_frames: int, color: bool) -> None:
    from openni import openni2

    openni2.initialize(str(OPENNI_DIR))
    device = openni2.Device(b"Dummy")
    streams = {"depth": device.create_depth_stream()}
    if color:
        streams["color"] = device.create_color_stream()
    for stream in streams.values():
        stream.start()
    recorder = openni2.Recorder(os.fsencode(out))
    for stream in streams.values():
        recorder.attach(stream)
    recorder.start()
    read: dict[str, list] = {k: [] for k in streams}
    stamps: dict[str, list] = {k: [] for k in streams}
    handles = list(streams.values())
    while min(len(v) for v in read.values()) < n_frames:
        ready = openni2.wait_for_any_stream(handles, timeout=5)
        kind = next(k for k, s in streams.items() if s is ready)
        frame = ready.read_frame()
        if kind == "depth":
            pixels = np.frombuffer(frame.get_buffer_as_uint16(), np.uint16).reshape(frame.height, frame.width)
        else:
            pixels = np.frombuffer(frame.get_buffer_as_uint8(), np.uint8).reshape(frame.height, frame.width, 3)
        read[kind].append(pixels.copy())
        stamps[kind].append(frame.timestamp)
    recorder.stop()
    recorder.close()  # oniRecorderDestroy: the seek table, frame count and end record
    arrays = {k: np.stack(v) for k, v in read.items()}
    arrays.update({f"{k}_us": np.array(v, dtype=np.int64) for k, v in stamps.items()})
    np.savez(out.with_suffix(".npz"), **arrays)
    print(json.dumps({"read_frames": {k: len(v) for k, v in read.items()},
                      "size": out.stat().st_size}), flush=True)


if __name__ == "__main__":
    import argparse

    parser = argparse.ArgumentParser()
    parser.add_argument("out", type=Path)
    parser.add_argument("--frames", type=int, default=30)
    parser.add_argument("--color", action="store_true")
    parser.add_argument("--playable", action="store_true")
    options = parser.parse_args()
    _record(options.out, options.frames, options.color)
    if options.playable:
        add_sensor_properties(options.out)
    sys.stdout.flush()
    os._exit(0)  # the Dummy device crashes the process in its shutdown

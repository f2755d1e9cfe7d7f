"""Benchmark the .ktake take file on a synthetic one-hour, two-dancer Kinect v1 take.

Run on demand (not part of the test suite)::

    .venv/bin/python benchmarks/bench_take.py [--dir DIR] [--frames N]

Prints write rates (frame by frame and a whole motion at once), open time,
the time to read any frame, the time of a full checksum pass, and the time
and peak Python memory of ``update_meta`` (a header rewrite that copies the
records), against the targets: open < 100 ms, any frame < 1 ms, writing >=
20,000 frames/s.  Exits 1 if a target is missed.  The page cache is warm (the take was just written),
as it is when a take is opened right after recording.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from convert.motion import INFERRED, NOT_TRACKED, TRACKED, Motion  # noqa: E402
from convert.skeleton import KINECT_V1  # noqa: E402
from kinect.take import TakeWriter, open_take, update_meta, write_take  # noqa: E402

FPS = 30.0
HOUR_FRAMES = 108_000
OPEN_TARGET_MS = 100.0
FRAME_TARGET_MS = 1.0
WRITE_TARGET_FPS = 20_000.0


def synthetic_take(frames: int) -> Motion:
    """Two dancers random-walking for ``frames`` frames, with tracking gaps."""
    rng = np.random.default_rng(2024)
    steps = rng.normal(scale=0.005, size=(frames, 2, len(KINECT_V1), 3)).astype(np.float32)
    positions_m = np.cumsum(steps, axis=0) + np.array([0.0, 1.0, 2.5], np.float32)
    states = rng.choice(np.array([TRACKED, INFERRED, NOT_TRACKED], np.int8),
                        p=[0.9, 0.07, 0.03], size=positions_m.shape[:3])
    positions_m[states == NOT_TRACKED] = np.nan
    body_ids = np.tile(np.array([17, 42], np.uint64), (frames, 1))
    body_ids[frames // 3:frames // 2, 1] = 0  # the second dancer steps out for a while
    times_s = np.arange(frames) / FPS + rng.uniform(0, 1e-3, frames)
    return Motion(KINECT_V1, positions_m, states, np.sort(times_s), body_ids, fps_nominal=FPS,
                  frame_values={"beat": np.floor(np.arange(frames) / 15.0)},
                  meta={"sensor": "kinect_v1", "title": "benchmark", "dancer": "synthetic"})


def report(label: str, value: float, ok: bool | None = None, target: str = "") -> bool:
    """Print one figure, and whether it meets its target if it has one."""
    verdict = "" if ok is None else f"  {'ok' if ok else 'MISSED'} (target {target})"
    print(f"  {label:<38} {value:>14,.3f}{verdict}")
    return ok is not False


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dir", type=Path, default=None,
                        help="where to write the takes (default: a temporary directory)")
    parser.add_argument("--frames", type=int, default=HOUR_FRAMES)
    args = parser.parse_args()

    motion = synthetic_take(args.frames)
    frames = [motion.frame(i) for i in range(motion.n_frames)]
    with tempfile.TemporaryDirectory(dir=args.dir) as tmp:
        whole_path, framewise_path = Path(tmp) / "whole.ktake", Path(tmp) / "framewise.ktake"
        print(f"{motion.n_frames:,} frames, {motion.n_bodies} bodies, {len(KINECT_V1)} joints, "
              f"in {tmp}")
        results = []

        start = time.perf_counter()
        write_take(whole_path, motion)
        whole_s = time.perf_counter() - start

        start = time.perf_counter()
        with TakeWriter(framewise_path, KINECT_V1, max_bodies=2, fps_nominal=FPS,
                        frame_values=("beat",), meta=motion.meta) as writer:
            for frame in frames:
                writer.append(frame)
        framewise_s = time.perf_counter() - start

        size_mb = whole_path.stat().st_size / 1e6
        print(f"file: {size_mb:,.1f} MB")
        print("write (fsync at least once a second, and on close)")
        for label, seconds in (("append(frame), frames/s", framewise_s),
                               ("append_motion (write_take), frames/s", whole_s)):
            rate = motion.n_frames / seconds
            results.append(report(label, rate, rate >= WRITE_TARGET_FPS, ">= 20,000"))

        open_ms = []
        for _ in range(7):
            start = time.perf_counter()
            take = open_take(whole_path)
            open_ms.append((time.perf_counter() - start) * 1e3)
            take.close()
        print("open (header, every record's marker and index, last checksum)")
        results.append(report("first open, ms", open_ms[0], open_ms[0] < OPEN_TARGET_MS, "< 100"))
        results.append(report("median of 7 opens, ms", statistics.median(open_ms),
                              statistics.median(open_ms) < OPEN_TARGET_MS, "< 100"))

        take = open_take(whole_path)
        assert take.frames == motion.n_frames and take.dropped_bytes == 0

        rng = np.random.default_rng(7)
        picks = rng.integers(0, take.frames, 10_000)
        read_ms = []
        for i in picks:
            start = time.perf_counter()
            take.read_frame(int(i))
            read_ms.append((time.perf_counter() - start) * 1e3)
        print("read any frame (checksum checked), 10,000 random frames")
        results.append(report("mean, ms", statistics.fmean(read_ms),
                              statistics.fmean(read_ms) < FRAME_TARGET_MS, "< 1"))
        results.append(report("max, ms", max(read_ms), max(read_ms) < FRAME_TARGET_MS, "< 1"))

        start = time.perf_counter()
        take.verify()
        verify_s = time.perf_counter() - start
        print("verify (every record's checksum)")
        report("seconds", verify_s)
        report("frames/s", take.frames / verify_s)
        report("MB/s", size_mb / verify_s)
        take.close()

        records = whole_path.read_bytes()[take.data_offset:]
        tracemalloc.start()
        start = time.perf_counter()
        update_meta(whole_path, body_names=["Ana", "Ben"], notes="renamed")
        update_s = time.perf_counter() - start
        _, peak_bytes = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        with open_take(whole_path) as renamed:
            assert whole_path.read_bytes()[renamed.data_offset:] == records
        print("update_meta (verify, new header, records copied in 1 MB pieces)")
        report("seconds", update_s)
        report("peak Python memory, MB", peak_bytes / 1e6)
    return 0 if all(results) else 1


if __name__ == "__main__":
    sys.exit(main())

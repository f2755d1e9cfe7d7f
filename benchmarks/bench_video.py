"""Benchmark the video beside a take: encoding cost and size, and the reader's frame_at.

Run on demand (not part of the test suite)::

    .venv/bin/python benchmarks/bench_video.py [--seconds S] [--dir DIR] [--presets]

Records S seconds (default 60) of 640×480 images at 30 fps through
:class:`kinect.video.VideoRecorder` (as a replay feeds it: nothing dropped,
so the figures are the writer's own), for colour (H.264, FFmpeg's test
pattern with camera noise, tests/video_fixtures.py) and depth (FFV1, a synthetic
dancer in a room with Kinect-like noise and quantisation).  Prints per
kind: the writer's CPU and wall time per frame, MB per minute of video,
the reader's open time (it lists every packet), and ``frame_at`` per frame
when playing forward at 30 fps and per random scrub.  ``--presets`` also
compares libx264 presets for colour (CPU, size and PSNR against the images).  Exits 1 if a target is missed: the
writer must keep up with 30 fps on one core with room to spare (colour
≤ 11 ms CPU a frame, a third of a frame period; depth ≤ 33 ms) and review
must play at 30 fps (``frame_at`` forward ≤ 33 ms, a scrub ≤ 100 ms).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from kinect.images import COLOR, DEPTH  # noqa: E402
from kinect.video import VideoReader, VideoRecorder  # noqa: E402
from tests.video_fixtures import ImageFeed, colour_scenes, depth_scene, image  # noqa: E402

FPS = 30.0
WIDTH, HEIGHT = 640, 480
# Distinct frames generated (the scenes cost more to make than to encode), then cycled.
DISTINCT = 90
TARGET_CPU_MS = {COLOR: 1000 / FPS / 3, DEPTH: 1000 / FPS}
FORWARD_TARGET_MS = 1000 / FPS
SCRUB_TARGET_MS = 100.0


def scenes(kind: str) -> list[np.ndarray]:
    if kind == COLOR:
        return colour_scenes(DISTINCT, WIDTH, HEIGHT)
    return [depth_scene(i, WIDTH, HEIGHT) for i in range(DISTINCT)]


def record(folder: Path, kind: str, frames: list[np.ndarray], n: int, name: str, **options):
    """Record ``n`` frames; returns (recorder, CPU ms a frame, wall ms a frame)."""
    feed = ImageFeed(live=False)
    recorder = VideoRecorder(feed, folder / f"{name}.ktake", kind, **options)
    images = [image(kind, i, 100.0 + i / FPS, frames[i % len(frames)]) for i in range(n)]
    cpu0, wall0 = time.process_time(), time.perf_counter()
    recorder.start()
    for img in images:
        feed.deliver(img)
    recorder.stop(timeout=None)
    cpu, wall = time.process_time() - cpu0, time.perf_counter() - wall0
    if recorder.error is not None:
        raise SystemExit(f"recording failed: {recorder.error}")
    return recorder, cpu / n * 1000, wall / n * 1000


def mb_per_minute(path: Path, n: int) -> float:
    return path.stat().st_size / 1e6 / (n / FPS) * 60


def psnr_db(path: Path, frames: list[np.ndarray]) -> float:
    """Mean PSNR of the video's frames against the images recorded (quality at that size)."""
    values = []
    with VideoReader(path) as reader:
        for i in range(0, len(reader), 10):
            diff = reader.frame(i).pixels.astype(np.float64) - frames[i % len(frames)]
            values.append(10 * np.log10(255 ** 2 / max(np.mean(diff ** 2), 1e-12)))
    return float(np.mean(values))


def read_costs(path: Path, seed: int = 0) -> tuple[float, float, float, float]:
    """(open ms, frame_at ms forward mean, scrub ms mean, scrub ms p95)."""
    t0 = time.perf_counter()
    reader = VideoReader(path)
    open_ms = (time.perf_counter() - t0) * 1000
    with reader:
        times = reader.times_s
        t0 = time.perf_counter()
        for t in times:
            reader.frame_at(float(t))
        forward_ms = (time.perf_counter() - t0) / len(times) * 1000
        rng = np.random.default_rng(seed)
        scrubs = []
        for t in rng.uniform(times[0], times[-1], 60):
            t0 = time.perf_counter()
            reader.frame_at(float(t))
            scrubs.append((time.perf_counter() - t0) * 1000)
    return open_ms, forward_ms, statistics.mean(scrubs), float(np.percentile(scrubs, 95))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--dir", type=Path, default=None)
    parser.add_argument("--presets", action="store_true", help="compare libx264 presets")
    args = parser.parse_args()
    n = int(args.seconds * FPS)
    missed = []
    with tempfile.TemporaryDirectory(dir=args.dir) as tmp:
        folder = Path(tmp)
        print(f"{args.seconds:.0f} s of {WIDTH}x{HEIGHT} at {FPS:.0f} fps ({n} frames)")
        for kind in (COLOR, DEPTH):
            frames = scenes(kind)
            recorder, cpu_ms, wall_ms = record(folder, kind, frames, n, kind)
            size = mb_per_minute(recorder.path, n)
            open_ms, forward_ms, scrub_ms, scrub_p95 = read_costs(recorder.path)
            codec = "H.264 veryfast, MP4" if kind == COLOR else "FFV1 gray16le, Matroska"
            print(f"{kind:6s} {codec}: write {cpu_ms:5.1f} ms CPU / {wall_ms:5.1f} ms wall a frame "
                  f"(target <= {TARGET_CPU_MS[kind]:.0f} ms CPU), {size:6.1f} MB a minute")
            print(f"{'':6s} read: open {open_ms:6.1f} ms, frame_at forward {forward_ms:5.2f} ms "
                  f"a frame, scrub {scrub_ms:5.1f} ms mean / {scrub_p95:5.1f} ms p95")
            if cpu_ms > TARGET_CPU_MS[kind]:
                missed.append(f"{kind} write {cpu_ms:.1f} ms")
            if forward_ms > FORWARD_TARGET_MS:
                missed.append(f"{kind} forward {forward_ms:.1f} ms")
            if scrub_p95 > SCRUB_TARGET_MS:
                missed.append(f"{kind} scrub {scrub_p95:.1f} ms")
            recorder.path.unlink()
            if kind == COLOR and args.presets:
                for preset in ("ultrafast", "superfast", "veryfast", "faster", "fast"):
                    rec, cpu_ms, _ = record(folder, kind, frames, min(n, 300), preset,
                                            preset=preset)
                    print(f"{'':6s} preset {preset:9s}: {cpu_ms:5.1f} ms CPU a frame, "
                          f"{mb_per_minute(rec.path, min(n, 300)):6.1f} MB a minute, "
                          f"PSNR {psnr_db(rec.path, frames):4.1f} dB")
                    rec.path.unlink()
    if missed:
        print("MISSED: " + ", ".join(missed))
        return 1
    print("all targets met")
    return 0


if __name__ == "__main__":
    sys.exit(main())

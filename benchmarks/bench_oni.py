"""Playing an ``.oni`` through libOpenNI2 in its child process: open time and throughput.

Records ``--frames`` (default 300) of OpenNI2's Dummy device, depth and
colour (320x240: the Dummy has no other mode), with OpenNI2's own Recorder
(made playable as tests/oni_child.py explains), then prints the time
:class:`kinect.oni.OniSource` takes to open it (it checks the file and asks
libOpenNI2 for its streams in a child) and the image rate and MB/s of an
unpaced playback (``speed=None``) through the child's pipe.  The target is
the Kinect v1's 640x480 depth and colour at 30 fps: 46 MB/s of pixels.

    .venv/bin/python benchmarks/bench_oni.py [--frames 300]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

KINECT_MB_PER_S = (640 * 480 * 2 + 640 * 480 * 3) * 30 / 1e6


def main() -> int:
    from kinect.buffers import FrameQueue
    from kinect.oni import OniSource
    from tests.oni_child import openni_available, record_dummy_oni

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=300)
    options = parser.parse_args()
    missing = openni_available()
    if missing:
        print(f"skipped: {missing}")
        return 0
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "bench.oni"
        record_dummy_oni(path, frames=options.frames, color=True)
        size_mb = path.stat().st_size / 1e6
        t0 = time.perf_counter()
        source = OniSource(path, speed=None)
        open_s = time.perf_counter() - t0
        images = FrameQueue(100_000)
        source.add_image_consumer(images)
        t0 = time.perf_counter()
        source.start()
        while source.running:
            time.sleep(0.005)
        play_s = time.perf_counter() - t0
        got = images.drain()
        pixels_mb = sum(i.pixels.nbytes for i in got) / 1e6
    print(f"file: {size_mb:.1f} MB for {options.frames} depth + colour frames at 320x240")
    print(f"open (check + libOpenNI2 probe in a child): {open_s * 1000:.0f} ms")
    print(f"unpaced playback: {len(got)} images in {play_s:.2f} s = {len(got) / play_s:.0f} images/s, "
          f"{pixels_mb / play_s:.0f} MB/s of pixels (a Kinect v1 at 640x480: {KINECT_MB_PER_S:.0f} MB/s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Reading cost of every dataset format and of a take: seconds and peak memory per hour.

Each format's file is made by tiling a real recording from ../shared/data (its
clock continued, so the tiled file is valid) up to ``--minutes`` (60 by
default), then read once with :func:`kinect.recordings.open_recording`.
A take and dancecap's own BVH of the tiled MSRC-12 file are read too.
Prints the file size, the seconds, the peak traced memory (tracemalloc) and
that peak as a multiple of the file size; the target (issue 13) is at most
3x the size and 2 s for an hour.

    .venv/bin/python benchmarks/bench_read.py [--minutes 60] [--formats msrc12,labanotation]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from convert.pipeline import convert_to_bvh_files  # noqa: E402
from kinect.recordings import open_recording  # noqa: E402
from kinect.take import write_take  # noqa: E402

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
# format: (source file, lines per frame, how the first field counts: None, ticks per second)
SOURCES = {
    "utkinect": ("utkinect-action3d/joints_s01_e01.txt", 1, 30),
    "msrc12": ("msrc-12/P1_1_1_p06.csv", 1, 1e6),
    "msr_action3d": ("msr-action3d/a01_s01_e01_skeleton3D.txt", 20, None),
    "precog": ("precog-2016/Seq1_1.csv", 1, None),
    "keraal": ("keraal/G3-Kinect-CTK-P1T1-Unknown-C-0.txt", 1, None),
    "keraal_vicon": ("keraal/G3-Vicon-CTK-P1T1-Unknown-C-0.txt", 1, None),
    "labanotation": ("labanotation-kinect2/Ges01_wavehand.csv", 1, 1e7),
}


def tiled(fmt: str, minutes: float, folder: Path) -> Path:
    """A file of ``fmt`` lasting ``minutes`` at 30 fps, tiled from the real one."""
    name, per_frame, ticks = SOURCES[fmt]
    lines = (DATA / name).read_text().splitlines()
    header = []
    if fmt == "precog":
        header, lines = lines[:1], lines[1:]
    lines = [line for line in lines if line.strip()]
    frames_wanted = int(minutes * 60 * 30)
    frames_per_copy = len(lines) // per_frame
    copies = -(-frames_wanted // frames_per_copy)
    path = folder / f"{fmt}{Path(name).suffix}"
    sep = "," if fmt == "labanotation" else None
    with path.open("w") as out:
        out.write("".join(h + "\n" for h in header))
        if ticks is None:
            body = "\n".join(lines) + "\n"
            for _ in range(copies):
                out.write(body)
            return path
        fields = [line.split(sep, 1) for line in lines]
        first = [int(float(f[0])) for f in fields]
        span = first[-1] - first[0] + round(ticks / 30)
        join = "," if sep else " "
        for k in range(copies):
            out.write("".join(f"{first[i] + k * span}{join}{fields[i][1]}\n"
                              for i in range(len(fields))))
    return path


def measure(path: Path) -> tuple[float, int, int]:
    """Seconds of a read, then the peak memory of a second one (tracing slows numpy down)."""
    start = time.perf_counter()
    motion = open_recording(path)
    seconds = time.perf_counter() - start
    del motion
    tracemalloc.start()
    motion = open_recording(path)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return seconds, peak, motion.n_frames


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=60.0)
    parser.add_argument("--formats", default=",".join([*SOURCES, "ktake", "bvh"]))
    args = parser.parse_args()
    print(f"{'format':14} {'MB':>8} {'frames':>8} {'s':>7} {'peak MB':>8} {'x size':>7}")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for fmt in args.formats.split(","):
            if fmt == "ktake":
                motion = open_recording(tiled("msrc12", args.minutes, folder))
                path = folder / "t.ktake"
                write_take(path, motion)
            elif fmt == "bvh":  # dancecap's own BVH of the same recording
                motion = open_recording(tiled("msrc12", args.minutes, folder))
                (converted,) = convert_to_bvh_files(motion, folder, name="t", clean=False)
                path = Path(converted.path)
            else:
                if not (DATA / SOURCES[fmt][0]).is_file():
                    print(f"{fmt:14} skipped: {SOURCES[fmt][0]} not in {DATA}")
                    continue
                path = tiled(fmt, args.minutes, folder)
            size = path.stat().st_size
            seconds, peak, frames = measure(path)
            print(f"{fmt:14} {size / 1e6:8.1f} {frames:8d} {seconds:7.2f} {peak / 1e6:8.1f} "
                  f"{peak / size:7.1f}")
            path.unlink()


if __name__ == "__main__":
    main()

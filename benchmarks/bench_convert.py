"""Speed and memory of take -> BVH conversion, for both methods.

A 1-hour single-dancer Kinect v1 take (108,000 frames at 30 fps, 20 joints)
is made by looping dancer 1 of the bundled salsa demo, with a little noise so
that no two loops are identical, and written to a take file.  Each method
converts it in a fresh child process, as ``dancecap convert`` does (the take
memory-mapped from disk, :func:`convert.pipeline.convert_body`, then
:func:`convert.bvh.write_bvh`), so that its peak memory (ru_maxrss, which
counts the take's mapped pages too) is its own; reading the BVH back is timed
in another child.  Prints frames/s for each step and the targets: the whole
conversion (resample, rig, solve, Euler angles, write) <= 2 s, its peak
memory <= 400 MB; with cleanup (``--clean on``, or ``both``, the default,
which also times the exact method with cleanup) the cleanup's own time
<= 3 s and the peak still <= 400 MB.

    .venv/bin/python benchmarks/bench_convert.py [--frames N] [--method exact|paper] [--dropout F]
                                                 [--clean on|off|both]

``--dropout 0.02`` loses every joint but the root in 2 % of frames, each
independently, so that resampling interpolates each joint on its own.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

STEPS = ("cleanup", "resample", "rig", "solve", "euler", "write")


def peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def synthetic_take(frames: int, dropout: float = 0.0):
    """The looped demo dancer; ``dropout``: each joint but the root lost (NaN, not
    tracked) in that fraction of frames, independently, as a sensor loses joints."""
    from convert.motion import NOT_TRACKED, Motion
    from kinect.take import open_take
    from resources import DEMO_TAKE

    demo = open_take(DEMO_TAKE).motion
    dancer = np.asarray(demo.positions_m[:, 0], dtype=np.float32)
    loops = -(-frames // dancer.shape[0])
    rng = np.random.default_rng(0)
    positions = np.tile(dancer, (loops, 1, 1))[:frames]
    positions += rng.normal(scale=0.002, size=positions.shape).astype(np.float32)
    motion = Motion.from_positions(demo.joint_set, positions[:, None], fps_nominal=30.0,
                                   meta={"source": "synthetic-1h.ktake"})
    if dropout > 0:
        lost = rng.random(positions.shape[:2]) < dropout
        lost[:, 0] = False
        motion.positions_m[:, 0][lost] = np.nan
        motion.states[:, 0][lost] = NOT_TRACKED
    return motion


def convert_child(take_path: str, method: str, clean: str, out: str) -> dict:
    from convert.bvh import write_bvh
    from convert.pipeline import convert_body
    from kinect.take import open_take

    motion = open_take(take_path).motion
    before = peak_mb()
    timings: dict[str, float] = {}
    converted = convert_body(motion, 0, method=method, clean=clean == "on", timings=timings)
    t0 = time.perf_counter()
    write_bvh(out, converted.rig, converted.root_position, converted.euler_deg,
              converted.frame_time_s, overwrite=True)
    timings["write"] = time.perf_counter() - t0
    return {"frames": converted.frames, "joints": len(converted.rig), "timings": timings,
            "before_mb": before, "peak_mb": peak_mb(), "bvh_mb": Path(out).stat().st_size / 1e6}


def read_child(bvh_path: str) -> dict:
    from convert.bvh import read_bvh

    before = peak_mb()
    t0 = time.perf_counter()
    read_bvh(bvh_path)
    return {"read_s": time.perf_counter() - t0, "before_mb": before, "peak_mb": peak_mb()}


def run_child(*args: str) -> dict:
    result = subprocess.run([sys.executable, __file__, *args], capture_output=True, text=True)
    if result.returncode:
        sys.exit(f"benchmark child failed:\n{result.stderr}")
    return json.loads(result.stdout)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=108_000)
    parser.add_argument("--method", choices=("exact", "paper"), action="append")
    parser.add_argument("--dropout", type=float, default=0.0,
                        help="fraction of frames in which each joint is lost (default 0)")
    parser.add_argument("--clean", choices=("on", "off", "both"), default="both",
                        help="convert with cleanup, without, or both (default; the exact method "
                             "only is timed with cleanup)")
    parser.add_argument("--convert-child", nargs=4, help=argparse.SUPPRESS)
    parser.add_argument("--read-child", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.convert_child:
        print(json.dumps(convert_child(*args.convert_child)))
        return 0
    if args.read_child:
        print(json.dumps(read_child(args.read_child)))
        return 0
    from kinect.take import write_take

    ok = True
    with tempfile.TemporaryDirectory() as tmp:
        take = Path(tmp) / "synthetic-1h.ktake"
        write_take(take, synthetic_take(args.frames, args.dropout))
        runs = [(m, "off") for m in args.method or ["exact", "paper"]] if args.clean != "on" else []
        if args.clean != "off":
            runs += [(m, "on") for m in args.method or ["exact"]]
        for method, clean in runs:
            out = str(Path(tmp) / f"{method}-{clean}.bvh")
            r = run_child("--convert-child", str(take), method, clean, out)
            read = run_child("--read-child", out)
            f, t = r["frames"], r["timings"]
            total = sum(t[step] for step in STEPS)
            print(f"{method}, cleanup {clean}: {f} frames, {r['joints']} BVH joints, "
                  f"{r['bvh_mb']:.0f} MB of BVH")
            for step in STEPS:
                if step == "cleanup" and clean == "off":
                    continue
                print(f"  {step:<9}{t[step]:7.3f} s  {f / max(t[step], 1e-9):12,.0f} frames/s")
            without = total - t["cleanup"]
            print(f"  convert  {total:7.3f} s  {f / total:12,.0f} frames/s  (the steps above; target "
                  + ("<= 2 s)" if clean == "off" else
                     f"<= 2 s without cleanup, {without:.3f} s here; cleanup adds "
                     f"{t['cleanup']:.3f} s, target <= 3 s)"))
            print(f"  peak memory converting: {r['peak_mb']:.0f} MB, of which {r['before_mb']:.0f} MB "
                  f"before (Python, numpy, scipy, the opened take) (target <= 400 MB)")
            print(f"  read     {read['read_s']:7.3f} s  {f / read['read_s']:12,.0f} frames/s  "
                  f"(peak memory {read['peak_mb']:.0f} MB)")
            ok &= without <= 2.0 and t["cleanup"] <= 3.0 and r["peak_mb"] <= 400
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())

"""Batch export of long two-dancer takes: seconds and peak memory per format and worker count.

The takes are the bundled demo (a salsa couple, 20 s) tiled to 10 minutes
and to an hour, with continuous times.  Each configuration runs in a fresh
Python process, so that its peak resident memory (its own and its worker
processes', whichever is larger) is its alone::

    .venv/bin/python benchmarks/bench_export.py [--minutes 10 60] [--workers 1 2] [--bag]

Prints one row per take, formats and worker count: seconds, peak MB of the
exporting process and of the largest worker, and the size written.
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

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def make_take(path: Path, minutes: float) -> None:
    import numpy as np

    from convert.motion import Motion
    from kinect.recordings import open_recording
    from kinect.take import write_take
    from resources import DEMO_TAKE

    demo = open_recording(DEMO_TAKE)
    n = demo.n_frames
    tiles = max(1, round(minutes * 60 / demo.duration_s))
    index = np.tile(np.arange(n), tiles)
    motion = Motion(demo.joint_set, demo.positions_m[index], demo.states[index],
                    np.arange(index.size) / demo.fps_nominal, demo.body_ids[index],
                    fps_nominal=demo.fps_nominal,
                    meta={"title": f"Salsa tiled {minutes:g} min", "start_time": None})
    write_take(path, motion)


def run_one(take: str, out: str, formats: list[str], workers: int, bag: bool) -> None:
    """One export in this process; prints a JSON line of figures."""
    from kinect.library.bag import make_bag
    from kinect.library.export import plan_export, run_export

    start = time.perf_counter()
    if bag:
        make_bag([take], out, formats=formats, workers=workers)
        failed = []
    else:
        result = run_export(plan_export([take], out, formats=formats), workers=workers)
        failed = result.failed
    seconds = time.perf_counter() - start
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    workers_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    size = sum(p.stat().st_size for p in Path(out).rglob("*") if p.is_file())
    print(json.dumps({"seconds": seconds, "own_mb": own, "worker_mb": workers_mb,
                      "written_mb": size / 2**20, "failed": failed}))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, nargs="+", default=[10, 60])
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--bag", action="store_true", help="also time a bag of every format")
    parser.add_argument("--one", nargs=5, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.one:
        take, out, formats, workers, bag = args.one
        run_one(take, out, formats.split(","), int(workers), bag == "bag")
        return
    with tempfile.TemporaryDirectory() as tmp:
        print(f"{'take':>8} {'formats':<16} {'workers':>7} {'seconds':>8} {'own MB':>7} "
              f"{'worker MB':>9} {'written MB':>10}")
        for minutes in args.minutes:
            take = Path(tmp) / f"salsa_{minutes:g}min.ktake"
            make_take(take, minutes)
            configs = [(f, 1, False) for f in ("bvh", "csv", "c3d", "raw")]
            configs += [("bvh,csv,c3d,raw", w, False) for w in args.workers]
            if args.bag:
                configs.append(("bvh,csv,c3d,raw", max(args.workers), True))
            for k, (formats, workers, bag) in enumerate(configs):
                out = Path(tmp) / f"out{minutes:g}_{k}"
                line = subprocess.run(
                    [sys.executable, __file__, "--one", str(take), str(out), formats,
                     str(workers), "bag" if bag else "folder"],
                    check=True, capture_output=True, text=True).stdout.strip().splitlines()[-1]
                r = json.loads(line)
                label = formats + (" bag" if bag else "")
                print(f"{minutes:>6g} m {label:<16} {workers:>7} {r['seconds']:>8.2f} "
                      f"{r['own_mb']:>7.0f} {r['worker_mb']:>9.0f} {r['written_mb']:>10.1f}"
                      + (f"  FAILED: {r['failed']}" if r["failed"] else ""), flush=True)
            take.unlink()


if __name__ == "__main__":
    main()

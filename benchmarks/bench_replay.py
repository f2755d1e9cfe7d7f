"""How closely ReplaySource keeps a long take's recorded timing, and how fast a replay records.

Replays a synthetic take (two Kinect v1 bodies, 30 fps, 10 minutes by
default) in real time and prints the delivery error of every frame against
``start + (t_n - t_0) / speed``: max, mean, p99, how many frames are off by
more than 5 ms, and the drift (error of the last frame minus the first).
Delivery times are read on the source thread, in the consumer.  These are
the precise real-time figures the tests leave out (the tests assert the
schedule on a fake clock).

``--record`` instead records the take at ``--speed`` (default max) through
the :class:`kinect.recorder.Recorder` into a temporary take, and prints the
frames kept and dropped, the wall time and the rate: a replay waits for the
disk, so nothing is ever dropped.  ``--busy N`` runs N busy-loop processes
beside either benchmark, as on a loaded 2-core CI machine.

    .venv/bin/python benchmarks/bench_replay.py               # 10 minutes
    .venv/bin/python benchmarks/bench_replay.py --speed 100   # 6 seconds
    .venv/bin/python benchmarks/bench_replay.py --record --minutes 60 --busy 2
"""

from __future__ import annotations

import argparse
import contextlib
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from convert.motion import Motion  # noqa: E402
from convert.skeleton import KINECT_V1  # noqa: E402
from kinect.recorder import Recorder  # noqa: E402
from kinect.replay import ReplaySource  # noqa: E402
from kinect.source import SourceState  # noqa: E402
from kinect.take import open_take  # noqa: E402


class DeliveryClock:
    """A consumer writing each frame's delivery time into a preallocated array,
    so the heap does not grow during the run."""

    def __init__(self, n_frames: int):
        self.delivered_s = np.full(n_frames, np.nan)
        self.order_ok = True
        self._next = 0

    def put(self, frame) -> bool:
        self.delivered_s[frame.index] = time.perf_counter()
        self.order_ok &= frame.index == self._next
        self._next += 1
        return True


@contextlib.contextmanager
def busy_loops(n: int):
    loops = [subprocess.Popen([sys.executable, "-c", "while 1: pass"]) for _ in range(n)]
    try:
        yield
    finally:
        for loop in loops:
            loop.kill()
            loop.wait()


def run_to_end(source: ReplaySource) -> None:
    done = threading.Event()

    def on_status(status):
        if status.state in (SourceState.FINISHED, SourceState.FAILED):
            done.set()

    source.add_status_listener(on_status)
    source.start()
    done.wait()
    source.stop()
    status = source.status
    if status.state is SourceState.FAILED:
        raise SystemExit(f"replay failed: {status.reason}")


def bench_schedule(motion: Motion, speed: float) -> None:
    n_frames = motion.n_frames
    source = ReplaySource(motion, speed=speed)
    clock = DeliveryClock(n_frames)
    source.add_consumer(clock)
    print(f"replaying {n_frames} frames at speed {speed:g}: "
          f"{motion.duration_s / speed:.1f} s")
    cpu_start = time.process_time()
    wall_start = time.perf_counter()
    run_to_end(source)
    wall_s = time.perf_counter() - wall_start
    cpu_s = time.process_time() - cpu_start

    offsets_s = (motion.times_s - motion.times_s[0]) / speed
    # No frame is delivered before it is due, so the earliest offset-corrected
    # delivery is the schedule's start (to within microseconds).
    start = np.min(clock.delivered_s - offsets_s)
    errors_ms = (clock.delivered_s - start - offsets_s) * 1e3
    status = source.status
    print(f"delivered {status.frames_delivered}, dropped {status.frames_dropped}, "
          f"late {status.frames_late}, in order: {clock.order_ok}")
    print(f"error ms: max {np.abs(errors_ms).max():.3f}  mean {errors_ms.mean():.3f}  "
          f"p99 {np.percentile(np.abs(errors_ms), 99):.3f}  "
          f"frames > 5 ms: {np.count_nonzero(np.abs(errors_ms) > 5)}")
    print(f"drift last - first frame: {errors_ms[-1] - errors_ms[0]:+.3f} ms")
    print(f"wall {wall_s:.2f} s, process CPU {cpu_s:.2f} s "
          f"({100 * cpu_s / wall_s:.1f} % of a core)")


def bench_record(motion: Motion, speed: float | None) -> None:
    n_frames = motion.n_frames
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "copy.ktake"
        source = ReplaySource(motion, speed=speed)
        recorder = Recorder(source, path)
        print(f"recording {n_frames} frames ({motion.duration_s / 60:.1f} min) at speed "
              f"{'max' if speed is None else f'{speed:g}'}")
        wall_start = time.perf_counter()
        recorder.start()
        run_to_end(source)
        recorder.stop(timeout=None)
        wall_s = time.perf_counter() - wall_start
        if recorder.error is not None:
            raise SystemExit(f"recording failed: {recorder.error}")
        with open_take(path) as take:
            kept = take.frames
    print(f"kept {kept} of {n_frames} frames, dropped {recorder.dropped} "
          f"(source: {source.status.frames_dropped})")
    print(f"wall {wall_s:.2f} s, {kept / wall_s:,.0f} frames/s "
          f"({motion.duration_s / wall_s:,.0f} x real time)")


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0, help="take length (default 10)")
    parser.add_argument("--fps", type=float, default=30.0, help="take frame rate (default 30)")
    parser.add_argument("--speed", default=None,
                        help="playback rate, or 'max' (default 1, with --record max)")
    parser.add_argument("--record", action="store_true",
                        help="record the replay into a take instead of timing its schedule")
    parser.add_argument("--busy", type=int, default=0, metavar="N",
                        help="busy-loop processes to run beside the benchmark (default 0)")
    args = parser.parse_args(argv)
    speed_text = args.speed or ("max" if args.record else "1")
    speed = None if speed_text == "max" else float(speed_text)
    if speed is None and not args.record:
        parser.error("--speed max only with --record (a schedule needs a speed)")

    n_frames = int(round(args.minutes * 60 * args.fps))
    rng = np.random.default_rng(1)
    base = rng.normal(scale=0.3, size=(1, 2, len(KINECT_V1), 3)).astype(np.float32)
    positions_m = np.repeat(base, n_frames, axis=0)
    motion = Motion.from_positions(KINECT_V1, positions_m, fps_nominal=args.fps)
    if args.busy:
        print(f"with {args.busy} busy-loop processes beside")
    with busy_loops(args.busy):
        if args.record:
            bench_record(motion, speed)
        else:
            bench_schedule(motion, speed)


if __name__ == "__main__":
    main()

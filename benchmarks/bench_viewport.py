"""Paint rate and latency of the 3D skeleton viewport (app.viewport.SkeletonView).

Two views side by side, as the app has them: the live view (layer "raw") and
the preview (layers "raw" and "reconstructed", the latter coloured by
per-joint error).  The demo take's two dancers are replayed in real time by
a ReplaySource on its own thread into a latest-frame consumer; a GUI timer
polls it and, for a new frame, calls set_layer on both views, with joint
names so each dancer has its label at the head.  As the window does while
recording, a 10 Hz timer sets the capture state (``--capture-state``,
default ``recording``: the red frame and "● REC mm:ss.s" painted over both
views).  Printed per
view: paints per second (frameSwapped), frames painted of those that
arrived, and the latency from set_layer to the next frameSwapped and from
the frame's arrival to it (mean and p99, ms).  Target (issue): >= 30 paints/s
each with two dancers at 30 fps on Mesa llvmpipe, arrival to paint <= 50 ms.

Needs an X server (GL does not work on Qt's offscreen platform)::

    xvfb-run -a -s "-screen 0 1280x800x24" env QT_QPA_PLATFORM=xcb \\
        .venv/bin/python benchmarks/bench_viewport.py [--seconds 10] [--poll-ms 5]

``--unthrottled`` repaints on every poll, new frame or not, to show the
headroom: the highest paint rate the two views reach.
"""

from __future__ import annotations

import argparse
import sys
import threading
import time

import numpy as np
from PySide6 import QtCore, QtWidgets


TARGET_FPS = 30.0
P99_TARGET_MS = 50.0


class StampedLatest:
    """A frame consumer keeping the newest frame with its arrival time, so the
    latency measured starts where the frame enters the GUI's reach."""

    def __init__(self):
        self._lock = threading.Lock()
        self._newest = None
        self.arrived = 0

    def put(self, frame) -> bool:
        now = time.perf_counter()
        with self._lock:
            self._newest = (frame, now)
            self.arrived += 1
        return True

    def take(self):
        """(frame, arrival_s) put since the last take, or None."""
        with self._lock:
            newest, self._newest = self._newest, None
        return newest


class SwapClock:
    """Counts a view's frameSwapped and times each from the set_layer before it."""

    def __init__(self, view):
        self.reset()
        view.frameSwapped.connect(self._swapped)

    def reset(self) -> None:
        self.swaps = 0
        self.painted_frames = 0
        self._pending: tuple[float, float] | None = None
        self.set_to_swap_ms: list[float] = []
        self.arrival_to_swap_ms: list[float] = []

    def updated(self, arrival_s: float | None) -> None:
        """After set_layer; ``arrival_s`` None when repainting a frame already painted."""
        if self._pending is None:  # the first set_layer since the last paint
            self._pending = (time.perf_counter(), arrival_s)

    def _swapped(self) -> None:
        self.swaps += 1
        if self._pending is not None:
            now = time.perf_counter()
            set_s, arrival_s = self._pending
            self.set_to_swap_ms.append((now - set_s) * 1e3)
            if arrival_s is not None:
                self.arrival_to_swap_ms.append((now - arrival_s) * 1e3)
                self.painted_frames += 1
            self._pending = None


def stats(ms: list[float]) -> str:
    if not ms:
        return "n/a"
    a = np.asarray(ms)
    return f"mean {a.mean():5.1f} ms, p99 {np.percentile(a, 99):5.1f} ms, max {a.max():5.1f} ms"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--poll-ms", type=int, default=5, help="GUI timer polling the latest frame")
    parser.add_argument("--size", default="640x480", help="each view's size, WxH")
    parser.add_argument("--unthrottled", action="store_true",
                        help="repaint on every poll to measure the highest paint rate")
    parser.add_argument("--capture-state", default="recording",
                        help="the overlay painted on both views (idle, waiting, armed, countdown, recording)")
    parser.add_argument("--follow", action="store_true", help="both views follow the dancers")
    args = parser.parse_args(argv)
    width, height = (int(v) for v in args.size.split("x"))

    QtWidgets.QApplication.setAttribute(QtCore.Qt.ApplicationAttribute.AA_ShareOpenGLContexts)
    app = QtWidgets.QApplication(sys.argv[:1])

    from OpenGL import GL

    from app.viewport import SkeletonView
    from kinect.replay import ReplaySource
    from kinect.take import open_take
    from resources import DEMO_TAKE

    take = open_take(DEMO_TAKE)
    motion = take.motion
    parents = motion.joint_set.parents
    names = motion.joint_set.names
    # A stand-in for the BVH reconstruction: the viewport's cost does not depend
    # on where the pose came from, only on its size.
    rng = np.random.default_rng(0)
    wobble = rng.normal(0, 0.015, motion.positions_m.shape[1:]).astype(np.float32)

    window = QtWidgets.QWidget()
    window.setWindowTitle("bench_viewport")
    layout = QtWidgets.QHBoxLayout(window)
    live, preview = SkeletonView(), SkeletonView()
    for v in (live, preview):
        v.setFixedSize(width, height)
        layout.addWidget(v)
    window.show()
    for v in (live, preview):
        v.set_body_names(["Ana", ""])
        v.set_follow(args.follow)
    clocks = {"live": SwapClock(live), "preview": SwapClock(preview)}

    latest = StampedLatest()
    source = ReplaySource(motion, speed=1.0, loop=True)
    source.add_consumer(latest)
    last: list = []

    def poll():
        got = latest.take()
        if got is not None:
            last[:] = [got[0]]
            frame, arrival_s = got
        elif args.unthrottled and last:
            frame, arrival_s = last[0], None
        else:
            return
        live.set_layer("raw", parents, frame.positions_m, frame.states, joint_names=names)
        clocks["live"].updated(arrival_s)
        reconstructed = frame.positions_m + wobble
        errors = np.linalg.norm(reconstructed - frame.positions_m, axis=-1)
        preview.set_layer("raw", parents, frame.positions_m, frame.states, joint_names=names)
        preview.set_layer("reconstructed", parents, reconstructed, errors_m=errors,
                          joint_names=names)
        clocks["preview"].updated(arrival_s)
        if args.unthrottled:
            live.update()
            preview.update()

    timer = QtCore.QTimer(timerType=QtCore.Qt.TimerType.PreciseTimer, interval=args.poll_ms)
    timer.timeout.connect(poll)
    started_s = time.perf_counter()

    def show_state():
        for v in (live, preview):
            v.set_capture_state(args.capture_state, seconds_left=3,
                                elapsed_s=time.perf_counter() - started_s)

    state_timer = QtCore.QTimer(interval=100)  # the window's 10 Hz
    state_timer.timeout.connect(show_state)
    show_state()

    # Warm up (shader compilation, first buffers), run a second, then count from zero.
    for _ in range(20):
        app.processEvents()
    live.makeCurrent()
    renderer = GL.glGetString(GL.GL_RENDERER).decode()
    live.doneCurrent()
    source.start()
    timer.start()
    state_timer.start()
    deadline = time.perf_counter() + 1.0
    while time.perf_counter() < deadline:
        app.processEvents(QtCore.QEventLoop.ProcessEventsFlag.AllEvents, 10)
    for c in clocks.values():
        c.reset()
    arrived_before = latest.arrived
    start = time.perf_counter()
    deadline = start + args.seconds
    while time.perf_counter() < deadline:
        app.processEvents(QtCore.QEventLoop.ProcessEventsFlag.AllEvents, 10)
    elapsed = time.perf_counter() - start
    arrived = latest.arrived - arrived_before

    timer.stop()
    state_timer.stop()
    source.stop()
    window.close()
    take.close()

    print(f"renderer: {renderer}; two views {width}x{height}, two dancers, labels, "
          f"overlay {args.capture_state}{', follow' if args.follow else ''}, "
          f"{elapsed:.1f} s, poll {args.poll_ms} ms{', unthrottled' if args.unthrottled else ''}")
    print(f"frames arrived: {arrived} ({arrived / elapsed:.1f}/s)")
    ok = True
    for name, c in clocks.items():
        rate = c.swaps / elapsed
        ok &= rate >= TARGET_FPS * 0.98  # 30 fps frames arrive with timer jitter
        p99 = np.percentile(c.arrival_to_swap_ms, 99) if c.arrival_to_swap_ms else np.inf
        ok &= p99 <= P99_TARGET_MS
        print(f"{name:8s} {rate:6.1f} paints/s, {c.painted_frames} frames painted")
        print(f"         set_layer -> frameSwapped: {stats(c.set_to_swap_ms)}")
        print(f"         arrival   -> frameSwapped: {stats(c.arrival_to_swap_ms)}")
    print("target (>= 30 paints/s each, arrival to paint p99 <= 50 ms):", "met" if ok else "MISSED")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())

"""The app under load: paint rates, arrival-to-paint latency, frames lost while recording.

Opens the main window on the demo duet replayed for ``--minutes`` (default 10)
of recorded time at ``--speed`` (default 1: real time) and records the whole
replay.  During the first half the live views are measured while the window
is resized five times a second; during the second half a take is open in the
review pane and scrubbed (and the window resized) while the recording goes
on.  Prints each GL view's paint rate and the latency from a frame's arrival
(in the capture thread) to the paint that shows it, over the first half, and
frames delivered vs recorded over the whole.  Targets: >= 30 fps per
pane, latency <= 50 ms, 0 frames lost.

With ``--images`` (the default) the demo plays as a live sensor that also
delivers a 640x480 depth image with a user map at 30 fps
(:class:`tests.image_sources.SyntheticImageSource`, its images drawn
beforehand, as a sensor's arrive ready-made), shown in the image view with
the skeletons projected onto it; then the image view's own paint rate and
its cost per image (numpy to QImage, and the paint) are printed too, and
the take records its depth video beside it (FFV1, on its own thread), so
the figures include the encoder's share of the two cores.
``--no-images`` replays the take as before.  Needs an X server:

    xvfb-run -a -s "-screen 0 1280x800x24" .venv/bin/python benchmarks/bench_app.py [--minutes 1]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def looped_demo(minutes: float):
    from convert.motion import Motion
    from kinect.take import open_take
    from resources import DEMO_TAKE

    demo = open_take(DEMO_TAKE).motion
    frames = int(minutes * 60 * demo.fps_nominal)
    take = np.arange(frames) % demo.n_frames
    return Motion(demo.joint_set, np.ascontiguousarray(demo.positions_m[take]),
                  np.ascontiguousarray(demo.states[take]), np.arange(frames) / demo.fps_nominal,
                  np.ascontiguousarray(demo.body_ids[take]), fps_nominal=demo.fps_nominal,
                  meta={"title": "bench", "source": "demo looped"})


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--speed", type=float, default=1.0)
    parser.add_argument("--quiet-ui", action="store_true", help="no resizing or scrubbing")
    parser.add_argument("--images", action=argparse.BooleanOptionalAction, default=True,
                        help="a live source with 640x480 depth images at 30 fps (default on)")
    args = parser.parse_args()
    os.environ.setdefault("QT_QPA_PLATFORM", "xcb")

    from PySide6 import QtCore, QtWidgets
    QtWidgets.QApplication.setAttribute(QtCore.Qt.ApplicationAttribute.AA_ShareOpenGLContexts)
    app = QtWidgets.QApplication([])

    from app.capture import CaptureController
    from app.settings import Settings
    from app.window import MainWindow
    from kinect.replay import ReplaySource
    from kinect.take import open_take, write_take
    from resources import DEMO_TAKE

    tmp = Path(tempfile.mkdtemp(prefix="dancecap-bench-"))
    settings = Settings(QtCore.QSettings(str(tmp / "settings.ini"), QtCore.QSettings.Format.IniFormat))
    settings.countdown_s = 0
    settings.beep = False
    # A little longer than the run, so that the replay's loop seam (a 1 s gap) stays outside it.
    motion = looped_demo(args.minutes + 0.5)
    source_take = tmp / "source.ktake"
    write_take(source_take, motion)
    controller = CaptureController(settings, output_dir=tmp)
    win = MainWindow(controller, settings)
    win.show()
    if args.images:
        from tests.image_sources import SyntheticImageSource

        controller.play_source(SyntheticImageSource(motion, speed=args.speed, images=60),
                               label="synthetic depth sensor")
    else:
        controller.open_source(source_take)
    source = controller.source
    if isinstance(source, ReplaySource):
        source.set_speed(args.speed)

    arrivals: dict[int, float] = {}

    class Stamp:
        def put(self, frame):
            arrivals[frame.index] = time.perf_counter()
            return True

    source.add_consumer(Stamp())
    paints = {"live": [], "raw": [], "reconstructed": []}
    half = {"t": None}     # when the review half began
    latencies = []
    shown: set[int] = set()  # frames the live view painted during the live half

    def on_live_paint():
        now = time.perf_counter()
        paints["live"].append(now)
        latest = controller.latest()
        if half["t"] is None and latest is not None and latest[0].index in arrivals:
            latencies.append(now - arrivals[latest[0].index])
            shown.add(latest[0].index)

    win.live_view.frameSwapped.connect(on_live_paint)
    canvas = win.image_view.canvas
    image_marks = {}  # (canvas paints, images prepared, seconds spent) at the live half's ends

    def image_mark(name):
        image_marks[name] = (time.perf_counter(), canvas.paints, canvas.prepare_s_total,
                             canvas.paint_s_total, win.image_view.images_shown)

    QtCore.QTimer.singleShot(3000, lambda: image_mark("start"))
    win.preview.raw_view.frameSwapped.connect(lambda: paints["raw"].append(time.perf_counter()))
    win.preview.reconstructed_view.frameSwapped.connect(
        lambda: paints["reconstructed"].append(time.perf_counter()))

    # A busy UI: resize the window and scrub a take in the review pane.
    busy = QtCore.QTimer()
    sizes = [(1280, 800), (1100, 700), (1200, 760)]
    step = {"n": 0}

    def churn():
        step["n"] += 1
        w, h = sizes[step["n"] % len(sizes)]
        win.resize(w, h)
        if half["t"] is None and time.perf_counter() > (deadline + start["t"]) / 2:
            image_mark("end")
            half["t"] = time.perf_counter()
            win.open_for_review(DEMO_TAKE)
        if win.review.motion is not None:
            win.review.seek((step["n"] * 37) % win.review.motion.n_frames)

    busy.timeout.connect(churn)
    start = {"t": time.perf_counter()}
    deadline = start["t"] + args.minutes * 60 / args.speed

    def begin():
        controller.start_recording(title="bench")
        if not args.quiet_ui:
            busy.start(200)

    QtCore.QTimer.singleShot(1000, begin)
    timer = QtCore.QTimer()
    def finish():
        if time.perf_counter() > deadline + 1:
            busy.stop()
            # Closing stops and saves the take (its conversion is left for a next start).
            win.close_now()
            app.quit()

    timer.timeout.connect(finish)
    timer.start(100)
    app.exec()
    delivered_while_recording = controller.recording_frames
    video_counts = controller.video_counts
    take_path = controller.take_path
    with open_take(take_path) as take:
        recorded = take.frames
        times = np.asarray(take.motion.times_s)
    gaps = int(np.count_nonzero(np.diff(times) > 1.5 / motion.fps_nominal))

    def rate(stamps):
        stamps = np.asarray(stamps)
        if half["t"] is not None:
            stamps = stamps[stamps < half["t"]]
        stamps = stamps[stamps > stamps[0] + 2] if stamps.size else stamps
        return (len(stamps) - 1) / (stamps[-1] - stamps[0]) if len(stamps) > 2 else 0.0

    lat = np.asarray(latencies) * 1000
    # Frames that arrived in the live half after a 2 s warm-up, and how many of them were painted.
    live_end = half["t"] or time.perf_counter()
    due = {i for i, t in arrivals.items() if start["t"] + 2 < t < live_end - 0.1}
    busy_text = ("with a quiet UI" if args.quiet_ui else
                 "resizing the window 5 times a second, then also scrubbing a review")
    print(f"replayed {args.minutes:g} min at speed {args.speed:g} {busy_text}")
    for name, stamps in paints.items():
        print(f"  {name:<14} paints {rate(stamps):6.1f} /s, live half (target >= 30)")
    if due:
        print(f"  live view painted {len(due & shown)} of the {len(due)} frames that arrived in the "
              f"live half ({100 * len(due & shown) / len(due):.1f} %)")
    if lat.size:
        print(f"  arrival -> paint latency: mean {lat.mean():.1f} ms, p99 {np.percentile(lat, 99):.1f} ms, "
              f"max {lat.max():.1f} ms (target <= 50)")
    if args.images and "start" in image_marks and "end" in image_marks:
        (t0, p0, c0, s0, n0), (t1, p1, c1, s1, n1) = image_marks["start"], image_marks["end"]
        shown = max(n1 - n0, 1)
        print(f"  image view     paints {(p1 - p0) / (t1 - t0):6.1f} /s, {(n1 - n0) / (t1 - t0):.1f} new "
              f"images/s shown of {source.fps_nominal:g} delivered, {source.images_dropped} dropped")
        print(f"  image view cost per image: {1000 * (c1 - c0) / shown:.2f} ms to a QImage, "
              f"{1000 * (s1 - s0) / max(p1 - p0, 1):.2f} ms per paint")
    print(f"  recorder: {recorded} frames in the take, {delivered_while_recording} counted while "
          f"recording, {controller.frames_dropped} dropped, {gaps} gaps in its timestamps "
          f"(target: 0 lost)")
    for kind, written, dropped in video_counts:
        print(f"  {kind} video beside the take: {written} frames written, {dropped} dropped")
    ok = gaps == 0 and controller.frames_dropped == 0 and (not lat.size or np.percentile(lat, 99) <= 50)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())

"""The capture controller with the replay standing in for the sensor: record, stop, convert."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("PySide6")
pytest.importorskip("pytestqt")

from app.capture import CaptureController, bvh_files_of, slugify  # noqa: E402
from PySide6.QtCore import QThreadPool  # noqa: E402

from app.workers import Progress, conversion_worker, start_worker  # noqa: E402
from convert.bvh import read_bvh  # noqa: E402
from convert.motion import Motion  # noqa: E402
from kinect.recordings import open_recording  # noqa: E402
from kinect.take import open_take, write_take  # noqa: E402
from resources import DEMO_TAKE  # noqa: E402

TIMEOUT_MS = 20000


@pytest.fixture
def controller(qtbot, settings, tmp_path):
    c = CaptureController(settings, output_dir=tmp_path / "takes")
    yield c
    c.shutdown()


def wait_for_frames(qtbot, controller, timeout=5000):
    qtbot.waitUntil(lambda: controller.latest() is not None, timeout=timeout)


def demo_with_empty_frames(empty: slice) -> Motion:
    """The demo take (a copy) with nobody in view in the frames ``empty``."""
    demo = open_recording(DEMO_TAKE)
    positions = demo.positions_m.copy()
    states = demo.states.copy()
    body_ids = demo.body_ids.copy()
    positions[empty] = np.nan
    states[empty] = 0
    body_ids[empty] = 0
    return dataclasses.replace(demo, positions_m=positions, states=states, body_ids=body_ids)


def record_for(qtbot, controller, frames: int, **info) -> None:
    controller.start_recording(**info)
    assert controller.is_recording
    qtbot.waitUntil(lambda: controller.recording_frames >= frames, timeout=5000)


def test_record_stop_writes_a_take_and_its_bvh_files(qtbot, controller, tmp_path):
    controller.open_source("demo")
    wait_for_frames(qtbot, controller)
    with qtbot.waitSignal(controller.recording_changed, timeout=1000) as started:
        controller.start_recording(title="Salsa, take 1!", dancer="Ana & Luis", dance="salsa")
    assert started.args == [True]
    delivered_before = controller.source.status.frames_delivered
    qtbot.waitUntil(lambda: controller.recording_frames >= 30, timeout=5000)
    saved = []
    controller.take_saved.connect(saved.append)
    with qtbot.waitSignal(controller.conversion_finished, timeout=TIMEOUT_MS) as finished:
        controller.stop_recording()
        delivered = controller.source.status.frames_delivered - delivered_before
    take_path, bvh_paths = finished.args

    assert saved == [take_path] and take_path == controller.take_path
    assert take_path.parent == tmp_path / "takes"
    assert re.fullmatch(r"\d{8}-\d{6}_salsa-take-1\.ktake", take_path.name)
    with open_take(take_path) as take:
        take.verify()
        assert take.frames == controller.recording_frames
        # Frames reach the recorder in the same put as the counter; at most the
        # one in flight when recording started or stopped differs.
        assert abs(take.frames - delivered) <= 2
        meta = take.motion.meta
    assert (meta["title"], meta["dancer"], meta["dance"]) == ("Salsa, take 1!", "Ana & Luis", "salsa")
    assert controller.frames_dropped == 0
    assert [p.name for p in bvh_paths] == [f"{take_path.stem}_dancer1.bvh",
                                           f"{take_path.stem}_dancer2.bvh"]
    for path in bvh_paths:
        assert path.parent == take_path.parent
        assert read_bvh(path).n_frames > 0


def test_the_countdown_ticks_each_second_then_records(qtbot, controller, settings):
    settings.countdown_s = 3
    settings.beep = True
    controller.open_source("demo")
    ticks = []
    controller.countdown_tick.connect(ticks.append)
    controller.start_recording()
    assert controller.is_counting_down and not controller.is_recording
    with qtbot.waitSignal(controller.recording_changed, timeout=5000):
        pass
    assert ticks == [3, 2, 1, 0]
    assert controller.is_recording and not controller.is_counting_down
    controller.stop_recording()


def test_stop_during_the_countdown_cancels_it_and_records_nothing(qtbot, controller, settings,
                                                                 tmp_path):
    settings.countdown_s = 3
    controller.open_source("demo")
    controller.start_recording()
    with qtbot.waitSignal(controller.countdown_cancelled, timeout=1000):
        controller.toggle_recording()
    assert not controller.is_counting_down and not controller.is_recording
    qtbot.wait(1200)
    assert not controller.is_recording
    assert not list((tmp_path / "takes").glob("*.ktake"))


def test_auto_start_records_when_a_dancer_appears(qtbot, controller, settings, tmp_path):
    motion = demo_with_empty_frames(slice(0, 45))
    write_take(tmp_path / "empty_start.ktake", motion)
    settings.auto_start = True
    controller.open_source(tmp_path / "empty_start.ktake")
    wait_for_frames(qtbot, controller)
    assert controller.dancers_tracked == 0 and not controller.is_recording
    with qtbot.waitSignal(controller.recording_changed, timeout=5000):
        pass
    qtbot.waitUntil(lambda: controller.recording_frames >= 10, timeout=5000)
    controller.stop_recording()
    with open_take(controller.take_path) as take:
        first_time_s = take.motion.times_s[0]
        assert take.motion.frame(0).tracked_bodies.size == 2
    # Started on a frame with dancers, soon after the first (the exact rule is
    # kinect.session.AutoRecord's, tested on a fake clock; this is the wiring).
    assert motion.times_s[45] <= first_time_s <= motion.times_s[45] + 3.0


def test_auto_start_waits_for_nobody_before_it_arms(qtbot, controller, settings):
    # A dancer already in view when auto-start is switched on does not start a take:
    # a manual stop would otherwise start the next one at once.
    controller.open_source("demo")
    wait_for_frames(qtbot, controller)
    settings.auto_start = True
    qtbot.wait(500)
    assert not controller.is_recording


def test_auto_stop_after_seconds_with_nobody_in_view(qtbot, controller, settings, tmp_path):
    motion = demo_with_empty_frames(slice(30, None))
    write_take(tmp_path / "empty_end.ktake", motion)
    settings.auto_stop_s = 1.0
    controller.open_source(tmp_path / "empty_end.ktake")
    wait_for_frames(qtbot, controller)
    controller.start_recording()
    with qtbot.waitSignal(controller.recording_changed, timeout=5000) as stopped:
        pass
    assert stopped.args == [False]
    with open_take(controller.take_path) as take:
        times_s = np.asarray(take.motion.times_s)
    nobody_s = times_s[-1] - motion.times_s[30]
    assert 1.0 <= nobody_s <= 1.0 + 3.0
    with qtbot.waitSignal(controller.conversion_finished, timeout=TIMEOUT_MS):
        pass


def test_an_unreadable_file_keeps_the_source_and_the_recording(qtbot, controller, tmp_path):
    controller.open_source("demo")
    wait_for_frames(qtbot, controller)
    source = controller.source
    record_for(qtbot, controller, 10)
    broken = tmp_path / "broken.ktake"
    broken.write_bytes(b"KTAKE\r\n\x1a" + bytes(range(256)) * 20)
    for bad in (broken, tmp_path / "missing.ktake"):
        with qtbot.waitSignal(controller.error, timeout=1000) as error:
            controller.open_source(bad)
        assert bad.name in error.args[0] and "\n" not in error.args[0]
        assert controller.source is source and source.running
        assert controller.is_recording
    frames = controller.recording_frames
    serial = controller.latest()[1]
    qtbot.waitUntil(lambda: controller.recording_frames > frames + 5, timeout=2000)
    assert controller.latest()[1] > serial
    controller.stop_recording()
    with open_take(controller.take_path) as take:
        take.verify()
        assert take.frames == controller.recording_frames > frames


def test_switching_to_a_readable_file_while_recording_is_refused(qtbot, controller, tmp_path):
    write_take(tmp_path / "other.ktake", demo_with_empty_frames(slice(0, 0)))
    controller.open_source("demo")
    record_for(qtbot, controller, 5)
    source = controller.source
    with qtbot.waitSignal(controller.error, timeout=1000) as error:
        controller.open_source(tmp_path / "other.ktake")
    assert "other.ktake" in error.args[0] and "stop the recording" in error.args[0]
    assert controller.source is source and controller.is_recording
    controller.stop_recording()
    controller.open_source(tmp_path / "other.ktake")
    assert controller.source is not source and not source.running
    assert controller.settings.last_source == str(tmp_path / "other.ktake")


def test_no_kinect_says_what_is_missing_and_falls_back_to_the_demo(qtbot, controller):
    # This machine has no Kinect and no NiTE2: the real discovery says so.
    with qtbot.waitSignal(controller.error, timeout=5000) as error:
        controller.open_source("device")
    assert "Kinect not ready" in error.args[0] and "demo" in error.args[0]
    assert "\n" not in error.args[0]
    assert controller.source is not None and controller.source.running
    assert controller.source.motion.meta["title"].startswith("Salsa")
    wait_for_frames(qtbot, controller)


def test_status_and_counters_reach_the_ui_thread(qtbot, controller):
    statuses = []
    controller.status_changed.connect(statuses.append)
    with qtbot.waitSignal(controller.source_changed, timeout=1000):
        controller.open_source("demo")
    qtbot.waitUntil(lambda: any(s.state.name == "RUNNING" for s in statuses), timeout=2000)
    qtbot.waitUntil(lambda: 25 <= controller.measured_fps <= 35, timeout=3000)
    assert controller.dancers_tracked == 2
    assert controller.frames_dropped == 0


def test_a_failed_conversion_keeps_the_take_and_names_it(qtbot, controller, tmp_path):
    write_take(tmp_path / "nobody.ktake", demo_with_empty_frames(slice(None)))
    controller.open_source(tmp_path / "nobody.ktake")
    record_for(qtbot, controller, 10)
    with qtbot.waitSignal(controller.error, timeout=TIMEOUT_MS) as error:
        controller.stop_recording()
    take_path = controller.take_path
    assert take_path.name in error.args[0] and "no dancer" in error.args[0]
    qtbot.waitUntil(lambda: not controller.is_converting, timeout=2000)
    with open_take(take_path) as take:
        assert take.frames == controller.recording_frames >= 10
    assert not list(take_path.parent.glob("*.bvh"))


def test_cancel_conversion_keeps_the_take_and_writes_no_bvh(qtbot, controller):
    controller.open_source("demo")
    record_for(qtbot, controller, 30)
    with qtbot.waitSignal(controller.conversion_cancelled, timeout=TIMEOUT_MS) as cancelled:
        controller.stop_recording()
        controller.cancel_conversion()
    take_path = cancelled.args[0]
    assert take_path == controller.take_path and take_path.is_file()
    qtbot.waitUntil(lambda: not controller.is_converting, timeout=2000)
    assert not list(take_path.parent.glob("*.bvh"))


def pool_idle() -> bool:
    return QThreadPool.globalInstance().activeThreadCount() == 0


def test_conversion_worker_asked_to_quit_before_it_runs_writes_nothing(qtbot, tmp_path):
    worker = conversion_worker(DEMO_TAKE, tmp_path, name="demo", options={})
    worker.quit()
    with qtbot.waitSignal(worker.finished, timeout=TIMEOUT_MS):
        with qtbot.waitSignal(worker.aborted, timeout=TIMEOUT_MS):
            start_worker(worker)
    assert not list(tmp_path.iterdir())


def test_conversion_worker_reports_progress_and_results(qtbot, tmp_path):
    worker = conversion_worker(open_recording(DEMO_TAKE), tmp_path, name="demo",
                               options=dict(method="exact", profile="kinect", units="m"))
    progress = []
    worker.yielded.connect(lambda item: progress.append(item.fraction)
                           if isinstance(item, Progress) else None)
    with qtbot.waitSignal(worker.finished, timeout=TIMEOUT_MS):
        with qtbot.waitSignal(worker.returned, timeout=TIMEOUT_MS) as done:
            start_worker(worker)
    assert [r.path.name for r in done.args[0]] == ["demo_dancer1.bvh", "demo_dancer2.bvh"]
    assert progress[-1] == 1.0 and progress == sorted(progress)


def test_a_bug_in_a_worker_is_reported_and_still_finishes(qtbot, tmp_path, monkeypatch):
    # superqt swallows a RuntimeError from the work (no errored, no finished): wrapped, it is not.
    def broken(*args, **kwargs):
        raise RuntimeError("boom")
        yield

    monkeypatch.setattr("app.workers.convert_steps", broken)
    worker = conversion_worker(open_recording(DEMO_TAKE), tmp_path, name="demo", options={})
    with qtbot.waitSignal(worker.finished, timeout=TIMEOUT_MS):
        with qtbot.waitSignal(worker.errored, timeout=TIMEOUT_MS) as errored:
            start_worker(worker)
    from app.workers import error_line
    assert error_line(errored.args[0], "demo") == "demo: failed: RuntimeError: boom"


def test_shutdown_stops_everything_and_keeps_the_take(qtbot, controller, settings):
    controller.open_source("demo")
    record_for(qtbot, controller, 10)
    source = controller.source
    controller.shutdown()
    assert not source.running and not controller.is_recording
    assert pool_idle()
    assert open_take(controller.take_path).frames == controller.recording_frames >= 10
    # Not converted: it will be at the next start.
    assert settings.pending_conversions == [str(controller.take_path)]
    controller.shutdown()


def test_shutdown_during_a_conversion_cancels_and_waits_for_it(qtbot, controller, settings):
    controller.open_source("demo")
    record_for(qtbot, controller, 10)
    controller.stop_recording()
    assert controller.is_converting
    controller.shutdown()
    assert pool_idle() and not controller.is_converting
    assert controller.take_path.is_file()
    assert settings.pending_conversions == [str(controller.take_path)]


def test_the_next_start_converts_what_the_last_session_left(qtbot, settings, tmp_path):
    first = CaptureController(settings, output_dir=tmp_path / "takes")
    first.open_source("demo")
    record_for(qtbot, first, 10)
    take = first.take_path
    first.shutdown()
    assert not bvh_files_of(take)
    second = CaptureController(settings, output_dir=tmp_path / "takes")
    try:
        with qtbot.waitSignal(second.conversion_finished, timeout=TIMEOUT_MS) as done:
            with qtbot.waitSignal(second.notice, timeout=1000) as notice:
                assert second.resume_pending_conversions() == [take]
        assert take.name in notice.args[0] and "last session" in notice.args[0]
        assert done.args[0] == take and len(done.args[1]) == 2
        qtbot.waitUntil(lambda: settings.pending_conversions == [], timeout=2000)
        assert second.resume_pending_conversions() == []
    finally:
        second.shutdown()


def test_a_missing_takes_folder_is_created_with_its_parents(qtbot, settings, tmp_path):
    folder = tmp_path / "new" / "deep" / "takes"
    c = CaptureController(settings, output_dir=folder)
    try:
        assert c.takes_dir == folder and not folder.exists()
        with qtbot.waitSignal(c.notice, timeout=1000) as notice:
            assert c.ensure_takes_dir() is True
        assert folder.is_dir() and str(folder) in notice.args[0]
        assert c.ensure_takes_dir() is False
        other = tmp_path / "chosen" / "later"
        with qtbot.waitSignal(c.takes_dir_changed, timeout=1000):
            c.set_takes_dir(other)
        assert c.takes_dir == other and other.is_dir() and settings.output_dir == other
    finally:
        c.shutdown()


def test_elapsed_and_frames_come_from_one_place(qtbot, controller):
    controller.open_source("demo")
    seen = []
    controller.recording_progress.connect(lambda s, n: seen.append((s, n)))
    record_for(qtbot, controller, 20)
    qtbot.waitUntil(lambda: len(seen) >= 3, timeout=5000)
    controller.stop_recording()
    elapsed_s, frames = seen[-1]
    assert (elapsed_s, frames) == (controller.recording_elapsed_s, controller.recording_frames)
    with open_take(controller.take_path) as take:
        # The elapsed time is the take's duration, first frame to the end of the last.
        assert frames == take.frames and elapsed_s == pytest.approx(take.motion.duration_s)


def test_body_names_go_into_the_take(qtbot, controller):
    controller.open_source("demo")
    controller.set_body_name(1, " Luis ")
    controller.set_body_name(0, "Ana")
    record_for(qtbot, controller, 5)
    controller.stop_recording()
    with open_take(controller.take_path) as take:
        meta = take.motion.meta
    assert meta["body_names"] == ["Ana", "Luis"] and meta["dancer"] == "Ana, Luis"


def test_source_spec_names_what_actually_plays(qtbot, controller, tmp_path):
    controller.open_source("device")  # no Kinect here: the demo plays
    assert controller.source_spec == "demo" and controller.source_label == "Demo (salsa duet)"
    write_take(tmp_path / "other.ktake", demo_with_empty_frames(slice(0, 0)))
    controller.open_source(tmp_path / "other.ktake")
    assert controller.source_label == "other.ktake"
    controller.open_source(tmp_path / "missing.ktake")
    assert controller.source_label == "other.ktake"


def test_take_names_are_slugs_and_never_collide(tmp_path):
    assert slugify("Salsa: Ana & Luis (take 3)") == "salsa-ana-luis-take-3"
    assert slugify("") == slugify("!!!") == "take"
    first = CaptureController._new_take_path(tmp_path, {"title": "x"})
    first.touch()
    second = CaptureController._new_take_path(tmp_path, {"title": "x"})
    assert second != first and second.suffix == ".ktake"


def test_a_kinect_source_is_shown_and_recorded(qtbot, controller, monkeypatch, tmp_path):
    from openni import _nite2 as c_nite

    from kinect.nite import NiteSource
    from tests.test_nite import NEW, SEEN, TRACKING, ScriptedSensor, tracker_frame, user

    # The frames are built from the openni package's structures without NiTE itself.
    monkeypatch.setattr(c_nite, "niteUserTrackerFrameAddRef", lambda tracker, pframe: None)
    sensor = ScriptedSensor()
    monkeypatch.setattr("app.capture.open_device_source",
                        lambda: NiteSource(backend=sensor, reconnect_interval_s=0.01))
    with qtbot.waitSignal(controller.source_changed, timeout=2000):
        controller.open_source("device")
    assert controller.source.joint_set.name == "nite2"
    for i in range(1, 4):
        sensor.frames.put(tracker_frame([user(7, NEW if i == 1 else SEEN, TRACKING)], i))
    qtbot.waitUntil(lambda: controller.latest() is not None, timeout=2000)
    assert controller.dancers_tracked == 1
    controller.start_recording(title="live")
    for i in range(4, 40):
        sensor.frames.put(tracker_frame([user(7, SEEN, TRACKING)], i))
    qtbot.waitUntil(lambda: controller.recording_frames >= 30, timeout=5000)
    path = controller.take_path
    with qtbot.waitSignal(controller.conversion_finished, timeout=30000) as done:
        controller.stop_recording()
    with open_take(path) as take:
        assert take.frames >= 30 and take.joint_set.name == "nite2"
    assert done.args[1] and all(p.exists() for p in done.args[1])


def test_what_the_conversion_filled_reaches_the_user(qtbot, controller, tmp_path):
    demo = open_recording(DEMO_TAKE)
    positions, states = demo.positions_m.copy(), demo.states.copy()
    positions[10:15, 0, 7] = np.nan  # the sensor lost dancer 1's left hand for five frames
    states[10:15, 0, 7] = 0
    take = tmp_path / "gaps.ktake"
    write_take(take, dataclasses.replace(demo, positions_m=positions, states=states))
    notices = []
    controller.notice.connect(notices.append)
    with qtbot.waitSignal(controller.conversion_finished, timeout=TIMEOUT_MS):
        controller.convert_take(take)
    said = [text for text in notices if text.startswith("gaps.ktake: dancer 1: ")]
    assert said and "filled" in said[0], notices  # cleanup's gap filling, or the resampler's


def test_a_take_still_being_written_is_not_converted_yet(qtbot, controller, monkeypatch):
    import threading

    from kinect.recorder import Recorder
    from kinect.take import TakeWriter

    controller.open_source("demo")
    record_for(qtbot, controller, 10)
    disk = threading.Event()  # a disk that stalls until the test lets it go
    append = TakeWriter.append
    monkeypatch.setattr(TakeWriter, "append", lambda self, frame: (disk.wait(), append(self, frame)))
    stop = Recorder.stop
    monkeypatch.setattr(Recorder, "stop", lambda self, timeout=None: stop(self, 0.2))
    qtbot.waitUntil(lambda: controller._recorder._queue.__len__() > 0, timeout=5000)
    with qtbot.waitSignal(controller.error, timeout=5000) as error:
        controller.stop_recording()
    assert "still being written" in error.args[0] and not controller.is_converting
    recorder = controller._last_recorder
    disk.set()
    assert recorder.finished.wait(10)
    with open_take(controller.take_path) as take:
        take.verify()


def test_takes_of_one_title_are_numbered_and_checksummed_as_recorded(qtbot, controller):
    """Take 1, take 2 of one title; each take's SHA-256 in its journal when it ends,
    and the BVH files converted from it beside it, as the library's fixity."""
    from kinect.library import Library, journal
    from kinect.library.fixity import sha256_file

    controller.open_source("demo")
    wait_for_frames(qtbot, controller)
    takes = []
    for _ in range(2):
        record_for(qtbot, controller, 5, title="Jota")
        with qtbot.waitSignal(controller.conversion_finished, timeout=TIMEOUT_MS):
            controller.stop_recording()
        takes.append(controller.take_path)
        with Library(controller.takes_dir) as library:  # as the library pane keeps it current
            library.refresh()
    numbers = []
    for take in takes:
        with open_take(take) as t:
            numbers.append(t.motion.meta["take_number"])
            assert t.motion.meta["recorded_by"]
        files = journal.read(take).files
        assert files[take.name].sha256 == sha256_file(take)[0]
        assert {f.kind for f in files.values()} == {"take", "bvh"}
    assert numbers == [1, 2]


# -- video beside the take (issue 12) ----------------------------------------------------------

def record_images(qtbot, controller, kinds, frames=45):
    """Record ``frames`` frames of the demo played as a live sensor with ``kinds`` images;
    returns the take once its conversion is done."""
    from tests.image_sources import SyntheticImageSource

    controller.play_source(SyntheticImageSource(open_recording(DEMO_TAKE), kinds=kinds,
                                                loop=True), label="synthetic sensor")
    wait_for_frames(qtbot, controller)
    record_for(qtbot, controller, frames, title="with video")
    with qtbot.waitSignal(controller.conversion_finished, timeout=TIMEOUT_MS) as done:
        controller.stop_recording()
    return done.args[0]


def test_a_take_of_a_sensor_with_colour_has_its_colour_video_beside_it(qtbot, controller):
    from kinect.images import COLOR, DEPTH
    from kinect.library import journal
    from kinect.library.fixity import sha256_file
    from kinect.video import VideoReader, video_path, video_paths

    take = record_images(qtbot, controller, (DEPTH, COLOR))
    assert set(video_paths(take)) == {COLOR}  # colour when there is colour, not both
    video = video_path(take, COLOR)
    kinds, written, dropped = controller.video_counts[0]
    with open_take(take) as t:
        times_s = np.asarray(t.motion.times_s)
        assert t.frames == controller.recording_frames  # every skeleton frame
    with VideoReader(video) as reader:
        assert kinds == COLOR and len(reader) == written and written >= 40
        # Each video frame is one of the take's instants (to the video's 1 µs tick): one
        # clock for both.
        nearest = np.abs(reader.times_s[:, None] - times_s[None, :]).min(axis=1)
        assert nearest.max() <= reader.tick_s
        assert reader.camera is not None
    assert controller.frames_dropped == 0 and dropped == 0
    videos = [r for r in journal.read(take).files.values() if r.kind == "video"]
    assert [(Path(r.path).name, r.sha256) for r in videos] == [(video.name, sha256_file(video)[0])]


def test_a_depth_video_keeps_the_depth_recorded_with_each_skeleton_frame(qtbot, controller):
    from kinect.images import DEPTH
    from kinect.video import VideoReader, video_path
    from tests.image_sources import render_depth

    take = record_images(qtbot, controller, (DEPTH,), frames=20)
    with open_take(take) as t:
        motion = t.motion
    with VideoReader(video_path(take, DEPTH)) as reader:
        for k in (0, len(reader) // 2, len(reader) - 1):
            image = reader.frame(k)
            i = int(np.flatnonzero(np.isclose(motion.times_s, image.time_s, atol=1e-3))[0])
            depth, _ = render_depth(motion.positions_m[i], motion.states[i])
            assert np.array_equal(image.pixels, depth)  # lossless, and the same instant


def test_a_video_that_cannot_be_written_is_a_notice_and_the_take_goes_on(qtbot, controller,
                                                                      monkeypatch):
    import errno

    from kinect.images import COLOR
    from kinect.video import video_paths

    def disk_full(path):
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    monkeypatch.setattr("kinect.video._open_file", disk_full)
    notices = []
    controller.notice.connect(notices.append)
    take = record_images(qtbot, controller, (COLOR,))
    assert not video_paths(take)
    assert any("No space left on device" in n and "the take goes on" in n for n in notices)
    with open_take(take) as t:
        t.verify()
        assert t.frames == controller.recording_frames >= 45


def test_a_sources_without_images_records_no_video(qtbot, controller):
    from kinect.video import video_paths

    controller.open_source("demo")
    wait_for_frames(qtbot, controller)
    record_for(qtbot, controller, 10)
    with qtbot.waitSignal(controller.conversion_finished, timeout=TIMEOUT_MS) as done:
        controller.stop_recording()
    assert controller.video_counts == [] and not video_paths(done.args[0])


def test_the_videos_move_with_the_take_on_rename_and_delete(qtbot, controller):
    from app.takes import rename_take, take_files
    from kinect.images import COLOR
    from kinect.library import journal, journal_path
    from kinect.video import video_path

    take = record_images(qtbot, controller, (COLOR,), frames=15)
    video = video_path(take, COLOR)
    assert video in take_files(take) and journal_path(take) == take_files(take)[-1]
    new = rename_take(take, "renamed")
    assert not video.exists() and video_path(new, COLOR).is_file()
    assert video_path(new, COLOR) in take_files(new)
    # The journal follows: the video's checksum now names the renamed file.
    assert "renamed.color.mp4" in {Path(p).name for p in journal.read(new).files}


def test_the_reference_webcam_is_recorded_beside_the_take(qtbot, settings, tmp_path):
    # No webcam here: FFmpeg's test pattern goes through the same capture path.
    from kinect.images import WEBCAM
    from kinect.video import VideoReader, video_paths
    from kinect.webcam import WebcamSource

    opened = []

    def test_pattern(device, **kwargs):
        opened.append(device)
        return WebcamSource("testsrc2=size=160x120:rate=30", format="lavfi", **kwargs)

    settings.reference_camera = "/dev/video0"
    c = CaptureController(settings, output_dir=tmp_path / "takes", open_webcam=test_pattern)
    try:
        changes = []
        c.reference_changed.connect(changes.append)
        c.open_source("demo")
        assert opened == ["/dev/video0"] and c.reference_source is not None
        assert c.reference_source.skeleton_source is c.source  # on the skeleton's clock
        wait_for_frames(qtbot, c)
        record_for(qtbot, c, 45)
        qtbot.waitUntil(lambda: c.video_counts and c.video_counts[0][1] >= 20, timeout=10000)
        with qtbot.waitSignal(c.conversion_finished, timeout=TIMEOUT_MS) as done:
            c.stop_recording()
        take = done.args[0]
        assert set(video_paths(take)) == {WEBCAM}
        with open_take(take) as t:
            first_s, last_s = t.motion.times_s[0], t.motion.times_s[-1]
        with VideoReader(video_paths(take)[WEBCAM]) as reader:
            assert len(reader) >= 20
            # Webcam frames carry skeleton times: within the take, give or take a frame.
            assert first_s - 0.2 <= reader.times_s[0] and reader.times_s[-1] <= last_s + 0.2
        settings.reference_camera = ""
        assert c.reference_source is None and changes[-1] is None
    finally:
        c.shutdown()


def test_a_reference_webcam_that_will_not_open_is_one_error_and_the_session_goes_on(
        qtbot, settings, tmp_path):
    settings.reference_camera = "/dev/video9"
    c = CaptureController(settings, output_dir=tmp_path / "takes")
    try:
        errors = []
        c.error.connect(errors.append)
        c.open_source("demo")
        assert c.reference_source is None and c.source.running
        assert errors == ["Reference camera: no camera at /dev/video9"]
    finally:
        c.shutdown()

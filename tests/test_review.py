"""The review pane: playback on a fake clock, keys, banner, who is who, the plot, BVH export."""

from __future__ import annotations

import dataclasses
import threading

import numpy as np
import pytest

pytest.importorskip("PySide6")
pytest.importorskip("pyqtgraph")

import shiboken6  # noqa: E402
from PySide6 import QtCore, QtGui, QtWidgets  # noqa: E402

import app.workers  # noqa: E402
from app.palette import body_hex, body_rgb  # noqa: E402
from app.review import SHORTCUTS, SPEEDS, ExportDialog, ReviewPane, step_icon  # noqa: E402
from app.settings import Settings  # noqa: E402
from app.text import format_clock  # noqa: E402
from convert.bvh import BVH_UNITS, read_bvh  # noqa: E402
from kinect.recordings import open_recording  # noqa: E402
from resources import DEMO_TAKE  # noqa: E402

OPTIONS = dict(method="exact", profile="motionbuilder", units="cm", fps=30.0, rotation_order="ZXY")
NAMES = ["demo_salsa_dancer1.bvh", "demo_salsa_dancer2.bvh"]


class FakeClock:
    """Monotonic seconds that move only when the test says so."""

    def __init__(self):
        self.now_s = 500.0

    def __call__(self) -> float:
        return self.now_s

    def advance(self, seconds: float) -> None:
        self.now_s += seconds


@pytest.fixture(scope="module")
def demo():
    return open_recording(DEMO_TAKE)


@pytest.fixture
def settings(tmp_path):
    qsettings = QtCore.QSettings(str(tmp_path / "settings.ini"), QtCore.QSettings.Format.IniFormat)
    s = Settings(qsettings)
    s.output_dir = str(tmp_path)
    return s


@pytest.fixture
def clock():
    return FakeClock()


@pytest.fixture
def pane(qtbot, settings, demo, clock):
    pane = ReviewPane(settings, clock=clock)
    qtbot.addWidget(pane)
    pane.set_motion(demo, path=DEMO_TAKE)
    yield pane
    pane.shutdown()


@pytest.fixture
def boxes(monkeypatch):
    """QMessageBox's static dialogs recorded instead of blocking the test."""
    shown = []
    for kind in ("information", "warning", "critical"):
        monkeypatch.setattr(QtWidgets.QMessageBox, kind,
                            lambda parent, title, text, *a, _kind=kind, **k: shown.append((_kind, text)))
    return shown


def answer_box(button: str, seen: list, tries: int = 500) -> None:
    """Click ``button`` of the next modal message box once it shows, keeping its texts in ``seen``."""
    def poll(left=tries):
        box = QtWidgets.QApplication.activeModalWidget()
        if isinstance(box, QtWidgets.QMessageBox):
            seen.append(f"{box.text()} {box.informativeText()}")
            for b in box.buttons():
                if b.text().replace("&", "") == button:
                    b.click()
                    return
            raise AssertionError(f"no {button!r} among {[b.text() for b in box.buttons()]}")
        if left:
            QtCore.QTimer.singleShot(10, lambda: poll(left - 1))
    QtCore.QTimer.singleShot(0, poll)


def visible_progress_dialogs() -> list:
    return [w for w in QtWidgets.QApplication.topLevelWidgets()
            if isinstance(w, QtWidgets.QProgressDialog) and w.isVisible()]


def times_rel(motion):
    return motion.times_s - motion.times_s[0]


def frame_at(motion, t_s: float) -> int:
    return int(np.searchsorted(times_rel(motion), t_s, side="right")) - 1


# -- playback -------------------------------------------------------------------------------

def test_set_motion_shows_the_take_paused_at_its_start(pane, demo):
    assert pane.motion is demo and pane.current_frame == 0 and not pane.is_playing
    assert pane.slider.maximum() == demo.n_frames - 1
    assert pane.time_label.text() == f"00:00.0 / {format_clock(demo.duration_s)} (frame 1/{demo.n_frames})"
    assert pane.joint_box.count() == len(demo.joint_set)
    assert pane.body_box.count() == 2 and not pane.body_box.isHidden()
    assert [pane.speed_box.itemData(i) for i in range(pane.speed_box.count())] == list(SPEEDS)


def test_play_at_double_speed_follows_the_clock(pane, demo, clock):
    pane.set_speed(2.0)
    frames = []
    pane.frame_changed.connect(frames.append)
    pane.play()
    assert pane.is_playing and pane._timer.isActive()
    for _ in range(30):
        clock.advance(1 / 30)
        pane._tick()
    # 1 s of the clock at 2x is 2 s of the take, whatever the ticks did.
    assert pane.current_frame == frame_at(demo, 2.0)
    assert frames == sorted(frames) and len(frames) >= 30 and frames[-1] == pane.current_frame
    assert pane.marker.value() == pytest.approx(times_rel(demo)[pane.current_frame])

    # Paused: the clock goes on, nothing moves, the timer is off.
    pane.pause()
    at = pane.current_frame
    frames.clear()
    clock.advance(5.0)
    pane._tick()
    assert frames == [] and pane.current_frame == at and not pane._timer.isActive()

    # Resumed: from where it paused, not from where the clock went.
    pane.play()
    clock.advance(0.5)
    pane._tick()
    assert pane.current_frame == frame_at(demo, times_rel(demo)[at] + 1.0)


def test_the_timer_drives_playback(qtbot, pane, demo, clock):
    pane.play()
    clock.advance(3.0)  # the real timer's next tick sees it
    qtbot.waitUntil(lambda: pane.current_frame == frame_at(demo, 3.0), timeout=5000)
    pane.pause()


def test_step_and_seek_emit_the_new_frame(qtbot, pane, demo):
    with qtbot.waitSignal(pane.frame_changed, timeout=1000) as signal:
        pane.seek(100)
    assert signal.args == [100] and pane.slider.value() == 100
    pane.step(1)
    assert pane.current_frame == 101
    pane.step(-5)
    assert pane.current_frame == 96
    pane.seek(-10)
    assert pane.current_frame == 0
    pane.seek(10 ** 6)
    assert pane.current_frame == demo.n_frames - 1
    assert pane.time_label.text().endswith(f"(frame {demo.n_frames}/{demo.n_frames})")
    pane.play()  # from the end: starts over
    assert pane.current_frame == 0 and pane.is_playing
    pane.step(3)  # stepping pauses
    assert not pane.is_playing and pane.current_frame == 3 and not pane._timer.isActive()
    pane.slider.setValue(250)  # as a user dragging it
    assert pane.current_frame == 250


def test_playback_stops_at_the_end_or_loops(pane, demo, clock):
    last = demo.n_frames - 1
    pane.seek(last - 20)
    pane.play()
    clock.advance(demo.duration_s)
    pane._tick()
    assert not pane.is_playing and pane.current_frame == last and not pane._timer.isActive()

    pane.set_loop(True)
    assert pane.loop_box.isChecked()
    pane.seek(last - 20)
    pane.play()
    start_s = times_rel(demo)[last - 20]
    clock.advance(demo.duration_s - start_s + 0.5)  # past the end by half a second
    pane._tick()
    assert pane.is_playing and pane.current_frame == frame_at(demo, 0.5)
    pane.pause()


def test_the_plot_marker_follows_and_seeks(pane, demo, clock):
    pane.seek(300)
    assert pane.marker.value() == pytest.approx(times_rel(demo)[300])

    # Dragging the marker seeks to the frame at its time.
    pane.marker.setValue(5.0)
    pane.marker.sigDragged.emit(pane.marker)
    assert pane.current_frame == frame_at(demo, 5.0)

    # The curves are the selected joint of the selected dancer.
    pane.body_box.setCurrentIndex(1)
    pane.joint_box.setCurrentText("HandRight")
    _, y = pane.curves["y"].getData()
    joint = demo.joint_set.index("HandRight")
    np.testing.assert_allclose(y, demo.positions_m[:, 1, joint, 1], equal_nan=True)


# -- keys and controls (point 16) -----------------------------------------------------------

def test_shortcuts_table_lists_every_playback_key(pane):
    keys = " ".join(k for k, _ in SHORTCUTS)
    for key in ("Space", "Left", "Right", "Home", "End", "J", "K", "L", "[", "]"):
        assert key in keys.split(" ") or key in keys, key
    # The table and the actions are the same list.
    assert len(pane.playback_actions) == len(SHORTCUTS)
    for (keys_text, what), action in zip(SHORTCUTS, pane.playback_actions):
        assert action.text() == what
        assert [s.toString() for s in action.shortcuts()] == keys_text.split(" or ")
        assert action.shortcutContext() == QtCore.Qt.ShortcutContext.WidgetWithChildrenShortcut
        assert action in pane.actions()


def test_playback_keys_work_in_the_pane_and_not_in_a_text_field(qtbot, settings, demo, clock):
    window = QtWidgets.QWidget()
    qtbot.addWidget(window)
    pane = ReviewPane(settings, clock=clock)
    title = QtWidgets.QLineEdit()
    layout = QtWidgets.QVBoxLayout(window)
    layout.addWidget(title)
    layout.addWidget(pane)
    window.show()
    qtbot.waitExposed(window)
    window.activateWindow()
    qtbot.waitUntil(lambda: QtWidgets.QApplication.activeWindow() is window, timeout=5000)
    pane.set_motion(demo, path=DEMO_TAKE)
    # Opening a recording puts the focus in the pane.
    qtbot.waitUntil(pane.hasFocus, timeout=5000)
    try:
        target = pane.slider  # a control inside the pane counts too
        target.setFocus()
        qtbot.keyClick(target, QtCore.Qt.Key.Key_Space)
        assert pane.is_playing
        qtbot.keyClick(target, QtCore.Qt.Key.Key_K)
        assert not pane.is_playing
        qtbot.keyClick(target, QtCore.Qt.Key.Key_End)
        assert pane.current_frame == demo.n_frames - 1
        qtbot.keyClick(target, QtCore.Qt.Key.Key_Home)
        assert pane.current_frame == 0
        qtbot.keyClick(target, QtCore.Qt.Key.Key_Right)
        qtbot.keyClick(target, QtCore.Qt.Key.Key_Right)
        assert pane.current_frame == 2
        qtbot.keyClick(target, QtCore.Qt.Key.Key_Left)
        assert pane.current_frame == 1
        qtbot.keyClick(target, QtCore.Qt.Key.Key_L)
        assert pane.speed == 1.5
        qtbot.keyClick(target, QtCore.Qt.Key.Key_BracketRight)
        assert pane.speed == 2.0 and pane.speed_box.currentData() == 2.0
        qtbot.keyClick(target, QtCore.Qt.Key.Key_J)
        qtbot.keyClick(target, QtCore.Qt.Key.Key_BracketLeft)
        assert pane.speed == 1.0
        for _ in range(10):
            qtbot.keyClick(target, QtCore.Qt.Key.Key_J)
        assert pane.speed == SPEEDS[0]

        # Typing in a text field elsewhere types.
        title.setFocus()
        qtbot.waitUntil(title.hasFocus, timeout=5000)
        qtbot.keyClicks(title, "L K")
        qtbot.keyClick(title, QtCore.Qt.Key.Key_Home)
        assert title.text() == "L K" and title.cursorPosition() == 0
        assert pane.speed == SPEEDS[0] and not pane.is_playing and pane.current_frame == 1
    finally:
        pane.shutdown()


def _alpha(icon: QtGui.QIcon, size: int) -> np.ndarray:
    """The icon's alpha channel (rows, columns) 0-255."""
    image = icon.pixmap(size, size).toImage().convertToFormat(QtGui.QImage.Format.Format_ARGB32)
    pixels = np.frombuffer(image.constBits(), np.uint8).reshape(size, image.bytesPerLine() // 4, 4)
    return pixels[:, :size, 3].astype(int)


def test_step_buttons_show_a_bar_and_a_triangle(pane):
    size = 32
    forward = _alpha(step_icon(True, QtGui.QColor("black"), size), size)
    back = _alpha(step_icon(False, QtGui.QColor("black"), size), size)
    # Forward: a bar on the right, the whole height of the icon's body.
    assert (forward[8:24, int(0.82 * size)] > 200).all()
    # And a triangle: tall at its base, narrowing to a tip at the middle, apart from the bar.
    assert (forward[9:23, int(0.3 * size)] > 200).all()
    column = forward[:, int(0.55 * size)]
    assert column[16] > 200 and column[8] == 0 and column[24] == 0
    assert (forward[:, int(0.72 * size)] == 0).all()
    # Back is its mirror image (up to antialiasing).
    assert np.abs(back - forward[:, ::-1]).max() <= 8
    # The pane's buttons use these, not the seek icons.
    seek = pane.style().standardIcon(QtWidgets.QStyle.StandardPixmap.SP_MediaSeekForward)
    assert np.abs(_alpha(pane.forward_button.icon(), size) - _alpha(seek, size)).max() > 200
    assert (_alpha(pane.back_button.icon(), size)[8:24, int(0.18 * size)] > 200).all()


def test_the_trajectory_key_sits_outside_the_plot(pane):
    assert pane.plot.getPlotItem().legend is None
    text = pane.axis_key.text()
    for axis, color in (("x", (235, 87, 87)), ("y", (111, 207, 151)), ("z", (86, 156, 240))):
        assert f"rgb{color}'>━ {axis}<" in text
    assert pane.axis_key.isVisibleTo(pane)


def test_the_plot_reads_metres(pane):
    axis = pane.plot.getAxis("left")
    assert axis.labelText == "position" and axis.labelUnits == "m" and not axis.autoSIPrefix


# -- banner (point 8) ------------------------------------------------------------------------

def test_the_banner_names_the_file_under_review(pane, demo):
    assert pane.banner_text == f"Reviewing {DEMO_TAKE.name} (2 dancers, {format_clock(demo.duration_s)})"
    assert pane.banner.toolTip() == str(DEMO_TAKE.resolve())
    assert "background" in pane.banner.styleSheet()
    assert pane.banner.isVisibleTo(pane)
    one = dataclasses.replace(demo, positions_m=demo.positions_m[:, :1], states=demo.states[:, :1],
                              body_ids=demo.body_ids[:, :1])
    pane.set_motion(one, path="/tmp/solo.ktake")
    assert pane.banner_text.startswith("Reviewing solo.ktake (1 dancer, ")
    pane.set_motion(None)
    assert "Reviewing" not in pane.banner_text


# -- who is who (point 12) -------------------------------------------------------------------

def test_the_dancer_selector_and_plot_title_name_and_colour_each_dancer(pane, demo):
    named = dataclasses.replace(demo, meta={**demo.meta, "body_names": ["Ana", ""]})
    pane.set_motion(named, path=DEMO_TAKE)
    assert [pane.body_box.itemText(i) for i in range(pane.body_box.count())] == ["Ana", "Dancer 2"]
    for i in range(2):
        slot = pane.body_box.itemData(i)
        swatch = pane.body_box.itemIcon(i).pixmap(12, 12).toImage()
        assert swatch.pixelColor(6, 6).getRgb()[:3] == body_rgb(slot)
    pane.joint_box.setCurrentText("Head")
    assert "Ana" in pane.plot.getPlotItem().titleLabel.text and body_hex(0) in pane.plot.getPlotItem().titleLabel.text
    pane.body_box.setCurrentIndex(1)
    title = pane.plot.getPlotItem().titleLabel.text
    assert "Dancer 2" in title and body_hex(1) in title and "Head" in title


# -- units of a BVH (point 14) ---------------------------------------------------------------

def test_units_selector_only_for_bvh_files(qtbot, pane, demo):
    assert not pane.units_box.isVisibleTo(pane)
    as_bvh = dataclasses.replace(demo, meta={**demo.meta, "format": "bvh", "bvh_units": "cm"})
    pane.set_motion(as_bvh, path="/tmp/walk.bvh")
    assert pane.units_box.isVisibleTo(pane) and pane.units_label.isVisibleTo(pane)
    items = [pane.units_box.itemData(i) for i in range(pane.units_box.count())]
    assert items == [None, *BVH_UNITS]
    assert pane.units_box.currentText() == "auto (cm)"
    other = items[-1]
    with qtbot.waitSignal(pane.units_changed, timeout=1000) as changed:
        pane.units_box.activated.emit(items.index(other))
    assert changed.args == [other]
    # Opened again in those units: the selector shows them, and auto no longer names a guess.
    pane.set_motion(dataclasses.replace(as_bvh, meta={**as_bvh.meta, "bvh_units": other}),
                    path="/tmp/walk.bvh", bvh_units=other)
    assert pane.units_box.currentData() == other and pane.units_box.itemText(0) == "auto"
    pane.set_motion(demo, path=DEMO_TAKE)
    assert not pane.units_box.isVisibleTo(pane)


def test_a_real_bvh_file_is_reviewed_with_its_units_selector(qtbot, pane, data_dir):
    path = data_dir / "cmu-bvh-subject131" / "131_01.bvh"
    motion = open_recording(path)
    pane.set_motion(motion, path=path)
    assert pane.banner_text.startswith("Reviewing 131_01.bvh (1 dancer, ")
    assert pane.banner.toolTip() == str(path.resolve())
    assert pane.body_box.isHidden() and pane.joint_box.count() == len(motion.joint_set)
    assert pane.units_box.isVisibleTo(pane) and pane.units_box.currentIndex() == 0
    assert pane.units_box.currentText() == f"auto ({motion.meta['bvh_units']})"
    # Read in its guessed units, the plot's metres are a person's: the highest joint
    # stays under 2.5 m from the lowest (read as metres, CMU's units made 25 m of it).
    heights = []
    for joint in range(pane.joint_box.count()):
        pane.joint_box.setCurrentIndex(joint)
        heights.append(pane.curves["y"].getData()[1])
    heights = np.array(heights)
    assert 1.0 < np.nanmax(heights) - np.nanmin(heights) < 2.5
    assert pane.plot.getAxis("left").labelUnits == "m"
    # Opened in metres by choice; then back to the guess: None, as open_recording takes it.
    pane.set_motion(open_recording(path, bvh_units="m"), path=path, bvh_units="m")
    assert pane.units_box.currentData() == "m" and pane.units_box.itemText(0) == "auto"
    with qtbot.waitSignal(pane.units_changed, timeout=1000) as changed:
        pane.units_box.activated.emit(0)
    assert changed.args == [None]


# -- export (point 1) ------------------------------------------------------------------------

def test_export_dialog_defaults_come_from_the_settings(qtbot, settings, tmp_path):
    settings.units = "m"
    settings.rotation_order = "XYZ"
    dialog = ExportDialog(settings)
    qtbot.addWidget(dialog)
    assert dialog.options() == settings.conversion_options()
    assert dialog.folder() == tmp_path


def test_export_offers_the_sessions_takes_folder(qtbot, settings, demo, tmp_path, monkeypatch):
    takes = tmp_path / "session takes"
    pane = ReviewPane(settings, takes_dir=lambda: takes)
    qtbot.addWidget(pane)
    pane.set_motion(demo, path=DEMO_TAKE)
    offered = []

    def exec_(dialog):
        offered.append(dialog.folder())
        return QtWidgets.QDialog.DialogCode.Rejected
    monkeypatch.setattr(ExportDialog, "exec", exec_)
    pane.export_bvh()
    assert offered == [takes] and not pane.exporting


def test_export_writes_bvh_files(qtbot, pane, boxes, tmp_path):
    # The pane's own signals come from the UI thread once the worker is done,
    # so waiting on them cannot miss a worker that finishes early.
    with qtbot.waitSignal(pane.exported, timeout=60000) as done:
        assert pane.start_export(tmp_path, OPTIONS)
        assert pane.exporting and not pane.export_button.isEnabled()
        assert pane._progress is not None and pane._progress.isVisible()
    paths = done.args[0]
    assert [p.name for p in paths] == NAMES
    assert all(p.read_text().startswith("HIERARCHY") for p in paths)
    assert boxes[-1][0] == "information" and NAMES[1] in boxes[-1][1]
    assert "Created" not in boxes[-1][1]
    qtbot.waitUntil(lambda: not pane.exporting, timeout=5000)
    assert pane.export_button.isEnabled() and not visible_progress_dialogs()


@pytest.fixture
def old_files(tmp_path):
    paths = [tmp_path / name for name in NAMES]
    for path in paths:
        path.write_text("old\n")
    return paths


def test_export_over_existing_files_asks_and_cancel_does_nothing(qtbot, pane, boxes, old_files,
                                                                 tmp_path):
    seen = []
    answer_box("Cancel", seen)
    assert not pane.start_export(tmp_path, OPTIONS)
    assert len(seen) == 1
    assert all(name in seen[0] for name in NAMES) and "demo_salsa-2_dancer1.bvh" in seen[0]
    assert "--force" not in seen[0]
    assert [p.read_text() for p in old_files] == ["old\n", "old\n"]
    assert sorted(p.name for p in tmp_path.glob("*.bvh")) == NAMES
    assert not pane.exporting and pane.export_button.isEnabled() and not visible_progress_dialogs()
    assert boxes == []
    pane.step(1)  # still usable
    assert pane.current_frame == 1


def test_export_replace_replaces(qtbot, pane, boxes, old_files, tmp_path):
    seen = []
    answer_box("Replace", seen)
    with qtbot.waitSignal(pane.exported, timeout=60000) as done:
        assert pane.start_export(tmp_path, OPTIONS)
    assert [p.name for p in done.args[0]] == NAMES
    assert all(p.read_text().startswith("HIERARCHY") for p in old_files)
    assert sorted(p.name for p in tmp_path.glob("*.bvh")) == NAMES
    qtbot.waitUntil(lambda: not pane.exporting, timeout=5000)


def test_export_keep_both_writes_the_next_free_names(qtbot, pane, boxes, old_files, tmp_path):
    seen = []
    answer_box("Keep both", seen)
    with qtbot.waitSignal(pane.exported, timeout=60000) as done:
        assert pane.start_export(tmp_path, OPTIONS)
    new = ["demo_salsa-2_dancer1.bvh", "demo_salsa-2_dancer2.bvh"]
    assert [p.name for p in done.args[0]] == new
    assert all(name in seen[0] for name in new)
    assert [p.read_text() for p in old_files] == ["old\n", "old\n"]
    assert all((tmp_path / name).read_text().startswith("HIERARCHY") for name in new)
    qtbot.waitUntil(lambda: not pane.exporting, timeout=5000)


def test_export_creates_a_missing_folder(qtbot, pane, boxes, tmp_path):
    missing = tmp_path / "new" / "takes"
    with qtbot.waitSignal(pane.exported, timeout=60000) as done:
        assert pane.start_export(missing, OPTIONS)
    assert [p.parent for p in done.args[0]] == [missing, missing]
    assert all(p.is_file() for p in done.args[0])
    assert boxes[-1][0] == "information" and f"Created the folder {missing}. Wrote " in boxes[-1][1]
    qtbot.waitUntil(lambda: not pane.exporting, timeout=5000)


def test_export_into_a_file_says_so(pane, boxes, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert not pane.start_export(blocker / "sub", OPTIONS)
    assert len(boxes) == 1 and boxes[0][0] == "warning" and str(blocker / "sub") in boxes[0][1]
    assert "\n" not in boxes[0][1]
    assert not pane.exporting and pane.export_button.isEnabled()


def _dismiss_real_box_and_check_the_progress_dialog_is_gone(qtbot, pane, start) -> list:
    """Start a failing export with the real (nested-loop) warning box; OK it; the
    progress dialog must be deleted, never to come back."""
    seen = []
    answer_box("OK", seen)
    with qtbot.waitSignal(pane.export_failed, timeout=60000) as failed:
        assert start()
        progress = pane._progress
    qtbot.waitUntil(lambda: len(seen) == 1 and not pane.exporting, timeout=10000)
    qtbot.waitUntil(lambda: not shiboken6.isValid(progress), timeout=10000)
    assert not visible_progress_dialogs()
    assert pane.export_button.isEnabled()
    assert seen[0].startswith(failed.args[0])
    assert "\n" not in failed.args[0]
    return failed.args


def test_a_failing_export_closes_its_progress_dialog(qtbot, pane, tmp_path):
    bad = dict(OPTIONS, fps=-1.0)  # refused by the pipeline on the worker
    (message,) = _dismiss_real_box_and_check_the_progress_dialog_is_gone(
        qtbot, pane, lambda: pane.start_export(tmp_path, bad))
    assert "frame rate" in message
    assert not list(tmp_path.glob("*.bvh"))
    # And the pane can export again.
    with qtbot.waitSignal(pane.exported, timeout=60000):
        answer_box("OK", [])
        assert pane.start_export(tmp_path, OPTIONS)
    qtbot.waitUntil(lambda: not pane.exporting, timeout=5000)


def test_a_crashing_export_closes_its_progress_dialog(qtbot, pane, tmp_path, monkeypatch):
    def broken(*args, **kwargs):
        raise RuntimeError("a bug in the pipeline")
        yield  # a generator, as convert_steps is
    monkeypatch.setattr(app.workers, "convert_steps", broken)
    (message,) = _dismiss_real_box_and_check_the_progress_dialog_is_gone(
        qtbot, pane, lambda: pane.start_export(tmp_path, OPTIONS))
    assert "a bug in the pipeline" in message


def test_export_can_be_cancelled(qtbot, pane, boxes, tmp_path, monkeypatch):
    # The worker waits after its first step until the test has pressed Cancel.
    pressed = threading.Event()
    real = app.workers.convert_steps

    def gated(*args, **kwargs):
        steps = real(*args, **kwargs)
        yield next(steps)
        pressed.wait(30)
        return (yield from steps)
    monkeypatch.setattr(app.workers, "convert_steps", gated)
    assert pane.start_export(tmp_path, OPTIONS)
    progress = pane._progress
    progress.findChild(QtWidgets.QPushButton).click()
    pressed.set()
    qtbot.waitUntil(lambda: not pane.exporting, timeout=30000)
    assert not list(tmp_path.glob("*.bvh"))
    assert boxes == [] and pane.export_button.isEnabled()
    qtbot.waitUntil(lambda: not shiboken6.isValid(progress), timeout=10000)
    assert not visible_progress_dialogs()


def test_shutdown_stops_an_export(qtbot, pane, boxes, tmp_path):
    assert pane.start_export(tmp_path, OPTIONS)
    pane.shutdown()
    assert not pane.exporting and not visible_progress_dialogs()
    # Stopped between steps: whatever was written is whole, and nothing else is left.
    for path in tmp_path.glob("*.bvh"):
        read_bvh(path)
    assert {p.name for p in tmp_path.iterdir()} <= {"settings.ini", *NAMES}
    assert not [b for b in boxes if b[0] == "warning"]



# -- the video beside a take (issue 12) --------------------------------------------------------

@pytest.fixture(scope="module")
def take_with_depth(tmp_path_factory, demo):
    """The demo's first 5 s as a take with its (lossless) depth video beside it."""
    from tests.image_sources import take_with_video

    n = 150
    short = dataclasses.replace(
        demo, positions_m=demo.positions_m[:n], states=demo.states[:n], times_s=demo.times_s[:n],
        body_ids=demo.body_ids[:n], orientations_abs=None, orientations_hier=None,
        floor_planes=None, gravity=None,
        frame_values={k: v[:n] for k, v in demo.frame_values.items()})
    path = tmp_path_factory.mktemp("video") / "duet.ktake"
    return take_with_video(path, short), short


def shown_depth_is_frames(pane, motion, index):
    """The video view shows the depth recorded with skeleton frame ``index``."""
    from tests.image_sources import render_depth

    image = pane.video_view.image
    assert image is not None, pane.video_view.message
    assert abs(image.time_s - motion.times_s[index]) <= 0.5e-3  # Matroska's 1 ms tick
    depth, _ = render_depth(motion.positions_m[index], motion.states[index])
    assert np.array_equal(image.pixels, depth)


def test_the_video_shows_the_frame_recorded_with_the_skeleton_frame_shown(pane, take_with_depth,
                                                                         clock):
    path, motion = take_with_depth
    pane.set_motion(motion, path=path)
    assert pane.video_kinds == ("depth",) and pane.video_kind == "depth"
    shown_depth_is_frames(pane, motion, 0)
    # A scrub, steps both ways, the end.
    for move in (lambda: pane.seek(97), pane.step_forward, pane.step_back, pane.step_back,
                 pane.last_frame, pane.first_frame):
        move()
        shown_depth_is_frames(pane, motion, pane.current_frame)
    # Playing at double speed on the pane's clock: the video follows the same clock.
    pane.set_speed(2.0)
    pane.seek(10)
    pane.play()
    for _ in range(12):
        clock.advance(0.1)
        pane._tick()
        shown_depth_is_frames(pane, motion, pane.current_frame)
    assert pane.current_frame == frame_at(motion, times_rel(motion)[10] + 2.4)
    pane.pause()


def test_the_skeleton_is_drawn_on_the_video_through_its_stored_camera(pane, take_with_depth):
    from app.image_view import overlay_on
    from tests.image_sources import KINECT_DEPTH_CAMERA

    path, motion = take_with_depth
    pane.set_motion(motion, path=path)
    pane.seek(40)
    expected = overlay_on(KINECT_DEPTH_CAMERA, motion.joint_set.parents, motion.positions_m[40],
                          motion.states[40])
    np.testing.assert_allclose(pane.video_view.overlay.joints_uv, expected.joints_uv, atol=1e-3)
    assert len(expected.joints_uv) > 20


def test_a_recording_without_video_says_so(pane, demo):
    from app.review import NO_VIDEO_MESSAGE

    pane.set_motion(demo, path=DEMO_TAKE)
    assert pane.video_kinds == () and not pane.video_box.isVisible()
    assert pane.video_view.image is None and pane.video_view.message == NO_VIDEO_MESSAGE


def test_an_unreadable_video_is_one_line_and_the_review_goes_on(pane, take_with_depth, tmp_path):
    import shutil

    from kinect.video import video_path

    path, motion = take_with_depth
    copy = tmp_path / "copy.ktake"
    shutil.copy(path, copy)
    video_path(copy, "depth").write_bytes(b"not a video at all")
    pane.set_motion(motion, path=copy)
    assert pane.video_kinds == ()
    assert "copy.depth.mkv" in pane.video_view.message
    pane.seek(30)
    assert pane.current_frame == 30

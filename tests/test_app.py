"""The main window as a user drives it: the edges a dancer or an archivist hits (issue 9).

Every test drives the real window on Xvfb: the demo replays as the sensor,
keys go through the window so that shortcuts see them, and dialogs are
answered the way a user answers them (a button clicked in the real box).
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("PySide6")

from PySide6 import QtCore, QtWidgets  # noqa: E402

from app.capture import bvh_files_of  # noqa: E402
from app.gui import start_session  # noqa: E402
from app.library import BVH  # noqa: E402
from app.text import format_clock  # noqa: E402
from kinect.take import open_take, write_take  # noqa: E402

TIMEOUT_MS = 60000


@pytest.fixture
def umask_022():
    previous = os.umask(0o022)
    yield
    os.umask(previous)


@pytest.fixture
def session(qtbot, gl_required, settings, tmp_path):
    """Starts sessions as ``dancecap --output DIR`` does; closes them at the end."""
    windows = []

    def start(output=None, source="demo"):
        win = start_session(source, output if output is not None else tmp_path / "takes",
                            settings=settings)
        # Closed by this fixture, not by qtbot: a close with a conversion under way asks first.
        qtbot.waitExposed(win)
        windows.append(win)
        return win

    yield start
    for win in windows:
        win.close_now()  # a test that left a take recording or converting: no question
        win.deleteLater()


@pytest.fixture
def window(session):
    return session()


def press(qtbot, win, key, modifier=QtCore.Qt.KeyboardModifier.ControlModifier):
    """A key as a user types it: through the window, so shortcuts see it."""
    from PySide6.QtTest import QTest

    win.raise_()
    win.activateWindow()
    qtbot.waitUntil(lambda: QtWidgets.QApplication.activeWindow() is win, timeout=3000)
    QTest.keyClick(win.windowHandle(), key, modifier)


def answer_next_box(button_text: str, seen: list | None = None, *, kind=QtWidgets.QMessageBox):
    """Click ``button_text`` in the next modal message box (which blocks, as for a user);
    the box's text is appended to ``seen``."""
    def poll():
        box = QtWidgets.QApplication.activeModalWidget()
        if not isinstance(box, kind):
            QtCore.QTimer.singleShot(20, poll)
            return
        if seen is not None:
            seen.append(box.text())
        for button in box.buttons():
            if button.text().replace("&", "") == button_text:
                button.click()
                return
        raise AssertionError(f"no button {button_text!r} in {[b.text() for b in box.buttons()]}")
    QtCore.QTimer.singleShot(0, poll)


def visible_progress_dialogs() -> list:
    return [w for w in QtWidgets.QApplication.topLevelWidgets()
            if isinstance(w, QtWidgets.QProgressDialog) and w.isVisible()]


def record(qtbot, win, frames=45):
    qtbot.waitUntil(lambda: win.controller.latest() is not None, timeout=5000)
    press(qtbot, win, QtCore.Qt.Key.Key_R)
    qtbot.waitUntil(lambda: win.controller.is_recording, timeout=5000)
    qtbot.waitUntil(lambda: win.controller.recording_frames >= frames, timeout=10000)


def mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


# -- the flow -------------------------------------------------------------------------------

def test_the_demo_dances_within_seconds(qtbot, window):
    qtbot.waitUntil(lambda: window.controller.measured_fps > 20, timeout=5000)
    qtbot.waitUntil(lambda: "raw" in window.live_view.layer_names(), timeout=2000)
    assert window.controller.dancers_tracked == 2
    assert "fps" in window.status_labels["fps"].text()
    image = window.live_view.grabFramebuffer()
    assert not image.isNull() and image.width() > 100


def test_ctrl_r_records_a_take_and_bvh_files_with_plain_file_modes(qtbot, umask_022, window,
                                                                 settings):
    # Point 2: every file written gets the mode a plain open() gives (0644 under umask 022).
    window.record_panel.setFocus()
    record(qtbot, window)
    assert window.live_view.capture_state == "recording"
    with qtbot.waitSignal(window.controller.conversion_finished, timeout=TIMEOUT_MS) as done:
        press(qtbot, window, QtCore.Qt.Key.Key_R)
    take_path, bvh_paths = done.args
    assert window.live_view.capture_state == "idle"
    with open_take(take_path) as take:
        assert take.frames >= 45 and take.dropped_bytes == 0
        take.verify()
        meta = take.motion.meta
    # Point 10: the take's own start time, not the demo's null; the demo's credits kept apart.
    assert meta.get("start_time") and meta["start_time"][:4].isdigit()
    assert "CMU" not in str(meta.get("notes", "")) and "CMU" not in str(meta.get("title", ""))
    assert len(bvh_paths) == 2 and bvh_files_of(take_path) == sorted(bvh_paths)
    for path in [take_path, *bvh_paths, Path(settings.qsettings.fileName())]:
        assert mode(path) == 0o644, path


def test_review_a_recorded_take_names_it_and_ctrl_r_goes_back_to_live(qtbot, window, tmp_path):
    from convert.pipeline import convert_to_bvh_files
    from resources import DEMO_TAKE

    demo = open_take(DEMO_TAKE).motion
    take = tmp_path / "duet.ktake"
    write_take(take, demo)
    convert_to_bvh_files(demo, tmp_path, name="duet")
    assert window.open_for_review(take)
    assert window.review.isVisible() and window.last_error is None
    # Point 8: the file is named in the banner and the status bar.
    assert "Reviewing duet.ktake" in window.review.banner_text
    assert "2 dancers" in window.review.banner_text
    assert "Reviewing duet.ktake" in window.status_labels["source"].text()
    window.review.seek(100)
    # The BVH was made from the cleaned (levelled) motion: once cleanup has run the preview
    # measures it against that, in one frame with the raw joints.
    qtbot.waitUntil(lambda: "cleaned" in window.preview.raw_view.layer_names(), timeout=TIMEOUT_MS)
    errors = window.preview.errors_m[np.isfinite(window.preview.errors_m)]
    assert errors.size and np.mean(errors) < 0.03
    # Ctrl+R while reviewing: back to live first, then the live source records.
    press(qtbot, window, QtCore.Qt.Key.Key_R)
    assert window.reviewing is None and not window.review.isVisible()
    assert window.controller.is_recording
    assert window.status_labels["source"].text().startswith("Source: Demo")
    window.controller.stop_recording()


def test_unreadable_file_gives_a_one_line_error_and_keeps_the_recording(qtbot, window, tmp_path):
    qtbot.waitUntil(lambda: window.controller.latest() is not None, timeout=5000)
    window.controller.start_recording(title="kept")
    qtbot.waitUntil(lambda: window.controller.recording_frames >= 10, timeout=5000)
    bad = tmp_path / "broken.csv"
    bad.write_text("1 2 3\nnot numbers at all\n")
    assert not window.open_for_review(bad)
    assert window.last_error is not None and "broken.csv" in window.last_error
    assert "\n" not in window.last_error
    window.controller.open_source(bad)
    assert window.controller.is_recording
    frames_before = window.controller.recording_frames
    qtbot.waitUntil(lambda: window.controller.recording_frames > frames_before + 10, timeout=5000)
    path = window.controller.take_path
    with qtbot.waitSignal(window.controller.conversion_finished, timeout=TIMEOUT_MS):
        window.controller.stop_recording()
    with open_take(path) as take:
        assert take.frames >= frames_before + 10 and take.motion.meta["title"] == "kept"


def test_ctrl_q_quits_and_stops_the_capture(qtbot, window):
    qtbot.waitUntil(lambda: window.controller.latest() is not None, timeout=5000)
    source = window.controller.source
    press(qtbot, window, QtCore.Qt.Key.Key_Q)
    qtbot.waitUntil(lambda: not window.isVisible(), timeout=3000)
    assert not source.running


# -- point 1: export over existing files -------------------------------------------------------------

@pytest.fixture
def reviewed_take(window, tmp_path):
    """The demo as a take with its BVH files beside it, open for review."""
    from convert.pipeline import convert_to_bvh_files
    from resources import DEMO_TAKE

    demo = open_take(DEMO_TAKE).motion
    folder = tmp_path / "takes"
    folder.mkdir(exist_ok=True)
    take = folder / "duet.ktake"
    write_take(take, demo)
    convert_to_bvh_files(demo, folder, name="duet")
    assert window.open_for_review(take)
    return take


def test_export_over_existing_files_asks_and_cancel_leaves_the_app_usable(qtbot, window,
                                                                        reviewed_take):
    before = {p: p.stat().st_mtime_ns for p in bvh_files_of(reviewed_take)}
    seen = []
    answer_next_box("Cancel", seen)
    assert not window.review.start_export(reviewed_take.parent, window.settings.conversion_options())
    assert "duet_dancer1.bvh" in seen[0] and "already exist" in seen[0]
    assert "--force" not in seen[0]
    assert {p: p.stat().st_mtime_ns for p in bvh_files_of(reviewed_take)} == before
    assert visible_progress_dialogs() == []
    # The app still answers: Escape goes back to live, Ctrl+Q quits.
    press(qtbot, window, QtCore.Qt.Key.Key_Escape, QtCore.Qt.KeyboardModifier.NoModifier)
    assert window.reviewing is None
    press(qtbot, window, QtCore.Qt.Key.Key_Q)
    qtbot.waitUntil(lambda: not window.isVisible(), timeout=3000)


def test_export_keep_both_writes_new_names_and_closes_its_progress(qtbot, umask_022, window,
                                                                 reviewed_take):
    answer_next_box("Keep both")
    with qtbot.waitSignal(window.review.exported, timeout=TIMEOUT_MS) as exported:
        assert window.review.start_export(reviewed_take.parent,
                                          window.settings.conversion_options())
        answer_next_box("OK")  # the "Wrote ..." box after the export
    assert [p.name for p in exported.args[0]] == ["duet-2_dancer1.bvh", "duet-2_dancer2.bvh"]
    assert all(mode(p) == 0o644 for p in exported.args[0])
    assert len(bvh_files_of(reviewed_take)) == 2
    qtbot.waitUntil(lambda: visible_progress_dialogs() == [], timeout=5000)


def test_a_failed_export_always_closes_its_progress_dialog(qtbot, window, reviewed_take, tmp_path):
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("a file where the folder should go")
    seen = []
    answer_next_box("OK", seen)
    window.review.start_export(blocker / "sub", window.settings.conversion_options())
    qtbot.waitUntil(lambda: bool(seen), timeout=TIMEOUT_MS)
    assert "not-a-folder" in seen[0] and "\n" not in seen[0]
    qtbot.waitUntil(lambda: visible_progress_dialogs() == [], timeout=5000)
    # Nothing left behind that a later nested event loop could show again.
    qtbot.wait(200)
    assert visible_progress_dialogs() == []
    assert window.review.export_button.isEnabled()


# -- points 4 and 5: the takes folder ---------------------------------------------------------------

def test_a_missing_output_folder_is_created_and_the_status_bar_says_so(qtbot, session, tmp_path):
    folder = tmp_path / "new" / "deep" / "takes"
    win = session(folder)
    assert folder.is_dir()
    assert f"Created the takes folder {folder}" in win.statusBar().currentMessage()


def test_the_cli_opens_the_app_on_a_missing_output_folder(monkeypatch, tmp_path):
    import app.cli

    opened = []
    monkeypatch.setattr("app.gui.run_app", lambda source, output: opened.append(output) or 0)
    assert app.cli.main(["--output", str(tmp_path / "missing")]) == 0
    assert opened == [tmp_path / "missing"]


def test_every_dialog_starts_in_the_sessions_takes_folder(qtbot, window, monkeypatch, tmp_path):
    folder = window.controller.takes_dir
    asked = []

    def fake_open(parent, title, directory, *args):
        asked.append(directory)
        return "", ""

    monkeypatch.setattr(QtWidgets.QFileDialog, "getOpenFileName", fake_open)
    window._open_dialog()
    replay = window.source_box.findData("choose")
    window.source_box.setCurrentIndex(replay)
    window._source_chosen(replay)
    assert asked == [str(folder), str(folder)]
    # Settings shows the same folder, and choosing another one takes effect.
    from app.settings import SettingsDialog

    shown = []
    chosen = tmp_path / "chosen" / "folder"

    def fake_exec(dialog):
        shown.append(dialog.output_dir.text())
        dialog.output_dir.setText(str(chosen))
        dialog.accept()
        return QtWidgets.QDialog.DialogCode.Accepted

    monkeypatch.setattr(SettingsDialog, "exec", fake_exec)
    window._settings_dialog()
    assert shown == [str(folder)]
    assert window.controller.takes_dir == chosen and chosen.is_dir()
    assert str(chosen) in window.record_panel.folder_label.text()
    from app.review import ExportDialog
    export = ExportDialog(window.settings, window, folder=window.controller.takes_dir)
    assert export.folder() == chosen


# -- point 6: quitting while recording or converting ------------------------------------------------

def test_quit_while_recording_asks_and_cancel_keeps_recording(qtbot, window):
    record(qtbot, window, frames=10)
    seen = []
    answer_next_box("Cancel", seen)
    window.close()
    assert window.isVisible() and window.controller.is_recording
    assert "being recorded" in seen[0]
    window.controller.stop_recording()


def test_quit_later_keeps_the_take_and_the_next_start_converts_it(qtbot, session, settings):
    win = session()
    record(qtbot, win, frames=10)
    take = win.controller.take_path
    answer_next_box("Quit; convert at next start")
    win.close()
    qtbot.waitUntil(lambda: not win.isVisible(), timeout=5000)
    assert take.is_file() and not bvh_files_of(take)
    assert settings.pending_conversions == [str(take)]
    # The next start converts it in the background; the takes list showed it unconverted.
    again = session()
    qtbot.waitUntil(lambda: len(bvh_files_of(take)) == 2, timeout=TIMEOUT_MS)
    qtbot.waitUntil(lambda: settings.pending_conversions == [], timeout=5000)
    qtbot.waitUntil(lambda: again.library_pane.cell(take, BVH) == "2 files", timeout=5000)


def test_quit_now_converts_then_closes(qtbot, window):
    record(qtbot, window, frames=10)
    take = window.controller.take_path
    answer_next_box("Convert now, then quit")
    window.close()
    qtbot.waitUntil(lambda: not window.isVisible(), timeout=TIMEOUT_MS)
    assert len(bvh_files_of(take)) == 2
    assert window.settings.pending_conversions == []


# -- point 7: the Source box names what plays --------------------------------------------------------

def test_the_source_box_always_names_what_plays(qtbot, session, monkeypatch, tmp_path, settings):
    from resources import DEMO_TAKE

    win = session()
    assert win.source_box.currentText() == "Demo (salsa duet)"
    # Cancelling "Replay a file…" leaves the demo named.
    monkeypatch.setattr(QtWidgets.QFileDialog, "getOpenFileName", lambda *a: ("", ""))
    choose = win.source_box.findData("choose")
    win.source_box.setCurrentIndex(choose)
    win._source_chosen(choose)
    assert win.source_box.currentText() == "Demo (salsa duet)"
    # A Kinect that fails: the demo plays, and the box says so.
    device = win.source_box.findData("device")
    win.source_box.setCurrentIndex(device)
    win._source_chosen(device)
    assert win.controller.source_spec == "demo"
    assert win.source_box.currentText() == "Demo (salsa duet)"
    assert "Kinect not ready" in (win.last_error or "")
    # A file, then a restart that restores it: the box names the file.
    copy = tmp_path / "salsa copy.ktake"
    copy.write_bytes(Path(DEMO_TAKE).read_bytes())
    monkeypatch.setattr(QtWidgets.QFileDialog, "getOpenFileName", lambda *a: (str(copy), ""))
    win._source_chosen(choose)
    assert win.source_box.currentText() == "File: salsa copy.ktake"
    assert "salsa copy.ktake" in win.status_labels["source"].text()
    win.close()
    again = session(source=None)  # the last source, as a plain start does
    assert again.controller.source_spec == str(copy)
    assert again.source_box.currentText() == "File: salsa copy.ktake"


# -- point 9: recovered takes and truncated BVH files -----------------------------------------------

def test_a_recovered_take_says_so_once(qtbot, window, tmp_path):
    from resources import DEMO_TAKE

    cut = tmp_path / "cut.ktake"
    data = Path(DEMO_TAKE).read_bytes()
    cut.write_bytes(data[:len(data) - 288])
    assert window.open_for_review(cut)
    first = window.notices[-1]
    assert "cut.ktake" in first and "incomplete bytes" in first
    boxes = [w for w in QtWidgets.QApplication.topLevelWidgets()
             if isinstance(w, QtWidgets.QMessageBox) and w.isVisible() and w.text() == first]
    assert len(boxes) == 1
    window.back_to_live()
    assert window.open_for_review(cut)
    again = [w for w in QtWidgets.QApplication.topLevelWidgets()
             if isinstance(w, QtWidgets.QMessageBox) and w.isVisible() and w.text() == first]
    assert len(again) == 1  # shown once per take, not each time it opens


def test_a_truncated_bvh_opens_its_complete_frames_with_a_warning(qtbot, window, tmp_path,
                                                                 data_dir):
    source = sorted((data_dir / "cmu-bvh-subject131").glob("*.bvh"))[0]
    text = source.read_bytes()
    cut = tmp_path / "cut.bvh"
    cut.write_bytes(text[:int(len(text) * 0.6)])
    assert window.open_for_review(cut)
    assert window.review.motion.n_frames > 0
    assert any("cut.bvh" in text and "loaded the complete ones" in text for text in window.notices)


# -- point 11: one source of truth for the recording's figures ---------------------------------------

def test_panel_and_status_bar_show_the_same_elapsed_time_and_frames(qtbot, window):
    record(qtbot, window, frames=30)
    with qtbot.waitSignal(window.controller.recording_progress, timeout=2000) as progress:
        pass
    elapsed_s, frames = progress.args
    text = f"{format_clock(elapsed_s)}, {frames} frames"
    assert text in window.status_labels["recording"].text()
    assert window.record_panel.elapsed_label.text() == format_clock(elapsed_s)
    assert window.record_panel.frames_label.text() == f"{frames} frames"
    window.controller.stop_recording()


# -- points 12-16: who is who, state, framing, layout, keys ---------------------------------------------

def test_dancer_names_reach_every_view(qtbot, window):
    window.record_panel.name_edits[0].setText("Ana")
    assert window.live_view.body_names[:1] == ("Ana",)
    qtbot.waitUntil(lambda: window.preview.table.rowCount() > 0, timeout=5000)
    qtbot.waitUntil(lambda: any(window.preview.table.item(r, 0).text() == "Ana"
                                for r in range(window.preview.table.rowCount())), timeout=5000)


def test_auto_start_shows_its_state_on_the_view(qtbot, window, settings):
    settings.auto_start = True
    qtbot.waitUntil(lambda: window.controller.auto_state.value == "waiting", timeout=3000)
    assert window.record_panel.auto_label.isVisible()
    settings.countdown_s = 3
    press(qtbot, window, QtCore.Qt.Key.Key_R)
    assert window.live_view.capture_state == "countdown"
    press(qtbot, window, QtCore.Qt.Key.Key_R)  # Cancel countdown
    assert window.live_view.capture_state != "countdown"


def test_at_the_minimum_size_the_3d_view_keeps_priority(qtbot, window):
    window.resize(*window.minimumSize().toTuple())
    qtbot.waitUntil(lambda: window.width() <= window.minimumWidth() + 1, timeout=3000)
    QtWidgets.QApplication.processEvents()
    assert window.live_view.width() >= 300 and window.live_view.height() >= 300
    assert window.record_dock.width() <= window.live_view.width()
    assert window.library_dock.height() <= 0.25 * window.height()


def test_help_lists_the_keyboard_shortcuts(qtbot, window):
    from app.review import SHORTCUTS

    dialog = window.show_shortcuts()
    table = dialog.findChild(QtWidgets.QTableWidget)
    keys = [table.item(r, 0).text() for r in range(table.rowCount())]
    assert "Ctrl+R" in keys and "Ctrl+Q" in keys
    for review_keys, _ in SHORTCUTS:
        assert "Review: " + review_keys in keys
    dialog.close()


def test_a_bvh_under_review_is_read_in_its_units_and_can_be_overridden(qtbot, window, data_dir):
    source = sorted((data_dir / "cmu-bvh-subject131").glob("*.bvh"))[0]
    assert window.open_for_review(source)
    p = window.review.motion.positions_m
    height_m = np.nanmax(p[..., 1]) - np.nanmin(p[..., 1])
    assert 1.0 < height_m < 2.5  # a person, not a 20 m giant
    with qtbot.waitSignal(window.review.units_changed, timeout=1000):
        index = window.review.units_box.findData("m")
        window.review.units_box.setCurrentIndex(index)
        window.review.units_box.activated.emit(index)  # as a user's choice does
    assert window.reviewing == source
    p = window.review.motion.positions_m
    assert np.nanmax(p[..., 1]) - np.nanmin(p[..., 1]) > 10  # read as metres, as asked


def test_file_menu_opens_the_takes_folder(qtbot, window, monkeypatch):
    from PySide6 import QtGui

    opened = []
    monkeypatch.setattr(QtGui.QDesktopServices, "openUrl",
                        lambda url: opened.append(url.toLocalFile()) or True)
    file_menu = window.menuBar().actions()[0].menu()
    action = next(a for a in file_menu.actions() if a.text().replace("&", "") == "Open takes folder")
    action.trigger()
    assert opened == [str(window.controller.takes_dir)]
    # No file manager on this machine: a one-line message, not silence.
    monkeypatch.setattr(QtGui.QDesktopServices, "openUrl", lambda url: False)
    action.trigger()
    assert "no file manager" in window.last_error and str(window.controller.takes_dir) in window.last_error


def test_review_with_cleanup_shows_the_cleaned_layer_and_marks_the_repairs(qtbot, window, tmp_path,
                                                                         monkeypatch):
    from convert import cleanup
    from convert.cleanup import StepReport
    from resources import DEMO_TAKE

    def nudge(track):  # a stand-in step: moves every joint 1 cm and repairs frame 30
        moved = track.positions_m + [0.01, 0.0, 0.0]
        return track.replace(positions_m=moved), StepReport("nudge", "1 glitch replaced",
                                                            marks=((30, "glitch"),))

    monkeypatch.setattr(cleanup, "default_steps", lambda **_: (nudge,))
    window.settings.clean = True
    take = tmp_path / "duet.ktake"
    write_take(take, open_take(DEMO_TAKE).motion)
    assert window.open_for_review(take)
    qtbot.waitUntil(lambda: bool(window.review.marks_shown), timeout=TIMEOUT_MS)
    marks = window.review.marks_shown
    assert len(marks) == 2 and all("glitch repaired" in tip for _, tip in marks)  # one per dancer
    assert "1 glitch replaced" in window.review.cleanup_label.text()
    assert "cleaned" in window.preview.raw_view.layer_names()
    window.back_to_live()
    assert "cleaned" not in window.preview.raw_view.layer_names()


def test_the_live_view_is_smoothed_for_display_only(qtbot, window, settings):
    drawn = []
    original = window.live_view.set_layer

    def spy(name, parents, positions_m, *args, **kwargs):
        drawn.append(np.array(positions_m, dtype=np.float64))
        return original(name, parents, positions_m, *args, **kwargs)

    window.live_view.set_layer = spy
    settings.live_filter = True
    record(qtbot, window, frames=20)
    qtbot.waitUntil(lambda: len(drawn) >= 20, timeout=5000)
    # The capture thread goes on: the frame painted is pinned so that it is the one compared.
    pinned = window.controller.latest()
    raw_frame = pinned[0]
    window.controller.latest = lambda: pinned
    # The filter lags a moving dancer a little: what is drawn is not the raw frame.
    window._last_serial = -1
    window._paint_latest()
    assert not np.allclose(drawn[-1], raw_frame.positions_m, equal_nan=True)
    assert "cleaned" in window.preview.raw_view.layer_names()
    take = window.controller.take_path
    window.controller.stop_recording()
    with open_take(take) as t:  # the take keeps the raw frames
        recorded = t.motion
    from resources import DEMO_TAKE
    demo = open_take(DEMO_TAKE).motion
    # Each recorded frame is exactly one of the demo's, not a smoothed one.
    for recorded_frame in recorded.positions_m[:5]:
        assert any(np.array_equal(recorded_frame, frame, equal_nan=True) for frame in demo.positions_m)
    settings.live_filter = False
    window._last_serial = -1
    window._paint_latest()
    np.testing.assert_array_equal(drawn[-1], raw_frame.positions_m)
    del window.controller.latest


# -- issue 11: the Library pane in the window --------------------------------------------------------

def test_a_take_under_review_names_its_dancers_from_the_library(qtbot, window, reviewed_take):
    """Names edited in the library (the journal, not the take) reach the review and the
    preview, at once for the take under review."""
    from kinect.library import Library

    take = reviewed_take
    pane = window.library_pane
    qtbot.waitUntil(lambda: pane.model.row_of(take) is not None, timeout=TIMEOUT_MS)
    before = take.read_bytes()
    assert pane.save_details(take, {"dancers.1.name": "Ana", "dancers.2.name": "Luis"}) is None
    assert window.review.body_box.itemText(0) == "Ana"  # the review under way follows
    assert window.review.motion.meta["body_names"][:2] == ["Ana", "Luis"]
    assert window.live_view.body_names[:2] == ("Ana", "Luis")
    window.back_to_live()
    assert window.open_for_review(take)  # and a new review reads them from the journal
    assert [window.review.body_box.itemText(k) for k in range(2)] == ["Ana", "Luis"]
    qtbot.waitUntil(lambda: window.preview.table.rowCount() > 0, timeout=TIMEOUT_MS)
    assert take.read_bytes() == before
    assert Library(take.parent).entry(take).metadata["dancers"][0]["name"] == "Ana"


def test_the_library_menu_and_dock(qtbot, window):
    menus = {a.text().replace("&", ""): a.menu() for a in window.menuBar().actions()}
    labels = [a.text() for a in menus["Library"].actions() if a.text()]
    assert labels == ["Find", "Details…", "Export…", "Verify files", "Refresh the catalogue"]
    assert window.library_dock.windowTitle() == "Library"
    press(qtbot, window, QtCore.Qt.Key.Key_F)
    assert window.library_pane.search.hasFocus()


# -- issue 12: the sensor's own image, video beside the take, synced review ----------------------

def test_the_demo_says_it_has_no_camera_image_instead_of_black(qtbot, window):
    from app.image_view import NO_IMAGE_MESSAGE

    qtbot.waitUntil(lambda: window.controller.latest() is not None, timeout=5000)
    assert window.image_stack.isVisible() and window.image_stack.currentWidget() is window.image_view
    assert window.image_view.canvas.message == NO_IMAGE_MESSAGE
    assert window.image_view.canvas.image is None


def test_an_oni_file_chosen_as_the_source_shows_its_depth(qtbot, window, monkeypatch, tmp_path):
    from tests.oni_child import openni_available, record_dummy_oni

    why = openni_available()
    if why:
        pytest.skip(why)
    path = tmp_path / "studio.oni"
    record_dummy_oni(path, frames=20)
    filters = []

    def choose(parent, title, folder, filter_text):
        filters.append(filter_text)
        return str(path), ""

    monkeypatch.setattr(QtWidgets.QFileDialog, "getOpenFileName", choose)
    window._source_chosen(window.source_box.findData("choose"))
    assert "*.oni" in filters[0]
    assert window.source_box.currentText() == "File: studio.oni" and window.last_error is None
    qtbot.waitUntil(lambda: window.image_view.canvas.image is not None, timeout=20000)
    assert window.image_view.canvas.image.kind == "depth"
    assert window.image_view.kinds == ("depth",)


def test_the_view_menu_hides_the_image_and_the_setting_keeps_it(qtbot, window, settings):
    window.image_action.setChecked(False)
    assert not window.image_stack.isVisible() and settings.image_view is False
    window.image_action.setChecked(True)
    assert window.image_stack.isVisible() and settings.image_view is True


def test_a_take_of_a_sensor_with_images_has_its_video_and_the_review_shows_it_in_step(
        qtbot, window):
    from kinect.images import DEPTH
    from kinect.video import VideoReader, video_path
    from resources import DEMO_TAKE
    from tests.image_sources import SyntheticImageSource, render_depth

    demo = open_take(DEMO_TAKE).motion
    window.controller.play_source(SyntheticImageSource(demo, kinds=(DEPTH,), loop=True),
                                  label="synthetic sensor")
    # Live: the depth with both dancers' skeletons on it.
    qtbot.waitUntil(lambda: window.image_view.canvas.image is not None
                    and set(window.image_view.canvas.overlay.bone_slots.tolist()) == {0, 1},
                    timeout=10000)
    record(qtbot, window, frames=60)
    qtbot.waitUntil(lambda: "depth video" in window.status_labels["video"].text(), timeout=5000)
    assert window.status_labels["video"].text().endswith(", 0 dropped")
    with qtbot.waitSignal(window.controller.conversion_finished, timeout=TIMEOUT_MS) as done:
        press(qtbot, window, QtCore.Qt.Key.Key_R)
    take = done.args[0]
    video = video_path(take, DEPTH)
    with open_take(take) as t:
        motion = t.motion
        assert t.frames == window.controller.recording_frames  # every skeleton frame
    with VideoReader(video) as reader:
        # A busy machine may drop a few images (never a skeleton frame): counted.
        _, written, dropped = window.controller.video_counts[0]
        assert len(reader) == written >= 55 and written + dropped >= t.frames - 2
        video_times_s = reader.times_s.copy()
    assert window.open_for_review(take)
    assert window.image_stack.currentWidget() is window.review.video_view
    for k in (motion.n_frames // 2, 5, motion.n_frames - 1):
        window.review.slider.setValue(k)  # a scrub, as the user drags it
        assert window.review.current_frame == k
        shown = window.review.video_view.image
        # The video frame recorded with skeleton frame k (or, if that one was dropped,
        # the one before it), with the depth drawn for that very frame.
        recorded = video_times_s[video_times_s <= motion.times_s[k] + 0.5e-3][-1]
        assert shown is not None and abs(shown.time_s - recorded) <= 0.5e-3
        j = int(np.argmin(np.abs(motion.times_s - shown.time_s)))
        depth, _ = render_depth(motion.positions_m[j], motion.states[j])
        assert np.array_equal(shown.pixels, depth)
    window.back_to_live()
    assert window.image_stack.currentWidget() is window.image_view

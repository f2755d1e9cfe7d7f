"""The record/stop panel as a user drives it, with the demo replay as the sensor."""

from __future__ import annotations

import pytest

pytest.importorskip("PySide6")
pytest.importorskip("pytestqt")

from PySide6.QtCore import Qt  # noqa: E402
from PySide6.QtGui import QAction, QKeySequence  # noqa: E402
from PySide6.QtWidgets import QVBoxLayout, QWidget  # noqa: E402

from app.capture import CaptureController  # noqa: E402
from app.record_panel import COUNTDOWN_STYLE, RECORDING_STYLE, RecordPanel  # noqa: E402
from app.text import format_clock  # noqa: E402
from kinect.take import open_take  # noqa: E402

TIMEOUT_MS = 20000


@pytest.fixture
def controller(qtbot, settings, tmp_path):
    c = CaptureController(settings, output_dir=tmp_path / "takes")
    c.open_source("demo")
    qtbot.waitUntil(lambda: c.latest() is not None, timeout=5000)
    yield c
    c.shutdown()


@pytest.fixture
def panel(qtbot, controller, settings):
    p = RecordPanel(controller, settings)
    qtbot.addWidget(p)
    p.resize(360, 640)
    p.show()
    qtbot.waitExposed(p)
    return p


def test_record_then_stop_writes_the_take_with_its_fields(qtbot, panel, controller):
    qtbot.keyClicks(panel.title_edit, "Basic step")
    qtbot.keyClicks(panel.name_edits[0], "Ana")
    qtbot.keyClicks(panel.dance_edit, "salsa")
    assert "Record" in panel.record_button.text()
    qtbot.mouseClick(panel.record_button, Qt.MouseButton.LeftButton)
    assert controller.is_recording
    assert "Stop" in panel.record_button.text()
    assert panel.record_button.styleSheet() == RECORDING_STYLE and "#c62828" in RECORDING_STYLE
    qtbot.waitUntil(lambda: panel.frames_label.text() not in ("0 frames", ""), timeout=3000)
    qtbot.waitUntil(lambda: panel.elapsed_label.text() >= "00:00.5", timeout=3000)

    with qtbot.waitSignal(controller.conversion_finished, timeout=TIMEOUT_MS) as finished:
        qtbot.mouseClick(panel.record_button, Qt.MouseButton.LeftButton)
        assert "Record" in panel.record_button.text()
    take_path, bvh_paths = finished.args
    # The panel shows the figures of the take as written.
    assert panel.frames_label.text() == f"{controller.recording_frames} frames"
    assert panel.elapsed_label.text() == format_clock(controller.recording_elapsed_s)
    with open_take(take_path) as take:
        meta = take.motion.meta
        assert meta["title"] == "Basic step" and meta["dance"] == "salsa"
        assert meta["body_names"] == ["Ana"] and meta["dancer"] == "Ana"
    assert "basic-step" in take_path.name
    assert panel.conversion_row.isHidden()
    assert len(bvh_paths) == 2


def test_conversion_progress_shows_and_cancel_hides_it(qtbot, panel, controller):
    qtbot.mouseClick(panel.record_button, Qt.MouseButton.LeftButton)
    qtbot.waitUntil(lambda: controller.recording_frames >= 10, timeout=3000)
    with qtbot.waitSignal(controller.conversion_cancelled, timeout=TIMEOUT_MS):
        controller.stop_recording()
        assert panel.conversion_row.isVisible() and "Converting" in panel.progress_label.text()
        qtbot.mouseClick(panel.cancel_button, Qt.MouseButton.LeftButton)
    qtbot.waitUntil(lambda: not controller.is_converting, timeout=2000)
    assert panel.conversion_row.isHidden()
    assert not list(controller.takes_dir.glob("*.bvh"))


def test_the_countdown_shows_the_seconds_left(qtbot, panel, controller, settings):
    settings.countdown_s = 2
    controller.toggle_recording()
    assert panel.countdown_label.isVisible() and panel.countdown_label.text() == "2"
    assert "Cancel" in panel.record_button.text()
    assert panel.record_button.styleSheet() == COUNTDOWN_STYLE != RECORDING_STYLE
    qtbot.waitUntil(lambda: panel.countdown_label.text() == "1", timeout=5000)
    qtbot.waitUntil(lambda: controller.is_recording, timeout=5000)
    assert not panel.countdown_label.isVisible() and "Stop" in panel.record_button.text()
    controller.stop_recording()


def test_ctrl_r_toggles_recording_from_a_text_field(qtbot, controller, settings):
    # Wired as the main window does: an application-wide shortcut on the controller's toggle.
    window = QWidget()
    qtbot.addWidget(window)
    panel = RecordPanel(controller, settings)
    QVBoxLayout(window).addWidget(panel)
    action = QAction("Record", window)
    action.setShortcut(QKeySequence("Ctrl+R"))
    action.setShortcutContext(Qt.ShortcutContext.ApplicationShortcut)
    action.triggered.connect(controller.toggle_recording)
    window.addAction(action)
    window.show()
    qtbot.waitExposed(window)
    window.activateWindow()
    panel.title_edit.setFocus()
    qtbot.waitUntil(lambda: panel.title_edit.hasFocus(), timeout=2000)
    qtbot.keyClick(panel.title_edit, Qt.Key.Key_R, Qt.KeyboardModifier.ControlModifier)
    assert controller.is_recording
    assert panel.title_edit.text() == ""
    qtbot.waitUntil(lambda: controller.recording_frames > 0, timeout=3000)
    qtbot.keyClick(panel.title_edit, Qt.Key.Key_R, Qt.KeyboardModifier.ControlModifier)
    assert not controller.is_recording
    with qtbot.waitSignal(controller.conversion_finished, timeout=TIMEOUT_MS):
        pass


def test_auto_checkboxes_are_bound_to_the_settings(qtbot, panel, settings):
    assert not panel.auto_start_box.isChecked() and not panel.auto_stop_box.isChecked()
    panel.auto_start_box.setChecked(True)
    assert settings.auto_start is True
    panel.auto_stop_spin.setValue(4.0)
    assert settings.auto_stop_s == 0.0
    panel.auto_stop_box.setChecked(True)
    assert settings.auto_stop_s == 4.0
    panel.auto_stop_spin.setValue(6.5)
    assert settings.auto_stop_s == 6.5
    settings.auto_start = False
    settings.auto_stop_s = 0.0
    assert not panel.auto_start_box.isChecked() and not panel.auto_stop_box.isChecked()
    settings.auto_stop_s = 3.0
    assert panel.auto_stop_box.isChecked() and panel.auto_stop_spin.value() == 3.0


def test_auto_start_shows_waiting_then_armed(qtbot, panel, controller, settings):
    # The demo has dancers in view: ticking auto-start must show that it waits for the
    # floor to clear (it did nothing visible before).
    panel.auto_start_box.setChecked(True)
    qtbot.waitUntil(lambda: panel.auto_label.isVisible(), timeout=2000)
    assert "waiting until nobody is in view" in panel.auto_label.text()
    assert not controller.is_recording
    panel.auto_start_box.setChecked(False)
    assert panel.auto_label.isHidden()


def test_a_name_field_for_each_body_slot_in_its_colour(panel, controller):
    assert len(panel.name_edits) == 2
    panel.name_edits[1].setText("Luis")
    assert controller.body_names == ["", "Luis"]
    labels = [panel._fields.labelForField(edit).text() for edit in panel.name_edits]
    assert "#e69f00" in labels[0] and "#56b4e9" in labels[1]


def test_the_panel_shows_the_session_takes_folder(qtbot, panel, controller, tmp_path):
    assert str(controller.takes_dir) in panel.folder_label.text()
    controller.set_takes_dir(tmp_path / "elsewhere")
    assert str(tmp_path / "elsewhere") in panel.folder_label.text()

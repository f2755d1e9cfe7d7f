"""The record/stop panel: a view of the :class:`CaptureController` and the settings.

It subscribes to the controller's signals and reads its state; it never
touches the source or the recorder.  Shortcuts (Ctrl+R) belong to the main
window, which calls the same :meth:`CaptureController.toggle_recording`.

The button reads from across the room: "● Record" (dark), "■ Cancel
countdown" (amber), "■ Stop" (red); the line under it says when auto-start
is armed or waiting for the floor to clear.
"""

from __future__ import annotations

from pathlib import Path

from PySide6.QtCore import Qt
from PySide6.QtGui import QFont
from PySide6.QtWidgets import (QCheckBox, QDoubleSpinBox, QFormLayout, QHBoxLayout, QLabel,
                               QLineEdit, QProgressBar, QPushButton, QSizePolicy, QVBoxLayout,
                               QWidget)

from app.capture import CaptureController
from app.palette import body_hex
from app.settings import MAX_AUTO_STOP_S, Settings
from app.text import format_clock
from kinect.session import AutoState

DEFAULT_AUTO_STOP_S = 5.0
NAMED_SLOTS = 2  # body slots with a name field before the source shows more dancers
_BUTTON = "QPushButton {{ font-size: 20px; font-weight: bold; padding: 14px; {} }}"
IDLE_STYLE = _BUTTON.format("")
ARMED_STYLE = _BUTTON.format("border: 3px solid #e69f00;")
COUNTDOWN_STYLE = _BUTTON.format("background-color: #e69f00; color: black;")
RECORDING_STYLE = _BUTTON.format("background-color: #c62828; color: white;")
AUTO_TEXT = {AutoState.OFF: "",
             AutoState.WAITING_CLEAR: "Auto-start: waiting until nobody is in view, then armed",
             AutoState.ARMED: "Auto-start ARMED: recording starts when a dancer appears"}


class RecordPanel(QWidget):
    """Record/stop button, countdown, take fields, dancer names, auto-start/stop, conversion."""

    def __init__(self, controller: CaptureController, settings: Settings, parent=None):
        super().__init__(parent)
        self.controller = controller
        self.settings = settings

        self.record_button = QPushButton()
        self.record_button.setMinimumHeight(64)
        self.record_button.setToolTip("Start or stop recording (Ctrl+R)")
        self.record_button.clicked.connect(controller.toggle_recording)
        self.auto_label = QLabel()
        self.auto_label.setWordWrap(True)
        self.auto_label.setStyleSheet("color: #e69f00; font-weight: bold;")
        self.countdown_label = QLabel()
        self.countdown_label.setAlignment(Qt.AlignmentFlag.AlignCenter)
        big = QFont(self.countdown_label.font())
        big.setPointSize(36)
        big.setBold(True)
        self.countdown_label.setFont(big)
        self.countdown_label.hide()
        self.elapsed_label = QLabel(format_clock(0.0))
        mono = QFont("monospace")
        mono.setStyleHint(QFont.StyleHint.Monospace)
        mono.setPointSize(14)
        self.elapsed_label.setFont(mono)
        self.frames_label = QLabel("0 frames")

        self.title_edit = QLineEdit()
        self.dance_edit = QLineEdit()
        self.notes_edit = QLineEdit()
        for edit, key, hint in ((self.title_edit, "title", "e.g. Salsa basic, take 3"),
                                (self.dance_edit, "dance", "e.g. salsa"),
                                (self.notes_edit, "notes", "anything worth keeping")):
            edit.setPlaceholderText(hint)
            edit.setText(controller.take_info[key])
            edit.textChanged.connect(lambda text, key=key: controller.set_take_info(**{key: text}))
        self._fields = QFormLayout()
        self._fields.addRow("Title", self.title_edit)
        self._fields.addRow("Dance", self.dance_edit)
        self._fields.addRow("Notes", self.notes_edit)
        self.name_edits: list[QLineEdit] = []
        self._ensure_name_fields(NAMED_SLOTS)

        self.auto_start_box = QCheckBox("Auto-start when a dancer appears")
        self.auto_start_box.toggled.connect(self._auto_start_toggled)
        self.auto_stop_box = QCheckBox("Auto-stop when nobody is in view")
        self.auto_stop_box.toggled.connect(self._auto_stop_changed)
        self.auto_stop_spin = QDoubleSpinBox()
        self.auto_stop_spin.setRange(0.5, MAX_AUTO_STOP_S)
        self.auto_stop_spin.setDecimals(1)
        self.auto_stop_spin.setSuffix(" s")
        self.auto_stop_spin.setValue(settings.auto_stop_s or DEFAULT_AUTO_STOP_S)
        self.auto_stop_spin.valueChanged.connect(self._auto_stop_changed)

        self.progress_bar = QProgressBar()
        self.progress_bar.setRange(0, 1000)
        self.progress_label = QLabel()
        self.progress_label.setWordWrap(True)
        self.cancel_button = QPushButton("Cancel")
        self.cancel_button.setToolTip("Stop converting; the take is kept (Convert it later from "
                                      "the takes list)")
        self.cancel_button.clicked.connect(controller.cancel_conversion)
        self.conversion_row = QWidget()
        row = QHBoxLayout(self.conversion_row)
        row.setContentsMargins(0, 0, 0, 0)
        row.addWidget(self.progress_bar, 1)
        row.addWidget(self.cancel_button)
        self.conversion_row.hide()
        self.progress_label.hide()
        self.folder_label = QLabel()
        self.folder_label.setWordWrap(True)
        self.folder_label.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)

        counters = QHBoxLayout()
        counters.addWidget(self.elapsed_label)
        counters.addStretch(1)
        counters.addWidget(self.frames_label)
        # Two rows, so that a narrow panel cuts no word off.
        auto_stop = QVBoxLayout()
        auto_stop.addWidget(self.auto_stop_box)
        after = QHBoxLayout()
        after.addSpacing(24)
        after.addWidget(QLabel("for"))
        after.addWidget(self.auto_stop_spin, 1)
        auto_stop.addLayout(after)
        layout = QVBoxLayout(self)
        layout.addWidget(self.record_button)
        layout.addWidget(self.auto_label)
        layout.addWidget(self.countdown_label)
        layout.addLayout(counters)
        layout.addLayout(self._fields)
        layout.addWidget(self.auto_start_box)
        layout.addLayout(auto_stop)
        layout.addWidget(self.progress_label)
        layout.addWidget(self.conversion_row)
        layout.addStretch(1)
        layout.addWidget(self.folder_label)
        # The panel gives way before the 3D views do.
        self.setSizePolicy(QSizePolicy.Policy.Preferred, QSizePolicy.Policy.Preferred)
        self.setMinimumWidth(200)

        controller.recording_changed.connect(self._update_state)
        controller.countdown_tick.connect(self._show_countdown)
        controller.countdown_cancelled.connect(self._update_state)
        controller.auto_state_changed.connect(self._update_state)
        controller.recording_progress.connect(self._show_progress)
        controller.conversion_started.connect(self._conversion_started)
        controller.conversion_progress.connect(self._conversion_progress)
        controller.conversion_finished.connect(self._conversion_ended)
        controller.conversion_cancelled.connect(self._conversion_ended)
        controller.conversion_failed.connect(self._conversion_ended)
        controller.takes_dir_changed.connect(self._show_folder)
        controller.source_changed.connect(self._source_changed)
        settings.changed.connect(self._setting_changed)
        self._load_auto_settings()
        self._show_folder()
        self._update_state()

    # -- dancer names ------------------------------------------------------------------------

    def _ensure_name_fields(self, count: int) -> None:
        """One name field per body slot, up to ``count``, each with its slot's colour."""
        while len(self.name_edits) < count:
            slot = len(self.name_edits)
            edit = QLineEdit()
            edit.setPlaceholderText(f"Dancer {slot + 1}'s name")
            names = self.controller.body_names
            edit.setText(names[slot] if slot < len(names) else "")
            edit.textChanged.connect(lambda text, slot=slot: self.controller.set_body_name(slot, text))
            label = QLabel(f'<b style="color:{body_hex(slot)}">●</b> Dancer {slot + 1}')
            label.setToolTip(f"Dancer {slot + 1} is drawn in this colour in every view")
            self._fields.addRow(label, edit)
            self.name_edits.append(edit)

    def _source_changed(self, source) -> None:
        self._ensure_name_fields(min(max(source.max_bodies, NAMED_SLOTS), 6))

    # -- recording state ------------------------------------------------------------------------

    def _update_state(self, *_) -> None:
        c = self.controller
        recording, counting = c.is_recording, c.is_counting_down
        if recording:
            text, style = "■  Stop", RECORDING_STYLE
        elif counting:
            text, style = "■  Cancel countdown", COUNTDOWN_STYLE
        elif c.auto_state is AutoState.ARMED:
            text, style = "●  Record (auto-start armed)", ARMED_STYLE
        else:
            text, style = "●  Record", IDLE_STYLE
        self.record_button.setText(text)
        self.record_button.setStyleSheet(style)
        auto = AUTO_TEXT[c.auto_state]
        self.auto_label.setText(auto)
        self.auto_label.setVisible(bool(auto))
        self.countdown_label.setVisible(counting)
        if counting and c.countdown_left is not None:
            self.countdown_label.setText(str(c.countdown_left))

    def _show_countdown(self, seconds_left: int) -> None:
        self.countdown_label.setText(str(seconds_left))
        self._update_state()
        self.countdown_label.setVisible(seconds_left > 0)

    def _show_progress(self, elapsed_s: float, frames: int) -> None:
        self.elapsed_label.setText(format_clock(elapsed_s))
        self.frames_label.setText(f"{frames} frames")

    # -- auto-start and auto-stop ----------------------------------------------------------------

    def _load_auto_settings(self) -> None:
        for widget in (self.auto_start_box, self.auto_stop_box, self.auto_stop_spin):
            widget.blockSignals(True)
        self.auto_start_box.setChecked(self.settings.auto_start)
        stop_s = self.settings.auto_stop_s
        self.auto_stop_box.setChecked(stop_s > 0)
        if stop_s > 0:
            self.auto_stop_spin.setValue(stop_s)
        for widget in (self.auto_start_box, self.auto_stop_box, self.auto_stop_spin):
            widget.blockSignals(False)

    def _auto_start_toggled(self, checked: bool) -> None:
        self.settings.auto_start = checked

    def _auto_stop_changed(self, *_) -> None:
        self.settings.auto_stop_s = self.auto_stop_spin.value() if self.auto_stop_box.isChecked() else 0.0

    def _setting_changed(self, name: str) -> None:
        if name in ("auto_start", "auto_stop_s"):
            self._load_auto_settings()

    def _show_folder(self, *_) -> None:
        self.folder_label.setText(f"Takes folder: {self.controller.takes_dir}")

    # -- conversion ---------------------------------------------------------------------------------

    def _conversion_started(self, take: Path) -> None:
        self.progress_bar.setValue(0)
        waiting = len(self.controller.queued_takes)
        more = f" ({waiting} more waiting)" if waiting else ""
        self.progress_label.setText(f"Converting {Path(take).name}…{more}")
        self.progress_label.show()
        self.conversion_row.show()

    def _conversion_progress(self, fraction: float, what: str) -> None:
        self.progress_bar.setValue(round(fraction * 1000))
        self.progress_bar.setFormat(f"{what} (%p%)")

    def _conversion_ended(self, *_) -> None:
        if self.controller.is_converting:
            return
        self.conversion_row.hide()
        self.progress_label.hide()

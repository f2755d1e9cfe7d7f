"""The app's settings, persisted with QSettings, and the dialog that edits them.

:class:`Settings` is the model: typed properties that validate what they are
given and what they read back, persist on every change and announce it with
``changed(name)``.  Views (the record panel's checkboxes, the dialog) read
and write the properties and listen to ``changed``; none touches QSettings.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Callable

import platformdirs
from PySide6.QtCore import QObject, QSettings, Signal
from PySide6.QtWidgets import (QCheckBox, QComboBox, QDialog, QDialogButtonBox, QDoubleSpinBox,
                               QFileDialog, QFormLayout, QHBoxLayout, QLineEdit, QPushButton,
                               QSpinBox, QWidget)

from convert.errors import ConvertError
from convert.pipeline import CLEAN_DEFAULT, METHODS, UNITS
from convert.profiles import PROFILES
from convert.rotations import ROTATION_ORDERS, check_rotation_order
from kinect.images import DEPTH, IMAGE_KINDS
from kinect.webcam import list_webcams

MAX_COUNTDOWN_S = 60
MAX_AUTO_STOP_S = 3600.0


def default_output_dir() -> Path:
    """Where takes go unless ``--output`` or the settings say otherwise."""
    return platformdirs.user_data_path("dancecap") / "takes"


def _choice(options) -> Callable[[Any], str]:
    def parse(value):
        if value not in options:
            raise ValueError(f"expected one of {', '.join(options)}, got {value!r}")
        return value
    return parse


def _rotation_order(value) -> str:
    try:
        return check_rotation_order(str(value))
    except ConvertError as exc:
        raise ValueError(str(exc)) from None


def _bool(value) -> bool:
    # QSettings gives back "true"/"false" from an ini file, real bools elsewhere.
    if isinstance(value, bool):
        return value
    text = str(value).strip().lower()
    if text in ("true", "1"):
        return True
    if text in ("false", "0"):
        return False
    raise ValueError(f"expected true or false, got {value!r}")


def _number(kind, low, high) -> Callable[[Any], Any]:
    def parse(value):
        number = float(value)
        if (isinstance(value, bool) or not (math.isfinite(number) and low <= number <= high)
                or (kind is int and not number.is_integer())):
            raise ValueError(f"expected {kind.__name__} {low}..{high}, got {value!r}")
        return kind(number)
    return parse


def _positive_float(value) -> float:
    number = float(value)
    if isinstance(value, bool) or not (math.isfinite(number) and number > 0):
        raise ValueError(f"expected a positive number, got {value!r}")
    return number


def _path(value) -> Path:
    if not str(value).strip():
        raise ValueError("expected a folder, got an empty string")
    return Path(value).expanduser()


def _paths(value) -> list[str]:
    # Kept as one JSON string: an ini file turns a one-item list into a plain string.
    items = json.loads(value) if isinstance(value, str) else value
    if not isinstance(items, list) or not all(isinstance(p, str) and p for p in items):
        raise ValueError(f"expected a list of paths, got {value!r}")
    return items


def _text(value) -> str:
    if not isinstance(value, str) or not value:
        raise ValueError(f"expected a non-empty string, got {value!r}")
    return value


def _text_or_none(value) -> str:
    if not isinstance(value, str):
        raise ValueError(f"expected a string, got {value!r}")
    return value.strip()


class _Setting:
    """A property stored under its attribute name; ``default`` may be a callable."""

    def __init__(self, parse: Callable[[Any], Any], default, *, store: Callable[[Any], Any] | None = None):
        self.parse = parse
        self.default = default
        self.store = store or (lambda value: value)

    def __set_name__(self, owner, name):
        self.name = name
        owner.NAMES = (*getattr(owner, "NAMES", ()), name)

    def default_value(self):
        return self.default() if callable(self.default) else self.default

    def __get__(self, settings, owner=None):
        if settings is None:
            return self
        raw = settings.qsettings.value(self.name)
        if raw is None:
            return self.default_value()
        try:
            return self.parse(raw)
        except (TypeError, ValueError):
            # A hand-edited or older settings file must not stop the app.
            return self.default_value()

    def __set__(self, settings, value):
        value = self.parse(value)
        if value == self.__get__(settings):
            return
        settings.qsettings.setValue(self.name, self.store(value))
        settings.qsettings.sync()
        settings.changed.emit(self.name)


class Settings(QObject):
    """Typed settings over ``qsettings`` (default: organisation and application "dancecap").

    Tests pass ``QSettings(path, QSettings.IniFormat)``.  Every property
    validates (ValueError for a bad value), persists at once and emits
    ``changed(name)``; a stored value that does not parse reads as its default.
    ``auto_stop_s`` 0 means auto-stop is off; ``fps_out`` is the BVH frame rate;
    ``pending_conversions`` the takes a session left unconverted (converted at
    the next start); ``follow_dancers`` whether the live camera follows them.
    ``output_dir`` is the takes folder when no ``--output`` is given; the
    session's folder is the capture controller's ``takes_dir``.
    ``image_view`` whether the sensor's image shows beside the 3D view, and
    ``image_kind`` which of its images (:data:`kinect.images.IMAGE_KINDS`) the
    user last chose; ``reference_camera`` the webcam recorded with each take
    as a reference (a name from :func:`kinect.webcam.list_webcams`), "" for none.
    """

    changed = Signal(str)

    profile = _Setting(_choice(PROFILES), "motionbuilder")
    units = _Setting(_choice(UNITS), "cm")
    method = _Setting(_choice(tuple(METHODS)), "exact")
    rotation_order = _Setting(_rotation_order, "ZXY")
    fps_out = _Setting(_positive_float, 30.0)
    countdown_s = _Setting(_number(int, 0, MAX_COUNTDOWN_S), 3)
    beep = _Setting(_bool, True)
    auto_start = _Setting(_bool, False)
    auto_stop_s = _Setting(_number(float, 0.0, MAX_AUTO_STOP_S), 0.0)
    output_dir = _Setting(_path, default_output_dir, store=str)
    last_source = _Setting(_text, "demo")
    pending_conversions = _Setting(_paths, list, store=json.dumps)
    follow_dancers = _Setting(_bool, False)
    clean = _Setting(_bool, CLEAN_DEFAULT)
    live_filter = _Setting(_bool, True)
    image_view = _Setting(_bool, True)
    image_kind = _Setting(_choice(IMAGE_KINDS), DEPTH)
    reference_camera = _Setting(_text_or_none, "")

    def __init__(self, qsettings: QSettings | None = None, parent=None):
        super().__init__(parent)
        self.qsettings = qsettings if qsettings is not None else QSettings("dancecap", "dancecap")

    def conversion_options(self) -> dict:
        """The keyword options of :func:`convert.pipeline.convert_to_bvh_files`."""
        return dict(method=self.method, profile=self.profile, units=self.units,
                    rotation_order=self.rotation_order, fps=self.fps_out, clean=self.clean)


class ConversionFields:
    """Editors for the conversion options, set from ``settings``: the one set that the
    settings dialog and the export dialog both lay out (:meth:`add_rows`) and read
    (:meth:`options`).

    Attributes ``method``, ``profile``, ``units``, ``rotation_order`` (combo
    boxes), ``fps`` (a spin box) and ``clean`` (a check box).
    """

    def __init__(self, settings: Settings):
        def combo(options, current, tip=""):
            box = QComboBox()
            box.addItems(list(options))
            box.setCurrentText(current)
            box.setToolTip(tip)
            return box

        self.method = combo(METHODS, settings.method,
                            "exact: solved rotations; paper: the published method")
        self.profile = combo(PROFILES, settings.profile,
                             "motionbuilder: HumanIK joint names and a T-pose; "
                             "kinect: the sensor's own joint names")
        self.units = combo(UNITS, settings.units)
        self.rotation_order = combo(ROTATION_ORDERS, settings.rotation_order)
        self.fps = QDoubleSpinBox()
        self.fps.setRange(1.0, 240.0)
        self.fps.setDecimals(2)
        self.fps.setSuffix(" fps")
        self.fps.setValue(settings.fps_out)
        self.clean = QCheckBox("Clean up the motion first")
        self.clean.setToolTip("Repair what the sensor got wrong (left/right swaps, glitches, jitter, "
                              "a tilted floor, skating feet); off: the exact conversion of the "
                              "recording")
        self.clean.setChecked(settings.clean)

    def add_rows(self, form: QFormLayout) -> None:
        for label, widget in (("Method", self.method), ("Profile", self.profile),
                              ("Units", self.units), ("Frame rate", self.fps),
                              ("Rotation order", self.rotation_order), ("Cleanup", self.clean)):
            form.addRow(label, widget)

    def options(self) -> dict:
        """The keyword options of :func:`convert.pipeline.convert_to_bvh_files`."""
        return dict(method=self.method.currentText(), profile=self.profile.currentText(),
                    units=self.units.currentText(), fps=self.fps.value(),
                    rotation_order=self.rotation_order.currentText(),
                    clean=self.clean.isChecked())

    def store(self, settings: Settings) -> None:
        """Write the options shown into ``settings``."""
        options = self.options()
        settings.method, settings.profile = options["method"], options["profile"]
        settings.units, settings.rotation_order = options["units"], options["rotation_order"]
        settings.fps_out, settings.clean = options["fps"], options["clean"]


def folder_field(path: Path, title: str, parent: QWidget) -> tuple[QWidget, QLineEdit]:
    """A line edit with a "Choose…" button opening a folder chooser titled ``title``."""
    edit = QLineEdit(str(path))
    choose = QPushButton("Choose…")

    def chosen():
        folder = QFileDialog.getExistingDirectory(parent, title, edit.text())
        if folder:
            edit.setText(folder)

    choose.clicked.connect(chosen)
    row_widget = QWidget()
    row = QHBoxLayout(row_widget)
    row.setContentsMargins(0, 0, 0, 0)
    row.addWidget(edit)
    row.addWidget(choose)
    return row_widget, edit


class SettingsDialog(QDialog):
    """Edits every setting; OK writes them all, Cancel none.

    ``takes_dir`` is the session's takes folder, which the dialog shows; the
    folder chosen is :meth:`takes_dir`, for the caller to apply (the capture
    controller creates it and keeps it in the settings).  Without
    ``takes_dir`` the dialog shows and writes ``settings.output_dir``.
    ``webcams`` are the cameras offered as the reference camera (default: the
    machine's, :func:`kinect.webcam.list_webcams`).
    """

    def __init__(self, settings: Settings, parent=None, *, takes_dir: Path | None = None,
                 webcams: list | None = None):
        super().__init__(parent)
        self.settings = settings
        if webcams is None:
            webcams = list_webcams()
        self._session_folder = takes_dir
        self.setWindowTitle("dancecap settings")
        form = QFormLayout(self)

        self.conversion = ConversionFields(settings)
        self.countdown_s = QSpinBox()
        self.countdown_s.setRange(0, MAX_COUNTDOWN_S)
        self.countdown_s.setSuffix(" s")
        self.countdown_s.setSpecialValueText("none")
        self.countdown_s.setValue(settings.countdown_s)
        self.beep = QCheckBox("Beep during the countdown")
        self.beep.setChecked(settings.beep)
        self.auto_start = QCheckBox("Start recording when a dancer appears")
        self.auto_start.setChecked(settings.auto_start)
        self.auto_stop_s = QDoubleSpinBox()
        self.auto_stop_s.setRange(0.0, MAX_AUTO_STOP_S)
        self.auto_stop_s.setDecimals(1)
        self.auto_stop_s.setSuffix(" s with nobody in view")
        self.auto_stop_s.setSpecialValueText("off")
        self.auto_stop_s.setValue(settings.auto_stop_s)
        folder, self.output_dir = folder_field(takes_dir or settings.output_dir,
                                               "Folder for takes and BVH files", self)
        self.output_dir.setToolTip("Where takes and their BVH files go; created if missing")
        self.live_filter = QCheckBox("Smooth the live view (display only; takes keep every raw frame)")
        self.live_filter.setChecked(settings.live_filter)
        self.reference_camera = QComboBox()
        self.reference_camera.setToolTip("A webcam recorded beside each take as a reference "
                                         "video (a second angle, or colour for a sensor "
                                         "without it)")
        self.reference_camera.addItem("None", "")
        for webcam in webcams:
            self.reference_camera.addItem(f"{webcam.description} ({webcam.device})", webcam.device)
        current = settings.reference_camera
        if current and self.reference_camera.findData(current) < 0:
            self.reference_camera.addItem(f"{current} (not connected)", current)
        self.reference_camera.setCurrentIndex(max(self.reference_camera.findData(current), 0))
        self.conversion.add_rows(form)
        form.addRow("Live view", self.live_filter)
        form.addRow("Reference camera", self.reference_camera)
        form.addRow("Countdown", self.countdown_s)
        form.addRow("", self.beep)
        form.addRow("Auto-start", self.auto_start)
        form.addRow("Auto-stop after", self.auto_stop_s)
        form.addRow("Takes folder", folder)
        buttons = QDialogButtonBox(QDialogButtonBox.StandardButton.Ok
                                   | QDialogButtonBox.StandardButton.Cancel)
        buttons.accepted.connect(self.accept)
        buttons.rejected.connect(self.reject)
        form.addRow(buttons)

    def accept(self) -> None:
        s = self.settings
        self.conversion.store(s)
        s.live_filter = self.live_filter.isChecked()
        s.reference_camera = self.reference_camera.currentData()
        s.countdown_s = self.countdown_s.value()
        s.beep = self.beep.isChecked()
        s.auto_start = self.auto_start.isChecked()
        s.auto_stop_s = self.auto_stop_s.value()
        if self._session_folder is None and self.takes_dir() is not None:
            s.output_dir = str(self.takes_dir())
        super().accept()

    def takes_dir(self) -> Path | None:
        """The takes folder the dialog shows (None if the field is empty)."""
        text = self.output_dir.text().strip()
        return Path(text).expanduser() if text else None

"""The review pane: play a recorded motion, scrub it, plot a joint, export it to BVH.

:class:`ReviewPane` holds a :class:`convert.motion.Motion` and a current
frame; it draws nothing in 3D itself but announces the frame with
``frame_changed(index)``, which the main window forwards to the viewports
and to :meth:`app.preview.PreviewPane.show_recorded`.  A banner names the
file under review, so the screen never passes for the live sensor.

Timing is :class:`kinect.playback.Playback` on the pane's injected clock
(the take's own timing, drift-free, gaps last as long as they did); a ~60 Hz
QTimer runs only while playing and only asks the model which frame shows.

Keys (:data:`SHORTCUTS`, the table the Help dialog lists) are QActions on
the pane with a widget-with-children context: they work while the pane or
one of its controls has the focus, never in a text field elsewhere.

Video.  A take recorded with video beside it (:func:`kinect.video.video_paths`)
shows it in :attr:`ReviewPane.video_view`, which the window places where the
live camera image is: the video frame shown is the one recorded at the time
of the skeleton frame showing (:meth:`kinect.video.VideoReader.frame_at`), so
the one playback clock drives both through play, pause, scrubbing, speed and
steps, with that frame's skeletons drawn on it through the camera model
stored in the video.  With several videos (colour, depth, webcam) a combo
chooses which.

Export asks for the options and folder (default: the session's takes
folder, created if missing), asks "Replace / Keep both / Cancel" before
converting over existing files, then converts on a worker
(:func:`app.workers.conversion_worker`) behind a progress dialog that
closes for good however the worker ends.  The BVH files exported from a
take are checksummed into its journal (the library's fixity).
"""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Callable

import numpy as np
import pyqtgraph as pg
from PySide6 import QtCore, QtGui, QtWidgets

from app.image_view import KIND_LABELS, NO_OVERLAY, ImageCanvas, overlay_on
from app.palette import body_hex
from app.questions import ButtonRole, ask
from app.settings import ConversionFields, Settings, folder_field
from app.text import body_label, format_clock
from app.workers import (WorkerBug, WorkerProgress, conversion_worker, error_line, fill_summary,
                         start_worker)
from convert.bvh import BVH_UNITS
from convert.errors import ConvertError
from convert.motion import NOT_TRACKED, Motion
from convert.names import bvh_paths, free_stem
from convert.timing import dancers
from kinect.errors import KinectError
from kinect.playback import Clock, Playback, check_speed
from kinect.take import TAKE_SUFFIX
from kinect.video import VideoReader, video_paths

log = logging.getLogger(__name__)

SPEEDS = (0.25, 0.5, 1.0, 1.5, 2.0, 4.0)
TICK_MS = 16  # ~60 Hz: finer than any sensor's frame rate
AXIS_PENS = (("x", (235, 87, 87)), ("y", (111, 207, 151)), ("z", (86, 156, 240)))
MARK_COLORS = {"swap": (213, 94, 0), "glitch": (230, 159, 0), "filled": (140, 145, 155)}
MARK_OTHER_COLOR = (200, 200, 210)
MARKER_PEN = pg.mkPen((250, 250, 250), width=2)
BANNER_STYLE = ("QLabel { background: #1d4f7a; color: white; font-weight: bold;"
                " padding: 4px 8px; border-radius: 3px; }")
SHUTDOWN_WAIT_MS = 60_000  # a conversion stops between steps; one step of an hour-long take

# The playback keys: (keys, what, the pane's method). SHORTCUTS and the actions come from here.
_KEYS = (
    (("Space",), "Play / pause", "toggle_play"),
    (("Left",), "One frame back", "step_back"),
    (("Right",), "One frame forward", "step_forward"),
    (("Home",), "First frame", "first_frame"),
    (("End",), "Last frame", "last_frame"),
    (("J", "["), "Slower", "slower"),
    (("K",), "Pause", "pause"),
    (("L", "]"), "Faster", "faster"),
)
SHORTCUTS: list[tuple[str, str]] = [(" or ".join(keys), what) for keys, what, _ in _KEYS]
"""(keys, what) of every playback key, for Help > Keyboard shortcuts."""

REPLACE, KEEP_BOTH, CANCEL = "replace", "keep both", "cancel"
NO_VIDEO_MESSAGE = "No video was recorded beside this recording"


def _export_name(motion: Motion | None, path: str | Path | None) -> str:
    """The stem of the BVH files made from ``motion``."""
    if path is not None:
        return Path(path).stem
    # A take's "source" describes where its frames came from; a dataset's is its file.
    source = motion.meta.get("source") if motion is not None else None
    if isinstance(source, str) and Path(source).is_file():
        return Path(source).stem
    return "take"


def step_icon(forward: bool, color: QtGui.QColor, size_px: int = 32) -> QtGui.QIcon:
    """A frame-step icon: a triangle against a bar (``▶|`` forward, ``|◀`` back).

    Qt's standard pixmaps have seek and skip icons only, which read as
    "fast" and "next track", not "one frame".
    """
    pixmap = QtGui.QPixmap(size_px, size_px)
    pixmap.fill(QtCore.Qt.GlobalColor.transparent)
    painter = QtGui.QPainter(pixmap)
    painter.setRenderHint(QtGui.QPainter.RenderHint.Antialiasing)
    painter.setPen(QtCore.Qt.PenStyle.NoPen)
    painter.setBrush(color)
    s = size_px
    bar_w, top, bottom = 0.12 * s, 0.2 * s, 0.8 * s
    if forward:
        tip, base, bar_x = 0.70 * s, 0.22 * s, 0.76 * s
    else:
        tip, base, bar_x = 0.30 * s, 0.78 * s, 0.24 * s - bar_w
    painter.drawPolygon(QtGui.QPolygonF([QtCore.QPointF(base, top), QtCore.QPointF(base, bottom),
                                         QtCore.QPointF(tip, s / 2)]))
    painter.drawRect(QtCore.QRectF(bar_x, top, bar_w, bottom - top))
    painter.end()
    return QtGui.QIcon(pixmap)


def _swatch(slot: int, size_px: int = 12) -> QtGui.QIcon:
    """A square of body slot ``slot``'s colour, for the dancer selector."""
    pixmap = QtGui.QPixmap(size_px, size_px)
    pixmap.fill(QtGui.QColor(body_hex(slot)))
    return QtGui.QIcon(pixmap)


class ExportDialog(QtWidgets.QDialog):
    """The conversion options and output folder; defaults from :class:`Settings`.

    ``folder`` is the folder offered (default: the settings' output folder).
    :meth:`options` gives the pipeline's keyword options, :meth:`folder` the
    output folder.  Nothing is written to the settings.
    """

    def __init__(self, settings: Settings, parent=None, *, folder: Path | None = None):
        super().__init__(parent)
        self.setWindowTitle("Export BVH")
        form = QtWidgets.QFormLayout(self)

        self.conversion = ConversionFields(settings)
        row, self.folder_edit = folder_field(folder if folder is not None else settings.output_dir,
                                             "Folder for the BVH files", self)

        self.conversion.add_rows(form)
        form.addRow("Output folder", row)
        buttons = QtWidgets.QDialogButtonBox(QtWidgets.QDialogButtonBox.StandardButton.Ok
                                             | QtWidgets.QDialogButtonBox.StandardButton.Cancel)
        buttons.accepted.connect(self.accept)
        buttons.rejected.connect(self.reject)
        form.addRow(buttons)

    def options(self) -> dict:
        return self.conversion.options()

    def folder(self) -> Path:
        return Path(self.folder_edit.text().strip()).expanduser()


class ReviewPane(QtWidgets.QWidget):
    """A banner, transport controls, a timeline, a joint-trajectory plot and BVH export
    (module docstring).

    ``takes_dir()`` gives the session's takes folder, the export's default
    (else the settings' output folder); ``clock`` (monotonic seconds) drives
    playback, a fake one in tests.

    ``frame_changed(index)`` is emitted whenever the current frame changes,
    by playback, stepping, seeking, the slider or the plot's marker.
    ``exported(paths)`` gives the BVH files an export wrote,
    ``export_failed(message)`` the one-line error an export ended with (also
    shown in a message box).  ``units_changed(units)`` asks for the BVH file
    under review to be opened again in ``units``: a key of
    :data:`convert.bvh.BVH_UNITS`, or None to guess them (as
    ``open_recording(bvh_units=...)`` takes it).  :attr:`playback_actions` are the
    playback keys' QActions (also the pane's ``actions()``), for a menu.
    """

    frame_changed = QtCore.Signal(int)
    exported = QtCore.Signal(list)
    export_failed = QtCore.Signal(str)
    units_changed = QtCore.Signal(object)

    def __init__(self, settings: Settings | None = None,
                 takes_dir: Callable[[], Path] | None = None, parent=None, *,
                 clock: Clock = time.monotonic):
        super().__init__(parent)
        self.settings = settings if settings is not None else Settings(parent=self)
        self._takes_dir = takes_dir
        self._clock = clock
        self._motion: Motion | None = None
        self._path: Path | None = None
        self._name = "take"
        self._speed = 1.0
        self._loop = False
        self._playback = Playback(np.zeros(0), frame_time_s=0.0, clock=clock)
        self._frame = 0
        self._worker = None
        self._export_label = Path(self._name)
        self._created: Path | None = None  # the folder the export made, to say so
        self._progress: WorkerProgress | None = None
        self._closing = False
        self._readers: dict[str, VideoReader] = {}
        self._video_problems: list[str] = []
        self.video_view = ImageCanvas()
        self.video_view.show_message(NO_VIDEO_MESSAGE)
        self.setFocusPolicy(QtCore.Qt.FocusPolicy.StrongFocus)
        self._timer = QtCore.QTimer(self)
        self._timer.setInterval(TICK_MS)
        self._timer.setTimerType(QtCore.Qt.TimerType.PreciseTimer)
        self._timer.timeout.connect(self._tick)
        self._build()
        self._build_actions()
        self._update_controls()
        app = QtWidgets.QApplication.instance()
        if app is not None:
            app.aboutToQuit.connect(self.shutdown)

    # -- widgets ------------------------------------------------------------------------------

    def _build(self) -> None:
        style = self.style()
        icon = QtWidgets.QStyle.StandardPixmap
        self.banner = QtWidgets.QLabel()
        self.banner.setStyleSheet(BANNER_STYLE)
        self.cleanup_label = QtWidgets.QLabel()
        self.cleanup_label.setWordWrap(True)
        self.cleanup_label.setToolTip("What cleanup repaired in this recording; the lines in the "
                                      "plot mark where (red: left/right swap, amber: glitch, "
                                      "grey: filled)")
        self.cleanup_label.hide()
        self._mark_items: list = []
        self.units_box = QtWidgets.QComboBox()
        self.units_box.setToolTip("The units the BVH file's numbers are in (auto: guessed "
                                  "from the skeleton's size)")
        self.units_box.activated.connect(
            lambda i: self.units_changed.emit(self.units_box.itemData(i)))
        self.units_label = QtWidgets.QLabel("Units:")
        banner_row = QtWidgets.QHBoxLayout()
        banner_row.addWidget(self.banner, 1)
        banner_row.addWidget(self.units_label)
        banner_row.addWidget(self.units_box)

        self.play_button = QtWidgets.QToolButton()
        self.play_button.setToolTip("Play / pause (Space)")
        self.play_button.clicked.connect(self.toggle_play)
        self._play_icon = style.standardIcon(icon.SP_MediaPlay)
        self._pause_icon = style.standardIcon(icon.SP_MediaPause)
        ink = self.palette().color(QtGui.QPalette.ColorRole.ButtonText)
        self.back_button = QtWidgets.QToolButton()
        self.back_button.setIcon(step_icon(False, ink))
        self.back_button.setToolTip("One frame back (Left)")
        self.back_button.clicked.connect(self.step_back)
        self.forward_button = QtWidgets.QToolButton()
        self.forward_button.setIcon(step_icon(True, ink))
        self.forward_button.setToolTip("One frame forward (Right)")
        self.forward_button.clicked.connect(self.step_forward)
        self.slider = QtWidgets.QSlider(QtCore.Qt.Orientation.Horizontal)
        self.slider.valueChanged.connect(self._slider_moved)
        self.speed_box = QtWidgets.QComboBox()
        self.speed_box.setToolTip("Playback speed (J or [ slower, L or ] faster)")
        for speed in SPEEDS:
            self.speed_box.addItem(f"{speed:g}×", speed)
        self.speed_box.setCurrentIndex(SPEEDS.index(1.0))
        self.speed_box.currentIndexChanged.connect(
            lambda i: self.set_speed(self.speed_box.itemData(i)))
        self.loop_box = QtWidgets.QCheckBox("Loop")
        self.loop_box.toggled.connect(self.set_loop)
        self.time_label = QtWidgets.QLabel()
        self.time_label.setMinimumWidth(self.time_label.fontMetrics().horizontalAdvance(
            "00:00.0 / 00:00.0 (frame 00000/00000)"))
        self.export_button = QtWidgets.QPushButton("Export BVH…")
        self.export_button.clicked.connect(self.export_bvh)
        self.video_box = QtWidgets.QComboBox()
        self.video_box.setToolTip("Which video recorded with the take to show")
        self.video_box.currentIndexChanged.connect(lambda _: self._show_video())
        self.video_box.hide()

        transport = QtWidgets.QHBoxLayout()
        for widget in (self.back_button, self.play_button, self.forward_button):
            transport.addWidget(widget)
        transport.addWidget(self.slider, 1)
        transport.addWidget(self.time_label)
        transport.addWidget(self.speed_box)
        transport.addWidget(self.loop_box)
        transport.addWidget(self.video_box)
        transport.addWidget(self.export_button)

        self.body_box = QtWidgets.QComboBox()
        self.body_box.setToolTip("Which dancer to plot")
        self.body_box.currentIndexChanged.connect(self._update_plot)
        self.joint_box = QtWidgets.QComboBox()
        self.joint_box.setToolTip("Which joint to plot")
        self.joint_box.currentIndexChanged.connect(self._update_plot)
        # The curves' key lives in this row, not on the plot, where it would hide the curves.
        self.axis_key = QtWidgets.QLabel("  ".join(
            f"<span style='color:rgb{color}'>━ {axis}</span>" for axis, color in AXIS_PENS))
        self.axis_key.setTextFormat(QtCore.Qt.TextFormat.RichText)
        selectors = QtWidgets.QHBoxLayout()
        selectors.addWidget(QtWidgets.QLabel("Trajectory of"))
        selectors.addWidget(self.body_box)
        selectors.addWidget(self.joint_box)
        selectors.addStretch(1)
        selectors.addWidget(self.axis_key)

        self.plot = pg.PlotWidget()
        self.plot.setMinimumHeight(140)
        self.plot.setLabel("bottom", "time", units="s")
        # Always metres: an SI prefix would turn a 20 m misread into "0.02 km".
        self.plot.getAxis("left").enableAutoSIPrefix(False)
        self.plot.setLabel("left", "position", units="m")
        self.curves = {axis: self.plot.plot([], [], pen=pg.mkPen(color, width=1.5),
                                            connect="finite")
                       for axis, color in AXIS_PENS}
        self.marker = pg.InfiniteLine(pos=0.0, angle=90, movable=True, pen=MARKER_PEN)
        self.marker.setToolTip("Drag to seek")
        self.marker.sigDragged.connect(self._marker_dragged)
        self.plot.addItem(self.marker)

        layout = QtWidgets.QVBoxLayout(self)
        layout.setContentsMargins(4, 4, 4, 4)
        layout.addLayout(banner_row)
        layout.addWidget(self.cleanup_label)
        layout.addLayout(transport)
        layout.addLayout(selectors)
        layout.addWidget(self.plot, 1)

    def _build_actions(self) -> None:
        self.playback_actions: list[QtGui.QAction] = []
        for keys, what, method in _KEYS:
            action = QtGui.QAction(what, self)
            action.setShortcuts([QtGui.QKeySequence(k) for k in keys])
            # Only while the focus is in this pane: arrows and letters stay with
            # the text fields and lists elsewhere in the window.
            action.setShortcutContext(QtCore.Qt.ShortcutContext.WidgetWithChildrenShortcut)
            action.triggered.connect(getattr(self, method))
            self.addAction(action)
            self.playback_actions.append(action)

    # -- the model ----------------------------------------------------------------------------

    @property
    def motion(self) -> Motion | None:
        return self._motion

    @property
    def current_frame(self) -> int:
        return self._frame

    @property
    def is_playing(self) -> bool:
        return self._playback.playing

    @property
    def speed(self) -> float:
        return self._speed

    @property
    def loop(self) -> bool:
        return self._loop

    @property
    def banner_text(self) -> str:
        return self.banner.text()

    @property
    def exporting(self) -> bool:
        return self._worker is not None

    def set_motion(self, motion: Motion | None, *, path: str | Path | None = None,
                   bvh_units: str | None = None) -> None:
        """Show ``motion`` from its first frame, paused (does not emit frame_changed).

        ``path``, the file it was read from, names the exported BVH files
        (else the dataset file in its metadata, else ``take``) and the
        banner.  A BVH file (``meta["format"] == "bvh"``) gets the units
        selector, showing ``bvh_units``, the units it was opened with (a key
        of :data:`convert.bvh.BVH_UNITS`, None when guessed: "auto" then
        names the guess, ``meta["bvh_units"]``).
        """
        self.pause()
        self._motion = motion
        self._path = None if path is None else Path(path)
        self._name = _export_name(motion, path)
        self._frame = 0
        if motion is None or motion.n_frames == 0:
            self._playback = Playback(np.zeros(0), frame_time_s=0.0, clock=self._clock)
        else:
            self._playback = Playback(motion.times_s, frame_time_s=motion.frame_time_s,
                                      clock=self._clock, speed=self._speed)
        self._playback.loop = self._loop
        names = motion.meta.get("body_names") if motion is not None else None
        with QtCore.QSignalBlocker(self.body_box), QtCore.QSignalBlocker(self.joint_box):
            self.body_box.clear()
            self.joint_box.clear()
            if motion is not None:
                occupied = np.flatnonzero((motion.body_ids != 0).any(axis=0))
                for slot in (occupied if occupied.size else [0]):
                    self.body_box.addItem(_swatch(int(slot)), body_label(int(slot), names), int(slot))
                self.joint_box.addItems(list(motion.joint_set.names))
        self.body_box.setVisible(self.body_box.count() > 1)
        self._set_banner(motion, path)
        self._set_units_choice(motion, bvh_units)
        self._open_videos(self._path if motion is not None else None)
        self.set_marks([])
        self._update_plot()
        self._update_controls()
        if motion is not None and self.isVisible():
            # The keys act on what the user just opened.
            self.setFocus(QtCore.Qt.FocusReason.OtherFocusReason)

    def set_body_names(self, names) -> None:
        """The dancers' names by body slot changed (edited in the library): the body
        choice and the plot say them from now on (the motion's ``meta["body_names"]``
        too, so that every view of it agrees)."""
        if self._motion is None:
            return
        self._motion.meta["body_names"] = [str(n) for n in names]
        for k in range(self.body_box.count()):
            self.body_box.setItemText(k, body_label(self.body_box.itemData(k), names))
        self._update_plot()

    def set_marks(self, marks: list[tuple[int, str]], summary: str = "") -> None:
        """Mark on the timeline where cleanup repaired the motion: ``marks`` are
        (frame index, what) pairs ("swap", "glitch", "filled", ...), drawn as thin
        lines in the plot in :data:`MARK_COLORS`; ``summary`` (what cleanup did)
        is shown under the banner."""
        for item in self._mark_items:
            self.plot.removeItem(item)
        self._mark_items = []
        motion = self._motion
        self.cleanup_label.setText(f"Cleanup: {summary}" if summary else "")
        self.cleanup_label.setVisible(bool(summary))
        if motion is None or motion.n_frames == 0:
            return
        times_rel_s = motion.times_s - motion.times_s[0]
        for frame, kind in marks:
            if 0 <= frame < motion.n_frames:
                line = pg.InfiniteLine(pos=float(times_rel_s[frame]), angle=90, movable=False,
                                       pen=pg.mkPen(MARK_COLORS.get(kind, MARK_OTHER_COLOR), width=1))
                line.setToolTip(f"{kind} repaired at {format_clock(times_rel_s[frame])}")
                line.setZValue(-10)  # under the curves and the time marker
                self.plot.addItem(line)
                self._mark_items.append(line)

    @property
    def marks_shown(self) -> list[tuple[float, str]]:
        """(time since the first frame, tooltip) of each repair mark drawn."""
        return [(line.value(), line.toolTip()) for line in self._mark_items]

    def _set_banner(self, motion: Motion | None, path: str | Path | None) -> None:
        if motion is None:
            self.banner.setText("Nothing to review")
            self.banner.setToolTip("")
            return
        source = path if path is not None else motion.meta.get("source")
        name = Path(str(source)).name if source else "recording"
        n = len(dancers(motion))
        self.banner.setText(f"Reviewing {name} ({n} dancer{'' if n == 1 else 's'}, "
                            f"{format_clock(motion.duration_s)})")
        self.banner.setToolTip(str(Path(str(source)).resolve()) if source else "")

    def _set_units_choice(self, motion: Motion | None, bvh_units: str | None) -> None:
        shown = motion is not None and motion.meta.get("format") == "bvh"
        self.units_box.setVisible(shown)
        self.units_label.setVisible(shown)
        if not shown:
            return
        guessed = motion.meta.get("bvh_units") if bvh_units is None else None
        with QtCore.QSignalBlocker(self.units_box):
            self.units_box.clear()
            self.units_box.addItem(f"auto ({guessed})" if guessed else "auto", None)
            for units in BVH_UNITS:
                self.units_box.addItem(units, units)
            self.units_box.setCurrentIndex(0 if bvh_units is None
                                           else max(self.units_box.findData(bvh_units), 0))

    def play(self) -> None:
        """Play from the current frame (from the start if at the end and not looping)."""
        self._playback.play()
        if self._playback.playing:
            self._timer.start()
        self._sync()

    def pause(self) -> None:
        self._playback.pause()
        self._timer.stop()
        self._sync()

    def toggle_play(self) -> None:
        if self.is_playing:
            self.pause()
        else:
            self.play()

    def step(self, n: int = 1) -> None:
        """Pause and move ``n`` frames (negative: back), stopping at either end."""
        self._playback.step(n)
        self._timer.stop()
        self._sync()

    def step_back(self) -> None:
        self.step(-1)

    def step_forward(self) -> None:
        self.step(1)

    def first_frame(self) -> None:
        self.seek(0)

    def last_frame(self) -> None:
        self.seek(self._playback.n_frames - 1)

    def seek(self, frame: int) -> None:
        """Go to ``frame`` (clamped to the motion); playback goes on from there."""
        self._playback.seek(frame)
        self._sync()

    def set_speed(self, speed: float) -> None:
        """Playback speed factor (> 0); the combo shows it, adding an entry if it is new."""
        speed = check_speed(speed)
        self._playback.set_speed(speed)
        self._speed = speed
        index = self.speed_box.findData(speed)
        if index < 0:
            self.speed_box.addItem(f"{speed:g}×", speed)
            index = self.speed_box.count() - 1
        with QtCore.QSignalBlocker(self.speed_box):
            self.speed_box.setCurrentIndex(index)

    def slower(self) -> None:
        """The next lower speed of :data:`SPEEDS` (stays at the lowest)."""
        lower = [s for s in SPEEDS if s < self._speed]
        self.set_speed(lower[-1] if lower else SPEEDS[0])

    def faster(self) -> None:
        """The next higher speed of :data:`SPEEDS` (stays at the highest)."""
        higher = [s for s in SPEEDS if s > self._speed]
        self.set_speed(higher[0] if higher else SPEEDS[-1])

    def set_loop(self, loop: bool) -> None:
        self._loop = bool(loop)
        self._playback.loop = self._loop
        with QtCore.QSignalBlocker(self.loop_box):
            self.loop_box.setChecked(self._loop)

    def shutdown(self) -> None:
        """Stop playback and any export (waiting for it to end): for closing the window."""
        self.pause()
        self._close_videos()
        if self._worker is None:
            return
        self._closing = True
        self._worker.quit()
        # The worker stops between steps; its finished signal clears _worker.
        deadline = QtCore.QDeadlineTimer(SHUTDOWN_WAIT_MS)
        while self._worker is not None and not deadline.hasExpired():
            QtCore.QCoreApplication.processEvents(QtCore.QEventLoop.ProcessEventsFlag.AllEvents, 50)

    # -- playback -----------------------------------------------------------------------------

    def _tick(self) -> None:
        """The timer's slot: show the frame the playback clock is on."""
        self._playback.update()
        if not self._playback.playing:
            self._timer.stop()
        self._sync()

    def _sync(self) -> None:
        """Controls from the model; frame_changed when its frame moved."""
        frame = self._playback.frame
        changed = frame != self._frame
        self._frame = frame
        self._update_controls()
        if changed:
            self._show_video()
            self.frame_changed.emit(frame)

    # -- video ----------------------------------------------------------------------------

    @property
    def video_kinds(self) -> tuple[str, ...]:
        """The kinds of the videos recorded beside the recording under review."""
        return tuple(self._readers)

    @property
    def video_kind(self) -> str | None:
        """The video shown (None without one)."""
        return self.video_box.currentData()

    def set_video_kind(self, kind: str) -> None:
        index = self.video_box.findData(kind)
        if index >= 0:
            self.video_box.setCurrentIndex(index)

    def _open_videos(self, path: Path | None) -> None:
        """The readers of the videos beside the take at ``path``; one that cannot be read
        is said in the video view (and the others still show)."""
        self._close_videos()
        problems = []
        if path is not None and path.suffix == TAKE_SUFFIX:
            for kind, video in video_paths(path).items():
                try:
                    reader = VideoReader(video)
                except KinectError as exc:
                    problems.append(str(exc))
                    continue
                problems += reader.warnings
                self._readers[kind] = reader
        self._video_problems = problems
        with QtCore.QSignalBlocker(self.video_box):
            self.video_box.clear()
            for kind in self._readers:
                self.video_box.addItem(f"{KIND_LABELS.get(kind, kind)} video", kind)
        self.video_box.setVisible(len(self._readers) > 1)
        self._show_video()

    def _close_videos(self) -> None:
        readers, self._readers = self._readers, {}
        for reader in readers.values():
            reader.close()

    def _show_video(self) -> None:
        """The video frame recorded at the time of the skeleton frame showing."""
        reader = self._readers.get(self.video_box.currentData())
        motion = self._motion
        if reader is None or motion is None or motion.n_frames == 0:
            problems = self._video_problems
            self.video_view.show_message("\n".join(problems) if problems else NO_VIDEO_MESSAGE)
            return
        time_s = float(motion.times_s[self._frame])
        try:
            image = reader.frame_at(time_s)
        except KinectError as exc:
            self.video_view.show_message(str(exc))
            return
        if image is None:
            self.video_view.show_message("The video starts later than this frame")
            return
        overlay = NO_OVERLAY
        if reader.camera is not None:
            overlay = overlay_on(reader.camera, motion.joint_set.parents,
                                 motion.positions_m[self._frame], motion.states[self._frame],
                                 image_size=(image.width, image.height))
        self.video_view.show_image(image, overlay)

    def _slider_moved(self, value: int) -> None:
        self.seek(value)

    def _marker_dragged(self) -> None:
        if self._playback.n_frames:
            self.seek(self._playback.frame_at(self.marker.value()))

    def _update_controls(self) -> None:
        n = self._playback.n_frames
        for widget in (self.play_button, self.back_button, self.forward_button, self.slider,
                       self.export_button):
            widget.setEnabled(n > 0)
        if self._worker is not None:
            self.export_button.setEnabled(False)
        self.play_button.setIcon(self._pause_icon if self.is_playing else self._play_icon)
        with QtCore.QSignalBlocker(self.slider):
            self.slider.setRange(0, max(n - 1, 0))
            self.slider.setValue(self._frame)
        if n == 0:
            self.time_label.setText("no recording")
            return
        now_s = self._playback.time_of(self._frame)
        self.time_label.setText(f"{format_clock(now_s)} / {format_clock(self._playback.duration_s)} "
                                f"(frame {self._frame + 1}/{n})")
        if not self.marker.moving:
            with QtCore.QSignalBlocker(self.marker):
                self.marker.setValue(now_s)

    def _update_plot(self) -> None:
        motion = self._motion
        joint = self.joint_box.currentIndex()
        if motion is None or joint < 0 or motion.n_frames == 0:
            for curve in self.curves.values():
                curve.setData([], [])
            self.plot.setTitle(None)
            return
        body = self.body_box.currentData() or 0
        p = motion.positions_m[:, body, joint].astype(np.float64)
        # A missing joint is a gap in the curve, not a line to a stale value.
        p[motion.states[:, body, joint] == NOT_TRACKED] = np.nan
        times_rel_s = motion.times_s - motion.times_s[0]
        for k, (axis, _) in enumerate(AXIS_PENS):
            self.curves[axis].setData(times_rel_s, p[:, k], connect="finite")
        self.plot.setXRange(0.0, motion.duration_s, padding=0.02)
        label = body_label(body, motion.meta.get("body_names"))
        self.plot.setTitle(f"<span style='color:{body_hex(body)}'>{label}</span>: "
                           f"{self.joint_box.currentText()}")

    # -- export -------------------------------------------------------------------------------

    def export_bvh(self) -> None:
        """Ask for the options, then convert in the background (module docstring)."""
        if self._motion is None or self._worker is not None:
            return
        folder = self._takes_dir() if self._takes_dir is not None else None
        dialog = ExportDialog(self.settings, self, folder=folder)
        if dialog.exec() != QtWidgets.QDialog.DialogCode.Accepted:
            return
        self.start_export(dialog.folder(), dialog.options())

    def start_export(self, folder: Path, options: dict) -> bool:
        """Convert the motion into ``folder`` (created if missing) with the pipeline
        ``options``; True when the conversion started.

        Over existing files the user chooses first (:meth:`_ask_existing`):
        Replace, Keep both (the next free name, ``NAME-2``...) or Cancel.
        """
        if self._motion is None or self._worker is not None:
            return False
        folder = Path(folder)
        stem = self._name
        n_dancers = len(dancers(self._motion))
        taken = [p for p in bvh_paths(folder, stem, n_dancers) if p.exists()]
        overwrite = False
        if taken:
            other = free_stem(folder, stem, n_dancers)
            choice = self._ask_existing(taken, bvh_paths(folder, other, n_dancers))
            if choice == CANCEL:
                return False
            overwrite = choice == REPLACE
            stem = stem if overwrite else other
        self._created = None
        if not folder.is_dir():
            try:
                folder.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                self._export_error(str(ConvertError(
                    f"cannot create the folder: {exc.strerror or exc}", path=folder)))
                return False
            self._created = folder
        self._start_worker(folder, stem, options, overwrite=overwrite)
        return True

    def _ask_existing(self, taken: list[Path], instead: list[Path]) -> str:
        """Replace, Keep both or Cancel, asked before converting over ``taken``;
        ``instead`` are the names Keep both writes."""
        folder = taken[0].parent
        names = ", ".join(p.name for p in taken)
        verb, them = ("exists", "it") if len(taken) == 1 else ("exist", "them")
        return ask(self, "Export BVH", f"{names} already {verb} in {folder}.",
                   f"Replace {them}, or keep both and write "
                   + ", ".join(p.name for p in instead) + "?",
                   [("Replace", ButtonRole.DestructiveRole, REPLACE),
                    ("Keep both", ButtonRole.AcceptRole, KEEP_BOTH)], default=KEEP_BOTH,
                   cancel=CANCEL)

    def _start_worker(self, folder: Path, stem: str, options: dict, *, overwrite: bool) -> None:
        """The one place that runs the conversion: a worker and its progress dialog."""
        # A take's exports are checksummed into its journal, as its own BVH files are.
        take = self._path if self._path is not None and self._path.suffix == TAKE_SUFFIX else None
        worker = conversion_worker(self._motion, folder, name=stem, options=options,
                                   overwrite=overwrite, fixity_take=take)
        self._progress = WorkerProgress(worker, "Export BVH", "Converting…", self)
        # Bound methods of this QObject: Qt queues the worker's signals to the UI thread.
        worker.returned.connect(self._export_finished)
        worker.errored.connect(self._export_failed)
        worker.finished.connect(self._export_done)
        self._worker, self._export_label = worker, folder / stem
        self._update_controls()
        start_worker(worker)

    def _export_finished(self, results: list) -> None:
        self._close_progress()
        paths = [r.path for r in results]
        self.exported.emit(paths)
        if not self._closing:
            created = f"Created the folder {self._created}. " if self._created else ""
            filled = fill_summary(results)
            QtWidgets.QMessageBox.information(
                self, "Export BVH", created + "Wrote " + ", ".join(map(str, paths))
                + (f"\n\nFilled where the sensor lost joints: {filled}" if filled else ""))

    def _export_failed(self, exc: Exception) -> None:
        if isinstance(exc, WorkerBug):
            log.error("export failed: %s", exc.traceback)
        self._close_progress()
        self._export_error(error_line(exc, self._export_label))

    def _close_progress(self) -> None:
        progress, self._progress = self._progress, None
        if progress is not None:
            progress.done_with_worker()

    def _export_done(self) -> None:
        """The worker's last signal, however it ended: no dialog left, export possible again."""
        self._close_progress()
        self._worker = None
        self._update_controls()

    def _export_error(self, message: str) -> None:
        self.export_failed.emit(message)
        if not self._closing:
            QtWidgets.QMessageBox.warning(self, "Export BVH", message)

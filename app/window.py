"""The main window: live viewport, preview, record/stop panel, the Library pane and review.

The window owns no capture logic: it receives a :class:`CaptureController`
(the model) and subscribes to its signals.  The capture thread never touches
widgets; a paint timer on the UI thread takes the latest frame and draws it.

What the window guarantees a studio:

- the Source box and the status bar always name what is actually playing
  (:func:`app.capture.source_label`), and a review says which file it shows;
- one takes folder per session (:attr:`CaptureController.takes_dir`), shown
  in Settings and used by every dialog, its catalogue in the Library pane;
- a take under review names its dancers as the library does (the take's
  header with its journal's edits), and follows an edit made meanwhile;
- quitting while a take is recorded or converted asks what to do, and a
  take never converted is converted at the next start;
- a non-fatal finding (a recovered take, a truncated BVH read in part, the
  units guessed for a BVH) is shown once per file.
"""

from __future__ import annotations

import dataclasses
import logging
from pathlib import Path

from PySide6 import QtCore, QtGui, QtWidgets

from app.capture import DEMO, DEVICE, CaptureController, bvh_files_of, source_label
from app.image_view import ImageView
from app.preview import PreviewPane
from app.record_panel import RecordPanel
from app.review import SHORTCUTS as REVIEW_SHORTCUTS
from app.review import ReviewPane
from app.settings import Settings, SettingsDialog
from app.library import LibraryPane
from app.text import format_clock
from app.viewport import ARMED, COUNTDOWN, IDLE, RECORDING, WAITING, SkeletonView
from app.workers import WorkerBug, cleanup_worker, error_line, start_worker, wait_for_workers
from convert.cleanup.live import LiveFilter
from convert.errors import DancecapError
from kinect.library import take_metadata
from kinect.library.metadata import dancer_names
from kinect.recordings import open_recording
from kinect.session import AutoState
from kinect.take import TAKE_SUFFIX
from kinect.view_hints import hints as view_hints

log = logging.getLogger(__name__)

PAINT_INTERVAL_MS = 15          # ~60 Hz: the display rate, not the sensor's
OPEN_FILTER = ("Recordings (*.ktake *.bvh *.txt *.csv);;Takes (*.ktake);;BVH (*.bvh);;All files (*)")
# A source can also be an OpenNI2 recording, played with its depth (and colour) images.
REPLAY_FILTER = ("Recordings (*.ktake *.oni *.bvh *.txt *.csv);;Takes (*.ktake);;"
                 "OpenNI2 recordings (*.oni);;BVH (*.bvh);;All files (*)")
CHOOSE_FILE = "choose"
MIN_WINDOW_SIZE = (960, 600)
# The docks give way before the 3D views: at most this share of the window each.
RECORD_DOCK_SHARE, LIBRARY_DOCK_SHARE = 0.26, 0.24
APP_SHORTCUTS = (("Ctrl+R", "Start / stop recording (or cancel the countdown)"),
                 ("Ctrl+O", "Open a take, dataset or BVH file for review"),
                 ("Ctrl+Q", "Quit (asks first while recording or converting)"),
                 ("Ctrl+F", "Library: search the takes"),
                 ("Enter", "Library: review the take"),
                 ("F2 or double-click", "Library: edit the title, dance or place in place"),
                 ("Ctrl+I", "Library: every detail of the take, with its history"),
                 ("Ctrl+E", "Library: export the selected takes"),
                 ("F5", "Library: refresh the catalogue from the files"),
                 ("Delete", "Move the selected takes to the trash"),
                 ("Ctrl+Z", "Undo the last delete"),
                 ("Escape", "Back to live from a review"))


class MainWindow(QtWidgets.QMainWindow):
    """dancecap's window; ``controller`` provides frames, recording and conversion."""

    def __init__(self, controller: CaptureController, settings: Settings, parent=None):
        super().__init__(parent)
        self.controller = controller
        self.settings = settings
        self.last_error: str | None = None
        self.notices: list[str] = []  # every non-fatal finding of the session, in order
        self._notices_shown: set[str] = set()
        self._last_serial = -1
        self._reviewing: Path | None = None
        self._review_units: str | None = None
        self._quitting = False
        self._quit_progress: QtWidgets.QProgressDialog | None = None
        self._cleanup_worker = None
        self._live_filter: LiveFilter | None = None
        self._review_header_meta: dict | None = None  # the take's own, before the journal's names
        self.setWindowTitle("dancecap")
        self.setMinimumSize(*MIN_WINDOW_SIZE)
        self.resize(1280, 800)

        self.live_view = SkeletonView()
        self.live_view.setMinimumSize(320, 240)
        self.image_view = ImageView(preferred_kind=settings.image_kind, hints=view_hints)
        self.image_view.kind_changed.connect(self._image_kind_chosen)
        self.preview = PreviewPane(profile=settings.profile, units=settings.units,
                                   method=settings.method)
        self.review = ReviewPane(settings, takes_dir=lambda: controller.takes_dir)
        self.review.setVisible(False)
        self.record_panel = RecordPanel(controller, settings)
        self.library_pane = LibraryPane(controller, settings)

        # The sensor's image (a review's video in its place) over the preview: the 3D
        # view keeps its width.
        self.image_stack = QtWidgets.QStackedWidget()
        self.image_stack.addWidget(self.image_view)
        self.image_stack.addWidget(self.review.video_view)
        self.image_stack.setVisible(settings.image_view)
        right = QtWidgets.QSplitter(QtCore.Qt.Orientation.Vertical)
        right.addWidget(self.image_stack)
        right.addWidget(self.preview)
        right.setChildrenCollapsible(False)
        right.setSizes([300, 300])
        top = QtWidgets.QSplitter(QtCore.Qt.Orientation.Horizontal)
        top.addWidget(self.live_view)
        top.addWidget(right)
        top.setStretchFactor(0, 1)
        top.setStretchFactor(1, 1)
        top.setChildrenCollapsible(False)
        top.setSizes([560, 600])
        central = QtWidgets.QSplitter(QtCore.Qt.Orientation.Vertical)
        central.addWidget(top)
        central.addWidget(self.review)
        central.setChildrenCollapsible(False)
        central.setStretchFactor(0, 3)
        central.setStretchFactor(1, 1)
        central.setSizes([560, 240])
        self.setCentralWidget(central)

        scroll = QtWidgets.QScrollArea()
        scroll.setWidget(self.record_panel)
        scroll.setWidgetResizable(True)
        scroll.setFrameShape(QtWidgets.QFrame.Shape.NoFrame)
        scroll.setHorizontalScrollBarPolicy(QtCore.Qt.ScrollBarPolicy.ScrollBarAlwaysOff)
        self.record_dock = QtWidgets.QDockWidget("Record", self)
        self.record_dock.setObjectName("record_dock")
        self.record_dock.setFeatures(QtWidgets.QDockWidget.DockWidgetFeature.DockWidgetMovable
                                     | QtWidgets.QDockWidget.DockWidgetFeature.DockWidgetClosable)
        self.record_dock.setWidget(scroll)
        self.addDockWidget(QtCore.Qt.DockWidgetArea.RightDockWidgetArea, self.record_dock)
        self.library_dock = QtWidgets.QDockWidget("Library", self)
        self.library_dock.setObjectName("library_dock")
        self.library_dock.setFeatures(self.record_dock.features())
        self.library_dock.setWidget(self.library_pane)
        self.addDockWidget(QtCore.Qt.DockWidgetArea.BottomDockWidgetArea, self.library_dock)
        self.resizeDocks([self.record_dock], [330], QtCore.Qt.Orientation.Horizontal)
        self.resizeDocks([self.library_dock], [170], QtCore.Qt.Orientation.Vertical)

        self._build_toolbar()
        self._build_menus()
        self._build_status_bar()

        c = controller
        c.error.connect(self.show_error)
        c.notice.connect(self.show_notice)
        c.status_changed.connect(self._update_status)
        c.source_changed.connect(self._source_changed)
        c.recording_changed.connect(self._recording_changed)
        c.recording_progress.connect(self._show_recording_progress)
        for signal in (c.countdown_tick, c.countdown_cancelled):
            signal.connect(self._update_capture_state)
            signal.connect(self._update_status)
        c.auto_state_changed.connect(self._update_capture_state)
        c.conversion_finished.connect(self._conversion_finished)
        c.conversion_finished.connect(self._quit_when_converted)
        c.conversion_failed.connect(self._quit_when_converted)
        c.conversion_cancelled.connect(self._quit_when_converted)
        c.takes_dir_changed.connect(self._takes_dir_changed)
        c.reference_changed.connect(self._reference_changed)
        self.library_pane.review_requested.connect(self.open_for_review)
        self.library_pane.message.connect(lambda text: self.statusBar().showMessage(text, 10000))
        self.library_pane.notice.connect(self._library_notice)
        self.library_pane.error.connect(self.show_error)
        self.library_pane.metadata_changed.connect(self._metadata_changed)
        self.review.frame_changed.connect(self._show_review_frame)
        self.review.exported.connect(self._exported)
        self.review.units_changed.connect(self._review_units_changed)
        for name_edit in self.record_panel.name_edits:
            name_edit.textChanged.connect(self._body_names_changed)

        self._paint_timer = QtCore.QTimer(self)
        self._paint_timer.setInterval(PAINT_INTERVAL_MS)
        self._paint_timer.timeout.connect(self._paint_latest)
        self._paint_timer.start()
        self._status_timer = QtCore.QTimer(self)
        self._status_timer.setInterval(500)
        self._status_timer.timeout.connect(self._update_status)
        self._status_timer.start()
        self._update_capture_state()

    # -- building ---------------------------------------------------------------------------

    def _build_toolbar(self) -> None:
        bar = self.addToolBar("Main")
        bar.setObjectName("main_toolbar")
        bar.setMovable(False)
        bar.addWidget(QtWidgets.QLabel(" Source: "))
        self.source_box = QtWidgets.QComboBox()
        self.source_box.setSizeAdjustPolicy(QtWidgets.QComboBox.SizeAdjustPolicy.AdjustToContents)
        self.source_box.setToolTip("What the live view shows and a recording records")
        self.source_box.activated.connect(self._source_chosen)
        bar.addWidget(self.source_box)
        self._fill_source_box()
        bar.addSeparator()
        for label, slot in (("Front", self.live_view.view_front), ("Side", self.live_view.view_side),
                            ("Top", self.live_view.view_top), ("Reset", self.live_view.reset_view)):
            bar.addAction(label, slot)
        self.follow_action = bar.addAction("Follow")
        self.follow_action.setCheckable(True)
        self.follow_action.setToolTip("Keep the dancers framed as they move")
        self.follow_action.setChecked(self.settings.follow_dancers)
        self.follow_action.toggled.connect(self._follow_toggled)
        self.live_view.set_follow(self.settings.follow_dancers)
        bar.addSeparator()
        self.back_to_live_action = bar.addAction("Back to live", self.back_to_live)
        self.back_to_live_action.setShortcut(QtGui.QKeySequence(QtCore.Qt.Key.Key_Escape))
        self.back_to_live_action.setVisible(False)

    def _build_menus(self) -> None:
        app_shortcut = QtCore.Qt.ShortcutContext.ApplicationShortcut
        file_menu = self.menuBar().addMenu("&File")
        open_action = file_menu.addAction("&Open for review…", self._open_dialog)
        open_action.setShortcut(QtGui.QKeySequence.StandardKey.Open)
        file_menu.addAction("Open &takes folder", self.library_pane.open_folder)
        file_menu.addAction("&Settings…", self._settings_dialog)
        file_menu.addSeparator()
        self.quit_action = file_menu.addAction("&Quit", self.close)
        self.quit_action.setShortcut(QtGui.QKeySequence("Ctrl+Q"))
        self.quit_action.setShortcutContext(app_shortcut)

        edit_menu = self.menuBar().addMenu("&Edit")
        pane = self.library_pane
        pane.undo_action.setShortcut(QtGui.QKeySequence.StandardKey.Undo)
        pane.undo_action.setShortcutContext(QtCore.Qt.ShortcutContext.WindowShortcut)
        edit_menu.addAction(pane.undo_action)
        edit_menu.addAction(pane.delete_action)

        library_menu = self.menuBar().addMenu("&Library")
        pane.find_action.setShortcutContext(QtCore.Qt.ShortcutContext.WindowShortcut)
        for action in (pane.find_action, pane.details_action, pane.export_action):
            library_menu.addAction(action)
        library_menu.addSeparator()
        library_menu.addAction(pane.verify_action)
        library_menu.addAction(pane.refresh_action)

        record_menu = self.menuBar().addMenu("&Record")
        self.record_action = record_menu.addAction("Start/stop &recording", self.toggle_recording)
        # Ctrl+R works from anywhere in the window, even while typing a title.
        self.record_action.setShortcut(QtGui.QKeySequence("Ctrl+R"))
        self.record_action.setShortcutContext(app_shortcut)

        view_menu = self.menuBar().addMenu("&View")
        for label, slot in (("&Front", self.live_view.view_front), ("&Side", self.live_view.view_side),
                            ("&Top", self.live_view.view_top), ("&Reset", self.live_view.reset_view)):
            view_menu.addAction(label, slot)
        view_menu.addAction(self.follow_action)
        self.image_action = view_menu.addAction("Camera &image")
        self.image_action.setCheckable(True)
        self.image_action.setToolTip("The sensor's depth or colour image beside the 3D view")
        self.image_action.setChecked(self.settings.image_view)
        self.image_action.toggled.connect(self._image_view_toggled)
        view_menu.addSeparator()
        view_menu.addAction(self.record_dock.toggleViewAction())
        view_menu.addAction(self.library_dock.toggleViewAction())

        help_menu = self.menuBar().addMenu("&Help")
        help_menu.addAction("&Keyboard shortcuts", self.show_shortcuts)

    def _build_status_bar(self) -> None:
        self.status_labels = {}
        for key in ("source", "fps", "dropped", "dancers", "recording", "video"):
            label = QtWidgets.QLabel()
            label.setContentsMargins(6, 0, 6, 0)
            self.statusBar().addPermanentWidget(label)
            self.status_labels[key] = label
        self._update_status()
        self._show_recording_progress(0.0, 0)

    # -- the source ---------------------------------------------------------------------------

    def _fill_source_box(self) -> None:
        """Demo, Kinect, the file playing now (if one is), "Replay a file…"; the current
        source selected."""
        spec = self.controller.source_spec
        box = self.source_box
        with QtCore.QSignalBlocker(box):
            box.clear()
            box.addItem(source_label(DEMO), DEMO)
            box.addItem(source_label(DEVICE), DEVICE)
            if spec not in (None, DEMO, DEVICE):
                box.addItem(f"File: {source_label(spec)}", spec)
                box.setItemData(2, spec, QtCore.Qt.ItemDataRole.ToolTipRole)
            box.addItem("Replay a file…", CHOOSE_FILE)
            index = box.findData(spec) if spec is not None else -1
            box.setCurrentIndex(max(index, 0) if spec is not None else -1)

    def _source_chosen(self, index: int) -> None:
        kind = self.source_box.itemData(index)
        try:
            if kind == CHOOSE_FILE:
                path, _ = QtWidgets.QFileDialog.getOpenFileName(
                    self, "Replay a recording", str(self.controller.takes_dir), REPLAY_FILTER)
                if path:
                    self.controller.open_source(Path(path))
            elif kind != self.controller.source_spec:
                self.controller.open_source(kind)
        finally:
            # Whatever happened (cancelled, refused, fell back to the demo): name what plays.
            self._fill_source_box()

    def _source_changed(self, source) -> None:
        self._last_serial = -1
        self._live_filter = None  # a new source starts the filter over
        self._fill_source_box()
        if not self._reviewing:
            self.preview.set_joint_set(source.joint_set)
        self.image_view.set_sources(source, self.controller.reference_source)
        self.live_view.clear_history()
        self._update_status()

    def _reference_changed(self, reference) -> None:
        if self.controller.source is not None:
            self.image_view.set_sources(self.controller.source, reference)

    # -- live display -----------------------------------------------------------------------

    def _paint_latest(self) -> None:
        if self._reviewing:
            return
        latest = self.controller.latest()
        if latest is None:
            return
        frame, serial = latest
        joint_set = self.controller.source.joint_set
        # Images come at their own pace (a webcam's is not the sensor's): looked at every tick.
        self.image_view.show_latest(frame, joint_set.parents)
        if serial == self._last_serial:
            return
        self._last_serial = serial
        smoothed = None
        if self.settings.live_filter:
            if self._live_filter is None or self._live_filter.joint_set is not joint_set:
                self._live_filter = LiveFilter(joint_set)
            # Display only: the recorder takes the raw frames from the source itself.
            smoothed = self._live_filter.update(frame.time_s, frame.positions_m, frame.states,
                                                frame.body_ids)
        shown = frame.positions_m if smoothed is None else smoothed
        self.live_view.set_layer("raw", joint_set.parents, shown, frame.states,
                                 joint_names=joint_set.names)
        self.preview.show_live(frame, smoothed)

    def _follow_toggled(self, on: bool) -> None:
        self.settings.follow_dancers = on
        self.live_view.set_follow(on)

    def _image_view_toggled(self, on: bool) -> None:
        self.settings.image_view = on
        self.image_stack.setVisible(on)

    def _image_kind_chosen(self, kind: str) -> None:
        self.settings.image_kind = kind

    def _body_names_changed(self, *_) -> None:
        if not self._reviewing:
            names = self.controller.body_names
            self.live_view.set_body_names(names)
            self.preview.set_body_names(names)
            self.image_view.set_body_names(names)

    # -- recording ---------------------------------------------------------------------------

    def toggle_recording(self) -> None:
        """Ctrl+R: during a review, back to live first (the live source is what records)."""
        if self._reviewing and not (self.controller.is_recording or self.controller.is_counting_down):
            self.back_to_live()
            self.statusBar().showMessage(f"Back to live to record {self.controller.source_label}",
                                         8000)
        self.controller.toggle_recording()

    def _recording_changed(self, recording: bool) -> None:
        self._update_capture_state()
        self._update_status()

    def _update_capture_state(self, *_) -> None:
        c = self.controller
        if c.is_recording:
            self.live_view.set_capture_state(RECORDING, elapsed_s=c.recording_elapsed_s)
        elif c.is_counting_down:
            self.live_view.set_capture_state(COUNTDOWN, seconds_left=c.countdown_left)
        else:
            self.live_view.set_capture_state({AutoState.ARMED: ARMED,
                                              AutoState.WAITING_CLEAR: WAITING}.get(c.auto_state, IDLE))

    def _show_recording_progress(self, elapsed_s: float, frames: int) -> None:
        """The one place the status bar's recording figures come from (the panel shows the
        same signal's numbers)."""
        c = self.controller
        if c.is_counting_down:
            text = f"countdown {c.countdown_left}"
        elif c.is_recording:
            text = f"● REC {format_clock(elapsed_s)}, {frames} frames"
            self.live_view.set_capture_state(RECORDING, elapsed_s=elapsed_s)
        else:
            text = "not recording"
        self.status_labels["recording"].setText(text)
        videos = c.video_counts if (c.is_recording or c.recording_frames) else []
        self.status_labels["video"].setText(", ".join(
            f"{kind} video {written} frames, {dropped} dropped"
            for kind, written, dropped in videos))
        self.status_labels["video"].setVisible(bool(videos))

    def _update_status(self, *_) -> None:
        c = self.controller
        source = c.source
        labels = self.status_labels
        live = "none" if source is None else f"{c.source_label} ({source.status.state.name.lower()})"
        if self._reviewing is not None:
            labels["source"].setText(f"Reviewing {self._reviewing.name} · live: {live}")
        else:
            labels["source"].setText(f"Source: {live}")
        labels["fps"].setText(f"{c.measured_fps:.1f} fps")
        labels["dropped"].setText(f"dropped {c.frames_dropped}")
        labels["dancers"].setText(f"dancers {c.dancers_tracked}")
        if not c.is_recording:
            self._show_recording_progress(c.recording_elapsed_s, c.recording_frames)

    # -- review -----------------------------------------------------------------------------

    def _open_dialog(self) -> None:
        path, _ = QtWidgets.QFileDialog.getOpenFileName(self, "Open a recording for review",
                                                        str(self.controller.takes_dir), OPEN_FILTER)
        if path:
            self.open_for_review(Path(path))

    def open_for_review(self, path: Path, *, units: str | None = None) -> bool:
        """Show a take, dataset or BVH file in the review pane (capture goes on behind).

        A truncated BVH loads its complete frames; what was found (and the
        units guessed for a BVH) is shown once per file.  ``units`` overrides
        the guess for a BVH.  Returns whether the file opened.
        """
        path = Path(path)
        notices: list[str] = []
        try:
            motion = open_recording(path, strict=False, report=notices.append, bvh_units=units)
        except (DancecapError, OSError) as exc:
            self.show_error(error_line(exc, path))
            return False
        for text in notices:
            self.show_notice(text)
        self._reviewing = path
        self._review_units = units
        self._review_header_meta = motion.meta
        if path.name.endswith(TAKE_SUFFIX):
            motion = dataclasses.replace(motion, meta={**motion.meta, "body_names":
                                                       self._library_names(path, motion.meta,
                                                                           motion.n_bodies)})
        self.review.setVisible(True)
        self.image_stack.setCurrentWidget(self.review.video_view)
        self.back_to_live_action.setVisible(True)
        self.review.set_motion(motion, path=path, bvh_units=units)
        names = motion.meta.get("body_names") or []
        self.live_view.set_body_names(names)
        self.live_view.clear_history()
        self.preview.set_joint_set(motion.joint_set)
        self.preview.set_body_names(names)
        self.preview.set_recorded(motion, bvh_files_of(path))
        self._start_review_cleanup(motion)
        self._show_review_frame(0)
        self.live_view.reset_view()
        self._update_status()
        self.review.setFocus()  # the playback keys work at once
        return True

    def _library_names(self, take: Path, header_meta: dict, n_slots: int) -> list[str]:
        """The dancers' names of ``take`` as the library knows them (its header's, with
        its journal's edits); a journal's damaged lines are said once."""
        md, problems = take_metadata(take, header_meta)
        for text in problems:
            self.show_notice(text)
        return dancer_names(md, n_slots)

    def _metadata_changed(self, take: Path) -> None:
        """A take's metadata was edited in the library: a review of it says the new names."""
        motion = self.review.motion
        if (self._reviewing is None or motion is None or self._review_header_meta is None
                or Path(take).absolute() != self._reviewing.absolute()):
            return
        names = self._library_names(Path(take), self._review_header_meta, motion.n_bodies)
        self.review.set_body_names(names)
        self.live_view.set_body_names(names)
        # The preview draws a reviewed motion with its own meta["body_names"], set just above.
        self.preview.set_body_names(self.controller.body_names)

    def _start_review_cleanup(self, motion) -> None:
        """With cleanup on, clean the recording under review in the background, as a
        conversion would: the preview then measures the BVH against it and the timeline
        marks the repairs."""
        self._stop_review_cleanup()
        if not self.settings.clean or motion.n_frames == 0:
            return
        worker = cleanup_worker(motion)
        # Bound methods of this QObject, so that Qt queues the worker's signals to the UI thread.
        worker.returned.connect(self._review_cleaned)
        worker.errored.connect(self._review_cleanup_failed)
        self._cleanup_worker = worker
        start_worker(worker)

    def _stop_review_cleanup(self) -> None:
        worker, self._cleanup_worker = self._cleanup_worker, None
        if worker is not None:
            worker.quit()

    def _review_cleaned(self, result: tuple) -> None:
        motion, results = result
        if self.review.motion is not motion:
            return  # another recording is under review now
        summaries = [f"dancer {k}: {report.summary() or 'nothing to repair'}"
                     for k, (_, report) in enumerate(results.values(), 1)]
        summary = "; ".join(summaries)
        marks = sorted(m for _, report in results.values() for m in report.marks)
        reports = [report for _, report in results.values()]
        self.preview.set_cleaned(motion, {body: positions for body, (positions, _) in results.items()},
                                 frame_change=reports[0].frame_change if reports else None)
        self.review.set_marks(marks, summary)

    def _review_cleanup_failed(self, exc: Exception) -> None:
        if isinstance(exc, WorkerBug):
            log.error("cleanup failed: %s", exc.traceback)
        self.statusBar().showMessage(f"Cleanup of the recording failed: {error_line(exc, 'review')}",
                                     15000)

    def _review_units_changed(self, units: str) -> None:
        if self._reviewing is not None:
            self.open_for_review(self._reviewing, units=units)

    def back_to_live(self) -> None:
        if self._reviewing is None:
            return
        self.review.pause()
        self._stop_review_cleanup()
        self._reviewing = None
        self.review.setVisible(False)
        self.image_stack.setCurrentWidget(self.image_view)
        self.back_to_live_action.setVisible(False)
        if self.controller.source is not None:
            self.preview.set_joint_set(self.controller.source.joint_set)
        self.live_view.clear_history()
        self._body_names_changed()
        self._last_serial = -1
        self._update_status()

    @property
    def reviewing(self) -> Path | None:
        """The file under review (None when live)."""
        return self._reviewing

    def _show_review_frame(self, index: int) -> None:
        motion = self.review.motion
        if motion is None or self._reviewing is None:
            return
        frame = motion.frame(index)
        self.live_view.set_layer("raw", motion.joint_set.parents, frame.positions_m, frame.states,
                                 joint_names=motion.joint_set.names)
        self.preview.show_recorded(index)

    def _exported(self, paths) -> None:
        motion = self.review.motion
        if motion is not None:
            self.preview.set_recorded(motion, list(paths))
            self.preview.show_recorded(self.review.current_frame)
        self.library_pane.refresh()

    def _conversion_finished(self, take_path, bvh_paths) -> None:
        self.statusBar().showMessage(f"Saved {Path(take_path).name} and {len(bvh_paths)} BVH "
                                     f"file(s)", 8000)

    # -- the takes folder and settings ----------------------------------------------------------------

    def _settings_dialog(self) -> None:
        dialog = SettingsDialog(self.settings, self, takes_dir=self.controller.takes_dir)
        if dialog.exec() == QtWidgets.QDialog.DialogCode.Accepted and dialog.takes_dir() is not None:
            self.controller.set_takes_dir(dialog.takes_dir())
        self.preview.profile, self.preview.units = self.settings.profile, self.settings.units
        self.preview.set_method(self.settings.method)

    def _takes_dir_changed(self, folder: Path) -> None:
        self.statusBar().showMessage(f"Takes folder: {folder}", 8000)

    def _library_notice(self, text: str) -> None:
        """What the catalogue reported (rebuilt, a take it cannot read): in the status bar
        and :attr:`notices`, without a dialog (a folder of unreadable takes would bring
        one per take)."""
        self.notices.append(text)
        self.statusBar().showMessage(text, 15000)

    # -- messages --------------------------------------------------------------------------------------

    def show_error(self, message: str) -> None:
        """One line naming the file and the place; the window and any recording carry on."""
        self.last_error = message
        box = QtWidgets.QMessageBox(QtWidgets.QMessageBox.Icon.Warning, "dancecap", message,
                                    QtWidgets.QMessageBox.StandardButton.Ok, self)
        box.setAttribute(QtCore.Qt.WidgetAttribute.WA_DeleteOnClose)
        box.setModal(False)
        box.show()

    def show_notice(self, message: str) -> None:
        """A non-fatal finding: in the status bar always, in a dialog once per finding."""
        self.notices.append(message)
        self.statusBar().showMessage(message, 15000)
        if message in self._notices_shown or message.startswith("Created the takes folder"):
            return
        self._notices_shown.add(message)
        box = QtWidgets.QMessageBox(QtWidgets.QMessageBox.Icon.Information, "dancecap", message,
                                    QtWidgets.QMessageBox.StandardButton.Ok, self)
        box.setAttribute(QtCore.Qt.WidgetAttribute.WA_DeleteOnClose)
        box.setModal(False)
        box.show()

    def show_shortcuts(self) -> QtWidgets.QDialog:
        """Help > Keyboard shortcuts: every key the window and the review pane answer."""
        dialog = QtWidgets.QDialog(self)
        dialog.setWindowTitle("Keyboard shortcuts")
        dialog.setAttribute(QtCore.Qt.WidgetAttribute.WA_DeleteOnClose)
        table = QtWidgets.QTableWidget(0, 2, dialog)
        table.setHorizontalHeaderLabels(["Keys", "What"])
        rows = [*APP_SHORTCUTS, *(("Review: " + keys, what) for keys, what in REVIEW_SHORTCUTS)]
        table.setRowCount(len(rows))
        for row, (keys, what) in enumerate(rows):
            table.setItem(row, 0, QtWidgets.QTableWidgetItem(keys))
            table.setItem(row, 1, QtWidgets.QTableWidgetItem(what))
        table.verticalHeader().setVisible(False)
        table.horizontalHeader().setStretchLastSection(True)
        table.resizeColumnToContents(0)
        table.setEditTriggers(QtWidgets.QAbstractItemView.EditTrigger.NoEditTriggers)
        layout = QtWidgets.QVBoxLayout(dialog)
        layout.addWidget(table)
        buttons = QtWidgets.QDialogButtonBox(QtWidgets.QDialogButtonBox.StandardButton.Close)
        buttons.rejected.connect(dialog.reject)
        layout.addWidget(buttons)
        dialog.resize(520, 420)
        dialog.show()
        self.shortcuts_dialog = dialog
        return dialog

    # -- quitting ----------------------------------------------------------------------------------------

    def quit_question(self) -> QtWidgets.QMessageBox | None:
        """The question Ctrl+Q asks while a take is recorded or converted (None otherwise).

        Its buttons carry ``role`` properties: "now" (stop, save, convert, then
        quit), "later" (stop, save, convert at the next start, quit now) and
        "cancel".
        """
        c = self.controller
        if not (c.is_recording or c.is_counting_down or c.is_converting):
            return None
        if c.is_recording:
            what = (f"A take is being recorded ({format_clock(c.recording_elapsed_s)}, "
                    f"{c.recording_frames} frames). It will be stopped and saved.")
        elif c.is_counting_down:
            what = "The countdown will be cancelled; nothing has been recorded yet."
        else:
            waiting = len(c.queued_takes) + (c.converting_take is not None)
            what = f"{waiting} take(s) are being converted to BVH; the takes are saved."
        box = QtWidgets.QMessageBox(QtWidgets.QMessageBox.Icon.Question, "Quit dancecap",
                                    what + "\n\nWhen should the BVH files be made?", parent=self)
        now = box.addButton("Convert now, then quit", QtWidgets.QMessageBox.ButtonRole.AcceptRole)
        later = box.addButton("Quit; convert at next start",
                              QtWidgets.QMessageBox.ButtonRole.DestructiveRole)
        cancel = box.addButton(QtWidgets.QMessageBox.StandardButton.Cancel)
        for button, role in ((now, "now"), (later, "later"), (cancel, "cancel")):
            button.setProperty("role", role)
        box.setDefaultButton(cancel)
        box.setEscapeButton(cancel)
        return box

    def close_now(self) -> None:
        """Close without asking, as the "convert at next start" answer does (for the
        end of a session that nobody watches: a benchmark, a test's teardown)."""
        self._quitting = True
        self.close()

    def resizeEvent(self, event: QtGui.QResizeEvent) -> None:
        super().resizeEvent(event)
        width, height = event.size().width(), event.size().height()
        if self.record_dock.width() > RECORD_DOCK_SHARE * width:
            self.resizeDocks([self.record_dock], [int(RECORD_DOCK_SHARE * width)],
                             QtCore.Qt.Orientation.Horizontal)
        if self.library_dock.height() > LIBRARY_DOCK_SHARE * height:
            self.resizeDocks([self.library_dock], [int(LIBRARY_DOCK_SHARE * height)],
                             QtCore.Qt.Orientation.Vertical)

    def closeEvent(self, event: QtGui.QCloseEvent) -> None:
        if not self._quitting:
            box = self.quit_question()
            if box is not None:
                box.exec()
                role = box.clickedButton().property("role") if box.clickedButton() else "cancel"
                if role == "cancel":
                    event.ignore()
                    return
                if role == "now":
                    event.ignore()
                    self._convert_then_quit()
                    return
        self._quitting = True
        self._paint_timer.stop()
        self._status_timer.stop()
        self._stop_review_cleanup()
        self.review.shutdown()
        self.library_pane.shutdown()
        self.image_view.shutdown()
        self.controller.shutdown()
        wait_for_workers()
        super().closeEvent(event)

    def _convert_then_quit(self) -> None:
        """Stop and save the take, wait for every conversion with a progress dialog, quit."""
        c = self.controller
        c.stop_recording()
        if not c.is_converting:
            self._finish_quit()
            return
        progress = QtWidgets.QProgressDialog("Converting before quitting…", "Quit now", 0, 1000, self)
        progress.setWindowTitle("Quit dancecap")
        progress.setWindowModality(QtCore.Qt.WindowModality.WindowModal)
        progress.setAutoClose(False)
        progress.setAutoReset(False)
        progress.setToolTip("Quit now: the takes are kept and converted at the next start")
        progress.canceled.connect(self._finish_quit)
        c.conversion_progress.connect(self._quit_progress_step)
        self._quit_progress = progress
        progress.show()

    def _quit_progress_step(self, fraction: float, what: str) -> None:
        if self._quit_progress is not None:
            self._quit_progress.setLabelText(f"Converting before quitting: {what}")
            self._quit_progress.setValue(int(round(1000 * fraction)))

    def _quit_when_converted(self, *_) -> None:
        if self._quit_progress is not None and not self.controller.is_converting:
            self._finish_quit()

    def _finish_quit(self) -> None:
        progress, self._quit_progress = self._quit_progress, None
        if progress is not None:
            self.controller.conversion_progress.disconnect(self._quit_progress_step)
            progress.canceled.disconnect()
            progress.reset()
            progress.hide()
            progress.deleteLater()
        self._quitting = True
        self.close()


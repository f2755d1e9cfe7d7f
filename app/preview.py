"""The preview pane: the pose the BVH holds beside (or over) the raw joints, with per-joint error.

Two :class:`app.viewport.SkeletonView` side by side: ``"raw joints"`` (layer
``"raw"``) and ``"reconstructed from BVH"`` (layer ``"reconstructed"``, its
joints coloured by their error).  With *Overlay* checked, the left view
draws both layers and the right one is hidden.  A table lists each joint's
error in millimetres, worst first, each dancer named and coloured as in
every view (:func:`app.text.body_label`, :func:`app.palette.body_hex`).
When space is short the table gives way before the views.  With the paper
method a warning says its BVH is a reference, not for use (its errors reach
metres).

Where the reconstructed pose comes from (:mod:`convert.reconstruct`):

- live (:meth:`PreviewPane.show_live`): a :class:`~convert.reconstruct.LiveSolver`
  per dancer (per body id, so a new person in a slot gets a new rig) solves
  the latest frame; the pane keeps only the latest frame and solves it on its
  own paint timer, so a burst of frames costs one solve.
- recorded (:meth:`PreviewPane.set_recorded` then :meth:`PreviewPane.show_recorded`):
  each dancer's BVH file read back; motion frame i is shown with the BVH
  frame nearest ``times_s[i] - times_s[0]`` (BVH frame k is at the motion's
  first timestamp + k x frame time).  New files for the same motion (after
  an export) redraw the frame shown at once.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PySide6 import QtCore, QtGui, QtWidgets

from app.palette import body_hex
from app.text import body_label
from app.viewport import ERROR_FULL_SCALE_M, SkeletonView, error_colors
from convert.bvh import read_bvh
from convert.errors import ConvertError, DancecapError
from convert.motion import NOT_TRACKED, Frame, Motion
from convert.names import dancer_number
from convert.pipeline import METHODS
from convert.reconstruct import BvhReconstruction, LiveSolver, joint_errors_m
from convert.skeleton import JOINT_SETS, JointSet
from convert.timing import dancers

RAW, CLEANED, RECONSTRUCTED = "raw", "cleaned", "reconstructed"
LIVE_PAINT_MS = 33  # the sensor's 30 fps; the solve is the expensive part
TABLE_MIN_ROWS = 3
TABLE_MAX_SHARE = 1 / 3  # of the pane's height, when the table must give way to the views
PAPER_WARNING = "paper method: reference, not for use"
WARNING_STYLE = ("QLabel { background: #8a1c12; color: white; font-weight: bold;"
                 " padding: 3px 6px; border-radius: 3px; }")


class _ViewsFirstSplitter(QtWidgets.QSplitter):
    """Views over the error table: a window's growth goes to the views, and when the
    height is short the table gives way first, down to :data:`TABLE_MAX_SHARE`
    (or its minimum), however tall the user had dragged it."""

    def __init__(self, views: QtWidgets.QWidget, table: QtWidgets.QWidget):
        super().__init__(QtCore.Qt.Orientation.Vertical)
        self.addWidget(views)
        self.addWidget(table)
        self.setStretchFactor(0, 1)
        self.setStretchFactor(1, 0)
        self.setCollapsible(0, False)
        self.setCollapsible(1, False)

    def resizeEvent(self, event: QtGui.QResizeEvent) -> None:
        super().resizeEvent(event)
        views_px, table_px = self.sizes()
        total_px = views_px + table_px
        limit_px = max(int(total_px * TABLE_MAX_SHARE), self.widget(1).minimumSizeHint().height())
        if table_px > limit_px:
            self.setSizes([total_px - limit_px, limit_px])


class PreviewPane(QtWidgets.QWidget):
    """Raw and reconstructed skeletons with per-joint errors (module docstring).

    ``profile`` and ``units`` are those of the live solve (the motionbuilder
    profile falls back to kinect for a joint set it has no table for);
    ``method`` the conversion method (:meth:`set_method`).
    ``errors_m`` (bodies, joints) holds the errors last shown, NaN where
    unknown; ``last_error`` the last message shown to the user.
    """

    def __init__(self, parent=None, *, profile: str = "motionbuilder", units: str = "cm",
                 method: str = "exact"):
        super().__init__(parent)
        self.profile = profile
        self.units = units
        self.method = "exact"
        self._live_names: list[str] = []
        self._recorded_index = 0
        self.joint_set: JointSet | None = None
        self.errors_m: np.ndarray | None = None
        self.last_error: str | None = None
        self._solvers: dict[int, LiveSolver] = {}
        self._live_frame: tuple[Frame, np.ndarray | None] | None = None
        self._motion: Motion | None = None
        self._recorded: dict[int, BvhReconstruction] = {}
        self._live_failed = False
        # What was drawn last (frame, reconstructed, bodies), redrawn when Overlay toggles.
        self._last_drawn: tuple[Frame, np.ndarray, list[int], np.ndarray | None] | None = None
        self._cleaned: dict[int, np.ndarray] = {}
        self._recorded_to_raw: dict = {}  # body slot -> BVH positions into the raw frame
        self._live_timer = QtCore.QTimer(self)
        self._live_timer.setInterval(LIVE_PAINT_MS)
        self._live_timer.timeout.connect(self._paint_live)
        self._build()
        self.set_method(method)

    def _build(self) -> None:
        self.raw_view = SkeletonView()
        self.reconstructed_view = SkeletonView()
        self.raw_title = QtWidgets.QLabel("raw joints")
        self.reconstructed_title = QtWidgets.QLabel("reconstructed from BVH")
        self.overlay_box = QtWidgets.QCheckBox("Overlay")
        self.overlay_box.setToolTip("Draw the reconstructed skeleton over the raw joints")
        self.overlay_box.toggled.connect(self._overlay_toggled)
        self.status = QtWidgets.QLabel()
        self.status.setWordWrap(True)
        self.method_warning = QtWidgets.QLabel(f"⚠ {PAPER_WARNING}")
        self.method_warning.setStyleSheet(WARNING_STYLE)
        self.method_warning.setToolTip("The paper's method reproduces the published one; its "
                                       "BVH files are far from the joints (errors of a metre "
                                       "and more). Use the exact method for real work.")
        self.table = QtWidgets.QTableWidget(0, 3)
        self.table.setHorizontalHeaderLabels(["Dancer", "Joint", "Error (mm)"])
        self.table.verticalHeader().setVisible(False)
        self.table.setEditTriggers(QtWidgets.QAbstractItemView.EditTrigger.NoEditTriggers)
        self.table.setSelectionMode(QtWidgets.QAbstractItemView.SelectionMode.NoSelection)
        header = self.table.horizontalHeader()
        # Fixed widths: ResizeToContents re-measures every row on each setText,
        # which at 30 frames a second took most of the UI thread.
        for column in (0, 2):
            header.setSectionResizeMode(column, QtWidgets.QHeaderView.ResizeMode.Fixed)
        header.resizeSection(2, self.fontMetrics().horizontalAdvance("Error (mm)  "))
        header.setSectionResizeMode(1, QtWidgets.QHeaderView.ResizeMode.Stretch)
        row_px = self.fontMetrics().height() + 6
        self.table.verticalHeader().setDefaultSectionSize(row_px)
        self.table.setHorizontalScrollBarPolicy(QtCore.Qt.ScrollBarPolicy.ScrollBarAlwaysOff)
        self.table.setMinimumWidth(220)
        self.table.setMinimumHeight(header.sizeHint().height() + TABLE_MIN_ROWS * row_px + 4)
        self._fit_dancer_column()
        self.table.setToolTip(f"Distance between the raw joint and the BVH's; colours as in the "
                              f"view (red from {1000 * ERROR_FULL_SCALE_M:.0f} mm)")

        self._left = QtWidgets.QWidget()
        left = QtWidgets.QVBoxLayout(self._left)
        left.setContentsMargins(0, 0, 0, 0)
        header = QtWidgets.QHBoxLayout()
        header.addWidget(self.raw_title)
        header.addStretch(1)
        header.addWidget(self.overlay_box)
        left.addLayout(header)
        left.addWidget(self.raw_view, 1)
        self._right = QtWidgets.QWidget()
        right = QtWidgets.QVBoxLayout(self._right)
        right.setContentsMargins(0, 0, 0, 0)
        right.addWidget(self.reconstructed_title)
        right.addWidget(self.reconstructed_view, 1)
        views = QtWidgets.QWidget()
        row = QtWidgets.QHBoxLayout(views)
        row.setContentsMargins(0, 0, 0, 0)
        row.addWidget(self._left, 1)
        row.addWidget(self._right, 1)
        errors = QtWidgets.QWidget()
        side = QtWidgets.QVBoxLayout(errors)
        side.setContentsMargins(0, 0, 0, 0)
        side.addWidget(self.method_warning)
        side.addWidget(self.table, 1)
        side.addWidget(self.status)
        # The views get the room; the error table sits under them, worst joints first.
        self.split = _ViewsFirstSplitter(views, errors)
        layout = QtWidgets.QVBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.addWidget(self.split)

    # -- public API ---------------------------------------------------------------------------

    @property
    def overlay(self) -> bool:
        return self.overlay_box.isChecked()

    def set_overlay(self, overlay: bool) -> None:
        self.overlay_box.setChecked(bool(overlay))

    def set_method(self, method: str) -> None:
        """The conversion method in use (:data:`convert.pipeline.METHODS`); the paper's
        shows :data:`PAPER_WARNING`.  The live solve is the exact one either way."""
        if method not in METHODS:
            raise ValueError(f"unknown method {method!r} (choose from {', '.join(METHODS)})")
        self.method = method
        self.method_warning.setVisible(method == "paper")

    def set_body_names(self, names) -> None:
        """The live dancers' names by body slot (``""`` for none); a recording under
        review uses its own ``meta["body_names"]``."""
        self._live_names = [str(n) for n in names or ()]
        self._names_changed()

    def set_joint_set(self, joint_set: JointSet) -> None:
        """Start over for ``joint_set``: live solvers, recorded files and both views."""
        self._live_timer.stop()
        self.joint_set = joint_set
        self._solvers.clear()
        self._live_frame = None
        self._live_failed = False
        self._motion = None
        self._recorded = {}
        self._cleaned = {}
        self._recorded_to_raw = {}
        self._last_drawn = None
        self.errors_m = None
        self.status.clear()
        for view in (self.raw_view, self.reconstructed_view):
            view.clear_layer(CLEANED)
            view.clear_layer(RAW)
            view.clear_layer(RECONSTRUCTED)
        self.table.setRowCount(0)

    def show_live(self, frame: Frame, smoothed_m: np.ndarray | None = None) -> None:
        """Keep ``frame`` as the latest live frame; it is solved and drawn on the paint timer.

        ``smoothed_m`` (bodies, joints, 3), the live filter's output for it, is what
        is solved and measured against, drawn over the raw joints as the
        ``cleaned`` layer (None: the raw frame is)."""
        if (self.joint_set is None or self._live_failed
                or frame.positions_m.shape[1] != len(self.joint_set)):
            return
        if self._motion is not None:
            # Back from review: live frames replace the recorded take.
            self._motion, self._recorded, self._cleaned = None, {}, {}
            self._names_changed()
        self._live_frame = (frame, smoothed_m)
        if not self._live_timer.isActive():
            self._live_timer.start()

    def set_recorded(self, motion: Motion, bvh_paths: list[Path]) -> None:
        """Review ``motion`` against its BVH files, one per dancer.

        A file named ``*_dancerK.bvh`` belongs to the K-th dancer of the
        motion (:func:`convert.timing.dancers`), any other to the dancer at
        its position in ``bvh_paths``.  A file that cannot be read or does
        not fit is reported (``last_error``, a message box) and left out;
        the raw joints are still shown.  The frame shown last for the same
        motion (else its first) is drawn at once.
        """
        frame_index = self._recorded_index if motion is self._motion else 0
        self.set_joint_set(motion.joint_set)
        self._motion = motion
        self._names_changed()
        slots = dancers(motion)
        problems = []
        for position, path in enumerate(bvh_paths):
            path = Path(path)
            number = dancer_number(path) or position + 1
            try:
                if not 1 <= number <= len(slots):
                    raise ConvertError(f"the take has {len(slots)} dancer(s), not a dancer {number}",
                                       path=path)
                body = slots[number - 1]
                reference = np.where((motion.states[:, body] != NOT_TRACKED)[..., None],
                                     motion.positions_m[:, body], np.nan)
                self._recorded[body] = BvhReconstruction.from_bvh(
                    read_bvh(path), motion.joint_set, reference_m=reference)
            except DancecapError as exc:
                problems.append(str(exc))
        seen = np.isfinite(motion.positions_m[..., 1])
        floor = float(np.min(motion.positions_m[..., 1][seen])) if seen.any() else None
        for view in (self.raw_view, self.reconstructed_view):
            view.set_floor(floor)
        if not bvh_paths:
            self.status.setText("no BVH file for this recording: export one to compare")
        else:
            self.status.setText(f"{len(self._recorded)} BVH file(s) of {len(slots)} dancer(s)")
        self.show_recorded(min(frame_index, motion.n_frames - 1))
        if problems:
            self._show_error("; ".join(problems))

    def set_cleaned(self, motion: Motion, cleaned_m: dict[int, np.ndarray] | None,
                    frame_change: np.ndarray | None = None) -> None:
        """The cleaned motion of the recording under review: ``cleaned_m`` maps a body
        slot to its cleaned positions (frames, joints, 3), on ``motion``'s frames
        (None: none), in the cleaned frame, which ``frame_change`` (4, 4) took the raw
        frame to (levelling the floor).  Everything is drawn in the raw frame: the
        raw view draws the cleaned motion as the ``cleaned`` layer, and the BVH's
        errors are measured against it, as the BVH was made from it.  A BVH made
        from the cleaned motion is in the cleaned frame too, one made without
        cleanup in the raw frame: each file is placed in the one it fits.
        Ignored if ``motion`` is no longer the one shown."""
        if motion is not self._motion:
            return
        change = np.eye(4) if frame_change is None else np.asarray(frame_change, dtype=np.float64)
        rotation, shift = change[:3, :3], change[:3, 3]

        def to_raw(p_m):  # p_cleaned = R p_raw + t
            return (np.asarray(p_m, dtype=np.float64) - shift) @ rotation

        self._cleaned = {body: to_raw(p) for body, p in (cleaned_m or {}).items()}
        self._recorded_to_raw = {}
        for body, rec in self._recorded.items():
            cleaned = (cleaned_m or {}).get(body)
            if cleaned is not None and _fits_better(rec, motion, cleaned, self._cleaned[body]):
                self._recorded_to_raw[body] = to_raw
        if self._recorded and self._cleaned:
            # What cleanup repaired is said under the review's banner; here, what is measured.
            self.status.setText(f"{self.status.text()}; errors against the cleaned motion")
        self.show_recorded(self._recorded_index)

    def show_recorded(self, frame_index: int) -> None:
        """Draw motion frame ``frame_index`` and the BVH frames at the same time."""
        motion = self._motion
        if motion is None or not 0 <= frame_index < motion.n_frames:
            return
        self._recorded_index = frame_index
        frame = motion.frame(frame_index)
        since_start_s = frame.time_s - float(motion.times_s[0])
        reconstructed = np.full(frame.positions_m.shape, np.nan)
        for body, rec in self._recorded.items():
            reconstructed[body] = rec.positions_m[rec.frame_at(since_start_s)]
            if body in self._recorded_to_raw:
                reconstructed[body] = self._recorded_to_raw[body](reconstructed[body])
        cleaned = None
        if self._cleaned:
            cleaned = np.full(frame.positions_m.shape, np.nan)
            for body, positions in self._cleaned.items():
                cleaned[body] = positions[frame_index]
        self._draw(frame, reconstructed, have=list(self._recorded), cleaned_m=cleaned)

    # -- drawing ------------------------------------------------------------------------------

    def _paint_live(self) -> None:
        latest, self._live_frame = self._live_frame, None
        if latest is None:
            self._live_timer.stop()
            return
        frame, smoothed_m = latest
        solved_m = frame.positions_m if smoothed_m is None else smoothed_m
        reconstructed = np.full(frame.positions_m.shape, np.nan)
        have = []
        ids = {int(frame.body_ids[b]): b for b in frame.tracked_bodies}
        for gone in set(self._solvers) - set(ids):
            del self._solvers[gone]
        for body_id, body in ids.items():
            solver = self._solvers.get(body_id)
            if solver is None:
                solver = self._solvers[body_id] = self._new_solver()
            valid = (frame.states[body] != NOT_TRACKED) & np.isfinite(solved_m[body]).all(-1)
            try:
                pose = solver.update(solved_m[body], valid)
            except DancecapError as exc:
                # No live solve for this skeleton until the next set_joint_set.
                self._live_failed = True
                self._live_timer.stop()
                self._show_error(str(exc))
                return
            if pose is not None:
                reconstructed[body] = pose
                have.append(body)
        warming = [s for s in self._solvers.values() if not s.ready]
        self.status.setText(f"measuring bone lengths ({len(warming)} dancer(s))…" if warming
                            else "live: each frame solved as it would be written"
                            + (" (smoothed)" if smoothed_m is not None else ""))
        self._draw(frame, reconstructed, have=have, cleaned_m=smoothed_m)

    def _new_solver(self) -> LiveSolver:
        profile = self.profile
        if profile == "motionbuilder" and JOINT_SETS.get(self.joint_set.name) != self.joint_set:
            profile = "kinect"
        return LiveSolver(self.joint_set, profile=profile, units=self.units)

    def _draw(self, frame: Frame, reconstructed_m: np.ndarray, *, have: list[int],
              cleaned_m: np.ndarray | None = None) -> None:
        """The layers and the table; ``have`` are the body slots with a reconstruction;
        ``cleaned_m`` (bodies, joints, 3), when given, is what the errors are measured
        against (where finite) and is drawn over the raw joints."""
        parents = self.joint_set.parents
        raw = np.asarray(frame.positions_m, dtype=np.float64)
        seen = (frame.states != NOT_TRACKED) & np.isfinite(raw).all(axis=-1)
        reference = np.where(seen[..., None], raw, np.nan)
        if cleaned_m is not None:
            reference = np.where(np.isfinite(cleaned_m), cleaned_m, reference)
        errors = joint_errors_m(reference, reconstructed_m)
        self.errors_m = errors
        self._last_drawn = (frame, reconstructed_m, have, cleaned_m)
        names = self.joint_set.names
        self.raw_view.set_layer(RAW, parents, frame.positions_m, frame.states, joint_names=names)
        if cleaned_m is not None:
            self.raw_view.set_layer(CLEANED, parents, cleaned_m, joint_names=names)
        else:
            self.raw_view.clear_layer(CLEANED)
        target = self.raw_view if self.overlay else self.reconstructed_view
        other = self.reconstructed_view if self.overlay else self.raw_view
        other.clear_layer(RECONSTRUCTED)
        target.set_layer(RECONSTRUCTED, parents, reconstructed_m, errors_m=errors,
                         joint_names=names)
        self._fill_table(errors, have)

    def _body_names(self) -> list[str]:
        if self._motion is not None:
            return list(self._motion.meta.get("body_names") or ())
        return self._live_names

    def _names_changed(self) -> None:
        """Names to both views, the table's Dancer column wide enough, the table redrawn."""
        names = self._body_names()
        for view in (self.raw_view, self.reconstructed_view):
            view.set_body_names(names)
        self._fit_dancer_column()
        if self._last_drawn is not None:
            frame, reconstructed_m, have, cleaned_m = self._last_drawn
            self._draw(frame, reconstructed_m, have=have, cleaned_m=cleaned_m)

    def _fit_dancer_column(self) -> None:
        # Fixed, not ResizeToContents: that re-measures every row on each setText.
        names = self._body_names()
        labels = ["Dancer", "Dancer 8"] + [body_label(slot, names) for slot in range(len(names))]
        metrics = self.fontMetrics()
        width = max(metrics.horizontalAdvance(label) for label in labels) + metrics.averageCharWidth() * 2
        self.table.horizontalHeader().resizeSection(0, min(width, 16 * metrics.averageCharWidth()))

    def _fill_table(self, errors_m: np.ndarray, have: list[int]) -> None:
        names = self.joint_set.names
        body_names = self._body_names()
        rows = [(body, j) for body in sorted(have) for j in range(len(names))]
        # Worst first; unknown errors (joint not seen) last.
        rows.sort(key=lambda r: -errors_m[r] if np.isfinite(errors_m[r]) else np.inf)
        table = self.table
        if table.rowCount() != len(rows):
            table.setRowCount(len(rows))
            for row in range(len(rows)):
                for column in range(3):
                    item = QtWidgets.QTableWidgetItem()
                    if column == 2:
                        item.setTextAlignment(QtCore.Qt.AlignmentFlag.AlignRight
                                              | QtCore.Qt.AlignmentFlag.AlignVCenter)
                    table.setItem(row, column, item)
        table.setUpdatesEnabled(False)
        try:
            colors = error_colors(errors_m)
            for row, (body, j) in enumerate(rows):
                error = errors_m[body, j]
                dancer = table.item(row, 0)
                label = body_label(body, body_names)
                if dancer.text() != label or dancer.data(QtCore.Qt.ItemDataRole.UserRole) != body:
                    dancer.setText(label)
                    dancer.setData(QtCore.Qt.ItemDataRole.UserRole, body)
                    dancer.setForeground(QtGui.QColor(body_hex(body)))
                for column, text in ((1, names[j]),
                                     (2, f"{1000 * error:.1f}" if np.isfinite(error) else "–")):
                    item = table.item(row, column)
                    if item.text() != text:
                        item.setText(text)
                table.item(row, 2).setForeground(QtGui.QColor.fromRgbF(*colors[body, j]))
        finally:
            table.setUpdatesEnabled(True)

    def _overlay_toggled(self, overlay: bool) -> None:
        self._right.setVisible(not overlay)
        self.raw_title.setText("raw joints + reconstructed from BVH" if overlay else "raw joints")
        # Redraw at once, so a paused review does not wait for the next frame.
        if self._last_drawn is not None:
            frame, reconstructed_m, have, cleaned_m = self._last_drawn
            self._draw(frame, reconstructed_m, have=have, cleaned_m=cleaned_m)

    def _show_error(self, message: str) -> None:
        """One line naming the file and the place; non-modal, so playback and capture go on."""
        self.last_error = message
        box = QtWidgets.QMessageBox(QtWidgets.QMessageBox.Icon.Warning, "dancecap preview", message,
                                    QtWidgets.QMessageBox.StandardButton.Ok, self)
        box.setAttribute(QtCore.Qt.WidgetAttribute.WA_DeleteOnClose)
        box.setModal(False)
        box.show()


def _fits_better(rec: BvhReconstruction, motion: Motion, cleaned_m: np.ndarray,
                 cleaned_raw_m: np.ndarray) -> bool:
    """Whether the BVH ``rec`` lies in the cleaned frame (made with cleanup) rather than
    the raw one: its joints nearer ``cleaned_m`` than ``cleaned_raw_m`` (the same
    motion in the raw frame), over a hundred frames spread through the take."""
    frames = np.linspace(0, motion.n_frames - 1, min(100, motion.n_frames)).astype(int)
    at = [rec.frame_at(float(motion.times_s[i] - motion.times_s[0])) for i in frames]
    bvh = rec.positions_m[at]
    to_cleaned = np.linalg.norm(bvh - cleaned_m[frames], axis=-1)
    to_raw = np.linalg.norm(bvh - cleaned_raw_m[frames], axis=-1)
    both = np.isfinite(to_cleaned) & np.isfinite(to_raw)
    return bool(both.any() and np.median(to_cleaned[both]) < np.median(to_raw[both]))

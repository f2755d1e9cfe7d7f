"""The Library pane: every take of the takes folder, as the catalogue knows it.

The rows come from :class:`kinect.library.Library` (the SQLite catalogue
beside the takes): opening the pane reads the catalogue, not the take files,
so a library of thousands of takes opens at once; the catalogue then
refreshes on a worker (it rereads only the takes whose files changed) and
the rows follow.  A missing or damaged catalogue is rebuilt by ``Library``
itself; what it reports reaches the status bar.

Columns (:data:`COLUMNS`): title with its take number, dancers (each in
their body slot's colour, :mod:`app.palette`), dance, place, duration,
recorded (local time), fixity (a badge: ok / unchecked / changed / missing
/ unknown, the files and their status in its tooltip) and the BVH state
(converted files, converting, recording).  Headers sort (the catalogue
sorts what it has an order for, the model the rest); the search box takes
the catalogue's query syntax (:data:`SEARCH_EXAMPLE`).

Title, dance and place are edited in place (double-click or F2) and every
field in :class:`app.library_dialogs.DetailsDialog`; an edit is a line in
the take's journal (``Library.edit``), never a rewrite of the take.  The
context menu (and keys) reviews, converts or re-converts, exports, opens
the folder, renames, shows the details, verifies the files' checksums and
deletes to the trash with Undo; the file operations are :mod:`app.takes`.
"""

from __future__ import annotations

import logging
import os
from datetime import datetime
from pathlib import Path
from typing import Callable

from PySide6 import QtCore, QtGui, QtWidgets

from app.capture import CaptureController, bvh_files_of
from app.palette import body_hex
from app.takes import Trash, Trashed, rename_take, take_files
from app.text import body_label, format_clock
from app.workers import WorkerBug, WorkerProgress, error_line, start_worker, task_worker
from convert.errors import DancecapError
from convert.pipeline import Cancelled
from convert.names import BVH_SUFFIX, dancer_number
from kinect.library import (FIXITY_CHANGED, FIXITY_MISSING, FIXITY_OK, FIXITY_UNCHECKED,
                            FIXITY_UNKNOWN, Entry, Library, VerifyReport)
from kinect.library.bag import make_bag
from kinect.library.export import FORMATS as EXPORT_FORMATS
from kinect.library.export import plan_export, run_export
from kinect.errors import KinectError
from kinect.library.metadata import empty as _empty_metadata
from kinect.take import TAKE_SUFFIX

log = logging.getLogger(__name__)

COLUMNS = ("Title", "Dancers", "Dance", "Place", "Duration", "Recorded", "Fixity", "BVH")
TITLE, DANCERS, DANCE, PLACE, DURATION, RECORDED, FIXITY, BVH = range(len(COLUMNS))
# Sorted by the catalogue (its order names); the BVH column the model sorts.
CATALOGUE_ORDER = {TITLE: "title", DANCERS: "dancers", DANCE: "dance", DURATION: "duration",
                   RECORDED: "recorded", FIXITY: "fixity"}
# Cells edited in place: the metadata path each one writes.
EDITABLE = {TITLE: "title", DANCE: "dance.name", PLACE: "place"}
SEARCH_EXAMPLE = ("Search: ana jota · dancer:Ana dance:salsa place:… tag:… after:2026-12 "
                  "fixity:changed")
NOT_CONVERTED = "not converted"
UNREADABLE = "unreadable"
PATH_ROLE = QtCore.Qt.ItemDataRole.UserRole
DANCERS_ROLE = QtCore.Qt.ItemDataRole.UserRole + 1  # [(label, body slot)]
# Badge colours (background, text); changed and missing stand out.
FIXITY_COLORS = {FIXITY_OK: ("#2e7d32", "#ffffff"), FIXITY_UNCHECKED: ("#9e9e9e", "#ffffff"),
                 FIXITY_CHANGED: ("#c62828", "#ffffff"), FIXITY_MISSING: ("#d55e00", "#ffffff"),
                 FIXITY_UNKNOWN: ("#e0e0e0", "#424242")}
FIXITY_TIPS = {FIXITY_OK: "every file matched its checksum at the last verification",
               FIXITY_UNCHECKED: "checksums recorded, not verified yet (Library > Verify files)",
               FIXITY_CHANGED: "a file no longer matches the checksum recorded when it was written",
               FIXITY_MISSING: "a file recorded for this take is gone",
               FIXITY_UNKNOWN: "no checksum was ever recorded for this take"}
WATCH_DELAY_MS = 500  # a burst of file-system changes (a copy of many takes) is one refresh


def default_export_dir(takes_dir: Path) -> Path:
    """Where the Library exports unless told: beside the takes folder, not in it (the
    catalogue would list the exported copies of the takes as takes)."""
    takes_dir = Path(takes_dir).absolute()
    return takes_dir.with_name(f"{takes_dir.name} exports")


def format_recorded(recorded_at: str, path: Path | None = None) -> str:
    """A recording time (ISO 8601 with its offset) in local time, ``2026-12-15 09:30``;
    without one, the take file's modification time; "" if neither is known."""
    when = None
    if recorded_at:
        try:
            when = datetime.fromisoformat(recorded_at).astimezone()
        except ValueError:
            when = None
    if when is None and path is not None:
        try:
            when = datetime.fromtimestamp(path.stat().st_mtime).astimezone()
        except OSError:
            return ""
    return "" if when is None else when.strftime("%Y-%m-%d %H:%M")


def title_text(entry: Entry) -> str:
    """What the Title cell says: the title with its take number, else the file's name."""
    if not entry.title:
        return entry.path.name[:-len(TAKE_SUFFIX)] if entry.path.name.endswith(TAKE_SUFFIX) \
            else entry.path.stem
    return f"{entry.title}, take {entry.take_number}" if entry.take_number else entry.title


def dancer_slots(entry: Entry) -> list[int]:
    """The body slots the Dancers cell lists: every slot a dancer occupies, and every
    named dancer's."""
    named = {d["slot"] for d in entry.metadata["dancers"] if d["name"]}
    return sorted(named | set(entry.dancer_slots))


def dancer_labels(entry: Entry) -> list[tuple[str, int]]:
    """(label, body slot) of each dancer: their name, else "Dancer N"."""
    names: dict[int, str] = {d["slot"]: d["name"] for d in entry.metadata["dancers"]}
    by_slot = [names.get(s, "") for s in range(max(names, default=-1) + 1)]
    return [(body_label(slot, by_slot), slot) for slot in dancer_slots(entry)]


def bvh_index(folders) -> dict[str, list[Path]]:
    """The BVH files beside each take stem in ``folders``, one listing per folder:
    ``{"folder/stem": [files]}`` as :func:`convert.names.existing_bvh_files` finds
    them (``stem.bvh`` alone if it exists, else ``stem_dancerK.bvh`` in order)."""
    found: dict[str, list[Path]] = {}
    for folder in folders:
        folder = Path(folder)
        try:
            names = [e.name for e in os.scandir(folder) if e.name.endswith(BVH_SUFFIX) and e.is_file()]
        except OSError:
            continue
        singles, numbered = set(), {}
        for name in names:
            stem = name[:-len(BVH_SUFFIX)]
            singles.add(stem)
            head = stem.rpartition("_dancer")[0]
            number = dancer_number(Path(name)) if head else None
            if number is not None and stem == f"{head}_dancer{number}":
                numbered.setdefault(head, []).append((number, folder / name))
        for stem in singles:
            found[os.path.join(folder, stem)] = [folder / f"{stem}{BVH_SUFFIX}"]
        for stem, files in numbered.items():
            if stem not in singles:
                found[os.path.join(folder, stem)] = [path for _, path in sorted(files)]
    return found


class LibraryModel(QtCore.QAbstractTableModel):
    """The catalogue's takes as a table, for a query and an order (module docstring).

    The rows are the paths of the takes found (:meth:`Library.paths`);
    an entry is read from the catalogue when its row is first drawn, in
    blocks of :data:`BLOCK_ROWS`, and the BVH files from one listing of each
    folder.  ``busy(take)`` says what is happening to a take ("recording…",
    "converting…", "waiting") or None.  ``edited(Path)`` follows an in-place
    edit; ``edit_failed(str)`` is a bad value's one line.
    """

    BLOCK_ROWS = 200
    edited = QtCore.Signal(object)
    edit_failed = QtCore.Signal(str)

    def __init__(self, busy: Callable[[Path], str | None] = lambda take: None, parent=None):
        super().__init__(parent)
        self.library: Library | None = None
        self._busy = busy
        self._paths: list[str] = []
        self._rows: dict[str, int] = {}
        self._entries: dict[int, Entry] = {}
        self._cells: dict[int, tuple] = {}
        self._bvh: dict[str, list[Path]] = {}
        self._listed: set[str] = set()  # the folders whose BVH files are in _bvh
        self._query = ""
        self._column = RECORDED
        self._descending = True

    # -- contents ----------------------------------------------------------------------------

    def set_library(self, library: Library | None) -> None:
        self.library = library
        self.reload()

    @property
    def query(self) -> str:
        return self._query

    def set_query(self, query: str) -> None:
        """Show the takes matching ``query``; a query that does not parse raises
        KinectError (its one line) and the rows stay as they were."""
        old, self._query = self._query, query
        try:
            self.reload(relist=False)
        except DancecapError:
            self._query = old
            raise

    def reload(self, *, relist: bool = True) -> None:
        """Read the rows from the catalogue again (the catalogue itself is not
        refreshed); ``relist`` lists the folders' BVH files again too."""
        paths: list[str] = []
        if self.library is not None:
            order = CATALOGUE_ORDER.get(self._column, "place" if self._column == PLACE else "path")
            paths = self.library.paths(self._query, order=order, descending=self._descending)
        if relist:
            self._bvh, self._listed = {}, set()
        self._list_bvh(paths)
        if self._column == BVH:
            paths.sort(key=lambda p: len(self._bvh_of(p)), reverse=self._descending)
        self.beginResetModel()
        self._paths = paths
        self._rows = {p: row for row, p in enumerate(paths)}
        self._entries.clear()
        self._cells.clear()
        self.endResetModel()

    def update_take(self, take: Path) -> bool:
        """Reindex one take (its files changed) and redraw its row; a take new to the
        library or no longer matching reloads the rows.  False if there is no such take."""
        if self.library is None:
            return False
        take = Path(take).absolute()
        try:
            entry = self.library.entry(take)
        except DancecapError:
            self.reload()
            return False
        row = self._rows.get(str(take))
        if row is None:
            self.reload()
        else:
            self._replace(row, entry)
        return True

    def _replace(self, row: int, entry: Entry) -> None:
        self._entries[row] = entry
        self._cells.pop(row, None)
        self._bvh.update(bvh_index({entry.path.parent}))
        self.dataChanged.emit(self.index(row, 0), self.index(row, len(COLUMNS) - 1))

    def _list_bvh(self, paths: list[str]) -> None:
        folders = {p.rpartition(os.sep)[0] for p in paths} - self._listed
        if folders:
            self._bvh.update(bvh_index(folders))
            self._listed |= folders

    def redraw_states(self) -> None:
        """The BVH column again (a conversion began or ended, a recording started)."""
        self._bvh, self._listed = {}, set()
        self._list_bvh(self._paths)
        if self._paths:
            self.dataChanged.emit(self.index(0, BVH), self.index(len(self._paths) - 1, BVH))

    def paths(self) -> list[Path]:
        """The takes shown, in their order."""
        return [Path(p) for p in self._paths]

    def entry(self, row: int) -> Entry:
        """The entry of ``row``, read from the catalogue with its block of rows."""
        entry = self._entries.get(row)
        if entry is None:
            first = row - row % self.BLOCK_ROWS
            block = self._paths[first:first + self.BLOCK_ROWS]
            found = self.library.entries_of(block) if self.library is not None else {}
            for k, path in enumerate(block, first):
                if path in found:
                    self._entries.setdefault(k, found[path])
            entry = self._entries.get(row)
            if entry is None:  # gone from the catalogue since the rows were read
                entry = self._entries[row] = Entry(
                    path=Path(self._paths[row]), metadata=_empty_metadata(), duration_s=None,
                    n_frames=None, n_dancers=None, fixity=FIXITY_UNKNOWN,
                    problem="no longer in the catalogue", n_edits=0, present=False)
        return entry

    def take(self, row: int) -> Path:
        return Path(self._paths[row])

    def row_of(self, take: Path) -> int | None:
        return self._rows.get(str(Path(take).absolute()))

    def _bvh_of(self, take: str) -> list[Path]:
        stem = take[:-len(TAKE_SUFFIX)] if take.endswith(TAKE_SUFFIX) else os.path.splitext(take)[0]
        return self._bvh.get(stem, [])

    def bvh_files(self, row: int) -> list[Path]:
        """The BVH files of the take in ``row``, as last listed."""
        return self._bvh_of(self._paths[row])

    # -- Qt's model interface ----------------------------------------------------------------

    def rowCount(self, parent=QtCore.QModelIndex()) -> int:
        return 0 if parent.isValid() else len(self._paths)

    def columnCount(self, parent=QtCore.QModelIndex()) -> int:
        return 0 if parent.isValid() else len(COLUMNS)

    def headerData(self, section, orientation, role=QtCore.Qt.ItemDataRole.DisplayRole):
        if (orientation == QtCore.Qt.Orientation.Horizontal
                and role == QtCore.Qt.ItemDataRole.DisplayRole):
            return COLUMNS[section]
        return None

    def flags(self, index):
        flags = super().flags(index)
        if index.isValid() and index.column() in EDITABLE:
            flags |= QtCore.Qt.ItemFlag.ItemIsEditable
        return flags

    def _row_cells(self, row: int) -> tuple:
        cells = self._cells.get(row)
        if cells is None:
            e = self.entry(row)
            labels = dancer_labels(e)
            dancers = ", ".join(label for label, _ in labels) or ("–" if e.problem is None else "")
            tip = str(e.path) if e.problem is None else f"{e.path}\n{e.problem}"
            duration = "" if e.duration_s is None else format_clock(e.duration_s)
            cells = self._cells[row] = (
                (title_text(e), dancers, e.metadata["dance"]["name"], e.metadata["place"], duration,
                 format_recorded(e.metadata["recorded_at"], e.path), e.fixity), labels, tip)
        return cells

    def _state(self, row: int) -> str:
        entry = self.entry(row)
        busy = self._busy(entry.path)
        if busy:
            return busy
        if entry.n_frames is None:
            return UNREADABLE
        bvh = self.bvh_files(row)
        return f"{len(bvh)} file{'s' * (len(bvh) != 1)}" if bvh else NOT_CONVERTED

    def data(self, index, role=QtCore.Qt.ItemDataRole.DisplayRole):
        if not index.isValid():
            return None
        row, column = index.row(), index.column()
        R = QtCore.Qt.ItemDataRole
        if role == R.DisplayRole:
            return self._state(row) if column == BVH else self._row_cells(row)[0][column]
        if role == R.EditRole:
            md = self.entry(row).metadata
            return {TITLE: md["title"], DANCE: md["dance"]["name"], PLACE: md["place"]}.get(column)
        if role == PATH_ROLE:
            return self.take(row)
        if role == DANCERS_ROLE and column == DANCERS:
            return self._row_cells(row)[1]
        if role == R.ToolTipRole:
            return self._tooltip(row, column)
        if role == R.TextAlignmentRole and column == DURATION:
            return int(QtCore.Qt.AlignmentFlag.AlignRight | QtCore.Qt.AlignmentFlag.AlignVCenter)
        if role == R.ForegroundRole and column == BVH and self._state(row) == NOT_CONVERTED:
            return QtGui.QBrush(QtGui.QColor(230, 159, 0))
        return None

    def _tooltip(self, row: int, column: int) -> str:
        entry = self.entry(row)
        if column == FIXITY:
            return self.fixity_tooltip(entry)
        if column == BVH:
            files = self.bvh_files(row)
            return "\n".join(str(p) for p in files) or self._row_cells(row)[2]
        return self._row_cells(row)[2]

    def fixity_tooltip(self, entry: Entry) -> str:
        """The badge's tooltip: what the state means, then every recorded file and its status."""
        lines = [f"{entry.fixity}: {FIXITY_TIPS.get(entry.fixity, '')}"]
        if self.library is not None:
            for f in self.library.files(entry.path):
                path = Path(f["path"])
                name = path.name if path.parent == entry.path.parent else str(path)
                lines.append(f"{f['status']}: {name} ({f['kind']})")
        return "\n".join(lines)

    def setData(self, index, value, role=QtCore.Qt.ItemDataRole.EditRole) -> bool:
        if (role != QtCore.Qt.ItemDataRole.EditRole or not index.isValid()
                or index.column() not in EDITABLE or self.library is None):
            return False
        row = index.row()
        take = self.take(row)
        try:
            entry = self.library.edit(take, {EDITABLE[index.column()]: value})
        except DancecapError as exc:
            self.edit_failed.emit(error_line(exc, take))
            return False
        self._replace(row, entry)
        self.edited.emit(take)
        return True

    def sort(self, column: int, order=QtCore.Qt.SortOrder.AscendingOrder) -> None:
        self._column = column
        self._descending = order == QtCore.Qt.SortOrder.DescendingOrder
        self.reload()


class DancersDelegate(QtWidgets.QStyledItemDelegate):
    """Draws the Dancers cell with each dancer in their body slot's colour."""

    def paint(self, painter: QtGui.QPainter, option, index) -> None:
        parts = index.data(DANCERS_ROLE)
        if not parts:
            super().paint(painter, option, index)
            return
        opt = QtWidgets.QStyleOptionViewItem(option)
        self.initStyleOption(opt, index)
        opt.text = ""
        style = opt.widget.style() if opt.widget is not None else QtWidgets.QApplication.style()
        style.drawControl(QtWidgets.QStyle.ControlElement.CE_ItemViewItem, opt, painter, opt.widget)
        rect = style.subElementRect(QtWidgets.QStyle.SubElement.SE_ItemViewItemText, opt, opt.widget)
        metrics = opt.fontMetrics
        painter.save()
        painter.setClipRect(rect)
        x = rect.left()
        comma = opt.palette.color(QtGui.QPalette.ColorRole.HighlightedText
                                  if opt.state & QtWidgets.QStyle.StateFlag.State_Selected
                                  else QtGui.QPalette.ColorRole.Text)
        for k, (label, slot) in enumerate(parts):
            for text, color in ((label, QtGui.QColor(body_hex(slot))),
                                (", " if k < len(parts) - 1 else "", comma)):
                if not text or x > rect.right():
                    continue
                painter.setPen(color)
                painter.drawText(QtCore.QRect(x, rect.top(), rect.right() - x + 1, rect.height()),
                                 int(QtCore.Qt.AlignmentFlag.AlignVCenter
                                     | QtCore.Qt.AlignmentFlag.AlignLeft), text)
                x += metrics.horizontalAdvance(text)
        painter.restore()


class FixityDelegate(QtWidgets.QStyledItemDelegate):
    """Draws the Fixity cell as a badge; changed and missing in red and vermillion."""

    def paint(self, painter: QtGui.QPainter, option, index) -> None:
        state = index.data()
        opt = QtWidgets.QStyleOptionViewItem(option)
        self.initStyleOption(opt, index)
        opt.text = ""
        style = opt.widget.style() if opt.widget is not None else QtWidgets.QApplication.style()
        style.drawControl(QtWidgets.QStyle.ControlElement.CE_ItemViewItem, opt, painter, opt.widget)
        if state not in FIXITY_COLORS:
            return
        background, foreground = FIXITY_COLORS[state]
        metrics = opt.fontMetrics
        width = min(metrics.horizontalAdvance(state) + 12, opt.rect.width() - 4)
        badge = QtCore.QRectF(opt.rect.left() + 2, opt.rect.top() + 2, width, opt.rect.height() - 4)
        painter.save()
        painter.setRenderHint(QtGui.QPainter.RenderHint.Antialiasing)
        painter.setPen(QtCore.Qt.PenStyle.NoPen)
        painter.setBrush(QtGui.QColor(background))
        painter.drawRoundedRect(badge, badge.height() / 2, badge.height() / 2)
        painter.setPen(QtGui.QColor(foreground))
        painter.drawText(badge, int(QtCore.Qt.AlignmentFlag.AlignCenter), state)
        painter.restore()


class _Table(QtWidgets.QTableView):
    """The pane's table: F2 on a cell that is not edited in place edits the row's title."""

    def edit(self, index, trigger=None, event=None):
        if trigger is None:
            return super().edit(index)
        if (trigger == QtWidgets.QAbstractItemView.EditTrigger.EditKeyPressed and index.isValid()
                and index.column() not in EDITABLE):
            index = index.sibling(index.row(), TITLE)
            self.setCurrentIndex(index)
        return super().edit(index, trigger, event)


class LibraryPane(QtWidgets.QWidget):
    """The takes of the controller's takes folder, from its catalogue (module docstring).

    Signals: ``review_requested(Path)``; ``message(str)`` says in the status
    bar what an action did; ``notice(str)`` is what the catalogue reported (a
    catalogue rebuilt, a take it cannot read); ``error(str)`` is a one-line
    problem for a dialog; ``deleted(Trashed)`` (for Undo);
    ``metadata_changed(Path)`` after a take's metadata was edited.
    """

    review_requested = QtCore.Signal(object)
    message = QtCore.Signal(str)
    notice = QtCore.Signal(str)
    error = QtCore.Signal(str)
    deleted = QtCore.Signal(object)
    metadata_changed = QtCore.Signal(object)

    def __init__(self, controller: CaptureController, settings=None, parent=None):
        super().__init__(parent)
        self.controller = controller
        self.settings = settings
        self.library: Library | None = None
        self._last_trashed: Trashed | None = None
        self._refresh_worker = None
        self._refresh_again = False
        self._listed_recording: Path | None = None
        self._folder_stamp: int | None = None  # the takes folder's time when last looked at
        self.last_verify_report: VerifyReport | None = None
        self._task = None  # the verification or export under way
        self._after_task: Callable[[], None] | None = None
        self._after_timer = QtCore.QTimer(self)
        self._after_timer.setSingleShot(True)
        self._after_timer.setInterval(0)
        self._after_timer.timeout.connect(self._run_after_task)
        self._export_to: Path | None = None
        self._export_choice: dict = {}  # the last export's folder and formats, offered again
        self.last_export_result = None
        self._task_progress: WorkerProgress | None = None
        self._closing = False

        self.model = LibraryModel(busy=self._state_of, parent=self)
        self.model.edit_failed.connect(self.error)
        self.model.edited.connect(self._edited)
        self.search = QtWidgets.QLineEdit()
        self.search.setPlaceholderText(SEARCH_EXAMPLE)
        self.search.setClearButtonEnabled(True)
        self.search.setToolTip(
            "Words match anywhere (title, dancers, dance, place, notes, tags…), accents and "
            "case ignored.\nField filters: dancer: dance: place: title: tag: by: fixity:\n"
            "Dates: after:2026-12  before:2027  (a year, a month or a day)")
        self.search.textChanged.connect(self._search_changed)
        self.query_message = QtWidgets.QLabel()
        self.query_message.setStyleSheet("color: #c62828;")
        self.query_message.setVisible(False)
        self.count_label = QtWidgets.QLabel()
        self.count_label.setStyleSheet("color: gray;")

        self.table = _Table()
        self.table.setModel(self.model)
        self.table.setSelectionBehavior(QtWidgets.QAbstractItemView.SelectionBehavior.SelectRows)
        self.table.setSelectionMode(QtWidgets.QAbstractItemView.SelectionMode.ExtendedSelection)
        self.table.setEditTriggers(QtWidgets.QAbstractItemView.EditTrigger.DoubleClicked
                                   | QtWidgets.QAbstractItemView.EditTrigger.EditKeyPressed)
        self.table.setTextElideMode(QtCore.Qt.TextElideMode.ElideMiddle)
        self.table.setWordWrap(False)
        self.table.setShowGrid(False)
        self.table.setAlternatingRowColors(True)
        self.table.verticalHeader().setVisible(False)
        self.table.verticalHeader().setDefaultSectionSize(self.fontMetrics().height() + 8)
        self.table.verticalHeader().setSectionResizeMode(QtWidgets.QHeaderView.ResizeMode.Fixed)
        self.table.setItemDelegateForColumn(DANCERS, DancersDelegate(self.table))
        self.table.setItemDelegateForColumn(FIXITY, FixityDelegate(self.table))
        self.table.setContextMenuPolicy(QtCore.Qt.ContextMenuPolicy.CustomContextMenu)
        self.table.customContextMenuRequested.connect(self._context_menu)
        self.table.doubleClicked.connect(self._double_clicked)
        header = self.table.horizontalHeader()
        header.setStretchLastSection(False)
        header.setSectionResizeMode(TITLE, QtWidgets.QHeaderView.ResizeMode.Stretch)
        metrics = self.fontMetrics()
        for column, sample in ((DANCERS, "Dancer 1, Dancer 2"), (DANCE, "Flamenco"),
                               (PLACE, "Studio 2"), (DURATION, "00:00.0"),
                               (RECORDED, "2026-12-31 23:59"), (FIXITY, "unchecked"),
                               (BVH, NOT_CONVERTED)):
            header.setSectionResizeMode(column, QtWidgets.QHeaderView.ResizeMode.Interactive)
            header.resizeSection(column, metrics.horizontalAdvance(sample) + 24)
        header.setMinimumSectionSize(40)
        self.table.setSortingEnabled(True)
        self.table.sortByColumn(RECORDED, QtCore.Qt.SortOrder.DescendingOrder)  # newest first

        top = QtWidgets.QHBoxLayout()
        top.setContentsMargins(0, 0, 0, 0)
        top.addWidget(self.search, 1)
        top.addWidget(self.count_label)
        layout = QtWidgets.QVBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.setSpacing(2)
        layout.addLayout(top)
        layout.addWidget(self.query_message)
        layout.addWidget(self.table, 1)

        self._build_actions()
        self._watcher = QtCore.QFileSystemWatcher(self)
        self._watcher.directoryChanged.connect(self._folder_changed)
        self._watch_timer = QtCore.QTimer(self)
        self._watch_timer.setSingleShot(True)
        self._watch_timer.setInterval(WATCH_DELAY_MS)
        self._watch_timer.timeout.connect(self.refresh)

        c = controller
        for signal in (c.recording_changed, c.conversion_started, c.conversion_cancelled,
                       c.conversion_failed):
            signal.connect(self.model.redraw_states)
        c.take_saved.connect(self.update_take)
        c.conversion_finished.connect(self._converted)
        c.takes_dir_changed.connect(self.open_library)
        c.recording_progress.connect(self._recording_progress)
        self.open_library()

    def _build_actions(self) -> None:
        table_only = QtCore.Qt.ShortcutContext.WidgetShortcut
        pane = QtCore.Qt.ShortcutContext.WidgetWithChildrenShortcut

        def action(text, slot, keys=None, context=pane, owner=self):
            a = QtGui.QAction(text, self)
            if keys is not None:
                a.setShortcut(QtGui.QKeySequence(keys))
                a.setShortcutContext(context)
            a.triggered.connect(slot)
            owner.addAction(a)
            return a

        self.delete_action = action("Delete (move to the trash)", self.delete_selected,
                                    QtGui.QKeySequence.StandardKey.Delete, table_only, self.table)
        self.review_action = action("Review", self._review_current, "Return", table_only,
                                    self.table)
        self.undo_action = action("Undo delete", self.undo_delete)
        self.undo_action.setEnabled(False)
        self.details_action = action("Details…", self._details_of_current, "Ctrl+I")
        self.export_action = action("Export…", self.export_selected, "Ctrl+E")
        self.verify_action = action("Verify files", self.verify)
        self.verify_action.setToolTip("Recompute every recorded file's SHA-256 and compare")
        self.refresh_action = action("Refresh the catalogue", self.refresh, "F5")
        self.find_action = action("Find", self._focus_search, QtGui.QKeySequence.StandardKey.Find)

    # -- the catalogue ---------------------------------------------------------------------------

    def open_library(self, *_) -> None:
        """Open the catalogue of the takes folder (rebuilt by Library if missing or
        damaged), show its rows, then refresh it on a worker."""
        folder = self.controller.takes_dir
        if self.library is not None:
            if self.library.folder == folder.absolute():
                self._start_refresh()
                return
            self.library.close()
            self.library = None
        if self._watcher.directories():
            self._watcher.removePaths(self._watcher.directories())
        if folder.is_dir():
            try:
                self.library = Library(folder, report=self.notice.emit, refresh=False)
            except (DancecapError, OSError) as exc:
                self.error.emit(error_line(exc, folder))
            else:
                self._watcher.addPath(str(folder))
                self._folder_stamp = folder.stat().st_mtime_ns
        else:
            # Not made yet (it is, with the first take): watch for it where it will appear.
            parent = next((p for p in folder.absolute().parents if p.is_dir()), None)
            if parent is not None:
                self._watcher.addPath(str(parent))
        self.model.set_library(self.library)
        self._rows_changed()
        self._start_refresh()

    def refresh(self, *_) -> None:
        """Bring the catalogue up to date with the files on a worker (only the takes whose
        files changed are reread); the rows follow when it is done.  Opens the
        catalogue first if the takes folder has appeared since."""
        if self.library is None:
            self.open_library()
        else:
            self._start_refresh()

    def _start_refresh(self) -> None:
        if self.library is None or self._closing:
            return
        if self._refresh_worker is not None:
            self._refresh_again = True
            return
        self._refresh_again = False
        worker = task_worker(_refresh_catalogue, self.library.folder)
        # Bound methods of this QObject, so that Qt queues the worker's signals to the UI thread.
        worker.returned.connect(self._refreshed)
        worker.errored.connect(self._refresh_failed)
        worker.finished.connect(self._refresh_over)
        self._refresh_worker = worker
        start_worker(worker)

    @property
    def refreshing(self) -> bool:
        """Whether a refresh of the catalogue is under way."""
        return self._refresh_worker is not None

    def _refreshed(self, result) -> None:
        folder, changed, said = result
        for text in said:
            self.notice.emit(text)
        if changed and self.library is not None and folder == self.library.folder:
            self._reload()

    def _refresh_failed(self, exc: Exception) -> None:
        if isinstance(exc, WorkerBug):
            log.error("catalogue refresh failed: %s", exc.traceback)
        self.message.emit("The catalogue could not be refreshed: "
                          + error_line(exc, self.controller.takes_dir))

    def _refresh_over(self) -> None:
        self._refresh_worker = None
        if self._refresh_again and not self._closing:
            self.refresh()

    def _folder_changed(self, path: str) -> None:
        # The catalogue's own writes (its WAL) are changes too: only a file added, removed
        # or renamed, which changes the folder's own time, is worth a refresh.
        try:
            stamp = os.stat(path).st_mtime_ns
        except OSError:
            stamp = None
        if self.library is not None and stamp is not None and stamp == self._folder_stamp:
            return
        self._folder_stamp = stamp
        self._watch_timer.start()

    def _reload(self) -> None:
        """The rows again from the catalogue, keeping the selection."""
        selected = self.selected_takes()
        current = self.table.currentIndex()
        current_take = self.model.data(current, PATH_ROLE) if current.isValid() else None
        self.model.reload()
        self._select(selected, current_take)
        self._rows_changed()

    def _select(self, takes: list[Path], current: Path | None = None) -> None:
        selection = QtCore.QItemSelection()
        for take in takes:
            row = self.model.row_of(take)
            if row is not None:
                selection.select(self.model.index(row, 0), self.model.index(row, len(COLUMNS) - 1))
        flags = QtCore.QItemSelectionModel.SelectionFlag.ClearAndSelect
        self.table.selectionModel().select(selection, flags)
        row = self.model.row_of(current) if current is not None else None
        if row is not None:
            self.table.selectionModel().setCurrentIndex(
                self.model.index(row, 0), QtCore.QItemSelectionModel.SelectionFlag.NoUpdate)

    def _rows_changed(self) -> None:
        shown = self.model.rowCount()
        if self.library is None:
            self.count_label.setText("no takes folder yet")
        elif self.model.query:
            self.count_label.setText(f"{shown} found")
        else:
            self.count_label.setText(f"{shown} take{'s' * (shown != 1)}")

    def update_take(self, take: Path) -> None:
        """A take's files changed (recorded, converted, edited): its row again."""
        if self.library is None:
            self.open_library()
            return
        if self._refresh_worker is not None:
            # The refresh under way holds the catalogue; the one after it finds this take.
            self._refresh_again = True
            return
        self.model.update_take(take)
        self._rows_changed()

    def _recording_progress(self, _elapsed_s: float, frames: int) -> None:
        # The take's file appears with its first frame: list it then, as "recording…".
        take = self.controller.take_path
        if frames and take is not None and take != self._listed_recording and take.exists():
            self._listed_recording = take
            self.update_take(take)

    def _converted(self, take, _bvh_paths) -> None:
        self.model.redraw_states()
        self.update_take(Path(take))

    def _state_of(self, take: Path) -> str | None:
        c = self.controller
        if c.converting_take is not None and take == c.converting_take.absolute():
            return "converting…"
        if any(take == t.absolute() for t in c.queued_takes):
            return "waiting"
        if c.is_recording and c.take_path is not None and take == c.take_path.absolute():
            return "recording…"
        return None

    def _edited(self, take: Path) -> None:
        self.message.emit(f"Saved the change to {take.name} in its journal")
        self.metadata_changed.emit(take)

    # -- searching ---------------------------------------------------------------------------------

    def _search_changed(self, text: str) -> None:
        try:
            self.model.set_query(text)
        except DancecapError as exc:
            self.query_message.setText(str(exc))
            self.query_message.setVisible(True)
            return
        self.query_message.setVisible(False)
        self._rows_changed()

    def _focus_search(self) -> None:
        self.search.setFocus()
        self.search.selectAll()

    # -- contents and selection --------------------------------------------------------------------

    def takes(self) -> list[Path]:
        """The takes shown, in their order."""
        return self.model.paths()

    def entry_for(self, take: Path) -> Entry | None:
        row = self.model.row_of(take)
        return None if row is None else self.model.entry(row)

    def cell(self, take: Path, column: int) -> str | None:
        """What the cell of ``take`` in ``column`` says (None if the take is not shown)."""
        row = self.model.row_of(take)
        return None if row is None else self.model.index(row, column).data()

    def selected_takes(self) -> list[Path]:
        rows = sorted({i.row() for i in self.table.selectionModel().selectedRows()})
        return [self.model.take(r) for r in rows]

    def select_takes(self, takes: list[Path]) -> None:
        self._select([Path(t).absolute() for t in takes],
                     Path(takes[0]).absolute() if takes else None)

    def _double_clicked(self, index: QtCore.QModelIndex) -> None:
        # Title, dance and place are edited by a double-click; the dancers in the details.
        if index.column() in EDITABLE:
            return
        take = self.model.data(index, PATH_ROLE)
        if index.column() == DANCERS:
            self.details(take)
        else:
            self.review_requested.emit(take)

    def _review_current(self) -> None:
        index = self.table.currentIndex()
        if index.isValid():
            self.review_requested.emit(self.model.data(index, PATH_ROLE))

    def _context_menu(self, pos: QtCore.QPoint) -> None:
        index = self.table.indexAt(pos)
        if index.isValid() and not self.table.selectionModel().isRowSelected(index.row()):
            self.select_takes([self.model.data(index, PATH_ROLE)])
        menu = self.build_menu()
        if menu.actions():
            menu.exec(self.table.viewport().mapToGlobal(pos))

    def build_menu(self) -> QtWidgets.QMenu:
        """The context menu for the selected takes (empty if none is selected)."""
        menu = QtWidgets.QMenu(self)
        takes = self.selected_takes()
        if not takes:
            return menu
        one = takes[0] if len(takes) == 1 else None
        if one is not None:
            menu.addAction("Review", lambda: self.review_requested.emit(one))
        converted = all(bvh_files_of(t) for t in takes)
        menu.addAction("Re-convert" if converted else "Convert", lambda: self.convert(takes))
        menu.addAction(self.export_action)
        if one is not None:
            menu.addAction(self.details_action)
        menu.addAction("Open folder", self.open_folder)
        if one is not None:
            menu.addAction("Rename…", lambda: self.rename(one))
        menu.addAction(self.verify_action)
        menu.addSeparator()
        menu.addAction(self.delete_action)
        return menu

    def _busy(self, take: Path) -> str | None:
        busy = self._state_of(Path(take).absolute())
        if busy == "recording…":
            return f"{take.name}: it is being recorded"
        if busy is not None:
            return f"{take.name}: it is being converted"
        return None

    # -- actions -----------------------------------------------------------------------------------

    def convert(self, takes: list[Path]) -> None:
        """Convert (or re-convert, replacing its BVH files) each take, in the background."""
        for take in takes:
            busy = self._busy(take)
            if busy:
                self.error.emit(busy)
                continue
            old = bvh_files_of(take)
            if old:
                # Re-convert: the old files go to the trash first, so nothing is lost.
                try:
                    Trash.move(old)
                except OSError as exc:
                    self.error.emit(str(exc))
                    continue
                self._forget_files(take, old)
            self.controller.convert_take(take)
        self.model.redraw_states()

    def _forget_files(self, take: Path, files: list[Path]) -> None:
        """Files removed on purpose: the take's journal stops expecting them."""
        if self.library is None:
            return
        try:
            for file in files:
                self.library.forget_file(take, file)
        except DancecapError as exc:
            self.error.emit(str(exc))

    def open_folder(self) -> None:
        folder = self.controller.takes_dir
        if not QtGui.QDesktopServices.openUrl(QtCore.QUrl.fromLocalFile(str(folder))):
            self.error.emit(f"{folder}: no file manager could open it")

    def rename(self, take: Path, new_stem: str | None = None) -> Path | None:
        """Rename a take, its BVH files and its journal (asks for the name unless given)."""
        busy = self._busy(take)
        if busy:
            self.error.emit(busy)
            return None
        stem = take.name[:-len(TAKE_SUFFIX)]
        if new_stem is None:
            new_stem, ok = QtWidgets.QInputDialog.getText(
                self, "Rename take", "New name (its BVH files, videos and journal are renamed with it):",
                text=stem)
            if not ok or new_stem.strip() == stem:
                return None
        try:
            new = rename_take(take, new_stem)
        except (OSError, ValueError, DancecapError) as exc:
            self.error.emit(f"{take}: cannot rename: {exc}")
            return None
        if self.library is not None:
            self.library.forget_take(take)
        self.message.emit(f"Renamed {take.name} to {new.name}")
        self.model.update_take(new)
        self.select_takes([new])
        self._rows_changed()
        return new

    def delete_selected(self) -> None:
        """Move the selected takes, their BVH files and journals to the trash (Undo
        brings them back)."""
        takes = self.selected_takes()
        if not takes:
            return
        files = []
        for take in takes:
            busy = self._busy(take)
            if busy:
                self.error.emit(busy)
                return
            files += take_files(take)
        try:
            trashed = Trash.move(files)
        except OSError as exc:
            self.error.emit(str(exc))
            return
        if self.library is not None:
            for take in takes:
                self.library.forget_take(take)
        self._last_trashed = trashed
        self.undo_action.setEnabled(True)
        self.message.emit(f"Moved {trashed.names} to the trash (Edit > Undo delete brings "
                          f"{'it' if len(takes) == 1 else 'them'} back)")
        self.deleted.emit(trashed)
        self.model.reload()
        self._rows_changed()

    def undo_delete(self) -> None:
        trashed, self._last_trashed = self._last_trashed, None
        self.undo_action.setEnabled(False)
        if trashed is None:
            return
        try:
            Trash.restore(trashed)
        except OSError as exc:
            self.error.emit(str(exc))
        else:
            self.message.emit(f"Restored {trashed.names}")
        restored = [original for original, _ in trashed.files
                    if original.name.endswith(TAKE_SUFFIX) and original.exists()]
        for take in restored:
            self.model.update_take(take)
        self.select_takes(restored)
        self._rows_changed()

    # -- details -----------------------------------------------------------------------------------

    def _details_of_current(self) -> None:
        takes = self.selected_takes()
        if len(takes) == 1:
            self.details(takes[0])

    def details(self, take: Path):
        """The details dialog of ``take`` (every field, the edit history), shown; None if
        the take is not in the library."""
        from app.library_dialogs import DetailsDialog  # here: it builds on this module

        entry = self.entry_for(take)
        if entry is None or self.library is None:
            return None
        dialog = DetailsDialog(entry, self.library.history(entry.path), self.save_details,
                               slots=dancer_slots(entry), parent=self)
        dialog.setAttribute(QtCore.Qt.WidgetAttribute.WA_DeleteOnClose)
        dialog.show()
        self.details_dialog = dialog
        return dialog

    def save_details(self, take: Path, changes: dict) -> str | None:
        """Apply ``changes`` (metadata path -> value) to ``take``; the one-line message of
        a bad value (nothing is saved then), else None."""
        if self.library is None:
            return f"{take}: the library is not open"
        try:
            entry = self.library.edit(take, changes)
        except DancecapError as exc:
            return error_line(exc, take)
        row = self.model.row_of(take)
        if row is not None:
            self.model._replace(row, entry)
        self._edited(entry.path)
        return None

    # -- verify and export (workers) ---------------------------------------------------------------

    @property
    def busy_with_task(self) -> bool:
        """Whether a verification or an export is under way (or its next step is due)."""
        return self._task is not None or self._after_task is not None

    def _start_task(self, worker, title: str, label: str, returned) -> None:
        self._task = worker
        self._task_progress = WorkerProgress(worker, title, label, self)
        worker.returned.connect(returned)
        worker.errored.connect(self._task_failed)
        worker.finished.connect(self._task_over)
        start_worker(worker)

    def _task_failed(self, exc: Exception) -> None:
        if isinstance(exc, WorkerBug):
            log.error("library task failed: %s", exc.traceback)
        self._close_task_progress()
        self._after_task = None
        self.error.emit(error_line(exc, self.controller.takes_dir))

    def _close_task_progress(self) -> None:
        progress, self._task_progress = self._task_progress, None
        if progress is not None:
            progress.done_with_worker()

    def _task_over(self) -> None:
        """The worker's last signal, however it ended: no dialog left; then the next step
        of the work, if there is one (the export after its planning)."""
        self._close_task_progress()
        self._task = None
        if self._after_task is not None:
            # From the event loop, not from inside this signal: the step may ask in a modal
            # dialog, and while that runs the finished worker is let go of (superqt keeps it
            # only until its last signal); its own signal must not still be on the stack.
            self._after_timer.start()

    def _run_after_task(self) -> None:
        step, self._after_task = self._after_task, None
        if step is not None and not self._closing:
            step()

    def verify(self) -> None:
        """Recompute the checksums of every recorded file on a worker, with progress;
        then the badges follow and the status bar says what was found."""
        if self.library is None or self.busy_with_task:
            return
        self._start_task(task_worker(_verify_catalogue, self.library.folder),
                         "Verify files", "Checking the files' checksums…", self._verified)

    def _verified(self, report: VerifyReport) -> None:
        self._close_task_progress()
        self._reload()
        checked = len(report.ok) + len(report.changed) + len(report.missing)
        text = (f"Verified {checked} file{'s' * (checked != 1)}: {len(report.changed)} changed, "
                f"{len(report.missing)} missing, {len(report.unknown)} unknown")
        self.last_verify_report = report
        self.message.emit(text)
        if report.changed or report.missing:
            names = ", ".join(p.name for p in (report.changed + report.missing)[:5])
            more = len(report.changed) + len(report.missing) - 5
            self.error.emit(f"{text}: {names}{f' and {more} more' if more > 0 else ''}")

    def export_selected(self) -> None:
        """Ask how and where (:class:`app.library_dialogs.ExportDialog`), then export the
        selected takes (:meth:`start_export`)."""
        from app.library_dialogs import ExportDialog  # here: it builds on this module

        takes = self.selected_takes()
        if not takes:
            self.error.emit("Select the takes to export first")
            return
        dialog = ExportDialog(self.settings, takes, parent=self,
                              folder=self._export_choice.get(
                                  "folder", default_export_dir(self.controller.takes_dir)),
                              formats=self._export_choice.get("formats", EXPORT_FORMATS),
                              library_folder=self.controller.takes_dir)
        self.export_dialog = dialog
        accepted = dialog.exec() == QtWidgets.QDialog.DialogCode.Accepted
        dialog.deleteLater()
        if accepted:
            self._export_choice = {"folder": dialog.folder(), "formats": dialog.formats()}
            self.start_export(takes, dialog.folder(), formats=dialog.formats(), clean=dialog.clean(),
                              bvh_options=dialog.bvh_options(), bag=dialog.make_bag())

    def start_export(self, takes: list[Path], to: Path, *, formats: list[str], clean: bool,
                     bvh_options: dict, bag: bool = False) -> bool:
        """Export ``takes`` into the folder ``to`` (or into a BagIt bag there) on worker
        processes, behind a progress dialog with Cancel; True if it started.

        A plain export is planned first (on a worker: it checksums what is already
        there); files in the way are asked about (Replace / Skip / Cancel) before
        anything is written.  A bag's folder that is not empty is asked about too.
        """
        from app.library_dialogs import ask_replace_bag  # here: it builds on this module

        if self.busy_with_task:
            self.error.emit("A verification or an export is under way; wait for it to end")
            return False
        to = Path(to).absolute()
        request = dict(formats=list(formats), clean=clean, bvh_options=dict(bvh_options))
        if bag:
            force = False
            if to.exists() and any(to.iterdir()):
                if not ask_replace_bag(self, to):
                    return False
                force = True
            self._start_task(task_worker(_bag_task, list(takes), to, force=force, **request),
                             "Archival package", f"Making the bag {to.name}…", self._bagged)
        else:
            self._start_task(task_worker(_plan_task, list(takes), to, **request),
                             "Export", "Checking what is already exported…", self._export_planned)
        return True

    def _export_planned(self, plan) -> None:
        self._close_task_progress()
        if self._task is not None and self._task.cancel_requested:
            self.message.emit("Export cancelled; nothing was written")
            return
        # Asked and started once the planning worker has finished for good.
        self._after_task = lambda: self._export_plan(plan)

    def _export_plan(self, plan) -> None:
        from app.library_dialogs import CANCEL, REPLACE, ask_conflicts

        force = False
        if plan.conflicts:
            answer = ask_conflicts(self, plan)
            if answer == CANCEL:
                self.message.emit("Export cancelled; nothing was written")
                return
            force = answer == REPLACE
            if not force:
                plan = plan.without_conflicts()
        n = len(plan.jobs)
        self._export_to = plan.to
        self._start_task(task_worker(_export_task, plan, force=force), "Export",
                         f"Exporting {n} file set{'s' * (n != 1)} to {plan.to}…", self._exported)

    def _exported(self, result) -> None:
        self._close_task_progress()
        self.last_export_result = result
        self.refresh()  # the exports' checksums are in the takes' journals now
        text = f"Exported to {self._export_to}: {result.summary()}"
        self.message.emit(text)
        for line in result.warnings:
            self.notice.emit(line)
        if result.failed:
            more = len(result.failed) - 1
            self.error.emit(f"{text}. {result.failed[0]}" + (f" (and {more} more)" if more else ""))

    def _bagged(self, outcome) -> None:
        bag_dir, said = outcome
        self._close_task_progress()
        self.last_export_result = outcome
        self.refresh()
        for line in said:
            self.notice.emit(line)
        if bag_dir is None:
            self.message.emit("The bag was not finished (cancelled); exporting again resumes it")
        else:
            self.message.emit(f"Made the archival package {bag_dir}")

    def shutdown(self) -> None:
        """Stop what runs in the background (the window is closing); safe to call twice."""
        self._closing = True
        self._watch_timer.stop()
        self._after_timer.stop()
        self._after_task = None
        if self._task is not None:
            self._task.quit()
        if self._refresh_worker is not None:
            self._refresh_worker.quit()


def _refresh_catalogue(folder: Path, *, progress, cancelled) -> tuple[Path, bool, list[str]]:
    """On a worker: the catalogue of ``folder`` refreshed by a Library of this thread.
    Returns (folder, whether any row changed, what the library reported)."""
    said: list[str] = []
    with Library(folder, report=said.append, refresh=False) as library:
        report = library.refresh()
    return folder, bool(report.reread or report.gone), said


def _verify_catalogue(folder: Path, *, progress, cancelled) -> VerifyReport:
    """On a worker: every recorded checksum of the library in ``folder`` recomputed."""
    with Library(folder, refresh=False) as library:
        return library.verify(progress=lambda done, total: progress(done / total if total else 1.0,
                                                                    f"{done / 2**20:.0f} of "
                                                                    f"{total / 2**20:.0f} MB checked"),
                              cancelled=cancelled)


def _plan_task(takes: list[Path], to: Path, *, formats, clean, bvh_options, progress,
               cancelled):
    """On a worker: what exporting ``takes`` to ``to`` would write."""
    progress(0.0, "checking what is already exported")
    return plan_export(takes, to, formats=formats, clean=clean, bvh_options=bvh_options)


def _export_task(plan, *, force: bool, progress, cancelled):
    """On a worker: the export of ``plan`` (on its own worker processes)."""
    return run_export(plan, force=force, cancelled=cancelled,
                      progress=lambda done, total, what: progress(done / total if total else 1.0,
                                                                  what))


def _bag_task(takes: list[Path], bag_dir: Path, *, force: bool, formats, clean, bvh_options,
              progress, cancelled) -> tuple[Path | None, list[str]]:
    """On a worker: a BagIt bag of ``takes``; (its path, or None if cancelled; what was said).
    A failure raises KinectError with the first take's reason in it."""
    said: list[str] = []
    try:
        path = make_bag(takes, bag_dir, formats=formats, clean=clean, bvh_options=bvh_options,
                        force=force, report=said.append, cancelled=cancelled,
                        progress=lambda done, total, what: progress(done / total if total else 1.0,
                                                                    what))
    except Cancelled:
        return None, said
    except KinectError as exc:
        if not said:
            raise
        raise KinectError(f"{exc.message}; {said[-1]}", path=exc.path) from None
    return path, said

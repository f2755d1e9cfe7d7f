"""The takes list: every take in the takes folder, with what an archivist looks for.

Columns: title, dancers (each in their body slot's colour), dance, duration,
recorded, BVH (the files converted from it, or "not converted").  A context
menu (and keys) reviews, converts or re-converts, opens the folder, renames,
names the dancers, and deletes to the trash with Undo.

The file operations are plain functions without widgets: :func:`take_files`
(a take and its BVH files: what moves together), :func:`rename_take`
(all or nothing) and :class:`Trash` (the desktop trash, with restore).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

from PySide6 import QtCore, QtGui, QtWidgets

from app.capture import CaptureController, bvh_files_of
from app.palette import body_hex
from app.text import body_label, format_clock
from convert.errors import DancecapError
from convert.names import bvh_paths, dancer_number
from kinect.take import TAKE_SUFFIX, open_take

_PATH_ROLE = QtCore.Qt.ItemDataRole.UserRole
COLUMNS = ("Title", "Dancers", "Dance", "Duration", "Recorded", "BVH")
NOT_CONVERTED = "not converted"


@dataclass(frozen=True)
class TakeEntry:
    """What the list shows of one take (``problem`` when it cannot be read)."""

    path: Path
    title: str
    body_names: tuple[str, ...]
    dancer_slots: tuple[int, ...]
    dance: str
    duration_s: float | None
    recorded: str
    problem: str | None = None


def read_entry(path: Path) -> TakeEntry:
    """The list's row for the take at ``path``; a take that cannot be read gives a row
    saying why, never an exception (the file is still there to move or delete)."""
    try:
        with open_take(path) as take:
            motion = take.motion
            meta = motion.meta
            occupied = (motion.body_ids != 0).any(axis=0) if motion.n_frames else []
            slots = tuple(int(s) for s, used in enumerate(occupied) if used)
            names = meta.get("body_names") or []
            return TakeEntry(path=path, title=str(meta.get("title") or ""),
                             body_names=tuple(str(n) for n in names if isinstance(n, str)),
                             dancer_slots=slots, dance=str(meta.get("dance") or ""),
                             duration_s=motion.duration_s,
                             recorded=_recorded(meta.get("start_time"), path))
    except (DancecapError, OSError) as exc:
        return TakeEntry(path=path, title="", body_names=(), dancer_slots=(), dance="",
                         duration_s=None, recorded=_recorded(None, path), problem=str(exc))


def _recorded(start_time, path: Path) -> str:
    """The take's start time in local time, else its file's modification time."""
    when = None
    if isinstance(start_time, str):
        try:
            when = datetime.fromisoformat(start_time).astimezone()
        except ValueError:
            when = None
    if when is None:
        try:
            when = datetime.fromtimestamp(path.stat().st_mtime).astimezone()
        except OSError:
            return ""
    return when.strftime("%Y-%m-%d %H:%M")


def take_files(take: Path) -> list[Path]:
    """A take and the BVH files converted from it: what is renamed and deleted together."""
    return [take, *bvh_files_of(take)]


def rename_take(take: Path, new_stem: str) -> Path:
    """Rename ``take`` and its BVH files to ``new_stem``; returns the new take path.

    All or nothing: an existing target, or a failure half-way, leaves every
    file under its old name (OSError / FileExistsError naming the file).
    """
    new_stem = new_stem.strip()
    if not new_stem or new_stem in (".", "..") or os.sep in new_stem or (
            os.altsep and os.altsep in new_stem):
        raise ValueError(f"{new_stem!r} is not a file name")
    take = Path(take)
    bvh = bvh_files_of(take)
    moves = [(take, take.with_name(new_stem + TAKE_SUFFIX))]
    numbered = [dancer_number(p) for p in bvh]
    if len(bvh) == 1 and numbered[0] is None:
        moves.append((bvh[0], bvh_paths(take.parent, new_stem, 1)[0]))
    else:
        moves += [(p, p.with_name(f"{new_stem}_dancer{k}{p.suffix}")) for p, k in zip(bvh, numbered)]
    for _, target in moves:
        if target.exists():
            raise FileExistsError(f"{target}: already exists")
    done: list[tuple[Path, Path]] = []
    try:
        for source, target in moves:
            os.rename(source, target)
            done.append((source, target))
    except OSError:
        for source, target in reversed(done):
            os.rename(target, source)
        raise
    return moves[0][1]


@dataclass(frozen=True)
class Trashed:
    """Files moved to the trash together: (original path, path in the trash) pairs."""

    files: tuple[tuple[Path, Path], ...]

    @property
    def names(self) -> str:
        return ", ".join(original.name for original, _ in self.files)


class Trash:
    """The desktop's trash (freedesktop.org on Linux, the Recycle Bin on Windows)."""

    @staticmethod
    def move(paths: list[Path]) -> Trashed:
        """Move ``paths`` to the trash; all or nothing (the moved ones come back on failure)."""
        # Qt makes the home trash with mkdir, not mkpath: its parent must exist.
        data = QtCore.QStandardPaths.writableLocation(
            QtCore.QStandardPaths.StandardLocation.GenericDataLocation)
        QtCore.QDir().mkpath(data)
        moved: list[tuple[Path, Path]] = []
        for path in paths:
            file = QtCore.QFile(str(path))
            if not file.moveToTrash():
                Trash.restore(Trashed(tuple(moved)))
                raise OSError(f"{path}: could not move it to the trash (is there a trash "
                              f"folder for this disk?); nothing was deleted")
            moved.append((Path(path), Path(file.fileName())))  # now its place in the trash
        return Trashed(tuple(moved))

    @staticmethod
    def restore(trashed: Trashed) -> None:
        """Put the files back where they were (refusing to overwrite a new file there)."""
        for original, in_trash in trashed.files:
            if original.exists():
                raise FileExistsError(f"{original}: a new file has this name; it stays in the "
                                      f"trash as {in_trash}")
            os.rename(in_trash, original)
            info = in_trash.parent.parent / "info" / f"{in_trash.name}.trashinfo"
            info.unlink(missing_ok=True)


class TakesList(QtWidgets.QTreeWidget):
    """The takes of the controller's takes folder, newest first (module docstring).

    ``review_requested(Path)``: a take (or one of its BVH files) was
    double-clicked or "Review" chosen.  ``message(str)`` says in the status
    bar what an action did; ``error(str)`` is a one-line problem for a
    dialog.
    """

    review_requested = QtCore.Signal(object)
    message = QtCore.Signal(str)
    error = QtCore.Signal(str)
    deleted = QtCore.Signal(object)  # Trashed, for Undo

    def __init__(self, controller: CaptureController, parent=None):
        super().__init__(parent)
        self.controller = controller
        # Keyed by what changes when a take's file does (a header rewrite keeps the mtime).
        self._entries: dict[tuple, TakeEntry] = {}
        self._last_trashed: Trashed | None = None
        self.setColumnCount(len(COLUMNS))
        self.setHeaderLabels(list(COLUMNS))
        self.setRootIsDecorated(True)
        self.setExpandsOnDoubleClick(False)
        self.setUniformRowHeights(True)
        self.setTextElideMode(QtCore.Qt.TextElideMode.ElideMiddle)
        self.setSelectionMode(QtWidgets.QAbstractItemView.SelectionMode.ExtendedSelection)
        self.setContextMenuPolicy(QtCore.Qt.ContextMenuPolicy.CustomContextMenu)
        self.customContextMenuRequested.connect(self._context_menu)
        self.itemDoubleClicked.connect(self._double_clicked)
        header = self.header()
        header.setStretchLastSection(False)
        header.setSectionResizeMode(0, QtWidgets.QHeaderView.ResizeMode.Stretch)
        metrics = self.fontMetrics()
        for column, sample in ((1, "Dancer 1, Dancer 2"), (2, "Flamenco"), (3, "00:00.0"),
                               (4, "2026-12-31 23:59"), (5, NOT_CONVERTED)):
            header.setSectionResizeMode(column, QtWidgets.QHeaderView.ResizeMode.Interactive)
            header.resizeSection(column, metrics.horizontalAdvance(sample) + 24)
        header.setMinimumSectionSize(40)

        self.delete_action = QtGui.QAction("Delete (move to the trash)", self)
        self.delete_action.setShortcut(QtGui.QKeySequence.StandardKey.Delete)
        self.delete_action.setShortcutContext(QtCore.Qt.ShortcutContext.WidgetShortcut)
        self.delete_action.triggered.connect(self.delete_selected)
        self.addAction(self.delete_action)
        self.undo_action = QtGui.QAction("Undo delete", self)
        self.undo_action.setEnabled(False)
        self.undo_action.triggered.connect(self.undo_delete)

        c = controller
        for signal in (c.recording_changed, c.take_saved, c.conversion_started,
                       c.conversion_finished, c.conversion_cancelled, c.conversion_failed,
                       c.takes_dir_changed):
            signal.connect(self.refresh)
        c.recording_progress.connect(self._recording_progress)
        self.refresh()

    def _recording_progress(self, _elapsed_s: float, frames: int) -> None:
        # The take's file appears with its first frame: list it then, as "recording…".
        take = self.controller.take_path
        if frames and take is not None and self.item_for(take) is None:
            self.refresh()

    # -- contents ---------------------------------------------------------------------------

    def takes(self) -> list[Path]:
        return [self.topLevelItem(k).data(0, _PATH_ROLE) for k in range(self.topLevelItemCount())]

    def item_for(self, take: Path) -> QtWidgets.QTreeWidgetItem | None:
        for k in range(self.topLevelItemCount()):
            if self.topLevelItem(k).data(0, _PATH_ROLE) == take:
                return self.topLevelItem(k)
        return None

    def refresh(self, *_) -> None:
        """List the takes in the takes folder, newest first, each with its BVH files."""
        folder = self.controller.takes_dir
        selected = set(self.selected_takes())
        try:
            found = [(p.stat(), p) for p in folder.glob(f"*{TAKE_SUFFIX}") if p.is_file()]
        except OSError:
            found = []  # a folder not created yet, or unreadable: nothing to list
        self.clear()
        for st, take in sorted(found, key=lambda f: (f[0].st_mtime, f[1].name), reverse=True):
            key = (take, st.st_ino, st.st_mtime_ns, st.st_ctime_ns, st.st_size)
            entry = self._entries.get(key)
            if entry is None:
                entry = self._entries[key] = read_entry(take)
            item = self._item(entry)
            self.addTopLevelItem(item)
            self._dancers_label(item, entry)
            item.setExpanded(True)
            item.setSelected(take in selected)

    def _item(self, entry: TakeEntry) -> QtWidgets.QTreeWidgetItem:
        take = entry.path
        bvh = bvh_files_of(take)
        c = self.controller
        if take == c.converting_take:
            state = "converting…"
        elif take in c.queued_takes:
            state = "waiting"
        elif take == c.take_path and c.is_recording:
            state = "recording…"
        else:
            state = f"{len(bvh)} file{'s' * (len(bvh) != 1)}" if bvh else NOT_CONVERTED
        title = entry.title or take.stem
        duration = "" if entry.duration_s is None else format_clock(entry.duration_s)
        item = QtWidgets.QTreeWidgetItem([title, "", entry.dance, duration, entry.recorded, state])
        item.setData(0, _PATH_ROLE, take)
        tip = str(take) if entry.problem is None else f"{take}\n{entry.problem}"
        for column in range(len(COLUMNS)):
            item.setToolTip(column, tip)
        item.setTextAlignment(3, QtCore.Qt.AlignmentFlag.AlignRight | QtCore.Qt.AlignmentFlag.AlignVCenter)
        if state == NOT_CONVERTED:
            item.setForeground(5, QtGui.QBrush(QtGui.QColor(230, 159, 0)))
        if entry.problem is not None:
            item.setText(5, "unreadable")
        for path in bvh:
            child = QtWidgets.QTreeWidgetItem([path.name])
            child.setData(0, _PATH_ROLE, take)
            child.setToolTip(0, str(path))
            item.addChild(child)
        return item

    def _dancers_label(self, item: QtWidgets.QTreeWidgetItem, entry: TakeEntry) -> None:
        """The Dancers cell: each dancer's label in their slot's colour."""
        if not entry.dancer_slots:
            item.setText(1, "–" if entry.problem is None else "")
            return
        names = list(entry.body_names)
        parts = [f'<span style="color:{body_hex(s)}">{_html(body_label(s, names))}</span>'
                 for s in entry.dancer_slots]
        plain = ", ".join(body_label(s, names) for s in entry.dancer_slots)
        item.setText(1, plain)
        item.setForeground(1, QtGui.QBrush(QtCore.Qt.GlobalColor.transparent))
        label = QtWidgets.QLabel(", ".join(parts))
        label.setTextFormat(QtCore.Qt.TextFormat.RichText)
        label.setToolTip(plain)
        label.setAttribute(QtCore.Qt.WidgetAttribute.WA_TransparentForMouseEvents)
        self.setItemWidget(item, 1, label)

    # -- selection and actions ----------------------------------------------------------------

    def selected_takes(self) -> list[Path]:
        takes = []
        for item in self.selectedItems():
            take = item.data(0, _PATH_ROLE)
            if take not in takes:
                takes.append(take)
        return takes

    def _double_clicked(self, item: QtWidgets.QTreeWidgetItem, _column: int) -> None:
        self.review_requested.emit(item.data(0, _PATH_ROLE))

    def _context_menu(self, pos: QtCore.QPoint) -> None:
        item = self.itemAt(pos)
        if item is not None and not item.isSelected():
            self.clearSelection()
            item.setSelected(True)
        menu = self.build_menu()
        if menu.actions():
            menu.exec(self.viewport().mapToGlobal(pos))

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
        menu.addAction("Open folder", self.open_folder)
        if one is not None:
            menu.addAction("Rename…", lambda: self.rename(one))
            menu.addAction("Name the dancers…", lambda: self.name_dancers(one))
        menu.addSeparator()
        menu.addAction(self.delete_action)
        return menu

    def _busy(self, take: Path) -> str | None:
        c = self.controller
        if take == c.take_path and c.is_recording:
            return f"{take.name}: it is being recorded"
        if take == c.converting_take or take in c.queued_takes:
            return f"{take.name}: it is being converted"
        return None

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
            self.controller.convert_take(take)
        self.refresh()

    def open_folder(self) -> None:
        folder = self.controller.takes_dir
        if not QtGui.QDesktopServices.openUrl(QtCore.QUrl.fromLocalFile(str(folder))):
            self.error.emit(f"{folder}: no file manager could open it")

    def rename(self, take: Path, new_stem: str | None = None) -> Path | None:
        """Rename a take and its BVH files (asks for the name unless given)."""
        busy = self._busy(take)
        if busy:
            self.error.emit(busy)
            return None
        if new_stem is None:
            new_stem, ok = QtWidgets.QInputDialog.getText(
                self, "Rename take", "New name (its BVH files are renamed with it):",
                text=take.stem)
            if not ok or new_stem.strip() == take.stem:
                return None
        try:
            new = rename_take(take, new_stem)
        except (OSError, ValueError) as exc:
            self.error.emit(f"{take}: cannot rename: {exc}")
            return None
        self.message.emit(f"Renamed {take.name} to {new.name}")
        self.refresh()
        return new

    def name_dancers(self, take: Path, names: list[str] | None = None) -> bool:
        """Name a take's body slots (asks unless ``names`` is given); the frames are untouched."""
        from kinect.take import update_meta

        busy = self._busy(take)
        if busy:
            self.error.emit(busy)
            return False
        entry = read_entry(take)
        if entry.problem is not None:
            self.error.emit(entry.problem)
            return False
        if names is None:
            dialog = DancerNamesDialog(entry, self)
            if dialog.exec() != QtWidgets.QDialog.DialogCode.Accepted:
                return False
            names = dialog.names()
        try:
            update_meta(take, body_names=list(names) if any(names) else None)
        except (DancecapError, OSError) as exc:
            self.error.emit(str(exc))
            return False
        self.message.emit(f"Named the dancers of {take.name}")
        self.refresh()
        return True

    def delete_selected(self) -> None:
        """Move the selected takes and their BVH files to the trash (Undo brings them back)."""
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
        self._last_trashed = trashed
        self.undo_action.setEnabled(True)
        self.message.emit(f"Moved {trashed.names} to the trash (Edit > Undo delete brings "
                          f"{'it' if len(takes) == 1 else 'them'} back)")
        self.deleted.emit(trashed)
        self.refresh()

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
        self.refresh()


class DancerNamesDialog(QtWidgets.QDialog):
    """A name for each of a take's dancers, each row in the dancer's colour."""

    def __init__(self, entry: TakeEntry, parent=None):
        super().__init__(parent)
        self.setWindowTitle(f"Dancers of {entry.path.name}")
        form = QtWidgets.QFormLayout(self)
        slots = entry.dancer_slots or (0,)
        self._slots = slots
        self._edits = {}
        names = list(entry.body_names)
        for slot in slots:
            edit = QtWidgets.QLineEdit(names[slot] if slot < len(names) else "")
            edit.setPlaceholderText(f"Dancer {slot + 1}")
            label = QtWidgets.QLabel(f'<b style="color:{body_hex(slot)}">●</b> Dancer {slot + 1}')
            form.addRow(label, edit)
            self._edits[slot] = edit
        buttons = QtWidgets.QDialogButtonBox(QtWidgets.QDialogButtonBox.StandardButton.Ok
                                             | QtWidgets.QDialogButtonBox.StandardButton.Cancel)
        buttons.accepted.connect(self.accept)
        buttons.rejected.connect(self.reject)
        form.addRow(buttons)

    def names(self) -> list[str]:
        """Names indexed by body slot ("" for unnamed)."""
        out = [""] * (max(self._slots) + 1)
        for slot, edit in self._edits.items():
            out[slot] = edit.text().strip()
        return out


def _html(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")

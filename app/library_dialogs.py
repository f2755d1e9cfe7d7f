"""The Library pane's dialogs: a take's details with their history, and the batch export.

:class:`DetailsDialog` edits every field of :mod:`kinect.library.metadata`
(the recording time is the capture clock's, shown, not edited) and lists
the take's edit history from its journal (who, when, field, old -> new).
Saving hands the changed fields to a ``save(take, changes)`` callable (the
pane's ``Library.edit``); a bad value's one line stays in the dialog and
nothing is saved.

:class:`ExportDialog` asks what to export the selected takes as and where
(or into which BagIt bag); :func:`ask_conflicts` asks Replace / Skip /
Cancel before an export would write over files it did not write.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

from PySide6 import QtWidgets

from app.library import format_recorded, title_text
from app.palette import body_hex
from app.questions import ButtonRole, ask
from app.settings import ConversionFields, Settings, folder_field
from kinect.library import Entry
from kinect.library.export import FORMATS as EXPORT_FORMATS
from kinect.library.metadata import DANCE_KEYS

# Offered in the licence box (any other text may be typed): SPDX identifiers.
LICENCES = ("", "CC-BY-4.0", "CC-BY-SA-4.0", "CC-BY-NC-4.0", "CC-BY-NC-SA-4.0", "CC-BY-ND-4.0",
            "CC0-1.0", "All rights reserved")
_DANCE_LABELS = {"name": "Dance", "tradition": "Tradition / genre", "region": "Community or region"}


def _value_text(value) -> str:
    """An old or new value as the history shows it."""
    if value is None:
        return ""
    if isinstance(value, list):
        return ", ".join(str(v) for v in value)
    if isinstance(value, dict):
        return ", ".join(f"{k}: {v}" for k, v in value.items() if v)
    return str(value)


class DetailsDialog(QtWidgets.QDialog):
    """Every metadata field of one take, and its edit history (module docstring).

    ``slots`` are the body slots that get a dancer row (name and role).
    """

    def __init__(self, entry: Entry, history: list[dict],
                 save: Callable[[Path, dict], str | None], *, slots: list[int], parent=None):
        super().__init__(parent)
        self.entry = entry
        self._save = save
        md = entry.metadata
        self.setWindowTitle(f"Details of {title_text(entry)}")
        self.resize(620, 640)

        form = QtWidgets.QFormLayout()
        self.lines: dict[str, QtWidgets.QLineEdit] = {}
        self.texts: dict[str, QtWidgets.QPlainTextEdit] = {}
        self.dance: dict[str, QtWidgets.QLineEdit] = {}
        self.dancers: dict[int, tuple[QtWidgets.QLineEdit, QtWidgets.QLineEdit]] = {}

        def line(field, label):
            edit = QtWidgets.QLineEdit(md[field])
            self.lines[field] = edit
            form.addRow(label, edit)

        line("title", "Title")
        self.take_number = QtWidgets.QSpinBox()
        self.take_number.setRange(0, 1_000_000)
        self.take_number.setSpecialValueText("none")
        self.take_number.setValue(md["take_number"] or 0)
        form.addRow("Take number", self.take_number)
        for slot in slots or [0]:
            by_slot = {d["slot"]: d for d in md["dancers"]}
            known = by_slot.get(slot, {"name": "", "role": ""})
            name, role = QtWidgets.QLineEdit(known["name"]), QtWidgets.QLineEdit(known["role"])
            name.setPlaceholderText(f"Dancer {slot + 1}'s name")
            role.setPlaceholderText("role (lead, follow, soloist…)")
            row = QtWidgets.QHBoxLayout()
            row.addWidget(name, 2)
            row.addWidget(role, 1)
            label = QtWidgets.QLabel(f'<b style="color:{body_hex(slot)}">●</b> Dancer {slot + 1}')
            label.setToolTip(f"Dancer {slot + 1} is drawn in this colour in every view")
            form.addRow(label, row)
            self.dancers[slot] = (name, role)
        for key in DANCE_KEYS:
            edit = QtWidgets.QLineEdit(md["dance"][key])
            self.dance[key] = edit
            form.addRow(_DANCE_LABELS[key], edit)
        line("place", "Place")
        recorded = QtWidgets.QLineEdit(format_recorded(md["recorded_at"]) or "unknown")
        recorded.setReadOnly(True)
        recorded.setToolTip(f"From the capture clock: {md['recorded_at'] or 'not recorded'}")
        self.recorded_at = recorded
        form.addRow("Recorded at", recorded)
        line("recorded_by", "Recorded by")
        self._text(form, md, "notes", "Notes")
        line("rights", "Rights")
        self.licence = QtWidgets.QComboBox()
        self.licence.setEditable(True)
        self.licence.addItems(list(LICENCES))
        self.licence.setCurrentText(md["licence"])
        form.addRow("Licence", self.licence)
        self._text(form, md, "consent", "Consent")
        self.tags = QtWidgets.QLineEdit(", ".join(md["tags"]))
        self.tags.setPlaceholderText("comma, separated")
        form.addRow("Tags", self.tags)
        line("source", "Source")
        self._text(form, md, "credits", "Credits")

        fields = QtWidgets.QWidget()
        fields.setLayout(form)
        scroll = QtWidgets.QScrollArea()
        scroll.setWidget(fields)
        scroll.setWidgetResizable(True)
        self.history = self._history_table(history)
        tabs = QtWidgets.QTabWidget()
        tabs.addTab(scroll, "Details")
        tabs.addTab(self.history, f"History ({self.history.rowCount()})")
        self.tabs = tabs

        self.message = QtWidgets.QLabel()
        self.message.setStyleSheet("color: #c62828;")
        self.message.setWordWrap(True)
        self.message.setVisible(False)
        buttons = QtWidgets.QDialogButtonBox(QtWidgets.QDialogButtonBox.StandardButton.Save
                                             | QtWidgets.QDialogButtonBox.StandardButton.Cancel)
        buttons.accepted.connect(self.save)
        buttons.rejected.connect(self.reject)
        layout = QtWidgets.QVBoxLayout(self)
        layout.addWidget(tabs, 1)
        layout.addWidget(self.message)
        layout.addWidget(buttons)

    def _text(self, form: QtWidgets.QFormLayout, md: dict, field: str, label: str) -> None:
        edit = QtWidgets.QPlainTextEdit(md[field])
        edit.setTabChangesFocus(True)
        edit.setFixedHeight(edit.fontMetrics().lineSpacing() * 3 + 12)
        self.texts[field] = edit
        form.addRow(label, edit)

    @staticmethod
    def _history_table(history: list[dict]) -> QtWidgets.QTableWidget:
        rows = [(event["at"], event["by"], change)
                for event in reversed(history) for change in event["changes"]]
        table = QtWidgets.QTableWidget(len(rows), 4)
        table.setHorizontalHeaderLabels(["When", "Who", "Field", "Old → new"])
        for row, (at, by, change) in enumerate(rows):
            cells = (format_recorded(at) or at, by, change["path"],
                     f"{_value_text(change['old']) or '(empty)'} → "
                     f"{_value_text(change['new']) or '(empty)'}")
            for column, text in enumerate(cells):
                item = QtWidgets.QTableWidgetItem(text)
                item.setToolTip(at if column == 0 else text)
                table.setItem(row, column, item)
        table.verticalHeader().setVisible(False)
        table.horizontalHeader().setStretchLastSection(True)
        table.setEditTriggers(QtWidgets.QAbstractItemView.EditTrigger.NoEditTriggers)
        table.resizeColumnsToContents()
        return table

    def changes(self) -> dict:
        """The fields the user changed: metadata path -> new value."""
        md = self.entry.metadata
        changed: dict = {}

        def differs(path, old, new):
            if new.strip() != (old or "").strip():
                changed[path] = new

        for field, edit in self.lines.items():
            differs(field, md[field], edit.text())
        for field, edit in self.texts.items():
            differs(field, md[field], edit.toPlainText())
        for key, edit in self.dance.items():
            differs(f"dance.{key}", md["dance"][key], edit.text())
        by_slot = {d["slot"]: d for d in md["dancers"]}
        for slot, (name, role) in self.dancers.items():
            known = by_slot.get(slot, {"name": "", "role": ""})
            differs(f"dancers.{slot + 1}.name", known["name"], name.text())
            differs(f"dancers.{slot + 1}.role", known["role"], role.text())
        differs("licence", md["licence"], self.licence.currentText())
        number = self.take_number.value() or None
        if number != md["take_number"]:
            changed["take_number"] = number
        tags = [t.strip() for t in self.tags.text().split(",") if t.strip()]
        if tags != md["tags"]:
            changed["tags"] = tags
        return changed

    def save(self) -> bool:
        """Save the changed fields; True when saved (the dialog closes), else the
        message says why and nothing was saved."""
        changes = self.changes()
        if changes:
            problem = self._save(self.entry.path, changes)
            if problem is not None:
                self.message.setText(problem)
                self.message.setVisible(True)
                return False
        self.accept()
        return True


REPLACE, SKIP, CANCEL = "replace", "skip", "cancel"
FORMAT_TIPS = {"bvh": "BVH per dancer, with the conversion settings below",
               "csv": "Joints in tidy long form: time_s, body, joint, x_m, y_m, z_m, state",
               "c3d": "C3D: joints as points, in millimetres, at the take's frame rate",
               "raw": "The original recording (.ktake), byte for byte"}


class ExportDialog(QtWidgets.QDialog):
    """What to export the selected takes as, and where: the formats, the folder (or the
    bag's, for an archival package), cleanup and the conversion settings.

    ``formats`` and ``folder`` are offered (the last export's, in the
    Library pane), the conversion settings are today's (``settings``).  A
    folder inside the library is refused: the catalogue would list the
    exported copies of the takes as takes.
    """

    def __init__(self, settings: Settings, takes: list[Path], *, folder: Path,
                 formats=EXPORT_FORMATS, library_folder: Path | None = None, parent=None):
        super().__init__(parent)
        self._library_folder = None if library_folder is None else Path(library_folder).absolute()
        n = len(takes)
        self.setWindowTitle(f"Export {n} take{'s' * (n != 1)}")
        form = QtWidgets.QFormLayout(self)
        row = QtWidgets.QHBoxLayout()
        self.format_boxes: dict[str, QtWidgets.QCheckBox] = {}
        for fmt in EXPORT_FORMATS:
            box = QtWidgets.QCheckBox(fmt.upper() if fmt != "raw" else "the take itself")
            box.setToolTip(FORMAT_TIPS[fmt])
            box.setChecked(fmt in formats)
            row.addWidget(box)
            self.format_boxes[fmt] = box
        form.addRow("Formats", row)
        field, self.folder_edit = folder_field(Path(folder), "Folder for the exported files", self)
        form.addRow("Folder", field)
        self.bag_box = QtWidgets.QCheckBox("Make an archival package (BagIt) in this folder")
        self.bag_box.setToolTip("A BagIt bag (RFC 8493) with the takes, their exports, "
                                "metadata.json (Dublin Core) and a README of the formats; the "
                                "folder must be new or empty")
        form.addRow("", self.bag_box)
        self.conversion = ConversionFields(settings)
        self.conversion.add_rows(form)
        self.message = QtWidgets.QLabel()
        self.message.setStyleSheet("color: #c62828;")
        self.message.setWordWrap(True)
        self.message.setVisible(False)
        form.addRow(self.message)
        buttons = QtWidgets.QDialogButtonBox(QtWidgets.QDialogButtonBox.StandardButton.Ok
                                             | QtWidgets.QDialogButtonBox.StandardButton.Cancel)
        buttons.button(QtWidgets.QDialogButtonBox.StandardButton.Ok).setText("Export")
        buttons.accepted.connect(self.accept)
        buttons.rejected.connect(self.reject)
        form.addRow(buttons)

    def formats(self) -> list[str]:
        return [fmt for fmt, box in self.format_boxes.items() if box.isChecked()]

    def folder(self) -> Path:
        return Path(self.folder_edit.text().strip()).expanduser()

    def make_bag(self) -> bool:
        return self.bag_box.isChecked()

    def clean(self) -> bool:
        return self.conversion.clean.isChecked()

    def bvh_options(self) -> dict:
        """The conversion settings of the BVH files (cleanup aside: :meth:`clean`)."""
        return {k: v for k, v in self.conversion.options().items() if k != "clean"}

    def problem(self) -> str | None:
        """Why the choices cannot be exported (None if they can)."""
        if not self.formats():
            return "Choose at least one format"
        if not self.folder_edit.text().strip():
            return "Choose a folder"
        folder = self.folder().absolute()
        library = self._library_folder
        if library is not None and (folder == library or library in folder.parents):
            return (f"{folder}: inside the library {library}; choose a folder outside it (its "
                    f"copies of the takes would be listed as takes)")
        return None

    def accept(self) -> None:
        problem = self.problem()
        if problem is not None:
            self.message.setText(problem)
            self.message.setVisible(True)
            return
        super().accept()


def ask_conflicts(parent: QtWidgets.QWidget, plan) -> str:
    """Replace, Skip or Cancel, asked before exporting over files in the way
    (``plan.conflicts``: files there that this export did not write, or that changed)."""
    conflicts = plan.conflicts
    names = "\n".join(f"{c.name}: {c.reason}" for c in conflicts[:8])
    more = f"\n… and {len(conflicts) - 8} more" if len(conflicts) > 8 else ""
    return ask(parent, "Export", f"{len(conflicts)} file{'s' * (len(conflicts) != 1)} in "
               f"{plan.to} would be written over:\n{names}{more}",
               "Replace writes over them; Skip leaves them as they are and writes the rest. "
               "Files already exported from these takes are skipped either way.",
               [("Replace", ButtonRole.DestructiveRole, REPLACE),
                ("Skip", ButtonRole.AcceptRole, SKIP)], default=SKIP, cancel=CANCEL)


def ask_replace_bag(parent: QtWidgets.QWidget, bag_dir: Path) -> bool:
    """Whether to replace the bag (or the non-empty folder) at ``bag_dir``."""
    return ask(parent, "Export", f"{bag_dir} is not empty.",
               "Replace the bag that is there? (A folder that is not a bag is never replaced.)",
               [("Replace", ButtonRole.DestructiveRole, REPLACE)], default=CANCEL,
               cancel=CANCEL) == REPLACE

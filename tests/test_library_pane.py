"""The Library pane on the catalogue (issue 11, "In the app"): real widgets, pytest-qt.

Columns from the catalogue (no take file opened), sort, search and field
filters, in-place edits and the details dialog writing the journal, bad
values said in one line, rename/delete/undo keeping the journal with the
take, the fixity badge after a flipped byte and Verify, a damaged catalogue
rebuilt, the file-system watcher, and the progress dialogs of the workers
closing on cancel and on error.
"""

from __future__ import annotations

import os
import shutil

import pytest

pytest.importorskip("PySide6")
pytest.importorskip("pytestqt")

from PySide6 import QtCore, QtWidgets  # noqa: E402
from PySide6.QtCore import Qt  # noqa: E402

import kinect.library.catalogue as catalogue_module  # noqa: E402
from app.library import (BVH, COLUMNS, DANCE, DANCERS, DURATION, FIXITY, PLACE, RECORDED,  # noqa: E402
                         TITLE, LibraryPane)
from app.library_dialogs import DetailsDialog  # noqa: E402
from app.workers import WorkerProgress  # noqa: E402
from kinect.library import CATALOGUE_NAME, Library, journal, journal_path, record_written  # noqa: E402
from kinect.recordings import open_recording  # noqa: E402
from kinect.take import write_take  # noqa: E402
from resources import DEMO_TAKE  # noqa: E402
from tests.library_fixtures import controller, folder, trash_home  # noqa: E402, F401 - fixtures

TIMEOUT_MS = 30000


@pytest.fixture(scope="module")
def short_demo():
    """Two seconds of the demo duet: real motion, small files."""
    import dataclasses

    demo = open_recording(DEMO_TAKE)
    n = 60
    return dataclasses.replace(
        demo, positions_m=demo.positions_m[:n], states=demo.states[:n], times_s=demo.times_s[:n],
        body_ids=demo.body_ids[:n],
        orientations_abs=None if demo.orientations_abs is None else demo.orientations_abs[:n],
        orientations_hier=None if demo.orientations_hier is None else demo.orientations_hier[:n],
        floor_planes=None if demo.floor_planes is None else demo.floor_planes[:n],
        frame_values={k: v[:n] for k, v in demo.frame_values.items()}, meta={})


@pytest.fixture
def library(folder, short_demo):
    """Three takes with their checksums recorded, as the recorder leaves them."""
    takes = {
        "jota": dict(title="Jota de Calanda", dance="jota", body_names=["Ana", "Luis"],
                     start_time="2026-12-15T09:30:00+01:00", place="Calanda"),
        "salsa": dict(title="Salsa basic", dance="salsa", body_names=["José", ""],
                      start_time="2027-01-20T18:00:00+01:00", place="Studio 2"),
        "solo": dict(title="Flamenco solo", dance="flamenco", body_names=["Carmen"],
                     start_time="2026-11-02T11:00:00+01:00", place="Sevilla"),
    }
    paths = {}
    for name, meta in takes.items():
        path = folder / f"{name}.ktake"
        motion = short_demo if name != "solo" else _one_dancer(short_demo)
        write_take(path, motion, **meta)
        record_written(path, path, "take")
        paths[name] = path
    return paths


def _one_dancer(motion):
    import dataclasses

    import numpy as np

    body_ids = motion.body_ids.copy()
    body_ids[:, 1] = 0
    positions = motion.positions_m.copy()
    positions[:, 1] = np.nan
    states = motion.states.copy()
    states[:, 1] = 0
    return dataclasses.replace(motion, positions_m=positions, states=states, body_ids=body_ids)


@pytest.fixture
def open_pane(qtbot, controller, settings):
    panes = []

    def open_():
        w = LibraryPane(controller, settings)
        w.resize(1100, 320)
        w.show()
        panes.append(w)
        qtbot.waitUntil(lambda: not w.refreshing, timeout=TIMEOUT_MS)
        return w

    yield open_
    # Closed here, not by qtbot (it closes its widgets before this runs): the pane
    # must hear its workers end first.
    for w in panes:
        w.shutdown()
        qtbot.waitUntil(lambda: not w.refreshing and not w.busy_with_task, timeout=TIMEOUT_MS)
        w.close()
        w.deleteLater()


@pytest.fixture
def pane(open_pane, library):
    return open_pane()


@pytest.fixture
def progress_dialogs(monkeypatch) -> list:
    """Every WorkerProgress made during the test, in order."""
    made = []
    original = WorkerProgress.__init__

    def keep(self, *args, **kwargs):
        original(self, *args, **kwargs)
        made.append(self)

    monkeypatch.setattr(WorkerProgress, "__init__", keep)
    return made


def open_editor(qtbot, pane) -> QtWidgets.QLineEdit:
    """The table's cell editor now open (an old one may linger until deleted)."""
    def shown():
        return [e for e in pane.table.viewport().findChildren(QtWidgets.QLineEdit) if e.isVisible()]
    qtbot.waitUntil(lambda: len(shown()) == 1, timeout=3000)
    return shown()[0]


def closed(dialog) -> bool:
    """A progress dialog is gone: hidden, or already deleted."""
    from shiboken6 import isValid

    return not isValid(dialog) or not dialog.isVisible()


def titles(pane):
    return [pane.entry_for(t).title for t in pane.takes()]


# -- the columns, from the catalogue --------------------------------------------------------------

def test_the_columns_show_the_catalogue_without_opening_a_take(qtbot, folder, library, open_pane,
                                                              monkeypatch):
    Library(folder).close()  # the catalogue exists and is up to date

    def no_reading(path):
        raise AssertionError(f"{path} was opened")

    monkeypatch.setattr(catalogue_module, "open_take", no_reading)
    pane = open_pane()
    jota = library["jota"]
    assert pane.cell(jota, TITLE) == "Jota de Calanda, take 1"
    assert pane.cell(jota, DANCERS) == "Ana, Luis"
    assert pane.cell(library["solo"], DANCERS) == "Carmen"
    assert pane.cell(jota, DANCE) == "jota" and pane.cell(jota, PLACE) == "Calanda"
    assert pane.cell(jota, DURATION) == "00:02.0"
    assert pane.cell(jota, RECORDED) == "2026-12-15 08:30"  # local time (UTC here) of 09:30+01:00
    assert pane.cell(jota, FIXITY) == "unchecked"
    assert pane.cell(jota, BVH) == "not converted"
    header = [pane.model.headerData(k, Qt.Orientation.Horizontal) for k in range(len(COLUMNS))]
    assert header == list(COLUMNS)
    tip = pane.model.index(pane.model.row_of(jota), FIXITY).data(Qt.ItemDataRole.ToolTipRole)
    assert "unchecked: jota.ktake (take)" in tip
    assert pane.count_label.text() == "3 takes"


def test_newest_first_then_sorted_by_a_header_click(qtbot, pane):
    assert titles(pane) == ["Salsa basic", "Jota de Calanda", "Flamenco solo"]
    header = pane.table.horizontalHeader()

    def click(column):
        x = header.sectionViewportPosition(column) + header.sectionSize(column) // 2
        qtbot.mouseClick(header.viewport(), Qt.MouseButton.LeftButton, pos=QtCore.QPoint(x, 5))

    click(TITLE)
    assert titles(pane) == ["Flamenco solo", "Jota de Calanda", "Salsa basic"]
    click(TITLE)
    assert titles(pane) == ["Salsa basic", "Jota de Calanda", "Flamenco solo"]
    click(PLACE)  # sorted by the model: the catalogue has no order for it
    assert [pane.entry_for(t).metadata["place"] for t in pane.takes()] == ["Calanda", "Sevilla",
                                                                          "Studio 2"]
    click(DANCERS)
    by_dancers = ["Jota de Calanda", "Flamenco solo", "Salsa basic"]  # ana luis, carmen, jose
    if header.sortIndicatorOrder() == Qt.SortOrder.DescendingOrder:
        by_dancers.reverse()
    assert header.sortIndicatorSection() == DANCERS and titles(pane) == by_dancers


def test_search_words_field_filters_and_a_bad_query(qtbot, pane, library):
    pane.search.setText("jose")  # accents and case folded
    assert titles(pane) == ["Salsa basic"] and pane.count_label.text() == "1 found"
    pane.search.setText("dancer:ana")
    assert titles(pane) == ["Jota de Calanda"]
    pane.search.setText("place:studio dance:salsa")
    assert titles(pane) == ["Salsa basic"]
    pane.search.setText("after:2026-12 before:2027")
    assert titles(pane) == ["Jota de Calanda"]
    pane.search.setText("after:xyz")
    assert pane.query_message.isVisible()
    assert pane.query_message.text() == "after:xyz: give a date as 2026, 2026-12 or 2026-12-15"
    assert titles(pane) == ["Jota de Calanda"]  # the last good search still shows
    pane.search.setText("fixity:unchecked")
    assert not pane.query_message.isVisible() and len(pane.takes()) == 3
    assert "dancer:" in pane.search.placeholderText() and "after:" in pane.search.placeholderText()


def test_multi_select_gives_every_selected_take(pane, library):
    pane.select_takes([library["jota"], library["solo"]])
    assert set(pane.selected_takes()) == {library["jota"], library["solo"]}
    assert "Review" not in [a.text() for a in pane.build_menu().actions()]


# -- editing -----------------------------------------------------------------------------------------

def test_an_in_place_edit_writes_a_journal_edit_and_the_row_updates(qtbot, pane, library):
    take = library["jota"]
    frames_before = take.read_bytes()
    index = pane.model.index(pane.model.row_of(take), DANCE)
    pane.table.setCurrentIndex(index)
    pane.activateWindow()
    qtbot.waitUntil(lambda: QtWidgets.QApplication.activeWindow() is pane, timeout=3000)
    pane.table.setFocus()
    qtbot.keyClick(pane.table, Qt.Key.Key_F2)
    editor = open_editor(qtbot, pane)
    assert editor is not None and editor.text() == "jota"
    editor.selectAll()
    with qtbot.waitSignal(pane.metadata_changed, timeout=3000) as changed:
        qtbot.keyClicks(editor, "jota aragonesa")
        qtbot.keyClick(editor, Qt.Key.Key_Return)
    assert changed.args == [take]
    assert pane.cell(take, DANCE) == "jota aragonesa"
    edit = journal.read(take).edits[-1]
    assert edit["changes"] == [{"path": "dance.name", "old": "jota", "new": "jota aragonesa"}]
    assert take.read_bytes() == frames_before  # the take file is never rewritten
    # F2 on a cell not edited in place edits the title.
    pane.table.setCurrentIndex(pane.model.index(pane.model.row_of(take), DURATION))
    qtbot.keyClick(pane.table, Qt.Key.Key_F2)
    editor = open_editor(qtbot, pane)
    assert editor.text() == "Jota de Calanda"
    qtbot.keyClick(editor, Qt.Key.Key_Escape)


def test_a_bad_in_place_value_says_one_line_and_changes_nothing(qtbot, pane, library):
    take = library["salsa"]
    index = pane.model.index(pane.model.row_of(take), TITLE)
    before = journal.read(take).edits
    with qtbot.waitSignal(pane.error, timeout=1000) as error:
        assert not pane.model.setData(index, "Salsa\x07basic")
    assert "salsa.ktake" in error.args[0] and "control characters" in error.args[0]
    assert "\n" not in error.args[0]
    assert journal.read(take).edits == before and pane.cell(take, TITLE) == "Salsa basic, take 1"


def test_the_details_dialog_edits_every_field_and_shows_the_history(qtbot, pane, library):
    take = library["jota"]
    n_before = len(journal.read(take).edits)
    dialog = pane.details(take)
    assert isinstance(dialog, DetailsDialog) and set(dialog.dancers) == {0, 1}
    assert dialog.recorded_at.isReadOnly()
    name, role = dialog.dancers[1]
    assert name.text() == "Luis"
    name.setText("Luis Pérez")
    role.setText("follow")
    dialog.dance["region"].setText("Bajo Aragón")
    dialog.texts["notes"].setPlainText("Festival recording")
    dialog.licence.setCurrentText("CC-BY-4.0")
    dialog.tags.setText("festival, duet")
    dialog.take_number.setValue(3)
    with qtbot.waitSignal(pane.metadata_changed, timeout=1000):
        assert dialog.save()
    md = pane.entry_for(take).metadata
    assert md["dancers"][1] == {"slot": 1, "name": "Luis Pérez", "role": "follow"}
    assert md["dance"]["region"] == "Bajo Aragón" and md["notes"] == "Festival recording"
    assert md["licence"] == "CC-BY-4.0" and md["tags"] == ["festival", "duet"]
    assert pane.cell(take, TITLE) == "Jota de Calanda, take 3"
    assert pane.cell(take, DANCERS) == "Ana, Luis Pérez"
    edits = journal.read(take).edits[n_before:]
    assert len(edits) == 1 and {c["path"] for c in edits[0]["changes"]} == {
        "dancers.2.name", "dancers.2.role", "dance.region", "notes", "licence", "tags",
        "take_number"}
    # Opened again, it lists the history: who, when, field, old -> new.
    again = pane.details(take)
    table = again.history
    rows = {table.item(r, 2).text(): table.item(r, 3).text() for r in range(table.rowCount())}
    assert rows["dancers.2.name"] == "Luis → Luis Pérez"
    assert rows["tags"] == "(empty) → festival, duet"
    assert table.item(0, 1).text() == edits[0]["by"]
    assert again.tabs.tabText(1) == f"History ({table.rowCount()})"
    again.reject()


def test_a_bad_value_in_the_details_is_said_and_nothing_is_saved(qtbot, pane, library):
    take = library["salsa"]
    before = journal.read(take).edits
    dialog = pane.details(take)
    dialog.lines["place"].setText("Studio 3")
    dialog.lines["title"].setText("Salsa\x01")
    assert not dialog.save()
    assert dialog.isVisible() and dialog.message.isVisible()
    assert "control characters" in dialog.message.text() and "salsa.ktake" in dialog.message.text()
    assert journal.read(take).edits == before
    dialog.lines["title"].setText("Salsa, basic step")
    assert dialog.save() and not dialog.isVisible()
    assert pane.entry_for(take).metadata["place"] == "Studio 3"


def test_enter_reviews_the_current_take(qtbot, pane, library):
    take = library["salsa"]
    pane.table.setCurrentIndex(pane.model.index(pane.model.row_of(take), DURATION))
    pane.activateWindow()
    qtbot.waitUntil(lambda: QtWidgets.QApplication.activeWindow() is pane, timeout=3000)
    pane.table.setFocus()
    with qtbot.waitSignal(pane.review_requested, timeout=1000) as asked:
        qtbot.keyClick(pane.table, Qt.Key.Key_Return)
    assert asked.args == [take]


def test_double_click_on_the_dancers_opens_the_details(qtbot, pane, library):
    take = library["solo"]
    pane.table.doubleClicked.emit(pane.model.index(pane.model.row_of(take), DANCERS))
    qtbot.waitUntil(lambda: pane.details_dialog.isVisible(), timeout=1000)
    assert pane.details_dialog.entry.path == take
    pane.details_dialog.reject()


# -- rename, delete, undo ----------------------------------------------------------------------------

def test_rename_keeps_the_journal_and_the_checksums_with_the_take(qtbot, pane, library, folder):
    take = library["jota"]
    pane.library.edit(take, {"notes": "before the rename"})
    new = pane.rename(take, "jota-calanda")
    assert new == folder / "jota-calanda.ktake" and journal_path(new).exists()
    assert not journal_path(take).exists()
    assert take not in pane.takes() and new in pane.takes()
    entry = pane.entry_for(new)
    assert entry.metadata["notes"] == "before the rename" and entry.fixity == "unchecked"
    assert [f["path"] for f in pane.library.files(new)] == [str(new)]
    pane.verify()
    qtbot.waitUntil(lambda: not pane.busy_with_task, timeout=TIMEOUT_MS)
    assert pane.cell(new, FIXITY) == "ok"
    assert pane.last_verify_report.missing == []  # the old name is not looked for


def test_delete_and_undo_keep_the_journal_with_the_take(qtbot, pane, library, trash_home):
    take = library["salsa"]
    pane.library.edit(take, {"place": "Studio 9"})
    pane.select_takes([take])
    pane.delete_selected()
    assert not take.exists() and not journal_path(take).exists()
    assert take not in pane.takes()
    assert Library(pane.library.folder).entries("place:studio") == []  # forgotten, not "missing"
    pane.undo_action.trigger()
    assert take.exists() and journal_path(take).exists() and take in pane.takes()
    assert pane.entry_for(take).metadata["place"] == "Studio 9"
    assert pane.selected_takes() == [take]


# -- fixity --------------------------------------------------------------------------------------------

def test_a_flipped_byte_shows_changed_after_verify(qtbot, pane, library):
    take = library["solo"]
    data = bytearray(take.read_bytes())
    data[len(data) // 2] ^= 0x01
    stat = take.stat()
    take.write_bytes(bytes(data))
    os.utime(take, ns=(stat.st_atime_ns, stat.st_mtime_ns))  # as a bit rot would: same size, same time
    messages = []
    pane.message.connect(messages.append)
    pane.verify_action.trigger()
    qtbot.waitUntil(lambda: not pane.busy_with_task, timeout=TIMEOUT_MS)
    assert pane.cell(take, FIXITY) == "changed"
    assert pane.cell(library["jota"], FIXITY) == "ok"
    assert any(m.startswith("Verified 3 files: 1 changed, 0 missing, 0 unknown") for m in messages)
    tip = pane.model.index(pane.model.row_of(take), FIXITY).data(Qt.ItemDataRole.ToolTipRole)
    assert "changed: solo.ktake" in tip
    pane.search.setText("fixity:changed")
    assert pane.takes() == [take]


def test_the_verify_progress_closes_on_cancel_and_on_error(qtbot, pane, monkeypatch,
                                                           progress_dialogs):
    dialogs = progress_dialogs

    def slow_verify(self, *, progress=None, cancelled=lambda: False):
        progress(1, 100)
        while not cancelled():
            QtCore.QThread.msleep(5)
        return catalogue_module.VerifyReport([], [], [], [])

    monkeypatch.setattr(Library, "verify", slow_verify)
    pane.verify()
    qtbot.waitUntil(lambda: dialogs and dialogs[0].isVisible(), timeout=5000)
    dialogs[0].findChild(QtWidgets.QPushButton).click()  # its Cancel button, as a user would
    qtbot.waitUntil(lambda: not pane.busy_with_task, timeout=TIMEOUT_MS)
    assert closed(dialogs[0])

    def broken_verify(self, **_kwargs):
        raise OSError(5, "Input/output error", str(self.folder / "solo.ktake"))

    monkeypatch.setattr(Library, "verify", broken_verify)
    with qtbot.waitSignal(pane.error, timeout=TIMEOUT_MS) as error:
        pane.verify()
    qtbot.waitUntil(lambda: not pane.busy_with_task, timeout=TIMEOUT_MS)
    assert "solo.ktake: Input/output error" in error.args[0]
    assert len(dialogs) == 2 and closed(dialogs[1])


# -- the catalogue file and the folder -----------------------------------------------------------------

def test_a_damaged_catalogue_is_rebuilt_when_the_pane_opens(qtbot, folder, library, open_pane):
    Library(folder).close()
    (folder / CATALOGUE_NAME).write_bytes(b"this is not a database" * 100)
    for suffix in ("-wal", "-shm"):
        (folder / (CATALOGUE_NAME + suffix)).unlink(missing_ok=True)
    pane = open_pane()
    qtbot.waitUntil(lambda: len(pane.takes()) == 3, timeout=TIMEOUT_MS)
    assert list(folder.glob(CATALOGUE_NAME + ".damaged-*"))
    assert pane.cell(library["jota"], TITLE) == "Jota de Calanda, take 1"


def test_what_the_catalogue_reports_reaches_the_pane(qtbot, pane, folder):
    notices = []
    pane.notice.connect(notices.append)
    (folder / "broken.ktake").write_bytes(b"KTAKE\r\n\x1a" + b"\x00" * 100)
    pane.refresh()
    qtbot.waitUntil(lambda: folder / "broken.ktake" in pane.takes(), timeout=TIMEOUT_MS)
    assert any("broken.ktake" in text for text in notices)


def test_a_take_copied_into_the_folder_appears_by_itself(qtbot, pane, library, folder):
    shutil.copy(library["solo"], folder / "copied.ktake")
    qtbot.waitUntil(lambda: folder / "copied.ktake" in pane.takes(), timeout=TIMEOUT_MS)
    (folder / "copied.ktake").unlink()
    qtbot.waitUntil(lambda: folder / "copied.ktake" not in pane.takes(), timeout=TIMEOUT_MS)


# -- export ------------------------------------------------------------------------------------------

def answer_next_box(button_text: str, seen: list | None = None):
    """Click ``button_text`` in the next modal message box (it blocks, as for a user)."""
    def poll():
        box = QtWidgets.QApplication.activeModalWidget()
        if not isinstance(box, QtWidgets.QMessageBox):
            QtCore.QTimer.singleShot(20, poll)
            return
        if seen is not None:
            seen.append(box.text())
        next(b for b in box.buttons() if b.text().replace("&", "") == button_text).click()
    QtCore.QTimer.singleShot(0, poll)


def wait_for_task(qtbot, pane):
    qtbot.waitUntil(lambda: not pane.busy_with_task, timeout=120_000)


EXPORT = dict(formats=["bvh", "csv", "c3d", "raw"], clean=False, bvh_options={})


def test_two_selected_takes_export_in_every_format_through_the_dialog(qtbot, pane, library,
                                                                       tmp_path):
    from kinect.library.export import plan_export

    out = tmp_path / "exports"
    pane.select_takes([library["jota"], library["solo"]])
    # Named after the titles (and take numbers: kinect.library.export's names).
    planned = {f.name for f in plan_export([library["jota"], library["solo"]], out).files}
    assert {n.split(" take")[0].rsplit(".", 1)[0].split("_")[0] for n in planned} == {
        "Jota de Calanda", "Flamenco solo"}

    def fill():
        dialog = QtWidgets.QApplication.activeModalWidget()
        if dialog is None or dialog.windowTitle() != "Export 2 takes":
            QtCore.QTimer.singleShot(20, fill)
            return
        dialog.folder_edit.setText(str(pane.library.folder / "inside"))
        dialog.accept()  # refused: inside the library
        assert dialog.isVisible() and "inside the library" in dialog.message.text()
        dialog.folder_edit.setText(str(out))
        dialog.conversion.clean.setChecked(False)
        dialog.accept()

    QtCore.QTimer.singleShot(0, fill)
    pane.export_action.trigger()
    wait_for_task(qtbot, pane)
    result = pane.last_export_result
    assert result.failed == [] and not result.cancelled
    names = {p.name for p in out.iterdir()}
    assert planned | {"SHA256SUMS"} <= names
    assert len(result.written) == len(planned) == 2 * 3 + 2 + 1  # 3 BVH files in all
    offered = []

    def look():
        dialog = QtWidgets.QApplication.activeModalWidget()
        if dialog is None or not dialog.windowTitle().startswith("Export"):
            QtCore.QTimer.singleShot(20, look)
            return
        offered.append((dialog.folder(), dialog.formats()))
        dialog.reject()

    QtCore.QTimer.singleShot(0, look)
    pane.export_action.trigger()  # the next export offers the same folder and formats
    assert offered == [(out, ["bvh", "csv", "c3d", "raw"])]
    # Each export's checksum is in its take's journal: the library's fixity covers it.
    kinds = {r.kind for r in journal.read(library["jota"]).files.values()}
    assert {"csv", "c3d", "bvh", "raw"} <= kinds
    qtbot.waitUntil(lambda: not pane.refreshing, timeout=TIMEOUT_MS)
    assert len(pane.library.files(library["jota"])) == 1 + 2 + 3  # take, 2 BVH, csv, c3d, raw


def test_the_step_after_planning_runs_from_the_event_loop_not_inside_the_workers_signal(
        qtbot, pane, library, tmp_path, monkeypatch):
    # It may open a modal dialog, during which the finished worker is let go of: its
    # signal must not still be on the stack (a segfault, seen once under load).
    senders = []
    original = pane._export_plan

    def spy(plan):
        senders.append(pane.sender())
        return original(plan)

    monkeypatch.setattr(pane, "_export_plan", spy)
    out = tmp_path / "exports"
    out.mkdir()
    pane.start_export([library["salsa"]], out, **{**EXPORT, "formats": ["csv"]})
    qtbot.waitUntil(lambda: bool(senders), timeout=120_000)
    wait_for_task(qtbot, pane)
    assert senders == [pane._after_timer]
    assert any(p.suffix == ".csv" for p in out.rglob("*"))  # and the export went on


def test_files_in_the_way_are_asked_about_before_anything_is_written(qtbot, pane, library, tmp_path):
    from kinect.library.export import plan_export

    out = tmp_path / "exports"
    out.mkdir()
    csv_file, raw_file = (f.path for f in plan_export([library["salsa"]], out,
                                                      formats=["csv", "raw"]).files)
    mine = csv_file
    mine.write_text("not an export")
    seen = []
    answer_next_box("Cancel", seen)
    pane.start_export([library["salsa"]], out, **{**EXPORT, "formats": ["csv", "raw"]})
    wait_for_task(qtbot, pane)
    assert mine.name in seen[0] and sorted(p.name for p in out.iterdir()) == [mine.name]
    answer_next_box("Skip")
    pane.start_export([library["salsa"]], out, **{**EXPORT, "formats": ["csv", "raw"]})
    wait_for_task(qtbot, pane)
    assert mine.read_text() == "not an export" and raw_file.exists()
    answer_next_box("Replace")
    pane.start_export([library["salsa"]], out, **{**EXPORT, "formats": ["csv", "raw"]})
    wait_for_task(qtbot, pane)
    assert mine.read_text().startswith("time_s,")
    assert pane.last_export_result.skipped == [raw_file]  # done: resumed


def test_the_export_progress_closes_on_cancel_and_on_error(qtbot, pane, library, tmp_path,
                                                           monkeypatch, progress_dialogs):
    import app.library as pane_module
    from kinect.library.export import ExportResult

    dialogs = progress_dialogs

    def endless_export(plan, *, force, progress, cancelled, **_):
        progress(0, 4, "exporting")
        while not cancelled():
            QtCore.QThread.msleep(5)
        return ExportResult(cancelled=True)

    monkeypatch.setattr(pane_module, "run_export", endless_export)
    pane.start_export([library["jota"], library["salsa"]], tmp_path / "out", **EXPORT)
    qtbot.waitUntil(lambda: len(dialogs) == 2 and dialogs[1].isVisible(), timeout=TIMEOUT_MS)
    assert closed(dialogs[0])  # the planning's
    dialogs[1].findChild(QtWidgets.QPushButton).click()
    wait_for_task(qtbot, pane)
    assert closed(dialogs[1]) and pane.last_export_result.cancelled

    def failing_export(plan, **_):
        raise OSError(28, "No space left on device", str(plan.to / "x.csv"))

    monkeypatch.setattr(pane_module, "run_export", failing_export)
    with qtbot.waitSignal(pane.error, timeout=TIMEOUT_MS) as error:
        pane.start_export([library["jota"]], tmp_path / "out", **EXPORT)
        wait_for_task(qtbot, pane)
    assert "x.csv: No space left on device" in error.args[0]
    assert all(closed(d) for d in dialogs)
    # A real error while planning: the folder is a file.
    (tmp_path / "a file").write_text("")
    with qtbot.waitSignal(pane.error, timeout=TIMEOUT_MS) as error:
        pane.start_export([library["jota"]], tmp_path / "a file", **EXPORT)
        wait_for_task(qtbot, pane)
    assert "a file: not a folder" in error.args[0] and all(closed(d) for d in dialogs)


def test_an_archival_package_of_the_selected_takes_validates(qtbot, pane, library, tmp_path):
    bagit = pytest.importorskip("bagit")
    bag_dir = tmp_path / "bag"
    pane.start_export([library["jota"], library["solo"]], bag_dir, bag=True,
                      **{**EXPORT, "formats": ["csv", "raw"]})
    wait_for_task(qtbot, pane)
    assert pane.last_export_result[0] == bag_dir
    bagit.Bag(str(bag_dir)).validate()
    assert len(list((bag_dir / "data").glob("Jota de Calanda*/metadata.json"))) == 1
    # A bag there already: asked first, and Cancel leaves it.
    answer_next_box("Cancel")
    assert not pane.start_export([library["jota"]], bag_dir, bag=True, **EXPORT)
    bagit.Bag(str(bag_dir)).validate()


# -- a real recording, end to end ------------------------------------------------------------------

def test_a_take_recorded_from_a_dataset_file_is_catalogued_converted_verified_and_caught(
        qtbot, open_pane, controller, folder, data_dir):
    """Record from an MSRC-12 file as the app does, and follow the take through the pane:
    its source and credits in the details, its BVH files checksummed, Verify ok, then
    a changed byte caught."""
    source = sorted((data_dir / "msrc-12").glob("*.csv"))[0]
    pane = open_pane()
    controller.open_source(source)
    qtbot.waitUntil(lambda: controller.latest() is not None, timeout=10_000)
    controller.set_take_info(title="Gesture study")
    controller.start_recording()
    qtbot.waitUntil(lambda: controller.recording_frames >= 45, timeout=20_000)
    take = controller.take_path
    with qtbot.waitSignal(controller.conversion_finished, timeout=120_000):
        controller.stop_recording()
    qtbot.waitUntil(lambda: pane.cell(take, BVH) == "1 file" and not pane.refreshing,
                    timeout=TIMEOUT_MS)
    entry = pane.entry_for(take)
    assert entry.title == "Gesture study" and entry.metadata["source"]
    assert "MSRC-12" in entry.metadata["credits"]
    dialog = pane.details(take)
    assert "Fothergill" in dialog.texts["credits"].toPlainText()
    dialog.reject()
    kinds = sorted(f["kind"] for f in pane.library.files(take))
    assert "bvh" in kinds
    pane.verify()
    wait_for_task(qtbot, pane)
    assert pane.cell(take, FIXITY) == "ok"
    bvh = pane.model.bvh_files(pane.model.row_of(take))[0]
    data = bytearray(bvh.read_bytes())
    data[len(data) // 2] ^= 0x20
    bvh.write_bytes(bytes(data))
    pane.verify()
    wait_for_task(qtbot, pane)
    assert pane.cell(take, FIXITY) == "changed"
    assert pane.last_verify_report.changed == [bvh]

"""A take's files moved together (rename, trash with undo), and the takes list's
behaviours the Library pane keeps: columns, states while recording and converting,
convert from the menu, the folder followed."""

from __future__ import annotations

import os

import pytest

pytest.importorskip("PySide6")
pytest.importorskip("pytestqt")

from PySide6.QtCore import Qt  # noqa: E402
from PySide6.QtWidgets import QApplication  # noqa: E402

from app.capture import bvh_files_of  # noqa: E402
from app.library import (BVH, DANCE, DANCERS, DANCERS_ROLE, DURATION, NOT_CONVERTED,  # noqa: E402
                         RECORDED, TITLE, UNREADABLE, LibraryPane, format_recorded)
from app.takes import Trash, rename_take, take_files  # noqa: E402
from kinect.errors import KinectError  # noqa: E402
from kinect.library import journal, journal_path, record_written  # noqa: E402
from kinect.recordings import open_recording  # noqa: E402
from kinect.take import open_take, write_take  # noqa: E402
from resources import DEMO_TAKE  # noqa: E402
from tests.library_fixtures import controller, folder, trash_home  # noqa: E402, F401 - fixtures

TIMEOUT_MS = 30000


@pytest.fixture(scope="module")
def demo():
    return open_recording(DEMO_TAKE)


@pytest.fixture
def pane(qtbot, controller, settings):
    w = LibraryPane(controller, settings)
    w.resize(1000, 300)
    w.show()
    qtbot.waitUntil(lambda: not w.refreshing, timeout=TIMEOUT_MS)
    yield w
    # Closed here, not by qtbot (before this runs): the pane must hear its workers end.
    w.shutdown()
    qtbot.waitUntil(lambda: not w.refreshing and not w.busy_with_task, timeout=TIMEOUT_MS)
    w.close()
    w.deleteLater()


def make_take(folder, name, motion, mtime=None, **meta):
    path = folder / f"{name}.ktake"
    write_take(path, motion, **meta)
    if mtime is not None:
        os.utime(path, (mtime, mtime))
    return path


def test_columns_show_title_dancers_dance_duration_recorded_and_bvh_state(pane, folder, demo):
    take = make_take(folder, "t1", demo, title="Basic step", dance="salsa",
                     body_names=["Ana", ""], start_time="2026-12-15T09:30:00+00:00")
    (folder / "t1_dancer1.bvh").write_text("")
    (folder / "t1_dancer2.bvh").write_text("")
    other = make_take(folder, "t2", demo, title="")
    pane.update_take(take)
    pane.update_take(other)
    assert pane.cell(take, TITLE) == "Basic step, take 1" and pane.cell(take, DANCE) == "salsa"
    assert pane.cell(take, DANCERS) == "Ana, Dancer 2"
    assert pane.cell(take, DURATION) == "00:" + f"{demo.duration_s:04.1f}".rjust(4, "0")
    assert pane.cell(take, RECORDED) == format_recorded("2026-12-15T09:30:00+00:00")
    assert pane.cell(take, BVH) == "2 files"
    assert pane.cell(other, BVH) == NOT_CONVERTED
    row = pane.model.row_of(take)
    labels = pane.model.index(row, DANCERS).data(DANCERS_ROLE)
    assert labels == [("Ana", 0), ("Dancer 2", 1)]  # drawn in body slot 0's and 1's colours
    assert "t1_dancer2.bvh" in pane.model.index(row, BVH).data(Qt.ItemDataRole.ToolTipRole)


def test_a_take_without_a_start_time_shows_its_file_time(pane, folder, demo):
    take = make_take(folder, "t", demo, mtime=1_000_000)
    pane.update_take(take)
    assert pane.entry_for(take).metadata["recorded_at"] == ""
    assert pane.cell(take, RECORDED).startswith("1970-01-12")


def test_double_click_on_a_plain_cell_asks_for_review(qtbot, pane, folder, demo):
    take = make_take(folder, "t1", demo)
    pane.update_take(take)
    index = pane.model.index(pane.model.row_of(take), DURATION)
    with qtbot.waitSignal(pane.review_requested, timeout=1000) as asked:
        pane.table.doubleClicked.emit(index)
    assert asked.args == [take]


def test_an_unreadable_take_is_listed_saying_why(pane, folder):
    broken = folder / "broken.ktake"
    broken.write_bytes(b"KTAKE\r\n\x1a" + b"\x00" * 100)
    pane.update_take(broken)
    assert pane.cell(broken, BVH) == UNREADABLE
    tip = pane.model.index(pane.model.row_of(broken), TITLE).data(Qt.ItemDataRole.ToolTipRole)
    assert "broken.ktake" in tip and "\n" in tip  # the path, then why


def test_rename_moves_the_take_its_bvh_files_and_its_journal_together(folder, demo):
    take = make_take(folder, "old", demo)
    for k in (1, 2):
        (folder / f"old_dancer{k}.bvh").write_text(str(k))
        record_written(take, folder / f"old_dancer{k}.bvh", "bvh")
    record_written(take, take, "take")
    new = rename_take(take, "new name")
    assert new == folder / "new name.ktake" and open_take(new).frames == demo.n_frames
    assert [p.name for p in bvh_files_of(new)] == ["new name_dancer1.bvh", "new name_dancer2.bvh"]
    assert (folder / "new name_dancer2.bvh").read_text() == "2"
    assert not list(folder.glob("old*"))
    log = journal.read(new)
    assert log.events[-1]["event"] == "rename"
    assert log.events[-1]["names"]["old.ktake"] == "new name.ktake"
    # The checksums follow the files to their new names.
    assert sorted(log.files) == ["new name.ktake", "new name_dancer1.bvh", "new name_dancer2.bvh"]


def test_rename_refuses_an_existing_name_and_changes_nothing(folder, demo):
    take = make_take(folder, "a", demo)
    (folder / "a.bvh").write_text("")
    record_written(take, take, "take")
    make_take(folder, "b", demo)
    (folder / "b.bvh").write_text("")
    (folder / "c.bvh").write_text("taken")
    (folder / "d.journal").write_text("someone else's")
    with pytest.raises(FileExistsError, match="b.ktake"):
        rename_take(take, "b")
    with pytest.raises(FileExistsError, match="c.bvh"):
        rename_take(take, "c")
    with pytest.raises(FileExistsError, match="d.journal"):
        rename_take(take, "d")
    for bad in ("", "x/y", ".."):
        with pytest.raises(ValueError):
            rename_take(take, bad)
    assert take.exists() and (folder / "a.bvh").exists() and (folder / "c.bvh").read_text() == "taken"
    assert journal_path(take).exists() and len(journal.read(take).events) == 1


def test_rename_puts_everything_back_when_the_journal_cannot_be_written(folder, demo, monkeypatch):
    take = make_take(folder, "a", demo)
    (folder / "a.bvh").write_text("bvh")
    record_written(take, take, "take")

    def full_disk(*_args, **_kwargs):
        raise KinectError("cannot write the journal: No space left on device")

    monkeypatch.setattr(journal, "append", full_disk)
    with pytest.raises(KinectError, match="No space"):
        rename_take(take, "b")
    assert take.exists() and (folder / "a.bvh").exists() and journal_path(take).exists()
    assert not list(folder.glob("b*"))


def test_take_files_are_the_take_its_bvh_and_its_journal(folder, demo):
    take = make_take(folder, "t", demo)
    assert take_files(take) == [take]
    (folder / "t.bvh").write_text("")
    record_written(take, take, "take")
    assert take_files(take) == [take, folder / "t.bvh", folder / "t.journal"]


def test_delete_moves_to_the_trash_and_undo_brings_it_back(qtbot, pane, folder, demo, trash_home):
    take = make_take(folder, "t1", demo)
    (folder / "t1.bvh").write_text("bvh")
    record_written(take, take, "take")
    keep = make_take(folder, "t2", demo)
    pane.update_take(take)
    pane.update_take(keep)
    pane.select_takes([take])
    pane.activateWindow()
    qtbot.waitUntil(lambda: QApplication.activeWindow() is pane, timeout=3000)
    pane.table.setFocus()
    with qtbot.waitSignal(pane.message, timeout=1000) as said:
        qtbot.keyClick(pane.table, Qt.Key.Key_Delete)
    assert "trash" in said.args[0] and "t1.ktake" in said.args[0]
    assert not take.exists() and not (folder / "t1.bvh").exists() and keep.exists()
    assert not journal_path(take).exists() and (trash_home / "files" / "t1.journal").exists()
    assert pane.takes() == [keep]
    assert (trash_home / "files" / "t1.ktake").exists()
    assert pane.undo_action.isEnabled()
    pane.undo_action.trigger()
    assert take.exists() and (folder / "t1.bvh").read_text() == "bvh"
    assert journal.read(take).files["t1.ktake"].kind == "take"
    assert not (trash_home / "info" / "t1.ktake.trashinfo").exists()
    assert set(pane.takes()) == {take, keep} and not pane.undo_action.isEnabled()


def test_undo_never_overwrites_a_new_file_of_the_same_name(folder, demo, trash_home):
    take = make_take(folder, "t1", demo)
    trashed = Trash.move(take_files(take))
    make_take(folder, "t1", demo, title="newer")
    with pytest.raises(FileExistsError, match="stays in the trash"):
        Trash.restore(trashed)
    assert open_take(take).motion.meta["title"] == "newer"


def test_the_take_being_recorded_cannot_be_deleted_or_renamed(qtbot, pane, controller, trash_home):
    controller.open_source("demo")
    qtbot.waitUntil(lambda: controller.latest() is not None, timeout=5000)
    controller.start_recording()
    take = controller.take_path
    # Listed by itself once its first frame is written.
    qtbot.waitUntil(lambda: pane.model.row_of(take) is not None, timeout=5000)
    pane.select_takes([take])
    assert pane.cell(take, BVH) == "recording…"
    with qtbot.waitSignal(pane.error, timeout=1000) as error:
        pane.delete_selected()
    assert "being recorded" in error.args[0] and take.exists()
    with qtbot.waitSignal(pane.error, timeout=1000):
        pane.rename(take, "other")
    assert take.exists()
    with qtbot.waitSignal(controller.conversion_finished, timeout=TIMEOUT_MS):
        controller.stop_recording()


def test_convert_from_the_menu_converts_an_unconverted_take(qtbot, pane, controller, folder, demo,
                                                          trash_home):
    take = make_take(folder, "t1", demo)
    pane.update_take(take)
    pane.select_takes([take])
    menu = pane.build_menu()
    labels = [a.text() for a in menu.actions() if a.text()]
    assert labels[:2] == ["Review", "Convert"] and "Rename…" in labels and "Export…" in labels
    assert any("Delete" in label for label in labels) and "Details…" in labels
    convert = next(a for a in menu.actions() if a.text() == "Convert")
    with qtbot.waitSignal(controller.conversion_finished, timeout=TIMEOUT_MS):
        convert.trigger()
        assert pane.cell(take, BVH) in ("converting…", "waiting")
    qtbot.waitUntil(lambda: pane.cell(take, BVH) == "2 files", timeout=5000)
    # The conversion checksummed its BVH files into the take's journal.
    assert {r.kind for r in journal.read(take).files.values()} == {"bvh"}
    # Re-convert: the old files go to the trash first (the journal forgets them), new ones are written.
    pane.select_takes([take])
    menu = pane.build_menu()
    reconvert = next(a for a in menu.actions() if a.text() == "Re-convert")
    with qtbot.waitSignal(controller.conversion_finished, timeout=TIMEOUT_MS):
        reconvert.trigger()
    assert len(bvh_files_of(take)) == 2 and (trash_home / "files" / "t1_dancer1.bvh").exists()
    qtbot.waitUntil(lambda: pane.entry_for(take) is not None
                    and pane.entry_for(take).fixity == "unchecked", timeout=5000)


def test_the_list_follows_the_takes_folder(qtbot, pane, controller, tmp_path, demo):
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    make_take(elsewhere, "x", demo)
    controller.set_takes_dir(elsewhere)
    qtbot.waitUntil(lambda: pane.takes() == [elsewhere / "x.ktake"], timeout=TIMEOUT_MS)
    assert pane.library.folder == elsewhere


def test_the_panes_listing_of_bvh_files_agrees_with_the_names_convention(folder):
    from app.library import bvh_index
    from convert.names import existing_bvh_files

    names = ["a.bvh", "a_dancer1.bvh", "b_dancer1.bvh", "b_dancer2.bvh", "b_dancer10.bvh",
             "c_dancer01.bvh", "d_dancer.bvh", "e_dancer2_dancer1.bvh", "f_dancer3.bvh.bak"]
    for name in names:
        (folder / name).write_text("")
    index = bvh_index([folder])
    for stem in ("a", "b", "c", "d", "e", "e_dancer2", "f", "missing"):
        assert index.get(str(folder / stem), []) == existing_bvh_files(folder, stem), stem

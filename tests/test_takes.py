"""The takes list: columns, rename with the BVH files, trash with undo, convert, states."""

from __future__ import annotations

import os

import pytest

pytest.importorskip("PySide6")
pytest.importorskip("pytestqt")

from PySide6.QtCore import Qt  # noqa: E402
from PySide6.QtWidgets import QApplication  # noqa: E402

from app.capture import CaptureController, bvh_files_of  # noqa: E402
from app.takes import NOT_CONVERTED, Trash, TakesList, read_entry, rename_take, take_files  # noqa: E402
from kinect.recordings import open_recording  # noqa: E402
from kinect.take import open_take, write_take  # noqa: E402
from resources import DEMO_TAKE  # noqa: E402

TIMEOUT_MS = 30000


@pytest.fixture
def trash_home(tmp_path, monkeypatch):
    """The desktop trash inside the test's folder, never the user's."""
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "xdg"))
    monkeypatch.setenv("HOME", str(tmp_path))
    return tmp_path / "xdg" / "Trash"


@pytest.fixture
def folder(tmp_path):
    f = tmp_path / "takes"
    f.mkdir()
    return f


@pytest.fixture
def demo():
    return open_recording(DEMO_TAKE)


@pytest.fixture
def controller(qtbot, settings, folder):
    c = CaptureController(settings, output_dir=folder)
    yield c
    c.shutdown()


@pytest.fixture
def takes(qtbot, controller):
    w = TakesList(controller)
    qtbot.addWidget(w)
    w.resize(900, 300)
    w.show()
    return w


def make_take(folder, name, motion, mtime=None, **meta):
    path = folder / f"{name}.ktake"
    write_take(path, motion, **meta)
    if mtime is not None:
        os.utime(path, (mtime, mtime))
    return path


def test_columns_show_title_dancers_dance_duration_recorded_and_bvh_state(takes, folder, demo):
    take = make_take(folder, "t1", demo, title="Basic step", dance="salsa",
                     body_names=["Ana", ""], start_time="2026-12-15T09:30:00+00:00")
    (folder / "t1_dancer1.bvh").write_text("")
    (folder / "t1_dancer2.bvh").write_text("")
    make_take(folder, "t2", demo, title="")
    takes.refresh()
    assert takes.takes() == sorted(takes.takes(), key=lambda p: -p.stat().st_mtime)
    item = takes.item_for(take)
    assert item.text(0) == "Basic step" and item.text(2) == "salsa"
    assert item.text(1) == "Ana, Dancer 2"
    assert item.text(3) == "00:" + f"{demo.duration_s:04.1f}".rjust(4, "0")
    assert item.text(4).startswith("2026-12-15")
    assert item.text(5) == "2 files" and item.childCount() == 2
    label = takes.itemWidget(item, 1)
    assert "#e69f00" in label.text() and "#56b4e9" in label.text()
    other = takes.item_for(folder / "t2.ktake")
    assert other.text(0) == "t2" and other.text(5) == NOT_CONVERTED


def test_double_click_does_not_collapse_and_asks_for_review(qtbot, takes, folder, demo):
    take = make_take(folder, "t1", demo)
    (folder / "t1.bvh").write_text("")
    takes.refresh()
    item = takes.item_for(take)
    with qtbot.waitSignal(takes.review_requested, timeout=1000) as asked:
        takes.itemDoubleClicked.emit(item.child(0), 0)
    assert asked.args == [take] and item.isExpanded()
    assert not takes.expandsOnDoubleClick()


def test_an_unreadable_take_is_listed_saying_why(takes, folder):
    (folder / "broken.ktake").write_bytes(b"KTAKE\r\n\x1a" + b"\x00" * 100)
    takes.refresh()
    item = takes.item_for(folder / "broken.ktake")
    assert item.text(5) == "unreadable" and "broken.ktake" in item.toolTip(0)


def test_rename_moves_the_take_and_its_bvh_files_together(folder, demo):
    take = make_take(folder, "old", demo)
    for k in (1, 2):
        (folder / f"old_dancer{k}.bvh").write_text(str(k))
    new = rename_take(take, "new name")
    assert new == folder / "new name.ktake" and open_take(new).frames == demo.n_frames
    assert [p.name for p in bvh_files_of(new)] == ["new name_dancer1.bvh", "new name_dancer2.bvh"]
    assert (folder / "new name_dancer2.bvh").read_text() == "2"
    assert not list(folder.glob("old*"))


def test_rename_refuses_an_existing_name_and_changes_nothing(folder, demo):
    take = make_take(folder, "a", demo)
    (folder / "a.bvh").write_text("")
    make_take(folder, "b", demo)
    (folder / "b.bvh").write_text("")
    (folder / "c.bvh").write_text("taken")
    with pytest.raises(FileExistsError, match="b.ktake"):
        rename_take(take, "b")
    with pytest.raises(FileExistsError, match="c.bvh"):
        rename_take(take, "c")
    for bad in ("", "x/y", ".."):
        with pytest.raises(ValueError):
            rename_take(take, bad)
    assert take.exists() and (folder / "a.bvh").exists() and (folder / "c.bvh").read_text() == "taken"


def test_delete_moves_to_the_trash_and_undo_brings_it_back(qtbot, takes, folder, demo, trash_home):
    take = make_take(folder, "t1", demo)
    (folder / "t1.bvh").write_text("bvh")
    keep = make_take(folder, "t2", demo)
    takes.refresh()
    takes.item_for(take).setSelected(True)
    takes.activateWindow()
    qtbot.waitUntil(lambda: QApplication.activeWindow() is takes, timeout=3000)
    takes.setFocus()
    with qtbot.waitSignal(takes.message, timeout=1000) as said:
        qtbot.keyClick(takes, Qt.Key.Key_Delete)
    assert "trash" in said.args[0] and "t1.ktake" in said.args[0]
    assert not take.exists() and not (folder / "t1.bvh").exists() and keep.exists()
    assert takes.takes() == [keep]
    assert (trash_home / "files" / "t1.ktake").exists()
    assert takes.undo_action.isEnabled()
    takes.undo_action.trigger()
    assert take.exists() and (folder / "t1.bvh").read_text() == "bvh"
    assert not (trash_home / "info" / "t1.ktake.trashinfo").exists()
    assert set(takes.takes()) == {take, keep} and not takes.undo_action.isEnabled()


def test_undo_never_overwrites_a_new_file_of_the_same_name(folder, demo, trash_home):
    take = make_take(folder, "t1", demo)
    trashed = Trash.move(take_files(take))
    make_take(folder, "t1", demo, title="newer")
    with pytest.raises(FileExistsError, match="stays in the trash"):
        Trash.restore(trashed)
    assert open_take(take).motion.meta["title"] == "newer"


def test_the_take_being_recorded_cannot_be_deleted_or_renamed(qtbot, takes, controller, trash_home):
    controller.open_source("demo")
    qtbot.waitUntil(lambda: controller.latest() is not None, timeout=5000)
    controller.start_recording()
    take = controller.take_path
    # Listed by itself once its first frame is written.
    qtbot.waitUntil(lambda: takes.item_for(take) is not None, timeout=5000)
    takes.item_for(take).setSelected(True)
    assert takes.item_for(take).text(5) == "recording…"
    with qtbot.waitSignal(takes.error, timeout=1000) as error:
        takes.delete_selected()
    assert "being recorded" in error.args[0] and take.exists()
    with qtbot.waitSignal(takes.error, timeout=1000):
        takes.rename(take, "other")
    assert take.exists()
    with qtbot.waitSignal(controller.conversion_finished, timeout=TIMEOUT_MS):
        controller.stop_recording()


def test_convert_from_the_menu_converts_an_unconverted_take(qtbot, takes, controller, folder, demo,
                                                          trash_home):
    take = make_take(folder, "t1", demo)
    takes.refresh()
    takes.item_for(take).setSelected(True)
    menu = takes.build_menu()
    labels = [a.text() for a in menu.actions() if a.text()]
    assert labels[:2] == ["Review", "Convert"] and "Rename…" in labels
    assert any("Delete" in label for label in labels)
    convert = next(a for a in menu.actions() if a.text() == "Convert")
    with qtbot.waitSignal(controller.conversion_finished, timeout=TIMEOUT_MS):
        convert.trigger()
        assert takes.item_for(take).text(5) in ("converting…", "waiting")
    qtbot.waitUntil(lambda: takes.item_for(take).text(5) == "2 files", timeout=5000)
    # Re-convert: the old files go to the trash first, new ones are written.
    takes.item_for(take).setSelected(True)
    menu = takes.build_menu()
    reconvert = next(a for a in menu.actions() if a.text() == "Re-convert")
    with qtbot.waitSignal(controller.conversion_finished, timeout=TIMEOUT_MS):
        reconvert.trigger()
    assert len(bvh_files_of(take)) == 2 and (trash_home / "files" / "t1_dancer1.bvh").exists()


def test_name_the_dancers_after_recording(qtbot, takes, folder, demo):
    take = make_take(folder, "t1", demo)
    records_before = take.read_bytes()[open_take(take).data_offset:]
    takes.refresh()
    assert takes.name_dancers(take, ["Ana", "Luis"])
    with open_take(take) as t:
        assert t.motion.meta["body_names"] == ["Ana", "Luis"]
        assert take.read_bytes()[t.data_offset:] == records_before
    assert takes.item_for(take).text(1) == "Ana, Luis"


def test_the_list_follows_the_takes_folder(qtbot, takes, controller, tmp_path, demo):
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    make_take(elsewhere, "x", demo)
    controller.set_takes_dir(elsewhere)
    assert takes.takes() == [elsewhere / "x.ktake"]


def test_read_entry_of_a_take_without_start_time_uses_the_file_time(folder, demo):
    take = make_take(folder, "t", demo, mtime=1_000_000)
    entry = read_entry(take)
    assert entry.recorded.startswith("1970-01-12") and entry.problem is None

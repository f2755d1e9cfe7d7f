"""The take library: metadata fields, journals, the SQLite catalogue, fixity, the CLI."""

from __future__ import annotations

import json
import os
import shutil
import signal
import sqlite3
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from app.cli import main
from kinect.errors import KinectError
from kinect.library import CATALOGUE_NAME, Library, journal_path, record_written, take_metadata
from kinect.library import journal as journals
from kinect.library import metadata as md_
from kinect.library.catalogue import SCHEMA_VERSION
from kinect.library.fixity import sha256_file
from resources import DEMO_TAKE

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def library_dir(tmp_path) -> Path:
    folder = tmp_path / "library"
    folder.mkdir()
    for name in ("a", "b"):
        shutil.copy(DEMO_TAKE, folder / f"{name}.ktake")
    return folder


@pytest.fixture(autouse=True)
def own_takes_folder(tmp_path, monkeypatch):
    """The CLI's default library is the app's takes folder: never the user's."""
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "xdg-data"))
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "xdg-config"))


# -- metadata -------------------------------------------------------------------------------------

def test_take_header_meta_maps_to_archive_fields():
    md = md_.from_take_meta({
        "title": "Jota", "dance": "jota", "notes": "second try", "take_number": 4,
        "start_time": "2026-12-15T09:30:12.345+01:00", "body_names": ["Ana", "", "Luis"],
        "recorded_from": {"title": "MSRC-12 P1_1_1", "credits": "Microsoft Research"}})
    assert md["title"] == "Jota" and md["take_number"] == 4
    assert md["dance"] == {"name": "jota", "tradition": "", "region": ""}
    assert md["recorded_at"] == "2026-12-15T09:30:12.345+01:00"
    assert md["dancers"] == [{"slot": 0, "name": "Ana", "role": ""},
                             {"slot": 2, "name": "Luis", "role": ""}]
    # An imported recording's own title and credits are its source, not the take's.
    assert md["source"] == "MSRC-12 P1_1_1" and md["credits"] == "Microsoft Research"
    assert md_.dancer_names(md, 3) == ["Ana", "", "Luis"]


def test_unreadable_header_values_are_left_out_not_fatal():
    md = md_.from_take_meta({"title": 7, "take_number": -3, "start_time": "yesterday",
                             "tags": {"x": 1}, "body_names": "Ana"})
    assert md == md_.empty()


def test_apply_change_checks_and_reports_old_and_new():
    md = md_.empty()
    md, path, old, new = md_.apply_change(md, "dancers.2.role", " follow ")
    assert (path, old, new) == ("dancers.2.role", "", "follow")
    assert md["dancers"] == [{"slot": 1, "name": "", "role": "follow"}]
    md, _, old, new = md_.apply_change(md, "tags", "duet, festival, duet")
    assert (old, new) == ([], ["duet", "festival"])
    for path, value, message in (("recorded_at", "2026-12-15T09:30", "UTC offset"),
                                 ("title", "a\x1bb", "control characters"),
                                 ("take_number", "0", "whole number"),
                                 ("tempo", "fast", "not a metadata field"),
                                 ("dancers.0.name", "x", "not a metadata field"),
                                 ("dance.style", "x", "not a metadata field")):
        with pytest.raises(KinectError, match=message):
            md_.apply_change(md, path, value)


def test_dublin_core_terms():
    md = md_.empty()
    md.update(title="Jota", take_number=2, place="Calanda", recorded_by="maria",
              recorded_at="2026-12-15T09:30:00+01:00", licence="CC-BY-4.0", rights="(c) X",
              consent="signed", tags=["duet"], source="MSRC-12", credits="Microsoft")
    md["dancers"] = [{"slot": 0, "name": "Ana", "role": "lead"}]
    md["dance"] = {"name": "jota", "tradition": "Aragonese", "region": "Aragon"}
    dc = md_.dublin_core(md)
    assert dc["dcterms:title"] == "Jota, take 2"
    assert dc["dcterms:contributor"] == ["Ana (lead)"]
    assert dc["dcterms:subject"] == ["jota", "Aragonese", "duet"]
    assert dc["dcterms:spatial"] == "Calanda" and dc["dcterms:coverage"] == "Aragon"
    assert dc["dcterms:license"] == "CC-BY-4.0" and dc["dcterms:accessRights"] == "signed"
    assert dc["dcterms:created"] == md["recorded_at"] and dc["dcterms:creator"] == "maria"
    assert "dcterms:description" not in dc  # no notes: no empty term


def test_search_folds_case_and_accents():
    md = md_.empty()
    md["title"] = "Jota de José"
    assert "jose" in md_.search_text(md)


# -- journal -------------------------------------------------------------------------------------

def test_journal_round_trip_and_file_records(tmp_path):
    take = tmp_path / "t.ktake"
    shutil.copy(DEMO_TAKE, take)
    digest = record_written(take, take, "take")
    assert digest == sha256_file(take)[0]
    journals.append(take, {"event": "edit", "by": "ana", "changes": [
        {"path": "title", "old": "", "new": "Jota"}]})
    j = journals.read(take)
    assert j.problems == []
    assert [e["event"] for e in j.events] == ["file", "edit"]
    assert j.files["t.ktake"].sha256 == digest and j.files["t.ktake"].kind == "take"
    journals.append(take, {"event": "rename", "names": {"t.ktake": "u.ktake"}})
    assert list(journals.read(take).files) == ["u.ktake"]
    journals.append(take, {"event": "forget", "path": "u.ktake"})
    assert journals.read(take).files == {}
    # A plain open() would give this mode: the umask applies.
    mask = os.umask(0)
    os.umask(mask)
    assert journal_path(take).stat().st_mode & 0o777 == 0o666 & ~mask


def test_torn_and_changed_journal_lines_are_skipped_and_said(tmp_path):
    take = tmp_path / "t.ktake"
    shutil.copy(DEMO_TAKE, take)
    for title in ("One", "Two"):
        journals.append(take, {"event": "edit", "by": "x",
                               "changes": [{"path": "title", "old": "", "new": title}]})
    path = journal_path(take)
    text = path.read_bytes().replace(b'"One"', b'"0ne"')
    path.write_bytes(text + b'{"event": "edit", "at": "cut off')
    j = journals.read(take)
    assert [e["changes"][0]["new"] for e in j.edits] == ["Two"]
    assert len(j.problems) == 2
    assert "line 1: checksum mismatch" in j.problems[0] and "line 3: cut off" in j.problems[1]
    # The next event starts on its own line: the torn one does not swallow it.
    journals.append(take, {"event": "edit", "by": "x",
                           "changes": [{"path": "title", "old": "Two", "new": "Three"}]})
    assert [e["changes"][0]["new"] for e in journals.read(take).edits] == ["Two", "Three"]
    md, problems = take_metadata(take)
    assert md["title"] == "Three" and len(problems) == 2


def test_an_edit_survives_sigkill_of_its_writer(tmp_path):
    """Edits are appended and synced one by one: a killed editor loses at most the
    line it was writing, never an earlier one, and the journal still reads."""
    take = tmp_path / "t.ktake"
    shutil.copy(DEMO_TAKE, take)
    child = subprocess.Popen([sys.executable, "-c", textwrap.dedent(f"""
        import sys
        from kinect.library import journal
        for i in range(100000):
            journal.append({str(take)!r}, {{"event": "edit", "by": "x",
                           "changes": [{{"path": "notes", "old": "", "new": "n" * 500 + str(i)}}]}})
            if i == 20:
                print("ready", flush=True)
        """)], cwd=REPO, stdout=subprocess.PIPE, text=True)
    assert child.stdout.readline().strip() == "ready"
    child.send_signal(signal.SIGKILL)
    child.wait()
    j = journals.read(take)
    numbers = [int(e["changes"][0]["new"][500:]) for e in j.edits]
    assert len(numbers) >= 21 and numbers == list(range(len(numbers)))
    assert len(j.problems) <= 1  # at most the line being written when killed


def test_a_journal_that_is_not_a_file_is_a_problem_not_a_hang(tmp_path):
    take = tmp_path / "t.ktake"
    shutil.copy(DEMO_TAKE, take)
    os.mkfifo(journal_path(take))
    # Opening a FIFO for reading would block until a writer comes: never opened.
    j = journals.read(take)
    assert j.events == [] and "not a regular file" in j.problems[0]


# -- catalogue -----------------------------------------------------------------------------------

def test_catalogue_indexes_takes_with_numbers_per_title(library_dir):
    with Library(library_dir) as lib:
        entries = lib.entries(order="path")
        assert [e.path.name for e in entries] == ["a.ktake", "b.ktake"]
        assert [e.take_number for e in entries] == [1, 2]  # same title: take 1, take 2
        assert entries[0].n_frames == 599 and entries[0].n_dancers == 2
        assert entries[0].duration_s == pytest.approx(19.9667, abs=1e-3)
        assert all(e.fixity == "unknown" for e in entries)
        assert lib.next_take_number(entries[0].title) == 3
        assert lib.next_take_number("Something new") == 1
    assert (library_dir / CATALOGUE_NAME).is_file()
    db = sqlite3.connect(library_dir / CATALOGUE_NAME)
    assert db.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    assert db.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION


def test_edits_keep_history_do_not_touch_the_take_and_survive_a_rebuild(library_dir):
    take = library_dir / "a.ktake"
    before = sha256_file(take)
    with Library(library_dir) as lib:
        entry = lib.edit(take, {"title": "Jota", "dance.name": "jota", "dancers.1.name": "Ana",
                                "dancers.1.role": "lead", "place": "Calanda"}, by="maria")
        assert entry.metadata["dancers"][0] == {"slot": 0, "name": "Ana", "role": "lead"}
        lib.edit(take, {"place": "Calanda, Aragon", "title": "Jota"}, by="luis")
        history = lib.history(take)
        # First the catalogue numbered the take (recorded without a number), once and for good.
        assert [h["by"] for h in history] == ["dancecap catalogue", "maria", "luis"]
        assert history[0]["changes"] == [{"path": "take_number", "old": None, "new": 1}]
        assert history[2]["changes"] == [{"path": "place", "old": "Calanda",
                                          "new": "Calanda, Aragon"}]  # title unchanged: not logged
        with pytest.raises(KinectError, match="UTC offset"):
            lib.edit(take, {"notes": "fine", "recorded_at": "2026-01-01T10:00"})
        assert len(lib.history(take)) == 3  # a bad value writes nothing, not even the good ones
        shown = [e.metadata for e in lib.entries()]
        lib.rebuild()
        assert [e.metadata for e in lib.entries()] == shown
    assert sha256_file(take) == before
    assert Library(library_dir).entries("jota")[0].metadata["place"] == "Calanda, Aragon"


def test_search_filters_and_sorting(library_dir):
    shutil.copy(DEMO_TAKE, library_dir / "c.ktake")
    with Library(library_dir) as lib:
        lib.edit(library_dir / "a.ktake", {"title": "Jota", "dancers.1.name": "José",
                                            "dance.name": "jota", "tags": "festival",
                                            "recorded_at": "2025-06-01T10:00:00+02:00"})
        lib.edit(library_dir / "b.ktake", {"title": "Salsa", "place": "Havana",
                                            "recorded_at": "2026-12-15T10:00:00+01:00"})
        names = lambda q, **kw: [e.path.name for e in lib.entries(q, **kw)]
        assert names("jose") == ["a.ktake"]
        assert names("dancer:JOSÉ") == ["a.ktake"]
        assert names("tag:fest") == ["a.ktake"]
        assert names("place:havana") == ["b.ktake"]
        assert names("after:2026") == ["b.ktake"]
        assert names("before:2026-01") == ["a.ktake"]
        assert names("after:2025 before:2027 salsa") == ["b.ktake"]
        assert names("100%_") == []  # LIKE wildcards are matched as text
        assert names("", order="title") == ["a.ktake", "b.ktake", "c.ktake"]  # Salsa < Salsa (CMU...
        assert names("", order="recorded", descending=True)[0] == "b.ktake"
        with pytest.raises(KinectError, match="give a date"):
            lib.entries("after:last-week")
        with pytest.raises(KinectError, match="fixity is one of"):
            lib.entries("fixity:great")


def test_refresh_rereads_only_what_changed(library_dir):
    with Library(library_dir) as lib:
        assert lib.refresh().reread == 0
        journals.append(library_dir / "a.ktake", {"event": "edit", "by": "x", "changes": [
            {"path": "title", "old": "", "new": "Edited elsewhere"}]})
        report = lib.refresh()
        assert (report.takes, report.reread) == (2, 1)
        assert lib.entry(library_dir / "a.ktake").title == "Edited elsewhere"


def test_two_libraries_on_one_folder_both_edit(library_dir):
    """The app and the command line at once: SQLite serialises, the journal keeps both."""
    one, two = Library(library_dir), Library(library_dir)
    one.edit(library_dir / "a.ktake", {"place": "here"}, by="app")
    two.edit(library_dir / "a.ktake", {"notes": "there"}, by="cli")
    md = one.entry(library_dir / "a.ktake").metadata
    assert (md["place"], md["notes"]) == ("here", "there")
    one.close()
    two.close()


def test_a_damaged_catalogue_is_set_aside_and_rebuilt(library_dir):
    with Library(library_dir) as lib:
        lib.edit(library_dir / "a.ktake", {"title": "Kept in the journal"})
    catalogue = library_dir / CATALOGUE_NAME
    for suffix in ("-wal", "-shm"):
        Path(str(catalogue) + suffix).unlink(missing_ok=True)
    catalogue.write_bytes(b"SQLite format 3\x00" + os.urandom(4096))
    said = []
    with Library(library_dir, report=said.append) as lib:
        assert lib.entry(library_dir / "a.ktake").title == "Kept in the journal"
    assert len(said) == 1 and "damaged" in said[0] and "rebuilt" in said[0]
    assert list(library_dir.glob(CATALOGUE_NAME + ".damaged-*"))


def test_a_missing_catalogue_is_recreated_and_an_old_one_rebuilt(library_dir):
    db = sqlite3.connect(library_dir / CATALOGUE_NAME)
    db.execute("CREATE TABLE prototype (x)")  # version 0: an unknown earlier layout
    db.commit()
    db.close()
    with Library(library_dir) as lib:
        assert len(lib.entries()) == 2
    db = sqlite3.connect(library_dir / CATALOGUE_NAME)
    tables = {r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
    assert "prototype" not in tables and "takes" in tables


def test_a_catalogue_from_a_newer_dancecap_is_refused_untouched(library_dir):
    db = sqlite3.connect(library_dir / CATALOGUE_NAME)
    db.execute(f"PRAGMA user_version = {SCHEMA_VERSION + 1}")
    db.commit()
    db.close()
    before = (library_dir / CATALOGUE_NAME).read_bytes()
    with pytest.raises(KinectError, match="newer dancecap"):
        Library(library_dir)
    assert (library_dir / CATALOGUE_NAME).read_bytes() == before


def test_verify_finds_changed_missing_and_unknown_files(library_dir):
    a, b = library_dir / "a.ktake", library_dir / "b.ktake"
    record_written(a, a, "take")
    record_written(b, b, "take")
    bvh = library_dir / "a.bvh"
    bvh.write_text("HIERARCHY\n")
    record_written(a, bvh, "bvh")
    (library_dir / "stray.txt").write_text("put here by hand")
    with Library(library_dir) as lib:
        assert {e.fixity for e in lib.entries()} == {"unchecked"}
        report = lib.verify()
        assert (len(report.ok), report.changed, report.missing) == (3, [], [])
        assert report.unknown == [library_dir / "stray.txt"]
        assert {e.fixity for e in lib.entries()} == {"ok"}
        with open(b, "r+b") as f:  # one bit of one frame
            f.seek(8000)
            byte = f.read(1)[0]
            f.seek(8000)
            f.write(bytes([byte ^ 1]))
        bvh.unlink()
        report = lib.verify()
        assert report.changed == [b] and report.missing == [bvh] and not report.clean
        assert lib.entry(b).fixity == "changed" and lib.entry(a).fixity == "missing"
        # Deleted on purpose: no longer expected.
        lib.forget_file(a, bvh)
        assert lib.verify().missing == [] and lib.entry(a).fixity == "ok"


def test_a_vanished_take_with_a_checksum_stays_listed_as_missing(library_dir):
    a = library_dir / "a.ktake"
    record_written(a, a, "take")
    with Library(library_dir) as lib:
        lib.refresh()
        a.unlink()
        report = lib.refresh()
        assert report.gone == 1
        assert [e.path.name for e in lib.entries()] == ["b.ktake"]
        gone = [e for e in lib.entries(include_gone=True) if not e.present]
        assert [(e.path.name, e.fixity) for e in gone] == [("a.ktake", "missing")]
        assert lib.verify().missing == [a]


def test_size_change_shows_at_once_without_a_full_verify(library_dir):
    a = library_dir / "a.ktake"
    record_written(a, a, "take")
    with open(a, "ab") as f:
        f.write(b"\x00" * 10)
    with Library(library_dir) as lib:
        assert lib.entry(a).fixity == "changed"


def test_an_unreadable_take_gets_a_row_saying_why(library_dir):
    (library_dir / "broken.ktake").write_bytes(b"not a take at all")
    said = []
    with Library(library_dir, report=said.append) as lib:
        row = lib.entry(library_dir / "broken.ktake")
    assert row.problem and "broken.ktake" in row.problem and "not a take" in row.problem
    assert said and "broken.ktake" in said[0]


# -- command line --------------------------------------------------------------------------------

def test_cli_record_numbers_takes_and_records_their_fixity(tmp_path, capsys):
    folder = tmp_path / "takes"
    folder.mkdir()
    source = DEMO_TAKE
    for n in (1, 2):
        assert main(["record", "--source", str(source), "--speed", "max", "--seconds", "1",
                     "--title", "Jota", "--place", "Calanda", "-o", str(folder / f"t{n}.ktake")]) == 0
    capsys.readouterr()
    assert main(["library", "list", "--json", "--library", str(folder)]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [(r["title"], r["take_number"], r["place"]) for r in rows] == [
        ("Jota", 1, "Calanda"), ("Jota", 2, "Calanda")]
    assert all(r["recorded_at"] and r["recorded_by"] for r in rows)
    # A dataset recording replayed keeps its source and credits apart.
    assert rows[0]["source"]
    for n in (1, 2):
        take = folder / f"t{n}.ktake"
        assert journals.read(take).files[take.name].sha256 == sha256_file(take)[0]
    assert main(["library", "verify", "--library", str(folder)]) == 0
    assert "2 ok, 0 changed, 0 missing, 0 unknown" in capsys.readouterr().err


def test_cli_edit_history_info_and_verify_exit_codes(library_dir, capsys):
    a = library_dir / "a.ktake"
    lib = ["--library", str(library_dir)]
    assert main(["library", "edit", str(a), "title=Jota\x1b[2J", *lib]) == 2
    assert "control characters" in capsys.readouterr().err
    assert main(["library", "edit", str(a), "title=Jota", "dancers.2.name=Luis",
                 "tags=duet,fest", "--by", "maria", *lib]) == 0
    capsys.readouterr()
    assert main(["library", "history", str(a), "--json", *lib]) == 0
    numbered, event = json.loads(capsys.readouterr().out)
    assert numbered["changes"][0]["path"] == "take_number"
    assert event["by"] == "maria" and [c["path"] for c in event["changes"]] == [
        "title", "dancers.2.name", "tags"]
    assert main(["info", str(a)]) == 0
    out = capsys.readouterr().out
    assert "title:        Jota, take 1" in out and "Luis" in out and "tags:         duet, fest" in out
    assert "2 since it was recorded, the last by maria" in out
    assert main(["info", "--json", str(a)]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["library"]["metadata"]["title"] == "Jota"
    record_written(a, a, "take")
    assert main(["library", "verify", *lib]) == 0
    capsys.readouterr()
    with open(a, "r+b") as f:
        f.seek(9000)
        byte = f.read(1)[0]
        f.seek(9000)
        f.write(bytes([byte ^ 0x80]))
    assert main(["library", "verify", "--json", *lib]) == 1
    assert json.loads(capsys.readouterr().out)["changed"] == [str(a)]


def test_cli_list_query_rebuild_and_the_default_library(library_dir, tmp_path, monkeypatch, capsys):
    assert main(["library", "edit", str(library_dir / "b.ktake"), "dance.name=Jota",
                 "--library", str(library_dir)]) == 0
    capsys.readouterr()
    assert main(["library", "list", "dance:jota", "--library", str(library_dir)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert len(out) == 1 and out[0].endswith("b.ktake")
    assert main(["library", "list", "after:soon", "--library", str(library_dir)]) == 2
    assert "give a date" in capsys.readouterr().err
    (library_dir / CATALOGUE_NAME).unlink()
    assert main(["library", "rebuild", "--library", str(library_dir)]) == 0
    assert "2 take(s) indexed" in capsys.readouterr().err
    # Without --library: the folder the app's settings record into.
    config = tmp_path / "xdg-config" / "dancecap"
    config.mkdir(parents=True)
    (config / "dancecap.conf").write_text(f"[General]\noutput_dir={library_dir}\n")
    assert main(["library", "list", "--json", "dance:jota"]) == 0
    assert [Path(r["path"]).name for r in json.loads(capsys.readouterr().out)] == ["b.ktake"]
    assert main(["library", "list", "--library", str(tmp_path / "nowhere")]) == 2
    assert "no such library folder" in capsys.readouterr().err


def test_a_take_recorded_from_a_dataset_keeps_its_source_and_credits(tmp_path, data_dir, capsys):
    out = tmp_path / "msrc.ktake"
    assert main(["record", "--source", str(data_dir / "msrc-12/P1_1_1_p06.csv"), "--speed", "max",
                 "--seconds", "1", "--title", "Gesture", "-o", str(out)]) == 0
    md, problems = take_metadata(out)
    assert problems == []
    assert md["source"].startswith("MSRC-12: ") and md["source"].endswith("P1_1_1_p06.csv")
    assert "Fothergill" in md["credits"] and "CHI 2012" in md["credits"]
    assert md["notes"] == ""  # the dataset's credits are not the take's own notes


def test_a_version_1_catalogue_is_migrated_and_its_rows_filled(library_dir):
    """Version 2 added the dancers' body slots and the UTC recording time: the
    migration adds the columns and rereads the rows indexed before."""
    from kinect.library.catalogue import MIGRATIONS

    db = sqlite3.connect(library_dir / CATALOGUE_NAME)
    for statement in MIGRATIONS[1].split(";"):
        if statement.strip():
            db.execute(statement)
    take = library_dir / "a.ktake"
    st = take.stat()
    md = md_.empty()
    md["title"] = "From version 1"
    db.execute("INSERT INTO takes (path, size, mtime_ns, metadata, title) VALUES (?, ?, ?, ?, ?)",
               (str(take), st.st_size, st.st_mtime_ns, json.dumps(md), md["title"]))
    db.execute("PRAGMA user_version = 1")
    db.commit()
    db.close()
    with Library(library_dir) as lib:
        entry = lib.entry(take)
        assert entry.dancer_slots == (0, 1)
        assert entry.title != "From version 1"  # reread from the file, the source of truth
        assert lib.paths(order="path") == [str(take), str(library_dir / "b.ktake")]
        assert set(lib.entries_of([str(take)])) == {str(take)}
    db = sqlite3.connect(library_dir / CATALOGUE_NAME)
    assert db.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION == 2


def test_recording_order_is_by_the_instant_not_the_local_clock(library_dir):
    with Library(library_dir) as lib:
        # 10:00 in Madrid is before 09:30 in London on the same day.
        lib.edit(library_dir / "a.ktake", {"recorded_at": "2026-12-15T10:00:00+01:00"})
        lib.edit(library_dir / "b.ktake", {"recorded_at": "2026-12-15T09:30:00+00:00"})
        assert [Path(p).name for p in lib.paths(order="recorded")] == ["a.ktake", "b.ktake"]


def test_cli_convert_records_the_bvh_checksums_but_never_beside_the_demo(library_dir, tmp_path):
    take = library_dir / "a.ktake"
    assert main(["convert", str(take)]) == 0
    files = journals.read(take).files
    assert sorted(files) == ["a_dancer1.bvh", "a_dancer2.bvh"]
    for name, record in files.items():
        assert record.kind == "bvh" and record.sha256 == sha256_file(library_dir / name)[0]
    # The bundled demo is part of the program: no journal is written beside it.
    assert main(["convert", "demo", "-o", str(tmp_path / "out") + "/"]) == 0
    assert not journal_path(DEMO_TAKE).exists()


def test_exports_and_bags_inside_the_library_are_not_takes(library_dir, capsys):
    lib = ["--library", str(library_dir)]
    assert main(["export", str(library_dir / "a.ktake"), "--to", str(library_dir / "exports"),
                 "--format", "raw,csv", *lib]) == 0
    assert main(["export", str(library_dir / "b.ktake"), "--bag", str(library_dir / "bag"),
                 "--format", "raw", *lib]) == 0
    with Library(library_dir) as library:
        assert sorted(p.name for p in library.take_paths()) == ["a.ktake", "b.ktake"]
        report = library.verify()
    # Only the two takes copied in by hand have no checksum: nothing of the exports is unknown.
    assert report.clean and report.unknown == [library_dir / "a.ktake", library_dir / "b.ktake"]
    assert any(p.parent.name == "exports" for p in report.ok)  # the exports' checksums

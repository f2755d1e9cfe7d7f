"""The catalogue of a library folder: every take, its metadata and its files' fixity.

One SQLite file in the library folder (:data:`CATALOGUE_NAME`, in WAL mode,
so the app and the command line can use it at once) indexes every take
under the folder (sub-folders too) and every file recorded in the takes'
journals.  The take files and their journals stay the source of truth:
:meth:`Library.rebuild` recreates the catalogue from them alone, and a
missing, unreadable or damaged catalogue is set aside and rebuilt when the
library opens.  :meth:`Library.refresh` reopens only the takes whose file
or journal changed (size or modification time), so a library of thousands
of takes opens in a fraction of a second.

Schema versions are ``PRAGMA user_version``; :data:`MIGRATIONS` upgrades an
older catalogue step by step, and a version with no step is rebuilt from
the files (it holds nothing the files don't).  A catalogue written by a
newer dancecap is refused, never downgraded.

Searching (:meth:`Library.entries`): words match anywhere in the take's
text (title, dancers, dance, place, notes, tags, ...), case and accents
folded; ``field:value`` narrows one field (``dancer:``, ``dance:``,
``place:``, ``title:``, ``tag:``, ``by:``, ``fixity:``) and ``after:DATE``
/ ``before:DATE`` the recording date (``2026``, ``2026-12``, ``2026-12-15``).
"""

from __future__ import annotations

import json
import os
import sqlite3
import stat
import time
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Callable, Iterable

import numpy as np

from convert.errors import DancecapError
from kinect.errors import KinectError
from kinect.library import journal as journals
from kinect.library import metadata as md_
from kinect.library.fixity import record_path, resolve_record, sha256_file
from kinect.take import TAKE_SUFFIX, open_take

CATALOGUE_NAME = "dancecap-catalogue.sqlite"
# Who the journal says numbered a take that was recorded without a number.
CATALOGUE_EDITOR = "dancecap catalogue"
SCHEMA_VERSION = 2
# Files the catalogue keeps no checksum of: its own, and the journals (the record itself).
_OWN_SUFFIXES = (CATALOGUE_NAME, CATALOGUE_NAME + "-wal", CATALOGUE_NAME + "-shm",
                 CATALOGUE_NAME + "-journal")
# A folder holding one of these is an export (kinect.library.export) or a BagIt bag.
_EXPORT_MARKERS = {"dancecap-export.json", "bagit.txt"}
# A folder with more takes than this is not a dance archive but a mistake (a
# library pointed at "/"): stop walking rather than index the disk.
MAX_TAKES = 1_000_000

FIXITY_OK = "ok"              # every recorded file matched at the last verification
FIXITY_UNCHECKED = "unchecked"  # recorded, not verified since it was found
FIXITY_CHANGED = "changed"    # a file no longer matches its recorded checksum
FIXITY_MISSING = "missing"    # a recorded file is gone
FIXITY_UNKNOWN = "unknown"    # no checksum was ever recorded for the take
FIXITY_STATES = (FIXITY_OK, FIXITY_UNCHECKED, FIXITY_CHANGED, FIXITY_MISSING, FIXITY_UNKNOWN)

_SCHEMA_V1 = """
CREATE TABLE takes (
    id INTEGER PRIMARY KEY,
    path TEXT NOT NULL UNIQUE,          -- absolute
    size INTEGER, mtime_ns INTEGER,     -- of the take file when indexed
    journal_size INTEGER, journal_mtime_ns INTEGER,
    present INTEGER NOT NULL DEFAULT 1, -- 0: indexed once, gone now
    title TEXT NOT NULL DEFAULT '', take_number INTEGER,
    recorded_at TEXT NOT NULL DEFAULT '',
    duration_s REAL, n_frames INTEGER, n_dancers INTEGER,
    metadata TEXT NOT NULL,             -- the full metadata dict, JSON
    search_text TEXT NOT NULL DEFAULT '',
    title_f TEXT, dancers_f TEXT, dance_f TEXT, place_f TEXT, tags_f TEXT, by_f TEXT,
    n_edits INTEGER NOT NULL DEFAULT 0,
    problem TEXT,                       -- why the take cannot be read, or journal problems
    fixity TEXT NOT NULL DEFAULT 'unknown'
);
CREATE INDEX takes_recorded ON takes (recorded_at);
CREATE INDEX takes_title ON takes (title_f, take_number);
CREATE TABLE files (
    id INTEGER PRIMARY KEY,
    take_id INTEGER NOT NULL REFERENCES takes (id) ON DELETE CASCADE,
    path TEXT NOT NULL,                 -- absolute
    kind TEXT NOT NULL, sha256 TEXT NOT NULL, size INTEGER NOT NULL, recorded_at TEXT,
    status TEXT NOT NULL DEFAULT 'unchecked', checked_at TEXT,
    UNIQUE (take_id, path)
);
CREATE INDEX files_path ON files (path);
"""

# Version 2 adds the occupied body slots and the recording time in UTC (takes
# recorded under different UTC offsets sort by when they happened); the rows
# indexed before are reread at the next refresh to fill them.
_SCHEMA_V2 = """
ALTER TABLE takes ADD COLUMN dancer_slots TEXT NOT NULL DEFAULT '[]';
ALTER TABLE takes ADD COLUMN recorded_utc TEXT NOT NULL DEFAULT '';
CREATE INDEX takes_recorded_utc ON takes (recorded_utc);
UPDATE takes SET size = NULL
"""

# version -> the SQL that brings a catalogue of version - 1 to it.
MIGRATIONS: dict[int, str] = {1: _SCHEMA_V1, 2: _SCHEMA_V2}

_FILTERS = {"dancer": "dancers_f", "dance": "dance_f", "place": "place_f", "title": "title_f",
            "tag": "tags_f", "by": "by_f"}
SORT_KEYS = {"recorded": "recorded_utc", "title": "title_f, take_number", "duration": "duration_s",
             "dance": "dance_f", "dancers": "dancers_f", "place": "place_f", "fixity": "fixity",
             "path": "path"}
# refresh() commits after this many takes reread, so an edit elsewhere never waits long.
_REFRESH_BATCH = 100


@dataclass(frozen=True)
class Entry:
    """One take as the catalogue knows it."""

    path: Path
    metadata: dict
    duration_s: float | None
    n_frames: int | None
    n_dancers: int | None
    fixity: str
    problem: str | None
    n_edits: int
    present: bool
    dancer_slots: tuple[int, ...] = ()  # the body slots a dancer occupies in some frame

    @property
    def title(self) -> str:
        return self.metadata["title"]

    @property
    def take_number(self) -> int | None:
        return self.metadata["take_number"]

    def to_json(self) -> dict:
        return {"path": str(self.path), **self.metadata, "duration_s": self.duration_s,
                "frames": self.n_frames, "dancers_seen": self.n_dancers, "fixity": self.fixity,
                "edits": self.n_edits, "problem": self.problem, "present": self.present,
                "dancer_slots": list(self.dancer_slots)}


@dataclass
class VerifyReport:
    """What :meth:`Library.verify` found; paths absolute."""

    ok: list[Path]
    changed: list[Path]
    missing: list[Path]
    unknown: list[Path]

    @property
    def clean(self) -> bool:
        return not (self.changed or self.missing)

    def to_json(self) -> dict:
        return {k: [str(p) for p in getattr(self, k)] for k in ("ok", "changed", "missing", "unknown")}


@dataclass
class RefreshReport:
    """How many takes :meth:`Library.refresh` found, reread and marked gone."""

    takes: int
    reread: int
    gone: int


def take_metadata(take: str | os.PathLike, header_meta: dict | None = None) -> tuple[dict, list[str]]:
    """The metadata of ``take`` now: its header's, with its journal's edits applied.

    Returns ``(metadata, problems)``; ``header_meta`` saves reopening the take.
    An edit in the journal that no longer checks (hand-made) is skipped and
    listed in ``problems``.
    """
    take = Path(take)
    if header_meta is None:
        with open_take(take) as t:
            header_meta = t.motion.meta
    md = md_.from_take_meta(header_meta)
    journal = journals.read(take)
    problems = list(journal.problems)
    for event in journal.edits:
        for change in event["changes"]:
            try:
                md = md_.apply_change(md, change["path"], change["new"])[0]
            except (KinectError, KeyError, TypeError, AttributeError):
                problems.append(f"{journal.path}: an edit of {change.get('path')!r:.40} at "
                                f"{event['at']} does not check; ignored")
    return md, problems


class Library:
    """The catalogue of the takes under ``folder``; see the module docstring.

    ``report(message)`` hears what is worth a user's attention (a catalogue
    rebuilt, an unreadable take).  Use from one thread; each thread or
    process opens its own Library (SQLite serialises their writes).
    """

    def __init__(self, folder: str | os.PathLike, *, report: Callable[[str], None] | None = None,
                 refresh: bool = True):
        self.folder = Path(folder).absolute()
        self.report = report or (lambda message: None)
        if not self.folder.is_dir():
            raise KinectError("no such library folder" if not self.folder.exists()
                              else "not a folder", path=str(self.folder))
        self.catalogue_path = self.folder / CATALOGUE_NAME
        self._db = self._open()
        if refresh:
            self.refresh()

    # -- the database ----------------------------------------------------------------------

    def _connect(self) -> sqlite3.Connection:
        db = sqlite3.connect(self.catalogue_path, timeout=10.0, isolation_level=None)
        db.row_factory = sqlite3.Row
        db.execute("PRAGMA foreign_keys = ON")
        return db

    def _open(self) -> sqlite3.Connection:
        fresh = not self.catalogue_path.exists()
        try:
            db = self._connect()
            version = db.execute("PRAGMA user_version").fetchone()[0]
            if version > SCHEMA_VERSION:
                db.close()
                raise KinectError(f"this catalogue is version {version}, made by a newer dancecap "
                                  f"(this one knows version {SCHEMA_VERSION}); not changed",
                                  path=str(self.catalogue_path))
            if not fresh and db.execute("PRAGMA quick_check").fetchone()[0] != "ok":
                raise sqlite3.DatabaseError("quick_check failed")
            db.execute("PRAGMA journal_mode = WAL")
            if version < SCHEMA_VERSION:
                self._migrate(db, version)
            return db
        except sqlite3.DatabaseError as exc:
            try:
                db.close()
            except (NameError, sqlite3.Error):
                pass
            aside = self.catalogue_path.with_name(
                f"{CATALOGUE_NAME}.damaged-{time.strftime('%Y%m%dT%H%M%S')}")
            for suffix in ("", "-wal", "-shm"):
                src = Path(str(self.catalogue_path) + suffix)
                if src.exists():
                    os.replace(src, str(aside) + suffix)
            self.report(f"{self.catalogue_path}: the catalogue was damaged ({exc}); set aside as "
                        f"{aside.name} and rebuilt from the take files")
            db = self._connect()
            db.execute("PRAGMA journal_mode = WAL")
            self._migrate(db, 0)
            return db

    def _migrate(self, db: sqlite3.Connection, version: int) -> None:
        has_tables = db.execute("SELECT COUNT(*) FROM sqlite_master WHERE type = 'table'").fetchone()[0]
        if has_tables and (version == 0 or any(
                v not in MIGRATIONS for v in range(version + 1, SCHEMA_VERSION + 1))):
            self.report(f"{self.catalogue_path}: catalogue version {version} is rebuilt from the "
                        f"take files as version {SCHEMA_VERSION}")
            self._drop_all(db)
            version = 0
        with db:
            db.execute("BEGIN IMMEDIATE")
            for v in range(version + 1, SCHEMA_VERSION + 1):
                for statement in MIGRATIONS[v].split(";"):
                    if statement.strip():
                        db.execute(statement)
            db.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")

    @staticmethod
    def _drop_all(db: sqlite3.Connection) -> None:
        names = [r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")]
        for name in names:
            db.execute(f'DROP TABLE IF EXISTS "{name}"')

    def close(self) -> None:
        self._db.close()

    def __enter__(self) -> "Library":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- indexing ---------------------------------------------------------------------------

    def _walk(self):
        """``os.walk`` of the library, without hidden folders and without export
        folders and bags: the copies of takes there are exports, not takes."""
        for root, dirs, files in os.walk(self.folder):
            if Path(root) != self.folder and (_EXPORT_MARKERS & set(files)):
                dirs[:] = []
                continue
            dirs[:] = sorted(d for d in dirs if not d.startswith("."))
            yield root, files

    def take_paths(self) -> list[Path]:
        """Every take file under the folder (hidden folders, exports and bags skipped), sorted."""
        found: list[Path] = []
        for root, files in self._walk():
            for name in files:
                if name.endswith(TAKE_SUFFIX) and not name.startswith("."):
                    found.append(Path(root) / name)
                    if len(found) > MAX_TAKES:
                        raise KinectError(f"more than {MAX_TAKES} takes: is this really a "
                                          "library folder?", path=str(self.folder))
        return sorted(found)

    def refresh(self) -> RefreshReport:
        """Bring the catalogue up to date with the files: reread what changed."""
        known = {r["path"]: r for r in self._db.execute(
            "SELECT id, path, size, mtime_ns, journal_size, journal_mtime_ns, present FROM takes")}
        paths = self.take_paths()
        stale = []
        for path in paths:
            stamp = _stamp(path) + _stamp(journals.journal_path(path))
            row = known.pop(str(path), None)
            if row is None or not row["present"] or stamp != (
                    row["size"], row["mtime_ns"], row["journal_size"], row["journal_mtime_ns"]):
                stale.append((path, stamp))
        for k in range(0, len(stale), _REFRESH_BATCH):
            with self._db:
                self._db.execute("BEGIN IMMEDIATE")
                for path, stamp in stale[k:k + _REFRESH_BATCH]:
                    self._index(path, stamp)
        with self._db:
            self._db.execute("BEGIN IMMEDIATE")
            gone = [r["id"] for r in known.values() if r["present"]]
            for take_id in gone:
                self._db.execute("UPDATE takes SET present = 0, fixity = ? WHERE id = ? AND "
                                 "EXISTS (SELECT 1 FROM files WHERE take_id = ?)",
                                 (FIXITY_MISSING, take_id, take_id))
                # A take never checksummed and now gone leaves nothing to watch for.
                self._db.execute("DELETE FROM takes WHERE id = ? AND present = 1", (take_id,))
        return RefreshReport(len(paths), len(stale), len(gone))

    def rebuild(self) -> RefreshReport:
        """Forget everything and index the folder again from the take files alone."""
        with self._db:
            self._db.execute("BEGIN IMMEDIATE")
            self._db.execute("DELETE FROM files")
            self._db.execute("DELETE FROM takes")
        return self.refresh()

    def _index(self, path: Path, stamp: tuple) -> None:
        problem = None
        duration_s = n_frames = n_dancers = None
        slots: list[int] = []
        header_meta: dict = {}
        try:
            with open_take(path) as take:
                motion = take.motion
                header_meta = motion.meta
                duration_s, n_frames, n_dancers = motion.duration_s, motion.n_frames, motion.bodies_seen
                if n_frames:
                    slots = [int(k) for k in np.flatnonzero((motion.body_ids != 0).any(axis=0))]
        except (DancecapError, OSError) as exc:
            problem = str(exc)
            self.report(problem)
        md, problems = take_metadata(path, header_meta)
        if problems:
            problem = "; ".join(([problem] if problem else []) + problems)
        journal = journals.read(path)
        files = journal.files
        n_edits = len(journal.edits)
        if md["take_number"] is None and md["title"] and problem is None:
            # A take recorded without a number (older, or imported) is numbered
            # after the others of its title, once: the number goes into its
            # journal, so a rebuild or a later take never renumbers it.
            number = self._next_number(md["title"], exclude=str(path))
            try:
                journals.append(path, {"event": "edit", "by": CATALOGUE_EDITOR, "changes": [
                    {"path": "take_number", "old": None, "new": number}]})
                n_edits += 1
                stamp = stamp[:2] + _stamp(journals.journal_path(path))
            except KinectError as exc:  # a read-only folder: numbered here only
                self.report(str(exc))
            md = {**md, "take_number": number}
        row = self._db.execute("SELECT id FROM takes WHERE path = ?", (str(path),)).fetchone()
        values = dict(
            path=str(path), size=stamp[0], mtime_ns=stamp[1], journal_size=stamp[2],
            journal_mtime_ns=stamp[3], present=1, title=md["title"],
            take_number=md["take_number"], recorded_at=md["recorded_at"], duration_s=duration_s,
            n_frames=n_frames, n_dancers=n_dancers, metadata=json.dumps(md, ensure_ascii=False),
            search_text=md_.search_text(md), title_f=md_.fold(md["title"]),
            dancers_f=md_.fold(" ".join(d["name"] for d in md["dancers"])),
            dance_f=md_.fold(" ".join(md["dance"].values())), place_f=md_.fold(md["place"]),
            tags_f=md_.fold(" ".join(md["tags"])), by_f=md_.fold(md["recorded_by"]),
            n_edits=n_edits, problem=problem, dancer_slots=json.dumps(slots),
            recorded_utc=_utc(md["recorded_at"]),
            fixity=FIXITY_UNCHECKED if files else FIXITY_UNKNOWN)
        if row is None:
            cols = ", ".join(values)
            take_id = self._db.execute(f"INSERT INTO takes ({cols}) VALUES "
                                       f"({', '.join('?' * len(values))})",
                                       tuple(values.values())).lastrowid
        else:
            take_id = row["id"]
            sets = ", ".join(f"{k} = ?" for k in values)
            self._db.execute(f"UPDATE takes SET {sets} WHERE id = ?", (*values.values(), take_id))
        old = {r["path"]: r for r in self._db.execute(
            "SELECT path, sha256, size, status, checked_at FROM files WHERE take_id = ?", (take_id,))}
        self._db.execute("DELETE FROM files WHERE take_id = ?", (take_id,))
        statuses = []
        for record in files.values():
            full = str(resolve_record(path, record.path).absolute())
            prev = old.get(full)
            status, checked = FIXITY_UNCHECKED, None
            if prev is not None and prev["sha256"] == record.sha256 and prev["size"] == record.size:
                status, checked = prev["status"], prev["checked_at"]
            size_now = _stamp(Path(full))[0]
            # Cheap checks at once; the checksum itself waits for verify().
            if size_now is None:
                status = FIXITY_MISSING
            elif size_now != record.size:
                status = FIXITY_CHANGED
            elif status == FIXITY_MISSING:
                status = FIXITY_UNCHECKED
            statuses.append(status)
            self._db.execute("INSERT INTO files (take_id, path, kind, sha256, size, recorded_at, "
                             "status, checked_at) VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
                             (take_id, full, record.kind, record.sha256, record.size, record.at,
                              status, checked))
        if statuses:
            self._db.execute("UPDATE takes SET fixity = ? WHERE id = ?",
                             (_worst(statuses), take_id))

    def _next_number(self, title: str, exclude: str | None = None) -> int:
        row = self._db.execute("SELECT MAX(take_number) FROM takes WHERE title_f = ? AND path != ?",
                               (md_.fold(title), exclude or "")).fetchone()
        return (row[0] or 0) + 1

    def next_take_number(self, title: str) -> int:
        """The number the next take of ``title`` gets ("take 3" after "take 2")."""
        return self._next_number(title.strip()) if title.strip() else 1

    # -- reading -----------------------------------------------------------------------------

    def entries(self, query: str = "", *, order: str = "recorded", descending: bool = False,
                include_gone: bool = False) -> list[Entry]:
        """The takes matching ``query`` (see the module docstring), sorted by ``order``."""
        sql, params = _select("*", query, order, descending, include_gone)
        return [_entry(r) for r in self._db.execute(sql, params)]

    def paths(self, query: str = "", *, order: str = "recorded", descending: bool = False) -> list[str]:
        """The paths :meth:`entries` would give, in its order: a few milliseconds for
        10,000 takes, where their entries take a third of a second (a view reads
        the entries of the rows it shows with :meth:`entries_of`)."""
        sql, params = _select("path", query, order, descending, False)
        return [r[0] for r in self._db.execute(sql, params)]

    def entries_of(self, paths: list[str]) -> dict[str, Entry]:
        """The entries of ``paths`` (those the catalogue has), by path."""
        found: dict[str, Entry] = {}
        for k in range(0, len(paths), 500):  # below SQLite's bound on parameters
            chunk = paths[k:k + 500]
            sql = f"SELECT * FROM takes WHERE path IN ({', '.join('?' * len(chunk))})"
            found.update((r["path"], _entry(r)) for r in self._db.execute(sql, chunk))
        return found

    def entry(self, take: str | os.PathLike) -> Entry:
        """The catalogue's entry for ``take`` (reindexed first if its files changed)."""
        path = Path(take).absolute()
        row = self._row(path)
        stamp = _stamp(path) + _stamp(journals.journal_path(path))
        if row is None or stamp != (row["size"], row["mtime_ns"], row["journal_size"],
                                    row["journal_mtime_ns"]):
            if stamp[0] is None:
                raise KinectError("no such take", path=str(path))
            if not _inside(path, self.folder):
                raise KinectError(f"is not in the library {self.folder}", path=str(path))
            with self._db:
                self._db.execute("BEGIN IMMEDIATE")
                self._index(path, stamp)
            row = self._row(path)
        return _entry(row)

    def _row(self, path: Path):
        return self._db.execute("SELECT * FROM takes WHERE path = ?", (str(path),)).fetchone()

    def files(self, take: str | os.PathLike) -> list[dict]:
        """The files recorded for ``take``: path, kind, sha256, size, recorded_at, status."""
        row = self._row(Path(take).absolute())
        if row is None:
            return []
        return [dict(r) for r in self._db.execute(
            "SELECT path, kind, sha256, size, recorded_at, status, checked_at FROM files "
            "WHERE take_id = ? ORDER BY path", (row["id"],))]

    def history(self, take: str | os.PathLike) -> list[dict]:
        """The take's edits, oldest first: ``{"at", "by", "changes": [{"path", "old", "new"}]}``."""
        return journals.read(Path(take).absolute()).edits

    # -- changing ----------------------------------------------------------------------------

    def edit(self, take: str | os.PathLike, changes: dict, *, by: str | None = None) -> Entry:
        """Change the take's metadata (``{"title": "Jota", "dancers.1.name": "Ana"}``).

        Every change is checked before anything is written; the changes that
        alter something become one journal event (who, when, old and new
        values), durable when this returns.  The take file is not touched.
        """
        entry = self.entry(take)
        md = entry.metadata
        done = []
        for path, value in changes.items():
            md, path, old, new = md_.apply_change(md, path, value)
            if old != new:
                done.append({"path": path, "old": old, "new": new})
        if done:
            journals.append(entry.path, {"event": "edit", "by": by or journals.current_user(),
                                         "changes": done})
        return self.entry(entry.path)

    def record_file(self, take: str | os.PathLike, file: str | os.PathLike, kind: str) -> str:
        """Checksum ``file`` (written from or for ``take``) into the take's journal; its SHA-256."""
        take, file = Path(take).absolute(), Path(file).absolute()
        return record_written(take, file, kind)

    def forget_file(self, take: str | os.PathLike, file: str | os.PathLike) -> None:
        """``file`` was removed on purpose: stop expecting it."""
        take = Path(take).absolute()
        journals.append(take, {"event": "forget", "path": record_path(take, Path(file).absolute())})

    def forget_take(self, take: str | os.PathLike) -> None:
        """The take was deleted on purpose (moved to the trash): drop its row."""
        with self._db:
            self._db.execute("DELETE FROM takes WHERE path = ?", (str(Path(take).absolute()),))

    # -- fixity ------------------------------------------------------------------------------

    def verify(self, *, progress: Callable[[int, int], None] | None = None,
               cancelled: Callable[[], bool] = lambda: False) -> VerifyReport:
        """Recompute every recorded file's SHA-256 and compare.

        Returns the files that match, changed (or can no longer be read as
        a regular file), went missing, and the unknown ones: files in the
        folder with no recorded checksum (takes recorded before the library
        existed, files put there by hand).  ``progress(done_bytes,
        total_bytes)``; ``cancelled()`` stops early (the report then covers
        what was checked).
        """
        self.refresh()
        rows = list(self._db.execute("SELECT f.id, f.path, f.sha256, f.size, f.take_id FROM files f "
                                     "JOIN takes t ON t.id = f.take_id ORDER BY f.path"))
        total = sum(r["size"] for r in rows)
        done = 0
        report = VerifyReport([], [], [], [])
        now = journals.wall_time_iso()
        results = []
        for r in rows:
            if cancelled():
                break
            path = Path(r["path"])
            if not os.path.lexists(path):
                status = FIXITY_MISSING
            else:
                try:
                    digest, size = sha256_file(path, progress=None)
                    status = FIXITY_OK if (digest, size) == (r["sha256"], r["size"]) else FIXITY_CHANGED
                except KinectError:
                    status = FIXITY_CHANGED
            done += r["size"]
            if progress is not None:
                progress(done, total)
            {FIXITY_OK: report.ok, FIXITY_CHANGED: report.changed,
             FIXITY_MISSING: report.missing}[status].append(path)
            results.append((status, now, r["id"]))
        with self._db:
            self._db.execute("BEGIN IMMEDIATE")
            self._db.executemany("UPDATE files SET status = ?, checked_at = ? WHERE id = ?", results)
            self._update_take_fixity()
        known = {r["path"] for r in rows}
        report.unknown = [p for p in self._all_files() if str(p) not in known]
        return report

    def accept_unknown(self, files: Iterable[Path]) -> int:
        """Record the current checksums of unknown files that belong to a take
        (a take itself, or a file named after one beside it); how many."""
        n = 0
        takes = {p.name[:-len(TAKE_SUFFIX)]: p for p in self.take_paths()}
        for file in files:
            owner = file if file.name.endswith(TAKE_SUFFIX) else None
            if owner is None:
                for stem, take in takes.items():
                    if take.parent == file.parent and (file.stem == stem or file.stem.startswith(
                            stem + "_dancer")):
                        owner = take
                        break
            if owner is not None:
                record_written(owner, file, "take" if owner == file else file.suffix.lstrip("."))
                n += 1
        self.refresh()
        return n

    def _update_take_fixity(self) -> None:
        for row in self._db.execute("SELECT take_id, GROUP_CONCAT(status) AS s FROM files "
                                    "GROUP BY take_id").fetchall():
            self._db.execute("UPDATE takes SET fixity = ? WHERE id = ?",
                             (_worst(row["s"].split(",")), row["take_id"]))

    def _all_files(self) -> list[Path]:
        out = []
        for root, files in self._walk():
            for name in sorted(files):
                if name.startswith(".") or name.endswith(journals.JOURNAL_SUFFIX) or name.startswith(
                        CATALOGUE_NAME):
                    continue
                out.append(Path(root) / name)
        return out


def record_written(take: Path, file: Path, kind: str, *, sha256: str | None = None,
                   size: int | None = None) -> str:
    """Checksum ``file`` into ``take``'s journal (no catalogue needed: the
    recorder and the converters call this as they finish a file).

    A writer that hashed the bytes as it wrote them passes ``sha256`` and
    ``size``, saving a second read.
    """
    digest, size = (sha256, size) if sha256 is not None and size is not None else sha256_file(file)
    journals.append(take, {"event": "file", "path": record_path(take, file), "kind": kind,
                           "sha256": digest, "size": size})
    return digest


def _worst(statuses: list[str]) -> str:
    for s in (FIXITY_CHANGED, FIXITY_MISSING, FIXITY_UNCHECKED, FIXITY_OK):
        if s in statuses:
            return s
    return FIXITY_UNKNOWN


def _stamp(path: Path) -> tuple:
    """(size, mtime_ns) of a regular file, (None, None) if there is none."""
    try:
        st = os.stat(path)
    except OSError:
        return (None, None)
    if not stat.S_ISREG(st.st_mode):
        return (None, None)
    return (st.st_size, st.st_mtime_ns)


def _inside(path: Path, folder: Path) -> bool:
    try:
        path.relative_to(folder)
        return True
    except ValueError:
        return False


def _entry(row) -> Entry:
    return Entry(path=Path(row["path"]), metadata=json.loads(row["metadata"]),
                 duration_s=row["duration_s"], n_frames=row["n_frames"], n_dancers=row["n_dancers"],
                 fixity=row["fixity"], problem=row["problem"], n_edits=row["n_edits"],
                 present=bool(row["present"]), dancer_slots=tuple(json.loads(row["dancer_slots"])))


def _select(columns: str, query: str, order: str, descending: bool, include_gone: bool
            ) -> tuple[str, list]:
    """The SQL of a search (see the module docstring) and its parameters."""
    where, params = _parse_query(query)
    if not include_gone:
        where.append("present = 1")
    if order not in SORT_KEYS:
        raise KinectError(f"cannot sort by {order!r} (choose from {', '.join(SORT_KEYS)})")
    direction = " DESC" if descending else ""
    sort = ", ".join(f"{c.strip()}{direction}" for c in SORT_KEYS[order].split(","))
    return (f"SELECT {columns} FROM takes {'WHERE ' + ' AND '.join(where) if where else ''} "
            f"ORDER BY {sort}, path", params)


def _utc(recorded_at: str) -> str:
    """The recording time in UTC, as sortable text ("" when unknown)."""
    if not recorded_at:
        return ""
    try:
        return datetime.fromisoformat(recorded_at).astimezone(timezone.utc).isoformat()
    except ValueError:
        return ""


def _like(text: str) -> str:
    escaped = text.replace("\\", "\\\\").replace("%", "\\%").replace("_", "\\_")
    return f"%{escaped}%"


def _parse_query(query: str) -> tuple[list[str], list]:
    """SQL conditions and parameters for a search (see the module docstring)."""
    where: list[str] = []
    params: list = []
    for word in query.split():
        key, colon, value = word.partition(":")
        key = key.lower()
        if colon and key in _FILTERS and value:
            where.append(f"{_FILTERS[key]} LIKE ? ESCAPE '\\'")
            params.append(_like(md_.fold(value)))
        elif colon and key in ("after", "before") and value:
            if not _looks_like_date(value):
                raise KinectError(f"{word}: give a date as 2026, 2026-12 or 2026-12-15")
            if key == "after":
                where.append("recorded_at >= ?")
                params.append(value)
            else:
                where.append("recorded_at != '' AND recorded_at < ?")
                params.append(value)
        elif colon and key == "fixity" and value:
            if value not in FIXITY_STATES:
                raise KinectError(f"{word}: fixity is one of {', '.join(FIXITY_STATES)}")
            where.append("fixity = ?")
            params.append(value)
        else:
            where.append("search_text LIKE ? ESCAPE '\\'")
            params.append(_like(md_.fold(word)))
    return where, params


def _looks_like_date(text: str) -> bool:
    parts = text.split("-")
    return (1 <= len(parts) <= 3 and all(p.isascii() and p.isdigit() for p in parts)
            and len(parts[0]) == 4 and all(len(p) == 2 for p in parts[1:]))

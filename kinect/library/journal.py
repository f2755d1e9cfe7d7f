"""A take's journal: its metadata edits and its files' checksums, beside it.

``walk.ktake`` has ``walk.journal`` next to it, a text file of one event
per line, only ever appended to::

    {"event": "file", "at": "2026-12-15T09:31:02.120+01:00", "path": "walk.ktake",
     "kind": "take", "sha256": "9f86d0...", "size": 4218880}<TAB>1c291ca3
    {"event": "edit", "at": "...", "by": "maria",
     "changes": [{"path": "dance.name", "old": "", "new": "jota"}]}<TAB>0a5e1f7c

The eight hex digits after the tab are the CRC32 of the line's JSON, so a
line cut off by a crash (or changed by hand) is told from a good one.  An
append is one ``write`` on a file opened for appending, followed by
``fsync``: once :func:`append` returns, the event survives a power loss,
and a crash during it costs at most that event (a torn last line, which
:func:`read` drops and reports).

Why a journal and not the take's own header: the take file is never
rewritten after it is recorded, so the checksum taken when it was written
stays its fixity for good, and an edit costs a line, not a copy of an
hour of frames.  The take's header still says what was known when it was
recorded; the journal says what was learnt since, who said so and when.

Events: ``file`` (a file written from or for this take, with its SHA-256:
``path`` relative to the take's folder, or absolute outside it),
``forget`` (a file deliberately removed: no longer expected), ``rename``
(``names``: old file name to new, for files beside the take) and ``edit``
(``changes``: path, old and new value of each field changed, see
:mod:`kinect.library.metadata`).
"""

from __future__ import annotations

import getpass
import json
import os
import stat
import zlib
from dataclasses import dataclass, field
from pathlib import Path

from convert.fileio import fsync_directory
from kinect.errors import KinectError
from kinect.take import TAKE_SUFFIX, wall_time_iso

JOURNAL_SUFFIX = ".journal"
# A journal is kilobytes; these bound what a damaged or hostile one can cost.
MAX_JOURNAL_BYTES = 64 * 2**20
MAX_LINE_BYTES = 2**20


def journal_path(take: str | os.PathLike) -> Path:
    """The journal beside ``take`` (``walk.ktake`` -> ``walk.journal``)."""
    take = Path(take)
    stem = take.name[:-len(TAKE_SUFFIX)] if take.name.endswith(TAKE_SUFFIX) else take.stem
    return take.with_name(stem + JOURNAL_SUFFIX)


def current_user() -> str:
    """Who is making a change, as the operating system knows them."""
    try:
        return getpass.getuser()
    except (KeyError, OSError):  # no name for this uid (a container)
        return f"uid {os.getuid()}" if hasattr(os, "getuid") else "unknown"


def _encode(event: dict) -> bytes:
    text = json.dumps(event, ensure_ascii=False, allow_nan=False, separators=(", ", ": "))
    data = text.encode("utf-8")
    if len(data) >= MAX_LINE_BYTES:
        raise KinectError(f"a journal event of {len(data)} bytes is too large")
    return data + b"\t%08x\n" % zlib.crc32(data)


def append(take: str | os.PathLike, event: dict) -> dict:
    """Append ``event`` (an ``at`` time is added) to the take's journal, durably; returns it."""
    path = journal_path(take)
    event = {"event": event["event"], "at": wall_time_iso(),
             **{k: v for k, v in event.items() if k != "event"}}
    line = _encode(event)
    created = not path.exists()
    try:
        fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
        try:
            # A line torn by an earlier crash must not swallow this one.
            if os.fstat(fd).st_size and _last_byte(path) != b"\n":
                line = b"\n" + line
            os.write(fd, line)
            os.fsync(fd)
        finally:
            os.close(fd)
        if created:
            fsync_directory(path.parent)
    except OSError as exc:
        raise KinectError(f"cannot write the journal: {exc.strerror or exc}", path=str(path)) from None
    return event


def _last_byte(path: Path) -> bytes:
    with open(path, "rb") as f:
        f.seek(-1, os.SEEK_END)
        return f.read(1)


@dataclass
class FileRecord:
    """What the journal says a file was when it was written."""

    path: str
    kind: str
    sha256: str
    size: int
    at: str


@dataclass
class Journal:
    """A take's journal, read: its events in order and what they add up to.

    ``files`` maps each expected file's journal path to its latest record;
    ``edits`` are the ``edit`` events in order; ``problems`` are lines that
    could not be used (each ``journal: line N: why``).
    """

    path: Path
    events: list[dict] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)

    @property
    def edits(self) -> list[dict]:
        return [e for e in self.events if e["event"] == "edit"]

    @property
    def files(self) -> dict[str, FileRecord]:
        files: dict[str, FileRecord] = {}
        for e in self.events:
            kind = e["event"]
            if kind == "file":
                files[e["path"]] = FileRecord(e["path"], e["kind"], e["sha256"], e["size"], e["at"])
            elif kind == "forget":
                files.pop(e["path"], None)
            elif kind == "rename":
                for old, new in e["names"].items():
                    if old in files:
                        record = files.pop(old)
                        record.path = new
                        files[new] = record
        return files


_REQUIRED = {"file": {"path": str, "kind": str, "sha256": str, "size": int},
             "forget": {"path": str}, "rename": {"names": dict},
             "edit": {"changes": list, "by": str}}


def read(take: str | os.PathLike) -> Journal:
    """The journal of ``take``, or an empty one if it has none.

    Bad lines are skipped and listed in ``problems`` (never an exception for
    a damaged journal: the take is still there and still readable).
    """
    path = journal_path(take)
    journal = Journal(path)
    try:
        # Non-blocking: opening a FIFO for reading would wait for a writer.
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
        with open(fd, "rb") as f:
            if not stat.S_ISREG(os.fstat(fd).st_mode):
                journal.problems.append(f"{path}: not a regular file; not read")
                return journal
            data = f.read(MAX_JOURNAL_BYTES + 1)
    except FileNotFoundError:
        return journal
    except OSError as exc:
        journal.problems.append(f"{path}: cannot read: {exc.strerror}")
        return journal
    if len(data) > MAX_JOURNAL_BYTES:
        journal.problems.append(f"{path}: larger than {MAX_JOURNAL_BYTES} bytes; read no further")
        data = data[:MAX_JOURNAL_BYTES]
    lines = data.split(b"\n")
    torn = lines.pop()  # after the last newline: empty unless cut off
    for number, line in enumerate(lines, 1):
        if line:
            _read_line(journal, number, line)
    if torn:
        journal.problems.append(f"{path}: line {len(lines) + 1}: cut off (a crash while it "
                                "was written); ignored")
    return journal


def _read_line(journal: Journal, number: int, line: bytes) -> None:
    def bad(why):
        journal.problems.append(f"{journal.path}: line {number}: {why}; ignored")

    body, tab, crc = line.rpartition(b"\t")
    if not tab or len(crc) != 8:
        return bad("no checksum")
    try:
        ok = int(crc, 16) == zlib.crc32(body)
    except ValueError:
        ok = False
    if not ok:
        return bad("checksum mismatch (changed by hand, or damaged)")
    try:
        event = json.loads(body.decode("utf-8"))
    except (UnicodeDecodeError, ValueError):
        return bad("not JSON")
    required = _REQUIRED.get(event.get("event")) if isinstance(event, dict) else None
    if required is None or not isinstance(event.get("at"), str) or not all(
            isinstance(event.get(k), t) and not isinstance(event.get(k), bool)
            for k, t in required.items()):
        return bad("not a journal event")
    journal.events.append(event)

"""Writing a file whole or not at all, with the permissions a plain ``open()`` gives.

:func:`atomic_write` is the one way dancecap writes a finished file (a BVH
file, an export, a rewritten take header): the bytes go to a hidden
temporary file in the same folder, are flushed to the disk, and the file is
then moved into place, so a reader, a crash or a full disk never sees half a
file, and a failure leaves no temporary file behind.

A temporary file's name says whose it is: ``.NAME.PID-RANDOM.tmp`` beside
``NAME``.  A writer killed outright (SIGKILL, a power cut) cannot remove its
own, so the next write of ``NAME`` does (:func:`remove_stale_temps`): the
ones whose writer process is gone, or that nobody has written to for
:data:`STALE_TEMP_AGE_S`; never another file, and never a live writer's.
:class:`SetInProgress` records a set of files written one by one (a
conversion's dancers), so a run killed between them can be completed.

The temporary file is created with ``os.open(..., 0o666)``, so the process
umask applies exactly as it does to ``open(path, "w")`` (0644 under umask
022).  ``tempfile.mkstemp`` would create it 0600, and the final file with it.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import re
import secrets
import stat
import tempfile
import time
from pathlib import Path
from typing import BinaryIO, Iterator

from convert.errors import ConvertError, OutputExists

_CREATE_FLAGS = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0) | getattr(
    os, "O_CLOEXEC", 0)


STALE_TEMP_AGE_S = 3600.0
"""A temporary file untouched this long is a left-over even if its pid is in use
(a writer writes continuously; a pid is reused after a reboot)."""


def temp_path_for(path: Path, suffix: str = "") -> Path:
    """A hidden, unused-looking name beside ``path`` for its temporary file, with
    the writer's pid in it (module docstring); ``suffix`` (``".c3d"``) ends it
    for a library that will write only to a name of its kind."""
    return path.with_name(f".{path.name}.{os.getpid()}-{secrets.token_hex(4)}.tmp{suffix}")


def _temp_pattern(name: str) -> re.Pattern:
    # Ours only: this name's temporary files, and the pid-less ones of earlier versions.
    return re.compile(rf"\.{re.escape(name)}\.(?:(\d+)-)?[0-9a-f]{{8}}\.tmp(?:\.[a-z0-9]{{1,8}})?")


def _pid_alive(pid: int) -> bool:
    """Whether process ``pid`` may still be writing (a zombie, killed but not yet
    reaped by its parent, is not)."""
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True  # someone else's process, or no way to tell: assume alive
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            # "pid (comm) state ...": the state follows the last ')'.
            return f.read().rpartition(b")")[2].split()[0] not in (b"Z", b"X")
    except (OSError, IndexError):
        return True


def remove_stale_temps(path: str | os.PathLike, *, now: float | None = None) -> list[Path]:
    """Remove the left-over temporary files of ``path`` (module docstring); returns them.

    Only names of :func:`temp_path_for`'s pattern for this very ``path``
    are considered, and only regular files; a failure to remove one is not
    an error (the write goes on beside it).
    """
    path = Path(path)
    pattern = _temp_pattern(path.name)
    now = time.time() if now is None else now
    removed = []
    try:
        entries = list(os.scandir(path.parent))
    except OSError:
        return removed
    for entry in entries:
        match = pattern.fullmatch(entry.name)
        if match is None:
            continue
        try:
            info = entry.stat(follow_symlinks=False)
        except OSError:
            continue
        if not stat.S_ISREG(info.st_mode):
            continue
        pid = match.group(1)
        gone = pid is not None and not _pid_alive(int(pid))
        if gone or now - info.st_mtime > STALE_TEMP_AGE_S:
            try:
                os.unlink(entry.path)
            except OSError:
                continue
            removed.append(Path(entry.path))
    return removed


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike, *, overwrite: bool = False) -> Iterator[BinaryIO]:
    """Yield a binary file whose content replaces ``path`` when the block ends.

    Without ``overwrite`` an existing ``path`` is never replaced: OutputExists
    is raised before anything is written, and again if another writer
    created the file meanwhile.  Any exception inside the block (Ctrl+C
    included) removes the temporary file and leaves ``path`` as it was.
    OSError from the file system propagates; callers add their layer's
    context.
    """
    path = Path(path)
    if not overwrite and path.exists():
        raise OutputExists("already exists", path=path)
    with _temp_file(path) as (temp, f):
        yield f
        f.flush()
        os.fsync(f.fileno())
        f.close()
        _move_into_place(temp, path, overwrite)
        fsync_directory(path.parent)


@contextlib.contextmanager
def _temp_file(path: Path) -> Iterator[tuple[Path, BinaryIO]]:
    """A new temporary file for ``path`` (its stale ones removed first), open to
    write; removed when the block ends, however it ends (moved away: gone already)."""
    remove_stale_temps(path)
    temp = temp_path_for(path)
    try:
        fd = os.open(temp, _CREATE_FLAGS, 0o666)
        with os.fdopen(fd, "wb") as f:
            yield temp, f
    finally:
        # A full disk, Ctrl+C: no file of ours stays behind, empty or not.
        temp.unlink(missing_ok=True)


class SetInProgress:
    """A set of files written one after another (a conversion's dancers), on
    record while it is incomplete, so that a run killed half-way can be
    completed by the next one without replacing anything else.

    The record lives outside the files' folder (a per-user folder under the
    system's temporary folder: the folder holds only finished files and
    hidden temporary ones) and names the files whose writing has begun and the
    writer's pid.  :attr:`leftovers` are the files that an earlier writer of
    the same set, now gone, began and did not finish: the caller may replace
    them, and they stay on record (now under this writer) until :meth:`done`.
    :meth:`writing` records one more file before it is written (a kill
    between its appearing and its record would leave it unclaimed);
    :meth:`done` removes the record.  A writer stopped on purpose
    (cancelled, Ctrl+C) leaves its record, which counts once its process is
    gone.  Records in a folder that is not the user's own are ignored.
    """

    def __init__(self, paths: list[str | os.PathLike]) -> None:
        self.paths = [_absolute(p) for p in paths]
        key = hashlib.sha256("\0".join(map(str, self.paths)).encode("utf-8", "surrogateescape"))
        self._key = key.hexdigest()[:20]
        self._own = _records_folder() / f"{self._key}.{os.getpid()}.json"
        self._written: list[str] = []
        leftovers = set()
        for record, pid in self._records():
            if _pid_alive(pid):
                continue
            if record.name.startswith(self._key + "."):
                try:
                    names = json.loads(record.read_text(encoding="utf-8"))["written"]
                    leftovers.update(Path(name) for name in names if Path(name) in self.paths)
                except (OSError, ValueError, KeyError, TypeError):
                    pass
            elif not _older_than(record, _RECORD_AGE_S):
                continue  # another set's, waiting for its own rerun
            record.unlink(missing_ok=True)
        self.leftovers = frozenset(p for p in leftovers if p.exists())
        if self.leftovers:
            self._written = sorted(map(os.fspath, self.leftovers))
            self._save()

    def _records(self) -> Iterator[tuple[Path, int]]:
        folder = _records_folder()
        try:
            if hasattr(os, "getuid") and folder.stat().st_uid != os.getuid():
                return
            entries = list(folder.glob("*.json"))
        except OSError:
            return
        for record in entries:
            pid = record.name.split(".")[1]
            if pid.isdigit():
                yield record, int(pid)

    def is_leftover(self, path: str | os.PathLike) -> bool:
        """Whether ``path`` is a file of this set that a killed run wrote (see the class)."""
        return _absolute(path) in self.leftovers

    def writing(self, path: str | os.PathLike) -> None:
        self._written.append(os.fspath(_absolute(path)))
        if len(self.paths) > 1:
            self._save()

    def _save(self) -> None:
        folder = _records_folder()
        folder.mkdir(mode=0o700, parents=True, exist_ok=True)
        temp = self._own.with_suffix(".tmp")
        temp.write_text(json.dumps({"written": self._written}), encoding="utf-8")
        os.replace(temp, self._own)

    def done(self) -> None:
        self._own.unlink(missing_ok=True)


# A dead writer's record of another set is pruned after a week (cancelled
# conversions in the app leave theirs, and nothing else would remove them).
_RECORD_AGE_S = 7 * 24 * 3600.0


def _older_than(path: Path, age_s: float) -> bool:
    try:
        return time.time() - path.stat().st_mtime > age_s
    except OSError:
        return False


def _records_folder() -> Path:
    uid = os.getuid() if hasattr(os, "getuid") else 0
    return Path(tempfile.gettempdir()) / f"dancecap-{uid}" / "sets-in-progress"


def _absolute(path: str | os.PathLike) -> Path:
    path = Path(path)
    return Path(os.path.abspath(path.parent)) / path.name


def _move_into_place(temp: Path, path: Path, overwrite: bool) -> None:
    if overwrite:
        os.replace(temp, path)
        return
    try:
        # A hard link fails if the target exists, so no other writer is clobbered.
        os.link(temp, path)
    except FileExistsError:
        raise OutputExists("already exists", path=path) from None
    except OSError:
        # No hard links on this file system: check, then rename.
        if path.exists():
            raise OutputExists("already exists", path=path) from None
        os.replace(temp, path)


def fsync_directory(folder: str | os.PathLike) -> None:
    """Make a folder's new entries durable (POSIX only; a no-op elsewhere)."""
    if os.name != "posix":
        return
    fd = os.open(os.fspath(folder), os.O_RDONLY)
    try:
        os.fsync(fd)
    except OSError as exc:
        # Some file systems cannot sync a directory; the data is synced anyway.
        if exc.errno not in (errno.EINVAL, errno.ENOTSUP, errno.EBADF):
            raise
    finally:
        os.close(fd)


# -- reading input files ---------------------------------------------------------------------

def open_input(path: str | os.PathLike) -> BinaryIO:
    """Open an input file to read, binary: a regular file only.

    A FIFO, a device (``/dev/zero``), a folder or a socket is refused with a
    one-line ConvertError naming the file, before it is read: it could
    block for ever or never end.  The open itself cannot block (a FIFO is
    opened non-blocking, then refused); a symbolic link is followed to
    what it names, which must be a regular file.  The file returned is at
    its start; its size when opened is ``os.fstat(f.fileno()).st_size``,
    the bound on any read of it (:func:`read_input`).
    """
    path = os.fspath(path)
    flags = os.O_RDONLY | getattr(os, "O_BINARY", 0) | getattr(os, "O_NONBLOCK", 0) | getattr(
        os, "O_CLOEXEC", 0)
    try:
        fd = os.open(path, flags)
    except IsADirectoryError:
        raise ConvertError("is a folder, not a file", path=path) from None
    except OSError as exc:
        raise ConvertError(f"cannot open: {exc.strerror}", path=path) from None
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            kind = ("a folder" if stat.S_ISDIR(mode) else "a FIFO (named pipe)" if stat.S_ISFIFO(mode)
                    else "a device" if stat.S_ISCHR(mode) or stat.S_ISBLK(mode) else "a socket"
                    if stat.S_ISSOCK(mode) else "not a regular file")
            raise ConvertError(f"is {kind}, not a file; not read", path=path)
        if hasattr(os, "set_blocking"):
            os.set_blocking(fd, True)
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def read_input(path: str | os.PathLike, *, max_bytes: int | None = None) -> bytes:
    """The whole content of a regular input file (:func:`open_input`), read no further
    than its size when opened, and refused (one line) beyond ``max_bytes``."""
    with open_input(path) as f:
        size = os.fstat(f.fileno()).st_size
        if max_bytes is not None and size > max_bytes:
            raise ConvertError(f"is {size} bytes, more than the {max_bytes} this reader takes",
                               path=os.fspath(path))
        try:
            return f.read(size)
        except OSError as exc:
            raise ConvertError(f"cannot read: {exc.strerror}", path=os.fspath(path)) from None

"""Writing a file whole or not at all, with the permissions a plain ``open()`` gives.

:func:`atomic_write` is the one way dancecap writes a finished file (a BVH
file, an export, a rewritten take header): the bytes go to a hidden
temporary file in the same folder, are flushed to the disk, and the file is
then moved into place, so a reader, a crash or a full disk never sees half a
file, and a failure leaves no temporary file behind.

The temporary file is created with ``os.open(..., 0o666)``, so the process
umask applies exactly as it does to ``open(path, "w")`` (0644 under umask
022).  ``tempfile.mkstemp`` would create it 0600, and the final file with it.
"""

from __future__ import annotations

import contextlib
import errno
import os
import secrets
import stat
from pathlib import Path
from typing import BinaryIO, Iterator

from convert.errors import ConvertError, OutputExists

_CREATE_FLAGS = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0) | getattr(
    os, "O_CLOEXEC", 0)


def temp_path_for(path: Path) -> Path:
    """A hidden, unused-looking name beside ``path`` for its temporary file."""
    return path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp")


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
    temp = temp_path_for(path)
    fd = os.open(temp, _CREATE_FLAGS, 0o666)
    try:
        with os.fdopen(fd, "wb") as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        _move_into_place(temp, path, overwrite)
        fsync_directory(path.parent)
    finally:
        temp.unlink(missing_ok=True)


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

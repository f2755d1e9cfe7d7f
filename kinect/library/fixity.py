"""Checksums that show a file is what it was when it was written (SHA-256)."""

from __future__ import annotations

import hashlib
import os
import stat
from pathlib import Path
from typing import Callable

from kinect.errors import KinectError

_CHUNK = 1 << 20


def sha256_file(path: str | os.PathLike, *, progress: Callable[[int], None] | None = None
                ) -> tuple[str, int]:
    """``(hex digest, size in bytes)`` of a regular file, read in 1 MB pieces.

    ``progress(n_bytes)`` is called after each piece (for a progress bar).
    Anything but a regular file (a FIFO, a device, a folder) is refused
    with a KinectError before it is read: it could block or never end.
    """
    path = os.fspath(path)
    try:
        with open(path, "rb", buffering=0) as f:
            info = os.fstat(f.fileno())
            if not stat.S_ISREG(info.st_mode):
                raise KinectError("not a regular file; not read", path=path)
            digest = hashlib.sha256()
            size = 0
            # Bounded by the size the file had when opened: a file still growing
            # is hashed as it was, not followed.
            left = info.st_size
            while left > 0:
                chunk = f.read(min(_CHUNK, left))
                if not chunk:
                    break
                digest.update(chunk)
                size += len(chunk)
                left -= len(chunk)
                if progress is not None:
                    progress(len(chunk))
    except OSError as exc:
        raise KinectError(f"cannot read: {exc.strerror}", path=path) from None
    return digest.hexdigest(), size


def record_path(take: Path, file: Path) -> str:
    """How a take's journal names ``file``: relative to the take's folder when
    inside it (so the folder can move), else absolute."""
    folder = take.resolve().parent
    full = file.resolve() if file.exists() else file.absolute()
    try:
        return full.relative_to(folder).as_posix()
    except ValueError:
        return str(full)


def resolve_record(take: Path, recorded: str) -> Path:
    """The file a journal path names, for the take at ``take``."""
    p = Path(recorded)
    return p if p.is_absolute() else take.parent / p

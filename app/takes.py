"""A take's files on disk, moved together: rename, and the trash with its undo.

Plain functions without widgets, for the Library pane (:mod:`app.library`):
:func:`take_files` (a take, its BVH files, its videos and its journal: what
moves together), :func:`rename_take` (all or nothing; the journal learns the new
names, so the checksums it recorded follow the files) and :class:`Trash`
(the desktop trash, with restore).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from PySide6 import QtCore

from app.capture import bvh_files_of
from convert.names import bvh_paths, dancer_number
from kinect.errors import KinectError
from kinect.library import journal, journal_path
from kinect.take import TAKE_SUFFIX
from kinect.video import video_path, video_paths


def take_files(take: Path) -> list[Path]:
    """A take, the BVH files converted from it, the videos recorded beside it and its
    journal (if it has one): what is renamed and deleted together."""
    take = Path(take)
    log = journal_path(take)
    return [take, *bvh_files_of(take), *video_paths(take).values(),
            *([log] if log.is_file() else [])]


def rename_take(take: Path, new_stem: str) -> Path:
    """Rename ``take``, its BVH files, its videos and its journal to ``new_stem``;
    returns the new take path.

    The journal then records a ``rename`` event (old file name -> new), so the
    checksums it holds name the files by their new names.  All or nothing: an
    existing target, or a failure half-way (a rename, the journal's line),
    leaves every file under its old name (OSError / FileExistsError naming the
    file, KinectError for the journal).
    """
    new_stem = new_stem.strip()
    if not new_stem or new_stem in (".", "..") or os.sep in new_stem or (
            os.altsep and os.altsep in new_stem):
        raise ValueError(f"{new_stem!r} is not a file name")
    take = Path(take)
    new_take = take.with_name(new_stem + TAKE_SUFFIX)
    bvh = bvh_files_of(take)
    moves = [(take, new_take)]
    numbered = [dancer_number(p) for p in bvh]
    if len(bvh) == 1 and numbered[0] is None:
        moves.append((bvh[0], bvh_paths(take.parent, new_stem, 1)[0]))
    else:
        moves += [(p, p.with_name(f"{new_stem}_dancer{k}{p.suffix}")) for p, k in zip(bvh, numbered)]
    moves += [(p, video_path(new_take, kind)) for kind, p in video_paths(take).items()]
    has_journal = journal_path(take).is_file()
    if has_journal:
        moves.append((journal_path(take), journal_path(new_take)))
    for _, target in moves:
        if target.exists():
            raise FileExistsError(f"{target}: already exists")
    done: list[tuple[Path, Path]] = []
    try:
        for source, target in moves:
            os.rename(source, target)
            done.append((source, target))
        if has_journal:  # without one, no checksum names the old files
            journal.append(new_take, {"event": "rename", "names": {
                source.name: target.name for source, target in moves[:-1]}})
    except (OSError, KinectError):
        for source, target in reversed(done):
            os.rename(target, source)
        raise
    return new_take


@dataclass(frozen=True)
class Trashed:
    """Files moved to the trash together: (original path, path in the trash) pairs."""

    files: tuple[tuple[Path, Path], ...]

    @property
    def names(self) -> str:
        return ", ".join(original.name for original, _ in self.files)


class Trash:
    """The desktop's trash (freedesktop.org on Linux, the Recycle Bin on Windows)."""

    @staticmethod
    def move(paths: list[Path]) -> Trashed:
        """Move ``paths`` to the trash; all or nothing (the moved ones come back on failure)."""
        # Qt makes the home trash with mkdir, not mkpath: its parent must exist.
        data = QtCore.QStandardPaths.writableLocation(
            QtCore.QStandardPaths.StandardLocation.GenericDataLocation)
        QtCore.QDir().mkpath(data)
        moved: list[tuple[Path, Path]] = []
        for path in paths:
            file = QtCore.QFile(str(path))
            if not file.moveToTrash():
                Trash.restore(Trashed(tuple(moved)))
                raise OSError(f"{path}: could not move it to the trash (is there a trash "
                              f"folder for this disk?); nothing was deleted")
            moved.append((Path(path), Path(file.fileName())))  # now its place in the trash
        return Trashed(tuple(moved))

    @staticmethod
    def restore(trashed: Trashed) -> None:
        """Put the files back where they were (refusing to overwrite a new file there)."""
        for original, in_trash in trashed.files:
            if original.exists():
                raise FileExistsError(f"{original}: a new file has this name; it stays in the "
                                      f"trash as {in_trash}")
            os.rename(in_trash, original)
            info = in_trash.parent.parent / "info" / f"{in_trash.name}.trashinfo"
            info.unlink(missing_ok=True)

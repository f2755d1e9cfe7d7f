"""The names of the BVH files made from a recording: the one place that knows them.

One dancer gives ``NAME.bvh``; several give ``NAME_dancer1.bvh``,
``NAME_dancer2.bvh``, ... (K counts the dancers of the recording from 1, in
body-slot order, see :func:`convert.timing.dancers`).  "Keep both" for a
name already taken appends ``-2``, ``-3``, ... to NAME.
"""

from __future__ import annotations

import re
from pathlib import Path

BVH_SUFFIX = ".bvh"
_DANCER_SUFFIX = re.compile(r"_dancer([1-9][0-9]*)$")
_MAX_VARIANTS = 10_000


def bvh_paths(folder: str | Path, stem: str, n_dancers: int) -> list[Path]:
    """Where the BVH files of ``n_dancers`` dancers named ``stem`` go in ``folder``."""
    folder = Path(folder)
    if n_dancers == 1:
        return [folder / f"{stem}{BVH_SUFFIX}"]
    return [folder / f"{stem}_dancer{k}{BVH_SUFFIX}" for k in range(1, n_dancers + 1)]


def dancer_number(path: str | Path) -> int | None:
    """K of a ``*_dancerK.bvh`` file, or None for any other name."""
    match = _DANCER_SUFFIX.search(Path(path).stem)
    return int(match.group(1)) if match else None


def existing_bvh_files(folder: str | Path, stem: str) -> list[Path]:
    """The BVH files named after ``stem`` that exist in ``folder``: ``stem.bvh`` if it
    exists, else every ``stem_dancerK.bvh`` in dancer order."""
    folder = Path(folder)
    single = folder / f"{stem}{BVH_SUFFIX}"
    if single.is_file():
        return [single]
    found = []
    for path in folder.glob(f"{glob_escape(stem)}_dancer*{BVH_SUFFIX}"):
        number = dancer_number(path)
        if number is not None and path.stem == f"{stem}_dancer{number}" and path.is_file():
            found.append((number, path))
    return [path for _, path in sorted(found)]


def free_stem(folder: str | Path, stem: str, n_dancers: int) -> str:
    """``stem``, or ``stem-2``, ``stem-3``, ...: the first whose files (for
    ``n_dancers`` dancers) and whose other-count variants are all absent."""
    for k in range(1, _MAX_VARIANTS):
        candidate = stem if k == 1 else f"{stem}-{k}"
        if not any(p.exists() for p in bvh_paths(folder, candidate, n_dancers)) and not (
                existing_bvh_files(folder, candidate)):
            return candidate
    raise FileExistsError(f"{folder}: no free name left for {stem}")


def glob_escape(text: str) -> str:
    """``text`` with glob's special characters taken literally."""
    return re.sub(r"([*?\[])", r"[\1]", text)

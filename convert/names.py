"""The names of the BVH files made from a recording: the one place that knows them.

One dancer gives ``NAME.bvh``; several give ``NAME_dancer1.bvh``,
``NAME_dancer2.bvh``, ... (K counts the dancers of the recording from 1, in
body-slot order, see :func:`convert.timing.dancers`).  "Keep both" for a
name already taken appends ``-2``, ``-3``, ... to NAME.

:func:`safe_name` turns any text (a take's title) into a file name that
every operating system accepts and that stays in the folder it is put in.
"""

from __future__ import annotations

import re
import unicodedata
from pathlib import Path

BVH_SUFFIX = ".bvh"
_DANCER_SUFFIX = re.compile(r"_dancer([1-9][0-9]*)$")
_MAX_VARIANTS = 10_000

# Characters no file name may hold on some system: path separators, Windows'
# reserved punctuation, and (below, by category) control characters.
_FORBIDDEN = frozenset('/\\<>:"|?*')
# Invisible characters that reorder or hide the text around them: a name
# showing "take.bvh" could be another ("\u202e" turns it round on screen).
_BIDI_CONTROLS = frozenset("\u061c\u200e\u200f\u202a\u202b\u202c\u202d\u202e"
                           "\u2066\u2067\u2068\u2069")
# Windows opens a device for these, whatever the extension or case.
_RESERVED = frozenset(["CON", "PRN", "AUX", "NUL", "CONIN$", "CONOUT$"]
                      + [f"{d}{n}" for d in ("COM", "LPT")
                         for n in list("123456789") + ["\u00b9", "\u00b2", "\u00b3"]])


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


def safe_name(text: str, *, fallback: str = "take", max_bytes: int = 100) -> str:
    """``text`` as one file name that is safe on Linux, macOS and Windows.

    NFC-normalised; path separators, ``< > : " | ? *``, control characters
    (line breaks and tabs too), unpaired surrogates and bidirectional
    controls become ``_``; leading and trailing dots and spaces go (no
    hidden files, no ``.``/``..``, which Windows would also drop); a
    Windows device name (``CON``, ``nul.txt``, ``COM1``, ...) gets ``_``
    after its first part; at most ``max_bytes`` bytes of UTF-8, cut between
    characters.  Nothing left gives ``fallback`` (made safe the same way).
    The result names a file directly inside whatever folder it is joined to.
    """
    if max_bytes < 8:
        raise ValueError(f"max_bytes must be at least 8, not {max_bytes}")
    name = "".join("_" if _unsafe(c) else c for c in unicodedata.normalize("NFC", text))
    name = _cut(name, max_bytes).strip(". ")
    if name.split(".", 1)[0].rstrip(" ").upper() in _RESERVED:
        first, dot, rest = name.partition(".")
        first = _cut(first.rstrip(" "), max_bytes - 1 - len((dot + rest).encode("utf-8")))
        name = (first + "_" + dot + rest).strip(". ")
        name = _cut(name, max_bytes).strip(". ")
    if not name:
        return safe_name(fallback, max_bytes=max_bytes) if fallback != "take" else "take"
    return unicodedata.normalize("NFC", name)


def _unsafe(c: str) -> bool:
    return (c in _FORBIDDEN or c in _BIDI_CONTROLS
            or unicodedata.category(c) in ("Cc", "Cs", "Zl", "Zp"))


def _cut(text: str, max_bytes: int) -> str:
    """The longest start of ``text`` whose UTF-8 fits in ``max_bytes``."""
    return text.encode("utf-8")[:max(max_bytes, 0)].decode("utf-8", "ignore")

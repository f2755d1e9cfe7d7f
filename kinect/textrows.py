"""Text files of numbers read in chunks of whole lines, in bounded memory, errors located.

The dataset readers (:mod:`kinect.datasets`) read files of an hour and more: a
line of Python strings per number costs about 18 times the file in memory.
Here a file is read in chunks of about 4 MB cut at a line end; a chunk of the
plain characters the datasets' tools write (digits, sign, point, exponent,
spaces or the format's separator) is parsed by :func:`numpy.loadtxt` in C.  A
chunk holding anything else, or one numpy refuses, is parsed again line by
line by the format's exact parser, which names the line and value at fault:
the fast path decides nothing the exact one would decide otherwise (the
readers' tests check the two agree on every fuzz mutant).

Text rules for every reader: a UTF-8 byte order mark is skipped; a NUL byte or
invalid UTF-8 is "binary data" at its line; a character outside ASCII or an
underscore is not part of a number (Python's ``float`` takes ``1_000`` and
full-width digits; no dataset writes them).  Reads stop at the size the file
had when opened.
"""

from __future__ import annotations

import bisect
import io
import os
import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import NoReturn

import numpy as np

from convert.errors import ConvertError
from convert.fileio import open_input
from kinect.errors import KinectError

CHUNK_BYTES = 1 << 22
_BOM = b"\xef\xbb\xbf"
_NOT_NUMERIC = re.compile(r"[^\x00-\x7f]|_")
# What the fast path parses; anything else goes to the exact parser.
_PLAIN = b"0123456789+-.eE\n"
_BLANKS = b" \t"


@dataclass(frozen=True)
class Lines:
    """Non-blank lines of a file, stripped, with their 1-based line numbers (the exact path)."""

    path: str
    numbers: np.ndarray
    texts: list[str]

    def __len__(self) -> int:
        return len(self.texts)

    def fail(self, row: int, message: str) -> NoReturn:
        raise KinectError(message, path=self.path, line=int(self.numbers[row]))

    def tail(self, start: int) -> "Lines":
        return Lines(self.path, self.numbers[start:], self.texts[start:])

    @classmethod
    def of_chunk(cls, path: str, first_line: int, chunk: bytes) -> "Lines":
        numbers, texts = [], []
        for number, line in enumerate(chunk.decode("ascii").split("\n"), start=first_line):
            line = line.strip()
            if line:
                numbers.append(number)
                texts.append(line)
        return cls(path, np.asarray(numbers, dtype=np.int64), texts)


class RowIndex:
    """The line of each data row read so far, kept per chunk (not per row)."""

    def __init__(self, path: str) -> None:
        self.path = path
        self._first_rows: list[int] = []
        self._lines: list[int | np.ndarray] = []  # first line, or each row's line
        self.rows = 0

    def add(self, n_rows: int, lines: int | np.ndarray) -> None:
        """Rows ``self.rows ..`` come from consecutive lines from ``lines``, or from ``lines[k]``."""
        if n_rows:
            self._first_rows.append(self.rows)
            self._lines.append(lines)
            self.rows += n_rows

    def line(self, row: int) -> int:
        k = bisect.bisect_right(self._first_rows, row) - 1
        lines = self._lines[k]
        offset = row - self._first_rows[k]
        return lines + offset if isinstance(lines, int) else int(lines[offset])

    def fail(self, row: int, message: str) -> NoReturn:
        raise KinectError(message, path=self.path, line=self.line(row))

    def at(self, first_row: int) -> "RowPlace":
        return RowPlace(self, first_row)


@dataclass(frozen=True)
class RowPlace:
    """Rows counted from ``first_row`` of a :class:`RowIndex`: ``fail(k)`` is row first_row + k."""

    index: RowIndex
    first_row: int

    def fail(self, row: int, message: str) -> NoReturn:
        self.index.fail(self.first_row + int(row), message)


def chunks(path: str | os.PathLike) -> Iterator[tuple[int, bytes, int]]:
    """``(first line number, text, number of lines)``: whole lines, each ending in a newline,
    about 4 MB each.

    Binary data is refused before it is yielded; a line longer than a chunk
    is yielded whole.  The characters of numbers are the reader's to check
    (:func:`check_numeric`, after it has recognised the format).
    """
    name = os.fspath(path)
    try:
        f = open_input(path)
    except ConvertError as exc:
        raise KinectError(exc.message, path=path) from None
    with f:
        try:
            left = os.fstat(f.fileno()).st_size
        except OSError as exc:
            raise KinectError(f"cannot read: {exc.strerror}", path=path) from None
        line, pending, first = 1, bytearray(), True
        while True:
            try:
                block = f.read(min(CHUNK_BYTES, left)) if left > 0 else b""
            except OSError as exc:
                raise KinectError(f"cannot read: {exc.strerror}", path=path) from None
            left -= len(block)
            if first:
                block, first = block.removeprefix(_BOM), False
            if not block:
                if pending:
                    pending += b"\n"
                    chunk = bytes(pending)
                    _check_text(name, line, chunk)
                    yield line, chunk, chunk.count(b"\n")
                return
            cut = block.rfind(b"\n") + 1
            if not cut:
                pending += block
                continue
            chunk = bytes(pending + block[:cut]) if pending else block[:cut]
            pending = bytearray(block[cut:])
            _check_text(name, line, chunk)
            n_lines = chunk.count(b"\n")
            yield line, chunk, n_lines
            line += n_lines


def _check_text(path: str, first_line: int, chunk: bytes) -> None:
    """A NUL byte or invalid UTF-8 is binary data, at its line."""
    if chunk.isascii() and b"\0" not in chunk:
        return
    bad = chunk.find(b"\0")
    if bad < 0:
        try:
            chunk.decode("utf-8")
        except UnicodeDecodeError as exc:
            bad = exc.start
    if bad >= 0:
        raise KinectError("binary data, not a text recording", path=path,
                          line=first_line + chunk.count(b"\n", 0, bad))


def check_numeric(path: str, first_line: int, chunk: bytes) -> None:
    """A character outside ASCII or an underscore fails at its line (a chunk from :func:`chunks`)."""
    if chunk.isascii() and b"_" not in chunk:
        return
    for number, line in enumerate(chunk.decode("utf-8").split("\n"), start=first_line):
        odd = _NOT_NUMERIC.search(line)
        if odd:
            raise KinectError(f"{odd.group()!r} is not part of a number", path=path, line=number)


def parse(path: str, first_line: int, chunk: bytes, n_lines: int, columns: int, *,
          sep: str | None,
          exact: Callable[[Lines], np.ndarray], fast: bool = True,
          prepare: Callable[[bytes], bytes | None] | None = None
          ) -> tuple[np.ndarray, int | np.ndarray]:
    """The ``(rows, columns)`` float64 values of a checked chunk, and the line of each row.

    The line is an int when the rows are consecutive lines from it, else an
    array.  ``n_lines`` is the chunk's count of lines.  ``exact(lines)`` is the format's line-by-line parser: it raises
    the located KinectError for a bad line, or returns the values.
    ``prepare`` turns the chunk into what numpy reads (None: use the exact
    parser); ``fast=False`` always uses the exact parser.
    """
    values = _fast(chunk, columns, sep, prepare) if fast else None
    if values is not None:
        if len(values) == n_lines:
            return values, first_line
        lines = Lines.of_chunk(path, first_line, chunk)
        if len(lines) == len(values):
            return values, lines.numbers
    else:
        lines = Lines.of_chunk(path, first_line, chunk)
    values = exact(lines)
    return values, lines.numbers


def _fast(chunk: bytes, columns: int, sep: str | None,
          prepare: Callable[[bytes], bytes | None] | None) -> np.ndarray | None:
    """Values parsed by numpy, or None when the exact parser must decide."""
    text = chunk.replace(b"\r\n", b"\n") if b"\r" in chunk else chunk
    if prepare is not None:
        text = prepare(text)
        if text is None:
            return None
    if text.translate(None, _PLAIN + (_BLANKS if sep is None else sep.encode("ascii"))):
        return None
    if not text.strip():
        return np.empty((0, columns))
    try:
        values = np.loadtxt(io.BytesIO(text), dtype=np.float64, delimiter=sep, comments=None,
                            ndmin=2, encoding=None)
    except ValueError:
        return None
    if values.shape[1] != columns or not np.isfinite(values).all():
        return None
    return values

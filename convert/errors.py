"""Errors users can act on: each names the file and the place in it.

Every layer has one exception type derived from :class:`DancecapError`
(``ConvertError`` here, ``KinectError`` in ``kinect``).  The CLI prints
``str(error)`` as one line and exits 2; the app shows it in a dialog.
Non-fatal findings (warnings passed to a ``report`` callable) use the same
one-line form, :func:`located`.
"""

from __future__ import annotations

import os


class DancecapError(Exception):
    """An error in user input, located in a file.

    ``str()`` gives one line: ``take.ktake: offset 4096: checksum mismatch``
    or, for text formats, ``walk.bvh:12: expected OFFSET``.
    """

    def __init__(self, message: str, *, path: str | os.PathLike | None = None,
                 line: int | None = None, where: str | None = None):
        self.message = message
        self.path = None if path is None else os.fspath(path)
        self.line = line
        self.where = where
        super().__init__(self._format())

    def _format(self) -> str:
        return located(self.message, path=self.path, line=self.line, where=self.where)


def located(message: str, *, path: str | os.PathLike | None = None, line: int | None = None,
            where: str | None = None) -> str:
    """One line naming the file and the place, as errors and warnings print:
    ``walk.bvh:345: the file ends after 120 of 200 frames``."""
    head = "" if path is None else os.fspath(path)
    if line is not None:
        head = f"{head}:{line}" if head else f"line {line}"
    return ": ".join(p for p in (head, where, message) if p)


class ConvertError(DancecapError):
    """Bad motion data or a malformed BVH file."""


class OutputExists(ConvertError):
    """A file that would be written exists and replacing it was not asked for.

    The message names no command-line flag: the CLI adds its own hint and the
    app asks the user what to do.
    """

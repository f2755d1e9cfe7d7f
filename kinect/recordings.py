"""Open any recording dancecap reads: a take, a BVH file or a public dataset file.

The format is sniffed from the content, never from the file name; ``fmt``
overrides the guess.  Every reader returns a :class:`convert.motion.Motion`.

What a reader finds and mends without refusing the file (a take's torn tail
dropped, repeated dataset frames kept, a cut-off BVH file's complete frames
kept, a BVH file's units inferred) is passed to ``report``, one line each
naming the file, as Blender's importers do with ``report``: the CLI prints the
lines, the app shows them.
"""

from __future__ import annotations

import os
from dataclasses import replace
from pathlib import Path

from convert.bvh import BVH_UNITS, Report, bvh_to_motion, guess_bvh_units, read_bvh
from convert.errors import located
from convert.motion import Motion
from kinect import datasets
from kinect.errors import KinectError
from kinect.take import MAGIC as TAKE_MAGIC, open_take

FORMATS: dict[str, str] = {
    "ktake": "dancecap take file (.ktake)",
    "bvh": "Biovision hierarchy motion file",
    **datasets.FORMATS,
}


def sniff(path: str | os.PathLike) -> str | None:
    """The format name of the file at ``path``, or None when nothing matches."""
    try:
        with open(path, "rb") as f:
            head = f.read(4096)
    except OSError as exc:
        raise KinectError(exc.strerror or str(exc), path=path) from None
    if head.startswith(TAKE_MAGIC):
        return "ktake"
    if head.lstrip(b"\xef\xbb\xbf \t\r\n").upper().startswith(b"HIERARCHY"):
        return "bvh"
    return datasets.sniff_format(path)


def open_recording(path: str | os.PathLike, *, fmt: str | None = None,
                   fps_in: float | None = None, report: Report | None = None,
                   strict: bool = True, bvh_units: str | None = None) -> Motion:
    """Read ``path`` as a Motion; raises a DancecapError naming the file and the place.

    ``fps_in`` gives the frame rate of dataset files without timing (30 by
    default); takes and BVH files carry their own timing.  ``report`` gets
    each non-fatal finding as one line (module docstring).  ``strict=False``
    loads the complete frames of a BVH file cut off in its motion block
    instead of refusing it.  ``bvh_units`` (a key of
    :data:`convert.bvh.BVH_UNITS`) gives a BVH file's length unit; by default
    it is inferred (:func:`convert.bvh.guess_bvh_units`) and reported.  A BVH
    motion's ``meta["bvh_units"]`` names the unit it was read in.
    """
    path = Path(path)
    if not path.is_file():
        raise KinectError("no such file" if not path.exists() else "not a file", path=path)
    if fmt is not None and fmt not in FORMATS:
        raise KinectError(f"unknown format {fmt!r} (known: {', '.join(FORMATS)})", path=path)
    if bvh_units is not None and bvh_units not in BVH_UNITS:
        raise KinectError(f"unknown BVH units {bvh_units!r} (known: {', '.join(BVH_UNITS)})",
                          path=path)
    fmt = fmt or sniff(path)
    if fmt is None:
        raise KinectError("not a recording dancecap can read (known formats: "
                          f"{', '.join(FORMATS)})", path=path)
    tell = report or (lambda line: None)
    if fmt == "ktake":
        take = open_take(path)
        if take.dropped_bytes:
            tell(located(f"{take.dropped_bytes} incomplete bytes at the end were dropped (a cut-off "
                         "recording; every complete frame was kept)", path=path))
        return take.motion
    if fmt == "bvh":
        bvh = read_bvh(path, strict=strict, report=report)
        if bvh_units is None:
            guess = guess_bvh_units(bvh)
            bvh_units = guess.name
            tell(located(guess.finding(), path=path))
        motion = bvh_to_motion(bvh, scale=BVH_UNITS[bvh_units])
        return replace(motion, meta={**motion.meta, "bvh_units": bvh_units})
    motion = datasets.read_dataset(path, fmt=fmt, fps_in=fps_in)
    repeated = motion.meta.get("duplicate_frames", 0)
    if repeated:
        tell(located(f"{repeated} frame{'s' if repeated > 1 else ''} repeat the frame index of the "
                     "line before: kept as extra frames at the same time", path=path))
    return motion

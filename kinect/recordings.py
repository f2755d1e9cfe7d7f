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

from convert import limits
from convert.bvh import BVH_UNITS, Report, bvh_to_motion, guess_bvh_units, read_bvh
from convert.errors import ConvertError, located
from convert.fileio import open_input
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
        with open_input(path) as f:
            head = f.read(4096)
    except ConvertError as exc:
        raise KinectError(exc.message, path=path) from None
    except OSError as exc:
        raise KinectError(f"cannot read: {exc.strerror or exc}", path=path) from None
    if head.startswith(TAKE_MAGIC):
        return "ktake"
    if head.lstrip(b"\xef\xbb\xbf \t\r\n").upper().startswith(b"HIERARCHY"):
        return "bvh"
    return datasets.sniff_format(path)


def open_recording(path: str | os.PathLike, *, fmt: str | None = None,
                   fps_in: float | None = None, report: Report | None = None,
                   strict: bool = True, bvh_units: str | None = None,
                   skip_damaged: bool = False) -> Motion:
    """Read ``path`` as a Motion; raises a DancecapError naming the file and the place.

    ``fps_in`` gives the frame rate of dataset files without timing (30 by
    default); takes and BVH files carry their own timing.  ``report`` gets
    each non-fatal finding as one line (module docstring).  ``strict=False``
    loads the complete frames of a BVH file cut off in its motion block
    instead of refusing it.  ``bvh_units`` (a key of
    :data:`convert.bvh.BVH_UNITS`) gives a BVH file's length unit; by default
    it is inferred (:func:`convert.bvh.guess_bvh_units`) and reported.  A BVH
    motion's ``meta["bvh_units"]`` names the unit it was read in.

    A take with frames whose checksum fails is refused (KinectError naming
    the first damaged frame and its offset); ``skip_damaged=True`` leaves
    those frames out instead, reports how many and where, and notes the
    count in ``meta["damaged_frames_skipped"]``: a copy of the motion has a
    gap in their place, never the damaged values.  Gaps in a recording's
    clock (:mod:`convert.limits`) are reported.
    """
    path = Path(path)
    try:
        # Only a regular file is read (a FIFO could block, a device never end).
        open_input(path).close()
    except ConvertError as exc:
        raise KinectError(exc.message, path=path) from None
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
        take = open_take(path, damaged="skip" if skip_damaged else "refuse")
        if take.dropped_bytes:
            tell(located(f"{take.dropped_bytes} incomplete bytes at the end were dropped (a cut-off "
                         "recording; every complete frame was kept)", path=path))
        motion = take.motion
        skipped = take.skipped_frames
        if skipped.size:
            first = int(skipped[0])
            tell(located(f"{len(skipped)} damaged frame{'s' if len(skipped) > 1 else ''} "
                         f"(checksum mismatch) left out, the first frame {first} at offset "
                         f"{take.data_offset + first * take.record_size}: a gap in their place",
                         path=path))
            motion = replace(motion, meta={**motion.meta,
                                           "damaged_frames_skipped": len(skipped)})
        _report_gaps(motion, path, tell)
        return motion
    if fmt == "bvh":
        bvh = read_bvh(path, strict=strict, report=report)
        if bvh_units is None:
            guess = guess_bvh_units(bvh)
            bvh_units = guess.name
            tell(located(guess.finding(), path=path))
        motion = bvh_to_motion(bvh, scale=BVH_UNITS[bvh_units])
        return replace(motion, meta={**motion.meta, "bvh_units": bvh_units})
    motion = datasets.read_dataset(path, fmt=fmt, fps_in=fps_in)
    _report_gaps(motion, path, tell)
    repeated = motion.meta.get("duplicate_frames", 0)
    if repeated:
        tell(located(f"{repeated} frame{'s' if repeated > 1 else ''} repeat the frame index of the "
                     "line before: kept as extra frames at the same time", path=path))
    return motion


def _report_gaps(motion: Motion, path, tell) -> None:
    gaps = limits.clock_gaps(motion.times_s)
    if gaps.size:
        tell(located(limits.gaps_finding(motion.times_s, gaps), path=path))

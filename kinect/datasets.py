"""Readers for public Kinect skeleton datasets, giving :class:`convert.motion.Motion`.

Each reader turns one recording into a one-body motion (bodies axis of size 1,
body id 1 in frames that hold any joint, 0 in frames that hold none).  A
joint stored as (0, 0, 0), or flagged as unseen by the format, becomes NaN with
state ``NOT_TRACKED``.  Formats without per-joint states give ``TRACKED`` for
every other joint.

Timing: ``times_s`` starts at 0 for the first frame of the file; the raw
first timestamp or frame index is kept (``meta["first_timestamp"]``,
``frame_values["frame_index"]``).  Timestamps become seconds and their gaps
stay gaps; ``fps_in`` then sets only ``fps_nominal``.  A file without timing is
taken as 30 fps, or ``fps_in``.  ``meta["timing"]`` says which applies:
``"timestamps"`` or ``"assumed 30 fps"``.

Formats (``FORMATS``) and what the reader does beyond the column layout:

- ``utkinect``: frame index + 20 joints.  Times are ``(index - first index) /
  fps``.  An index repeated on consecutive lines (the dataset has 8-19 such
  rows per file, with slightly different coordinates) is kept as a second
  frame at the same time, so times never decrease; ``meta["duplicate_frames"]``
  counts them.  A decreasing index is an error.
- ``msrc12``: microsecond timestamp + 20 joints (x, y, z, w); w == 0 marks a
  frame without skeleton (the leading frames of every take).
- ``msr_action3d``: 20 lines ``x y z c`` per frame in MSR's own joint order,
  reordered to Kinect SDK v1 order.  c > 0 gives ``TRACKED``, otherwise
  ``INFERRED``; (0, 0, 0) gives ``NOT_TRACKED`` whatever c says.
- ``precog``: a header naming the 20 SDK v1 joints (columns are mapped by
  name), then ``x y z;`` per joint and an action id, kept as
  ``frame_values["action_id"]``.
- ``keraal``: Kinect v2, 25 joints of position + absolute quaternion stored
  (w, x, y, z) despite the dataset's documentation; converted to dancecap's
  (x, y, z, w) in ``orientations_abs``.  A zero quaternion means "none" (NaN);
  a file without any orientation gets ``orientations_abs=None``.
- ``keraal_vicon``: 17 Vicon rigid bodies, millimetres, Z up, quaternion
  (x, y, z, w) as documented.  The order was checked on the shared takes:
  read as (x, y, z, w), the direction from a rigid body to its child, seen in
  the body's own frame, stays fixed while the limb moves (resultant length
  0.91-0.999 for the forearms and hands, whose world direction varies to
  0.40-0.72); read as (w, x, y, z) it drifts (0.53-0.85).  Positions become
  metres in a Y-up frame; positions and orientations are turned by
  :data:`convert.rotations.R_ZUP_TO_YUP` (the Vicon world is not the Kinect's).
- ``labanotation``: 100 ns timestamp + 25 joints (X, Y, Z, state) for Kinect v2,
  comma separated with a trailing comma; state 0 becomes NaN.

Errors are :class:`KinectError` located as ``path:line: what is wrong``.

Untrusted values (:mod:`convert.limits`, the rules every reader applies): a
number is ASCII digits as written by the datasets' tools (``1_000`` and
full-width digits are not numbers here); ``inf``, ``nan`` and a number that
does not fit (``1e308`` as a coordinate) are errors at their line, as is a
position beyond 20 m from the sensor or a tracking state outside 0..2.
Clock: a frame index or timestamp jumping more than an hour is an error at
its line; a jump of over 1000 frame times is kept as a gap (reported by
:func:`kinect.recordings.open_recording`).  A UTF-8 byte order mark is
accepted.  Only regular files are read (:func:`convert.fileio.open_input`).

Reading is in chunks of whole lines (:mod:`kinect.textrows`): each chunk is
parsed (by numpy where its text is plain numbers, else line by line), made
into frames and checked, so a reading needs the motion's memory and one
chunk's, and an error names the line wherever it is.
"""

from __future__ import annotations

import functools
import os
import re
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from convert import limits
from convert.errors import ConvertError
from convert.fileio import open_input
from convert.motion import INFERRED, NOT_TRACKED, TRACKED, Motion
from convert.rotations import (R_ZUP_TO_YUP, matrix_to_quat, quat_multiply, quat_valid,
                               quat_wxyz_to_xyzw)
from convert.skeleton import KINECT_V1, KINECT_V2, JointSet
from kinect import textrows
from kinect.errors import KinectError

FORMATS: dict[str, str] = {
    "utkinect": "UTKinect-Action3D: frame index + 20 Kinect v1 joints (x y z) per line",
    "msrc12": "MSRC-12: microsecond timestamp + 20 Kinect v1 joints (x y z w) per line",
    "msr_action3d": "MSR Action3D skeleton3D: 20 lines 'x y z confidence' per frame, MSR order",
    "precog": "PRECOG 2016 CSV: Kinect v1 joint-name header, then 'x y z;' per joint + action id",
    "keraal": "KERAAL Kinect v2: 25 joints (x y z + quaternion w x y z) per line",
    "keraal_vicon": "KERAAL Vicon: 17 rigid bodies (x y z mm, Z up + quaternion x y z w) per line",
    "labanotation": "Labanotation Suite Kinect v2 CSV: 100 ns timestamp + 25 joints (x,y,z,state)",
}

_SENSORS = {"utkinect": "kinect_v1", "msrc12": "kinect_v1", "msr_action3d": "kinect_v1",
            "precog": "kinect_v1", "keraal": "kinect_v2", "keraal_vicon": "vicon",
            "labanotation": "kinect_v2"}

# Whom each dataset credits, as its publishers ask to be cited (see ../shared/data's
# READMEs); a take recorded from a dataset file keeps it (meta["credits"]).
CREDITS = {
    "utkinect": "UTKinect-Action3D, UT Austin: Xia, Chen & Aggarwal, \"View invariant human action "
                "recognition using histograms of 3D joints\", CVPR Workshops 2012",
    "msrc12": "MSRC-12, Microsoft Research Cambridge: Fothergill, Mentis, Kohli & Nowozin, "
              "\"Instructing people for training gestural interactive systems\", CHI 2012",
    "msr_action3d": "MSR Action3D, Microsoft Research: Li, Zhang & Liu, \"Action recognition based "
                    "on a bag of 3D points\", CVPR Workshops 2010",
    "precog": "PRECOG Dataset 2016, David Jardim (MIT License)",
    "keraal": "KERAAL: Nguyen et al., \"A Medical Low-Back Pain Physical Rehabilitation Database "
              "for Human Body Movement Analysis\", IJCNN 2024 (BSD 2-Clause)",
    "keraal_vicon": "KERAAL: Nguyen et al., \"A Medical Low-Back Pain Physical Rehabilitation "
                    "Database for Human Body Movement Analysis\", IJCNN 2024 (BSD 2-Clause)",
    "labanotation": "Microsoft Labanotation Suite, Microsoft Corporation (MIT License)",
}

DEFAULT_FPS = 30.0

# Whitespace-separated formats told apart by the count of numbers on a line.
_BY_COUNT = {61: "utkinect", 81: "msrc12", 4: "msr_action3d", 175: "keraal", 119: "keraal_vicon"}
_LABANOTATION_FIELDS = 1 + 25 * 4
_INTEGER = re.compile(r"[+-]?\d+")
_SNIFF_BYTES = 16384

# MSR Action3D joint (1-based) for each Kinect SDK v1 joint, from the dataset's body model.
_MSR_FOR_SDK = np.array([7, 4, 3, 20, 1, 8, 10, 12, 2, 9, 11, 13, 5, 14, 16, 18, 6, 15, 17, 19]) - 1

# KERAAL Vicon rigid bodies in file order, with the parent each hangs from.
_VICON_TARGETS = [
    ("RightForearm", "RightArm"), ("LeftForearm", "LeftArm"),
    ("RightArm", "RightShoulder"), ("LeftArm", "LeftShoulder"),
    ("Chest", "Hips"), ("RightThigh", "Hips"), ("LeftThigh", "Hips"),
    ("RightShoulder", "Chest"), ("LeftShoulder", "Chest"),
    ("RightHand", "RightForearm"), ("LeftHand", "LeftForearm"),
    ("RightFoot", "RightTibia"), ("LeftFoot", "LeftTibia"),
    ("Hips", None), ("Head", "Chest"),
    ("RightTibia", "RightThigh"), ("LeftTibia", "LeftThigh"),
]
_VICON_NAMES = [name for name, _ in _VICON_TARGETS]
_Q_ZUP_TO_YUP = matrix_to_quat(R_ZUP_TO_YUP)
KERAAL_VICON = JointSet.custom(
    "keraal_vicon", _VICON_NAMES,
    [-1 if parent is None else _VICON_NAMES.index(parent) for _, parent in _VICON_TARGETS])


# ---------------------------------------------------------------- sniffing

def sniff_format(path: str | os.PathLike) -> str | None:
    """The :data:`FORMATS` name matching the file's first non-blank line, or None.

    Reads only the first 16 KB; the file name plays no part.  Judging by one
    line lets a reader report a later malformed line by its number.
    """
    try:
        with open_input(path) as f:
            head = f.read(_SNIFF_BYTES)
    except ConvertError as exc:
        raise KinectError(exc.message, path=path) from None
    except OSError as exc:
        raise KinectError(f"cannot read: {exc.strerror}", path=path) from None
    if b"\0" in head:
        return None
    lines = head.decode("utf-8-sig", errors="replace").split("\n")
    if len(head) == _SNIFF_BYTES:
        lines = lines[:-1]  # probably cut short
    first = next((s for s in (line.strip() for line in lines) if s), None)
    return None if first is None else _sniff_line(first)


def _sniff_line(line: str) -> str | None:
    """The format whose first line this is (stripped, not blank), or None."""
    if _precog_header_problem(line) is None:
        return "precog"
    if "," in line:
        fields = line.split(",")
        if fields[-1] == "":
            fields.pop()
        ok = len(fields) == _LABANOTATION_FIELDS and _all_numbers(fields)
        return "labanotation" if ok else None
    tokens = line.split()
    fmt = _BY_COUNT.get(len(tokens))
    if fmt is None or not _all_numbers(tokens):
        return None
    if fmt in ("utkinect", "msrc12") and not _INTEGER.fullmatch(tokens[0]):
        return None
    return fmt


def _all_numbers(tokens: list[str]) -> bool:
    try:
        np.array(tokens).astype(np.float64)
    except ValueError:
        return False
    return True


# ---------------------------------------------------------------- reading

@dataclass
class _Frames:
    """What a format makes of a chunk of rows: float64 as read, one entry per frame."""

    positions: np.ndarray                       # (frames, joints, 3) metres
    unseen: np.ndarray | None = None            # (frames, joints): flagged as not seen
    states: np.ndarray | None = None            # (frames, joints); default TRACKED
    orientations: np.ndarray | None = None      # (frames, joints, 4) xyzw, NaN for none
    clock: np.ndarray | None = None             # (frames,) the frame index or timestamp
    values: dict[str, np.ndarray] = field(default_factory=dict)  # frame_values


@dataclass(frozen=True)
class _Format:
    """How a format's rows are read (:mod:`kinect.textrows`) and made into frames."""

    joint_set: JointSet
    columns: int
    frames: Callable                            # (place, (rows, columns) values) -> _Frames
    sep: str | None = None
    what: str = "numbers"
    rows_per_frame: int = 1
    joint_row: np.ndarray | None = None         # a joint's row within its frame
    clock: tuple[str, float | None] | None = None  # (what, seconds per tick; None: frames)
    prepare: Callable | None = None             # chunk -> what numpy parses (textrows.parse)
    exact: Callable | None = None               # Lines -> values, the line-by-line parser

    def exact_rows(self, lines: textrows.Lines) -> np.ndarray:
        """The line-by-line parser of the format (the default: ``columns`` numbers a line)."""
        if self.exact is not None:
            return self.exact(lines)
        return _number_rows(lines, self.columns, sep=self.sep, what=self.what)

    def row(self, frame: int, joint: int) -> int:
        """The row, within its chunk, holding ``joint`` of ``frame``."""
        within = 0 if self.joint_row is None else int(self.joint_row[joint])
        return self.rows_per_frame * int(frame) + within


@dataclass
class _Part:
    """A chunk's frames as the motion keeps them."""

    positions_m: np.ndarray
    states: np.ndarray
    seen: np.ndarray
    orientations: np.ndarray | None
    clock: np.ndarray | None
    values: dict[str, np.ndarray]


def read_dataset(path: str | os.PathLike, *, fmt: str | None = None,
                 fps_in: float | None = None, fast: bool = True) -> Motion:
    """Read a dataset recording as a one-body :class:`Motion`.

    ``fmt`` is a :data:`FORMATS` name; by default it is sniffed from the
    content.  ``fps_in`` is the frame rate of a file without timing (default
    30); for a file with timestamps it sets only ``fps_nominal``.
    Raises :class:`KinectError` (``path:line: message``) for anything malformed.

    The file is read in chunks (:mod:`kinect.textrows`): the memory needed is
    the motion's and a few MB.  ``fast=False`` parses every line with the
    exact parser (the same result, slower: for tests).
    """
    if fmt is not None and fmt not in FORMATS:
        raise KinectError(f"unknown format {fmt!r} (known: {', '.join(FORMATS)})", path=path)
    if fps_in is not None and limits.fps_problem(fps_in):
        raise KinectError(f"fps_in: {limits.fps_problem(fps_in)}", path=path)
    fps = DEFAULT_FPS if fps_in is None else float(fps_in)
    name = os.fspath(path)
    index = textrows.RowIndex(name)
    spec: _Format | None = None
    header_line = 0
    parts: list[_Part] = []
    waiting = None  # (first row, values): made into frames once the next chunk is read
    for first_line, chunk, n_lines in textrows.chunks(path):
        if spec is None:
            first = _first_text_line(first_line, chunk)
            if first is None:
                continue
            header_line, text, end = first
            if fmt is None:
                fmt = _sniff_line(text)
                if fmt is None:
                    raise KinectError("not a recognised recording (known formats: "
                                      f"{', '.join(FORMATS)})", path=name, line=header_line)
            textrows.check_numeric(name, first_line, chunk)
            if fmt == "precog":
                spec = _precog_format(name, header_line, text)
                n_lines -= header_line + 1 - first_line
                first_line, chunk = header_line + 1, chunk[end:]
            else:
                spec = _SPECS[fmt]
        else:
            textrows.check_numeric(name, first_line, chunk)
        values, lines = textrows.parse(name, first_line, chunk, n_lines, spec.columns,
                                       sep=spec.sep, exact=spec.exact_rows, fast=fast,
                                       prepare=spec.prepare)
        start = index.rows
        index.add(len(values), lines)
        if waiting is not None:
            values = np.concatenate([waiting[1], values])
            start = waiting[0]
            # A frame cut by the chunk's end waits for its other rows.
            whole = len(waiting[1]) - len(waiting[1]) % spec.rows_per_frame
            if whole:
                parts.append(_part(spec, index.at(start), values[:whole], parts))
                start, values = start + whole, values[whole:]
        waiting = (start, values)
    if spec is None:
        raise KinectError("empty file: no data lines", path=name, line=1)
    if not index.rows:
        raise KinectError("no data lines after the header", path=name, line=header_line)
    rows = len(waiting[1])
    if rows % spec.rows_per_frame:
        index.fail(index.rows - 1,
                   f"truncated frame: {index.rows % spec.rows_per_frame} of its "
                   f"{spec.rows_per_frame} joint lines (the file has {index.rows} lines, not a "
                   f"multiple of {spec.rows_per_frame})")
    if rows:
        parts.append(_part(spec, index.at(waiting[0]), waiting[1], parts))
    return _motion(name, fmt, spec, index, parts, fps)


def _first_text_line(first_line: int, chunk: bytes) -> tuple[int, str, int] | None:
    """(line number, stripped text, offset past its end) of the chunk's first non-blank line."""
    start = 0
    number = first_line
    while start < len(chunk):
        end = chunk.index(b"\n", start) + 1
        text = chunk[start:end].decode("utf-8").strip()
        if text:
            return number, text, end
        start, number = end, number + 1
    return None


def _number_rows(lines: textrows.Lines, n: int, *, sep: str | None = None,
                 what: str = "numbers") -> np.ndarray:
    """(rows, n) float64 from lines holding ``n`` numbers split on ``sep`` (the exact parser)."""
    rows = [text.split(sep) for text in lines.texts]
    bad = _first_bad_count(rows, n)
    if bad is not None:
        lines.fail(bad, f"expected {n} {what}, got {len(rows[bad])}")
    return _floats(lines, np.array(rows).reshape(len(rows), n))


def _first_bad_count(rows: list[list[str]], n: int) -> int | None:
    counts = np.fromiter(map(len, rows), dtype=np.int64, count=len(rows))
    bad = np.flatnonzero(counts != n)
    return int(bad[0]) if bad.size else None


def _floats(lines: textrows.Lines, tokens: np.ndarray) -> np.ndarray:
    """Convert a (rows, cols) string array; a bad token fails at its line."""
    try:
        values = tokens.astype(np.float64)
    except ValueError:
        # Slow path, only to name the first bad token.
        values = np.empty(tokens.shape)
        for (row, col), token in np.ndenumerate(tokens):
            try:
                values[row, col] = float(token)
            except ValueError:
                lines.fail(row, f"value {col + 1}: {token.strip()!r} is not a number")
    bad = np.argwhere(~np.isfinite(values))
    if bad.size:
        row, col = bad[0]
        lines.fail(row, f"value {col + 1}: {tokens[row, col].strip()!r} is not a finite number")
    return values


def _integers(place, values: np.ndarray, what: str) -> np.ndarray:
    """Check a per-line value (frames,) holds integers."""
    bad = np.flatnonzero(values != np.round(values))
    if bad.size:
        place.fail(bad[0], f"{what} {values[bad[0]]:g} is not an integer")
    return values


def _counter(place, values: np.ndarray, what: str, previous: float | None) -> np.ndarray:
    """Check a per-line frame index or timestamp (frames,): integers that never decrease.

    ``previous`` is the value on the row before ``values`` (the last chunk's), or None.
    """
    _integers(place, values, what)
    before = values if previous is None else np.concatenate([[previous], values])
    back = np.flatnonzero(np.diff(before) < 0)
    if back.size:
        i = back[0] + (1 if previous is None else 0)
        last = values[i - 1] if i else previous
        place.fail(i, f"{what} {values[i]:.0f} is lower than the previous one ({last:.0f})")
    return values


def _assumed(fps: float) -> str:
    return f"assumed {fps:g} fps"


def _part(spec: _Format, place: textrows.RowPlace, values: np.ndarray,
          parts: list[_Part]) -> _Part:
    """A chunk's rows as frames, checked: the clock, then the joints against convert.limits.

    Joints at (0, 0, 0) or flagged unseen become NaN / NOT_TRACKED.
    """
    frames = spec.frames(place, values)
    if frames.clock is not None:
        previous = next((float(p.clock[-1]) for p in reversed(parts) if len(p.clock)), None)
        _counter(place, frames.clock, spec.clock[0], previous)
    positions = frames.positions
    missing = (positions == 0).all(axis=-1)
    if frames.unseen is not None:
        missing |= frames.unseen
    far = limits.far_position(np.where(missing[..., None], np.nan, positions))
    if far is not None:
        (frame, joint), distance = far
        place.fail(spec.row(frame, joint),
                   f"joint {spec.joint_set.names[joint]}: {limits.far_message(distance)}")
    positions_m = positions.astype(np.float32)
    positions_m[missing] = np.nan
    states = TRACKED if frames.states is None else frames.states
    orientations = frames.orientations
    return _Part(positions_m, np.where(missing, NOT_TRACKED, states).astype(np.int8),
                 ~missing.all(axis=1),
                 None if orientations is None else orientations.astype(np.float32),
                 # Copies: a column is a view that would keep the chunk's whole table alive.
                 None if frames.clock is None else frames.clock.copy(),
                 {key: column.copy() for key, column in frames.values.items()})


def _motion(name: str, fmt: str, spec: _Format, index: textrows.RowIndex, parts: list[_Part],
            fps: float) -> Motion:
    """The one-body motion of the parts, its clock checked (convert.limits)."""
    def joined(key: str):
        return np.concatenate([getattr(p, key) for p in parts])

    frame_values = {key: np.concatenate([p.values[key] for p in parts]) for key in parts[0].values}
    meta = {}
    n_frames = sum(len(p.positions_m) for p in parts)
    if spec.clock is None:
        times_s, timing = np.arange(n_frames, dtype=np.float64) / fps, _assumed(fps)
    else:
        clock = joined("clock")
        unit_s = spec.clock[1]
        if unit_s is None:  # a frame index
            times_s, timing = (clock - clock[0]) / fps, _assumed(fps)
            frame_values["frame_index"] = clock
            meta["duplicate_frames"] = int(np.count_nonzero(np.diff(clock) == 0))
        else:
            times_s, timing = (clock - clock[0]) * unit_s, "timestamps"
            meta.update(first_timestamp=int(clock[0]), timestamp_unit_s=unit_s)
    problem = limits.clock_problem(times_s)
    if problem is not None:
        index.fail(spec.row(problem[0], 0), problem[1])
    positions_m, states = joined("positions_m"), joined("states")
    orientations = None if parts[0].orientations is None else joined("orientations")
    if orientations is not None and not np.isfinite(orientations).any():
        orientations = None
    return Motion(spec.joint_set, positions_m[:, None], states[:, None], times_s,
                  joined("seen").astype(np.uint64)[:, None], fps_nominal=fps,
                  orientations_abs=None if orientations is None else orientations[:, None],
                  frame_values=frame_values,
                  meta={"format": fmt, "source": name, "sensor": _SENSORS[fmt],
                        "timing": timing, "dataset": FORMATS[fmt].split(":")[0],
                        "credits": CREDITS[fmt], **meta})


def _utkinect_frames(place, values: np.ndarray) -> _Frames:
    return _Frames(values[:, 1:].reshape(-1, 20, 3), clock=values[:, 0])


def _msrc12_frames(place, values: np.ndarray) -> _Frames:
    joints = values[:, 1:].reshape(-1, 20, 4)
    return _Frames(joints[..., :3], unseen=joints[..., 3] == 0, clock=values[:, 0])


def _msr_action3d_frames(place, values: np.ndarray) -> _Frames:
    joints = values.reshape(-1, 20, 4)[:, _MSR_FOR_SDK]
    return _Frames(joints[..., :3], states=np.where(joints[..., 3] > 0, TRACKED, INFERRED))


def _precog_header_problem(header: str) -> str | None:
    """What is wrong with a PRECOG header line, or None if it names the 20 joints."""
    names = [name.strip() for name in header.split(";")]
    while names and not names[-1]:
        names.pop()  # an empty name for the action id column
    unknown = [name for name in names if name not in KINECT_V1.names]
    if unknown:
        return f"header: {unknown[0]!r} is not a Kinect v1 joint name"
    if len(set(names)) != len(names) or len(names) != len(KINECT_V1):
        return f"header must name each of the {len(KINECT_V1)} Kinect v1 joints once"
    return None


def _precog_field_problem(text: str, names: list[str]) -> str:
    """Why a PRECOG data line does not split into 20 'x y z' fields and an action id."""
    fields = text.split(";")
    if len(fields) != len(names) + 1:
        return f"expected {len(names) + 1} fields separated by ';', got {len(fields)}"
    for k, field_text in enumerate(fields[:-1]):
        if len(field_text.split()) != 3:
            return f"field {k + 1} ({names[k]}): expected 'x y z', got {field_text.strip()!r}"
    return f"action id: expected one integer, got {fields[-1].strip()!r}"


def _precog_format(name: str, line: int, header: str) -> _Format:
    """PRECOG's reading, its columns in the order the file's header names the joints."""
    problem = _precog_header_problem(header)
    if problem:
        raise KinectError(problem, path=name, line=line)
    names = [joint.strip() for joint in header.split(";")][:len(KINECT_V1)]
    columns = np.array([KINECT_V1.index(joint) for joint in names])

    def frames(place, values: np.ndarray) -> _Frames:
        positions = np.empty((len(values), len(KINECT_V1), 3))
        positions[:, columns] = values[:, :-1].reshape(len(values), -1, 3)
        action_id = _integers(place, values[:, -1], "action id")
        return _Frames(positions, values={"action_id": action_id})

    return _Format(KINECT_V1, 3 * len(names) + 1, frames, prepare=_precog_plain,
                   exact=functools.partial(_precog_rows, names=names))


def _precog_rows(lines: textrows.Lines, names: list[str]) -> np.ndarray:
    """The exact parser: 20 'x y z' fields separated by ';' and an action id per line."""
    # With ';' kept as a token, a line is 20 x 'x y z ;' + id: one array check
    # then confirms every field holds exactly three numbers.
    rows = [text.replace(";", " ; ").split() for text in lines.texts]
    width = 4 * len(names) + 1
    bad = _first_bad_count(rows, width)
    if bad is None:
        tokens = np.array(rows).reshape(len(rows), width)
        misplaced = np.flatnonzero((tokens[:, 3:width - 1:4] != ";").any(axis=1))
        bad = int(misplaced[0]) if misplaced.size else None
    if bad is not None:
        lines.fail(bad, _precog_field_problem(lines.texts[bad], names))
    return _floats(lines, np.delete(tokens, np.arange(3, width - 1, 4), axis=1))


def _precog_plain(chunk: bytes) -> bytes | None:
    """The chunk with ';' as a blank if every line is 20 fields of 3 tokens and an id, else None.

    Checked on the bytes at once: a token starts where a character other
    than a blank, ';' or newline follows one that is; each field (ended by
    ';' or a newline) must hold 3 tokens, the id field 1, a blank line none.
    """
    if not chunk:
        return chunk
    b = np.frombuffer(chunk, dtype=np.uint8)
    semicolon, newline = b == ord(";"), b == ord("\n")
    ends = semicolon | newline
    token = ~(ends | (b == ord(" ")) | (b == ord("\t")) | (b == ord("\r")))
    starts = token.copy()
    starts[1:] &= ~token[:-1]
    field_of = np.cumsum(ends, dtype=np.int32 if len(chunk) < 2**31 else np.int64)
    n_fields = int(field_of[-1])
    tokens = np.bincount(field_of[starts], minlength=n_fields + 1)[:n_fields]
    by_semicolon = semicolon[ends]
    line_of_field = np.cumsum(newline[ends]) - newline[ends]
    semicolons = np.bincount(line_of_field[by_semicolon], minlength=int(newline.sum()))
    fields = len(KINECT_V1)
    if not np.isin(semicolons, (0, fields)).all() or (tokens[by_semicolon] != 3).any():
        return None
    last = tokens[~by_semicolon]
    if (last != np.where(semicolons == fields, 1, 0)).any():
        return None
    return chunk.replace(b";", b" ")


def _unit_or_none(place, Q: np.ndarray) -> np.ndarray:
    """(frames, joints, 4) quaternions with the all-zero ones ('none') set to NaN.

    Any other quaternion must be of unit norm; one that is not fails at its line.
    """
    none = (Q == 0).all(axis=-1)
    with np.errstate(all="ignore"):  # 1e308 squared: the norm is inf, and an error below
        bad = np.argwhere(~none & ~quat_valid(Q))
    if bad.size:
        row, joint = bad[0]
        with np.errstate(all="ignore"):
            norm = np.linalg.norm(Q[row, joint])
        place.fail(row, f"joint {joint + 1}: quaternion norm {norm:.4g} is not 1")
    return np.where(none[..., None], np.nan, Q)


def _keraal_frames(place, values: np.ndarray) -> _Frames:
    joints = values.reshape(-1, 25, 7)
    Q = _unit_or_none(place, quat_wxyz_to_xyzw(joints[..., 3:]))
    return _Frames(joints[..., :3], orientations=Q)


def _keraal_vicon_frames(place, values: np.ndarray) -> _Frames:
    targets = values.reshape(-1, 17, 7)
    Q_zup = _unit_or_none(place, targets[..., 3:])
    # Turn each body's world rotation into the Y-up world: R_yup = M @ R_zup, as the
    # quaternion product q_M q_zup (of the unit quaternion: the norm is within 1e-3 of 1).
    with np.errstate(invalid="ignore"):  # NaN for "none" stays NaN
        Q = quat_multiply(_Q_ZUP_TO_YUP, Q_zup / np.linalg.norm(Q_zup, axis=-1, keepdims=True))
    return _Frames(targets[..., :3] @ R_ZUP_TO_YUP.T * 1e-3, orientations=Q)


def _labanotation_frames(place, values: np.ndarray) -> _Frames:
    joints = values[:, 1:].reshape(-1, 25, 4)
    state = joints[..., 3]
    bad = np.argwhere(~np.isin(state, (NOT_TRACKED, INFERRED, TRACKED)))
    if bad.size:
        row, joint = bad[0]
        place.fail(row, f"joint {joint + 1}: tracking state {state[row, joint]:g} is not 0, 1 "
                        f"or 2")
    return _Frames(joints[..., :3], unseen=state == NOT_TRACKED, states=state,
                   clock=values[:, 0])


def _labanotation_rows(lines: textrows.Lines) -> np.ndarray:
    """The exact parser: every line ends with a comma; dropping it leaves 101 fields."""
    texts = [text[:-1] if text.endswith(",") else text for text in lines.texts]
    return _number_rows(textrows.Lines(lines.path, lines.numbers, texts), _LABANOTATION_FIELDS,
                        sep=",", what="comma-separated fields")


_SPECS = {
    "utkinect": _Format(KINECT_V1, 61, _utkinect_frames, clock=("frame index", None)),
    "msrc12": _Format(KINECT_V1, 81, _msrc12_frames, clock=("timestamp", 1e-6)),
    "msr_action3d": _Format(KINECT_V1, 4, _msr_action3d_frames, rows_per_frame=20,
                            joint_row=_MSR_FOR_SDK),
    "keraal": _Format(KINECT_V2, 175, _keraal_frames),
    "keraal_vicon": _Format(KERAAL_VICON, 119, _keraal_vicon_frames),
    "labanotation": _Format(KINECT_V2, _LABANOTATION_FIELDS, _labanotation_frames, sep=",",
                            clock=("timestamp", 1e-7),
                            prepare=lambda chunk: chunk.replace(b",\n", b"\n"),
                            exact=_labanotation_rows),
}

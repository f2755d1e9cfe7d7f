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
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from typing import NoReturn

import numpy as np

from convert import limits
from convert.errors import ConvertError
from convert.fileio import open_input, read_input
from convert.motion import INFERRED, NOT_TRACKED, TRACKED, Motion
from convert.rotations import (R_ZUP_TO_YUP, matrix_to_quat, quat_to_matrix, quat_valid,
                               quat_wxyz_to_xyzw)
from convert.skeleton import KINECT_V1, KINECT_V2, JointSet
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
_NOT_NUMERIC = re.compile(r"[^\x00-\x7f]|_")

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
KERAAL_VICON = JointSet.custom(
    "keraal_vicon", _VICON_NAMES,
    [-1 if parent is None else _VICON_NAMES.index(parent) for _, parent in _VICON_TARGETS])


@dataclass(frozen=True)
class _Lines:
    """The non-blank lines of a file, stripped, with their 1-based line numbers."""

    path: str
    numbers: np.ndarray
    texts: list[str]

    def __len__(self) -> int:
        return len(self.texts)

    def fail(self, row: int, message: str) -> NoReturn:
        raise KinectError(message, path=self.path, line=int(self.numbers[row]))

    def tail(self, start: int) -> "_Lines":
        return _Lines(self.path, self.numbers[start:], self.texts[start:])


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

def read_dataset(path: str | os.PathLike, *, fmt: str | None = None,
                 fps_in: float | None = None) -> Motion:
    """Read a dataset recording as a one-body :class:`Motion`.

    ``fmt`` is a :data:`FORMATS` name; by default it is sniffed from the
    content.  ``fps_in`` is the frame rate of a file without timing (default
    30); for a file with timestamps it sets only ``fps_nominal``.
    Raises :class:`KinectError` (``path:line: message``) for anything malformed.
    """
    if fmt is not None and fmt not in FORMATS:
        raise KinectError(f"unknown format {fmt!r} (known: {', '.join(FORMATS)})", path=path)
    if fps_in is not None and limits.fps_problem(fps_in):
        raise KinectError(f"fps_in: {limits.fps_problem(fps_in)}", path=path)
    lines = _read_lines(path)
    if fmt is None:
        fmt = _sniff_line(lines.texts[0])
        if fmt is None:
            lines.fail(0, f"not a recognised recording (known formats: {', '.join(FORMATS)})")
    # Python's float() takes '1_000' and full-width digits; no dataset writes them.
    odd = next((row for row, text in enumerate(lines.texts) if _NOT_NUMERIC.search(text)), None)
    if odd is not None:
        lines.fail(odd, f"{_NOT_NUMERIC.search(lines.texts[odd]).group()!r} is not part of a "
                        f"number")
    fps = DEFAULT_FPS if fps_in is None else float(fps_in)
    return _READERS[fmt](lines, fps)


def _read_lines(path) -> _Lines:
    try:
        data = read_input(path)
    except ConvertError as exc:
        raise KinectError(exc.message, path=path) from None
    name = os.fspath(path)
    bad = data.find(b"\0")
    if bad < 0:
        try:
            text = data.decode("utf-8-sig")
        except UnicodeDecodeError as exc:
            bad = exc.start
    if bad >= 0:
        raise KinectError("binary data, not a text recording", path=name,
                          line=data.count(b"\n", 0, bad) + 1)
    text = text.removeprefix("\ufeff")
    numbers, texts = [], []
    for number, line in enumerate(text.split("\n"), start=1):
        line = line.strip()
        if line:
            numbers.append(number)
            texts.append(line)
    if not texts:
        raise KinectError("empty file: no data lines", path=name, line=1)
    return _Lines(name, np.asarray(numbers, dtype=np.int64), texts)


def _first_bad_count(rows: list[list[str]], n: int) -> int | None:
    counts = np.fromiter(map(len, rows), dtype=np.int64, count=len(rows))
    bad = np.flatnonzero(counts != n)
    return int(bad[0]) if bad.size else None


def _number_rows(lines: _Lines, n: int, *, sep: str | None = None,
                 what: str = "numbers") -> np.ndarray:
    """(rows, n) float64 from lines holding ``n`` numbers split on ``sep``."""
    rows = [text.split(sep) for text in lines.texts]
    bad = _first_bad_count(rows, n)
    if bad is not None:
        lines.fail(bad, f"expected {n} {what}, got {len(rows[bad])}")
    return _floats(lines, np.array(rows))


def _floats(lines: _Lines, tokens: np.ndarray) -> np.ndarray:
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


def _integers(lines: _Lines, values: np.ndarray, what: str) -> np.ndarray:
    """Check a per-line value (frames,) holds integers."""
    bad = np.flatnonzero(values != np.round(values))
    if bad.size:
        lines.fail(bad[0], f"{what} {values[bad[0]]:g} is not an integer")
    return values


def _counter(lines: _Lines, values: np.ndarray, what: str) -> np.ndarray:
    """Check a per-line frame index or timestamp (frames,): integers that never decrease."""
    _integers(lines, values, what)
    back = np.flatnonzero(np.diff(values) < 0)
    if back.size:
        i = back[0] + 1
        lines.fail(i, f"{what} {values[i]:.0f} is lower than the previous one "
                      f"({values[i - 1]:.0f})")
    return values


def _assumed_times(n_frames: int, fps: float) -> tuple[np.ndarray, str]:
    """Times of a file without timing, and the ``meta["timing"]`` note saying so."""
    return np.arange(n_frames, dtype=np.float64) / fps, _assumed(fps)


def _assumed(fps: float) -> str:
    return f"assumed {fps:g} fps"


def _build(lines: _Lines, fmt: str, joint_set: JointSet, positions_m: np.ndarray,
           times_s: np.ndarray, fps: float, timing: str, *, unseen: np.ndarray | None = None,
           states: np.ndarray | None = None, orientations_abs: np.ndarray | None = None,
           frame_values: dict[str, np.ndarray] | None = None, row_of=None, **meta) -> Motion:
    """Assemble the one-body motion.

    ``positions_m`` (frames, joints, 3) metres; joints at (0, 0, 0) or marked
    in ``unseen`` (frames, joints) become NaN / NOT_TRACKED.  ``states``
    (frames, joints) defaults to TRACKED; ``orientations_abs`` is
    (frames, joints, 4) xyzw.  ``row_of(frame, joint)`` is the row of
    ``lines`` holding a joint, for a format with more than one line per frame.
    The values and the clock are checked against :mod:`convert.limits`.
    """
    missing = (positions_m == 0).all(axis=-1)
    if unseen is not None:
        missing |= unseen
    far = limits.far_position(np.where(missing[..., None], np.nan, positions_m))
    if far is not None:
        (frame, joint), distance = far
        lines.fail(frame if row_of is None else row_of(frame, joint),
                   f"joint {joint_set.names[joint]}: {limits.far_message(distance)}")
    problem = limits.clock_problem(times_s)
    if problem is not None:
        lines.fail(problem[0] if row_of is None else row_of(problem[0], 0), problem[1])
    positions_m = positions_m.astype(np.float32)
    positions_m[missing] = np.nan
    if states is None:
        states = np.full(missing.shape, TRACKED, dtype=np.int8)
    states = np.where(missing, NOT_TRACKED, states).astype(np.int8)
    body_ids = (~missing).any(axis=1).astype(np.uint64)[:, None]
    if orientations_abs is not None:
        orientations_abs = orientations_abs.astype(np.float32)[:, None]
    return Motion(joint_set, positions_m[:, None], states[:, None], times_s, body_ids,
                  fps_nominal=fps, orientations_abs=orientations_abs,
                  frame_values=frame_values or {},
                  meta={"format": fmt, "source": lines.path, "sensor": _SENSORS[fmt],
                        "timing": timing, "dataset": FORMATS[fmt].split(":")[0],
                        "credits": CREDITS[fmt], **meta})


def _read_utkinect(lines: _Lines, fps: float) -> Motion:
    values = _number_rows(lines, 61)
    index = _counter(lines, values[:, 0], "frame index")
    return _build(lines, "utkinect", KINECT_V1, values[:, 1:].reshape(-1, 20, 3),
                  (index - index[0]) / fps, fps, _assumed(fps),
                  frame_values={"frame_index": index},
                  duplicate_frames=int(np.count_nonzero(np.diff(index) == 0)))


def _read_msrc12(lines: _Lines, fps: float) -> Motion:
    values = _number_rows(lines, 81)
    stamp_us = _counter(lines, values[:, 0], "timestamp")
    joints = values[:, 1:].reshape(-1, 20, 4)
    return _build(lines, "msrc12", KINECT_V1, joints[..., :3], (stamp_us - stamp_us[0]) * 1e-6,
                  fps, "timestamps", unseen=joints[..., 3] == 0,
                  first_timestamp=int(stamp_us[0]), timestamp_unit_s=1e-6)


def _read_msr_action3d(lines: _Lines, fps: float) -> Motion:
    values = _number_rows(lines, 4)
    if len(values) % 20:
        lines.fail(len(values) - 1, f"truncated frame: {len(values) % 20} of its 20 joint lines "
                                    f"(the file has {len(values)} lines, not a multiple of 20)")
    joints = values.reshape(-1, 20, 4)[:, _MSR_FOR_SDK]
    confidence = joints[..., 3]
    times_s, timing = _assumed_times(len(joints), fps)
    return _build(lines, "msr_action3d", KINECT_V1, joints[..., :3], times_s, fps, timing,
                  states=np.where(confidence > 0, TRACKED, INFERRED),
                  row_of=lambda frame, joint: 20 * frame + int(_MSR_FOR_SDK[joint]))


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
    for k, field in enumerate(fields[:-1]):
        if len(field.split()) != 3:
            return f"field {k + 1} ({names[k]}): expected 'x y z', got {field.strip()!r}"
    return f"action id: expected one integer, got {fields[-1].strip()!r}"


def _read_precog(lines: _Lines, fps: float) -> Motion:
    problem = _precog_header_problem(lines.texts[0])
    if problem:
        lines.fail(0, problem)
    names = [name.strip() for name in lines.texts[0].split(";")][:len(KINECT_V1)]
    data = lines.tail(1)
    if not len(data):
        lines.fail(0, "no data lines after the header")
    # With ';' kept as a token, a line is 20 x 'x y z ;' + id: one array check
    # then confirms every field holds exactly three numbers.
    rows = [text.replace(";", " ; ").split() for text in data.texts]
    width = 4 * len(names) + 1
    bad = _first_bad_count(rows, width)
    if bad is None:
        tokens = np.array(rows)
        misplaced = np.flatnonzero((tokens[:, 3:width - 1:4] != ";").any(axis=1))
        bad = int(misplaced[0]) if misplaced.size else None
    if bad is not None:
        data.fail(bad, _precog_field_problem(data.texts[bad], names))
    values = _floats(data, np.delete(tokens, np.arange(3, width - 1, 4), axis=1))
    action_id = _integers(data, values[:, -1], "action id")
    positions = np.empty((len(values), len(KINECT_V1), 3))
    columns = [KINECT_V1.index(name) for name in names]
    positions[:, columns] = values[:, :-1].reshape(len(values), -1, 3)
    times_s, timing = _assumed_times(len(values), fps)
    return _build(data, "precog", KINECT_V1, positions, times_s, fps, timing,
                  frame_values={"action_id": action_id})


def _unit_or_none(lines: _Lines, Q: np.ndarray) -> np.ndarray:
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
        lines.fail(row, f"joint {joint + 1}: quaternion norm {norm:.4g} is not 1")
    return np.where(none[..., None], np.nan, Q)


def _read_keraal(lines: _Lines, fps: float) -> Motion:
    joints = _number_rows(lines, 175).reshape(-1, 25, 7)
    Q = _unit_or_none(lines, quat_wxyz_to_xyzw(joints[..., 3:]))
    times_s, timing = _assumed_times(len(joints), fps)
    return _build(lines, "keraal", KINECT_V2, joints[..., :3], times_s, fps, timing,
                  orientations_abs=Q if np.isfinite(Q).any() else None)


def _read_keraal_vicon(lines: _Lines, fps: float) -> Motion:
    targets = _number_rows(lines, 119).reshape(-1, 17, 7)
    Q_zup = _unit_or_none(lines, targets[..., 3:])
    seen = np.isfinite(Q_zup).all(axis=-1)
    # Turn each body's world rotation into the Y-up world: R_yup = M @ R_zup.
    Q = np.full(Q_zup.shape, np.nan)
    Q[seen] = matrix_to_quat(R_ZUP_TO_YUP @ quat_to_matrix(Q_zup[seen]))
    positions_m = targets[..., :3] @ R_ZUP_TO_YUP.T * 1e-3
    times_s, timing = _assumed_times(len(targets), fps)
    return _build(lines, "keraal_vicon", KERAAL_VICON, positions_m, times_s, fps, timing,
                  orientations_abs=Q if seen.any() else None)


def _read_labanotation(lines: _Lines, fps: float) -> Motion:
    # Every line ends with a comma; dropping it leaves 101 fields.
    texts = [text[:-1] if text.endswith(",") else text for text in lines.texts]
    values = _number_rows(_Lines(lines.path, lines.numbers, texts), _LABANOTATION_FIELDS,
                          sep=",", what="comma-separated fields")
    stamp_100ns = _counter(lines, values[:, 0], "timestamp")
    joints = values[:, 1:].reshape(-1, 25, 4)
    state = joints[..., 3]
    bad = np.argwhere(~np.isin(state, (NOT_TRACKED, INFERRED, TRACKED)))
    if bad.size:
        row, joint = bad[0]
        lines.fail(row, f"joint {joint + 1}: tracking state {state[row, joint]:g} is not 0, 1 or 2")
    return _build(lines, "labanotation", KINECT_V2, joints[..., :3],
                  (stamp_100ns - stamp_100ns[0]) * 1e-7, fps, "timestamps",
                  unseen=state == NOT_TRACKED, states=state,
                  first_timestamp=int(stamp_100ns[0]), timestamp_unit_s=1e-7)


_READERS = {"utkinect": _read_utkinect, "msrc12": _read_msrc12,
            "msr_action3d": _read_msr_action3d, "precog": _read_precog,
            "keraal": _read_keraal, "keraal_vicon": _read_keraal_vicon,
            "labanotation": _read_labanotation}

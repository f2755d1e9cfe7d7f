"""Export formats of a take besides BVH: tidy CSV, C3D, and the take itself.

Dancers are numbered from 1 in body-slot order among the slots holding a
dancer (:func:`convert.timing.dancers`), as the BVH files' ``_dancerK``
are: dancer 2 of the CSV and the C3D is ``NAME_dancer2.bvh``.  Positions
are the joints as recorded (camera space: X to the sensor's left, Y up, Z
away from it; see :mod:`convert.motion`), with no cleanup: these formats
are the measurement, the BVH files its interpretation.

CSV, tidy long form, UTF-8, one header line and one row per frame, dancer
present in that frame, and joint::

    time_s,body,joint,x_m,y_m,z_m,state
    0.033333,1,HipCenter,0.012000,0.954000,2.310000,tracked
    0.033333,1,HandLeft,,,,missing

``time_s`` is the take's own clock (seconds, as recorded, not resampled);
``body`` the dancer number; ``x_m``, ``y_m``, ``z_m`` metres with six
decimals (a micrometre, far below the sensor's millimetres), empty where
the joint is missing, which pandas reads as NaN and R as NA; ``state`` is
``tracked``, ``inferred`` or ``missing``.  The unit is in the column name,
as everywhere in dancecap, so a CSV separated from its README still says it.

C3D (through ezc3d): one point per dancer and joint, labelled
``dancer1:HipCenter`` with the SUBJECTS group saying which prefix is whose
(the way Vicon and the tools that read its files tell people apart);
POINT:UNITS ``mm``; POINT:RATE the take's nominal frame rate, each recorded
frame placed on the frame nearest its time from the first (a C3D has one
rate and no timestamps: nothing is interpolated, a dropped frame stays a
missing frame, and a frame sharing its slot with a nearer one is left out,
and said; a clock that jumps by more than :data:`MAX_C3D_GAP_S` of empty
frames is refused); a missing joint has residual -1 (NaN in ezc3d, zeros in the
``c3d`` package), a present one residual 0 (Kinect measures no residual;
tracked and inferred are told apart in the CSV only).  DANCECAP:FIRST_TIME_S
is the take's time of C3D frame 1.

Raw: the take file copied byte for byte; the copy's SHA-256 is read back
from the disk and must equal the original's.
"""

from __future__ import annotations

import hashlib
import os
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO, Callable

import numpy as np

from convert.errors import OutputExists
from convert.fileio import atomic_write, remove_stale_temps, temp_path_for
from convert.motion import INFERRED, NOT_TRACKED, STATE_NAMES, TRACKED, Motion
from convert.pipeline import Cancelled
from convert.timing import dancers
from kinect.errors import KinectError
from kinect.library.fixity import sha256_file

CSV_SUFFIX = ".csv"
C3D_SUFFIX = ".c3d"
CSV_COLUMNS = ("time_s", "body", "joint", "x_m", "y_m", "z_m", "state")
C3D_UNITS = "mm"
C3D_MM_PER_M = 1000.0
# A position this far from the sensor (metres) is damage, not a dancer: it is
# written as missing (and said) rather than as a number with a dozen digits.
MAX_POSITION_M = 1e6
# Longest stretch of empty frames a C3D may get for pauses in a take's clock.
MAX_C3D_GAP_S = 600.0
# Frames of CSV built at once: about 15 MB of text buffer for two dancers.
_CSV_CHUNK_FRAMES = 2048
_COPY_CHUNK = 1 << 20

Report = Callable[[str], None]


@dataclass(frozen=True)
class Written:
    """A file an exporter wrote, with its SHA-256 and size as written."""

    path: Path
    sha256: str
    size: int


class _Hashing:
    """A file that checksums what is written to it."""

    def __init__(self, f: BinaryIO):
        self.f = f
        self.digest = hashlib.sha256()
        self.size = 0

    def write(self, data: bytes) -> None:
        self.digest.update(data)
        self.size += len(data)
        self.f.write(data)


def _no_dancer(motion: Motion) -> KinectError:
    return KinectError("no dancer was tracked in any frame: nothing to export",
                       path=motion.meta.get("source"))


# -- CSV --------------------------------------------------------------------------------------

def write_csv(motion: Motion, path: str | os.PathLike, *, overwrite: bool = False,
              cancelled: Callable[[], bool] | None = None, report: Report | None = None) -> Written:
    """Write the tidy CSV of ``motion`` (module docstring) to ``path``, whole or not at all.

    ``cancelled()`` is asked between pieces of about 2000 frames; when it
    says so, :class:`convert.pipeline.Cancelled` is raised and nothing is
    written.  Positions beyond :data:`MAX_POSITION_M` are reported.
    """
    bodies = dancers(motion)
    if not bodies:
        raise _no_dancer(motion)
    path = Path(path)
    body_text = _text_table([str(k) for k in range(1, len(bodies) + 1)])
    joint_text = _text_table([_csv_field(n) for n in motion.joint_set.names])
    state_text = _text_table([STATE_NAMES[s] for s in (NOT_TRACKED, INFERRED, TRACKED)])
    absurd = 0
    with atomic_write(path, overwrite=overwrite) as f:
        out = _Hashing(f)
        out.write((",".join(CSV_COLUMNS) + "\n").encode("ascii"))
        for start in range(0, motion.n_frames, _CSV_CHUNK_FRAMES):
            if cancelled is not None and cancelled():
                raise Cancelled()
            frames = slice(start, start + _CSV_CHUNK_FRAMES)
            text, n_absurd = _csv_rows(motion, bodies, frames, body_text, joint_text, state_text)
            absurd += n_absurd
            out.write(text)
    if absurd and report is not None:
        report(f"{path}: {absurd} joint positions more than {MAX_POSITION_M:g} m from the sensor "
               "(damaged values) are written as missing")
    return Written(path, out.digest.hexdigest(), out.size)


def _csv_field(text: str) -> str:
    """A CSV field as RFC 4180 has it (quoted when it holds a comma, quote or line break)."""
    text = text.replace("\x00", "\ufffd")  # the row builder drops NUL bytes
    if any(c in text for c in ',"\r\n') or text != text.strip():
        return '"' + text.replace('"', '""') + '"'
    return text


def _text_table(texts: list[str]) -> np.ndarray:
    """(n, width) uint8: each text's UTF-8, padded with NUL bytes (dropped when rows are joined)."""
    encoded = [t.encode("utf-8") for t in texts]
    width = max(1, max(len(e) for e in encoded))
    return np.array(encoded, dtype=f"S{width}").view(np.uint8).reshape(len(texts), width)


def _fixed6(values: np.ndarray) -> np.ndarray:
    """(..., 14) uint8: each value (|v| < 1e6) as ``-123456.123456`` text, NUL-padded.

    Digits are made with integer arithmetic on the whole array: formatting
    millions of numbers one by one in Python would take most of a minute
    for an hour-long take.
    """
    n = np.rint(values.astype(np.float64) * 1e6).astype(np.int64)
    whole, fraction = np.divmod(np.abs(n), 1_000_000)
    out = np.zeros(values.shape + (14,), dtype=np.uint8)
    out[..., 0] = np.where(n < 0, ord("-"), 0)
    rest = whole
    for col in range(6, 0, -1):
        # A digit shows if it or a higher one is non-zero; the units always do.
        shown = (rest > 0) | (col == 6)
        rest, digit = np.divmod(rest, 10)
        out[..., col] = np.where(shown, digit + ord("0"), 0)
    out[..., 7] = ord(".")
    rest = fraction
    for col in range(13, 7, -1):
        rest, digit = np.divmod(rest, 10)
        out[..., col] = digit + ord("0")
    return out


def _csv_rows(motion: Motion, bodies: list[int], frames: slice, body_text: np.ndarray,
              joint_text: np.ndarray, state_text: np.ndarray) -> tuple[bytes, int]:
    """The CSV rows of ``frames`` as bytes, and how many positions were beyond belief.

    Every row is first laid out in a fixed-width byte matrix (frames,
    dancers, joints, width) with NUL bytes where a field is shorter than its
    column; dropping the NULs joins the fields into text.
    """
    times = motion.times_s[frames]
    positions = motion.positions_m[frames][:, bodies]         # (F, D, J, 3)
    states = motion.states[frames][:, bodies]                  # (F, D, J)
    present = motion.body_ids[frames][:, bodies] != 0          # (F, D)
    n_f, n_d, n_j = states.shape
    finite = np.isfinite(positions).all(axis=-1)
    with np.errstate(invalid="ignore"):
        sane = (np.abs(positions) < MAX_POSITION_M).all(axis=-1)
    seen = finite & (states != NOT_TRACKED)
    absurd = int(np.count_nonzero(seen & ~sane & present[..., None]))
    seen &= sane
    state_code = np.where(seen, np.where(states == INFERRED, 1, 2), 0)
    time_text = _text_table([f"{t:.6f}" for t in times])
    numbers = _fixed6(np.where(seen[..., None], positions, 0.0))  # (F, D, J, 3, 14)
    numbers[~seen] = 0
    comma = np.full((n_f, n_d, n_j, 1), ord(","), dtype=np.uint8)
    shape = (n_f, n_d, n_j)
    row = np.concatenate([
        np.broadcast_to(time_text[:, None, None, :], shape + time_text.shape[1:]), comma,
        np.broadcast_to(body_text[None, :, None, :], shape + body_text.shape[1:]), comma,
        np.broadcast_to(joint_text[None, None, :, :], shape + joint_text.shape[1:]), comma,
        numbers[..., 0, :], comma, numbers[..., 1, :], comma, numbers[..., 2, :], comma,
        state_text[state_code], np.full((n_f, n_d, n_j, 1), ord("\n"), dtype=np.uint8)],
        axis=-1)
    row = row[present]
    return row[row != 0].tobytes(), absurd


# -- C3D --------------------------------------------------------------------------------------

def c3d_frames(times_s: np.ndarray, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Where each recorded frame goes in a C3D of one rate: ``(slot, kept)``.

    ``slot`` (frames,) int64 is the C3D frame (from 0) nearest each frame's
    time from the first; ``kept`` (frames,) bool is False for a frame whose
    slot holds one nearer in time (the first of equals).
    """
    if times_s.size == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=bool)
    offset = (times_s - times_s[0]) * rate_hz
    slot = np.rint(offset).astype(np.int64)
    distance = np.abs(offset - slot)
    order = np.lexsort((np.arange(slot.size), distance, slot))
    first = np.ones(slot.size, dtype=bool)
    first[1:] = slot[order][1:] != slot[order][:-1]
    kept = np.zeros(slot.size, dtype=bool)
    kept[order[first]] = True
    return slot, kept


def write_c3d(motion: Motion, path: str | os.PathLike, *, overwrite: bool = False,
              report: Report | None = None, software: str = "dancecap") -> Written:
    """Write ``motion`` as a C3D file (module docstring) to ``path``, whole or not at all.

    ``software`` goes to MANUFACTURER:SOFTWARE (the dancecap version).
    Recorded frames left out because another shares their C3D frame are
    reported.
    """
    import ezc3d

    bodies = dancers(motion)
    if not bodies:
        raise _no_dancer(motion)
    path = Path(path)
    if not overwrite and path.exists():
        raise OutputExists("already exists", path=path)
    rate_hz = float(motion.fps_nominal)
    if not np.isfinite(motion.times_s).all():
        raise KinectError("frame times that are not numbers: no C3D frame rate fits them",
                          path=motion.meta.get("source"))
    slot, kept = c3d_frames(motion.times_s, rate_hz)
    n_frames = int(slot.max()) + 1 if slot.size else 0
    if n_frames > 2 * motion.n_frames + MAX_C3D_GAP_S * rate_hz:
        # Frames are placed by time: a take whose clock jumps would be a C3D of empty frames.
        raise KinectError(f"{motion.n_frames} frames over {n_frames / rate_hz:.0f} s of frame "
                          f"times would be a C3D of {n_frames} mostly empty frames; not written",
                          path=motion.meta.get("source"))
    names = motion.joint_set.names
    n_d, n_j = len(bodies), len(names)
    # ezc3d takes (4, points, frames) float64: x, y, z, 1.
    points = np.full((4, n_d * n_j, n_frames), np.nan)
    points[3] = 1.0
    residuals = np.full((1, n_d * n_j, n_frames), -1.0)
    for k, body in enumerate(bodies):
        rows = np.flatnonzero(kept & (motion.body_ids[:, body] != 0))
        p = motion.positions_m[rows, body]                                 # (R, J, 3)
        seen = np.isfinite(p).all(axis=-1) & (motion.states[rows, body] != NOT_TRACKED)
        block = slice(k * n_j, (k + 1) * n_j)
        xyz = np.where(seen[..., None], p.astype(np.float64) * C3D_MM_PER_M, np.nan)
        points[:3, block][:, :, slot[rows]] = xyz.transpose(2, 1, 0)
        residuals[0, block][:, slot[rows]] = np.where(seen, 0.0, -1.0).T
    c3d = ezc3d.c3d()
    point = c3d["parameters"]["POINT"]
    point["RATE"]["value"] = [rate_hz]
    point["UNITS"]["value"] = [C3D_UNITS]
    prefixes = [f"dancer{k}" for k in range(1, n_d + 1)]
    point["LABELS"]["value"] = [f"{p}:{_ascii(n)}" for p in prefixes for n in names]
    point["DESCRIPTIONS"]["value"] = [f"{_ascii(n)} of dancer {k}" for k in range(1, n_d + 1)
                                      for n in names]
    c3d.add_parameter("POINT", "X_SCREEN", "+X", "the sensor's left (camera space)")
    c3d.add_parameter("POINT", "Y_SCREEN", "+Y", "up")
    c3d.add_parameter("SUBJECTS", "USED", n_d)
    c3d.add_parameter("SUBJECTS", "NAMES", prefixes)
    c3d.add_parameter("SUBJECTS", "LABEL_PREFIXES", [p + ":" for p in prefixes])
    c3d.add_parameter("SUBJECTS", "USES_PREFIXES", 1)
    c3d.add_parameter("SUBJECTS", "IS_STATIC", [0] * n_d)
    c3d.add_parameter("MANUFACTURER", "COMPANY", "dancecap")
    c3d.add_parameter("MANUFACTURER", "SOFTWARE", _ascii(software))
    c3d.add_parameter("DANCECAP", "FIRST_TIME_S",
                      [float(motion.times_s[0]) if motion.n_frames else 0.0],
                      "the take's time (seconds) of C3D frame 1")
    c3d["data"]["points"] = points
    c3d["data"]["meta_points"] = {"residuals": residuals}
    del points, residuals
    # ezc3d writes only to a path: a hidden file beside the target, then
    # streamed into atomic_write so the target appears whole or not at all.
    temp = temp_path_for(path, C3D_SUFFIX)
    remove_stale_temps(path)  # a killed export's ezc3d file, which atomic_write's name is not
    try:
        try:
            c3d.write(str(temp))
        except (RuntimeError, ValueError, TypeError) as exc:
            raise KinectError(f"ezc3d could not write the C3D file: {exc}", path=path) from None
        del c3d
        with open(temp, "rb") as src, atomic_write(path, overwrite=overwrite) as f:
            out = _Hashing(f)
            shutil.copyfileobj(src, out, _COPY_CHUNK)
    finally:
        temp.unlink(missing_ok=True)
    left_out = int(np.count_nonzero(~kept))
    if left_out and report is not None:
        report(f"{path}: {left_out} recorded frames share a C3D frame (1/{rate_hz:g} s) with a "
               "nearer one and are left out (the CSV and the take keep them)")
    return Written(path, out.digest.hexdigest(), out.size)


def _ascii(text: str) -> str:
    """C3D strings are bytes most readers decode as ASCII."""
    return text.encode("ascii", "replace").decode("ascii")


# -- raw --------------------------------------------------------------------------------------

def copy_raw(take: str | os.PathLike, path: str | os.PathLike, *, overwrite: bool = False,
             recorded_sha256: str | None = None, report: Report | None = None) -> Written:
    """Copy the take file to ``path`` byte for byte and prove it by its SHA-256.

    The copy is read back from the disk after it is written; a copy whose
    checksum differs from the original's is removed and refused.  With
    ``recorded_sha256`` (the checksum the journal recorded when the take was
    written), a take that no longer matches it is reported: it is still
    copied as it is now, and the report says it changed since.
    """
    take, path = Path(take), Path(path)
    try:
        with open(take, "rb") as src, atomic_write(path, overwrite=overwrite) as f:
            out = _Hashing(f)
            shutil.copyfileobj(src, out, _COPY_CHUNK)
    except OSError as exc:
        raise KinectError(f"cannot copy: {exc.strerror or exc}",
                          path=exc.filename or take) from None
    written = Written(path, out.digest.hexdigest(), out.size)
    if sha256_file(path) != (written.sha256, written.size):
        path.unlink(missing_ok=True)
        raise KinectError(f"the copy at {path} does not read back as the original (disk "
                          "error?); removed", path=take)
    if recorded_sha256 is not None and recorded_sha256 != written.sha256 and report is not None:
        report(f"{take}: no longer matches the SHA-256 recorded when it was written (changed or "
               "damaged since); exported as it is now")
    return written


__all__ = ["C3D_SUFFIX", "C3D_UNITS", "CSV_COLUMNS", "CSV_SUFFIX", "MAX_POSITION_M", "Written",
           "c3d_frames", "copy_raw", "write_c3d", "write_csv"]

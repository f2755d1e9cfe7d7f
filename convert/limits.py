"""The bounds a recording read from a file must keep, written once for every reader.

A file is untrusted: its clock and its values are checked where they are read,
before anything is sized or looped over from them.  The rules, the same for
takes, dataset files and BVH files:

- *Clock.*  Every time is finite and no time is lower than the one before.
  The median interval between frames (ignoring repeated times) is
  :data:`MIN_FRAME_TIME_S` .. :data:`MAX_FRAME_TIME_S`; so is a nominal frame
  time (a rate of 0.1 .. 10,000 fps).  A jump between two frames of more than
  :data:`MAX_JUMP_S` (an hour) is a located error; a jump of more than
  :data:`GAP_FACTOR` times the median interval is a *gap*, reported (one
  line) and kept: a sensor that lost the dancer for a minute is a recording,
  a clock thrown a day ahead is damage.
- *Values.*  A joint position more than :data:`MAX_DISTANCE_M` from the
  sensor (the origin) is a located error, as is a non-finite number in the
  file (``inf``, ``nan``, a number that overflows, such as ``1e308`` in a
  float32 field) and a tracking state outside 0..2.  A sensor's floor plane
  (a, b, c, d) is all NaN (none) or four finite numbers within
  MAX_DISTANCE_M in magnitude (its normal is a unit vector, ``d`` the
  sensor's height above the floor); an orientation is none (NaN) or a
  quaternion of unit norm (within :data:`QUAT_NORM_TOL`).  There is no silent
  drop: a reader that cannot trust a value says where it is.

The functions return where the first problem is (a frame index) and what it
is; the caller raises its own layer's error with the file and the place.
"""

from __future__ import annotations

import math

import numpy as np

MIN_FRAME_TIME_S = 1e-4
MAX_FRAME_TIME_S = 10.0
MAX_JUMP_S = 3600.0
GAP_FACTOR = 1000.0
MAX_DISTANCE_M = 20.0
# How many frames a value check looks at at once: bounds its temporary arrays.
_CHUNK_FRAMES = 8192


def frame_time_problem(frame_time_s: float) -> str | None:
    """Why a nominal frame time (seconds) is out of bounds, or None."""
    # The slack absorbs rounding: 1000 ticks of 100 ns are 9.999999999999999e-05 s.
    if not (np.isfinite(frame_time_s)
            and MIN_FRAME_TIME_S * (1 - 1e-9) <= frame_time_s <= MAX_FRAME_TIME_S * (1 + 1e-9)):
        return (f"frame time {frame_time_s:g} s is outside {MIN_FRAME_TIME_S:g}.."
                f"{MAX_FRAME_TIME_S:g} s")
    return None


def fps_problem(fps: float) -> str | None:
    """Why a nominal frame rate (frames per second) is out of bounds, or None."""
    if not (np.isfinite(fps) and 1 / MAX_FRAME_TIME_S <= fps <= 1 / MIN_FRAME_TIME_S):
        return f"frame rate {fps:g} fps is outside {1 / MAX_FRAME_TIME_S:g}..{1 / MIN_FRAME_TIME_S:g}"
    return None


def clock_problem(times_s: np.ndarray, *, median: bool = True) -> tuple[int, str] | None:
    """The first frame whose time breaks the clock rules, and why; None if all is well.

    ``times_s`` (frames,) seconds.  Gaps are not problems (:func:`clock_gaps`).
    ``median=False`` leaves out the bound on the median interval, for a clock
    whose frame rate is stated and checked apart (a take's ``fps_nominal``;
    its writer cannot know the median while recording).
    """
    times_s = np.asarray(times_s, dtype=np.float64)
    bad = np.flatnonzero(~np.isfinite(times_s))
    if bad.size:
        return int(bad[0]), f"time {times_s[bad[0]]} is not a finite number"
    steps = np.diff(times_s)
    back = np.flatnonzero(steps < 0)
    if back.size:
        i = int(back[0]) + 1
        return i, f"time {times_s[i]:.6f} s goes back (the frame before is at {times_s[i - 1]:.6f} s)"
    jump = np.flatnonzero(steps > MAX_JUMP_S)
    if jump.size:
        i = int(jump[0]) + 1
        return i, (f"time jumps {steps[i - 1]:.6g} s ahead, more than "
                   f"{MAX_JUMP_S:g} s: the clock is damaged")
    typical = median_frame_time_s(times_s) if median else None
    if typical is not None:
        problem = frame_time_problem(typical)
        if problem:
            return 0, f"median interval between frames: {problem}"
    return None


def median_frame_time_s(times_s: np.ndarray) -> float | None:
    """The median interval between frames of different times, or None (fewer than two)."""
    steps = np.diff(np.asarray(times_s, dtype=np.float64))
    steps = steps[steps > 0]
    return float(np.median(steps)) if steps.size else None


def clock_gaps(times_s: np.ndarray) -> np.ndarray:
    """Frames (indices) that follow a gap: a jump over GAP_FACTOR times the median interval.

    For a clock that passed :func:`clock_problem`.
    """
    median = median_frame_time_s(times_s)
    if median is None:
        return np.zeros(0, dtype=np.int64)
    return np.flatnonzero(np.diff(np.asarray(times_s, dtype=np.float64)) > GAP_FACTOR * median) + 1


def gaps_finding(times_s: np.ndarray, gaps: np.ndarray) -> str:
    """The one-line report of :func:`clock_gaps`' result (non-empty)."""
    steps = times_s[gaps] - times_s[gaps - 1]
    k = int(np.argmax(steps))
    return (f"{len(gaps)} gap{'s' if len(gaps) > 1 else ''} in the clock, over "
            f"{GAP_FACTOR:g} frame times each (the longest {steps[k]:.3f} s before frame "
            f"{gaps[k]}): kept as gaps")


def far_position(positions_m: np.ndarray) -> tuple[tuple[int, ...], float] | None:
    """The first position (index of its leading axes) beyond MAX_DISTANCE_M or not finite
    where no coordinate is NaN (a missing joint), with its distance; None if all are within bounds.

    ``positions_m`` (..., 3) metres, NaN where missing.  Checked in chunks of
    frames, so a one-hour motion needs no full-size temporary arrays.
    """
    with np.errstate(all="ignore"):
        for start in range(0, len(positions_m), _CHUNK_FRAMES):
            chunk = np.asarray(positions_m[start:start + _CHUNK_FRAMES], dtype=np.float64)
            distance = np.sqrt((chunk * chunk).sum(axis=-1))
            missing = np.isnan(chunk).any(axis=-1)
            bad = np.argwhere(~missing & ~(distance <= MAX_DISTANCE_M))
            if bad.size:
                where = tuple(int(k) for k in bad[0])
                # hypot does not overflow where the sum of squares does (1e308).
                return (start + where[0], *where[1:]), math.hypot(*chunk[where])
    return None


def far_message(distance_m: float) -> str:
    """What :func:`far_position` found, as an error message."""
    if not np.isfinite(distance_m):
        return "a coordinate is not a finite number"
    return f"position {distance_m:.4g} m from the sensor, beyond {MAX_DISTANCE_M:g} m"


def bad_floor_plane(planes: np.ndarray) -> tuple[int, str] | None:
    """(frame, what is wrong) of the first floor plane (frames, 4) outside the module's rule,
    or None."""
    for start in range(0, len(planes), _CHUNK_FRAMES):
        chunk = np.asarray(planes[start:start + _CHUNK_FRAMES], dtype=np.float64)
        none = np.isnan(chunk).all(axis=1)
        bad = ~none & ~(np.abs(chunk) <= MAX_DISTANCE_M).all(axis=1)
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            plane = ", ".join(f"{v:.4g}" for v in chunk[k])
            return start + k, (f"floor plane ({plane}): not four finite numbers within "
                               f"{MAX_DISTANCE_M:g} (a unit normal and a height in metres)")
    return None


QUAT_NORM_TOL = 1e-3


def bad_orientation(Q: np.ndarray) -> tuple[tuple[int, ...], float] | None:
    """(index of the leading axes, norm) of the first quaternion (..., 4) that is neither
    none (all NaN) nor of unit norm, or None."""
    for start in range(0, len(Q), _CHUNK_FRAMES):
        chunk = np.asarray(Q[start:start + _CHUNK_FRAMES], dtype=np.float64)
        none = np.isnan(chunk).all(axis=-1)
        with np.errstate(all="ignore"):  # 1e30 squared: the norm is inf, and refused
            norm = np.sqrt((chunk * chunk).sum(axis=-1))
        bad = np.argwhere(~none & ~(np.abs(norm - 1.0) < QUAT_NORM_TOL))
        if bad.size:
            where = tuple(int(k) for k in bad[0])
            return (start + where[0], *where[1:]), float(norm[where])
    return None


def bad_state(states: np.ndarray) -> tuple[int, ...] | None:
    """The first tracking state outside 0..2 (index), or None."""
    for start in range(0, len(states), _CHUNK_FRAMES):
        chunk = states[start:start + _CHUNK_FRAMES]
        bad = np.argwhere((chunk < 0) | (chunk > 2))
        if bad.size:
            where = tuple(int(k) for k in bad[0])
            return (start + where[0], *where[1:])
    return None

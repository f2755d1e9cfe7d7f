"""Gaps, inferred joints and jitter: a weighted zero-phase smoother over the whole take.

Each joint's trajectory is the minimiser, coordinate by coordinate, of ::

    sum_i w_i |x(t_i) - y_i|^2  +  (sigma^2 / q) * integral |d^3 x / dt^3|^2 dt

over the take's own sample times ``t_i`` (uneven steps and lost frames
kept): ``y`` the recorded positions, ``w`` the tracking state's weight,
``sigma`` the joint's measured noise and ``q`` the jerk a dancer makes
(:data:`JERK_DENSITY_M2_S5`).  That is exactly the Rauch-Tung-Striebel
(Kalman forward-backward) smoother of a constant-acceleration model driven
by white jerk, with measurement noise ``sigma^2 / w``: its posterior mean is
this quintic smoothing spline.  It is solved as one banded linear system per
joint (the jerk is a third divided difference: three bands either side of
the diagonal; LAPACK's banded Cholesky), exact, where a sequential filter
over 108,000 steps in numpy is far too slow.  So:

- it is zero-phase (offline: nothing is delayed);
- a missing sample has no measurement (``w = 0``): short gaps are filled by
  the same spline, smoothly, with no kink at either end;
- a TRACKED sample has ``w = 1``; an INFERRED one (the sensor's guess, often
  pulled toward the torso by centimetres whatever its tracked noise) counts as
  off by :data:`INFERRED_SD_M` more, ``w = sigma^2 / (sigma^2 + INFERRED_SD_M^2)``,
  so an inferred stretch follows its tracked neighbours in time more than the
  guess;
- the smoothing is chosen from the data: ``sigma`` per joint and axis from
  the spread (median absolute deviation, which fast moves and glitches hardly
  touch) of the third differences of its tracked samples, and one penalty for
  the joint's three axes from their mean variance.  Clean input (sigma near
  0) passes through nearly unchanged, noisy input is smoothed as much as its
  noise calls for.  With every sample tracked, at step ``dt``, the gain is
  ``1 / (1 + (f / fc)^6)``, ``fc = (q / (sigma^2 dt))^(1/6) / (2 pi)``: at 30 fps
  9.2 Hz at the 0.5 mm floor (:data:`MIN_NOISE_M`), 5.8 Hz at 2 mm, 4.2 Hz at 5 mm,
  3.4 Hz at 10 mm, 2.7 Hz at 20 mm.

Gaps longer than :data:`MAX_FILL_GAP_S` (the resampler's own limit,
:func:`convert.timing.resample_body`) are not bridged: they and the frames
before a joint's first or after its last sample stay missing (NaN, state
NOT_TRACKED), so the resampler holds and reports them as without cleanup.
Filled samples come out INFERRED.  Then the guessed (filled or inferred)
joints get their bones' lengths back (:func:`_keep_bone_lengths`): a guessed
end of a limb along its smoothed direction from its parent, a guessed joint
between a placed parent and a tracked child where its two bones put it
(two-bone inverse kinematics); tracked joints stay where they were measured.

Why this smoother, by measurement (``.venv/bin/python
benchmarks/bench_smooth_choice.py``: the simulator's four CMU motions as
Kinect v1 streams, two seeds; bone direction error mean and p99 in degrees,
joint position RMS error in mm, against the truth; the clean-kick and
jittered-kick rows give the foot's peak speed kept, of 8 m/s; the last row
the CPU time of a 1-hour take, best of 3, which varies by a third with what
else the machine runs)::

                   raw               this, rts-jerk    per-axis penalty
    jitter precog    3.46  27.0  13.5  2.27  16.5  10.0  2.26  16.1  10.0
    jitter utkinect  4.52  31.4  16.0  2.91  18.5  11.5  2.89  18.1  11.6
    inferred arms   18.33  73.4 102.4 13.77  66.2  71.4 13.60  65.4  69.9
    gaps, filled       -     -     -   7.29  50.9  33.5  7.38  52.6  35.6
    clean truth      0     0     0     0.16   1.2   1.9  0.16   1.2   2.0
    kick, clean      100 %             99.3 %            99.3 %
    kick in jitter   98.6 %            79.5 %            78.4 %
    1 hour, CPU s    0                 0.67              0.98

                   Butterworth       Savitzky-Golay
    jitter precog    2.28  16.5  10.1  2.40  17.2  14.3
    jitter utkinect  2.91  18.5  11.6  2.95  19.0  15.2
    inferred arms   15.78  57.6  99.5 15.16  55.5  98.4
    gaps, filled    13.62  94.7  86.4 13.25  94.1  86.3
    clean truth      0.21   1.5   2.3  0.62   5.6   5.6
    kick, clean     100.1 %            90.3 %
    kick in jitter   78.8 %            59.8 %
    1 hour, CPU s    1.44              1.18

(the inferred rows are over the bones of inferred joints, the gap rows over
the filled samples).  On jitter alone, a Butterworth ``filtfilt`` at the same
cutoff (3rd order, so the same 6th-order roll-off) does as well, as it
should: in a gap-free tracked stretch the two are the same filter.  It loses
where the sensor fails: it cannot weight a sample (inferred arms: 40 % more
position error) nor fill a gap but by straight lines (gaps: 2.6 times the
position error), and needs gap-free pieces.  Savitzky-Golay at the same
cutoff passes more jitter and bends clean motion (5.6 degrees p99 of the
clean truth).  A penalty per axis is 1-2 % better on direction and costs a
factorisation per axis (0.98 against 0.67 s an hour).  While choosing (not in
the bench), on the CMU takes with white jitter: a curvature penalty instead
(a constant-velocity model, the cubic spline; two bands, cheaper) gave 15 %
worse bone directions at the same position error; ``q`` over 100-10,000 on
the simulator's jitter streams: 300 is within 2 % of the best bone-direction
error there and keeps the clean truth within 0.2 degrees mean, 1.2 p99;
:data:`INFERRED_SD_M` over 0-0.5 m on its jitter plus occluded arms (0.05 m:
the best p99, 1 % from the best mean).  What it costs: a kick in jitter of
4-8 mm SD keeps 80 % of its peak speed (a zero-phase filter trades the one
for the other); in clean data 99 %.

Shapes, as every cleanup step (see :mod:`convert.cleanup`)::

    positions_m  (F, J, 3)  float64 camera-space metres, NaN where missing
    states       (F, J)     int8
    times_s      (F,)       float64 seconds, increasing
"""

from __future__ import annotations

from math import factorial

import numpy as np
from scipy.linalg.lapack import dpbtrf, dpbtrs

from convert.cleanup import StepReport, Track
from convert.errors import ConvertError
from convert.motion import INFERRED, NOT_TRACKED, TRACKED
from convert.timing import MAX_GAP_S

# Longest gap (seconds between a joint's samples either side) filled: the
# resampler's limit, beyond which it holds the last value and reports it.
MAX_FILL_GAP_S = MAX_GAP_S
# How far an INFERRED sample is taken to be off (metres, SD), on top of the joint's
# noise: the sensor's guess, often pulled toward the torso by centimetres whatever the
# noise of its tracked samples.  Its weight against a tracked sample is
# sigma^2 / (sigma^2 + INFERRED_SD_M^2).
INFERRED_SD_M = 0.05
# The spectral density of a dancer's jerk (m^2/s^5), the Kalman model's process
# noise: with a coordinate's noise sigma it sets the smoothing (module docstring).
JERK_DENSITY_M2_S5 = 300.0
# The noise is never taken below this (metres): a noiseless take would otherwise
# get no smoothing at all, and rounding in a file is about this size.
MIN_NOISE_M = 0.0005
# The noise of a joint with fewer tracked samples than this to measure it on is
# the median of the others' (a joint seen for a moment says little about its noise).
MIN_NOISE_SAMPLES = 20
# The noise is measured on at most this many samples per joint (a median settles long
# before an hour of samples), in up to NOISE_BLOCKS blocks of consecutive frames
# spread over the take, each at least NOISE_BLOCK_ROWS long.
NOISE_SAMPLES = 10_000
NOISE_BLOCKS = 20
NOISE_BLOCK_ROWS = 100
# A frame step shorter than this fraction of the typical one counts as that
# (duplicate or jittered timestamps would make the jerk of a step infinite).
MIN_STEP_FRACTION = 0.25
# The smoothed quantity: the third derivative (jerk).  Also the system's bandwidth.
PENALTY_ORDER = 3
# A second-derivative penalty this small (s^2, relative to the jerk's) pins a
# stretch with only two samples to the straight line between them; elsewhere it
# changes nothing measurable.
CURVATURE_RELATIVE_S2 = 1.0e-4
# Filled stretches at least this long (frames) get a mark on the review timeline.
FILL_MARK_MIN_FRAMES = 5
# A drop-out of the whole skeleton this long (seconds between the frames either side) or
# shorter is bridged by turning the bones (:func:`_turn_through_dropouts`), even past
# MAX_FILL_GAP_S: held and then let go, a dancer in a spin jumps round; a steady turn is
# nearer the truth for up to about a second (a half turn at a brisk spin).
MAX_DROPOUT_BRIDGE_S = 1.0
# Frames either side of a drop-out over which the body's turning rate is read (0.1 s).
TURN_RATE_FRAMES = 3
# A bone shorter than this (metres) has no direction to rescale along.
MIN_BONE_M = 1.0e-4


def smooth_track(track: Track, *, max_gap_s: float = MAX_FILL_GAP_S,
                 inferred_sd_m: float = INFERRED_SD_M,
                 jerk_density_m2_s5: float = JERK_DENSITY_M2_S5) -> tuple[Track, StepReport]:
    """Short gaps filled, inferred joints down-weighted, jitter removed (module docstring).

    Returns the cleaned track (same frames and times; positions float64,
    filled samples INFERRED, long gaps still missing) and what it did:
    figures ``filled_samples``, ``filled_percent`` (of all joint-samples),
    ``filled_stretches``, ``long_gaps`` and ``long_gap_s`` (stretches of time in
    which some joint stays missing for longer than ``max_gap_s``),
    ``inferred_samples``, ``noise_mm`` (median measured noise),
    ``jitter_before_mm`` and ``jitter_after_mm`` (:func:`jitter_rms_m` over the
    samples seen), and a ``filled`` mark at the first frame of each stretch of
    time in which some joint is filled for at least :data:`FILL_MARK_MIN_FRAMES`
    frames running.
    """
    if not max_gap_s >= 0:
        raise ConvertError(f"the longest filled gap must not be negative, not {max_gap_s}")
    if not inferred_sd_m >= 0:
        raise ConvertError(f"the inferred joints' error must not be negative, not {inferred_sd_m}")
    if not jerk_density_m2_s5 > 0:
        raise ConvertError(f"the jerk density must be positive, not {jerk_density_m2_s5}")
    frames, joints = track.states.shape
    raw = track.positions_m
    seen = track.seen
    states = np.where(seen, track.states, NOT_TRACKED).astype(np.int8)
    stretch = np.stack([_stretches(track.times_s, seen[:, j], max_gap_s) for j in range(joints)],
                       axis=1)
    filled = (stretch >= 0) & ~seen

    smoothed = np.full((frames, joints, 3), np.nan)
    noise_m = np.full((joints, 3), MIN_NOISE_M)
    if frames:
        penalty = _Penalty(_regular_steps(track.times_s))
        noise_m = _noise_m(penalty.jerk, raw, states == TRACKED, stretch)
    for j in range(joints):
        inside = stretch[:, j] >= 0
        if not inside.any():
            continue
        y = np.ascontiguousarray(raw[:, j])
        # One penalty for the three axes, from their mean noise variance: a
        # factorisation per axis costs twice the time for 1-2 % less error.
        variance = float(np.mean(noise_m[j] ** 2))
        inferred = variance / (variance + inferred_sd_m ** 2)
        weights = np.where(states[:, j] == TRACKED, 1.0, inferred) * seen[:, j]
        out = np.ascontiguousarray(_smooth_joint(y, weights, stretch[:, j], penalty,
                                                 variance / jerk_density_m2_s5))
        out[~inside] = np.nan
        smoothed[:, j] = out
    bridged = _turn_through_dropouts(smoothed, seen, track.times_s, track.joint_set)
    if bridged:
        # Bridged frames count as filled; the long gaps are what is still left.
        for start, stop in bridged:
            filled[start:stop] = True
        stretch = np.stack([_stretches(track.times_s, seen[:, j] | filled[:, j], max_gap_s)
                            for j in range(joints)], axis=1)
    _keep_bone_lengths(smoothed, states, filled, track.joint_set)

    new_states = np.where(filled, INFERRED, states).astype(np.int8)
    cleaned = track.replace(positions_m=smoothed, states=new_states)
    before_mm, after_mm = (1000.0 * j for j in _jitters_rms_m(seen, raw, smoothed))
    return cleaned, _report(track, seen, filled, stretch, states, noise_m, before_mm, after_mm,
                            bridged)


def jitter_rms_m(positions_m: np.ndarray, seen: np.ndarray) -> float:
    """Jitter as the issue measures it: RMS over joints and frames of the distance of a
    joint from the midpoint of its positions in the frames either side, over the
    consecutive triples seen in all three frames; ``positions_m`` (F, J, 3), ``seen``
    (F, J).  0 without any triple.  Over at most NOISE_SAMPLES frames of a long take,
    in NOISE_BLOCKS blocks spread over it (an RMS settles long before an hour)."""
    return _jitters_rms_m(seen, positions_m)[0]


def _jitters_rms_m(seen: np.ndarray, *positions_m: np.ndarray) -> list[float]:
    """:func:`jitter_rms_m` of each of ``positions_m`` over the same triples."""
    totals, count = np.zeros(len(positions_m)), 0
    for start, size in _blocks(max(0, len(seen) - 2)):
        s = seen[start:start + size + 2]
        triple = s[:-2] & s[1:-1] & s[2:]
        count += int(np.count_nonzero(triple))
        for i, positions in enumerate(positions_m):
            p = positions[start:start + size + 2]
            off = p[1:-1] - 0.5 * (p[:-2] + p[2:])
            totals[i] += float(np.einsum("fjk,fjk->fj", off, off)[triple].sum())
    return [float(np.sqrt(total / count)) if count else 0.0 for total in totals]


def _blocks(rows: int) -> list[tuple[int, int]]:
    """(start, size) of the blocks of consecutive rows, out of ``rows``, that stand for them
    all: every row of a short take; NOISE_BLOCKS blocks, NOISE_SAMPLES rows in all, spread
    evenly over a long one."""
    if rows <= NOISE_SAMPLES:
        return [(0, rows)] if rows else []
    blocks = min(NOISE_BLOCKS, rows // NOISE_BLOCK_ROWS)
    size = NOISE_SAMPLES // blocks
    return [(int(start), size) for start in np.linspace(0, rows - size, blocks)]


def _regular_steps(times_s: np.ndarray) -> np.ndarray:
    """The sample times with every step at least MIN_STEP_FRACTION of the median step."""
    steps = np.diff(times_s)
    typical = np.median(steps) if len(steps) else 0.0
    if not typical > 0:
        # Every timestamp the same: the frames are all there is to go by.
        typical = 1.0
    steps = np.maximum(steps, MIN_STEP_FRACTION * typical)
    return np.concatenate([[0.0], np.cumsum(steps)])


def _stretches(times_s: np.ndarray, seen: np.ndarray, max_gap_s: float) -> np.ndarray:
    """(F,) int32: the stretch each frame of one joint belongs to, -1 outside any.

    A stretch runs from a sample through every gap of at most ``max_gap_s``
    (seconds between the samples either side); frames in a longer gap, before
    the first sample and after the last are outside.
    """
    stretch = np.full(len(seen), -1, dtype=np.int32)
    samples = np.flatnonzero(seen)
    if len(samples) == 0:
        return stretch
    long_gap = np.diff(times_s[samples]) > max_gap_s
    label = np.concatenate([[0], np.cumsum(long_gap)]).astype(np.int32)
    stretch[samples[0]:samples[-1]] = np.repeat(np.where(long_gap, -1, label[:-1]),
                                                np.diff(samples))
    stretch[samples] = label
    return stretch


class _Differences:
    """Divided differences of one order over the sample times.

    Row r covers frames r .. r + order: ``coeffs`` (R, order + 1) such that
    ``coeffs[r] @ x[r:r + order + 1]`` is the order-th derivative there, and
    ``spans_s`` (R,) the time each row stands for.
    """

    def __init__(self, times: np.ndarray, order: int):
        rows = max(0, len(times) - order)
        coeffs = np.full((rows, order + 1), float(factorial(order)))
        for i in range(order + 1):
            for k in range(order + 1):
                if k != i:
                    coeffs[:, i] /= times[i:i + rows] - times[k:k + rows]
        self.order = order
        self.coeffs = coeffs
        self.spans_s = (times[order:order + rows] - times[:rows]) / order

    def rows_within(self, stretch: np.ndarray) -> np.ndarray:
        """(R, ...) bool: the rows whose frames all lie in one stretch."""
        first, last = stretch[:-self.order], stretch[self.order:]
        return (first >= 0) & (first == last)

    def add_bands(self, bands: np.ndarray, row_weights: np.ndarray,
                  rows: np.ndarray | None = None) -> None:
        """Add sum over rows r of w_r (c_r . x)^2 to ``bands`` (F, >= order + 1), whose
        column u is the u-th subdiagonal (LAPACK's lower banded form, transposed);
        ``rows`` the rows ``row_weights`` are for (default: all, in order)."""
        c = self.coeffs if rows is None else self.coeffs[rows]
        for u in range(self.order + 1):
            for a in range(self.order + 1 - u):
                target = (slice(a, a + len(row_weights)) if rows is None else rows + a, u)
                bands[target] += row_weights * c[:, a] * c[:, a + u]


class _Penalty:
    """The smoother's penalty: the jerk's square over the take, plus the tiny curvature
    term (CURVATURE_RELATIVE_S2), as (F, 4) lower bands; per joint only over its stretches."""

    def __init__(self, times: np.ndarray):
        self.terms = ((_Differences(times, PENALTY_ORDER), 1.0),
                      (_Differences(times, 2), CURVATURE_RELATIVE_S2))
        self.jerk = self.terms[0][0]
        self.full = np.zeros((len(times), PENALTY_ORDER + 1))
        for diff, scale in self.terms:
            diff.add_bands(self.full, scale * diff.spans_s)

    def bands(self, stretch: np.ndarray, scale: float) -> np.ndarray:
        """(F, 4) the penalty of one joint times ``scale``: the rows that leave its stretches
        taken out."""
        bands = self.full * scale
        if stretch[0] == 0 and stretch[-1] == 0 and stretch.min() == 0:
            return bands  # one stretch over the whole take, as is usual
        for diff, weight in self.terms:
            outside = np.flatnonzero(~diff.rows_within(stretch))
            if len(outside):
                diff.add_bands(bands, -scale * weight * diff.spans_s[outside], outside)
        return bands


def _noise_m(jerk: _Differences, positions: np.ndarray, tracked: np.ndarray,
             stretch: np.ndarray) -> np.ndarray:
    """(J, 3) each coordinate's noise SD, metres, from its tracked samples' third differences.

    A third difference of white noise of SD sigma has SD sigma * |c|; of smooth
    motion, next to nothing; so the median absolute deviation of the normalised
    differences measures sigma.  Measured on at most NOISE_SAMPLES rows, in blocks
    of consecutive frames spread over the take.
    """
    order = jerk.order
    joints = positions.shape[1]
    values = []
    for start, size in _blocks(len(jerk.coeffs)):
        c = jerk.coeffs[start:start + size]
        c = c / np.linalg.norm(c, axis=1, keepdims=True)
        p = positions[start:start + size + order]
        t = tracked[start:start + size + order]
        s = stretch[start:start + size + order]
        usable = (s[:size] >= 0) & (s[:size] == s[order:order + size])
        value = np.zeros((size, joints, 3))
        for a in range(order + 1):
            usable &= t[a:a + size]
            value += c[:, a, None, None] * p[a:a + size]
        values.append(np.where(usable[..., None], value, np.nan))
    value = np.concatenate(values) if values else np.full((0, joints, 3), np.nan)
    noise = np.full((joints, 3), np.nan)
    for j in range(joints):
        v = value[:, j][np.isfinite(value[:, j, 0])]
        if len(v) >= MIN_NOISE_SAMPLES:
            noise[j] = 1.4826 * np.median(np.abs(v - np.median(v, axis=0)), axis=0)
    if np.isnan(noise).all():
        return np.full((joints, 3), MIN_NOISE_M)
    noise = np.where(np.isnan(noise), np.nanmedian(noise, axis=0), noise)
    return np.maximum(noise, MIN_NOISE_M)


def _smooth_joint(y: np.ndarray, w: np.ndarray, stretch: np.ndarray, penalty: _Penalty,
                  lam: float) -> np.ndarray:
    """(F, 3) one joint smoothed with jerk penalty ``lam``; garbage outside the stretches
    (the caller masks it)."""
    bands = penalty.bands(stretch, lam)
    # Frames outside every stretch are decoupled (no penalty row reaches them) and pinned to 0.
    bands[:, 0] += w + (stretch < 0)
    factor, info = dpbtrf(bands.T, lower=1, overwrite_ab=1)
    if info != 0:
        raise ConvertError(f"smoothing: the system is not positive definite (LAPACK info {info})")
    rhs = np.where(w > 0, y.T, 0.0) * w
    out, info = dpbtrs(factor, rhs.T, lower=1, overwrite_b=1)
    return out


def _turn_through_dropouts(positions: np.ndarray, seen: np.ndarray, times_s: np.ndarray,
                           joint_set) -> list[tuple[int, int]]:
    """Bridge each whole-skeleton drop-out of up to :data:`MAX_DROPOUT_BRIDGE_S` by
    turning the bones, in place; returns the (start, stop) frames bridged.

    Joint by joint, a smooth curve through a drop-out (no joint seen) cuts the
    corner of a turning body, and a gap too long to fill is held and then
    jumps: in a spin the solved rotations flip either way.  Instead the root
    moves in a straight line from its place before the drop-out to its place
    after; the body turns about the vertical (camera Y) at a steady rate, by
    the turn between its facing before and after that agrees best with how
    fast it was turning on either side (a spin of more than half a turn goes
    on the way it was going, not back the shorter way); and every bone turns
    at a steady rate from its direction before to its direction after, less
    that turn (spherical interpolation), its length going from one to the
    other, placed root to leaves.  Needs the skeleton seen whole on both sides.
    """
    order = joint_set.topological_order()
    root = order[0]
    pairs = _hip_and_shoulder_pairs(joint_set)
    whole = np.isfinite(positions).all(axis=(1, 2))
    bridged = []
    for start, stop in _runs(~seen.any(axis=1)):
        before, after = start - 1, stop
        if (before < 0 or after >= len(positions) or not (whole[before] and whole[after])
                or times_s[after] - times_s[before] > MAX_DROPOUT_BRIDGE_S):
            continue  # at an end of the take, or too long to know what happened: left
        u = ((times_s[start:stop] - times_s[before]) / (times_s[after] - times_s[before]))[:, None]
        turn = _turn_across(positions, whole, times_s, pairs, before, after)
        positions[start:stop, root] = (1 - u) * positions[before, root] + u * positions[after, root]
        for joint in order[1:]:
            parent = joint_set.parents[joint]
            a = positions[before, joint] - positions[before, parent]
            b = _yawed(positions[after, joint] - positions[after, parent], -turn)
            len_a, len_b = np.linalg.norm(a), np.linalg.norm(b)
            if not (len_a > MIN_BONE_M and len_b > MIN_BONE_M):
                positions[start:stop, joint] = positions[start:stop, parent] + _yawed(
                    (1 - u) * a + u * b, u[:, 0] * turn)
                continue
            a, b = a / len_a, b / len_b
            angle = float(np.arccos(np.clip(a @ b, -1.0, 1.0)))
            if angle < 1e-6:
                direction = np.broadcast_to(a, (stop - start, 3))
            else:
                direction = (np.sin((1 - u) * angle) * a + np.sin(u * angle) * b) / np.sin(angle)
            length = (1 - u) * len_a + u * len_b
            positions[start:stop, joint] = positions[start:stop, parent] + _yawed(
                direction * length, u[:, 0] * turn)
        bridged.append((start, stop))
    return bridged


def _hip_and_shoulder_pairs(joint_set) -> list[tuple[int, int]]:
    """The left/right pairs whose parent is on the midline (hips, shoulders)."""
    mirror = joint_set.mirror
    return [(j, int(mirror[j])) for j in range(len(joint_set))
            if mirror[j] > j and joint_set.parents[j] >= 0
            and mirror[joint_set.parents[j]] == joint_set.parents[j]]


def _yaw(positions: np.ndarray, pairs, frame: int) -> float:
    """The body's heading about the vertical at ``frame`` (radians), from its hip and
    shoulder lines."""
    across = sum(positions[frame, a] - positions[frame, b] for a, b in pairs)
    return float(np.arctan2(across[0], across[2]))


def _turn_across(positions: np.ndarray, whole: np.ndarray, times_s: np.ndarray, pairs,
                 before: int, after: int) -> float:
    """The turn about the vertical (radians) from frame ``before`` to ``after``: the one of
    the three candidates (the shorter way, or a full turn more either way) nearest what
    the turning rates just before and just after predict."""
    if not pairs:
        return 0.0
    shorter = float(np.angle(np.exp(1j * (_yaw(positions, pairs, after)
                                          - _yaw(positions, pairs, before)))))
    rates = []
    for a, b in ((before - TURN_RATE_FRAMES, before), (after, after + TURN_RATE_FRAMES)):
        if 0 <= a and b < len(positions) and whole[a] and whole[b] and times_s[b] > times_s[a]:
            step = np.angle(np.exp(1j * (_yaw(positions, pairs, b) - _yaw(positions, pairs, a))))
            rates.append(float(step) / (times_s[b] - times_s[a]))
    if not rates:
        return shorter
    expected = float(np.mean(rates)) * (times_s[after] - times_s[before])
    candidates = np.array([shorter - 2 * np.pi, shorter, shorter + 2 * np.pi])
    return float(candidates[np.argmin(np.abs(candidates - expected))])


def _yawed(v: np.ndarray, angle) -> np.ndarray:
    """``v`` (..., 3) turned about the vertical by ``angle`` (radians; scalar or (...,))."""
    c, s = np.cos(angle), np.sin(angle)
    out = np.array(v, dtype=np.float64, copy=True)
    out[..., 0] = v[..., 0] * c + v[..., 2] * s
    out[..., 2] = v[..., 2] * c - v[..., 0] * s
    return out


def _keep_bone_lengths(positions: np.ndarray, states: np.ndarray, filled: np.ndarray,
                       joint_set) -> None:
    """Give each guessed (filled or inferred) joint its bones' median tracked lengths, in place.

    Root to leaves, from the smoothed positions:

    - a guessed joint with everything below it guessed goes to its (already
      placed) parent plus the bone's length along the smoothed bone's direction
      (a filled forearm keeps its length and its direction);
    - a guessed joint between its placed parent and its one child, tracked, goes
      to the point at the right distance from both nearest its smoothed place (an
      elbow pulled toward the torso goes back to where shoulder and wrist put it:
      two-bone inverse kinematics, the bend's swivel kept);
    - any other guessed joint stays where the smoother put it (moving it would
      turn a tracked bone, and what the solver keeps of a bone is its direction).
    """
    guessed = filled | (states == INFERRED)
    tracked = states == TRACKED
    frames = len(positions)
    order = joint_set.topological_order()
    # Guessed with everything below it: leaves first.
    chain_end = guessed.copy()
    for joint in order[::-1]:
        for child in joint_set.children(joint):
            chain_end[:, joint] &= chain_end[:, child]
    pick = np.linspace(0, frames - 1, min(frames, NOISE_SAMPLES)).astype(np.int64)
    lengths = np.zeros(len(joint_set))
    for child in order:
        parent = joint_set.parents[child]
        if parent >= 0:
            both = tracked[pick, child] & tracked[pick, parent]
            if not both.any():
                both = ~guessed[pick, child] & ~guessed[pick, parent]
            rows = pick[both]
            lengths[child] = _median_length(positions[rows, child] - positions[rows, parent])
    # Every move first, from the smoothed positions: (joint, parent, frames, new offset
    # from the parent for an end of a chain, or the tracked child for a joint between);
    # then made root to leaves.
    moves = []
    for joint in order:
        parent = joint_set.parents[joint]
        if parent < 0 or not guessed[:, joint].any() or lengths[joint] <= MIN_BONE_M:
            continue
        fix = np.flatnonzero(chain_end[:, joint])
        bone = positions[fix, joint] - positions[fix, parent]
        length = np.sqrt(np.einsum("ij,ij->i", bone, bone))
        ok = np.isfinite(length) & (length > MIN_BONE_M)
        if ok.any():
            scale = lengths[joint] / length[ok]
            moves.append((joint, parent, fix[ok], bone[ok] * scale[:, None], None))
        children = joint_set.children(joint)
        if len(children) == 1 and lengths[children[0]] > MIN_BONE_M:
            between = np.flatnonzero(guessed[:, joint] & tracked[:, children[0]])
            if len(between):
                moves.append((joint, parent, between, None, children[0]))
    for joint, parent, fix, offset, child in moves:
        if child is None:
            positions[fix, joint] = positions[fix, parent] + offset
        else:
            positions[fix, joint] = _two_bone(positions[fix, parent], positions[fix, child],
                                              positions[fix, joint], lengths[joint],
                                              lengths[child])


def _two_bone(start: np.ndarray, end: np.ndarray, guess: np.ndarray, first_m: float,
              second_m: float) -> np.ndarray:
    """(N, 3) the middle joint of a two-bone chain from ``start`` to ``end`` (N, 3): at
    ``first_m`` from the start and ``second_m`` from the end, on the circle of such
    points the one nearest ``guess``; on the line through start and end where the
    chain cannot reach (stretched out, or folded shorter than it can), and the guess
    itself where start, end or guess is missing."""
    axis = end - start
    reach = np.sqrt(np.einsum("ij,ij->i", axis, axis))
    ok = np.isfinite(reach) & np.isfinite(guess).all(axis=1) & (reach > MIN_BONE_M)
    out = guess.copy()
    axis, reach, start_ok = axis[ok], reach[ok], start[ok]
    along = axis / reach[:, None]
    # Distance along the axis of the circle's centre, clipped to the reachable range.
    centre = np.clip((reach ** 2 + first_m ** 2 - second_m ** 2) / (2.0 * reach), -first_m, first_m)
    radius = np.sqrt(np.maximum(first_m ** 2 - centre ** 2, 0.0))
    side = guess[ok] - start_ok
    side -= np.einsum("ij,ij->i", side, along)[:, None] * along
    side_len = np.sqrt(np.einsum("ij,ij->i", side, side))
    # A guess on the axis gives no bend direction: keep it on the axis.
    bent = side_len > MIN_BONE_M
    unit = np.zeros_like(side)
    unit[bent] = side[bent] / side_len[bent, None]
    out[ok] = start_ok + centre[:, None] * along + (radius * bent)[:, None] * unit
    return out


def _median_length(bones: np.ndarray) -> float:
    """Median length of (N, 3) bone vectors, ignoring missing ones; 0 without any."""
    lengths = np.sqrt(np.einsum("ij,ij->i", bones, bones))
    lengths = lengths[np.isfinite(lengths)]
    return float(np.median(lengths)) if len(lengths) else 0.0


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) of each run of True in a 1-D mask."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1).tolist(), np.flatnonzero(edges == -1).tolist()))


def _report(track: Track, seen: np.ndarray, filled: np.ndarray, stretch: np.ndarray,
            states: np.ndarray, noise_m: np.ndarray, before_mm: float,
            after_mm: float, bridged: list[tuple[int, int]]) -> StepReport:
    frames, joints = seen.shape
    samples = int(filled.sum())
    # Each joint's filled runs; time where some joint is filled for long enough gets a mark.
    stretches = 0
    long_fill = np.zeros(frames, bool)
    # A long gap: a frame interval within a joint's samples that no stretch spans.
    broken = np.zeros(max(0, frames - 1), bool)
    for j in range(joints):
        runs = _runs(filled[:, j])
        stretches += len(runs)
        for start, stop in runs:
            if stop - start >= FILL_MARK_MIN_FRAMES:
                long_fill[start:stop] = True
        samples_j = np.flatnonzero(seen[:, j])
        if len(samples_j):
            first, last = samples_j[0], samples_j[-1]
            s = stretch[first:last + 1, j]
            broken[first:last] |= (s[:-1] != s[1:]) | (s[:-1] < 0)
    marks = tuple((start, "filled") for start, _ in _runs(long_fill))
    long_gaps = _runs(broken)
    long_gap_s = float(sum(track.times_s[stop] - track.times_s[start] for start, stop in long_gaps))
    percent = 100.0 * samples / max(1, frames * joints)
    parts = []
    if samples:
        parts.append(f"{stretches} gaps filled ({samples} joint-samples, {percent:.1f} %)")
    if bridged:
        bridged_s = float(sum(track.times_s[stop] - track.times_s[start - 1]
                              for start, stop in bridged))
        parts.append(f"{len(bridged)} drop-out{'s' if len(bridged) != 1 else ''} of the whole "
                     f"skeleton bridged by turning ({bridged_s:.1f} s)")
    if long_gaps:
        parts.append(f"{len(long_gaps)} long gap{'s' if len(long_gaps) != 1 else ''} left "
                     f"({long_gap_s:.1f} s)")
    if seen.any():
        parts.append(f"jitter {before_mm:.1f} -> {after_mm:.1f} mm RMS")
    return StepReport(
        step="smooth", summary="; ".join(parts),
        figures={"filled_samples": float(samples), "filled_percent": percent,
                 "filled_stretches": float(stretches), "long_gaps": float(len(long_gaps)),
                 "long_gap_s": long_gap_s,
                 "dropouts_bridged": float(len(bridged)),
                 "inferred_samples": float(np.count_nonzero(states == INFERRED)),
                 "noise_mm": 1000.0 * float(np.median(noise_m)),
                 "jitter_before_mm": before_mm, "jitter_after_mm": after_mm},
        marks=marks)

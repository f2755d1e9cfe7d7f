"""Uniform timing and missing data: one dancer of a motion on a regular time grid.

A sensor delivers frames at an uneven rate (jitter, dropped frames, holes of
seconds in some datasets) and loses joints now and then.  BVH needs one
frame time and a value for every joint in every frame, so
:func:`resample_body` puts one body slot on the grid

    t_k = t_0 + k / fps,   k = 0 .. T-1,   T = max(1, round(duration_s * fps))

(``t_0`` is the motion's first timestamp and ``duration_s`` already counts
the last frame's own length), so the BVH lasts as long as the recording, to
within a frame, whatever the gaps.

Per joint, a grid time takes its value from the joint's own observed
samples (TRACKED or INFERRED, finite, in a frame where the slot holds a
body) that bracket it:

- *observed*: the grid time falls on a sample, or between samples of
  consecutive frames of the recording spaced like ordinary frames; linear
  interpolation in time.  Only these samples are ``valid``.
- *interpolated*: the bracketing samples are at most ``max_gap_s`` apart but
  the joint was missing in between (missing frames, or an unusually long
  frame interval); linear interpolation, reported as filled.
- *held*: the bracketing samples are more than ``max_gap_s`` apart, or the
  grid time is before the joint's first or after its last observation; the
  previous observed value (the first one before the first observation) is
  held.  A held grid time within one nominal frame after its sample still
  lies in that sample's own frame and counts as observed.
- *never seen*: the joint is never observed; it is placed at its parent's
  filled position (a zero-length bone, which the solvers must accept).

A body whose root and the root's children are never observed together in
any frame has no usable skeleton: :class:`ConvertError`.

Shapes, with a concrete example (MSRC-12 ``P1_1_1_p06.csv``, 37.2 s, resampled
at 30 fps)::

    times_s           (T,)        (1115,)        float64, seconds on the motion's clock
    positions_m       (T, J, 3)   (1115, 20, 3)  float64, camera-space metres, finite; a
                                                 view of (J, 3, T) storage (components first,
                                                 as the solvers use them)
    valid             (T, J)      (1115, 20)     bool, True where observed (not filled)
    orientations_abs  (T, J, 4)   optional float64 quaternion (x, y, z, w), NaN where none
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from convert.errors import ConvertError
from convert.limits import MAX_FRAME_TIME_S, MIN_FRAME_TIME_S  # noqa: F401 (part of this module's interface)
from convert.motion import NOT_TRACKED, Motion
from convert.rotations import quat_valid
from convert.skeleton import JointSet

# Grid times this close to a sample (seconds) fall on it; absorbs the rounding
# of t_0 + k / fps against timestamps computed another way.
_TIME_EPS_S = 1e-9

# A frame interval longer than this many typical intervals means frames were
# dropped there: samples across it are interpolated, not observed.
_DROPPED_FRAME_FACTOR = 1.5

_OBSERVED, _INTERPOLATED, _HELD = 0, 1, 2

MAX_GAP_S = 0.5
"""The longest gap (seconds) filled by interpolation; longer ones are held and reported.
Cleanup's gap filling (:mod:`convert.cleanup.smooth`) uses the same limit."""

MAX_CLOCK_JUMP_S = 3600.0
# How much longer than its frames at its nominal rate a recording's times may
# span (dropped frames, a slower real rate) before the excess must be gaps,
# and how long those gaps may add up to: a clock thrown ahead never sizes a grid.
_MAX_STRETCH = 10.0


@dataclass(frozen=True, eq=False)
class FillReport:
    """How much of one dancer's resampled motion was filled, per joint.

    ``interpolated`` and ``held`` are (J,) int counts of the ``n_samples``
    grid times of each joint; ``never_seen`` is (J,) bool, for joints never
    observed in the whole take (all their samples copy the parent's position
    and count neither as interpolated nor as held).
    """

    body: int
    joint_names: tuple[str, ...]
    n_samples: int
    interpolated: np.ndarray
    held: np.ndarray
    never_seen: np.ndarray

    @property
    def fractions(self) -> dict[str, float]:
        """Fractions of all joint samples: observed, interpolated, held, never_seen (sum 1)."""
        total = max(self.n_samples * len(self.joint_names), 1)
        never = int(np.count_nonzero(self.never_seen)) * self.n_samples
        interpolated = int(self.interpolated.sum())
        held = int(self.held.sum())
        return {"observed": (total - interpolated - held - never) / total,
                "interpolated": interpolated / total, "held": held / total,
                "never_seen": never / total}

    @property
    def filled_fraction(self) -> float:
        """Fraction of joint samples that are not observed values."""
        return 1.0 - self.fractions["observed"]

    @property
    def never_seen_names(self) -> list[str]:
        return [self.joint_names[j] for j in np.flatnonzero(self.never_seen)]

    def summary(self) -> str:
        """One line, e.g. ``filled 1.9% of joint samples: 0.4% interpolated, 1.5% held; never seen: none``."""
        f = self.fractions
        never = self.never_seen_names
        if never:
            seen = (f"never seen: {', '.join(never)} ({100 * f['never_seen']:.1f}%, placed at "
                    "their parents: zero-length bones)")
        else:
            seen = "never seen: none"
        return (f"filled {100 * self.filled_fraction:.1f}% of joint samples: "
                f"{100 * f['interpolated']:.1f}% interpolated, {100 * f['held']:.1f}% held; {seen}")

    def to_json(self) -> dict:
        """A JSON-able dict: totals, fractions and per-joint counts."""
        return {
            "body": self.body,
            "samples": self.n_samples,
            "fractions": self.fractions,
            "never_seen": self.never_seen_names,
            "joints": {name: {"interpolated": int(self.interpolated[j]), "held": int(self.held[j]),
                              "never_seen": bool(self.never_seen[j])}
                       for j, name in enumerate(self.joint_names)},
            "summary": self.summary(),
        }


@dataclass(frozen=True, eq=False)
class Resampled:
    """One dancer on a uniform grid (shapes in the module docstring).

    ``fps`` is the grid's rate; ``body`` the motion's body slot.
    """

    joint_set: JointSet
    body: int
    fps: float
    times_s: np.ndarray
    positions_m: np.ndarray
    valid: np.ndarray
    orientations_abs: np.ndarray | None
    report: FillReport

    @property
    def frame_time_s(self) -> float:
        return 1.0 / self.fps

    @property
    def n_frames(self) -> int:
        return self.times_s.shape[0]


def core_joints(joint_set: JointSet) -> np.ndarray:
    """The joints a usable skeleton needs seen together once: the roots and their children."""
    roots = joint_set.roots
    return np.flatnonzero(np.isin(np.arange(len(joint_set)), roots)
                          | np.isin(joint_set.parents, roots))


def observed_joints(motion: Motion, body: int) -> np.ndarray:
    """(frames, joints) bool: tracked or inferred, finite, in a frame where slot ``body`` holds a dancer."""
    return (np.isfinite(motion.positions_m[:, body]).all(axis=-1)
            & (motion.states[:, body] != NOT_TRACKED)
            & (motion.body_ids[:, body] != 0)[:, None])


def dancers(motion: Motion) -> list[int]:
    """Body slots holding a dancer with a usable skeleton in at least one frame.

    Usable: the slot holds a body and the root and all its children are
    observed in the same frame.
    """
    core = core_joints(motion.joint_set)
    return [b for b in range(motion.n_bodies)
            if observed_joints(motion, b)[:, core].all(axis=1).any()]


def resample_body(motion: Motion, body: int, *, fps: float = 30.0,
                  max_gap_s: float = MAX_GAP_S) -> Resampled:
    """Body slot ``body`` of ``motion`` on a uniform ``fps`` grid, gaps filled (module docstring).

    Raises :class:`ConvertError` if the slot has no usable skeleton.
    """
    if not (np.isfinite(fps) and fps > 0):
        raise ConvertError(f"the frame rate must be a positive number, not {fps}")
    if not max_gap_s >= 0:
        raise ConvertError(f"the longest interpolated gap must not be negative, not {max_gap_s}")
    if not 0 <= body < motion.n_bodies:
        raise ConvertError(f"no body slot {body} (the take has {motion.n_bodies})",
                           path=motion.meta.get("source"))
    observed = observed_joints(motion, body)
    _require_usable(motion, body, observed)
    check_clock(motion)

    js = motion.joint_set
    n_joints = len(js)
    n_grid = max(1, round(motion.duration_s * fps))
    times_s = motion.times_s[0] + np.arange(n_grid) / fps
    sample_times = motion.times_s
    steps = np.diff(sample_times)
    steps = steps[steps > 0]
    typical_step_s = float(np.median(steps)) if steps.size else motion.frame_time_s
    gap = _Gaps(max_gap_s, _DROPPED_FRAME_FACTOR * typical_step_s, motion.frame_time_s)

    # Components first (joints, 3, T): each coordinate of a joint is one
    # contiguous array here and in the solvers; positions_m is its (T, J, 3) view.
    filled = np.empty((n_joints, 3, n_grid))
    kind = np.full((n_grid, n_joints), _OBSERVED, dtype=np.int8)
    never_seen = ~observed.any(axis=0)
    source = motion.positions_m[:, body]
    # Joints observed in the same frames (usually all of them) share one bracketing.
    packed = np.ascontiguousarray(np.packbits(observed, axis=0).T)
    groups: dict[bytes, list[int]] = {}
    for j in np.flatnonzero(~never_seen):
        groups.setdefault(packed[j].tobytes(), []).append(int(j))
    for joints in groups.values():
        frames = np.flatnonzero(observed[:, joints[0]])
        left, right, weight, kind_g = gap.bracket(sample_times, frames, times_s)
        kind[:, joints] = kind_g[:, None]
        at = frames[left]
        lerp = weight != 0
        for j in joints:
            p = np.ascontiguousarray(source[:, j].T, dtype=np.float64)
            filled[j] = p[:, at]
            if lerp.any():
                p_left = filled[j][:, lerp]
                filled[j][:, lerp] = p_left + weight[lerp] * (p[:, frames[right[lerp]]] - p_left)
    for j in js.topological_order():
        if never_seen[j]:
            # The parent is filled first (topological order); core joints are
            # never here, so a root always has a value.
            filled[j] = filled[js.parents[j]]
    positions_m = filled.transpose(2, 0, 1)
    valid = (kind == _OBSERVED) & ~never_seen

    orientations = None
    if motion.orientations_abs is not None:
        orientations = _resample_orientations(motion, body, sample_times, times_s, gap)

    report = FillReport(body=body, joint_names=js.names, n_samples=n_grid,
                        interpolated=np.count_nonzero((kind == _INTERPOLATED) & ~never_seen, axis=0),
                        held=np.count_nonzero((kind == _HELD) & ~never_seen, axis=0),
                        never_seen=never_seen)
    return Resampled(joint_set=js, body=body, fps=float(fps), times_s=times_s,
                     positions_m=positions_m, valid=valid, orientations_abs=orientations,
                     report=report)


@dataclass(frozen=True)
class _Gaps:
    """The rules that class a grid time by the samples around it.

    ``max_gap_s``: longest interval interpolated; ``dropped_s``: a frame
    interval longer than this lost frames; ``own_frame_s``: how long a held
    sample's own frame lasts (the nominal frame time, as in ``duration_s``).
    """

    max_gap_s: float
    dropped_s: float
    own_frame_s: float

    def bracket(self, sample_times: np.ndarray, frames: np.ndarray, grid: np.ndarray):
        """Interpolation between the samples ``frames`` (sorted frame indices) of one joint.

        Returns ``(left, right, weight, kind)``, each (T,): indices into
        ``frames`` of the samples on either side of each grid time, the
        weight of the right one, and the _OBSERVED/_INTERPOLATED/_HELD class.
        """
        t = sample_times[frames]
        last = len(frames) - 1
        # 'right' puts the grid time after every sample at the same time, so
        # duplicate timestamps never give a zero-length interval.
        i = np.searchsorted(t, grid + _TIME_EPS_S, side="right") - 1
        before, after = i < 0, i >= last
        left = np.clip(i, 0, last)
        right = np.clip(i + 1, 0, last)
        interval = t[right] - t[left]
        since = grid - t[left]
        long_gap = interval > self.max_gap_s
        interpolate = ~(before | after | long_gap)
        weight = np.zeros(grid.shape)
        weight[interpolate] = np.clip(since[interpolate] / interval[interpolate], 0.0, 1.0)

        at_sample = np.abs(since) <= _TIME_EPS_S
        consecutive = (frames[right] - frames[left] == 1) & (interval <= self.dropped_s)
        own_frame = ~before & (since < self.own_frame_s - _TIME_EPS_S)
        kind = np.full(grid.shape, _INTERPOLATED, dtype=np.int8)
        kind[~interpolate] = _HELD
        kind[interpolate & (at_sample | consecutive)] = _OBSERVED
        kind[~interpolate & own_frame] = _OBSERVED
        return left, right, weight, kind


def _resample_orientations(motion: Motion, body: int, sample_times: np.ndarray,
                           grid: np.ndarray, gap: _Gaps) -> np.ndarray:
    """(T, J, 4) xyzw: slerp across short gaps, held across long ones, NaN for a joint without any."""
    Q = motion.orientations_abs[:, body].astype(np.float64)
    usable = quat_valid(Q) & (motion.body_ids[:, body] != 0)[:, None]
    out = np.full((grid.shape[0], Q.shape[1], 4), np.nan)
    for j in np.flatnonzero(usable.any(axis=0)):
        frames = np.flatnonzero(usable[:, j])
        left, right, weight, _ = gap.bracket(sample_times, frames, grid)
        q = Rotation.from_quat(Q[frames, j])
        q_left, q_right = q[left], q[right]
        step = (q_left.inv() * q_right).as_rotvec()
        out[:, j] = (q_left * Rotation.from_rotvec(weight[:, None] * step)).as_quat()
    return out


def check_clock(motion: Motion) -> None:
    """Raise a located ConvertError unless ``motion``'s clock can size a grid.

    The nominal frame time must lie in [MIN_FRAME_TIME_S, MAX_FRAME_TIME_S];
    the times must be finite (Motion itself refuses times that go back);
    and they may span no more than ``_MAX_STRETCH`` times the frames at
    their nominal rate plus ``MAX_CLOCK_JUMP_S`` (an hour of gaps).  Whatever a reader let through,
    nothing is allocated from a clock the frames cannot justify.
    """
    source = motion.meta.get("source")
    frame_time_s = motion.frame_time_s
    if not MIN_FRAME_TIME_S <= frame_time_s <= MAX_FRAME_TIME_S:
        raise ConvertError(f"nominal frame time {frame_time_s:.6g} s ({motion.fps_nominal:.6g} fps) is "
                           f"outside {MIN_FRAME_TIME_S:g} to {MAX_FRAME_TIME_S:g} s", path=source)
    times_s = motion.times_s
    bad = np.flatnonzero(~np.isfinite(times_s))
    if bad.size:
        raise ConvertError(f"time is {times_s[bad[0]]} ({bad.size} such frames)", path=source,
                           where=f"frame {bad[0]}")
    span_s = float(times_s[-1] - times_s[0])
    justified_s = _MAX_STRETCH * motion.n_frames * frame_time_s + MAX_CLOCK_JUMP_S
    if span_s > justified_s:
        k = int(np.argmax(np.diff(times_s))) + 1
        raise ConvertError(f"the times span {span_s:.6g} s, more than {motion.n_frames} frames at "
                           f"{motion.fps_nominal:g} fps can justify; the largest jump is "
                           f"{times_s[k] - times_s[k - 1]:.6g} s, into this frame", path=source,
                           where=f"frame {k}")


def _require_usable(motion: Motion, body: int, observed: np.ndarray) -> None:
    """Raise ConvertError naming what is missing if no frame has the core joints observed."""
    source = motion.meta.get("source")
    if motion.n_frames == 0:
        raise ConvertError("no usable skeleton: the take has no frames", path=source)
    core = core_joints(motion.joint_set)
    if observed[:, core].all(axis=1).any():
        return
    names = [motion.joint_set.names[j] for j in core]
    if not observed.any():
        raise ConvertError(f"no usable skeleton: body slot {body} has no tracked joint in any of "
                           f"its {motion.n_frames} frames (all joints missing or zero)", path=source)
    never = [motion.joint_set.names[j] for j in core if not observed[:, j].any()]
    detail = f"{', '.join(never)} never tracked" if never else "never all in the same frame"
    raise ConvertError(f"no usable skeleton: body slot {body} needs {', '.join(names)} tracked "
                       f"together in at least one frame ({detail})", path=source)

"""Motion cleanup: one dancer's recording made true to the dancer, not to the sensor's noise.

The sensor is not the dancer: a Kinect swaps left and right when the dancer
faces away, throws a joint away for a few frames, stretches bones, jitters
by centimetres and lets feet skate.  Cleanup runs on one dancer's samples
before the solver (:func:`convert.pipeline.convert_body` with
``clean=True``); every step is a pure function from a :class:`Track` to a
cleaned :class:`Track` and a :class:`StepReport` of what it changed, one job
per module:

1. :mod:`convert.cleanup.swaps`: left/right label swaps undone (whole body
   and single limbs), the facing direction kept through full turns.
2. :mod:`convert.cleanup.glitches`: joints that jump away for a few frames
   and come back, found and removed (they become gaps).
3. :mod:`convert.cleanup.smooth`: gaps and inferred joints weighted by their
   tracking state, short gaps filled, jitter removed without losing fast dance.
4. :mod:`convert.cleanup.floor`: the floor found and levelled to height 0.
5. :mod:`convert.cleanup.contact`: planted feet held still (no skating).

:func:`clean_track` runs them in that order.  The take file always keeps the
raw frames; cleanup only changes what is converted.

Shapes, with a concrete example (MSRC-12 ``P1_1_1_p06.csv``, one dancer)::

    times_s       (F,)        (1027,)        float64 seconds, increasing (gaps kept)
    positions_m   (F, J, 3)   (1027, 20, 3)  float64 camera-space metres, NaN where missing
    states        (F, J)      (1027, 20)     int8 0 missing / 1 inferred / 2 tracked
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from convert.errors import ConvertError
from convert.motion import NOT_TRACKED, Motion
from convert.skeleton import JointSet


@dataclass(frozen=True, eq=False)
class Track:
    """One dancer's samples, as every cleanup step takes and returns them.

    ``positions_m`` (F, J, 3) float64 camera space (X to the sensor's left,
    Y up, Z away), NaN where a joint is missing; ``states`` (F, J) int8, 0
    where positions are NaN; ``times_s`` (F,) float64 increasing, the
    recording's own times (gaps and jitter kept); ``orientations_abs``
    (F, J, 4) quaternions (x, y, z, w) or None; ``floor_plane`` (4,) the
    sensor's floor ``a x + b y + c z + d = 0`` (camera space, unit normal
    pointing up) when the take has one, else None.
    """

    joint_set: JointSet
    times_s: np.ndarray
    positions_m: np.ndarray
    states: np.ndarray
    orientations_abs: np.ndarray | None = None
    floor_plane: np.ndarray | None = None

    def __post_init__(self):
        f, j = len(self.times_s), len(self.joint_set)
        if self.positions_m.shape != (f, j, 3) or self.states.shape != (f, j):
            raise ConvertError(f"a track of {f} frames and {j} joints needs positions_m "
                               f"({f}, {j}, 3) and states ({f}, {j}), got "
                               f"{self.positions_m.shape} and {self.states.shape}")

    @property
    def n_frames(self) -> int:
        return len(self.times_s)

    @property
    def seen(self) -> np.ndarray:
        """(F, J) bool: observed (finite and not NOT_TRACKED)."""
        return np.isfinite(self.positions_m).all(axis=-1) & (self.states != NOT_TRACKED)

    def replace(self, **changes) -> "Track":
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True)
class StepReport:
    """What one step changed.

    ``summary`` is one line for the CLI and the app ("3 swaps undone (2
    whole-body, 1 leg)"); ``figures`` the same as numbers, for tests and
    benchmarks; ``marks`` (frame index, what) pairs for the review timeline,
    one per repair (a swap's first frame, a glitch's frames);
    ``frame_change`` (4, 4), for a step that moves the whole take (levelling
    the floor), the rigid change ``p_out = R p_in + t`` it applied, so that a
    view can show raw and cleaned joints in one frame.
    """

    step: str
    summary: str
    figures: dict[str, float] = field(default_factory=dict)
    marks: tuple[tuple[int, str], ...] = ()
    frame_change: np.ndarray | None = None


Step = Callable[[Track], "tuple[Track, StepReport]"]


@dataclass(frozen=True)
class CleanupReport:
    """The reports of every step, in order."""

    steps: tuple[StepReport, ...]

    def summary(self) -> str:
        """One line: each step's summary, ``; ``-joined."""
        return "; ".join(s.summary for s in self.steps if s.summary)

    @property
    def marks(self) -> list[tuple[int, str]]:
        """Every repair's (frame index, what), in frame order."""
        return sorted((m for s in self.steps for m in s.marks), key=lambda m: m[0])

    @property
    def frame_change(self) -> np.ndarray:
        """(4, 4) the rigid change of frame the steps applied to the whole take, composed
        (the identity when none did): ``p_cleaned ~ R p_raw + t``."""
        total = np.eye(4)
        for s in self.steps:
            if s.frame_change is not None:
                total = s.frame_change @ total
        return total

    def figure(self, step: str, name: str, default: float = 0.0) -> float:
        for s in self.steps:
            if s.step == step:
                return s.figures.get(name, default)
        return default


def track_of(motion: Motion, body: int) -> Track:
    """Body slot ``body`` of ``motion`` as a Track (float64 copies; frames where the slot
    holds no dancer count as missing)."""
    positions = motion.positions_m[:, body].astype(np.float64)
    states = motion.states[:, body].copy()
    empty = motion.body_ids[:, body] == 0
    positions[empty] = np.nan
    states[empty] = NOT_TRACKED
    states[~np.isfinite(positions).all(axis=-1)] = NOT_TRACKED
    positions[states == NOT_TRACKED] = np.nan
    orientations = (None if motion.orientations_abs is None
                    else motion.orientations_abs[:, body].astype(np.float64))
    floor = None
    if motion.floor_planes is not None:
        planes = motion.floor_planes[np.isfinite(motion.floor_planes).all(axis=1)]
        # An SDK writes (0, 0, 0, 0) when it has no floor: only real normals count.
        planes = planes[np.linalg.norm(planes[:, :3], axis=1) > 0.5]
        if len(planes):
            floor = np.median(planes, axis=0).astype(np.float64)
    return Track(joint_set=motion.joint_set, times_s=np.asarray(motion.times_s, dtype=np.float64),
                 positions_m=positions, states=states, orientations_abs=orientations,
                 floor_plane=floor)


def default_steps(*, max_gap_s: float | None = None) -> tuple[Step, ...]:
    """The steps :func:`clean_track` runs, in order (imported here so that each module
    stays importable on its own); ``max_gap_s``, the longest gap filled, goes to the
    smoothing step (default: its own, the resampler's limit)."""
    from convert.cleanup import contact, floor, glitches, smooth, swaps

    smoothing = (smooth.smooth_track if max_gap_s is None
                 else functools.partial(smooth.smooth_track, max_gap_s=max_gap_s))
    return (swaps.undo_swaps, glitches.remove_glitches, smoothing,
            floor.level_floor, contact.hold_planted_feet)


def clean_track(track: Track, *, steps: tuple[Step, ...] | None = None) -> tuple[Track, CleanupReport]:
    """Run ``steps`` (default: :func:`default_steps`) on ``track``; the cleaned track and
    what each step did."""
    reports = []
    for step in steps if steps is not None else default_steps():
        track, report = step(track)
        reports.append(report)
    return track, CleanupReport(tuple(reports))


def clean_bodies(motion: Motion, bodies: list[int], *, max_gap_s: float | None = None
                 ) -> list[tuple[Motion, CleanupReport]]:
    """:func:`clean_body` for each of ``bodies`` with the default steps, on one floor:
    the floor is found over all the dancers' smoothed feet and every dancer is
    levelled to it, so that a duet's BVH files share their ground.  Returns
    ``(cleaned one-slot motion, report)`` per body, in order."""
    from convert.cleanup import floor

    steps = default_steps(max_gap_s=max_gap_s)
    at = next((i for i, step in enumerate(steps)
               if getattr(step, "func", step) is floor.level_floor), None)
    if at is None or len(bodies) < 2:
        return [clean_body(motion, body, steps=steps) for body in bodies]
    tracks, reports = [], []
    for body in bodies:
        track, report = clean_track(track_of(motion, body), steps=steps[:at])
        tracks.append(track)
        reports.append(report)
    # One track of every dancer's frames after another, a second apart in time (speeds
    # stay the dancers' own), for the floor under all of them.
    starts = np.cumsum([0.0] + [t.times_s[-1] - t.times_s[0] + 1.0 for t in tracks[:-1]])
    together = Track(joint_set=motion.joint_set,
                     times_s=np.concatenate([t.times_s - t.times_s[0] + start
                                             for t, start in zip(tracks, starts)]),
                     positions_m=np.concatenate([t.positions_m for t in tracks]),
                     states=np.concatenate([t.states for t in tracks]),
                     floor_plane=tracks[0].floor_plane)
    shared = floor.find_floor(together)
    level = functools.partial(floor.level_floor, floor=shared) if shared is not None else steps[at]
    done = []
    for body, track, report in zip(bodies, tracks, reports):
        track, rest = clean_track(track, steps=(level, *steps[at + 1:]))
        done.append((_as_motion(motion, body, track), CleanupReport(report.steps + rest.steps)))
    return done


def clean_body(motion: Motion, body: int, *, steps: tuple[Step, ...] | None = None,
               max_gap_s: float | None = None) -> tuple[Motion, CleanupReport]:
    """Body slot ``body`` of ``motion`` cleaned, as a one-slot Motion on the same frames
    (frame i is the same recorded frame), and what each step did.

    The frames where the slot held nobody stay empty; frame values and
    metadata are kept; the floor plane is the cleaned track's (after
    levelling, y = 0); hierarchical orientations are dropped (they describe
    the raw joints).  ``steps`` as in :func:`clean_track`; ``max_gap_s`` for
    the default steps (:func:`default_steps`).
    """
    if steps is None and max_gap_s is not None:
        steps = default_steps(max_gap_s=max_gap_s)
    track, report = clean_track(track_of(motion, body), steps=steps)
    return _as_motion(motion, body, track), report


def _as_motion(motion: Motion, body: int, track: Track) -> Motion:
    """Body slot ``body`` of ``motion`` replaced by ``track``, as a one-slot Motion."""
    seen = track.seen
    positions = np.where(seen[..., None], track.positions_m, np.nan).astype(np.float32)
    states = np.where(seen, track.states, NOT_TRACKED).astype(np.int8)
    body_ids = _held_ids(motion.body_ids[:, body], seen.any(axis=1))
    orientations = None
    if motion.orientations_abs is not None and track.orientations_abs is not None:
        orientations = track.orientations_abs[:, None].astype(np.float32)
    floor_planes = None
    if track.floor_plane is not None:
        floor_planes = np.tile(track.floor_plane, (motion.n_frames, 1)).astype(np.float32)
    # Hierarchical orientations are relative to a parent the cleanup may have swapped,
    # levelled or bent: they no longer describe the cleaned joints, so they go.
    return dataclasses.replace(
        motion, positions_m=positions[:, None], states=states[:, None], body_ids=body_ids[:, None],
        orientations_abs=orientations, orientations_hier=None, floor_planes=floor_planes)


def corrections(motion: Motion, body: int, cleaned: Motion) -> dict:
    """How far cleanup moved one dancer's joints from what was recorded, over the samples
    seen in both: ``{"samples", "mean_mm", "p99_mm", "max_mm", "moved_over_1cm"}``
    (``moved_over_1cm`` a fraction).  ``cleaned`` is :func:`clean_body`'s motion for
    ``body``; a levelled floor counts as a correction, as it is one."""
    raw = track_of(motion, body)
    done = track_of(cleaned, 0)
    both = raw.seen & done.seen
    moved_mm = 1000.0 * np.linalg.norm(done.positions_m[both] - raw.positions_m[both], axis=-1)
    if moved_mm.size == 0:
        return {"samples": 0, "mean_mm": 0.0, "p99_mm": 0.0, "max_mm": 0.0, "moved_over_1cm": 0.0}
    return {"samples": int(moved_mm.size), "mean_mm": float(moved_mm.mean()),
            "p99_mm": float(np.percentile(moved_mm, 99)), "max_mm": float(moved_mm.max()),
            "moved_over_1cm": float(np.mean(moved_mm > 10.0))}


def _held_ids(ids: np.ndarray, present: np.ndarray) -> np.ndarray:
    """(F,) the slot's body id where cleanup left the dancer ``present``, else 0; a
    frame cleanup filled where the sensor had lost the body (id 0) takes the id of the
    dancer seen last (else next): the resampler counts a frame by its id."""
    ids = np.asarray(ids)
    known = np.flatnonzero(ids != 0)
    out = np.zeros_like(ids)
    if len(known) == 0:
        return out
    nearest = known[np.clip(np.searchsorted(known, np.arange(len(ids)), side="right") - 1, 0, None)]
    out[present] = ids[nearest[present]]
    return out

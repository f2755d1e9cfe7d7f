"""Glitches removed: joints that jump away for a few frames and come back.

A Kinect loses a hand or a foot for 1-5 frames and reports it somewhere else,
often still marked TRACKED.  Those samples are set missing (NaN, state 0), so
that :mod:`convert.cleanup.smooth` fills them from the good frames around, as
it fills any short gap; this step fills nothing itself.

Method, per joint, parents before children.  A *run* of 1 to
``MAX_GLITCH_FRAMES`` samples between two seen *anchors* (the samples just
before and after) is a glitch when

1. every sample of the run lies further than the joint's threshold from the
   straight path between the anchors (their chord, in time): the joint left
   its path and came back.  The threshold is ``MIN_JUMP_M``, or more for a
   noisy joint (``NOISE_FACTOR`` times its median distance from its
   neighbours' chord over the take).  Each anchor must lie on the path beyond
   it (the chord from the other anchor to the sample past it), or the anchor
   is the glitch and the run its neighbour; and
2. that excursion is not the dancer's:

   - it needs more acceleration than a body gives (``MAX_ACCELERATION_M_S2``:
     a path whose acceleration stays below ``A`` keeps within ``A s (T - s) / 2``
     of its chord, ``s`` seconds into a chord of ``T``), or
   - the bone to the joint's parent breaks in every sample of the run: its
     length off the anchors' by more than ``BONE_TOLERANCE`` (or several times
     the bone's own change between frames), or its direction off the anchors'
     by more than a body's angular acceleration allows
     (``MAX_ANGULAR_ACCELERATION_RAD_S2``, at most ``MAX_TURN_DEG``); or all
     the joint's bones to its children break so (it left them behind); or
   - its parent is a glitch over the whole run and the joint left its path too.

   But a joint whose parent (no glitch found) jumped too, by half the joint's
   jump or more, is left alone: which of them is off is not known, and filling
   the joint alone would turn its bone round.  Once a joint is taken, each
   child that jumped too (half the parent's jump or more) goes with it (a
   wrist's hand, an ankle's foot), for the same reason.

Runs furthest off their chord are taken first, and a run anchored on a glitch
already taken is not one.  Fast dance passes: a kick or a head flick is fast
but keeps its bones and stays within a body's acceleration.  Only runs whose
first sample is off its neighbours' chord by half the threshold are examined,
so the work is vectorised over a few per cent of the samples.  A run's
anchors are at most ``MAX_GLITCH_FRAMES`` + 1.5 sensor frames apart in time,
so that each removal leaves a gap the smoothing fills: in a recording sparser
than the sensor (UTKinect keeps 5-7 samples a second) a sample is not a glitch.

Measured (the figures of ``tests/test_cleanup_glitches.py``).  The clean CMU
truth of ``tests/kinect_sim.py`` (walks with hops and added pirouettes, salsa
with spins) needs at most 141 m/s^2 and 558 rad/s^2 over a one-frame chord:
none of its samples is removed, nor a kick at 8 m/s or a head flick.  In the
bundled demo take only the CMU capture's own jumps go (the lead's feet at 5.1
and 5.9 s).  Of the simulator's glitches (its four profiles x four motions x
three seeds, swaps off) 77 % of the samples are removed, and 36 samples it
did not throw (1 % as many; mostly children that moved with a thrown
parent); most of the glitches missed move a joint with its child while their
bone stays within 20 % and 45 degrees.  The real recordings lose 0-1.3 % of
their samples: MSRC-12 5-30 glitches a minute, PRECOG 9-86, UTKinect 1-5,
MSR Action3D 0-75, Labanotation 0-89, KERAAL 38-177; converted with the whole
cleanup they turn 21 local rotations by more than 90 degrees in a frame where
the exact conversion turns 150 (26 without this step).
"""

from __future__ import annotations

import numpy as np

from convert.cleanup import StepReport, Track
from convert.motion import NOT_TRACKED
from convert.timing import MAX_GAP_S

STEP = "glitches"

# The longest glitch: a Kinect's lost joint comes back within 1-5 of its frames (the issue),
# at 30 a second, so a run's anchors are at most that and a half apart in time, and close
# enough for the smoothing to fill the gap it leaves (MAX_GAP_S).  A recording's own samples
# may be sparser: UTKinect keeps 5-7 a second, where a removed sample leaves a gap of a third
# of a second or more; taking those as glitches put 3-14 more rotation jumps over 90 degrees
# into each UTKinect BVH.
MAX_GLITCH_FRAMES = 5
SENSOR_FPS = 30.0
# A smaller excursion is jitter, the smoothing's job (metres).  At 6 cm MSRC-12's flickering
# bone lengths (a forearm of 21 or 28 cm from one frame to the next) count 65 glitches a
# minute, at 8 cm 20; the simulator's glitches (10 cm and more) are found alike at 6-10 cm.
MIN_JUMP_M = 0.08
# A joint's threshold is at least this many times its median distance from its neighbours'
# chord (Gaussian jitter stays within 3 times it; the bone and body tests below then decide).
NOISE_FACTOR = 5.0
# A human joint's acceleration (m/s^2): over a one-frame chord the clean CMU truth needs at
# most 141 (a hop's landing in 131_01); 40 % above.  A glitch of a frame must then throw the
# joint 11 cm at 30 frames a second to be impossible; smaller or longer ones need the bones.
MAX_ACCELERATION_M_S2 = 200.0
# A bone breaks when its length is off its anchors' by this fraction (the truth's bones keep
# theirs; the simulator's breathe by 3-12 % over seconds, which the anchors follow), or this
# many times the bone's median change of length between frames, whichever is more...
BONE_TOLERANCE = 0.2
BONE_NOISE_FACTOR = 4.0
# ...or its direction is off the anchors' by more than a body's angular acceleration allows
# (``alpha s (T - s) / 2`` at ``s`` into a chord of ``T``, as for positions) and at most
# MAX_TURN_DEG, and more than this many times its median turn between frames, in every sample
# of the run.  In the clean CMU truth no bone's run stays further off than 12 degrees over 1
# frame, 22 over 2 (18 and 29 for a foot, its landings) and 41 over 1-5 (a foot; other bones
# 28): 600 rad/s^2 and 45 degrees bound them all.
MAX_ANGULAR_ACCELERATION_RAD_S2 = 600.0
MAX_TURN_DEG = 45.0
TURN_NOISE_FACTOR = 6.0
# A candidate's first sample is off its neighbours' chord by this fraction of the threshold
# (a glitch's first sample is off by half its jump at least, as the next may be one too).
SCREEN_FRACTION = 0.5
# A joint whose parent jumped by this share of its own jump or more is not taken alone: the
# parent may be the one off (KERAAL: a wrist thrown 7.5 cm, under MIN_JUMP_M, its hand 10).
PARENT_SHARE = 0.5
# A run's anchor lies on the path beyond it within this fraction of the run's excursion:
# at 1 the simulator's glitch samples go 80 % (76 % at 0.5), but good ones 4 times as many.
ANCHOR_FRACTION = 0.5
# Frames enough for a take's noise scales; frames processed at once.
NOISE_SAMPLE_FRAMES = 20000
CHUNK_FRAMES = 16384


def remove_glitches(track: Track, *, max_frames: int = MAX_GLITCH_FRAMES) -> tuple[Track, StepReport]:
    """``track`` with its glitches set missing (module docstring).

    ``max_frames`` is the longest run taken for a glitch.  The report counts the
    joint-samples removed (``samples``) and the glitch episodes (``glitches``:
    runs of frames with any joint removed), marking each episode's first frame
    with ``"glitch"``.
    """
    flags = np.zeros((track.n_frames, len(track.joint_set)), dtype=bool)
    if track.n_frames > 2:
        take = _Take(track)
        for j in track.joint_set.topological_order():
            _flag_joint(take, flags, int(j), max_frames)
    return _removed(track, flags), _report(flags)


class _Take:
    """What every joint's scan reads: positions, times, what is seen, and the offsets."""

    def __init__(self, track: Track):
        self.track = track
        self.p, self.t = track.positions_m, track.times_s
        self.seen = track.seen
        # (F + 1, J) seen samples before each frame: a run's samples are all seen in O(1).
        self.counts = np.concatenate([np.zeros((1, self.seen.shape[1]), dtype=np.int32),
                                      np.cumsum(self.seen, axis=0, dtype=np.int32)])
        self.offsets = _chord_offsets(self.p, self.t, self.seen)
        # Every frame of a short take, evenly spread frames of a long one, for noise scales.
        self.sample = slice(None, None, max(1, track.n_frames // NOISE_SAMPLE_FRAMES))
        self._bone_noise: dict[tuple[int, int], tuple[float, float]] = {}

    def all_seen(self, j: int, first: np.ndarray, last: np.ndarray) -> np.ndarray:
        """(n,) bool: joint j seen in every frame from ``first`` to ``last`` (inclusive)."""
        return self.counts[last + 1, j] - self.counts[first, j] == last - first + 1

    def bone_noise(self, parent: int, child: int) -> tuple[float, float]:
        """A bone's median change of length (metres) and of direction (radians) between
        consecutive frames where it is seen."""
        key = (parent, child)
        if key not in self._bone_noise:
            frames = np.arange(self.track.n_frames - 1)[self.sample]
            both = self.seen[:, parent] & self.seen[:, child]
            frames = frames[both[frames] & both[frames + 1]]
            if not len(frames):
                self._bone_noise[key] = (0.0, 0.0)
            else:
                b0 = self.p[frames, child] - self.p[frames, parent]
                b1 = self.p[frames + 1, child] - self.p[frames + 1, parent]
                l0, l1 = np.linalg.norm(b0, axis=1), np.linalg.norm(b1, axis=1)
                with np.errstate(invalid="ignore", divide="ignore"):
                    cos = np.einsum("ij,ij->i", b0, b1) / (l0 * l1)
                turn = np.arccos(np.clip(np.nan_to_num(cos, nan=1.0), -1.0, 1.0))
                self._bone_noise[key] = (float(np.median(np.abs(l1 - l0))), float(np.median(turn)))
        return self._bone_noise[key]


def _flag_joint(take: _Take, flags: np.ndarray, j: int, max_frames: int) -> None:
    """Set ``flags[:, j]`` on the runs of joint ``j`` that are glitches."""
    parent = int(take.track.joint_set.parents[j])
    mine = flags[:, j]
    # A glitch's neighbour seems off the chord through the glitch by half its jump: the run
    # furthest off its chord goes first, and a run anchored on a glitch already found is not one.
    for _, start, length in sorted(_glitch_runs(take, flags, j, max_frames)):
        if not (mine[start - 1] or mine[start + length]):
            mine[start:start + length] = True
    if parent >= 0:
        _moved_with_parent(take, flags, parent, j)


def _glitch_runs(take: _Take, flags: np.ndarray, j: int, max_frames: int) -> list:
    """(-excursion, start, length) of every run of joint ``j`` that passes the tests."""
    offsets = take.offsets[:, j]
    typical = offsets[take.sample][offsets[take.sample] > 0]
    noise = float(np.median(typical)) if len(typical) else 0.0
    threshold = max(MIN_JUMP_M, NOISE_FACTOR * noise)
    starts = np.flatnonzero(offsets > SCREEN_FRACTION * threshold)
    js = take.track.joint_set
    parent = int(js.parents[j])
    children = js.children(j)
    n_frames, t = take.track.n_frames, take.t
    longest_s = min((max_frames + 1.5) / SENSOR_FPS, MAX_GAP_S)
    found = []
    for length in range(1, max_frames + 1) if len(starts) else ():
        a = starts[(starts >= 1) & (starts + length < n_frames)]
        a = a[take.all_seen(j, a - 1, a + length) & (t[a + length] - t[a - 1] <= longest_s)]
        if not len(a):
            continue
        near, impossible = _off_chord(take.p[:, j], t, a, length)
        ok = (near > threshold) & _anchors_on_path(take, j, a, length, near)
        if not ok.any():
            continue
        a, near, glitch = a[ok], near[ok], impossible[ok]
        if parent >= 0:
            glitch |= _bone_breaks(take, parent, j, a, length, flags[:, parent])
            # Where the parent (no glitch found) jumped too, by half the joint's jump or more,
            # which of them is off is not known, and filling the joint alone would turn its
            # bone round: both are left to the smoothing.  With a parent glitch, the joint goes.
            glitch &= ~_parent_jumped(take, parent, j, a, length)
            glitch |= flags[a[:, None] + np.arange(length), parent].all(axis=1)
        if len(children):
            broken = np.ones(len(a), dtype=bool)
            for c in children:
                broken &= _bone_breaks(take, j, int(c), a, length)
            glitch |= broken
        found += zip((-near[glitch]).tolist(), a[glitch].tolist(), [length] * int(glitch.sum()))
    return found


def _anchors_on_path(take: _Take, j: int, a: np.ndarray, length: int, near: np.ndarray) -> np.ndarray:
    """(n,) bool: each anchor of the runs lies on the chord through the sample beyond it
    and the other anchor (within half the run's own excursion ``near``), or that sample
    is unseen.  A glitch's neighbour seems off the chord through the glitch by half its
    jump, but then its anchor in the glitch is off the path too."""
    n = take.track.n_frames
    out = np.ones(len(a), dtype=bool)
    for anchor, beyond, other in ((a - 1, a - 2, a + length), (a + length, a + length + 1, a - 1)):
        has = (beyond >= 0) & (beyond < n)
        has[has] = take.seen[beyond[has], j]
        if not has.any():
            continue
        lo, hi = np.minimum(beyond[has], other[has]), np.maximum(beyond[has], other[has])
        t0, t1 = take.t[lo], take.t[hi]
        f = ((take.t[anchor[has]] - t0) / np.where(t1 > t0, t1 - t0, 1.0))[:, None]
        v = take.p[:, j]
        d = v[anchor[has]] - (v[lo] + f * (v[hi] - v[lo]))
        out[has] &= np.sqrt(np.einsum("ij,ij->i", d, d)) < ANCHOR_FRACTION * near[has]
    return out


def _chord_offsets(p: np.ndarray, t: np.ndarray, seen: np.ndarray) -> np.ndarray:
    """(F, J) float32 distance of each sample of ``p`` (F, J, 3) from the chord of its two
    neighbours in time, 0 where it or a neighbour is unseen (and at both ends)."""
    n = len(t)
    out = np.zeros(seen.shape, dtype=np.float32)
    for lo in range(1, n - 1, CHUNK_FRAMES):
        hi = min(n - 1, lo + CHUNK_FRAMES)
        span = t[lo + 1:hi + 1] - t[lo - 1:hi - 1]
        with np.errstate(invalid="ignore", divide="ignore"):
            f = np.where(span > 0, (t[lo:hi] - t[lo - 1:hi - 1]) / span, 0.5)[:, None, None]
            d = p[lo:hi] - p[lo - 1:hi - 1] - f * (p[lo + 1:hi + 1] - p[lo - 1:hi - 1])
            dist = np.sqrt(np.einsum("ijk,ijk->ij", d, d))
        ok = seen[lo:hi] & seen[lo - 1:hi - 1] & seen[lo + 1:hi + 1]
        out[lo:hi] = np.where(ok, dist, 0.0)
    return out


def _off_chord(v: np.ndarray, t: np.ndarray, a: np.ndarray, length: int):
    """For runs of ``length`` samples starting at frames ``a`` of ``v`` (F, 3) between the
    anchors ``a - 1`` and ``a + length``: (n,) the smallest distance of a run sample from
    the anchors' chord, and (n,) bool whether every run sample is further from it than
    a body can be.

    A path whose acceleration stays below ``A`` keeps within ``A s (T - s) / 2`` of
    its chord at ``s`` seconds into the chord's ``T``.
    """
    off, s, span = _chord_residuals(v, t, a, length)
    dist = np.sqrt(np.einsum("ijk,ijk->ij", off, off))
    bound = MAX_ACCELERATION_M_S2 * s * (span[:, None] - s) / 2.0
    return dist.min(axis=1), (dist > bound).all(axis=1)


def _chord_residuals(v: np.ndarray, t: np.ndarray, a: np.ndarray, length: int):
    """(n, L, 3) each run sample of ``v`` (F, 3) minus the anchors' chord at its time,
    (n, L) its time from the first anchor and (n,) the anchors' time apart (seconds)."""
    run = a[:, None] + np.arange(length)
    t0 = t[a - 1]
    span = t[a + length] - t0
    s = t[run] - t0[:, None]
    f = (s / np.where(span > 0, span, 1.0)[:, None])[..., None]
    v0, v1 = v[a - 1][:, None], v[a + length][:, None]
    return v[run] - (v0 + f * (v1 - v0)), s, span


def _moved_with_parent(take: _Take, flags: np.ndarray, parent: int, j: int) -> None:
    """Flag joint ``j`` over its parent's glitches where it jumped too, by PARENT_SHARE of
    the parent's jump or more in some sample (a wrist's hand, an ankle's foot): kept, it
    would point its bone anywhere once the parent's gap is filled.  A joint that stayed on
    its path keeps its bone once the parent is back on its own."""
    mine, theirs = flags[:, j], flags[:, parent]
    edges = np.flatnonzero(np.diff(np.concatenate([[False], theirs, [False]]).astype(np.int8)))
    starts, stops = edges[::2], edges[1::2]
    for length in np.unique(stops - starts):
        a = starts[stops - starts == length]
        a = a[(a >= 1) & (a + length < len(mine))]
        a = a[take.all_seen(j, a - 1, a + length) & take.all_seen(parent, a - 1, a + length)]
        if not len(a):
            continue
        own, _, _ = _chord_residuals(take.p[:, j], take.t, a, length)
        carried, _, _ = _chord_residuals(take.p[:, parent], take.t, a, length)
        jumped = (np.linalg.norm(own, axis=-1)
                  >= PARENT_SHARE * np.linalg.norm(carried, axis=-1)).any(axis=1)
        mine[a[jumped, None] + np.arange(length)] = True


def _parent_jumped(take: _Take, parent: int, j: int, a: np.ndarray, length: int) -> np.ndarray:
    """(n,) bool: over the runs of ``length`` from frames ``a``, the parent is off its chord
    by at least PARENT_SHARE of joint ``j``'s distance off its own in every sample (False
    where the parent is not seen over runs and anchors)."""
    out = np.zeros(len(a), dtype=bool)
    seen = take.all_seen(parent, a - 1, a + length)
    if seen.any():
        own, _, _ = _chord_residuals(take.p[:, j], take.t, a[seen], length)
        carried, _, _ = _chord_residuals(take.p[:, parent], take.t, a[seen], length)
        out[seen] = (np.linalg.norm(carried, axis=-1)
                     >= PARENT_SHARE * np.linalg.norm(own, axis=-1)).all(axis=1)
    return out


def _bone_breaks(take: _Take, parent: int, child: int, a: np.ndarray, length: int,
                 parent_glitches: np.ndarray | None = None) -> np.ndarray:
    """(n,) bool: the bone parent -> child breaks in every sample of the runs of ``length``
    starting at frames ``a`` (False where either joint is unseen over run and anchors, or
    where ``parent_glitches`` (F,) marks the parent there: a bone to a glitch says nothing)."""
    p, t = take.p, take.t
    out = np.zeros(len(a), dtype=bool)
    whole = take.all_seen(parent, a - 1, a + length) & take.all_seen(child, a - 1, a + length)
    if parent_glitches is not None:
        whole &= ~parent_glitches[a[:, None] + np.arange(-1, length + 1)].any(axis=1)
    if not whole.any():
        return out
    a = a[whole]
    noise_len, noise_turn = take.bone_noise(parent, child)
    b0 = p[a - 1, child] - p[a - 1, parent]
    b1 = p[a + length, child] - p[a + length, parent]
    l0, l1 = np.linalg.norm(b0, axis=1), np.linalg.norm(b1, axis=1)
    span = t[a + length] - t[a - 1]
    breaks = np.ones(len(a), dtype=bool)
    for i in range(length):
        s = t[a + i] - t[a - 1]
        f = s / np.where(span > 0, span, 1.0)
        allowed = np.maximum(np.minimum(MAX_ANGULAR_ACCELERATION_RAD_S2 * s * (span - s) / 2.0,
                                        np.radians(MAX_TURN_DEG)), TURN_NOISE_FACTOR * noise_turn)
        b = p[a + i, child] - p[a + i, parent]
        lb = np.linalg.norm(b, axis=1)
        expected = l0 + f * (l1 - l0)
        long_off = np.abs(lb - expected) > np.maximum(BONE_TOLERANCE * expected,
                                                      BONE_NOISE_FACTOR * noise_len)
        direction = b0 + f[:, None] * (b1 - b0)
        with np.errstate(invalid="ignore", divide="ignore"):
            cos = np.einsum("ij,ij->i", b, direction) / (lb * np.linalg.norm(direction, axis=1))
        turned = np.arccos(np.clip(np.nan_to_num(cos, nan=1.0), -1.0, 1.0)) > allowed
        breaks &= long_off | turned
    out[whole] = breaks
    return out


def _removed(track: Track, flags: np.ndarray) -> Track:
    """``track`` with the flagged samples missing (the input is not changed)."""
    if not flags.any():
        return track
    positions = track.positions_m.copy()
    positions[flags] = np.nan
    states = track.states.copy()
    states[flags] = NOT_TRACKED
    return track.replace(positions_m=positions, states=states)


def _report(flags: np.ndarray) -> StepReport:
    frames = flags.any(axis=1)
    first = np.flatnonzero(frames & ~np.concatenate([[False], frames[:-1]]))
    samples = int(np.count_nonzero(flags))
    glitches = len(first)
    summary = (f"{glitches} glitch{'es' if glitches != 1 else ''} removed"
               + (f" ({samples} joint-samples)" if samples else ""))
    return StepReport(STEP, summary, {"glitches": float(glitches), "samples": float(samples)},
                      tuple((int(f), "glitch") for f in first))

"""Planted feet held still: no skating.

A Kinect's foot joint wanders while the foot stands on the floor (the shared
recordings' standing feet drift at 1.5-8 cm/s, median), and a character
driven by it skates.  :func:`hold_planted_feet` finds each foot's contacts
and keeps the foot at one place on the floor during each; the leg follows by
two-bone IK.

**Contacts.**  A foot is planted when it is near the floor and nearly still:
its lowest joint (the foot, else the ankle; see
:func:`convert.cleanup.floor.feet_of`) within :data:`HEIGHT_ON_M` of the
foot's own planted level and slower than :data:`SPEED_ON_M_S` horizontally.
The planted level is the foot's :data:`GROUND_PERCENTILE` th percentile
height above the floor, because a foot joint stands 2-9 cm above the sole
depending on the sensor, the shoe and the foot (see
:data:`convert.cleanup.floor.ANKLE_ABOVE_FOOT_M`).  A contact then lasts
while the foot stays within the looser :data:`HEIGHT_OFF_M` and
:data:`SPEED_OFF_M_S` (hysteresis: a foot near a threshold does not
flicker), counts if it lasts :data:`MIN_CONTACT_S`, and is held only if the
foot never strays more than :data:`MAX_HOLD_M` from where it stands: a
dancer's swivel or slide moves it further, and is the dance.  The floor is
:func:`convert.cleanup.floor.find_floor`'s (after
:func:`convert.cleanup.floor.level_floor`, the plane Y = 0).

**Hold.**  During a contact the foot's horizontal position is held at the
contact's median; its height is left alone (a dancer rising onto the ball of
the foot keeps rising; height noise is the smoother's).  The correction fades
in and out over :data:`BLEND_S` outside the contact with a smoothstep (zero
slope at both ends), and between two contacts closer than twice that it
passes smoothly from one contact's correction to the next, so nothing pops at
a contact's edges.  The ankle and foot move together, and the knee is solved
in closed form (two-bone IK, hip fixed): the thigh and shin keep that frame's
lengths and the knee stays on the side of the hip-ankle line it bent to.  A
foot the leg cannot reach is brought as close as the straight leg allows; the
frames are counted.

**Report.**  Skate is the horizontal path of the foot's lowest joint within
the held contacts, in cm, before and after, in total and per minute of take.

Measured: the thresholds are a trade between what the hold costs the truth
(joints moved on the noiseless CMU truth of ``tests/kinect_sim.py``, four
motions) and how much of the real standing feet's skate it takes away (the
shared recordings, levelled, unsmoothed: contacts held, skate cm before ->
after); each row is these constants set so, the chosen one marked::

    speed on/off m/s  hold   truth moved p99 (max)   MSRC-12          Labanotation  KERAAL
    0.15 / 0.30       3 cm   20.2 mm (43)            101 (1773 -> 5)  14 (240 -> 2)  4 (194 -> 0)
    0.10 / 0.20       3 cm   16.8 mm (44)            152 (2299 -> 5)  16 (267 -> 2)  4 (194 -> 0)
    0.05 / 0.10       3 cm    7.6 mm (23)            249 (1131 -> 3)  30 (237 -> 2) 13 (172 -> 0)
    0.05 / 0.10     1.5 cm    6.1 mm (13)   chosen   235 (986 -> 3)   30 (237 -> 2) 12 (150 -> 0)
    0.03 / 0.06     1.5 cm    2.9 mm (13)            177 (377 -> 1)   57 (144 -> 1) 28 (126 -> 0)

The truth's own feet slide and swivel (the salsa's, CMU 131's Michael-Jackson-styled walk),
and a hold can only make them stiller than the dancer was: the speed
thresholds are as low as real standing feet allow before the skate held
halves.  ``.venv/bin/python -m pytest -q -s tests/test_cleanup_contact.py``
prints the chosen row's figures per motion and per recording, and an hour of
skating feet (108,000 frames, every stance held): 0.5 s.
"""

from __future__ import annotations

import numpy as np

from convert.cleanup import StepReport, Track
from convert.cleanup.floor import (Leg, feet_of, find_floor, joint_seen, legs_of, runs, span_frames,
                                   span_medians)
from convert.motion import NOT_TRACKED

STEP = "contact"

# The CMU salsa truth's foot joints spend half the take within 1.5 cm of their planted level
# (10th to 50th percentile height); a swinging foot rises 5-10 cm above it.
HEIGHT_ON_M = 0.03
HEIGHT_OFF_M = 0.05
# Horizontal speed over +-50 ms (floor.SPEED_HALF_WINDOW_S): the shared recordings'
# standing feet (MSRC-12, KERAAL, Labanotation) drift at 0.015-0.08 m/s (median), raw or
# smoothed; a dancer's slides and swivels are faster (the module docstring's table).
SPEED_ON_M_S = 0.05
SPEED_OFF_M_S = 0.1
# Shorter than 3 frames at 30 fps is a foot passing through, not standing.
MIN_CONTACT_S = 0.1
# A held foot strays at most this far from where it stands: of MSRC-12's contacts held at
# 3 cm, 94 % stay within it; a foot that goes further is sliding, which is the dancer's.
MAX_HOLD_M = 0.015
# The foot's planted level: much of any dance is spent with a foot on the floor.
GROUND_PERCENTILE = 10.0
# A foot whose planted level is higher above the floor never stands on it (a dancer
# sitting, a floor that is not this one): it gets no contacts.
MAX_GROUND_ABOVE_FLOOR_M = 0.15
# How long a correction takes to fade in or out around a contact (6 frames at 30 fps).
BLEND_S = 0.2
# The straight leg's reach, as a fraction of thigh plus shin: the knee never locks exactly.
MAX_REACH = 0.9999
# Frames solved at once by the IK: its temporaries stay near 4 MB.
IK_BLOCK_FRAMES = 16_384


def contacts(times_s: np.ndarray, heights_m: np.ndarray, speed_m_s: np.ndarray) -> np.ndarray:
    """(K, 2) int (start, stop) frames of one foot's contacts, from its (F,) height above its
    planted level and horizontal speed (NaN where unseen): the hysteresis of the module
    docstring."""
    with np.errstate(invalid="ignore"):
        on = (heights_m < HEIGHT_ON_M) & (speed_m_s < SPEED_ON_M_S)
        hold = (heights_m < HEIGHT_OFF_M) & (speed_m_s < SPEED_OFF_M_S)
    spans = runs(hold)
    if not len(spans):
        return spans
    # A run of 'hold' frames holding an 'on' frame is a contact, all of it (the foot was
    # already settling before it came below the 'on' thresholds).
    frames, owner = span_frames(spans)
    has_on = np.bincount(owner[on[frames]], minlength=len(spans)) > 0
    long_enough = times_s[spans[:, 1] - 1] - times_s[spans[:, 0]] >= MIN_CONTACT_S - 1e-9
    return spans[has_on & long_enough]


def _horizontal(v: np.ndarray, normal: np.ndarray) -> np.ndarray:
    return v - (v @ normal)[..., None] * normal


def held(points: np.ndarray, spans: np.ndarray, normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The contacts among ``spans`` (K, 2) in which the foot at ``points`` (F, 3) stays
    within :data:`MAX_HOLD_M` of where it stands (the others are slides), and their
    targets (K', 3): each contact's median position."""
    targets = span_medians(points, spans)
    frames, owner = span_frames(spans)
    stray = np.zeros(len(spans))
    off = np.linalg.norm(_horizontal(targets[owner] - points[frames], normal), axis=1)
    np.maximum.at(stray, owner, off)
    keep = stray <= MAX_HOLD_M
    return spans[keep], targets[keep]


def _smoothstep(u: np.ndarray) -> np.ndarray:
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


def corrections(times_s: np.ndarray, points: np.ndarray, spans: np.ndarray, targets: np.ndarray,
                normal: np.ndarray) -> np.ndarray:
    """(F, 3) horizontal corrections holding ``points`` (F, 3) at ``targets`` (K, 3) during
    ``spans`` (K, 2), faded in and out around them (see the module docstring); 0 elsewhere."""
    f = len(times_s)
    delta = np.zeros((f, 3))
    if not len(spans):
        return delta
    frames, owner = span_frames(spans)
    inside = np.zeros(f, dtype=bool)
    inside[frames] = True
    delta[frames] = _horizontal(targets[owner] - points[frames], normal)
    # Outside the contacts: from the previous contact's last correction to the next one's first.
    index = np.arange(f)
    prev = np.maximum.accumulate(np.where(inside, index, -1))
    nxt = np.minimum.accumulate(np.where(inside, index, f)[::-1])[::-1]
    has_prev, has_next = prev >= 0, nxt < f
    prev, nxt = np.clip(prev, 0, f - 1), np.clip(nxt, 0, f - 1)
    t_prev = np.where(has_prev, times_s[prev], -np.inf)
    t_next = np.where(has_next, times_s[nxt], np.inf)
    with np.errstate(invalid="ignore", divide="ignore"):
        bridge = has_prev & has_next & (t_next - t_prev <= 2 * BLEND_S)
        across = _smoothstep((times_s - t_prev) / (t_next - t_prev))
        w_prev = np.where(bridge, 1.0 - across, 1.0 - _smoothstep((times_s - t_prev) / BLEND_S))
        w_next = np.where(bridge, across, 1.0 - _smoothstep((t_next - times_s) / BLEND_S))
    w_prev, w_next = np.where(has_prev, w_prev, 0.0), np.where(has_next, w_next, 0.0)
    out = ~inside
    delta[out] = w_prev[out, None] * delta[prev[out]] + w_next[out, None] * delta[nxt[out]]
    return delta


def _perpendicular(v: np.ndarray, unit: np.ndarray) -> np.ndarray:
    return v - np.sum(v * unit, axis=-1, keepdims=True) * unit


def two_bone_ik(hip: np.ndarray, knee: np.ndarray, ankle: np.ndarray, ankle_target: np.ndarray,
                toes: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Knee and ankle (N, 3) for the ankle moved to ``ankle_target`` with the hip fixed:
    (knee, ankle, (N,) bool reached).

    The thigh ``|knee - hip|`` and shin ``|ankle - knee|`` keep their lengths; the knee
    stays on the side of the hip-ankle line it bent to (towards ``toes``, a forward
    direction, where the leg was straight).  A target beyond :data:`MAX_REACH` of the
    straight leg (or closer to the hip than the folded leg) is brought back along the
    hip-target line.
    """
    thigh = np.linalg.norm(knee - hip, axis=-1)
    shin = np.linalg.norm(ankle - knee, axis=-1)
    to_target = ankle_target - hip
    distance = np.linalg.norm(to_target, axis=-1)
    axis = to_target / np.maximum(distance, 1e-12)[:, None]
    longest, shortest = MAX_REACH * (thigh + shin), np.abs(thigh - shin) / MAX_REACH
    reached = (distance <= longest) & (distance >= shortest)
    distance = np.clip(distance, shortest, longest)
    # Along the hip-ankle axis to the foot of the knee's perpendicular, then out to the knee.
    along = (thigh ** 2 - shin ** 2 + distance ** 2) / (2.0 * np.maximum(distance, 1e-12))
    radius = np.sqrt(np.maximum(thigh ** 2 - along ** 2, 0.0))
    bend = _perpendicular(knee - hip, axis)
    straight = np.linalg.norm(bend, axis=-1) < 1e-6
    bend[straight] = _perpendicular(toes[straight], axis[straight])
    bend /= np.maximum(np.linalg.norm(bend, axis=-1), 1e-12)[:, None]
    return hip + axis * along[:, None] + bend * radius[:, None], hip + axis * distance[:, None], reached


def skate_cm(points: np.ndarray, spans: np.ndarray, normal: np.ndarray) -> float:
    """The horizontal path of ``points`` (F, 3) within ``spans`` (K, 2), in cm (each step
    from a frame to the next in the same contact)."""
    if not len(spans):
        return 0.0
    frames, owner = span_frames(spans)
    within = frames[:-1][owner[1:] == owner[:-1]]
    steps = _horizontal(np.diff(points, axis=0)[within], normal)
    return float(np.nansum(np.linalg.norm(steps, axis=-1)) * 100)


def _move_leg(positions: np.ndarray, track: Track, leg: Leg, delta: np.ndarray) -> int:
    """Moves ``leg``'s ankle (and foot) by ``delta`` (F, 3) in ``positions`` and its knee
    by IK, in the frames where the whole leg is seen; the frames whose target was out of
    reach.  In blocks of :data:`IK_BLOCK_FRAMES`, so that an hour's IK needs no more than
    a few MB beside the output."""
    chain = np.array([leg.hip, leg.knee, leg.ankle] + ([leg.foot] if leg.foot >= 0 else []))
    unreached = 0
    moving = np.flatnonzero(np.any(delta != 0.0, axis=1))
    for first in range(0, len(moving), IK_BLOCK_FRAMES):
        frames = moving[first:first + IK_BLOCK_FRAMES]
        # One gather of the leg in these frames; of those, the ones where all of it is seen.
        joints = track.positions_m[frames[:, None], chain]
        seen = (np.isfinite(joints).all(axis=(1, 2))
                & (track.states[frames[:, None], chain] != NOT_TRACKED).all(axis=1))
        frames, joints = frames[seen], joints[seen]
        hip, knee, ankle = joints[:, 0], joints[:, 1], joints[:, 2]
        toes = joints[:, 3] - ankle if leg.foot >= 0 else np.zeros_like(ankle)
        new_knee, new_ankle, reached = two_bone_ik(hip, knee, ankle, ankle + delta[frames], toes)
        positions[frames, leg.knee] = new_knee
        positions[frames, leg.ankle] = new_ankle
        if leg.foot >= 0:
            positions[frames, leg.foot] = new_ankle + toes
        unreached += int(np.count_nonzero(~reached))
    return unreached


def hold_planted_feet(track: Track) -> tuple[Track, StepReport]:
    """``track`` with every planted foot held still and the legs following (see the module
    docstring), and the skate before and after.

    Figures: ``contacts`` (held), ``skate_before_cm``, ``skate_after_cm``, the same
    ``_per_min`` (per minute of take) and ``unreached_frames`` (a foot the leg could not
    reach).  Unchanged, and said, for a joint set without known legs or a take without a
    floor.
    """
    legs = legs_of(track.joint_set)
    feet = feet_of(track)
    floor = find_floor(track, feet) if legs else None
    if floor is None:
        why = "no legs in this joint set" if not legs else "no floor found"
        return track, StepReport(STEP, f"feet: {why}: unchanged",
                                 {"contacts": 0.0, "skate_before_cm": 0.0, "skate_after_cm": 0.0,
                                  "skate_before_cm_per_min": 0.0, "skate_after_cm_per_min": 0.0,
                                  "unreached_frames": 0.0})
    heights = feet.points_m @ floor.normal + floor.offset_m
    positions = None
    n_contacts, before_cm, after_cm, unreached = 0, 0.0, 0.0, 0
    for i, leg in enumerate(legs):
        seen = joint_seen(track, leg.lowest)
        if not seen.any():
            continue
        ground = np.percentile(heights[seen, i], GROUND_PERCENTILE)
        if ground > MAX_GROUND_ABOVE_FLOOR_M:
            continue
        foot = np.where(seen[:, None], track.positions_m[:, leg.lowest], 0.0)
        spans = contacts(track.times_s, np.where(seen, heights[:, i] - ground, np.nan),
                         np.where(seen, feet.speed_m_s[:, i], np.nan))
        spans, targets = held(foot, spans, floor.normal)
        n_contacts += len(spans)
        before_cm += skate_cm(track.positions_m[:, leg.lowest], spans, floor.normal)
        delta = corrections(track.times_s, foot, spans, targets, floor.normal)
        if np.any(delta):
            if positions is None:
                positions = track.positions_m.copy()
            unreached += _move_leg(positions, track, leg, delta)
        after_cm += skate_cm(track.positions_m[:, leg.lowest] if positions is None
                             else positions[:, leg.lowest], spans, floor.normal)
    minutes = max(float(track.times_s[-1] - track.times_s[0]) / 60.0, 1e-9) if track.n_frames else 1.0
    figures = {"contacts": float(n_contacts), "skate_before_cm": before_cm, "skate_after_cm": after_cm,
               "skate_before_cm_per_min": before_cm / minutes,
               "skate_after_cm_per_min": after_cm / minutes, "unreached_frames": float(unreached)}
    summary = (f"feet: {n_contacts} contacts held, skate {before_cm / minutes:.1f} -> "
               f"{after_cm / minutes:.1f} cm/min")
    cleaned = track if positions is None else track.replace(positions_m=positions)
    return cleaned, StepReport(STEP, summary, figures)

"""The floor found and levelled: horizontal and at height 0, feet on it.

A Kinect is rarely level: on a shelf or a tripod it looks down at the dancer
by a few degrees, so in camera space the floor is a tilted plane about a
metre below the sensor.  :func:`level_floor` finds that plane and turns the
take about the sensor by the smallest rotation that takes the floor's normal
onto +Y (X and Z keep their meaning as closely as they can), then raises it
so that the floor is at Y = 0.  Absolute joint orientations turn with it.

Where the floor comes from (:func:`find_floor`), in order:

1. **The sensor's floor plane** (NiTE's or the Kinect SDK's, in the take's
   frames), when it is a plane no more than :data:`MAX_TILT_DEG` from the
   camera's Y and the planted feet stand within :data:`SENSOR_FLOOR_DISAGREE_M`
   of it (a file is untrusted: a zero plane, a wall or a stage is refused,
   and the report says why).
2. **Fitted to the feet.**  A foot that is nearly still
   (:data:`STILL_SPEED_M_S`) and the lower foot of its frame (or within
   :data:`LOW_BAND_M` of it) is planted; each unbroken stretch of it is a
   *stand*, at its median position, worth one independent height per
   :data:`STAND_WEIGHT_CAP_S` (a standing foot's height error decorrelates
   within about a second).  A trimmed weighted least-squares plane goes
   through the stands, with a height of its own for each foot: a slope along
   the camera's Z (pitch) or X (roll) is only fitted where one foot alone
   covers :data:`MIN_SPREAD_M` of that direction and the stands show the
   slope beyond :data:`SLOPE_SIGNIFICANCE` standard errors and to within
   :data:`MAX_SLOPE_SE` (one degree); otherwise that direction stays level
   (and the report says when a rough tilt was left: a wrong levelling turns
   every bone of the take, which is worse than an unlevelled one).  It is refitted once with the heights above the
   first plane, and a fitted tilt under :data:`FIT_TILT_RESOLUTION_DEG` is
   taken as level.
3. Stands worth less than :data:`MIN_FLOOR_S`: the take is left unchanged,
   and the report says so.

A fitted floor goes through the planted foot joints (the lowest points the
sensor gives: it reports no sole), so the BVH's feet stand on Y = 0; a
sensor's floor is the real floor, a few centimetres below the foot joints.
Where a set's foot joint is missing in a frame its ankle stands in, lowered by
:data:`ANKLE_ABOVE_FOOT_M`.

Not used, by measurement or for want of it: the take's accelerometer gravity
(``Motion.gravity``), whose axes' mapping to camera space is unverified (no
recording here holds both it and a floor) and which says nothing of the
floor's height; and the body's balance line (feet to hip centre while still),
which is 3 degrees off on the level CMU truth and 10 degrees off the feet's
plane on UTKinect.

Measured (``.venv/bin/python -m pytest -q -s tests/test_cleanup_floor.py``,
which prints them): the sensor's plane and a floor under feet that walk it
are recovered exactly (1e-6 degrees); a 12-degree pitch under the jittered
CMU salsa of ``tests/kinect_sim.py`` is found to 0.3 degrees; the noiseless
level CMU truth fits 0.0-1.25 degrees (its feet's own pose: hence
:data:`FIT_TILT_RESOLUTION_DEG`); the dancers of the shared recordings who
stay on one spot (MSRC-12, KERAAL, Labanotation) are only moved in height,
PRECOG's Seq6_9 and UTKinect's s05_e02 get 4.5 and 10.9 degrees.  An hour
(108,000 frames) takes 0.2 s.  The simulator's breathing bones (7-10 % of
every bone, summed down the leg: several cm of foot height, slow) put the
fitted pitch 2-9 degrees off; the real recordings' standing feet keep their
height to 1-7 mm (SD), so that is the simulator's, not the sensor's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from convert.cleanup import StepReport, Track
from convert.motion import NOT_TRACKED
from convert.rotations import quat_multiply, quat_to_matrix, swing_quat
from convert.skeleton import JointSet

STEP = "floor"

SENSOR = "sensor floor plane"
FITTED = "fitted to the feet"
UNCHANGED = "not enough foot data: unchanged"

# A Kinect's tilt motor turns the sensor by at most 27 degrees; mounted on top of that, a
# floor seen more than 35 degrees from the camera's Y is a wall or a bad plane.
MAX_TILT_DEG = 35.0
# The sensor's floor is refused when the planted feet stand further than this from it: a
# foot joint is 2-9 cm above the sole (see ANKLE_ABOVE_FOOT_M), never a quarter metre.
SENSOR_FLOOR_DISAGREE_M = 0.25
# A planted foot's horizontal speed, its jitter included: the shared recordings' standing
# feet move at 0.015-0.08 m/s (median), a stepping foot at 0.6-2.6 m/s.
STILL_SPEED_M_S = 0.3
# Half the window over which a foot's speed is measured: +-2 frames at 30 fps, so 5 mm of
# depth jitter reads as 5 cm/s, not 20.
SPEED_HALF_WINDOW_S = 0.05
# Both feet are planted when within 3 cm of each other's height; a raised foot is higher.
LOW_BAND_M = 0.03
# The trimmed fit keeps the stands within this many robust deviations of the plane (a
# still foot held in the air is an outlier above it).
TRIM_SIGMAS = 2.5
TRIM_ROUNDS = 3
# The smallest robust deviation assumed: noiseless input would otherwise trim everything.
MIN_SIGMA_M = 0.002
# A slope is fitted along a direction only if one foot covers this much of it (2 cm of
# foot pose over 0.5 m would be 2 degrees) and the stands show it beyond this many
# standard errors, with at least this many stands more than the fit's unknowns.
MIN_SPREAD_M = 0.5
SLOPE_SIGNIFICANCE = 2.0
# ... and known to within this (a standard error of 1 degree of tilt): a tilt the feet
# show only roughly is not applied, since a wrong levelling turns every bone of the take.
MAX_SLOPE_SE = float(np.tan(np.radians(1.0)))
MIN_SLOPE_DOF = 6
# Half a second of planted foot: less says nothing about a floor.
MIN_FLOOR_S = 0.5
# A planted stretch shorter than this is a foot passing through.
MIN_STAND_S = 0.1
# A planted foot's height error decorrelates within 0.3-1 s (MSRC-12, Labanotation, PRECOG,
# KERAAL): a stand is worth one independent height per second, at most one.
STAND_WEIGHT_CAP_S = 1.0
# Where a set's foot joint is missing, its ankle stands in this much higher: the median of
# ankle minus foot height over the shared recordings (1.4-8.7 cm, median 5.5 cm).
ANKLE_ABOVE_FOOT_M = 0.055
# Below these a fitted floor is taken as level and at 0: the noiseless level CMU truth fits
# 0.0-1.25 degrees (its feet's own pose), and 5 mm is the feet's level's noise.
FIT_TILT_RESOLUTION_DEG = 1.5
FIT_HEIGHT_RESOLUTION_M = 0.005

# (hip, knee, ankle, foot) joint names per leg, left then right, for the known sets.  NiTE's
# foot joint is its lowest leg joint (it has no ankle): it plays the ankle, with no foot.
_LEGS = {
    "kinect_v1": (("HipLeft", "KneeLeft", "AnkleLeft", "FootLeft"),
                  ("HipRight", "KneeRight", "AnkleRight", "FootRight")),
    "nite2": (("LEFT_HIP", "LEFT_KNEE", "LEFT_FOOT", None),
              ("RIGHT_HIP", "RIGHT_KNEE", "RIGHT_FOOT", None)),
}
_LEGS["kinect_v2"] = _LEGS["kinect_v1"]


@dataclass(frozen=True)
class Leg:
    """Joint indices of one leg; ``foot`` is -1 where the set has no joint below the ankle."""

    hip: int
    knee: int
    ankle: int
    foot: int

    @property
    def lowest(self) -> int:
        """The joint that touches the floor: the foot, else the ankle."""
        return self.foot if self.foot >= 0 else self.ankle


def legs_of(joint_set: JointSet) -> tuple[Leg, ...]:
    """The (left, right) legs of a known joint set; () for a set whose legs are unknown."""
    names = _LEGS.get(joint_set.name)
    if names is None or not all(n in joint_set.names for leg in names for n in leg if n):
        return ()
    return tuple(Leg(*(joint_set.index(n) if n else -1 for n in leg)) for leg in names)


@dataclass(frozen=True)
class Floor:
    """A floor plane ``normal . p + offset_m = 0`` (unit ``normal`` pointing up) and where
    it came from (:data:`SENSOR` or :data:`FITTED`); ``note`` says why a sensor plane was
    refused, or is empty."""

    normal: np.ndarray
    offset_m: float
    source: str
    note: str = ""

    @property
    def tilt_deg(self) -> float:
        return float(np.degrees(np.arccos(np.clip(self.normal[1], -1.0, 1.0))))


@dataclass(frozen=True)
class Feet:
    """Where each leg meets the floor, per frame: ``points_m`` (F, legs, 3) camera metres,
    NaN where unseen; ``speed_m_s`` (F, legs) horizontal speed, NaN where unknown."""

    points_m: np.ndarray
    speed_m_s: np.ndarray


def joint_seen(track: Track, joint: int) -> np.ndarray:
    """(F,) bool: ``joint`` observed (finite, not NOT_TRACKED); :attr:`Track.seen` for one joint."""
    return np.isfinite(track.positions_m[:, joint]).all(axis=-1) & (track.states[:, joint] != NOT_TRACKED)


def feet_of(track: Track) -> Feet:
    """The foot joint of each leg where seen, else its ankle lowered by
    :data:`ANKLE_ABOVE_FOOT_M`, and its speed over +-:data:`SPEED_HALF_WINDOW_S` in the
    camera's X-Z plane (a few degrees of tilt change it by under 1 %)."""
    legs = legs_of(track.joint_set)
    points = np.full((track.n_frames, len(legs), 3), np.nan)
    for i, leg in enumerate(legs):
        lowered = ANKLE_ABOVE_FOOT_M if leg.foot >= 0 else 0.0
        ankle = joint_seen(track, leg.ankle)
        points[ankle, i] = track.positions_m[ankle, leg.ankle] - [0.0, lowered, 0.0]
        if leg.foot >= 0:
            foot = joint_seen(track, leg.foot)
            points[foot, i] = track.positions_m[foot, leg.foot]
    return Feet(points, horizontal_speed(track.times_s, points))


def frame_step_s(times_s: np.ndarray) -> float:
    """The take's typical frame step (median of the positive steps), 1/30 s if unknown."""
    dt = np.diff(times_s)
    return float(np.median(dt[dt > 0])) if np.any(dt > 0) else 1.0 / 30.0


def horizontal_speed(times_s: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(F, ...) horizontal (X-Z) speed in m/s of (F, ..., 3) ``points`` over
    +-:data:`SPEED_HALF_WINDOW_S`, at least a frame each side (NaN where a neighbour is
    missing)."""
    f = len(times_s)
    speed = np.full(points.shape[:-1], np.nan)
    if f < 2:
        return speed
    k = max(1, int(round(SPEED_HALF_WINDOW_S / frame_step_s(times_s))))
    index = np.arange(f)
    after, before = np.minimum(index + k, f - 1), np.maximum(index - k, 0)
    span_s = times_s[after] - times_s[before]
    travel = np.linalg.norm((points[after] - points[before])[..., [0, 2]], axis=-1)
    ok = span_s > 0
    speed[ok] = travel[ok] / span_s[ok].reshape((-1,) + (1,) * (travel.ndim - 1))
    return speed


def runs(mask: np.ndarray) -> np.ndarray:
    """(K, 2) int (start, stop) of each run of True in a 1-D bool array."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(np.int8), [0]])))
    return np.stack([edges[::2], edges[1::2]], axis=1)


def span_frames(spans: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The frames of ``spans`` (K, 2) in order, and which span each belongs to (0-based)."""
    lengths = spans[:, 1] - spans[:, 0]
    owner = np.repeat(np.arange(len(spans)), lengths)
    first = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)
    return np.arange(len(owner)) - first[owner] + spans[owner, 0], owner


def span_medians(values: np.ndarray, spans: np.ndarray) -> np.ndarray:
    """(K, ...) the median of (F, ...) finite ``values`` over each of ``spans`` (K, 2)."""
    frames, owner = span_frames(spans)
    lengths = spans[:, 1] - spans[:, 0]
    first = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)
    flat = values[frames].reshape(len(frames), int(np.prod(values.shape[1:])))
    out = np.empty((len(spans), flat.shape[1]))
    for column in range(flat.shape[1]):
        v = flat[:, column]
        low, high = (v.min(), v.max()) if len(v) else (0.0, 1.0)
        # One sort by (span, value): the span's index plus the value scaled into [0, 0.5]
        # puts each span's values in a sorted slice of their own.
        ordered = v[np.argsort(owner + 0.5 * (v - low) / max(high - low, 1e-12), kind="stable")]
        out[:, column] = (ordered[first + (lengths - 1) // 2] + ordered[first + lengths // 2]) / 2
    return out.reshape((len(spans),) + values.shape[1:])


def _planted(feet: Feet, heights: np.ndarray) -> np.ndarray:
    """(F, legs) bool: the foot is still and the lower foot of its frame (or level with it)."""
    with np.errstate(invalid="ignore"):
        lowest = np.min(np.where(np.isfinite(heights), heights, np.inf), axis=1, keepdims=True)
        return (feet.speed_m_s < STILL_SPEED_M_S) & (heights <= lowest + LOW_BAND_M)


@dataclass(frozen=True)
class _Stands:
    """Where the feet stood: one entry per unbroken stretch of a foot planted."""

    positions_m: np.ndarray    # (S, 3) the stretch's median position
    leg: np.ndarray            # (S,) which leg
    weight: np.ndarray         # (S,) independent heights it is worth

    @property
    def worth_s(self) -> float:
        return float(self.weight.sum() * STAND_WEIGHT_CAP_S)


def _stands(times_s: np.ndarray, feet: Feet, planted: np.ndarray) -> _Stands:
    """The stands of the ``planted`` (F, legs) feet."""
    step_s = frame_step_s(times_s)
    positions, legs, weights = [np.zeros((0, 3))], [np.zeros(0, dtype=np.int64)], [np.zeros(0)]
    for i in range(planted.shape[1]):
        spans = runs(planted[:, i])
        duration_s = times_s[spans[:, 1] - 1] - times_s[spans[:, 0]] + step_s
        long_enough = duration_s >= MIN_STAND_S - 1e-9
        spans, duration_s = spans[long_enough], duration_s[long_enough]
        positions.append(span_medians(feet.points_m[:, i], spans))
        legs.append(np.full(len(spans), i))
        weights.append(np.minimum(duration_s, STAND_WEIGHT_CAP_S) / STAND_WEIGHT_CAP_S)
    return _Stands(np.concatenate(positions), np.concatenate(legs), np.concatenate(weights))


def _weighted_median(values: np.ndarray, weights: np.ndarray) -> float:
    order = np.argsort(values)
    cumulative = np.cumsum(weights[order])
    return float(values[order][np.searchsorted(cumulative, cumulative[-1] / 2)])


def _fit_plane(stands: _Stands) -> tuple[np.ndarray, float, bool] | None:
    """A trimmed weighted least-squares floor through ``stands``: (unit normal, offset,
    whether a slope the feet showed was left out as too imprecise), or None when they
    are worth less than :data:`MIN_FLOOR_S` (see the module docstring)."""
    imprecise = False
    if stands.worth_s < MIN_FLOOR_S:
        return None
    p, leg, w = stands.positions_m, stands.leg, stands.weight
    # Slopes along the camera's Z (the sensor's pitch, as its tilt motor or a shelf gives)
    # and X (its roll): a direction the feet do not show stays level, which for the
    # common pitch-only tilt biases nothing.
    along = p[:, [0, 2]] - np.average(p[:, [0, 2]], axis=0, weights=w)
    legs = np.unique(leg)
    intercepts = (leg[:, None] == legs[None, :]).astype(np.float64)
    y = p[:, 1]
    keep = np.ones(len(p), dtype=bool)
    # Each foot has a height of its own, so only one foot's own travel shows a slope.
    slopes = np.max([np.ptp(along[leg == i], axis=0) for i in legs], axis=0) >= MIN_SPREAD_M
    for _ in range(TRIM_ROUNDS):
        design = np.column_stack([intercepts, along[:, slopes]])
        sw = np.sqrt(w * keep)
        coef, *_ = np.linalg.lstsq(design * sw[:, None], y * sw, rcond=None)
        residual = y - design @ coef
        # Weighted least squares, the weights known up to scale: the stands are the
        # independent samples.  Slopes not shown beyond doubt are dropped.
        dof = np.count_nonzero(keep) - design.shape[1]
        if dof < MIN_SLOPE_DOF:
            slopes[:] = False
        elif slopes.any():
            relative = w * keep / np.mean(w[keep])
            variance = np.sum(relative * residual ** 2) / dof
            se = np.sqrt(np.diag(np.linalg.pinv((design * relative[:, None]).T @ design)) * variance)
            significant = np.abs(coef[len(legs):]) > SLOPE_SIGNIFICANCE * se[len(legs):]
            precise = se[len(legs):] <= MAX_SLOPE_SE
            imprecise |= bool(np.any(significant & ~precise))
            shown = significant & precise
            slopes[np.flatnonzero(slopes)[~shown]] = False
        middle = np.median(residual[keep])
        sigma = max(1.4826 * np.median(np.abs(residual[keep] - middle)), MIN_SIGMA_M)
        keep = np.abs(residual - middle) <= TRIM_SIGMAS * sigma
        if w[keep].sum() * STAND_WEIGHT_CAP_S < MIN_FLOOR_S:
            return None
    design = np.column_stack([intercepts, along[:, slopes]])
    sw = np.sqrt(w * keep)
    coef, *_ = np.linalg.lstsq(design * sw[:, None], y * sw, rcond=None)
    slope_xz = np.zeros(2)
    slope_xz[slopes] = coef[len(legs):]
    # y = c + s . (x, z)  <=>  (-s_x, 1, -s_z) . p - c = 0, scaled to a unit normal; the
    # floor through the stands' median height (one floor for both feet).
    raw = np.array([-slope_xz[0], 1.0, -slope_xz[1]])
    normal = raw / np.linalg.norm(raw)
    return normal, -_weighted_median(p[keep] @ normal, w[keep]), imprecise


def fit_floor(track: Track, feet: Feet | None = None) -> Floor | None:
    """The floor fitted to the planted feet (see the module docstring), or None when
    they stand for less than :data:`MIN_FLOOR_S`; ``feet`` is :func:`feet_of` ``track``."""
    feet = feet_of(track) if feet is None else feet
    if feet.points_m.shape[1] == 0:
        return None
    stands = _stands(track.times_s, feet, _planted(feet, feet.points_m[..., 1]))
    fit = _fit_plane(stands)
    if fit is None:
        return None
    # Again with the heights above the first plane: on a tilted floor the lower foot in
    # camera Y is not always the lower foot above the floor.
    again = _stands(track.times_s, feet, _planted(feet, feet.points_m @ fit[0] + fit[1]))
    refit = _fit_plane(again)
    if refit is not None:
        stands, fit = again, refit
    normal, offset, imprecise = fit
    tilt_deg = np.degrees(np.arccos(np.clip(normal[1], -1.0, 1.0)))
    if tilt_deg > MAX_TILT_DEG or tilt_deg < FIT_TILT_RESOLUTION_DEG:
        # Beyond what a Kinect stands at, the feet misled the fit; below the fit's
        # resolution the floor is taken as level.  Either way only the height is kept.
        normal = np.array([0.0, 1.0, 0.0])
        offset = -_weighted_median(stands.positions_m[:, 1], stands.weight)
    note = "the feet show a tilt too roughly to level it: height only" if imprecise and (
        normal[1] == 1.0) else ""
    return Floor(normal, float(offset), FITTED, note=note)


def _sensor_floor(track: Track, feet: Feet) -> tuple[Floor | None, str]:
    """The track's own floor plane, normalised with its normal up, or (None, why not)."""
    plane = track.floor_plane
    if plane is None:
        return None, ""
    plane = np.asarray(plane, dtype=np.float64)
    norm = np.linalg.norm(plane[:3]) if plane.shape == (4,) and np.isfinite(plane).all() else 0.0
    if norm < 0.5:
        # The SDKs write a zero plane when they have not found the floor.
        return None, "the sensor found no floor"
    plane = plane / norm * (1.0 if plane[1] >= 0 else -1.0)
    floor = Floor(plane[:3], float(plane[3]), SENSOR)
    if floor.tilt_deg > MAX_TILT_DEG:
        return None, f"the sensor's floor plane is tilted {floor.tilt_deg:.0f}°, not a floor"
    heights = feet.points_m @ floor.normal + floor.offset_m
    stands = _stands(track.times_s, feet, _planted(feet, heights))
    if stands.worth_s >= MIN_FLOOR_S:
        above_m = _weighted_median(stands.positions_m @ floor.normal + floor.offset_m, stands.weight)
        if abs(above_m) > SENSOR_FLOOR_DISAGREE_M:
            return None, f"the sensor's floor plane is {above_m * 100:.0f} cm from the planted feet"
    return floor, ""


def find_floor(track: Track, feet: Feet | None = None) -> Floor | None:
    """The take's floor: the sensor's plane if it is plausible, else fitted to the feet;
    None when neither is known (see the module docstring).  ``feet`` is :func:`feet_of`
    ``track``, when the caller has it."""
    feet = feet_of(track) if feet is None else feet
    floor, why_not = _sensor_floor(track, feet)
    if floor is not None:
        return floor
    fitted = fit_floor(track, feet)
    if fitted is not None and why_not:
        fitted = Floor(fitted.normal, fitted.offset_m, fitted.source, note=why_not)
    return fitted


def levelling(floor: Floor) -> tuple[np.ndarray, np.ndarray, float]:
    """The levelling of ``floor``: (R (3, 3), Q xyzw (4,), shift_m): ``R @ p + (0, shift_m,
    0)`` puts the floor on Y = 0, R the smallest rotation taking its normal to +Y."""
    Q = swing_quat(floor.normal, np.array([0.0, 1.0, 0.0]))
    # After R the floor is {p : p_y + offset = 0}; rising by the offset puts it at 0.
    return quat_to_matrix(Q), Q, floor.offset_m


def level_floor(track: Track, *, floor: Floor | None = None) -> tuple[Track, StepReport]:
    """``track`` turned and raised so that its floor is horizontal at Y = 0, and what moved.

    ``floor`` is the floor to level to (the one found for all the take's dancers,
    so that a duet stays on one floor); by default :func:`find_floor` of ``track``.
    Figures: ``tilt_deg`` (the tilt corrected) and ``height_moved_cm`` (how far the take
    rose; negative: lowered).  The cleaned track's ``floor_plane`` is (0, 1, 0, 0).
    Unchanged, and said, when no floor is found (see :func:`find_floor`).
    """
    floor = find_floor(track) if floor is None else floor
    if floor is None:
        return track, StepReport(STEP, f"floor {UNCHANGED}", {"tilt_deg": 0.0, "height_moved_cm": 0.0})
    R, Q, shift_m = levelling(floor)
    tilt_deg = floor.tilt_deg
    if floor.source == FITTED and abs(shift_m) < FIT_HEIGHT_RESOLUTION_M:
        shift_m = 0.0
    lift = np.array([0.0, shift_m, 0.0])
    orientations = track.orientations_abs
    if tilt_deg > 0:
        positions = track.positions_m @ R.T
        positions += lift
        if orientations is not None:
            orientations = quat_multiply(Q, orientations)
    else:
        positions = track.positions_m + lift if shift_m else track.positions_m
    cleaned = track.replace(positions_m=positions, orientations_abs=orientations,
                            floor_plane=np.array([0.0, 1.0, 0.0, 0.0]))
    note = f" ({floor.note})" if floor.note else ""
    summary = (f"floor {floor.source}{note}: tilt {tilt_deg:.1f}° levelled, "
               f"{'raised' if shift_m >= 0 else 'lowered'} {abs(shift_m) * 100:.1f} cm")
    frame_change = np.eye(4)
    frame_change[:3, :3] = R if tilt_deg > 0 else np.eye(3)
    frame_change[:3, 3] = lift
    return cleaned, StepReport(STEP, summary, {"tilt_deg": tilt_deg, "height_moved_cm": shift_m * 100},
                               frame_change=frame_change)

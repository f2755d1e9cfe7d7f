"""A synthetic walker for the floor and foot-contact tests: exact feet on an exact floor.

:func:`walker` gives Kinect v1 joints (metres, Y up, the floor at y = 0) of a
dancer walking a circle of :data:`CIRCLE_RADIUS_M` round (0, 0, 2.5): each
foot stands still on the floor for :data:`STANCE_S`, then swings
:data:`SWING_S` to its next footprint, lifted up to :data:`LIFT_M`; the hip
joints ride at :data:`HIP_HEIGHT_M`, the knee is the two-bone solution bending
forward, the upper body stands upright above the pelvis.  So a planted foot
is exactly still and exactly on the floor, and the feet cover the floor in
every direction.  :func:`in_camera` puts it in front of a tilted sensor.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from convert.cleanup import Track
from convert.motion import TRACKED
from convert.skeleton import KINECT_V1

FPS = 30.0
CIRCLE_RADIUS_M = 1.0
CENTRE_M = np.array([0.0, 0.0, 2.5])
STEP_S = 0.5            # a footfall every half second, alternating feet
STANCE_S = 0.6          # each foot stands this long, then swings
SWING_S = 2 * STEP_S - STANCE_S
LIFT_M = 0.1
HIP_HEIGHT_M = 0.85
HIP_HALF_WIDTH_M = 0.1
THIGH_M = 0.45
SHIN_M = 0.45
ANKLE_HEIGHT_M = 0.08   # above the floor, behind the foot joint by FOOT_M
FOOT_M = 0.12
J = KINECT_V1.index
# Upper-body joints above the pelvis centre, in the walker's own frame (x left, y up, z forward).
_UPPER = {"HipCenter": (0.0, 0.0, 0.0), "Spine": (0.0, 0.25, 0.0), "ShoulderCenter": (0.0, 0.5, 0.0),
          "Head": (0.0, 0.7, 0.0), "ShoulderLeft": (0.18, 0.48, 0.0), "ElbowLeft": (0.2, 0.2, 0.0),
          "WristLeft": (0.2, -0.05, 0.02), "HandLeft": (0.2, -0.12, 0.03),
          "ShoulderRight": (-0.18, 0.48, 0.0), "ElbowRight": (-0.2, 0.2, 0.0),
          "WristRight": (-0.2, -0.05, 0.02), "HandRight": (-0.2, -0.12, 0.03)}


def _smoothstep(u):
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


def _knee(hip, ankle, forward):
    """(T, 3) knee of thigh THIGH_M and shin SHIN_M between ``hip`` and ``ankle``, bent towards
    ``forward``."""
    d = ankle - hip
    dist = np.linalg.norm(d, axis=1, keepdims=True)
    axis = d / dist
    along = (THIGH_M ** 2 - SHIN_M ** 2 + dist ** 2) / (2 * dist)
    radius = np.sqrt(np.maximum(THIGH_M ** 2 - along ** 2, 0.0))
    bend = forward - np.sum(forward * axis, axis=1, keepdims=True) * axis
    bend /= np.linalg.norm(bend, axis=1, keepdims=True)
    return hip + axis * along + bend * radius


def walker(seconds: float = 20.0) -> np.ndarray:
    """(T, 20, 3) Kinect v1 joints of the walker (see the module docstring), level world."""
    t = np.arange(int(round(seconds * FPS))) / FPS
    speed = 2 * np.pi * CIRCLE_RADIUS_M / 12.0          # once round in 12 s
    angle = speed * t / CIRCLE_RADIUS_M

    def on_circle(a, side_m=0.0):
        radius = CIRCLE_RADIUS_M + side_m
        return np.stack([CENTRE_M[0] + radius * np.cos(a), np.zeros_like(a),
                         CENTRE_M[2] + radius * np.sin(a)], axis=-1)

    def heading(a):
        # Walking anticlockwise seen from above: forward is the circle's tangent.
        return np.stack([-np.sin(a), np.zeros_like(a), np.cos(a)], axis=-1)

    p = np.zeros((len(t), len(KINECT_V1), 3))
    forward = heading(angle)
    up = np.array([0.0, 1.0, 0.0])
    left = np.cross(up, forward)
    pelvis = on_circle(angle) + [0.0, HIP_HEIGHT_M, 0.0]
    for name, (x, y, z) in _UPPER.items():
        p[:, J(name)] = pelvis + x * left + y * up + z * forward
    for side, sign, phase in (("Left", 1.0, 0.0), ("Right", -1.0, STEP_S)):
        # Footfall k of this foot lands at time phase + 2 k STEP_S and stands STANCE_S.
        cycle = (t - phase) / (2 * STEP_S)
        k = np.floor(cycle)
        into = (cycle - k) * 2 * STEP_S
        land = phase + k * 2 * STEP_S
        next_land = land + 2 * STEP_S
        lead = speed * 0.5 * STEP_S / CIRCLE_RADIUS_M    # footprints a little ahead of the pelvis
        here = on_circle(speed * land / CIRCLE_RADIUS_M + lead, -sign * HIP_HALF_WIDTH_M)
        there = on_circle(speed * next_land / CIRCLE_RADIUS_M + lead, -sign * HIP_HALF_WIDTH_M)
        swing = _smoothstep((into - STANCE_S) / SWING_S)
        foot = here + (there - here) * swing[:, None]
        foot[:, 1] = LIFT_M * np.sin(np.pi * swing) * (into > STANCE_S)
        a_here = speed * land / CIRCLE_RADIUS_M + lead
        a_there = speed * next_land / CIRCLE_RADIUS_M + lead
        toes = heading(a_here + (a_there - a_here) * swing)
        ankle = foot - FOOT_M * toes + [0.0, ANKLE_HEIGHT_M, 0.0]
        hip = pelvis + sign * HIP_HALF_WIDTH_M * left
        p[:, J(f"Hip{side}")] = hip
        p[:, J(f"Knee{side}")] = _knee(hip, ankle, forward)
        p[:, J(f"Ankle{side}")] = ankle
        p[:, J(f"Foot{side}")] = foot
    return p


def stance(seconds: float = 20.0) -> np.ndarray:
    """(T, 2) bool: the left and right foot of :func:`walker` stand on the floor."""
    t = np.arange(int(round(seconds * FPS))) / FPS
    return np.stack([((t - phase) % (2 * STEP_S)) < STANCE_S for phase in (0.0, STEP_S)], axis=1)


def track_of_positions(p: np.ndarray, floor_plane=None, orientations=None) -> Track:
    """A Track of (T, 20, 3) positions at :data:`FPS`, every joint TRACKED."""
    return Track(KINECT_V1, np.arange(len(p)) / FPS, np.asarray(p, dtype=np.float64),
                 np.full(p.shape[:2], TRACKED, dtype=np.int8), orientations_abs=orientations,
                 floor_plane=None if floor_plane is None else np.asarray(floor_plane, dtype=np.float64))


def sensor(tilt_deg: float, axis=(1.0, 0.0, 0.0)) -> Rotation:
    """A sensor's rotation (world -> camera), tilted ``tilt_deg`` about a horizontal ``axis``."""
    axis = np.asarray(axis, dtype=np.float64)
    return Rotation.from_rotvec(np.radians(tilt_deg) * axis / np.linalg.norm(axis))


def in_camera(p_world: np.ndarray, rotation: Rotation, height_m: float) -> tuple[np.ndarray, np.ndarray]:
    """World positions seen by a sensor ``height_m`` above the floor turned by ``rotation``:
    (camera-space positions, the floor plane (4,) in camera space)."""
    camera = rotation.apply((p_world - [0.0, height_m, 0.0]).reshape(-1, 3)).reshape(p_world.shape)
    return camera, np.append(rotation.apply([0.0, 1.0, 0.0]), height_m)

"""Where the 3D view's camera looks: a short history of the points shown, and a
camera fitted to them; numpy only (no Qt, no GL), so every rule is testable.

The view frames what it *showed over the last seconds*, not the last frame:
on start a dancer is often not yet seen, and a dancer briefly out of the
sensor's view must not make the camera jump.  Each layer of the view keeps
a :class:`PointHistory`, a fixed-size ring of the joint positions it drew,
counted in frames that showed someone (so a long empty spell keeps the last
dancers in view rather than falling back to nothing).  :func:`scene_points`
drops absurd outliers (a joint 50 m away) by percentiles, and
:func:`fit_camera` puts every remaining point inside the view for a camera
direction.  :func:`ease_camera` moves a camera a fixed fraction of the way
to its target per painted frame: it converges without overshoot and never
jumps, the rule behind the view's *follow* mode.

Coordinates.  Points are Kinect camera space, metres (X to the sensor's
left, Y up, Z away), as the view's layers take them.  The camera is
pyqtgraph's orbit camera in its Z-up GL world (see :func:`camera_to_world`):
a centre, a distance, an azimuth and an elevation (degrees), and a
horizontal field of view (``fov``, degrees) across the widget's width.
"""

from __future__ import annotations

from dataclasses import dataclass
from math import cos, radians, sin, tan

import numpy as np

HISTORY_FRAMES = 90
"""Frames kept per layer: 3 s at the sensor's 30 fps."""
FRAME_MARGIN = 1.15
"""The fitted distance times this: a little room around the dancers."""
MIN_DISTANCE_M = 0.5
OUTLIER_PERCENTILES = (5.0, 95.0)
"""Per axis, the range most points lie in; a point further out than that range's
own width (plus OUTLIER_SLACK_M) beyond either end is an outlier."""
OUTLIER_SLACK_M = 1.0
FOLLOW_FRACTION = 0.08
"""Of the way to the fit per painted frame: at 30 paints/s, 92 % there in one second."""

# Where the dancers are expected before any has been seen: 2-3.5 m from the
# sensor, across its field of view, ~1.8 m tall on the floor.
EXPECTED_X_M = (-1.5, 1.5)
EXPECTED_Z_M = (2.0, 3.5)
EXPECTED_HEIGHT_M = 1.8

# The floor grid covers at least this (camera space: across the sensor's view,
# up to 6.5 m away), and grows in whole metres to reach every dancer shown.
FLOOR_X_RANGE_M = (-3.0, 3.0)
FLOOR_Z_RANGE_M = (0.0, 6.5)
FLOOR_REACH_M = 1.0
"""The grid reaches this far past the outermost joint shown..."""
FLOOR_LIMIT_M = 50.0
"""...but no further than this from the sensor, whatever the units of a file."""

_CAMERA_TO_WORLD = np.array([[-1.0, 0.0, 0.0],
                             [0.0, 0.0, 1.0],
                             [0.0, 1.0, 0.0]], dtype=np.float32)


def camera_to_world(points_m: np.ndarray) -> np.ndarray:
    """Kinect camera space (..., 3) -> pyqtgraph GL world (..., 3) float32::

        world x = -camera X   (the sensor's right, screen right in the front view)
        world y =  camera Z   (away from the sensor, into the screen in the front view)
        world z =  camera Y   (up)

    A proper rotation (determinant +1), so the dancers are not mirrored."""
    return np.asarray(points_m, dtype=np.float32) @ _CAMERA_TO_WORLD.T


class PointHistory:
    """The points one layer showed in its last ``capacity`` frames that showed
    anyone: a ring (capacity, points, 3) float32, NaN where nothing was shown."""

    def __init__(self, capacity: int = HISTORY_FRAMES):
        self.capacity = int(capacity)
        self._ring: np.ndarray | None = None
        self._next = 0
        self.frames = 0
        """Frames held (at most ``capacity``)."""

    def push(self, points_m: np.ndarray) -> bool:
        """Keep one frame's points (points, 3); a frame without a finite point is
        not kept (False).  A frame of another size starts the history over."""
        p = np.asarray(points_m, dtype=np.float32).reshape(-1, 3)
        if not np.isfinite(p).all(axis=1).any():
            return False
        if self._ring is None or self._ring.shape[1] != len(p):
            self._ring = np.full((self.capacity, len(p), 3), np.nan, dtype=np.float32)
            self._next, self.frames = 0, 0
        self._ring[self._next] = p
        self._next = (self._next + 1) % self.capacity
        self.frames = min(self.frames + 1, self.capacity)
        return True

    def points(self) -> np.ndarray:
        """(N, 3) the finite points held, oldest frame first or not: order is not kept."""
        if self._ring is None or self.frames == 0:
            return np.empty((0, 3), dtype=np.float32)
        held = self._ring[:self.frames].reshape(-1, 3)
        return held[np.isfinite(held).all(axis=1)]

    def clear(self) -> None:
        self._ring = None
        self._next, self.frames = 0, 0


def scene_points(points_m: np.ndarray) -> np.ndarray:
    """The points (N, 3) without absurd outliers: per axis, a point more than the
    OUTLIER_PERCENTILES range's width (+ OUTLIER_SLACK_M) beyond that range is
    dropped.  Two dancers far apart both stay (each holds many points); a
    glitched joint 50 m away, a few percent of the points, goes."""
    p = np.asarray(points_m, dtype=np.float32).reshape(-1, 3)
    p = p[np.isfinite(p).all(axis=1)]
    if len(p) == 0:
        return p
    lo, hi = np.percentile(p, OUTLIER_PERCENTILES, axis=0)
    reach = (hi - lo) + OUTLIER_SLACK_M
    return p[((p >= lo - reach) & (p <= hi + reach)).all(axis=1)]


def expected_points(floor_y_m: float) -> np.ndarray:
    """(8, 3) the corners of where dancers are expected before any was seen."""
    return np.array([[x, y, z] for x in EXPECTED_X_M for z in EXPECTED_Z_M
                     for y in (floor_y_m, floor_y_m + EXPECTED_HEIGHT_M)], dtype=np.float32)


@dataclass(frozen=True)
class Camera:
    """An orbit camera's aim: ``center_world`` (3,) GL world metres and
    ``distance_m`` from it; the direction stays the caller's."""

    center_world: tuple[float, float, float]
    distance_m: float


def fit_camera(points_m: np.ndarray, *, azimuth_deg: float, elevation_deg: float,
               fov_deg: float, width_px: float, height_px: float) -> Camera:
    """The camera looking from (azimuth, elevation) at the centre of the points'
    bounding box, as close as it can be with every point (N >= 1, camera
    space) inside a ``width_px`` x ``height_px`` view, plus FRAME_MARGIN."""
    world = camera_to_world(points_m).astype(np.float64).reshape(-1, 3)
    center = (world.min(axis=0) + world.max(axis=0)) / 2
    az, el = radians(azimuth_deg), radians(elevation_deg)
    toward_camera = np.array([cos(el) * cos(az), cos(el) * sin(az), sin(el)])
    right = np.array([-sin(az), cos(az), 0.0])
    up = np.cross(toward_camera, right)
    rel = world - center
    tan_h = tan(radians(fov_deg) / 2)
    tan_v = tan_h * max(height_px, 1) / max(width_px, 1)
    # A point at depth z towards the camera fits when |x| <= (d - z) tan(fov / 2).
    need = np.maximum(np.abs(rel @ right) / tan_h, np.abs(rel @ up) / tan_v) + rel @ toward_camera
    distance = max(float(need.max()) * FRAME_MARGIN, MIN_DISTANCE_M)
    return Camera(center_world=tuple(float(c) for c in center), distance_m=distance)


def ease_camera(current: Camera, target: Camera, fraction: float = FOLLOW_FRACTION) -> Camera:
    """``fraction`` (0-1] of the way from ``current`` to ``target``, centre and
    distance alike: repeated, it converges on the target without overshoot."""
    c = np.asarray(current.center_world)
    center = c + fraction * (np.asarray(target.center_world) - c)
    distance = current.distance_m + fraction * (target.distance_m - current.distance_m)
    return Camera(center_world=tuple(float(v) for v in center), distance_m=float(distance))


@dataclass(frozen=True)
class Floor:
    """Where the floor grid goes: its height and its extent, camera space metres."""

    y_m: float
    x_range_m: tuple[float, float]
    z_range_m: tuple[float, float]


def floor_under(points_m: np.ndarray, floor_y_m: float | None, default_y_m: float) -> Floor:
    """The grid under the dancers: at ``floor_y_m`` when the sensor knows the
    floor, else at the lowest point shown, else ``default_y_m``; covering the
    sensor's usual area and, in whole metres, every point plus FLOOR_REACH_M
    (within FLOOR_LIMIT_M)."""
    p = np.asarray(points_m, dtype=np.float32).reshape(-1, 3)
    if floor_y_m is None:
        floor_y_m = float(p[:, 1].min()) if len(p) else default_y_m
    (x0, x1), (z0, z1) = FLOOR_X_RANGE_M, FLOOR_Z_RANGE_M
    if len(p):
        x0 = min(x0, float(np.floor(p[:, 0].min() - FLOOR_REACH_M)))
        x1 = max(x1, float(np.ceil(p[:, 0].max() + FLOOR_REACH_M)))
        z0 = min(z0, float(np.floor(p[:, 2].min() - FLOOR_REACH_M)))
        z1 = max(z1, float(np.ceil(p[:, 2].max() + FLOOR_REACH_M)))
    x0, z0 = max(x0, -FLOOR_LIMIT_M), max(z0, -FLOOR_LIMIT_M)
    x1, z1 = min(x1, FLOOR_LIMIT_M), min(z1, FLOOR_LIMIT_M)
    return Floor(y_m=float(floor_y_m), x_range_m=(x0, x1), z_range_m=(z0, z1))

"""The sensor's images: depth and colour frames, and the camera that projects joints onto them.

An :class:`ImageFrame` is one picture from a source, on the same clock as
its skeleton frames (``time_s``: the device's timestamp in seconds, as
:attr:`convert.motion.Frame.time_s`), so a view can draw the skeleton of
the same instant on it and a recording can replay both in step::

    ImageFrame(kind="depth", time_s=12.345678, index=370,
               pixels=<(480, 640) uint16, millimetres, 0 = no reading>,
               user_map=<(480, 640) uint8, 0 = nobody, k = the dancer in body slot k - 1> or None)
    ImageFrame(kind="color", ..., pixels=<(480, 640, 3) uint8 RGB>, user_map=None)

A source that has images says which (:attr:`kinect.source.FrameSource.image_kinds`)
and hands them to image consumers by the same rule as skeleton frames (a
live sensor never waits: a full consumer costs a counted dropped image,
never a skeleton frame).  :class:`CameraModel` is the stream's pinhole
camera, from the field of view the device reports; :meth:`CameraModel.project`
maps camera-space joints (metres, X to the sensor's left, Y up, Z away from
it: the layout of :mod:`convert.motion`) to pixels (u to the right of the
image, v down, as the image is stored).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

DEPTH = "depth"
COLOR = "color"
WEBCAM = "webcam"
IMAGE_KINDS = (DEPTH, COLOR, WEBCAM)


@dataclass(frozen=True)
class ImageFrame:
    """One picture (see the module docstring for the arrays); arrays are read-only."""

    kind: str
    time_s: float
    index: int
    pixels: np.ndarray
    user_map: np.ndarray | None = None

    @property
    def height(self) -> int:
        return self.pixels.shape[0]

    @property
    def width(self) -> int:
        return self.pixels.shape[1]


@dataclass(frozen=True)
class CameraModel:
    """A pinhole camera: image size in pixels and field of view in radians.

    ``mirrored``: the stream's image is flipped left-right, as OpenNI2 can
    deliver it; ``project`` then draws the joints where the image shows them.
    """

    width: int
    height: int
    fov_h_rad: float
    fov_v_rad: float
    mirrored: bool = False

    @property
    def focal_px(self) -> tuple[float, float]:
        return (self.width / 2 / math.tan(self.fov_h_rad / 2),
                self.height / 2 / math.tan(self.fov_v_rad / 2))

    def project(self, points_m: np.ndarray) -> np.ndarray:
        """(..., 3) camera-space metres to (..., 2) pixel ``(u, v)``; NaN where the
        point is missing or not in front of the camera (points outside the image
        keep their coordinates: :meth:`inside` tells)."""
        p = np.asarray(points_m, dtype=np.float64)
        fx, fy = self.focal_px
        z = p[..., 2]
        with np.errstate(invalid="ignore", divide="ignore"):
            ahead = z > 0
            # X is to the sensor's left: seen from the sensor, that is the image's left.
            u = self.width / 2 - fx * p[..., 0] / z
            v = self.height / 2 - fy * p[..., 1] / z
        if self.mirrored:
            u = self.width - u
        uv = np.stack([u, v], axis=-1)
        uv[~ahead] = np.nan
        return uv

    def inside(self, uv: np.ndarray) -> np.ndarray:
        """(...,) True where pixel ``uv`` (from :meth:`project`) is inside the image."""
        u, v = uv[..., 0], uv[..., 1]
        with np.errstate(invalid="ignore"):
            return (u >= 0) & (u < self.width) & (v >= 0) & (v < self.height)

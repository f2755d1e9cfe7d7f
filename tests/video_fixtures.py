"""Images for the video tests and benchmark: frames that carry their own number, a
synthetic depth scene, and a minimal image source.

A *bar-code frame* shows its index as :data:`BITS` black or white blocks
(a 4×4 grid, most significant bit first), big enough to survive H.264 at
160×120; :func:`read_code` decodes it from the block centres, so a test can
tell which recorded frame the reader returned without trusting the
reader's own bookkeeping.
"""

from __future__ import annotations

import threading

import av
import numpy as np

from kinect.errors import KinectError
from kinect.images import DEPTH, CameraModel, ImageFrame

BITS = 16
_GRID = 4
DEPTH_ON_MM = 3000
DEPTH_OFF_MM = 1000


def code_image(kind: str, index: int, width: int = 160, height: int = 120) -> np.ndarray:
    """An image whose blocks spell ``index`` (< 2**16): colour RGB uint8, or depth uint16 mm."""
    bits = (index >> np.arange(BITS - 1, -1, -1)) & 1
    grid = bits.reshape(_GRID, _GRID).astype(bool)
    mask = np.kron(grid, np.ones((height // _GRID, width // _GRID), dtype=bool))
    if kind == DEPTH:
        return np.where(mask, DEPTH_ON_MM, DEPTH_OFF_MM).astype(np.uint16)
    return np.repeat(np.where(mask, 235, 20).astype(np.uint8)[..., None], 3, axis=2)


def read_code(pixels: np.ndarray) -> int:
    """The index a :func:`code_image` image spells (read at each block's centre)."""
    height, width = pixels.shape[:2]
    bh, bw = height // _GRID, width // _GRID
    threshold = 128 if pixels.dtype == np.uint8 else (DEPTH_ON_MM + DEPTH_OFF_MM) / 2
    # Average over a small patch, not one pixel: compression blurs edges.
    patches = np.stack([pixels[r * bh + bh // 4: r * bh + 3 * bh // 4,
                               c * bw + bw // 4: c * bw + 3 * bw // 4].mean()
                        for r in range(_GRID) for c in range(_GRID)])
    bits = (patches > threshold).astype(int)
    return int((bits << np.arange(BITS - 1, -1, -1)).sum())


def depth_scene(i: int, width: int = 640, height: int = 480, seed: int = 0) -> np.ndarray:
    """Frame ``i`` of a synthetic Kinect v1 depth stream (uint16 mm, 0 = no reading):
    a floor rising to a wall at 3.6 m, a dancer-sized body and an arm moving, the
    sensor's noise and its quantisation growing with the square of the distance,
    1 % of pixels without a reading and the shadow beside the body."""
    rng = np.random.default_rng(seed + i)
    v, u = np.mgrid[0:height, 0:width].astype(np.float32)
    sy, sx = height / 480, width / 640
    z = np.where(v > 300 * sy, 1200 + (height - v) / sy * 12.0, 3600.0)
    cx, cy = (320 + 150 * np.sin(i / 40)) * sx, 220 * sy
    body = ((u - cx) / (60 * sx)) ** 2 + ((v - cy) / (170 * sy)) ** 2 < 1
    arm = (np.abs(v - (150 + 40 * np.sin(i / 7)) * sy) < 12 * sy) & (np.abs(u - cx - 80 * sx) < 80 * sx)
    person = body | arm
    z = np.where(person, 2200 + 30 * np.cos((u - cx) / (60 * sx)), z)
    z_m = z / 1000
    z = z + rng.normal(0, 1, z.shape) * z_m ** 2 * 1.5
    step_mm = np.maximum(1.0, z_m ** 2 * 2.8)
    z = np.round(z / step_mm) * step_mm
    shift = max(1, int(12 * sx))
    shadow = np.zeros_like(person)
    shadow[:, shift:] = person[:, :-shift]
    z[(rng.random(z.shape) < 0.01) | (shadow & ~person)] = 0
    return z.astype(np.uint16)


def colour_scenes(n: int, width: int = 640, height: int = 480, seed: int = 0) -> list[np.ndarray]:
    """``n`` frames of a synthetic colour camera (uint8 RGB): FFmpeg's ``testsrc2``
    pattern (moving shapes, text, gradients: detail as a room has) with sensor noise of
    3 levels added (noise is what costs a camera's video most bits)."""
    rng = np.random.default_rng(seed)
    frames = []
    with av.open(f"testsrc2=size={width}x{height}:rate=30", format="lavfi") as pattern:
        for frame in pattern.decode(video=0):
            noisy = frame.to_ndarray(format="rgb24") + rng.normal(0, 3, (height, width, 3))
            frames.append(np.clip(noisy, 0, 255).astype(np.uint8))
            if len(frames) == n:
                return frames
    return frames


def image(kind: str, index: int, time_s: float, pixels: np.ndarray) -> ImageFrame:
    pixels = np.asarray(pixels)
    pixels.flags.writeable = False
    return ImageFrame(kind=kind, time_s=time_s, index=index, pixels=pixels)


class ImageFeed:
    """A minimal image source (the part :class:`kinect.video.VideoRecorder` uses):
    the test hands images to the consumers itself, by the rule of ``live``."""

    def __init__(self, *, live: bool = True, fps: float = 30.0, camera: CameraModel | None = None):
        self.live = live
        self.fps_nominal = fps
        self._camera = camera
        self.consumers: list = []
        self.dropped = 0
        self._stop = threading.Event()

    def camera(self, kind: str) -> CameraModel:
        if self._camera is None:
            raise KinectError(f"no {kind} camera")
        return self._camera

    def add_image_consumer(self, consumer) -> None:
        self.consumers.append(consumer)

    def remove_image_consumer(self, consumer) -> None:
        self.consumers = [c for c in self.consumers if c is not consumer]

    def deliver(self, img: ImageFrame) -> None:
        for consumer in list(self.consumers):
            if self.live:
                self.dropped += not consumer.put(img)
            else:
                consumer.put_wait(img, self._stop)


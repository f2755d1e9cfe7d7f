"""A live frame source with camera images, for the app's tests and benchmarks.

:class:`SyntheticImageSource` plays a motion as a live sensor does (``live``:
a full consumer costs a counted drop, never a wait) and delivers, with each
skeleton frame, a depth image (and a colour one if asked) of the same
instant: a wall and a floor, each dancer's joints as discs at their depth,
and the user map of who is where.  The images are drawn from the skeleton
through :data:`KINECT_DEPTH_CAMERA`, so the skeleton the app projects onto
them must land on the dancers' discs.
"""

from __future__ import annotations

import math

import numpy as np

from kinect.images import COLOR, DEPTH, CameraModel, ImageFrame
from kinect.replay import ReplaySource

# The Kinect v1 depth camera's field of view as OpenNI2 reports it (58.5 x 45.6 degrees).
KINECT_DEPTH_CAMERA = CameraModel(640, 480, math.radians(58.5), math.radians(45.6))
WALL_MM = 4200
JOINT_RADIUS_M = 0.09


def render_depth(positions_m: np.ndarray, states: np.ndarray, camera: CameraModel = KINECT_DEPTH_CAMERA
                 ) -> tuple[np.ndarray, np.ndarray]:
    """(depth (H, W) uint16 mm, user map (H, W) uint8) of one frame's dancers
    (``positions_m`` (bodies, joints, 3), ``states`` (bodies, joints))."""
    h, w = camera.height, camera.width
    depth = np.full((h, w), WALL_MM, dtype=np.uint16)
    rows = np.arange(h)[:, None]
    # The floor: nearer towards the bottom of the image; a band of no reading under it.
    floor = np.clip(WALL_MM - (rows - h * 0.55) * 12.0, 900, WALL_MM).astype(np.uint16)
    depth = np.where(rows > h * 0.55, floor, depth).astype(np.uint16)
    depth[h - 6:] = 0
    users = np.zeros((h, w), dtype=np.uint8)
    # The dancers stand in front of the floor and the wall: only each other hides them.
    dancers_mm = np.full((h, w), 65535, dtype=np.uint16)
    fx, _ = camera.focal_px
    uv = camera.project(positions_m)
    for body in range(positions_m.shape[0]):
        for joint in range(positions_m.shape[1]):
            z = positions_m[body, joint, 2]
            u, v = uv[body, joint]
            if states[body, joint] == 0 or not np.isfinite([u, v, z]).all():
                continue
            r = max(2, int(JOINT_RADIUS_M * fx / z))
            u0, u1 = max(int(u) - r, 0), min(int(u) + r + 1, w)
            v0, v1 = max(int(v) - r, 0), min(int(v) + r + 1, h)
            if u0 >= u1 or v0 >= v1:
                continue
            yy, xx = np.ogrid[v0:v1, u0:u1]
            disc = (xx - u) ** 2 + (yy - v) ** 2 <= r * r
            z_mm = np.uint16(min(z * 1000, 65535))
            box = dancers_mm[v0:v1, u0:u1]
            nearer = disc & (box > z_mm)
            box[nearer] = z_mm
            users[v0:v1, u0:u1][nearer] = body + 1
    return np.where(users > 0, dancers_mm, depth).astype(np.uint16), users


def shade_color(depth: np.ndarray) -> np.ndarray:
    """A colour picture to stand for the colour camera's: grey by depth, (H, W, 3) uint8."""
    grey = np.clip(255 - depth // 18, 0, 255).astype(np.uint8)
    return np.stack([grey, grey // 2 + 60, 255 - grey], axis=-1)


class SyntheticImageSource(ReplaySource):
    """``motion`` played as a live sensor with ``kinds`` images (see the module docstring).

    ``images`` precomputed images cycled instead of drawing each frame (for a
    benchmark: the drawing would steal the UI thread's time, as no sensor does);
    0 draws every image from its frame.  ``live=False`` makes it a replay that
    waits for its consumers (to write a whole video at ``speed=None``).
    """

    def __init__(self, motion, *, kinds=(DEPTH,), images: int = 0, live: bool = True, **kwargs):
        super().__init__(motion, **kwargs)
        self.live = live
        self._kinds = tuple(kinds)
        self._cache: list[tuple[np.ndarray, np.ndarray]] = []
        for i in range(min(images, motion.n_frames)):
            self._cache.append(self._draw(motion.positions_m[i], motion.states[i]))
        self.images_delivered = 0

    @property
    def image_kinds(self) -> tuple[str, ...]:
        return self._kinds

    def camera(self, kind: str) -> CameraModel:
        if kind not in self._kinds:
            return super().camera(kind)
        return KINECT_DEPTH_CAMERA

    @property
    def meta(self) -> dict:
        # A live source's meta describes the capture (the recorder makes it the take's own).
        return {"sensor": "synthetic images"}

    @staticmethod
    def _draw(positions_m, states):
        depth, users = render_depth(positions_m, states)
        depth.flags.writeable = users.flags.writeable = False
        return depth, users

    def _deliver(self, frame, due=None) -> None:
        super()._deliver(frame, due)
        if self._cache:
            depth, users = self._cache[frame.index % len(self._cache)]
        else:
            depth, users = self._draw(frame.positions_m, frame.states)
        for kind in self._kinds:
            if kind == DEPTH:
                image = ImageFrame(DEPTH, frame.time_s, frame.index, depth, users)
            else:
                color = shade_color(depth)
                color.flags.writeable = False
                image = ImageFrame(COLOR, frame.time_s, frame.index, color, None)
            self._deliver_image(image)
            self.images_delivered += 1



def take_with_video(path, motion, kinds=(DEPTH,)):
    """Write ``motion`` as the take ``path`` with a video of each of ``kinds`` beside it,
    made from the synthetic images of its frames (every frame, as fast as it goes)."""
    import time

    from kinect.source import SourceState
    from kinect.take import write_take
    from kinect.video import VideoRecorder

    write_take(path, motion)
    source = SyntheticImageSource(motion, kinds=kinds, speed=None, live=False)
    videos = [VideoRecorder(source, path, kind) for kind in kinds]
    for video in videos:
        video.start()
    source.start()
    deadline = time.monotonic() + 120
    while source.status.state is not SourceState.FINISHED:
        assert time.monotonic() < deadline and source.status.state is not SourceState.FAILED
        time.sleep(0.01)
    source.stop()
    for video in videos:
        video.stop(timeout=60)
        assert video.error is None, video.error
    return path

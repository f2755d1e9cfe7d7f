"""A fast dance move with exact truth, for the smoothing tests and benchmarks: a kick.

:func:`kick` rotates the right leg of a still Kinect v1 pose about its hip by a
cosine bump of 1.2 rad (about 70 degrees up and down again), timed so that the
foot's top speed is ``peak_speed_m_s`` (8 m/s by default: a fast dance kick;
a martial-arts kick reaches 10-15).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from convert.skeleton import KINECT_V1

FPS = 30.0
KICK_RAD = 1.2
J = KINECT_V1.index


def kick(pose: np.ndarray, peak_speed_m_s: float = 8.0, seconds: float = 3.0,
         start_s: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``pose`` (20, 3) kicking: times (F,) at 30 fps, positions (F, 20, 3), and (F,) bool
    the frames of the kick."""
    hip = pose[J("HipRight")]
    reach = np.linalg.norm(pose[J("FootRight")] - hip)
    # The bump's top angular speed is pi * KICK_RAD / duration.
    duration = np.pi * KICK_RAD * reach / peak_speed_m_s
    t = np.arange(int(seconds * FPS)) / FPS
    u = np.clip((t - start_s) / duration, 0.0, 1.0)
    angles = KICK_RAD * 0.5 * (1.0 - np.cos(2 * np.pi * u))
    turn = Rotation.from_rotvec(np.outer(angles, [1.0, 0.0, 0.0]))
    p = np.repeat(pose[None], len(t), axis=0)
    for name in ("KneeRight", "AnkleRight", "FootRight"):
        p[:, J(name)] = hip + turn.apply(pose[J(name)] - hip)
    return t, p, (t >= start_s) & (t <= start_s + duration)

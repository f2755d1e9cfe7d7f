"""What to tell a dancer about where they stand: the live view's hint per dancer.

A depth sensor tracks well only inside its range and its field of view; a
dancer who steps out of either loses joints first and the whole skeleton
next.  :func:`view_hint` reads one dancer's joints (camera space metres, as
:mod:`convert.motion`) against the image's camera and says, in this order
of priority:

- ``"not tracked"``: no joint is TRACKED (the sensor sees someone, or the
  slot is calibrating, but has no skeleton);
- ``"too close"``: the nearest reported joint is nearer than ``near_m``;
- ``"too far"``: the farthest reported joint is beyond ``far_m``;
- ``"partly out of view"``: a reported joint projects outside the image;
- None: nothing to say.

"Reported" joints are TRACKED or INFERRED with a position: the sensor
infers the joints it cannot see, so an inferred hand outside the image is
exactly the sign that the dancer is leaving the view.  The defaults are
the Kinect v1's default depth range (0.8 to 4.0 m, near mode off).
"""

from __future__ import annotations

import numpy as np

from convert.motion import NOT_TRACKED, TRACKED, Frame
from kinect.images import CameraModel

#: The Kinect v1's default depth range, in metres.
NEAR_LIMIT_M = 0.8
FAR_LIMIT_M = 4.0

NOT_TRACKED_HINT = "not tracked"
TOO_CLOSE_HINT = "too close"
TOO_FAR_HINT = "too far"
OUT_OF_VIEW_HINT = "partly out of view"


def view_hint(positions_m: np.ndarray, states: np.ndarray, camera: CameraModel, *,
              near_m: float = NEAR_LIMIT_M, far_m: float = FAR_LIMIT_M) -> str | None:
    """The hint for one dancer: ``positions_m`` (joints, 3) camera-space metres (NaN
    where missing), ``states`` (joints,) joint states; None when all is well."""
    positions_m = np.asarray(positions_m, dtype=np.float64)
    states = np.asarray(states)
    present = np.isfinite(positions_m).all(axis=-1)
    reported = present & (states != NOT_TRACKED)
    if not (reported & (states == TRACKED)).any():
        return NOT_TRACKED_HINT
    depth_m = positions_m[reported, 2]
    if depth_m.min() < near_m:
        return TOO_CLOSE_HINT
    if depth_m.max() > far_m:
        return TOO_FAR_HINT
    if not camera.inside(camera.project(positions_m[reported])).all():
        return OUT_OF_VIEW_HINT
    return None


def hints(frame: Frame, camera: CameraModel, *, near_m: float = NEAR_LIMIT_M,
          far_m: float = FAR_LIMIT_M) -> dict[int, str]:
    """The hints of ``frame``'s dancers (occupied body slots) that have one, by body slot."""
    found = {}
    for slot in frame.tracked_bodies:
        text = view_hint(frame.positions_m[slot], frame.states[slot], camera,
                         near_m=near_m, far_m=far_m)
        if text is not None:
            found[int(slot)] = text
    return found

"""The live view's hint per dancer (kinect.view_hints)."""

from __future__ import annotations

import numpy as np
import pytest

from convert.motion import INFERRED, NOT_TRACKED, TRACKED, Frame
from convert.skeleton import NITE2
from kinect.images import CameraModel
from kinect.view_hints import (FAR_LIMIT_M, NEAR_LIMIT_M, NOT_TRACKED_HINT, OUT_OF_VIEW_HINT,
                               TOO_CLOSE_HINT, TOO_FAR_HINT, hints, view_hint)

KINECT_DEPTH = CameraModel(640, 480, 1.0225999, 0.79661566, mirrored=True)
J = len(NITE2)


def dancer(z_m=2.5, x_m=0.0):
    """(J, 3) a figure 1.4 m tall and 0.4 m wide centred at (x_m, 0, z_m); all TRACKED."""
    k = np.arange(J)
    positions = np.column_stack([x_m + np.linspace(-0.2, 0.2, J), np.linspace(0.7, -0.7, J),
                                 np.full(J, z_m) + 0.01 * (k % 3)])
    return positions, np.full(J, TRACKED, dtype=np.int8)


def test_a_dancer_well_inside_the_view_has_no_hint():
    assert view_hint(*dancer(), KINECT_DEPTH) is None


def test_no_tracked_joint_is_not_tracked():
    p, s = dancer()
    assert view_hint(p, np.full(J, NOT_TRACKED, np.int8), KINECT_DEPTH) == NOT_TRACKED_HINT
    assert view_hint(p, np.full(J, INFERRED, np.int8), KINECT_DEPTH) == NOT_TRACKED_HINT
    assert view_hint(np.full((J, 3), np.nan), s, KINECT_DEPTH) == NOT_TRACKED_HINT


def test_nearer_than_the_near_limit_is_too_close():
    p, s = dancer(z_m=2.0)
    p[7, 2] = NEAR_LIMIT_M - 0.01  # a hand at the centre reaching towards the sensor
    assert view_hint(p, s, KINECT_DEPTH) == TOO_CLOSE_HINT
    p[7, 2] = NEAR_LIMIT_M + 0.01
    assert view_hint(p, s, KINECT_DEPTH) is None


def test_beyond_the_far_limit_is_too_far():
    p, s = dancer(z_m=FAR_LIMIT_M - 0.05)
    assert view_hint(p, s, KINECT_DEPTH) is None
    p, s = dancer(z_m=FAR_LIMIT_M + 0.2)
    assert view_hint(p, s, KINECT_DEPTH) == TOO_FAR_HINT


def test_a_joint_outside_the_image_is_partly_out_of_view():
    p, s = dancer(z_m=2.0)
    half_width_m = 2.0 * np.tan(KINECT_DEPTH.fov_h_rad / 2)
    p[5, 0] = half_width_m + 0.05  # beyond the image's edge at 2 m
    assert view_hint(p, s, KINECT_DEPTH) == OUT_OF_VIEW_HINT
    p[5, 0] = -(half_width_m + 0.05)  # the other side, mirrored or not
    assert view_hint(p, s, KINECT_DEPTH) == OUT_OF_VIEW_HINT
    p[5, 0] = half_width_m - 0.05
    assert view_hint(p, s, KINECT_DEPTH) is None


def test_an_inferred_joint_counts_a_lost_one_does_not():
    p, s = dancer(z_m=2.0)
    p[7] = (0.0, 2.0, 2.0)  # above the image's top edge at 2 m (half height 0.84 m)
    s[7] = INFERRED
    assert view_hint(p, s, KINECT_DEPTH) == OUT_OF_VIEW_HINT
    s[7] = NOT_TRACKED
    assert view_hint(p, s, KINECT_DEPTH) is None


def test_distance_comes_before_the_view():
    p, s = dancer(z_m=0.6, x_m=1.0)  # too close and off to the side
    assert view_hint(p, s, KINECT_DEPTH) == TOO_CLOSE_HINT


def test_the_limits_are_parameters():
    p, s = dancer(z_m=3.0)
    assert view_hint(p, s, KINECT_DEPTH, far_m=2.5) == TOO_FAR_HINT
    assert view_hint(p, s, KINECT_DEPTH, near_m=3.5) == TOO_CLOSE_HINT


def test_hints_by_body_slot_for_the_dancers_that_need_one():
    a, sa = dancer(z_m=2.0)
    b, sb = dancer(z_m=5.0)
    c = np.full((J, 3), np.nan)
    positions = np.stack([a, b, c, c]).astype(np.float32)
    states = np.stack([sa, sb, np.zeros(J, np.int8), np.zeros(J, np.int8)])
    # Slot 2 is a dancer calibrating (an id, no joints); slot 3 is empty.
    frame = Frame(index=1, time_s=0.0, positions_m=positions, states=states,
                  body_ids=np.array([4, 7, 9, 0], dtype=np.uint64))
    assert hints(frame, KINECT_DEPTH) == {1: TOO_FAR_HINT, 2: NOT_TRACKED_HINT}
    assert hints(frame, KINECT_DEPTH, far_m=6.0) == {2: NOT_TRACKED_HINT}


@pytest.mark.parametrize("mirrored", [True, False])
def test_hints_do_not_depend_on_mirroring_for_a_centred_dancer(mirrored):
    camera = CameraModel(640, 480, 1.0225999, 0.79661566, mirrored=mirrored)
    assert view_hint(*dancer(), camera) is None

"""The 3D view's framing rules without Qt or GL: the history ring, outliers,
the camera fit, easing and the floor under the dancers (app.framing)."""

from __future__ import annotations

import numpy as np
import pytest

from app.framing import (FLOOR_LIMIT_M, FLOOR_X_RANGE_M, FLOOR_Z_RANGE_M, Camera, PointHistory,
                         camera_to_world, ease_camera, expected_points, fit_camera, floor_under,
                         scene_points)


def dancer(x_m: float, z_m: float, n: int = 20, seed: int = 0) -> np.ndarray:
    """(n, 3) a standing dancer's joints around (x, z), feet at -1 m, 1.8 m tall."""
    rng = np.random.default_rng(seed)
    p = np.c_[rng.uniform(-0.4, 0.4, n), np.linspace(-1.0, 0.8, n), rng.uniform(-0.2, 0.2, n)]
    return (p + (x_m, 0.0, z_m)).astype(np.float32)


def test_camera_to_world_is_a_rotation_with_camera_y_up():
    m = camera_to_world(np.eye(3))
    assert np.isclose(np.linalg.det(m), 1.0)
    assert np.allclose(camera_to_world([0, 1, 0]), [0, 0, 1])


def test_history_keeps_the_last_frames_that_showed_someone():
    h = PointHistory(capacity=3)
    assert h.points().shape == (0, 3)
    for k in range(5):
        assert h.push(np.full((2, 3), float(k)))
    assert h.frames == 3
    assert sorted(set(h.points()[:, 0])) == [2.0, 3.0, 4.0]  # the two oldest went
    assert not h.push(np.full((2, 3), np.nan))  # nobody shown: not kept, nothing forgotten
    assert sorted(set(h.points()[:, 0])) == [2.0, 3.0, 4.0]
    half = np.array([[5.0, 5, 5], [np.nan, np.nan, np.nan]])
    h.push(half)
    assert np.isfinite(h.points()).all() and len(h.points()) == 5
    h.push(np.zeros((4, 3)))  # another size (another joint set): starts over
    assert h.frames == 1 and len(h.points()) == 4
    h.clear()
    assert h.frames == 0 and len(h.points()) == 0


def test_scene_points_drop_absurd_outliers_but_keep_dancers_far_apart():
    two = np.concatenate([dancer(-3.0, 2.5, seed=1), dancer(3.0, 2.5, seed=2)] * 30)
    glitch = np.array([[50.0, 0.0, 2.5], [0.0, -40.0, 2.0], [0.0, 0.0, 80.0]], np.float32)
    kept = scene_points(np.concatenate([two, glitch, [[np.nan, 0, 0]]]))
    assert len(kept) == len(two)
    assert kept[:, 0].min() < -3.3 and kept[:, 0].max() > 3.3  # both dancers whole
    assert scene_points(np.empty((0, 3))).shape == (0, 3)


def inside(points_m, camera: Camera, *, azimuth_deg, elevation_deg, fov_deg, width_px, height_px):
    """An independent pinhole projection (not the fit's formula): pixel
    coordinates of each point for this orbit camera, and whether it is in front."""
    az, el = np.radians(azimuth_deg), np.radians(elevation_deg)
    eye = np.array(camera.center_world) + camera.distance_m * np.array(
        [np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    forward = np.array(camera.center_world) - eye
    forward /= np.linalg.norm(forward)
    right = np.array([-np.sin(az), np.cos(az), 0.0])
    up = np.cross(right, forward)
    rel = camera_to_world(points_m).astype(np.float64) - eye
    depth = rel @ forward
    f = (width_px / 2) / np.tan(np.radians(fov_deg) / 2)
    x = width_px / 2 + f * (rel @ right) / depth
    y = height_px / 2 - f * (rel @ up) / depth
    return (depth > 0) & (x >= 0) & (x <= width_px) & (y >= 0) & (y <= height_px), x, y


@pytest.mark.parametrize("azimuth_deg, elevation_deg", [(-90, 0), (0, 0), (-90, 90), (-60, 15)])
@pytest.mark.parametrize("width_px, height_px", [(640, 480), (320, 480), (640, 200)])
def test_fit_puts_every_point_in_view_and_fills_it(azimuth_deg, elevation_deg, width_px, height_px):
    points = np.concatenate([dancer(-1.5, 2.0, seed=3), dancer(1.5, 3.2, seed=4)])
    view = dict(azimuth_deg=azimuth_deg, elevation_deg=elevation_deg, fov_deg=60.0,
                width_px=width_px, height_px=height_px)
    camera = fit_camera(points, **view)
    ok, x, y = inside(points, camera, **view)
    assert ok.all()
    # Not a speck: the points span most of the width or the height.
    assert max(np.ptp(x) / width_px, np.ptp(y) / height_px) > 0.5


def test_fit_frames_points_far_from_where_dancers_are_expected():
    # A Labanotation-like capture: one person 0.5-1.4 m from the sensor, well
    # outside the expected 2-3.5 m; and a BVH in the wrong units, 20 m away.
    for points in (dancer(0.2, 0.9, seed=5), dancer(-25.0, 30.0, seed=6) * 10):
        view = dict(azimuth_deg=-60.0, elevation_deg=15.0, fov_deg=60.0, width_px=640, height_px=480)
        camera = fit_camera(points, **view)
        ok, x, y = inside(points, camera, **view)
        assert ok.all()
        assert np.ptp(y) > 0.5 * 480


def test_expected_area_stands_on_the_floor():
    corners = expected_points(-0.8)
    assert corners[:, 1].min() == pytest.approx(-0.8)
    assert corners.shape == (8, 3)


def test_easing_converges_without_overshoot_or_jumps():
    current = Camera((0.0, 0.0, 0.0), 2.0)
    target = Camera((3.0, -1.0, 0.5), 6.0)
    start = np.r_[current.center_world, current.distance_m]
    goal = np.r_[target.center_world, target.distance_m]
    gaps = []
    for _ in range(120):
        before = np.r_[current.center_world, current.distance_m]
        current = ease_camera(current, target)
        now = np.r_[current.center_world, current.distance_m]
        assert np.linalg.norm(now - before) < 0.1 * np.linalg.norm(goal - start)  # no jump
        # Each coordinate stays between where it started and the target.
        assert ((now - start) * (goal - now) >= -1e-12).all()
        gaps.append(np.linalg.norm(goal - now))
    assert all(b < a for a, b in zip(gaps, gaps[1:]))
    assert gaps[-1] < 1e-3 * np.linalg.norm(goal - start)


def test_floor_is_the_known_one_else_under_the_lowest_joint():
    points = np.concatenate([dancer(0.0, 2.5), [[0.0, -1.2, 2.5]]])
    assert floor_under(points, -0.9, -1.0).y_m == pytest.approx(-0.9)
    assert floor_under(points, None, -1.0).y_m == pytest.approx(-1.2)
    assert floor_under(np.empty((0, 3)), None, -1.0).y_m == -1.0
    usual = floor_under(np.empty((0, 3)), None, -1.0)
    assert usual.x_range_m == FLOOR_X_RANGE_M and usual.z_range_m == FLOOR_Z_RANGE_M


def test_floor_grid_reaches_dancers_outside_the_usual_area_within_a_limit():
    far = floor_under(dancer(-6.2, 9.0), None, -1.0)
    assert far.x_range_m[0] <= -6.6 - 1.0 and far.z_range_m[1] >= 9.2 + 1.0
    assert all(float(v).is_integer() for v in far.x_range_m + far.z_range_m)
    huge = floor_under(dancer(0.0, 500.0), None, -1.0)
    assert huge.z_range_m[1] == FLOOR_LIMIT_M

"""level_floor: the floor found (sensor plane, else fitted to the feet) and levelled to Y = 0."""

from __future__ import annotations

import time

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from convert.cleanup import track_of
from convert.cleanup import floor as fl
from convert.motion import NOT_TRACKED
from convert.skeleton import KINECT_V1, JointSet
from kinect.recordings import open_recording
from tests import kinect_sim
from tests.feet_fixtures import in_camera, sensor, stance, track_of_positions, walker

FEET = [KINECT_V1.index(n) for n in ("FootLeft", "FootRight")]


@pytest.fixture(scope="module")
def world():
    return walker(20.0)


@pytest.mark.parametrize("tilt_deg, axis, height_m", [(7.0, (1, 0, 0), 0.9), (3.0, (0.6, 0, 0.8), 1.2),
                                                      (12.0, (0, 0, 1), 0.8), (2.0, (1, 0, 0), 0.75)])
def test_a_tilted_raised_floor_is_levelled_exactly(world, tilt_deg, axis, height_m):
    camera, _ = in_camera(world, sensor(tilt_deg, axis), height_m)
    cleaned, report = fl.level_floor(track_of_positions(camera))
    assert report.summary.startswith(f"floor {fl.FITTED}: tilt {tilt_deg:.1f}° levelled, raised "
                                     f"{height_m * 100:.1f} cm")
    assert report.figures["tilt_deg"] == pytest.approx(tilt_deg, abs=1e-6)
    assert report.figures["height_moved_cm"] == pytest.approx(height_m * 100, abs=1e-4)
    # A tilt about a horizontal axis is undone by the smallest rotation back: the world again.
    np.testing.assert_allclose(cleaned.positions_m, world, atol=1e-6)
    np.testing.assert_array_equal(cleaned.floor_plane, [0.0, 1.0, 0.0, 0.0])


def test_the_sensor_plane_is_used_when_the_take_has_one(world):
    camera, plane = in_camera(world, sensor(5.0), 0.95)
    # The sensor's plane wins over feet that stand a few centimetres above it.
    camera[:, FEET] += 0.04 * plane[:3]
    cleaned, report = fl.level_floor(track_of_positions(camera, floor_plane=plane * 2.0))
    assert report.summary == f"floor {fl.SENSOR}: tilt 5.0° levelled, raised 95.0 cm"
    np.testing.assert_allclose(cleaned.positions_m[:, FEET, 1][stance()], 0.04, atol=1e-9)


def test_without_a_plane_the_floor_is_fitted_to_the_feet(world):
    camera, plane = in_camera(world, sensor(5.0), 0.95)
    camera[:, FEET] += 0.04 * plane[:3]
    cleaned, report = fl.level_floor(track_of_positions(camera))
    assert report.summary == f"floor {fl.FITTED}: tilt 5.0° levelled, raised 91.0 cm"
    np.testing.assert_allclose(cleaned.positions_m[:, FEET, 1][stance()], 0.0, atol=1e-9)


@pytest.mark.parametrize("plane, why", [
    ((0.0, 0.0, 0.0, 0.0), "the sensor found no floor"),
    ((0.0, 0.0, -1.0, 3.0), "the sensor's floor plane is tilted 90°, not a floor"),
    ((0.0, 1.0, 0.0, 0.5), "the sensor's floor plane is -40 cm from the planted feet"),
    ((np.nan, 1.0, 0.0, 0.9), "the sensor found no floor"),
])
def test_an_implausible_sensor_plane_is_refused_and_said(world, plane, why):
    camera, _ = in_camera(world, sensor(0.0), 0.9)
    cleaned, report = fl.level_floor(track_of_positions(camera, floor_plane=plane))
    assert report.summary == f"floor {fl.FITTED} ({why}): tilt 0.0° levelled, raised 90.0 cm"
    np.testing.assert_allclose(cleaned.positions_m, world, atol=1e-9)


def test_a_level_take_with_feet_on_the_floor_comes_out_unchanged(world):
    track = track_of_positions(world)
    cleaned, report = fl.level_floor(track)
    assert report.figures == {"tilt_deg": 0.0, "height_moved_cm": 0.0}
    np.testing.assert_array_equal(cleaned.positions_m, world)


@pytest.mark.parametrize("name", list(kinect_sim.MOTIONS))
def test_the_level_cmu_truth_is_only_moved_to_its_foot_joints(data_dir, name, monkeypatch):
    """The noiseless CMU truth (floor at y = 0 under the soles) keeps its direction: only
    lowered so that its planted foot joints (the ball of the foot, 2-9 cm up) are at 0.
    Its feet's own pose fits a slope below the resolution, which is what keeps it level."""
    truth = kinect_sim.truth_world(name, data_dir)
    with monkeypatch.context() as patch:
        patch.setattr(fl, "FIT_TILT_RESOLUTION_DEG", 0.0)
        own_deg = fl.fit_floor(track_of_positions(truth)).tilt_deg
    print(f"\n{name}: the level truth's feet fit {own_deg:.2f}°")
    assert own_deg < fl.FIT_TILT_RESOLUTION_DEG
    cleaned, report = fl.level_floor(track_of_positions(truth))
    assert report.figures["tilt_deg"] == 0.0
    assert -10.0 < report.figures["height_moved_cm"] < 0.0
    np.testing.assert_allclose(cleaned.positions_m - truth,
                               np.broadcast_to([0.0, report.figures["height_moved_cm"] / 100, 0.0],
                                               truth.shape), atol=1e-12)


@pytest.mark.parametrize("name", ["salsa_lead", "salsa_follow"])
def test_a_pitched_sensor_over_the_jittered_salsa_is_found_to_a_degree(data_dir, name):
    import dataclasses

    profile = dataclasses.replace(kinect_sim.CLEAN, tilt_deg=12.0, jitter_m=(0.003, 0.003, 0.006),
                                  jitter_rho=0.3, distal_jitter=1.5)
    take = kinect_sim.simulate(name, profile, 0, data_dir=data_dir)
    floor = fl.find_floor(track_of(take.motion, 0))
    error_deg = np.degrees(np.arccos(np.clip(floor.normal @ take.floor_plane[:3], -1.0, 1.0)))
    print(f"\n{name}: a 12° pitch found as {floor.tilt_deg:.2f}°, {error_deg:.2f}° off")
    assert floor.source == fl.FITTED and error_deg < 1.0


def test_orientations_turn_with_the_take(world):
    rotation = sensor(6.0, (0.3, 0.0, 1.0))
    camera, _ = in_camera(world, rotation, 1.0)
    rng = np.random.default_rng(3)
    world_q = Rotation.random(world.shape[0] * world.shape[1], random_state=rng)
    camera_q = (rotation * world_q).as_quat().reshape(world.shape[0], world.shape[1], 4)
    cleaned, _ = fl.level_floor(track_of_positions(camera, orientations=camera_q))
    # Levelled, each absolute orientation is the world's again (the same turn as the positions).
    got = Rotation.from_quat(cleaned.orientations_abs.reshape(-1, 4))
    assert np.degrees((got * world_q.inv()).magnitude()).max() < 1e-4


def test_without_foot_data_the_take_is_unchanged_and_said(world):
    track = track_of_positions(world)
    legs = [KINECT_V1.index(n) for n in ("AnkleLeft", "FootLeft", "AnkleRight", "FootRight")]
    positions = track.positions_m.copy()
    positions[:, legs] = np.nan
    states = track.states.copy()
    states[:, legs] = NOT_TRACKED
    unknown_legs = JointSet("bvh", tuple(f"j{i}" for i in range(20)), KINECT_V1.parents, np.arange(20))
    for blind in (track.replace(positions_m=positions, states=states),
                  track.replace(joint_set=unknown_legs)):
        cleaned, report = fl.level_floor(blind)
        assert report.summary == f"floor {fl.UNCHANGED}"
        assert cleaned is blind


def test_the_ankle_stands_in_for_a_missing_foot(world):
    camera, _ = in_camera(world, sensor(4.0), 0.9)
    track = track_of_positions(camera)
    states = track.states.copy()
    states[:, FEET] = NOT_TRACKED
    positions = track.positions_m.copy()
    positions[:, FEET] = np.nan
    # The walker's ankles stand 8 cm up; the stand-in assumes 5.5 cm.
    cleaned, report = fl.level_floor(track.replace(positions_m=positions, states=states))
    assert report.figures["tilt_deg"] == pytest.approx(4.0, abs=1e-6)
    # (lowered along the camera's Y, 4° off the vertical: 0.1 mm less)
    expected_cm = 90.0 - 8.0 + fl.ANKLE_ABOVE_FOOT_M * 100
    assert report.figures["height_moved_cm"] == pytest.approx(expected_cm, abs=0.02)


def real_takes():
    from tests.conftest import SHARED_DATA

    return [p for pattern in ("msrc-12/*.csv", "precog-2016/Seq*.csv", "utkinect-action3d/joints_*.txt",
                              "msr-action3d/a*_skeleton3D.txt", "keraal/G3-Kinect-*.txt",
                              "labanotation-kinect2/Ges*.csv")
            for p in sorted(SHARED_DATA.glob(pattern))]


@pytest.mark.parametrize("path", real_takes(), ids=lambda p: p.name)
def test_real_recordings_are_levelled_with_their_feet_on_the_floor(data_dir, path):
    track = track_of(open_recording(path), 0)
    cleaned, report = fl.level_floor(track)
    print(f"\n{path.parent.name}/{path.name}: {report.summary}")
    if report.summary == f"floor {fl.UNCHANGED}":
        assert cleaned is track
        return
    assert report.summary.startswith(f"floor {fl.FITTED}")
    assert 0.0 <= report.figures["tilt_deg"] <= fl.MAX_TILT_DEG
    # The dancers stand 0.6-1.3 m below the sensor, and after levelling their planted feet on 0.
    assert 60.0 < report.figures["height_moved_cm"] < 130.0
    again = fl.fit_floor(cleaned)
    assert again.tilt_deg == 0.0 and abs(again.offset_m) < 0.005


def test_an_hour_is_levelled_in_time(world):
    frames = 108_000
    hour = np.concatenate([world, world[::-1]] * (frames // (2 * len(world)) + 1))[:frames]
    camera, _ = in_camera(hour, sensor(6.0), 0.9)
    track = track_of_positions(camera)
    start = time.perf_counter()
    cleaned, report = fl.level_floor(track)
    elapsed_s = time.perf_counter() - start
    print(f"\nlevel_floor on 1 hour (108,000 frames, 20 joints): {elapsed_s:.2f} s; {report.summary}")
    assert report.figures["tilt_deg"] == pytest.approx(6.0, abs=1e-6)
    np.testing.assert_allclose(cleaned.positions_m[::997], hour[::997], atol=1e-6)


def test_a_tilt_the_feet_show_only_roughly_is_not_applied(data_dir):
    # The UTKinect-like profile: breathing bones move the planted feet by centimetres, so
    # a fitted pitch is uncertain by more than a degree; levelling by it would turn every
    # bone of the take by the error.  Only the height is corrected, and the report says so.
    from convert.cleanup import clean_track, glitches, smooth, swaps

    take = kinect_sim.simulate("131_02", "utkinect", 0, data_dir=data_dir)
    # As the floor step sees the take: after swaps, glitches and smoothing.
    track, _ = clean_track(track_of(take.motion, 0),
                           steps=(swaps.undo_swaps, glitches.remove_glitches, smooth.smooth_track))
    floor = fl.find_floor(track)
    assert floor.source == fl.FITTED and floor.tilt_deg == 0.0
    assert "too roughly" in floor.note
    cleaned, report = fl.level_floor(track)
    assert report.figures["tilt_deg"] == 0.0 and "too roughly" in report.summary
    np.testing.assert_allclose(report.frame_change[:3, :3], np.eye(3))

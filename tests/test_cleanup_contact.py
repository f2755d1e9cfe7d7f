"""hold_planted_feet: planted feet held still, the legs following by two-bone IK, skate reported."""

from __future__ import annotations

import time

import numpy as np
import pytest

from convert.cleanup import Track, track_of
from convert.cleanup import contact as ct
from convert.cleanup.floor import level_floor, runs
from convert.motion import NOT_TRACKED, TRACKED
from convert.skeleton import KINECT_V1, NITE2, JointSet
from kinect.recordings import open_recording
from tests import kinect_sim
from tests.feet_fixtures import FPS, stance, track_of_positions, walker
from tests.test_cleanup_floor import real_takes

J = KINECT_V1.index
LEGS = {side: [J(f"{joint}{side}") for joint in ("Hip", "Knee", "Ankle", "Foot")]
        for side in ("Left", "Right")}
# A Kinect's standing foot wanders: 4 mm round a slow ellipse, up to 2.5 cm/s.
WANDER_M = 0.004
WANDER_HZ = 0.8


def skating(p: np.ndarray) -> np.ndarray:
    """The walker with each foot and ankle wandering horizontally all the time (the
    sensor's), and the knee half as much."""
    t = np.arange(len(p)) / FPS
    out = p.copy()
    for k, side in enumerate(("Left", "Right")):
        phase = 2 * np.pi * WANDER_HZ * t + k
        wander = WANDER_M * np.stack([np.sin(phase), np.zeros_like(t), np.cos(0.7 * phase)], axis=1)
        hip, knee, ankle, foot = LEGS[side]
        out[:, ankle] += wander
        out[:, foot] += wander
        out[:, knee] += wander / 2
    return out


def lengths(p: np.ndarray, side: str) -> np.ndarray:
    hip, knee, ankle, _ = LEGS[side]
    return np.stack([np.linalg.norm(p[:, knee] - p[:, hip], axis=-1),
                     np.linalg.norm(p[:, ankle] - p[:, knee], axis=-1)], axis=-1)


@pytest.fixture(scope="module")
def world():
    return walker(20.0)


def test_feet_that_really_stand_still_are_not_touched(world):
    track = track_of_positions(world)
    cleaned, report = ct.hold_planted_feet(track)
    # Each foot stands 20 times in 20 s (0.6 s every second), already still.
    assert report.figures["contacts"] == 40
    assert report.figures["skate_before_cm"] == report.figures["skate_after_cm"] == 0.0
    assert cleaned is track


def test_a_skating_foot_is_held_still_and_the_leg_follows(world):
    skated = skating(world)
    cleaned, report = ct.hold_planted_feet(track_of_positions(skated))
    p = cleaned.positions_m
    print(f"\n{report.summary}")
    assert report.figures["contacts"] == 40 and report.figures["unreached_frames"] == 0
    assert report.figures["skate_before_cm"] > 50 * report.figures["skate_after_cm"]
    standing = stance()
    for k, side in enumerate(("Left", "Right")):
        hip, knee, ankle, foot = LEGS[side]
        # Inside each contact (the foot's stance, less the edges the speed threshold
        # needs) the foot stays put: one place per contact, to a micrometre.
        for start, stop in runs(standing[:, k]):
            if stop - start < 10:
                continue    # cut short by the end of the take
            inner = slice(start + 3, stop - 3)
            assert np.ptp(p[inner, foot][:, [0, 2]], axis=0).max() < 1e-6
            # ...and where the walker's own foot stood, give or take the wander's mean.
            assert np.abs(p[inner, foot] - world[inner, foot]).max() < 2 * WANDER_M
        # The thigh and shin keep the lengths of their frame, the foot its offset to the ankle.
        np.testing.assert_allclose(lengths(p, side), lengths(skated, side), atol=1e-9)
        np.testing.assert_allclose(p[:, foot] - p[:, ankle], skated[:, foot] - skated[:, ankle],
                                   atol=1e-12)
        # The hip does not move; the knee moves no more than the ankle does (bent legs).
        np.testing.assert_array_equal(p[:, hip], skated[:, hip])
        moved = np.linalg.norm(p - skated, axis=-1)
        assert (moved[:, knee] <= 1.5 * moved[:, ankle] + 1e-9).all()


def test_no_pop_at_the_edges_of_a_contact(world):
    skated = skating(world)
    cleaned, _ = ct.hold_planted_feet(track_of_positions(skated))
    correction = cleaned.positions_m - skated
    # The correction changes by at most a few mm from one frame to the next (fading in and out
    # over BLEND_S, cancelling a wander of 1 mm a frame inside contacts)...
    step = np.linalg.norm(np.diff(correction, axis=0), axis=-1).max()
    assert step < 0.003
    # ...so the feet move no faster than they did, plus that.
    for side in ("Left", "Right"):
        for j in LEGS[side][1:]:
            before = np.linalg.norm(np.diff(skated[:, j], axis=0), axis=-1)
            after = np.linalg.norm(np.diff(cleaned.positions_m[:, j], axis=0), axis=-1)
            assert (after <= before + 0.003).all()


def test_contacts_do_not_flicker_near_a_threshold():
    t = np.arange(90) / FPS
    heights = np.zeros(90)
    # Still, then between the two speed thresholds, then moving off.
    speed = np.concatenate([np.full(10, 0.02), np.tile([0.06, 0.09], 30), np.full(20, 0.5)])
    assert ct.contacts(t, heights, speed).tolist() == [[0, 70]]
    # Never below the 'on' threshold: no contact at all.
    assert ct.contacts(t, heights, np.full(90, 0.07)).tolist() == []
    # Lifted past the 'off' height, the contact ends; one shorter than MIN_CONTACT_S is none.
    lifted = np.where(np.arange(90) < 40, ct.HEIGHT_ON_M + 0.01, ct.HEIGHT_OFF_M + 0.01)
    lifted[:10] = 0.0
    assert ct.contacts(t, lifted, np.full(90, 0.02)).tolist() == [[0, 40]]
    lifted[3:40] = ct.HEIGHT_OFF_M + 0.01
    assert ct.contacts(t, lifted, np.full(90, 0.02)).tolist() == []


def test_a_slide_is_the_dancers_and_is_not_held():
    t = np.arange(60) / FPS
    # 3 cm/s for two seconds: slow enough to stand, but 6 cm from end to end.
    points = np.stack([0.03 * t, np.zeros_like(t), np.zeros_like(t)], axis=1)
    spans = ct.contacts(t, np.zeros(60), np.full(60, 0.03))
    assert spans.tolist() == [[0, 60]]
    kept, targets = ct.held(points, spans, np.array([0.0, 1.0, 0.0]))
    assert len(kept) == 0 and len(targets) == 0
    # The same stand wandering 1 cm is held, at its median.
    wander = points * (0.01 / 0.06)
    kept, targets = ct.held(wander, spans, np.array([0.0, 1.0, 0.0]))
    assert kept.tolist() == [[0, 60]]
    np.testing.assert_allclose(targets, [np.median(wander, axis=0)])


def test_two_bone_ik_keeps_the_lengths_and_the_bend():
    rng = np.random.default_rng(5)
    n = 500
    hip = rng.normal(0.0, 0.1, (n, 3)) + [0.0, 0.9, 0.0]
    thigh, shin = rng.uniform(0.35, 0.5, n), rng.uniform(0.35, 0.5, n)
    down = np.array([0.0, -1.0, 0.0])
    bend = np.array([0.0, 0.0, 1.0])
    angle = rng.uniform(0.4, 1.2, n)
    knee = hip + thigh[:, None] * (np.cos(angle / 2)[:, None] * down + np.sin(angle / 2)[:, None] * bend)
    ankle = knee + shin[:, None] * (np.cos(angle / 2)[:, None] * down - np.sin(angle / 2)[:, None] * bend)
    target = ankle + rng.normal(0.0, 0.02, (n, 3)) * [1, 0, 1]
    new_knee, new_ankle, reached = ct.two_bone_ik(hip, knee, ankle, target, np.tile(bend, (n, 1)))
    assert reached.all()
    np.testing.assert_allclose(new_ankle, target, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(new_knee - hip, axis=1), thigh, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(new_ankle - new_knee, axis=1), shin, atol=1e-12)
    # The knee still bends forward (+Z), by about as much.
    assert (new_knee[:, 2] - hip[:, 2] > (target[:, 2] - hip[:, 2]) / 2).all()
    # Out of reach: as far as the straight leg goes, along the line to the target.
    far = hip + [0.0, -2.0, 0.0]
    new_knee, new_ankle, reached = ct.two_bone_ik(hip, knee, ankle, far, np.tile(bend, (n, 1)))
    assert not reached.any()
    np.testing.assert_allclose(np.linalg.norm(new_ankle - hip, axis=1), ct.MAX_REACH * (thigh + shin))
    np.testing.assert_allclose(new_ankle[:, [0, 2]], hip[:, [0, 2]], atol=1e-12)


def test_without_legs_or_floor_the_take_is_unchanged_and_said(world):
    track = track_of_positions(world)
    unknown_legs = JointSet("bvh", tuple(f"j{i}" for i in range(20)), KINECT_V1.parents, np.arange(20))
    cleaned, report = ct.hold_planted_feet(track.replace(joint_set=unknown_legs))
    assert report.summary == "feet: no legs in this joint set: unchanged"
    feet = [j for side in LEGS.values() for j in side[2:]]
    positions, states = track.positions_m.copy(), track.states.copy()
    positions[:, feet], states[:, feet] = np.nan, NOT_TRACKED
    blind = track.replace(positions_m=positions, states=states)
    cleaned, report = ct.hold_planted_feet(blind)
    assert report.summary == "feet: no floor found: unchanged" and cleaned is blind


@pytest.mark.parametrize("name", list(kinect_sim.MOTIONS))
def test_the_cmu_truth_changes_by_millimetres(data_dir, name):
    """The noiseless truth's own feet slide and swivel (the dance): only its truly still
    stands are held, which moves its joints by millimetres."""
    track = track_of_positions(kinect_sim.truth_world(name, data_dir))
    cleaned, report = ct.hold_planted_feet(level_floor(track)[0])
    moved = np.linalg.norm(cleaned.positions_m - level_floor(track)[0].positions_m, axis=-1)
    p99_mm, max_mm = np.percentile(moved, 99) * 1000, moved.max() * 1000
    print(f"\n{name}: {report.summary}; joints moved p99 {p99_mm:.1f} mm, max {max_mm:.1f} mm")
    assert p99_mm < 10.0 and max_mm < 25.0


@pytest.mark.parametrize("path", real_takes(), ids=lambda p: p.name)
def test_real_recordings_get_plausible_skate_figures(data_dir, path):
    track, _ = level_floor(track_of(open_recording(path), 0))
    cleaned, report = ct.hold_planted_feet(track)
    print(f"\n{path.parent.name}/{path.name}: {report.summary}, "
          f"{report.figures['unreached_frames']:.0f} frames out of reach")
    figures = report.figures
    assert figures["skate_after_cm"] <= 0.1 * figures["skate_before_cm"] + 5.0
    # Standing Kinect feet wander by 1-8 cm/s: a contact held a second skated centimetres.
    if figures["contacts"]:
        assert 0.0 < figures["skate_before_cm_per_min"] < 3000.0
    np.testing.assert_array_equal(np.isnan(cleaned.positions_m), np.isnan(track.positions_m))
    moved = np.linalg.norm(cleaned.positions_m - track.positions_m, axis=-1)
    assert np.nanmax(moved, initial=0.0) < 0.05
    for side in ("Left", "Right"):
        changed = np.nanmax(moved[:, LEGS[side]], axis=1, initial=0.0) > 0
        np.testing.assert_allclose(lengths(cleaned.positions_m, side)[changed],
                                   lengths(track.positions_m, side)[changed], atol=1e-9)


def test_an_hour_of_skating_feet_is_held_in_time(world):
    frames = 108_000
    skated = skating(world)
    hour = np.concatenate([skated] * (frames // len(skated) + 1))[:frames]
    track = track_of_positions(hour)
    start = time.perf_counter()
    cleaned, report = ct.hold_planted_feet(track)
    elapsed_s = time.perf_counter() - start
    print(f"\nhold_planted_feet on 1 hour (108,000 frames, 20 joints): {elapsed_s:.2f} s; "
          f"{report.summary}")
    assert report.figures["contacts"] >= 7000
    assert report.figures["skate_before_cm"] > 50 * report.figures["skate_after_cm"]


def test_nite_feet_are_its_ankles_and_are_held_too(world):
    """NiTE's skeleton has no ankle: its foot joint is the lowest, and the leg ends there."""
    kinect_of = {"HEAD": "Head", "NECK": "ShoulderCenter", "TORSO": "Spine",
                 "LEFT_SHOULDER": "ShoulderLeft", "RIGHT_SHOULDER": "ShoulderRight",
                 "LEFT_ELBOW": "ElbowLeft", "RIGHT_ELBOW": "ElbowRight", "LEFT_HAND": "HandLeft",
                 "RIGHT_HAND": "HandRight", "LEFT_HIP": "HipLeft", "RIGHT_HIP": "HipRight",
                 "LEFT_KNEE": "KneeLeft", "RIGHT_KNEE": "KneeRight", "LEFT_FOOT": "AnkleLeft",
                 "RIGHT_FOOT": "AnkleRight"}
    nite = skating(world)[:, [J(kinect_of[name]) for name in NITE2.names]]
    track = Track(NITE2, np.arange(len(nite)) / FPS, nite, np.full(nite.shape[:2], TRACKED, np.int8))
    cleaned, report = ct.hold_planted_feet(track)
    assert report.figures["contacts"] == 40
    assert report.figures["skate_before_cm"] > 50 * report.figures["skate_after_cm"]
    for side in ("LEFT", "RIGHT"):
        hip, knee, foot = (NITE2.index(f"{side}_{joint}") for joint in ("HIP", "KNEE", "FOOT"))
        for a, b in ((hip, knee), (knee, foot)):
            bone_after = cleaned.positions_m[:, b] - cleaned.positions_m[:, a]
            np.testing.assert_allclose(np.linalg.norm(bone_after, axis=-1),
                                       np.linalg.norm(nite[:, b] - nite[:, a], axis=-1), atol=1e-9)

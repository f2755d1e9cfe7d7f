"""Gaps, inferred joints and jitter (convert.cleanup.smooth): each failure mode alone, repaired;
clean dance through unchanged."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from convert.cleanup import Track, track_of
from convert.cleanup import smooth as sm
from convert.errors import ConvertError
from convert.motion import INFERRED, NOT_TRACKED, TRACKED
from convert.skeleton import KINECT_V1, JointSet
from kinect.datasets import read_dataset
from tests import kinect_sim
from tests.fast_moves import kick

FPS = 30.0
J = KINECT_V1.index
BONES = KINECT_V1.bones


def bone_errors_deg(positions_m, truth_m):
    """(F, bones) angle between each bone and the truth's, NaN where a joint is missing."""
    a = positions_m[:, BONES[:, 1]] - positions_m[:, BONES[:, 0]]
    b = truth_m[:, BONES[:, 1]] - truth_m[:, BONES[:, 0]]
    cos = np.sum(a * b, -1) / (np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1))
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def rms_mm(a, b):
    d = np.linalg.norm(a - b, axis=-1)
    return 1000.0 * float(np.sqrt(np.nanmean(d ** 2)))


def tracked(positions_m, times_s=None):
    frames = len(positions_m)
    times_s = np.arange(frames) / FPS if times_s is None else times_s
    return Track(KINECT_V1, np.asarray(times_s, float), np.array(positions_m, float),
                 np.full((frames, len(KINECT_V1)), TRACKED, np.int8))


def without(track, frames, joints):
    """``track`` with ``joints`` missing in ``frames`` (a slice or index array)."""
    positions, states = track.positions_m.copy(), track.states.copy()
    for j in joints:
        positions[frames, j] = np.nan
        states[frames, j] = NOT_TRACKED
    return track.replace(positions_m=positions, states=states)


@pytest.fixture(scope="module")
def pose(data_dir):
    """A standing Kinect v1 pose (20, 3), camera space, from the simulator's truth."""
    return kinect_sim.simulate("131_02", kinect_sim.CLEAN).truth_m[0]


def swing(pose, seconds=4.0, hz=0.7, amplitude_rad=1.0):
    """(F, 20, 3) the pose with its left arm swinging about the shoulder (a rigid arm, bones
    constant), the rest still."""
    t = np.arange(int(seconds * FPS)) / FPS
    angles = amplitude_rad * np.sin(2 * np.pi * hz * t)
    turn = Rotation.from_rotvec(np.outer(angles, [0.0, 0.0, 1.0]))
    p = np.repeat(pose[None], len(t), axis=0)
    shoulder = pose[J("ShoulderLeft")]
    for name in ("ElbowLeft", "WristLeft", "HandLeft"):
        p[:, J(name)] = shoulder + turn.apply(pose[J(name)] - shoulder)
    return p


def peak_speed(positions_m, joint):
    return float(np.max(np.linalg.norm(np.diff(positions_m[:, joint], axis=0), axis=-1)) * FPS)


def jitter_only(profile):
    """A simulator profile with only ``profile``'s jitter (per axis, depth worst, distal
    joints worse, correlated frame to frame)."""
    p = kinect_sim.PROFILES[profile]
    return kinect_sim.NoiseProfile(f"{profile}-jitter", jitter_m=p.jitter_m,
                                   jitter_rho=p.jitter_rho, distal_jitter=p.distal_jitter)


def sensor_and_truth(name, profile, seed=0):
    take = kinect_sim.simulate(name, profile, seed)
    return track_of(take.motion, 0), take.truth_m[take.frame_of_record], take


# --- clean input -------------------------------------------------------------------------------

@pytest.mark.parametrize("name", list(kinect_sim.MOTIONS))
def test_clean_dance_passes_through(data_dir, name):
    take = kinect_sim.simulate(name, kinect_sim.CLEAN)
    truth = take.truth_m
    cleaned, report = sm.smooth_track(track_of(take.truth_motion(), 0))
    errors = bone_errors_deg(cleaned.positions_m, truth)
    assert errors.mean() < 0.5 and np.percentile(errors, 99) < 3.0, (errors.mean(),
                                                                       np.percentile(errors, 99))
    assert rms_mm(cleaned.positions_m, truth) < 3.0
    assert (cleaned.states == TRACKED).all() and report.figures["filled_samples"] == 0
    assert "gaps filled" not in report.summary and not report.marks


def test_an_exactly_still_pose_stays_exactly_still(pose):
    still = tracked(np.repeat(pose[None], 60, axis=0))
    cleaned, _ = sm.smooth_track(still)
    np.testing.assert_allclose(cleaned.positions_m, still.positions_m, atol=1e-9)


# --- jitter --------------------------------------------------------------------------------------

@pytest.mark.parametrize("profile", ["precog", "utkinect"])
def test_jitter_is_removed(data_dir, profile):
    before, after, dir_before, dir_after = [], [], [], []
    for name in ("131_01", "salsa_follow"):
        track, truth, _ = sensor_and_truth(name, jitter_only(profile))
        cleaned, report = sm.smooth_track(track)
        assert report.figures["jitter_after_mm"] < 0.5 * report.figures["jitter_before_mm"]
        assert "jitter" in report.summary and " -> " in report.summary
        before.append(rms_mm(track.positions_m, truth))
        after.append(rms_mm(cleaned.positions_m, truth))
        dir_before.append(bone_errors_deg(track.positions_m, truth).mean())
        dir_after.append(bone_errors_deg(cleaned.positions_m, truth).mean())
    # Closer to the truth, not only smoother: bone directions by a quarter, positions by a
    # sixth (the simulated jitter is correlated from frame to frame, so part of it is as
    # slow as the dance and stays).
    assert np.mean(dir_after) < 0.75 * np.mean(dir_before), (dir_before, dir_after)
    assert np.mean(after) < 0.85 * np.mean(before), (before, after)


def test_noise_is_measured_per_joint_and_axis(pose):
    rng = np.random.default_rng(3)
    p = swing(pose, seconds=20.0)
    sd_m = np.full((len(KINECT_V1), 3), 0.002)
    sd_m[:, 2] = 0.006
    sd_m[J("HandLeft")] = 0.012
    noisy = tracked(p + rng.normal(size=p.shape) * sd_m)
    stretch = np.zeros(noisy.states.shape, np.int32)
    penalty = sm._Penalty(sm._regular_steps(noisy.times_s))
    noise_m = sm._noise_m(penalty.jerk, noisy.positions_m, noisy.states == TRACKED, stretch)
    np.testing.assert_allclose(noise_m, sd_m, rtol=0.2)


def test_a_fast_kick_keeps_its_speed(pose):
    _, p, during = kick(pose, peak_speed_m_s=8.0)
    cleaned, _ = sm.smooth_track(tracked(p))
    foot = J("FootRight")
    assert peak_speed(cleaned.positions_m, foot) > 0.97 * peak_speed(p, foot)
    assert rms_mm(cleaned.positions_m[during], p[during]) < 5.0


def test_a_fast_kick_in_jitter_keeps_most_of_its_speed(pose):
    rng = np.random.default_rng(4)
    _, p, _ = kick(pose, peak_speed_m_s=8.0)
    sd_m = np.array([0.004, 0.004, 0.008])
    cleaned, _ = sm.smooth_track(tracked(p + rng.normal(size=p.shape) * sd_m))
    foot = J("FootRight")
    assert peak_speed(cleaned.positions_m, foot) > 0.75 * peak_speed(p, foot)


# --- gaps ----------------------------------------------------------------------------------------

def test_a_short_gap_is_filled_smoothly_with_the_forearm_kept(pose):
    p = swing(pose)
    gap = slice(40, 49)
    track = without(tracked(p), gap, [J("WristLeft"), J("HandLeft")])
    cleaned, report = sm.smooth_track(track)
    wrist, elbow = J("WristLeft"), J("ElbowLeft")
    filled = cleaned.positions_m[gap, wrist]
    assert np.isfinite(filled).all()
    assert (cleaned.states[gap, wrist] == INFERRED).all()
    assert (cleaned.states[:40, wrist] == TRACKED).all()
    # Near the truth, far nearer than a straight line between the gap's ends would be.
    line = np.linspace(p[39, wrist], p[49, wrist], 11)[1:-1]
    assert rms_mm(filled, p[gap, wrist]) < 0.25 * rms_mm(line, p[gap, wrist])
    # The forearm keeps its length.
    forearm = np.linalg.norm(cleaned.positions_m[gap, wrist] - cleaned.positions_m[gap, elbow],
                             axis=-1)
    np.testing.assert_allclose(forearm, np.linalg.norm(p[0, wrist] - p[0, elbow]), rtol=1e-5)
    # No kink where the gap starts or ends: the acceleration stays as smooth as the swing's.
    accel = np.linalg.norm(np.diff(cleaned.positions_m[30:60, wrist], n=2, axis=0), axis=-1)
    true_accel = np.linalg.norm(np.diff(p[30:60, wrist], n=2, axis=0), axis=-1)
    assert accel.max() < 1.5 * true_accel.max()
    assert report.figures["filled_samples"] == 18
    assert report.figures["filled_stretches"] == 2
    assert report.figures["filled_percent"] == pytest.approx(100 * 18 / p[..., 0].size)
    assert report.marks == ((40, "filled"),)
    assert "2 gaps filled (18 joint-samples" in report.summary


def test_a_gap_of_a_few_frames_gets_no_mark(pose):
    track = without(tracked(swing(pose)), slice(40, 43), [J("HandLeft")])
    cleaned, report = sm.smooth_track(track)
    assert np.isfinite(cleaned.positions_m[40:43, J("HandLeft")]).all()
    assert report.marks == ()


def test_a_long_gap_stays_missing_and_is_reported(pose):
    p = swing(pose)
    gap = slice(30, 30 + int(0.8 * FPS))
    cleaned, report = sm.smooth_track(without(tracked(p), gap, [J("HandLeft")]))
    hand = J("HandLeft")
    assert np.isnan(cleaned.positions_m[gap, hand]).all()
    assert (cleaned.states[gap, hand] == NOT_TRACKED).all()
    assert np.isfinite(cleaned.positions_m[:30, hand]).all()
    assert np.isfinite(cleaned.positions_m[gap.stop:, hand]).all()
    assert report.figures["long_gaps"] == 1 and report.figures["filled_samples"] == 0
    assert report.figures["long_gap_s"] == pytest.approx((gap.stop - gap.start + 1) / FPS)
    assert "1 long gap left (0.8 s)" in report.summary


def test_the_longest_filled_gap_is_an_option(pose):
    gap = slice(30, 30 + int(0.8 * FPS))
    track = without(tracked(swing(pose)), gap, [J("HandLeft")])
    cleaned, report = sm.smooth_track(track, max_gap_s=1.0)
    assert np.isfinite(cleaned.positions_m[gap, J("HandLeft")]).all()
    assert report.figures["long_gaps"] == 0


def test_a_whole_body_drop_out_is_one_long_gap(pose):
    gap = slice(30, 60)
    cleaned, report = sm.smooth_track(without(tracked(swing(pose)), gap, range(len(KINECT_V1))))
    assert np.isnan(cleaned.positions_m[gap]).all()
    assert report.figures["long_gaps"] == 1


def test_frames_before_the_first_and_after_the_last_sample_stay_missing(pose):
    track = without(tracked(swing(pose)), np.r_[0:5, 100:120], [J("HandLeft")])
    cleaned, report = sm.smooth_track(track)
    hand = cleaned.positions_m[:, J("HandLeft")]
    assert np.isnan(hand[:5]).all() and np.isnan(hand[100:]).all()
    assert np.isfinite(hand[5:100]).all()
    assert report.figures["filled_samples"] == 0 and report.figures["long_gaps"] == 0


def test_a_joint_never_seen_stays_missing(pose):
    cleaned, _ = sm.smooth_track(without(tracked(swing(pose)), slice(None), [J("HandLeft")]))
    assert np.isnan(cleaned.positions_m[:, J("HandLeft")]).all()
    assert np.isfinite(cleaned.positions_m[:, J("WristLeft")]).all()


def test_lost_frames_are_bridged_in_time(pose):
    """A hole in the timestamps (lost frames, no records) is a gap like missing records."""
    p = swing(pose)
    keep = np.r_[0:40, 46:len(p)]
    short = tracked(p[keep], np.arange(len(p))[keep] / FPS)
    cleaned, report = sm.smooth_track(short)
    assert np.isfinite(cleaned.positions_m).all() and report.figures["long_gaps"] == 0
    assert rms_mm(cleaned.positions_m, p[keep]) < 1.0
    keep = np.r_[0:40, 60:len(p)]
    cleaned, report = sm.smooth_track(tracked(p[keep], np.arange(len(p))[keep] / FPS))
    assert np.isfinite(cleaned.positions_m).all()
    assert report.figures["long_gaps"] == 1
    assert report.figures["long_gap_s"] == pytest.approx(21 / FPS)


def test_uneven_and_repeated_timestamps(pose):
    rng = np.random.default_rng(5)
    p = swing(pose)
    times = np.arange(len(p)) / FPS + rng.normal(0, 0.003, len(p))
    times = np.sort(times)
    times[50] = times[49]
    cleaned, _ = sm.smooth_track(tracked(p, times))
    assert np.isfinite(cleaned.positions_m).all()
    assert rms_mm(cleaned.positions_m, p) < 2.0


def test_two_samples_across_a_gap_are_joined_by_a_line():
    points = JointSet.custom("points", ["a", "b"], [-1, -1])
    rng = np.random.default_rng(6)
    positions = rng.normal(size=(40, 2, 3))
    states = np.full((40, 2), TRACKED, np.int8)
    # Point b seen only at frames 10 and 15, with long gaps either side.
    hidden = np.r_[0:10, 11:15, 16:40]
    positions[hidden, 1] = np.nan
    states[hidden, 1] = NOT_TRACKED
    cleaned, _ = sm.smooth_track(Track(points, np.arange(40) / FPS, positions, states))
    line = np.linspace(positions[10, 1], positions[15, 1], 6)
    np.testing.assert_allclose(cleaned.positions_m[10:16, 1], line, atol=1e-6)
    assert np.isnan(cleaned.positions_m[hidden[hidden > 15], 1]).all()


# --- inferred joints ----------------------------------------------------------------------------

def test_an_inferred_elbow_pulled_toward_the_torso_goes_back(pose):
    """Shoulder and wrist tracked, the elbow INFERRED and pulled 10 cm toward the spine for
    half a second: it goes back to where its two bones put it."""
    p = swing(pose)
    elbow, spine = J("ElbowLeft"), J("Spine")
    hidden = slice(50, 65)
    sensor = p.copy()
    sensor[hidden, elbow] += 0.4 * (p[hidden, spine] - p[hidden, elbow])
    track = tracked(sensor)
    states = track.states.copy()
    states[hidden, elbow] = INFERRED
    cleaned, report = sm.smooth_track(track.replace(states=states))
    before = rms_mm(sensor[hidden, elbow], p[hidden, elbow])
    after = rms_mm(cleaned.positions_m[hidden, elbow], p[hidden, elbow])
    assert before > 40.0 and after < 0.2 * before, (before, after)
    assert report.figures["inferred_samples"] == 15
    assert (cleaned.states[hidden, elbow] == INFERRED).all()


def test_an_inferred_hand_is_trusted_less_than_a_tracked_one(pose):
    p = swing(pose)
    hand = J("HandLeft")
    hidden = slice(50, 58)
    sensor = p.copy()
    sensor[hidden, hand] += [0.0, -0.08, -0.05]
    states = np.full(p.shape[:2], TRACKED, np.int8)
    states[hidden, hand] = INFERRED
    guessed = tracked(sensor).replace(states=states)
    as_tracked, _ = sm.smooth_track(tracked(sensor))
    as_inferred, _ = sm.smooth_track(guessed)
    error_tracked = rms_mm(as_tracked.positions_m[hidden, hand], p[hidden, hand])
    error_inferred = rms_mm(as_inferred.positions_m[hidden, hand], p[hidden, hand])
    assert error_inferred < 0.5 * error_tracked, (error_tracked, error_inferred)
    # The hand stays at its bone's length from the wrist.
    bone = np.linalg.norm(as_inferred.positions_m[hidden, hand]
                          - as_inferred.positions_m[hidden, J("WristLeft")], axis=-1)
    np.testing.assert_allclose(bone, np.linalg.norm(p[0, hand] - p[0, J("WristLeft")]), rtol=1e-5)


def test_occluded_arms_come_closer_to_the_truth(data_dir):
    profile = kinect_sim.NoiseProfile("occlusion", occlusion_pull=0.4)
    before, after = [], []
    for name in ("131_02", "salsa_follow"):
        track, truth, _ = sensor_and_truth(name, profile)
        inferred = track.states == INFERRED
        assert inferred.any()
        cleaned, _ = sm.smooth_track(track)
        before.append(rms_mm(track.positions_m[inferred], truth[inferred]))
        after.append(rms_mm(cleaned.positions_m[inferred], truth[inferred]))
    assert np.mean(after) < 0.8 * np.mean(before), (before, after)


def test_a_tracked_bone_is_never_turned_to_fix_a_length(pose):
    """An inferred elbow whose inferred wrist has a tracked hand is left where the smoother
    put it: moving it would turn the wrist's bone, which the tracked hand fixes at its end
    (the wrist, between the elbow and the tracked hand, goes where those two put it)."""
    p = swing(pose)
    elbow, wrist, hand = J("ElbowLeft"), J("WristLeft"), J("HandLeft")
    states = np.full(p.shape[:2], TRACKED, np.int8)
    states[50:60, [elbow, wrist]] = INFERRED
    positions = p.copy()
    positions[50:60, wrist] += 0.3 * (p[50:60, J("Spine")] - p[50:60, wrist])
    moved = positions.copy()
    sm._keep_bone_lengths(moved, states, np.zeros(states.shape, bool), KINECT_V1)
    np.testing.assert_array_equal(moved[:, elbow], positions[:, elbow])
    np.testing.assert_array_equal(moved[:, hand], positions[:, hand])
    forearm = np.linalg.norm(moved[50:60, wrist] - moved[50:60, elbow], axis=-1)
    np.testing.assert_allclose(forearm, np.linalg.norm(p[0, wrist] - p[0, elbow]), rtol=1e-9)
    palm = np.linalg.norm(moved[50:60, hand] - moved[50:60, wrist], axis=-1)
    np.testing.assert_allclose(palm, np.linalg.norm(p[0, hand] - p[0, wrist]), rtol=1e-9)


# --- real recordings and edges ------------------------------------------------------------------

@pytest.mark.parametrize("dataset", list(kinect_sim.REAL_DATASETS))
def test_real_recordings(data_dir, dataset):
    for path in kinect_sim.real_files(dataset, data_dir)[:2]:
        track = track_of(read_dataset(path), 0)
        cleaned, report = sm.smooth_track(track)
        seen = track.seen
        assert np.isfinite(cleaned.positions_m[seen]).all()
        assert np.array_equal(cleaned.seen | ~seen, np.ones_like(seen)), "a sample was lost"
        if seen.any():
            assert report.figures["jitter_after_mm"] < report.figures["jitter_before_mm"]
            assert report.summary


def test_a_track_too_short_to_smooth_is_kept(pose):
    track = without(tracked(np.repeat(pose[None], 3, axis=0)), [1], [J("HandLeft")])
    cleaned, report = sm.smooth_track(track)
    seen = track.seen
    np.testing.assert_allclose(cleaned.positions_m[seen], track.positions_m[seen], atol=1e-9)
    assert np.isfinite(cleaned.positions_m[1, J("HandLeft")]).all()
    assert cleaned.states[1, J("HandLeft")] == INFERRED


def test_an_empty_track(pose):
    track = without(tracked(np.repeat(pose[None], 10, axis=0)), slice(None), range(20))
    cleaned, report = sm.smooth_track(track)
    assert np.isnan(cleaned.positions_m).all() and (cleaned.states == NOT_TRACKED).all()
    assert report.figures["jitter_before_mm"] == 0.0 and report.summary == ""


@pytest.mark.parametrize("option, value", [("max_gap_s", -1.0), ("inferred_sd_m", -0.1),
                                           ("jerk_density_m2_s5", 0.0),
                                           ("max_gap_s", float("nan"))])
def test_bad_options(pose, option, value):
    with pytest.raises(ConvertError):
        sm.smooth_track(tracked(np.repeat(pose[None], 10, axis=0)), **{option: value})


def test_the_input_track_is_not_changed(pose):
    track = without(tracked(swing(pose)), slice(40, 45), [J("HandLeft")])
    positions, states = track.positions_m.copy(), track.states.copy()
    sm.smooth_track(track)
    np.testing.assert_array_equal(track.positions_m, positions)
    np.testing.assert_array_equal(track.states, states)


def test_jitter_rms_is_the_issues_measure():
    p = np.zeros((5, 1, 3))
    p[2, 0, 0] = 0.01
    seen = np.ones((5, 1), bool)
    # Triples (0,1,2): 5 mm, (1,2,3): 10 mm, (2,3,4): 5 mm.
    assert sm.jitter_rms_m(p, seen) == pytest.approx(np.sqrt((25 + 100 + 25) / 3) / 1000)
    seen[3] = False
    assert sm.jitter_rms_m(p, seen) == pytest.approx(0.005)


def _spinning_track(frames=60, spin_deg_s=360.0, drop=slice(20, 36)):
    """The demo's first pose spinning about the vertical through its hips, 30 fps, with the
    whole skeleton lost in ``drop``; the truth and the track."""
    from kinect.recordings import open_recording
    from resources import DEMO_TAKE

    demo = open_recording(DEMO_TAKE)
    pose = demo.positions_m[0, 0].astype(np.float64)
    centre = pose[0].copy()
    times = np.arange(frames) / 30.0
    angle = np.radians(spin_deg_s) * times
    c, s = np.cos(angle)[:, None], np.sin(angle)[:, None]
    rel = pose - centre
    truth = np.empty((frames,) + pose.shape)
    truth[..., 0] = rel[:, 0] * c + rel[:, 2] * s + centre[0]
    truth[..., 1] = rel[:, 1] + 0 * c
    truth[..., 2] = rel[:, 2] * c - rel[:, 0] * s + centre[2]
    positions = truth.copy()
    states = np.full(truth.shape[:2], TRACKED, dtype=np.int8)
    positions[drop] = np.nan
    states[drop] = NOT_TRACKED
    return truth, Track(demo.joint_set, times, positions, states)


def _yaw_deg(p, js):
    left, right = js.index("HipLeft"), js.index("HipRight")
    across = p[:, left] - p[:, right]
    return np.degrees(np.unwrap(np.arctan2(across[:, 0], across[:, 2])))


def test_a_drop_out_in_a_spin_is_bridged_turning_on_the_way_it_went():
    # 16 frames lost (0.53 s) while spinning at 360 deg/s: the body turns 190 degrees
    # unseen, more than half a turn; the shorter way round would turn it back.
    truth, track = _spinning_track()
    cleaned, report = sm.smooth_track(track)
    assert report.figures["dropouts_bridged"] == 1 and "bridged by turning" in report.summary
    assert report.figures["long_gaps"] == 0
    yaw, true_yaw = _yaw_deg(cleaned.positions_m, track.joint_set), _yaw_deg(truth, track.joint_set)
    assert np.max(np.abs(yaw - true_yaw)) < 10.0
    assert np.isfinite(cleaned.positions_m).all()


def test_a_drop_out_longer_than_a_second_is_left_missing():
    truth, track = _spinning_track(frames=90, drop=slice(20, 55))
    cleaned, report = sm.smooth_track(track)
    assert report.figures["dropouts_bridged"] == 0 and report.figures["long_gaps"] == 1
    assert np.isnan(cleaned.positions_m[30]).all()

"""Uniform timing and filling of missing joints (convert.timing)."""

from __future__ import annotations

import json
import re
import warnings

import numpy as np
import pytest

from convert.errors import ConvertError
from convert.motion import INFERRED, NOT_TRACKED, Motion
from convert.skeleton import KINECT_V1
from convert.timing import core_joints, dancers, resample_body
from kinect.datasets import read_dataset
from kinect.take import open_take
from tests.test_demo import DEMO

FPS = 30.0
WRIST = KINECT_V1.index("WristLeft")
HAND = KINECT_V1.index("HandLeft")


def linear_motion(frames: int = 60, fps: float = FPS, bodies: int = 1) -> Motion:
    """Every joint moves on its own straight line at constant speed: p = a + b t."""
    rng = np.random.default_rng(7)
    t = np.arange(frames) / fps
    a = rng.uniform(-1, 1, (bodies, len(KINECT_V1), 3))
    b = rng.uniform(-0.5, 0.5, (bodies, len(KINECT_V1), 3))
    p = a + b * t[:, None, None, None]
    return Motion.from_positions(KINECT_V1, p, t, fps_nominal=fps)


def expected_linear(motion: Motion, times_s: np.ndarray) -> np.ndarray:
    """The straight lines of :func:`linear_motion` at ``times_s`` (its first two frames fix them)."""
    p = motion.positions_m[:, 0].astype(np.float64)
    t = motion.times_s
    velocity = (p[1] - p[0]) / (t[1] - t[0])
    return p[0] + velocity * (times_s - t[0])[:, None, None]


def without(motion: Motion, frames, joint: int) -> Motion:
    """A copy with ``joint`` unseen (NaN, NOT_TRACKED) in ``frames`` of body 0."""
    p = motion.positions_m.copy()
    s = motion.states.copy()
    p[frames, 0, joint] = np.nan
    s[frames, 0, joint] = NOT_TRACKED
    return Motion(motion.joint_set, p, s, motion.times_s, motion.body_ids, fps_nominal=motion.fps_nominal)


def assert_fractions_add_up(report):
    f = report.fractions
    assert set(f) == {"observed", "interpolated", "held", "never_seen"}
    assert sum(f.values()) == pytest.approx(1.0)
    assert all(0 <= v <= 1 for v in f.values())


# ---------------------------------------------------------------- real recordings

@pytest.mark.parametrize("relpath", ["msrc-12/P1_1_1_p06.csv", "msrc-12/P1_1_1_p19.csv",
                                     "labanotation-kinect2/Ges01_wavehand.csv",
                                     "utkinect-action3d/joints_s01_e01.txt",
                                     "msr-action3d/a20_s08_e02_skeleton3D.txt"])
def test_real_takes_get_a_uniform_grid_as_long_as_the_recording(data_dir, relpath):
    motion = read_dataset(data_dir / relpath)
    sampled = resample_body(motion, 0, fps=FPS)
    np.testing.assert_allclose(np.diff(sampled.times_s), 1 / FPS, rtol=1e-9)
    assert sampled.times_s[0] == motion.times_s[0]
    assert abs(sampled.n_frames / FPS - motion.duration_s) <= 1 / FPS
    assert sampled.positions_m.shape == (sampled.n_frames, len(motion.joint_set), 3)
    assert np.isfinite(sampled.positions_m).all()
    assert sampled.valid.shape == sampled.positions_m.shape[:2]
    assert_fractions_add_up(sampled.report)


def test_the_msrc12_timestamp_hole_is_covered_and_held(data_dir):
    motion = read_dataset(data_dir / "msrc-12/P1_1_1_p06.csv")
    steps = np.diff(motion.times_s)
    hole = int(np.argmax(steps))
    assert steps[hole] > 2.0
    sampled = resample_body(motion, 0)
    inside = ((sampled.times_s > motion.times_s[hole] + 1 / FPS)
              & (sampled.times_s < motion.times_s[hole + 1]))
    assert inside.sum() >= 59
    assert not sampled.valid[inside].any()
    # Held: every grid time in the hole has the value of the frame before it.
    before = motion.positions_m[hole, 0].astype(np.float64)
    np.testing.assert_array_equal(sampled.positions_m[inside], np.broadcast_to(before, (inside.sum(), 20, 3)))
    # 20 leading frames without skeleton + the 2 s hole: about 7 % held, all joints alike.
    assert 0.06 < sampled.report.fractions["held"] < 0.09
    assert sampled.report.interpolated.sum() < sampled.report.held.sum()


def test_duplicate_timestamps_do_not_break_interpolation(data_dir):
    motion = read_dataset(data_dir / "utkinect-action3d/joints_s01_e01.txt")
    assert motion.meta["duplicate_frames"] > 0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sampled = resample_body(motion, 0, fps=60.0)
    assert np.isfinite(sampled.positions_m).all()
    # At a repeated time the later of the two rows is used.
    dup = int(np.flatnonzero(np.diff(motion.times_s) == 0)[0])
    k = int(np.argmin(np.abs(sampled.times_s - motion.times_s[dup])))
    assert sampled.times_s[k] == pytest.approx(motion.times_s[dup], abs=1e-9)
    np.testing.assert_allclose(sampled.positions_m[k], motion.positions_m[dup + 1, 0], atol=1e-6)


def test_synthetic_duplicate_times_are_finite():
    motion = linear_motion(20)
    times = motion.times_s.copy()
    times[5] = times[4]
    dup = Motion(KINECT_V1, motion.positions_m, motion.states, times, motion.body_ids)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sampled = resample_body(dup, 0)
    assert np.isfinite(sampled.positions_m).all()


@pytest.mark.parametrize("relpath", ["msr-action3d/a13_s09_e02_skeleton3D.txt", "precog-2016/Seq2_10.csv"])
def test_an_all_zero_take_is_a_clear_error(data_dir, relpath):
    motion = read_dataset(data_dir / relpath)
    assert dancers(motion) == []
    with pytest.raises(ConvertError, match="no usable skeleton") as info:
        resample_body(motion, 0)
    message = str(info.value)
    assert relpath.split("/")[1] in message and "all joints missing" in message
    assert "\n" not in message


def test_the_demo_holds_two_dancers():
    take = open_take(DEMO)
    try:
        assert dancers(take.motion) == [0, 1]
        a, b = (resample_body(take.motion, body) for body in (0, 1))
    finally:
        take.close()
    assert not np.allclose(a.positions_m, b.positions_m)
    assert a.report.body == 0 and b.report.body == 1


def test_orientations_are_slerped_between_samples(data_dir):
    motion = read_dataset(data_dir / "keraal/G3-Kinect-CTK-P1T1-Unknown-C-0.txt")
    sampled = resample_body(motion, 0, fps=60.0)
    Q = sampled.orientations_abs
    assert Q.shape == sampled.positions_m.shape[:2] + (4,)
    seen = np.isfinite(Q).all(axis=-1)
    assert seen.any()
    np.testing.assert_allclose(np.linalg.norm(Q[seen], axis=-1), 1.0, atol=1e-9)
    # Even grid times fall on the samples.
    Q_in = motion.orientations_abs[:, 0].astype(np.float64)
    same = np.abs(np.sum(Q[0:20:2] * Q_in[:10], axis=-1))
    assert np.nanmin(same) > 1 - 1e-6


# ---------------------------------------------------------------- synthetic

def test_a_fully_tracked_take_is_all_observed():
    motion = linear_motion()
    sampled = resample_body(motion, 0)
    assert sampled.n_frames == 60 and sampled.valid.all()
    np.testing.assert_allclose(sampled.positions_m, motion.positions_m[:, 0], atol=1e-7)
    assert sampled.report.filled_fraction == 0
    assert sampled.report.summary() == ("filled 0.0% of joint samples: 0.0% interpolated, "
                                        "0.0% held; never seen: none")


@pytest.mark.parametrize("fps", [30.0, 60.0, 24.0])
def test_linear_motion_is_reproduced_exactly_across_a_short_gap(fps):
    motion = linear_motion()
    gappy = without(motion, slice(10, 15), WRIST)
    sampled = resample_body(gappy, 0, fps=fps)
    assert sampled.n_frames == round(2.0 * fps)
    t = sampled.times_s
    # After the last sample (within its own frame) the last value is held.
    inside = t <= motion.times_s[-1]
    np.testing.assert_allclose(sampled.positions_m[inside], expected_linear(motion, t[inside]), atol=1e-5)
    np.testing.assert_allclose(sampled.positions_m[~inside],
                               np.broadcast_to(motion.positions_m[-1, 0], ((~inside).sum(), 20, 3)))
    in_gap = (t > motion.times_s[9] + 1e-9) & (t < motion.times_s[15] - 1e-9)
    assert sampled.report.interpolated[WRIST] == in_gap.sum() > 0
    assert not sampled.valid[in_gap, WRIST].any()
    assert sampled.valid[~in_gap].all() and np.delete(sampled.valid, WRIST, axis=1).all()
    assert sampled.report.held.sum() == 0


def test_a_long_gap_is_held_at_the_last_observation():
    motion = linear_motion(90)
    gappy = without(motion, slice(10, 40), WRIST)          # 1 s > max_gap_s
    sampled = resample_body(gappy, 0, max_gap_s=0.5)
    np.testing.assert_array_equal(sampled.positions_m[10:40, WRIST],
                                  np.broadcast_to(motion.positions_m[9, 0, WRIST], (30, 3)))
    assert sampled.report.held[WRIST] == 30 and sampled.report.interpolated[WRIST] == 0
    assert not sampled.valid[10:40, WRIST].any() and sampled.valid[40:, WRIST].all()
    # The same gap is interpolated when long gaps are allowed.
    wide = resample_body(gappy, 0, max_gap_s=2.0)
    assert wide.report.interpolated[WRIST] == 30 and wide.report.held[WRIST] == 0


def test_leading_and_trailing_missing_frames_hold_the_nearest_observation():
    motion = linear_motion()
    gappy = without(without(motion, slice(0, 5), WRIST), slice(55, 60), WRIST)
    sampled = resample_body(gappy, 0)
    np.testing.assert_array_equal(sampled.positions_m[:5, WRIST],
                                  np.broadcast_to(motion.positions_m[5, 0, WRIST], (5, 3)))
    np.testing.assert_array_equal(sampled.positions_m[55:, WRIST],
                                  np.broadcast_to(motion.positions_m[54, 0, WRIST], (5, 3)))
    assert sampled.report.held[WRIST] == 10
    assert not sampled.valid[:5, WRIST].any() and not sampled.valid[55:, WRIST].any()


def test_a_body_absent_from_the_first_frames_is_held_from_its_first_frame():
    motion = linear_motion()
    p = motion.positions_m.copy()
    p[:8] = np.nan
    late = Motion.from_positions(KINECT_V1, p, motion.times_s)
    sampled = resample_body(late, 0)
    np.testing.assert_array_equal(sampled.positions_m[:8], np.broadcast_to(p[8, 0], (8, 20, 3)))
    assert (sampled.report.held == 8).all()
    assert sampled.report.fractions["held"] == pytest.approx(8 / 60)


def test_inferred_joints_count_as_observed():
    motion = linear_motion()
    states = motion.states.copy()
    states[20:30, 0, WRIST] = INFERRED
    inferred = Motion(KINECT_V1, motion.positions_m, states, motion.times_s, motion.body_ids)
    sampled = resample_body(inferred, 0)
    assert sampled.valid.all() and sampled.report.filled_fraction == 0


def test_a_timestamp_gap_is_covered_by_the_grid():
    motion = linear_motion(60)
    times = motion.times_s.copy()
    times[30:] += 2.0                                      # a 2 s hole, every joint seen
    holed = Motion.from_positions(KINECT_V1, motion.positions_m, times)
    sampled = resample_body(holed, 0)
    assert sampled.n_frames == round(holed.duration_s * FPS) == 120
    in_hole = (sampled.times_s > times[29] + 1e-9) & (sampled.times_s < times[30] - 1e-9)
    assert in_hole.sum() == 60
    assert not sampled.valid[in_hole].any() and sampled.valid[~in_hole].all()
    assert (sampled.report.held == 60).all()


def test_a_short_timestamp_gap_counts_as_interpolated():
    motion = linear_motion(60)
    times = motion.times_s.copy()
    times[30:] += 0.2                                      # six dropped frames
    dropped = Motion.from_positions(KINECT_V1, motion.positions_m, times)
    sampled = resample_body(dropped, 0)
    assert (sampled.report.interpolated == 6).all() and sampled.report.held.sum() == 0


def test_a_never_seen_leaf_sits_at_its_parent_and_is_reported():
    motion = without(linear_motion(), slice(None), HAND)
    sampled = resample_body(motion, 0)
    np.testing.assert_array_equal(sampled.positions_m[:, HAND], sampled.positions_m[:, WRIST])
    report = sampled.report
    assert report.never_seen_names == ["HandLeft"]
    assert not sampled.valid[:, HAND].any()
    assert report.fractions["never_seen"] == pytest.approx(1 / 20)
    assert_fractions_add_up(report)
    assert "never seen: HandLeft" in report.summary() and "zero-length" in report.summary()
    assert json.loads(json.dumps(report.to_json()))["never_seen"] == ["HandLeft"]


def test_a_never_seen_core_joint_is_a_clear_error():
    hip = KINECT_V1.index("HipLeft")
    assert hip in core_joints(KINECT_V1)
    motion = without(linear_motion(), slice(None), hip)
    with pytest.raises(ConvertError, match="no usable skeleton: body slot 0 .*HipLeft never tracked"):
        resample_body(motion, 0)
    assert dancers(motion) == []


def test_core_joints_never_seen_together_is_an_error():
    motion = without(without(linear_motion(), slice(0, 30), KINECT_V1.index("Spine")),
                     slice(30, 60), KINECT_V1.index("HipRight"))
    with pytest.raises(ConvertError, match="never all in the same frame"):
        resample_body(motion, 0)


def test_dancers_lists_the_slots_with_a_usable_skeleton():
    motion = linear_motion(bodies=3)
    p = motion.positions_m.copy()
    p[:, 1] = np.nan
    p[:, 2, 12:] = np.nan                                  # no legs: hips never seen
    partial = Motion.from_positions(KINECT_V1, p, motion.times_s)
    assert dancers(partial) == [0]


def test_the_report_summary_and_json():
    motion = without(without(linear_motion(90), slice(10, 13), WRIST), slice(30, 60), HAND)
    report = resample_body(motion, 0).report
    assert_fractions_add_up(report)
    assert report.interpolated[WRIST] == 3 and report.held[HAND] == 30
    assert re.fullmatch(r"filled \d+\.\d% of joint samples: \d+\.\d% interpolated, \d+\.\d% held; "
                        r"never seen: none", report.summary())
    data = json.loads(json.dumps(report.to_json()))
    assert data["samples"] == 90
    assert data["joints"]["WristLeft"] == {"interpolated": 3, "held": 0, "never_seen": False}
    assert data["fractions"]["held"] == pytest.approx(30 / (90 * 20))


@pytest.mark.parametrize("kwargs, fragment", [({"fps": 0}, "frame rate"),
                                              ({"max_gap_s": -1}, "must not be negative")])
def test_bad_options(kwargs, fragment):
    with pytest.raises(ConvertError, match=fragment):
        resample_body(linear_motion(), 0, **kwargs)


def test_a_missing_body_slot_is_an_error():
    with pytest.raises(ConvertError, match="no body slot 3"):
        resample_body(linear_motion(), 3)


def test_joints_missing_in_different_frames_each_get_their_own_interpolation():
    # Every joint loses its own random frames (the fast path groups joints by
    # their observed frames): each must match a linear interpolation of its
    # own samples, which np.interp gives independently.
    motion = linear_motion(120)
    rng = np.random.default_rng(11)
    p = motion.positions_m.copy()
    s = motion.states.copy()
    for joint in range(1, len(KINECT_V1)):
        lost = rng.choice(np.arange(1, 119), size=rng.integers(0, 12), replace=False)
        p[lost, 0, joint] = np.nan
        s[lost, 0, joint] = NOT_TRACKED
    p[[5, 6], 0, 1:] = np.nan  # some frames shared by all but the root
    s[[5, 6], 0, 1:] = NOT_TRACKED
    gappy = Motion(KINECT_V1, p, s, motion.times_s, motion.body_ids, fps_nominal=FPS)
    sampled = resample_body(gappy, 0, max_gap_s=10.0)
    t = motion.times_s
    for joint in range(len(KINECT_V1)):
        seen = np.isfinite(p[:, 0, joint, 0])
        for axis in range(3):
            expected = np.interp(sampled.times_s, t[seen], p[seen, 0, joint, axis].astype(np.float64))
            np.testing.assert_allclose(sampled.positions_m[:, joint, axis], expected, atol=1e-9)
        assert sampled.report.interpolated[joint] == np.count_nonzero(~seen)
        np.testing.assert_array_equal(sampled.valid[:, joint], seen)


def test_positions_are_stored_components_first():
    # The solvers read each joint's coordinates as contiguous arrays without a copy.
    sampled = resample_body(linear_motion(), 0)
    stored = np.moveaxis(sampled.positions_m, 0, -1)
    assert stored.shape == (len(KINECT_V1), 3, 60) and stored.flags.c_contiguous


# -- a clock the frames cannot justify (issue 13, R02) ----------------------------------------

def _with_times(motion: Motion, times_s, fps_nominal: float | None = None) -> Motion:
    import dataclasses
    return dataclasses.replace(motion, times_s=np.asarray(times_s, dtype=np.float64),
                               fps_nominal=fps_nominal or motion.fps_nominal)


@pytest.mark.parametrize("fps_nominal", [1e-300, 1 / 3600, 1e9])
def test_resample_refuses_a_nominal_rate_out_of_bounds_before_sizing_a_grid(fps_nominal):
    motion = _with_times(linear_motion(), np.arange(60) / fps_nominal, fps_nominal)
    with pytest.raises(ConvertError, match="nominal frame time"):
        resample_body(motion, 0)


def test_resample_refuses_a_time_thrown_a_billion_frames_ahead_naming_the_frame():
    motion = linear_motion()
    times = motion.times_s.copy()
    times[-1] += 1e9 / FPS
    with pytest.raises(ConvertError, match="frame 59: the times span"):
        resample_body(_with_times(motion, times), 0)


def test_resample_refuses_a_time_that_is_not_a_number():
    motion = linear_motion()
    times = motion.times_s.copy()
    times[10] = np.nan
    with pytest.raises(ConvertError, match="frame 10: time is nan"):
        resample_body(_with_times(motion, times), 0)


def test_resample_keeps_a_real_gap_of_a_minute():
    motion = linear_motion()
    times = motion.times_s.copy()
    times[30:] += 60.0
    sampled = resample_body(_with_times(motion, times), 0)
    assert sampled.n_frames == round((times[-1] - times[0] + 1 / FPS) * FPS)

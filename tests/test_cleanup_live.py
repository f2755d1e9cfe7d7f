"""The live view's One Euro filter (convert.cleanup.live): jitter and lag, slots starting afresh."""

from __future__ import annotations

import numpy as np
import pytest

from convert.cleanup import live
from convert.cleanup.live import LiveFilter
from convert.errors import ConvertError
from convert.motion import INFERRED, NOT_TRACKED, TRACKED
from convert.skeleton import KINECT_V1

FPS = 30.0
JOINTS = len(KINECT_V1)
HAND = KINECT_V1.index("HandLeft")


@pytest.fixture
def pose():
    """(20, 3) a still pose, 2.5 m from the sensor (the joints' exact places do not matter)."""
    rng = np.random.default_rng(0)
    return rng.normal(0.0, 0.3, (JOINTS, 3)) + [0.0, 0.0, 2.5]


def run(filt, frames, times=None, **kwargs):
    """(F, B, J, 3) the filter's outputs for frames (F, B, J, 3) at 30 fps."""
    times = np.arange(len(frames)) / FPS if times is None else times
    return np.stack([filt.update(t, f, **kwargs) for t, f in zip(times, frames)])


def rms_mm(a, b):
    return 1000.0 * float(np.sqrt(np.nanmean(np.sum((a - b) ** 2, axis=-1))))


def test_the_first_frame_comes_out_as_it_went_in(pose):
    out = LiveFilter(KINECT_V1).update(0.0, pose[None])
    np.testing.assert_array_equal(out, pose[None])


def test_a_still_dancer_trembles_less(pose):
    rng = np.random.default_rng(1)
    noisy = pose + rng.normal(size=(300, 1, JOINTS, 3)) * [0.006, 0.006, 0.012]
    out = run(LiveFilter(KINECT_V1), noisy)
    before, after = rms_mm(noisy[30:], pose), rms_mm(out[30:], pose)
    assert after < 0.75 * before, (before, after)


def test_a_jump_is_followed_within_two_frames(pose):
    frames = np.repeat(pose[None, None], 40, axis=0)
    frames[20:, 0, HAND] += [0.3, 0.0, 0.0]
    out = run(LiveFilter(KINECT_V1), frames)
    np.testing.assert_allclose(out[:20], frames[:20])
    moved = out[20:, 0, HAND, 0] - pose[HAND, 0]
    assert moved[1] > 0.27 and moved[-1] == pytest.approx(0.3, abs=1e-3)
    assert np.all(np.diff(moved) >= -1e-12), "the filter overshoots"


def test_a_fast_move_lags_little(pose):
    """A hand swung 1 m in 0.2 s (8 m/s at the fastest) lags less than 5 ms behind."""
    t = np.arange(90) / FPS
    u = np.clip((t - 1.0) / 0.2, 0.0, 1.0)
    offset_m = (2 * 8.0 * 0.2 / np.pi) * 0.5 * (1.0 - np.cos(np.pi * u))
    frames = np.repeat(pose[None, None], len(t), axis=0)
    frames[:, 0, HAND, 0] += offset_m
    out = run(LiveFilter(KINECT_V1), frames, t)
    fastest = np.argmax(np.gradient(offset_m, t))
    speed = np.gradient(offset_m, t)[fastest]
    lag_s = abs(out[fastest, 0, HAND, 0] - frames[fastest, 0, HAND, 0]) / speed
    assert speed == pytest.approx(8.0, rel=0.05) and lag_s < 0.005, lag_s


def test_smoothing_harder_lags_more(pose):
    frames = np.repeat(pose[None, None], 40, axis=0)
    frames[20:, 0, HAND] += [0.3, 0.0, 0.0]
    sluggish = run(LiveFilter(KINECT_V1, min_cutoff_hz=0.5, beta=1.0, d_cutoff_hz=1.0), frames)
    default = run(LiveFilter(KINECT_V1), frames)
    assert sluggish[21, 0, HAND, 0] < default[21, 0, HAND, 0] - 0.05


def test_missing_in_is_missing_out(pose):
    frame = pose[None].copy()
    frame[0, HAND] = np.nan
    filt = LiveFilter(KINECT_V1)
    out = filt.update(0.0, frame)
    assert np.isnan(out[0, HAND]).all() and np.isfinite(np.delete(out[0], HAND, axis=0)).all()
    states = np.full((1, JOINTS), TRACKED, np.int8)
    states[0, 3] = NOT_TRACKED
    out = filt.update(1 / FPS, pose[None], states)
    assert np.isnan(out[0, 3]).all() and np.isfinite(out[0, HAND]).all()
    # An inferred joint is shown (the live view colours it).
    states[0, 3] = INFERRED
    assert np.isfinite(filt.update(2 / FPS, pose[None], states)[0, 3]).all()


def test_a_joint_back_after_missing_starts_where_it_is(pose):
    filt = LiveFilter(KINECT_V1)
    filt.update(0.0, pose[None])
    gone = pose[None].copy()
    gone[0, HAND] = np.nan
    filt.update(1 / FPS, gone)
    back = pose[None].copy()
    back[0, HAND] += 0.5
    out = filt.update(2 / FPS, back)
    np.testing.assert_array_equal(out[0, HAND], back[0, HAND])


def test_a_new_body_in_a_slot_starts_afresh(pose):
    filt = LiveFilter(KINECT_V1)
    frames = np.repeat(pose[None, None], 10, axis=0).repeat(2, axis=1)
    run(filt, frames, body_ids=np.array([1, 2], np.uint64))
    moved = frames[0] + 0.4
    out = filt.update(10 / FPS, moved, body_ids=np.array([7, 2], np.uint64))
    np.testing.assert_array_equal(out[0], moved[0])          # the new body: as it is
    assert np.all(np.abs(out[1] - moved[1]) > 1e-3)         # the same body: smoothed


def test_an_empty_slot_shows_nothing(pose):
    out = LiveFilter(KINECT_V1).update(0.0, np.stack([pose, pose]),
                                       body_ids=np.array([0, 3], np.uint64))
    assert np.isnan(out[0]).all() and np.isfinite(out[1]).all()


@pytest.mark.parametrize("later_s", [-1.0, live.MAX_GAP_S + 0.05])
def test_time_going_back_or_a_long_gap_starts_afresh(pose, later_s):
    filt = LiveFilter(KINECT_V1)
    filt.update(1.0, pose[None])
    jumped = pose[None] + 0.4
    np.testing.assert_array_equal(filt.update(1.0 + later_s, jumped), jumped)


def test_the_same_time_again_changes_nothing(pose):
    filt = LiveFilter(KINECT_V1)
    filt.update(0.0, pose[None])
    first = filt.update(1 / FPS, pose[None] + 0.1)
    again = filt.update(1 / FPS, pose[None] + 0.1)
    np.testing.assert_array_equal(first, again)
    after = filt.update(2 / FPS, pose[None] + 0.1)
    fresh = LiveFilter(KINECT_V1)
    fresh.update(0.0, pose[None])
    fresh.update(1 / FPS, pose[None] + 0.1)
    np.testing.assert_array_equal(after, fresh.update(2 / FPS, pose[None] + 0.1))


def test_slots_are_filtered_independently(pose):
    rng = np.random.default_rng(2)
    frames = pose + rng.normal(0, 0.01, (60, 2, JOINTS, 3))
    both = run(LiveFilter(KINECT_V1), frames)
    for slot in range(2):
        alone = run(LiveFilter(KINECT_V1), frames[:, slot:slot + 1])
        np.testing.assert_allclose(both[:, slot:slot + 1], alone, rtol=0, atol=1e-12)


def test_a_change_in_the_number_of_slots_starts_afresh(pose):
    filt = LiveFilter(KINECT_V1)
    filt.update(0.0, pose[None])
    three = np.stack([pose, pose, pose]) + 0.2
    np.testing.assert_array_equal(filt.update(1 / FPS, three), three)


def test_the_output_is_the_callers(pose):
    filt = LiveFilter(KINECT_V1)
    out = filt.update(0.0, pose[None])
    out[:] = 0.0
    np.testing.assert_array_equal(filt.update(0.0, pose[None]), pose[None])


def test_reset_forgets(pose):
    filt = LiveFilter(KINECT_V1)
    filt.update(0.0, pose[None])
    filt.reset()
    jumped = pose[None] + 0.4
    np.testing.assert_array_equal(filt.update(1 / FPS, jumped), jumped)


@pytest.mark.parametrize("options", [{"min_cutoff_hz": 0.0}, {"d_cutoff_hz": -1.0},
                                     {"beta": -0.1}, {"min_cutoff_hz": float("nan")}])
def test_bad_parameters(options):
    with pytest.raises(ConvertError, match="live filter"):
        LiveFilter(KINECT_V1, **options)


def test_a_frame_of_the_wrong_shape(pose):
    with pytest.raises(ConvertError, match=r"\(bodies, 20, 3\)"):
        LiveFilter(KINECT_V1).update(0.0, pose[:15][None])

"""cleanup.glitches: joints that jump away for 1-5 frames and come back are set missing.

Exact fixtures are the synthetic dancer of ``tests/test_cleanup_swaps.py``
with glitches injected one kind at a time; fast real motion (a kick, a head
flick) must pass untouched.  Realism: the bundled demo take, the real
recordings of ``../shared/data``, the clean truth and the streams of the
Kinect-noise simulator.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import pytest

from convert.cleanup import track_of
from convert.cleanup.glitches import remove_glitches
from convert.motion import INFERRED, NOT_TRACKED, TRACKED
from kinect.recordings import open_recording
from resources import DEMO_TAKE
from tests.test_cleanup_swaps import LEG, J, dancer, ease, real_tracks, swing, track

rng = np.random.default_rng(2024)


def jump(m: float) -> np.ndarray:
    """A random direction, ``m`` metres long."""
    v = rng.normal(size=3)
    return m * v / np.linalg.norm(v)


def removed(before, after) -> np.ndarray:
    """(F, J) bool: the samples the step took away."""
    return before.seen & ~after.seen


def assert_only(before, after, frames, joints):
    """Exactly the samples ``frames`` x ``joints`` were removed (NaN, state 0), the rest kept."""
    expected = np.zeros(before.states.shape, dtype=bool)
    expected[np.ix_(list(frames), list(joints))] = True
    np.testing.assert_array_equal(removed(before, after), expected)
    assert np.isnan(after.positions_m[expected]).all()
    assert (after.states[expected] == NOT_TRACKED).all()
    np.testing.assert_array_equal(after.positions_m[~expected], before.positions_m[~expected])
    np.testing.assert_array_equal(after.states[~expected], before.states[~expected])


# --- clean input stays as it is -------------------------------------------------------------

def test_a_clean_dancer_turning_comes_out_unchanged():
    t = track(dancer(ease(300, 100, 130, 360.0), swing_deg=35.0))
    out, report = remove_glitches(t)
    assert out is t
    assert report.summary == "0 glitches removed" and report.marks == ()


def kick_and_flick(frames: int = 240) -> np.ndarray:
    """A grand battement (the left leg up 100 degrees and down in 0.6 s, the foot past
    5 m/s) and a head flick (40 degrees forward and back in 0.2 s)."""
    body = np.tile(dancer(np.zeros(1), swing_deg=0.0, jitter_m=0.0)[0], (frames, 1, 1))
    # Kick in the dancer's own frame (left, up, forward) = (-x, y + 0.9, 2.6 - z) here.
    own = np.stack([-body[..., 0], body[..., 1] + 0.9, 2.6 - body[..., 2]], axis=-1)
    t = np.arange(frames)
    up = np.radians(100.0) * 0.5 * (1.0 - np.cos(2 * np.pi * np.clip((t - 60) / 18.0, 0.0, 1.0)))
    swing(own, LEG["Left"], J("HipLeft"), up)
    nod = np.radians(40.0) * 0.5 * (1.0 - np.cos(2 * np.pi * np.clip((t - 150) / 6.0, 0.0, 1.0)))
    swing(own, [J("Head")], J("ShoulderCenter"), nod)
    p = np.stack([-own[..., 0], own[..., 1] - 0.9, 2.6 - own[..., 2]], axis=-1)
    return p + np.random.default_rng(9).normal(0.0, 0.004, p.shape)


def test_a_fast_kick_and_a_head_flick_are_dance_not_glitches():
    p = kick_and_flick()
    foot_speed = np.linalg.norm(np.diff(p[:, J("FootLeft")], axis=0), axis=1).max() * 30.0
    assert foot_speed > 5.0
    t = track(p)
    out, report = remove_glitches(t)
    assert out is t, report.summary


# --- glitches, one kind at a time -----------------------------------------------------------

@pytest.mark.parametrize("length", [1, 2, 3, 5])
def test_a_hand_thrown_away_for_a_few_frames_is_removed_exactly(length):
    p = dancer(np.zeros(200), swing_deg=35.0, seed=length)
    p[100:100 + length, J("HandLeft")] += jump(0.25)
    t = track(p)
    out, report = remove_glitches(t)
    assert_only(t, out, range(100, 100 + length), [J("HandLeft")])
    assert report.summary == f"1 glitch removed ({length} joint-samples)"
    assert report.marks == ((100, "glitch"),)
    assert report.figures == {"glitches": 1.0, "samples": float(length)}


def test_a_wrist_taking_its_hand_along_loses_both():
    p = dancer(np.zeros(200), swing_deg=35.0, seed=4)
    p[80:83, [J("WristRight"), J("HandRight")]] += jump(0.3)
    t = track(p)
    out, _ = remove_glitches(t)
    assert_only(t, out, range(80, 83), [J("WristRight"), J("HandRight")])


def test_a_wrist_thrown_one_way_and_its_hand_another_lose_both():
    # The hand's own jump (7 cm) is jitter-sized, but kept it would turn round on the
    # wrist's filled gap.
    p = dancer(np.zeros(200), swing_deg=35.0, seed=13, jitter_m=0.002)
    p[80:82, J("WristRight")] += [0.12, 0.0, 0.0]
    p[80:82, J("HandRight")] += [0.0, 0.07, 0.0]
    t = track(p)
    out, _ = remove_glitches(t)
    assert_only(t, out, range(80, 82), [J("WristRight"), J("HandRight")])


def test_a_hand_whose_wrist_jumped_too_is_not_taken_alone():
    # The wrist off by 6 cm (jitter-sized, kept), the hand by 12: filling the hand alone
    # would turn it round on the wrist left where it was; the smoothing takes both.
    p = dancer(np.zeros(200), swing_deg=35.0, seed=14, jitter_m=0.002)
    p[100:102, J("WristLeft")] += [0.0, 0.0, -0.06]
    p[100:102, J("HandLeft")] += [0.0, 0.0, -0.12]
    t = track(p)
    out, report = remove_glitches(t)
    assert out is t, report.summary


def test_a_sample_of_a_sparse_recording_is_no_glitch():
    # Seven samples a second (as UTKinect keeps): a removed sample would leave a gap of
    # 0.3 s, more than a Kinect's glitch of 1-5 frames.
    p = dancer(np.zeros(200), swing_deg=35.0, seed=15)
    p[100, J("HandLeft")] += jump(0.3)
    t = track(p)
    sparse = t.replace(times_s=np.arange(200) / 7.0)
    assert remove_glitches(t)[1].figures["samples"] == 1
    assert remove_glitches(sparse)[1].figures["samples"] == 0


def test_a_foot_glitch_marked_inferred_is_removed():
    p = dancer(np.zeros(200), swing_deg=35.0, seed=5)
    p[120:122, J("FootRight")] += jump(0.2)
    states = np.full(p.shape[:2], TRACKED, dtype=np.int8)
    states[120:122, J("FootRight")] = INFERRED
    t = track(p, states)
    out, _ = remove_glitches(t)
    assert_only(t, out, range(120, 122), [J("FootRight")])


def test_a_hand_pointing_backwards_for_two_frames_keeps_its_length_but_not_its_direction():
    p = dancer(np.zeros(200), swing_deg=35.0, seed=6, jitter_m=0.002)
    wrist, hand = J("WristLeft"), J("HandLeft")
    p[50:52, hand] = 2 * p[50:52, wrist] - p[50:52, hand]
    t = track(p)
    out, _ = remove_glitches(t)
    assert_only(t, out, range(50, 52), [hand])


def test_a_glitch_in_the_middle_of_a_kick_is_still_found():
    p = kick_and_flick()
    p[66:68, J("AnkleLeft")] += jump(0.25)
    t = track(p)
    out, _ = remove_glitches(t)
    assert_only(t, out, range(66, 68), [J("AnkleLeft")])


def test_the_input_is_not_changed():
    p = dancer(np.zeros(200), seed=8)
    p[60, J("HandLeft")] += jump(0.3)
    t = track(p)
    before = (t.positions_m.copy(), t.states.copy())
    remove_glitches(t)
    np.testing.assert_array_equal(t.positions_m, before[0])
    np.testing.assert_array_equal(t.states, before[1])


def test_longer_runs_are_left_to_the_smoothing_unless_asked():
    p = dancer(np.zeros(200), swing_deg=35.0, seed=10)
    p[90:98, J("HandLeft")] += jump(0.3)                    # 8 frames: not a glitch of 1-5
    t = track(p)
    assert remove_glitches(t)[1].figures["samples"] == 0
    out, _ = remove_glitches(t, max_frames=8)
    assert_only(t, out, range(90, 98), [J("HandLeft")])


# --- real recordings and the simulator -------------------------------------------------------

def test_real_recordings_lose_few_samples(data_dir):
    for name, t in real_tracks(data_dir):
        out, report = remove_glitches(t)
        share = report.figures["samples"] / np.count_nonzero(t.seen)
        assert share < 0.05, (name, report.summary)


def test_the_demo_take_loses_only_the_captures_own_errors():
    # The CMU capture itself jumps: the lead's feet at 5.1 and 5.9 s (50 cm and back in a
    # frame), both dancers' first frames (not yet the capture).
    motion = open_recording(DEMO_TAKE)
    lead, _ = remove_glitches(track_of(motion, 0))
    follow, report = remove_glitches(track_of(motion, 1))
    frames = np.flatnonzero(removed(track_of(motion, 0), lead).any(axis=1))
    assert set(frames) <= set(range(0, 3)) | set(range(150, 185)) and len(frames)
    assert set(np.flatnonzero(removed(track_of(motion, 1), follow).any(axis=1))) <= {0, 1, 2}


def test_the_simulators_clean_truth_loses_nothing(data_dir):
    sim = pytest.importorskip("tests.kinect_sim")
    for name in sim.MOTIONS:
        t = track_of(sim.simulate(name, "clean", 0).truth_motion(), 0)
        out, report = remove_glitches(t)
        assert out is t, (name, report.summary)


def test_most_simulated_glitches_go_and_little_else(data_dir):
    sim = pytest.importorskip("tests.kinect_sim")
    glitches = removed_right = removed_wrong = 0
    for profile in sim.PROFILES.values():
        alone = dataclasses.replace(profile, swap_away=0.0, limb_swap=0.0)
        for name in sim.MOTIONS:
            take = sim.simulate(name, alone, 0)
            t = track_of(take.motion, 0)
            truth = take.events["glitch"][take.frame_of_record] & t.seen
            gone = removed(t, remove_glitches(t)[0])
            glitches += np.count_nonzero(truth)
            removed_right += np.count_nonzero(gone & truth)
            removed_wrong += np.count_nonzero(gone & ~truth)
    assert removed_right > 0.75 * glitches
    assert removed_wrong < 0.05 * glitches


# --- an hour --------------------------------------------------------------------------------

def test_an_hour_is_timed(capsys):
    p = dancer(np.tile(ease(1800, 600, 630, 360.0), 60), swing_deg=35.0, seed=12)
    frames = np.arange(50, len(p) - 10, 900)                 # two glitches a minute
    p[frames, J("HandRight")] += jump(0.3)
    t = track(p)
    start = time.perf_counter()
    _, report = remove_glitches(t)
    elapsed = time.perf_counter() - start
    assert report.figures["glitches"] == len(frames)
    with capsys.disabled():
        print(f"\nremove_glitches: 1 hour ({t.n_frames} frames, {len(frames)} glitches) "
              f"in {elapsed:.2f} s")

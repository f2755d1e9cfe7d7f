"""cleanup.swaps: left/right label swaps undone, the whole body and single limbs.

Exact fixtures are a synthetic Kinect v1 dancer built with numpy (arms and
legs swinging, turning about the vertical as the test asks), labelled as a
Kinect labels a body it takes to face it; realism comes from the bundled demo
take (CMU salsa with true labels, spinning), the real recordings of
``../shared/data`` and the Kinect-noise simulator.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from convert.cleanup import Track, track_of
from convert.cleanup.swaps import undo_swaps
from convert.motion import INFERRED, NOT_TRACKED, TRACKED
from convert.skeleton import KINECT_V1
from kinect.recordings import open_recording
from resources import DEMO_TAKE

J = KINECT_V1.index
MIRROR = KINECT_V1.mirror
FPS = 30.0
# The dancer's rest pose in her own frame: (left, up, forward) metres, Kinect v1 order.
REST = np.array([
    (0.0, 0.95, 0.0), (0.0, 1.15, 0.0), (0.0, 1.45, 0.0), (0.0, 1.65, 0.03),
    (0.18, 1.42, 0.0), (0.21, 1.14, 0.0), (0.22, 0.89, 0.03), (0.22, 0.81, 0.05),
    (-0.18, 1.42, 0.0), (-0.21, 1.14, 0.0), (-0.22, 0.89, 0.03), (-0.22, 0.81, 0.05),
    (0.09, 0.90, 0.0), (0.10, 0.50, 0.03), (0.10, 0.08, 0.0), (0.10, 0.03, 0.13),
    (-0.09, 0.90, 0.0), (-0.10, 0.50, 0.03), (-0.10, 0.08, 0.0), (-0.10, 0.03, 0.13),
])
ARM = {"Left": [J("ElbowLeft"), J("WristLeft"), J("HandLeft")],
       "Right": [J("ElbowRight"), J("WristRight"), J("HandRight")]}
LEG = {"Left": [J("KneeLeft"), J("AnkleLeft"), J("FootLeft")],
       "Right": [J("KneeRight"), J("AnkleRight"), J("FootRight")]}


def swing(p: np.ndarray, joints, pivot: int, angle: np.ndarray) -> None:
    """Turn ``joints`` of body-frame poses ``p`` (F, 20, 3) about the left axis through
    joint ``pivot`` by ``angle`` (F,) radians (forward is positive)."""
    c, s = np.cos(angle)[:, None], np.sin(angle)[:, None]
    rel = p[:, joints] - p[:, pivot, None]
    up, fwd = rel[..., 1].copy(), rel[..., 2].copy()
    rel[..., 1] = c * up - s * fwd
    rel[..., 2] = s * up + c * fwd
    p[:, joints] = p[:, pivot, None] + rel


def dancer(yaw_deg, *, seconds: float | None = None, jitter_m: float = 0.004, seed: int = 0,
           swing_deg: float = 25.0) -> np.ndarray:
    """(F, 20, 3) camera-space joints of a dancer swinging arms and legs while turning to
    ``yaw_deg`` (F,) degrees (0 faces the sensor, positive turns her left shoulder away
    from it), 2.6 m in front of a sensor standing 0.9 m above the floor."""
    yaw = np.radians(np.asarray(yaw_deg, dtype=np.float64))
    frames = len(yaw)
    t = np.arange(frames) / FPS
    p = np.tile(REST, (frames, 1, 1))
    phase = np.radians(swing_deg) * np.sin(2 * np.pi * 0.8 * t)
    swing(p, ARM["Left"], J("ShoulderLeft"), phase)
    swing(p, ARM["Right"], J("ShoulderRight"), -phase)
    swing(p, LEG["Left"], J("HipLeft"), -0.6 * phase)
    swing(p, LEG["Right"], J("HipRight"), 0.6 * phase)
    # Body frame (left, up, forward) to camera space: facing the sensor, her left is -X and
    # her forward -Z; turning by yaw about +Y.
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    left, up, fwd = p[..., 0], p[..., 1], p[..., 2]
    x = -(c * left + s * fwd)
    z = -(c * fwd - s * left)
    out = np.stack([x, up - 0.9, z + 2.6], axis=-1)
    rng = np.random.default_rng(seed)
    return out + rng.normal(0.0, jitter_m, out.shape)


def track(positions: np.ndarray, states: np.ndarray | None = None, orientations=None) -> Track:
    frames = len(positions)
    if states is None:
        states = np.where(np.isfinite(positions).all(axis=-1), TRACKED, NOT_TRACKED).astype(np.int8)
    return Track(KINECT_V1, np.arange(frames) / FPS, positions.astype(np.float64), states,
                 orientations_abs=orientations)


def kinect_labels(p: np.ndarray, yaw_deg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The labels a Kinect gives: mirrored wherever the dancer faces away (|yaw| > 90)."""
    away = np.abs((np.asarray(yaw_deg) + 180.0) % 360.0 - 180.0) > 90.0
    out = p.copy()
    out[away] = p[away][:, MIRROR]
    return out, away


def facing_deg(p: np.ndarray) -> np.ndarray:
    """(F,) the labelled torso's facing, unwrapped degrees (0 = the sensor)."""
    across = (p[:, J("ShoulderLeft")] - p[:, J("ShoulderRight")]
              + p[:, J("HipLeft")] - p[:, J("HipRight")])
    forward = np.cross(across, [0.0, 1.0, 0.0])
    return np.degrees(np.unwrap(np.arctan2(forward[:, 0], -forward[:, 2])))


def ease(frames: int, start: int, stop: int, degrees: float) -> np.ndarray:
    u = np.clip((np.arange(frames) - start) / (stop - start), 0.0, 1.0)
    return degrees * 0.5 * (1.0 - np.cos(np.pi * u))


# --- clean input stays as it is -------------------------------------------------------------

@pytest.mark.parametrize("yaw", [
    np.zeros(300),                       # facing the sensor
    ease(450, 60, 150, 180.0),           # a slow half turn, then her back to the sensor
    ease(300, 100, 130, 360.0),          # a full turn in one second
    ease(400, 50, 110, 720.0),           # two turns in two seconds
], ids=["facing", "half-turn", "pirouette", "double-pirouette"])
def test_true_labels_come_out_unchanged(yaw):
    t = track(dancer(yaw))
    out, report = undo_swaps(t)
    assert out is t
    assert report.summary == "0 swaps undone" and report.marks == () and report.figures["swaps"] == 0


def test_the_input_is_not_changed():
    yaw = ease(300, 100, 130, 360.0)
    p, _ = kinect_labels(dancer(yaw), yaw)
    t = track(p)
    before = (t.positions_m.copy(), t.states.copy())
    out, _ = undo_swaps(t)
    assert out is not t
    np.testing.assert_array_equal(t.positions_m, before[0])
    np.testing.assert_array_equal(t.states, before[1])


# --- whole-body swaps ----------------------------------------------------------------------

def test_a_pirouette_labelled_as_a_kinect_does_comes_out_as_one_continuous_turn():
    yaw = ease(300, 100, 130, 360.0)
    truth = dancer(yaw)
    labelled, away = kinect_labels(truth, yaw)
    # The labels flip twice, each a 180-degree turn of the torso in one frame.
    assert np.abs(np.diff(facing_deg(labelled))).max() > 150
    out, report = undo_swaps(track(labelled))
    np.testing.assert_array_equal(out.positions_m, truth)
    turn = facing_deg(out.positions_m)
    assert np.abs(np.diff(turn)).max() < 25
    assert abs(turn[-1] - turn[0]) == pytest.approx(360.0, abs=10.0)
    assert report.summary == "1 swap undone (1 whole-body)"
    assert report.marks == ((int(np.flatnonzero(away)[0]), "swap"),)
    assert report.figures["frames"] == away.sum()


def test_a_long_stretch_facing_away_is_mirrored_back_whole():
    yaw = ease(1200, 60, 120, 180.0) - ease(1200, 1000, 1060, 180.0)
    truth = dancer(yaw, seed=3)
    labelled, away = kinect_labels(truth, yaw)
    out, report = undo_swaps(track(labelled))
    np.testing.assert_array_equal(out.positions_m, truth)
    assert report.figures["whole_body"] == 1 and away.sum() > 900


def test_states_and_orientations_trade_places_with_positions():
    yaw = ease(300, 100, 130, 360.0)
    truth = dancer(yaw)
    labelled, away = kinect_labels(truth, yaw)
    states = np.full(truth.shape[:2], TRACKED, dtype=np.int8)
    states[:, J("HandLeft")] = INFERRED                   # the true left hand is a guess
    labelled_states = states.copy()
    labelled_states[away] = states[away][:, MIRROR]
    orientations = np.zeros(truth.shape[:2] + (4,))
    orientations[..., 3] = np.arange(20) / 20.0            # each joint's own quaternion
    labelled_orientations = orientations.copy()
    labelled_orientations[away] = orientations[away][:, MIRROR]
    out, _ = undo_swaps(track(labelled, labelled_states, labelled_orientations))
    np.testing.assert_array_equal(out.states, states)
    np.testing.assert_array_equal(out.orientations_abs, orientations)


def test_after_a_drop_out_the_feet_place_a_stretch_continuity_cannot():
    # She turns her back while the sensor has lost her (a second of nothing): no frame
    # links the stretch after the gap to the one before, but her feet point away from the
    # recorded facing.
    yaw = ease(400, 100, 160, 180.0)
    truth = dancer(yaw, seed=5)
    labelled, away = kinect_labels(truth, yaw)
    labelled[95:165] = np.nan
    out, report = undo_swaps(track(labelled))
    seen = np.isfinite(truth[:, 0, 0]) & np.isfinite(labelled[:, 0, 0])
    np.testing.assert_array_equal(out.positions_m[seen], truth[seen])
    assert report.figures["whole_body"] == 1


# --- single limbs --------------------------------------------------------------------------

@pytest.mark.parametrize("limb", ["arm", "leg"])
def test_one_limb_trading_labels_with_its_mirror_is_restored_exactly(limb):
    truth = dancer(np.zeros(200), swing_deg=35.0, seed=7)
    chains = ARM if limb == "arm" else LEG
    labelled = truth.copy()
    stretch = slice(60, 75)
    labelled[stretch, chains["Left"]] = truth[stretch][:, chains["Right"]]
    labelled[stretch, chains["Right"]] = truth[stretch][:, chains["Left"]]
    out, report = undo_swaps(track(labelled))
    np.testing.assert_array_equal(out.positions_m, truth)
    assert report.summary == f"1 swap undone (1 {limb})"
    assert report.marks == ((60, "swap"),) and report.figures[limb] == 1
    _, whole_only = undo_swaps(track(labelled), limbs=False)
    assert whole_only.figures["swaps"] == 0


def test_a_limb_swap_inside_a_whole_body_swap():
    # Facing away (mirrored by the sensor) while her legs cross: the legs carry the
    # sensor's labels of the front view, the torso and arms the mirror.
    yaw = ease(400, 60, 120, 180.0)
    truth = dancer(yaw, swing_deg=35.0, seed=11)
    labelled, _ = kinect_labels(truth, yaw)
    stretch = slice(250, 262)
    legs = LEG["Left"] + LEG["Right"]
    labelled[stretch, legs] = labelled[stretch][:, MIRROR[legs]]
    out, report = undo_swaps(track(labelled))
    np.testing.assert_array_equal(out.positions_m, truth)
    assert report.figures["whole_body"] == 1 and report.figures["leg"] == 1


# --- real recordings -----------------------------------------------------------------------

def real_tracks(data_dir):
    for pattern in ("msrc-12/*.csv", "precog-2016/*.csv", "utkinect-action3d/joints_*.txt",
                    "msr-action3d/a*_skeleton3D.txt", "labanotation-kinect2/Ges*.csv",
                    "keraal/G3-Kinect-*.txt"):
        for path in sorted(data_dir.glob(pattern)):
            t = track_of(open_recording(path), 0)
            if t.seen.any():
                yield path.name, t


def test_real_recordings_facing_the_sensor_have_no_swaps(data_dir):
    # Every subject of these datasets faces the sensor (the recorded facing stays within
    # 76 degrees of it): a whole-body swap found there would be a false one.
    names = []
    for name, t in real_tracks(data_dir):
        out, report = undo_swaps(t)
        names.append(name)
        assert report.figures["whole_body"] == 0, name
        assert report.figures["swaps"] <= 1, (name, report.summary)
        assert out.positions_m.shape == t.positions_m.shape
    assert len(names) >= 20


def test_the_demo_take_keeps_its_labels_and_gets_back_a_kinects():
    # CMU salsa with its true labels: the follow spins 2.5 turns, the lead turns too, half
    # the frames facing away.  Mirrored wherever they face away, as a Kinect labels them,
    # every frame comes back.
    motion = open_recording(DEMO_TAKE)
    for body in range(2):
        t = track_of(motion, body)
        out, report = undo_swaps(t)
        assert out is t and report.figures["swaps"] == 0
        yaw = facing_deg(t.positions_m)
        labelled, away = kinect_labels(t.positions_m, yaw)
        assert away.mean() > 0.4
        out, report = undo_swaps(t.replace(positions_m=labelled))
        np.testing.assert_array_equal(out.positions_m, t.positions_m)
        # The follow faces away at the first frame: the feet place that stretch.
        starts = np.count_nonzero(np.diff(np.concatenate([[0], away.astype(int)])) == 1)
        assert report.figures["whole_body"] == starts


def test_simulated_kinect_streams_get_their_torso_labels_back(data_dir):
    sim = pytest.importorskip("tests.kinect_sim")
    right = total = 0
    for name in sim.MOTIONS:
        for profile in sim.PROFILES:
            take = sim.simulate(name, profile, 0)
            t = track_of(take.motion, 0)
            out, _ = undo_swaps(t)
            # The torso's true labels: the sensor's, mirrored back where it mirrored them.
            swapped = take.events["swapped"][take.frame_of_record]
            torso = [J("ShoulderLeft"), J("ShoulderRight"), J("HipLeft"), J("HipRight")]
            expected = t.positions_m[:, torso].copy()
            expected[swapped] = t.positions_m[swapped][:, MIRROR[torso]]
            seen = t.seen[:, torso].all(axis=1)
            got = out.positions_m[seen][:, torso]
            right += np.count_nonzero(np.all(got == expected[seen], axis=(1, 2)))
            total += np.count_nonzero(seen)
    assert right / total > 0.99


# --- an hour --------------------------------------------------------------------------------

def test_an_hour_is_timed(capsys):
    yaw = np.tile(ease(1800, 600, 630, 360.0), 60)            # a pirouette a minute
    p, _ = kinect_labels(dancer(yaw, seed=1), yaw)
    t = track(p)
    start = time.perf_counter()
    _, report = undo_swaps(t)
    elapsed = time.perf_counter() - start
    assert report.figures["whole_body"] == 60
    with capsys.disabled():
        print(f"\nundo_swaps: 1 hour ({t.n_frames} frames, 60 pirouettes) in {elapsed:.2f} s")

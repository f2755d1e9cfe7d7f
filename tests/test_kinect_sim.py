"""The Kinect-noise simulator (tests/kinect_sim.py): truth, failure modes, and the table.

The issue's table, recomputed from every file of ``../shared/data`` with
:func:`tests.kinect_sim.motion_figures` (turns > 45 / > 90 degrees per
minute, median bone CV, RMS jitter; the median jitter beside it)::

    dataset        table                        recomputed (pooled over the files)
    MSRC-12        10    1    3.9 %   6.8 mm       53     1    5.6 %  11.9 mm (median 1.1)
    PRECOG        213   24    9.2 %  22 mm        418    68   10.8 %  29.1 mm (median 3.2)
    UTKinect      457   69   13 %    32 mm        621    93   12.8 %  33.3 mm (median 6.7)
    MSR Action3D 1888  571    1.3 % 115 mm        355    27    0.3 %  26.4 mm (median 8.1)
    Labanotation  275   76    6.6 %  10 mm        233    41    3.5 %   9.8 mm (median 0.8)
    KERAAL        821  149   11 %    33 mm        779   130    6.9 %  27.2 mm (median 2.3)

Every row but MSR Action3D's is within a factor of 3 of the range its
files span (test_real_recordings_give_the_table).  MSR Action3D's is not,
by any definition tried: its largest file makes 975 turns a minute, and
only keeping the (0, 0, 0) joints the reader drops brings the jitter near
the table's (157 mm), never the turns.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from convert.motion import INFERRED, NOT_TRACKED, TRACKED
from convert.skeleton import KINECT_V1, KINECT_V2
from tests.kinect_sim import (
    CLEAN, DISTAL, FPS, ISSUE_TABLE, J, MOTIONS, PROFILES, REAL_JITTER_MEDIAN_MM, V1_SHARE,
    NoiseProfile, StreamFigures, angle_deg, motion_figures, profile_target, real_files,
    simulate, simulated_figures, stream_figures, truth_world)

pytestmark = pytest.mark.usefixtures("data_dir")

BONES = KINECT_V1.bones


def bone_vectors(p: np.ndarray) -> np.ndarray:
    return p[:, BONES[:, 1]] - p[:, BONES[:, 0]]


# --- the statistics ------------------------------------------------------------------------------

def test_figures_of_a_known_stream():
    """Two one-frame flips of the forearm in a minute, and jitter of a known size."""
    frames = 1801
    p = np.tile(np.array(truth_world("131_02")[0]), (frames, 1, 1))
    elbow, wrist, hand = J("ElbowLeft"), J("WristLeft"), J("HandLeft")
    for f in (600, 1200):      # the wrist (and hand) thrown to the other side of the elbow
        p[f, [wrist, hand]] = 2 * p[f, elbow] - p[f, [wrist, hand]]
    seen = np.ones(p.shape[:2], dtype=bool)
    figures = stream_figures(p, seen, KINECT_V1)
    # Each flip turns the two bones at the wrist (elbow->wrist, wrist->hand) by 180 degrees,
    # away and back: 2 flips x 2 bones x 2 = 8 turns over 90 degrees in 1800 pairs.
    assert figures.pairs == 1800
    assert figures.turns90_per_min == pytest.approx(8.0)
    assert figures.turns45_per_min == pytest.approx(8.0)
    assert figures.bone_cv_pct == pytest.approx(0.0, abs=1e-9)

    rng = np.random.default_rng(1)
    still = np.tile(np.array(truth_world("131_02")[0]), (20001, 1, 1))
    sd = 0.002
    noisy = still + rng.normal(0.0, sd, still.shape)
    figures = stream_figures(noisy, np.ones(still.shape[:2], bool), KINECT_V1)
    # p[k] - (p[k-1] + p[k+1]) / 2 of white noise: variance 1.5 sd^2 per axis.
    assert figures.jitter_mm == pytest.approx(1000 * sd * np.sqrt(3 * 1.5), rel=0.01)


def test_records_and_joints_restrict_the_figures():
    p = np.array(truth_world("131_02"))
    seen = np.ones(p.shape[:2], dtype=bool)
    records = np.zeros(len(p), dtype=bool)
    records[:100] = True
    assert stream_figures(p, seen, KINECT_V1, records).pairs == 99
    arms = np.array([J("ShoulderLeft"), J("ElbowLeft"), J("WristLeft")])
    assert stream_figures(p, seen, KINECT_V1, joints=arms).bone_cv.size == 2


def test_pooled_figures_are_the_figures_of_the_whole():
    p = np.array(truth_world("salsa_follow"))
    seen = np.ones(p.shape[:2], dtype=bool)
    whole = stream_figures(p, seen, KINECT_V1)
    halves = [stream_figures(p[:300], seen[:300], KINECT_V1),
              stream_figures(p[299:], seen[299:], KINECT_V1)]
    pooled = StreamFigures.pooled(halves)
    assert pooled.turns45 == whole.turns45 and pooled.pairs == whole.pairs
    # The seam's one triple (centred on frame 299) is in neither half.
    assert pooled.jitter_m.size == whole.jitter_m.size - len(KINECT_V1)
    assert pooled.jitter_mm == pytest.approx(whole.jitter_mm, rel=0.02)


# --- the real recordings ---------------------------------------------------------------------------

def dataset_figures(dataset: str, data_dir, **options) -> list[StreamFigures]:
    from kinect.recordings import open_recording

    figures = [motion_figures(open_recording(path), **options) for path in real_files(dataset, data_dir)]
    return [f for f in figures if f.pairs and f.jitter_m.size]


# Our recomputation agrees with the table to within this factor of the range of a dataset's files.
TABLE_FACTOR = 3.0


@pytest.mark.parametrize("dataset", [d for d in ISSUE_TABLE if d != "msr_action3d"])
def test_real_recordings_give_the_table(dataset, data_dir):
    files = dataset_figures(dataset, data_dir)
    assert files, f"no {dataset} file read"
    rows = np.array([f.row() for f in files])
    low, high = rows.min(axis=0) / TABLE_FACTOR, rows.max(axis=0) * TABLE_FACTOR
    table = np.array(ISSUE_TABLE[dataset])
    assert np.all((low <= table) & (table <= high)), (
        f"{dataset}: table {table}, files {rows.round(1).tolist()}")
    # The median jitter the profiles are calibrated to (on a v2 skeleton, its v1 joints).
    v1 = StreamFigures.pooled(dataset_figures(dataset, data_dir, v1_joints=True))
    assert v1.jitter_median_mm == pytest.approx(REAL_JITTER_MEDIAN_MM[dataset], abs=0.06)


@pytest.mark.parametrize("dataset", sorted(V1_SHARE))
def test_v1_share_of_the_v2_datasets(dataset, data_dir):
    full = StreamFigures.pooled(dataset_figures(dataset, data_dir)).row()
    v1 = StreamFigures.pooled(dataset_figures(dataset, data_dir, v1_joints=True)).row()
    assert np.allclose(np.divide(v1, full), V1_SHARE[dataset], atol=0.01)


def test_v1_joints_of_a_v2_skeleton_leave_out_hand_tips_and_thumbs(data_dir):
    from kinect.recordings import open_recording

    motion = open_recording(real_files("keraal", data_dir)[0])
    assert motion.joint_set == KINECT_V2
    assert motion_figures(motion, v1_joints=True).bone_cv.size == len(KINECT_V2.bones) - 4


# --- truth ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("name", sorted(MOTIONS))
def test_truth_is_clean_dance_on_the_floor(name):
    p = np.array(truth_world(name))
    assert p.shape[1:] == (20, 3) and len(p) > 8 * FPS
    turns = angle_deg(bone_vectors(p)[:-1], bone_vectors(p)[1:])
    assert np.nanmax(turns) < 45.0, "the optical capture flips a bone in one frame"
    length = np.linalg.norm(bone_vectors(p), axis=-1)
    cv = length.std(axis=0) / length.mean(axis=0)
    # Rigid bones, but for those across a branch (the collar bones to the shoulders, the
    # head's middle over the neck), which a body's neck and collar change.
    assert np.median(cv) < 0.005 and cv.max() < 0.1, "truth bones breathe"
    speed = np.linalg.norm(np.diff(p, axis=0), axis=-1) * FPS
    assert speed.max() < 10.0, "a joint moves faster than a dancer's"
    feet = p[:, [J("FootLeft"), J("FootRight")], 1].min(axis=1)
    assert -0.03 <= np.percentile(feet, 5) < 0.08, "feet float or sink"
    assert 1.0 < np.median(p[:, J("Head"), 1]) < 1.9


@pytest.mark.parametrize("name", sorted(MOTIONS))
def test_every_motion_faces_away_and_turns_fully(name):
    take = simulate(name, CLEAN)
    facing = take.facing_deg
    assert abs(facing[0]) < 20.0
    assert facing.max() - facing.min() >= 330.0, "no full turn"
    away = np.abs((facing + 180.0) % 360.0 - 180.0) > 120.0
    assert np.count_nonzero(away) > FPS, "never a second facing away from the sensor"


def test_clean_stream_is_the_truth_placed_before_the_sensor():
    take = simulate("salsa_lead", CLEAN)
    m = take.motion
    assert np.array_equal(take.frame_of_record, np.arange(len(take.truth_m)))
    assert np.all(m.states == TRACKED) and np.all(m.body_ids == 1)
    assert np.allclose(m.positions_m[:, 0], take.truth_m, atol=1e-6)
    assert np.allclose(m.times_s, np.arange(m.n_frames) / FPS)
    hip = take.truth_m[:, J("HipCenter")]
    assert 2.0 < np.median(hip[:, 2]) < 3.5
    # Facing the sensor at the start: the dancer's left on the sensor's right (-X).
    assert take.truth_m[0, J("HipLeft"), 0] < take.truth_m[0, J("HipRight"), 0]
    # The floor plane: unit normal up, 0.8-1 m below the sensor, under the feet.
    n, d = take.floor_plane[:3], take.floor_plane[3]
    assert np.linalg.norm(n) == pytest.approx(1.0) and n[1] > 0.9 and 0.8 <= d <= 1.0
    heights = take.truth_m @ n + d
    assert -0.03 <= np.percentile(heights[:, [J("FootLeft"), J("FootRight")]].min(axis=1), 5) < 0.08


def test_truth_motion_is_every_frame_tracked():
    take = simulate("131_01", "keraal", seed=3)
    truth = take.truth_motion()
    assert truth.n_frames == len(take.truth_m)
    assert np.all(truth.states == TRACKED)
    assert np.allclose(truth.positions_m[:, 0], take.truth_m, atol=1e-6)


# --- the failure modes ---------------------------------------------------------------------------

def test_same_seed_same_stream_other_seed_other_stream():
    a, b = simulate("131_02", "precog", seed=7), simulate("131_02", "precog", seed=7)
    c = simulate("131_02", "precog", seed=8)
    for name in ("positions_m", "states", "times_s", "body_ids"):
        assert np.array_equal(getattr(a.motion, name), getattr(b.motion, name), equal_nan=True)
    assert not np.array_equal(a.motion.positions_m, c.motion.positions_m, equal_nan=True)


def alone(**fields) -> NoiseProfile:
    """A profile with one failure mode (plus what it needs) and nothing else."""
    return NoiseProfile("alone", **fields)


def records_of(take, frames_mask):
    """Records whose grid frame is in ``frames_mask`` (T,)."""
    return frames_mask[take.frame_of_record]


def test_whole_body_is_labelled_mirrored_while_facing_away():
    take = simulate("salsa_follow", alone(swap_away=1.0))
    swapped = take.events["swapped"]
    away = np.abs((take.facing_deg + 180.0) % 360.0 - 180.0)
    # Labelled mirrored from past 100 degrees to below 80, 0-3 frames late (this spin turns
    # up to 17 degrees a frame).
    near_away = np.convolve((away > 80.0).astype(int), np.ones(7), "same") > 0
    assert swapped.any() and np.all(near_away[swapped])
    assert np.mean(away[swapped] > 80.0) > 0.9
    assert np.mean(swapped[away > 110.0]) > 0.95, "facing away but labelled right"
    mirror = KINECT_V1.mirror
    p = take.motion.positions_m[:, 0]
    assert np.allclose(p[swapped], take.truth_m[swapped][:, mirror], atol=1e-6)
    assert np.allclose(p[~swapped], take.truth_m[~swapped], atol=1e-6)
    # The torso's labelled facing turns about 180 degrees within a frame at each swap.
    start = np.flatnonzero(np.diff(swapped.astype(int)) == 1)[0]
    j = J
    left = lambda q: q[j("ShoulderLeft")] - q[j("ShoulderRight")]  # noqa: E731
    assert angle_deg(left(p[start]), left(p[start + 1])) > 150.0


def test_single_limbs_trade_labels_where_they_cross():
    take = simulate("salsa_follow", alone(limb_swap=1.0))
    limb = take.events["limb_swapped"]
    assert limb.any() and not take.events["swapped"].any()
    knees = limb[:, [J("KneeLeft"), J("KneeRight")]]
    assert knees.any(), "legs never swapped"
    # A limb and its mirror trade together; hips, shoulders and the torso never.
    assert np.array_equal(limb, limb[:, KINECT_V1.mirror])
    assert not limb[:, [J("HipLeft"), J("ShoulderLeft"), J("HipCenter"), J("Head")]].any()
    mirror = KINECT_V1.mirror
    p = take.motion.positions_m[:, 0]
    f, k = np.argwhere(limb)[0]
    assert np.allclose(p[f, k], take.truth_m[f, mirror[k]], atol=1e-6)


def test_glitches_are_distal_short_and_mostly_still_tracked():
    take = simulate("salsa_lead", alone(glitches_per_min=300.0, glitch_tracked=0.7))
    glitch = take.events["glitch"]
    assert glitch.any()
    assert set(np.flatnonzero(glitch.any(axis=0))) <= set(DISTAL)
    lengths = [len(run) for j in range(20) for run in np.split(np.flatnonzero(glitch[:, j]),
               np.flatnonzero(np.diff(np.flatnonzero(glitch[:, j])) > 1) + 1) if len(run)]
    assert max(lengths) <= 5 * 2  # overlapping glitches of <= 5 frames at most join two
    error = np.linalg.norm(take.motion.positions_m[:, 0] - take.truth_m, axis=-1)
    assert np.all(error[glitch] >= 0.15 - 1e-6)
    assert np.all(error[~glitch] < 1e-6)
    tracked = np.mean(take.motion.states[:, 0][glitch] == TRACKED)
    assert 0.5 < tracked < 0.9


def test_occluded_arm_joints_are_inferred_and_pulled_toward_the_torso():
    take = simulate("salsa_lead", alone(occlusion_pull=0.5))
    hidden = take.events["occluded"]
    assert hidden.any()
    arms = [J(n) for n in ("ElbowLeft", "WristLeft", "HandLeft", "ElbowRight", "WristRight", "HandRight")]
    assert set(np.flatnonzero(hidden.any(axis=0))) <= set(arms)
    states = take.motion.states[:, 0]
    assert np.all(states[hidden] == INFERRED) and np.all(states[~hidden] == TRACKED)
    spine = take.truth_m[:, [J("HipCenter")]] * 0.5 + take.truth_m[:, [J("ShoulderCenter")]] * 0.5
    before = np.linalg.norm(take.truth_m - spine, axis=-1)[hidden]
    after = np.linalg.norm(take.motion.positions_m[:, 0] - spine, axis=-1)[hidden]
    assert np.mean(after) < np.mean(before)


def test_jitter_is_worst_in_depth():
    take = simulate("131_02", alone(jitter_m=(0.002, 0.002, 0.006), jitter_rho=0.3))
    error = take.motion.positions_m[:, 0] - take.truth_m
    sd = error.reshape(-1, 3).std(axis=0)
    assert sd == pytest.approx([0.002, 0.002, 0.006], rel=0.15)
    # Correlated from frame to frame as the AR(1) coefficient says.
    z = error[..., 2]
    assert np.mean(z[1:] * z[:-1]) / np.mean(z * z) == pytest.approx(0.3, abs=0.05)


def test_bones_breathe_slowly():
    take = simulate("131_02", alone(breathing=0.05))
    truth_cv = motion_figures(simulate("131_02", CLEAN).motion).bone_cv_pct
    assert motion_figures(take.motion).bone_cv_pct == pytest.approx(truth_cv + 5.0, abs=1.5)
    # Slowly: no bone stretches by more than 2 % of its length from one frame to the next.
    length = np.linalg.norm(bone_vectors(take.motion.positions_m[:, 0].astype(float)), axis=-1)
    assert np.max(np.abs(np.diff(length, axis=0)) / length[1:]) < 0.02


def test_dropouts_lost_frames_and_timestamp_jitter():
    take = simulate("salsa_follow", alone(dropouts_per_min=20.0, lost_frames=0.05, time_jitter_s=0.003))
    m = take.motion
    lost = take.events["lost"]
    assert lost.any() and m.n_frames == len(take.truth_m) - np.count_nonzero(lost)
    assert np.array_equal(take.frame_of_record, np.flatnonzero(~lost))
    empty = m.body_ids[:, 0] == 0
    assert np.array_equal(empty, records_of(take, take.events["dropout"]))
    assert np.all(np.isnan(m.positions_m[empty])) and np.all(m.states[empty] == NOT_TRACKED)
    assert np.all(np.diff(m.times_s) > 0) and m.times_s[0] == 0.0
    late = m.times_s - take.frame_of_record / FPS
    assert 0.001 < late.std() < 0.01
    assert np.max(np.diff(m.times_s)) > 1.5 / FPS, "a lost frame leaves no gap in time"


def test_sensor_tilt_and_floor_plane():
    take = simulate("131_01", alone(tilt_deg=10.0, floor_plane=True))
    n = take.floor_plane[:3]
    assert np.degrees(np.arccos(n[1])) == pytest.approx(10.0)
    assert np.allclose(take.motion.floor_planes, take.floor_plane, atol=1e-6)
    assert simulate("131_01", alone(tilt_deg=10.0)).motion.floor_planes is None


# --- the calibration ------------------------------------------------------------------------------

# How near the simulated figures come to the table's: each within 30 % (turns: or 2 a minute;
# CV: or 0.5 points), the jitter between 0.7 x the table and 1.3 x the table and the noiseless
# dance's own jitter added in quadrature (the MSRC-12 row's 6.8 mm is below the dance's).
RELATIVE = 0.3


@pytest.mark.parametrize("name", sorted(PROFILES))
def test_profiles_hit_the_table(name):
    reached = simulated_figures(PROFILES[name])
    target = profile_target(name)
    figures = reached.figures
    assert abs(figures.turns45_per_min - target["turns45_per_min"]) <= max(
        RELATIVE * target["turns45_per_min"], 2.0), figures.format()
    assert abs(figures.turns90_per_min - target["turns90_per_min"]) <= max(
        RELATIVE * target["turns90_per_min"], 2.0), figures.format()
    assert abs(figures.bone_cv_pct - target["bone_cv_pct"]) <= max(
        RELATIVE * target["bone_cv_pct"], 0.5), figures.format()
    dance = simulated_figures(dataclasses.replace(CLEAN, name=name)).figures.jitter_mm
    assert 0.7 * target["jitter_mm"] <= figures.jitter_mm <= 1.3 * np.hypot(target["jitter_mm"], dance)
    assert reached.noise.jitter_median_mm == pytest.approx(target["jitter_median_mm"], rel=RELATIVE)


def test_profiles_get_worse_in_order():
    """msrc12 is the mildest, utkinect the worst; every profile carries every failure mode."""
    turns = [simulated_figures(PROFILES[n], seeds=(0,)).figures.turns90_per_min
             for n in ("msrc12", "precog", "utkinect")]
    assert turns == sorted(turns)
    for profile in PROFILES.values():
        takes = [simulate(name, profile, seed) for name in MOTIONS for seed in (0, 1)]
        for event in ("swapped", "limb_swapped", "glitch", "occluded", "dropout", "lost"):
            assert any(t.events[event].any() for t in takes), f"{profile.name}: no {event}"

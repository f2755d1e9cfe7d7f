"""Rig builders (convert.profiles): names, structure, T-pose, lengths, units, and the inverse."""

from __future__ import annotations

import numpy as np
import pytest

from convert.errors import ConvertError
from convert.profiles import (END_SITE_FRACTION, PROFILES, build_rig, guess_joint_set,
                              identify_rig, source_mapping)
from convert.rig import bvh_to_camera, camera_to_bvh, check_units, units_for_ratio
from convert.skeleton import KINECT_V1, KINECT_V2, NITE2, JointSet
from kinect.datasets import read_dataset

SETS = [KINECT_V1, KINECT_V2, NITE2]
COMBOS = [(js, profile) for js in SETS for profile in PROFILES]

# The table: Kinect v1 joint -> the motionbuilder joint at its position.
V1_MOTIONBUILDER = {
    "HipCenter": "Hips", "Spine": "Spine", "ShoulderCenter": "Neck", "Head": "Head",
    "ShoulderLeft": "LeftArm", "ElbowLeft": "LeftForeArm", "WristLeft": "LeftHand",
    "HipLeft": "LeftUpLeg", "KneeLeft": "LeftLeg", "AnkleLeft": "LeftFoot", "FootLeft": "LeftToeBase",
    "ShoulderRight": "RightArm", "ElbowRight": "RightForeArm", "WristRight": "RightHand",
    "HipRight": "RightUpLeg", "KneeRight": "RightLeg", "AnkleRight": "RightFoot",
    "FootRight": "RightToeBase",
}
V1_END_SITES = {"HandLeft": "LeftHand", "HandRight": "RightHand"}


def synthetic_take(joint_set: JointSet, frames: int = 40, seed: int = 0):
    """Positions (frames, joints, 3) m whose every bone has a fixed length in [0.05, 0.5) m,
    in a random direction per frame; returns (positions_m, bone length per child joint)."""
    rng = np.random.default_rng(seed)
    lengths = rng.uniform(0.05, 0.5, len(joint_set))
    p = np.zeros((frames, len(joint_set), 3))
    p[:, joint_set.roots[0]] = rng.normal(size=(frames, 3)) + [0, 1, 2.5]
    for j in joint_set.topological_order():
        parent = joint_set.parents[j]
        if parent >= 0:
            d = rng.normal(size=(frames, 3))
            p[:, j] = p[:, parent] + lengths[j] * d / np.linalg.norm(d, axis=1, keepdims=True)
    return p, lengths


def bone_lengths(rig) -> np.ndarray:
    return np.linalg.norm(rig.offsets, axis=1)


def check_structure(rig):
    n = len(rig)
    assert rig.parents[0] == -1 and np.all(rig.parents[1:] >= 0)
    assert np.all(rig.parents[1:] < np.arange(1, n)), "parents come first (depth-first)"
    assert len(set(rig.names)) == n
    # Every source joint has exactly one BVH joint standing for it, or is one End Site.
    jos = rig.joint_of_source
    ends = rig.end_source[rig.end_source >= 0]
    assert len(set(ends.tolist())) == len(ends)
    assert np.array_equal(np.flatnonzero(jos < 0), np.sort(ends))
    jos = jos[jos >= 0]
    assert np.array_equal(rig.source[jos], np.flatnonzero(rig.joint_of_source >= 0))
    assert not np.any(rig.is_branch[jos])
    for j in np.flatnonzero(rig.is_branch):
        assert np.all(rig.offsets[j] == 0) and len(rig.children(j)) == 1
    leaves = [j for j in range(n) if len(rig.children(j)) == 0]
    for j in range(n):
        has_end = np.isfinite(rig.end_sites[j]).all()
        assert has_end == (j in leaves), rig.names[j]
        if has_end:
            assert np.linalg.norm(rig.end_sites[j]) > 0
    # Every non-root, non-branch joint has a real bone of its own.
    real = ~rig.is_branch & (rig.parents >= 0)
    assert np.all(bone_lengths(rig)[real] > 0)
    # Every source bone is matched by one BVH joint whose rotation aims it.
    for parent, child in rig.joint_set.bones:
        j = rig.joint_of_source[child]
        if j >= 0:
            assert rig.source[rig.parents[j]] == parent
        else:
            leaf = int(np.flatnonzero(rig.end_source == child)[0])
            assert rig.source[leaf] == parent


@pytest.mark.parametrize("joint_set, profile", COMBOS, ids=lambda x: getattr(x, "name", x))
def test_structure(joint_set, profile):
    p, _ = synthetic_take(joint_set)
    rig = build_rig(joint_set, p, profile=profile)
    assert rig.profile == profile and rig.joint_set is joint_set
    assert rig.units == "cm" and rig.rotation_order == "ZXY"
    check_structure(rig)


@pytest.mark.parametrize("joint_set, profile", COMBOS, ids=lambda x: getattr(x, "name", x))
def test_forks_have_one_rotation_per_bone(joint_set, profile):
    """Below every joint, children at different points are reached through branch joints."""
    p, _ = synthetic_take(joint_set)
    rig = build_rig(joint_set, p, profile=profile)
    for j in range(len(rig)):
        targets = {int(rig.source[c]) for c in rig.children(j) if not rig.is_branch[c]}
        assert len(targets) <= 1, rig.names[j]


def test_v1_motionbuilder_names():
    p, _ = synthetic_take(KINECT_V1)
    rig = build_rig(KINECT_V1, p)
    for source, name in V1_MOTIONBUILDER.items():
        assert rig.names[rig.joint_of_source[KINECT_V1.index(source)]] == name
    for source, name in V1_END_SITES.items():
        j = rig.names.index(name)
        assert rig.end_source[j] == KINECT_V1.index(source)
    parent = {n: (rig.names[q] if q >= 0 else None) for n, q in zip(rig.names, rig.parents)}
    assert parent["LHipJoint"] == parent["RHipJoint"] == parent["LowerBack"] == "Hips"
    assert parent["LeftUpLeg"] == "LHipJoint" and parent["Spine"] == "LowerBack"
    assert parent["Neck"] == parent["LeftShoulder"] == parent["RightShoulder"] == "Spine"
    assert parent["LeftArm"] == "LeftShoulder" and parent["LeftToeBase"] == "LeftFoot"
    assert rig.names[:2] == ("Hips", "LHipJoint")


def test_v2_and_nite2_motionbuilder_names():
    rig = build_rig(KINECT_V2, synthetic_take(KINECT_V2)[0])
    named = {KINECT_V2.names[s]: rig.names[j] for s, j in enumerate(rig.joint_of_source) if j >= 0}
    assert set(KINECT_V2.names) - set(named) == {"HandTipLeft", "HandTipRight"}
    assert named["SpineBase"] == "Hips" and named["SpineMid"] == "Spine"
    assert named["SpineShoulder"] == "Spine1" and named["Neck"] == "Neck" and named["Head"] == "Head"
    assert named["ShoulderLeft"] == "LeftArm" and named["WristRight"] == "RightHand"
    assert named["HandLeft"] == "LeftHandMiddle1" and named["ThumbRight"] == "RightHandThumb1"
    assert named["FootLeft"] == "LeftToeBase"
    assert rig.end_source[rig.names.index("LeftHandMiddle1")] == KINECT_V2.index("HandTipLeft")
    rig = build_rig(NITE2, synthetic_take(NITE2)[0])
    named = {NITE2.names[s]: rig.names[j] for s, j in enumerate(rig.joint_of_source)}
    assert named == {"TORSO": "Hips", "NECK": "Spine", "HEAD": "Head",
                     "LEFT_SHOULDER": "LeftArm", "LEFT_ELBOW": "LeftForeArm", "LEFT_HAND": "LeftHand",
                     "RIGHT_SHOULDER": "RightArm", "RIGHT_ELBOW": "RightForeArm",
                     "RIGHT_HAND": "RightHand", "LEFT_HIP": "LeftUpLeg", "LEFT_KNEE": "LeftLeg",
                     "LEFT_FOOT": "LeftFoot", "RIGHT_HIP": "RightUpLeg", "RIGHT_KNEE": "RightLeg",
                     "RIGHT_FOOT": "RightFoot"}
    parent = {n: (rig.names[q] if q >= 0 else None) for n, q in zip(rig.names, rig.parents)}
    assert parent["Spine"] == "LowerBack" and parent["Head"] == "Neck"
    assert parent["Neck"] == parent["LeftShoulder"] == parent["RightShoulder"] == "Spine"
    assert all(rig.is_branch[rig.names.index(n)] for n in ("LowerBack", "Neck", "LeftShoulder"))


@pytest.mark.parametrize("joint_set", SETS, ids=lambda js: js.name)
def test_kinect_profile_names(joint_set):
    rig = build_rig(joint_set, synthetic_take(joint_set)[0], profile="kinect")
    standing = [rig.names[j] for j in rig.joint_of_source]
    assert standing == list(joint_set.names)
    for j in np.flatnonzero(rig.is_branch):
        child = rig.children(j)[0]
        assert rig.names[j] == f"{rig.names[rig.parents[j]]}_{rig.names[child]}"
    assert np.all(rig.end_source == -1)
    if joint_set is KINECT_V1:
        assert {"HipCenter_HipLeft", "HipCenter_Spine", "ShoulderCenter_Head"} <= set(rig.names)


@pytest.mark.parametrize("joint_set", SETS, ids=lambda js: js.name)
def test_motionbuilder_t_pose(joint_set):
    rig = build_rig(joint_set, synthetic_take(joint_set)[0])
    unit = {name: (rig.offsets[j] / np.linalg.norm(rig.offsets[j]) if np.any(rig.offsets[j]) else None)
            for j, name in enumerate(rig.names)}

    def along(names, direction):
        for name in names:
            if name in unit and unit[name] is not None:
                np.testing.assert_allclose(unit[name], direction, atol=1e-12, err_msg=name)

    along(["LeftArm", "LeftForeArm", "LeftHand", "LeftHandMiddle1", "LeftHandThumb1", "LeftUpLeg"],
          [1, 0, 0])
    along(["RightArm", "RightForeArm", "RightHand", "RightHandMiddle1", "RightUpLeg"], [-1, 0, 0])
    along(["Spine", "Spine1", "Neck", "Head", "LeftShoulder", "RightShoulder"], [0, 1, 0])
    along(["LeftLeg", "LeftFoot", "RightLeg", "RightFoot"], [0, -1, 0])
    along(["LeftToeBase", "RightToeBase"], [0, 0, 1])
    head = rig.names.index("Head")
    assert rig.end_sites[head][1] > 0 and np.allclose(rig.end_sites[head][[0, 2]], 0)
    rest = rig.rest_positions
    assert rest[rig.names.index("LeftHand")][0] > 0 > rest[rig.names.index("RightHand")][0]
    assert rest[rig.names.index("Head")][1] > 0 > rest[rig.names.index("LeftFoot")][1]


def test_clavicles_reach_the_shoulder_centre():
    rig = build_rig(KINECT_V1, synthetic_take(KINECT_V1)[0])
    np.testing.assert_array_equal(rig.offsets[rig.names.index("LeftShoulder")],
                                  rig.offsets[rig.names.index("Neck")])


@pytest.mark.parametrize("joint_set, profile", COMBOS, ids=lambda x: getattr(x, "name", x))
def test_lengths_are_median_bone_lengths(joint_set, profile):
    p, lengths = synthetic_take(joint_set)
    # Unobserved samples with absurd bones must not count.
    valid = np.ones(p.shape[:2], bool)
    valid[:15, :] = False
    p[:15] *= 7.0
    rig = build_rig(joint_set, p, profile=profile, valid=valid)
    for j in range(1, len(rig)):
        a, b = rig.source[rig.parents[j]], rig.source[j]
        expected = 0.0 if a == b else 100.0 * np.linalg.norm(p[-1, b] - p[-1, a])
        assert bone_lengths(rig)[j] == pytest.approx(expected, rel=1e-9, abs=1e-9), rig.names[j]
    for j in np.flatnonzero(np.isfinite(rig.end_sites[:, 0])):
        if rig.end_source[j] >= 0:
            expected = 100.0 * lengths[rig.end_source[j]]
        else:
            expected = END_SITE_FRACTION * bone_lengths(rig)[j]
        assert np.linalg.norm(rig.end_sites[j]) == pytest.approx(expected, rel=1e-9)


def test_median_is_robust_and_falls_back_to_all_frames():
    p, lengths = synthetic_take(KINECT_V1, frames=21)
    knee, ankle = KINECT_V1.index("KneeLeft"), KINECT_V1.index("AnkleLeft")
    p[:5, ankle] = p[:5, knee] + [0.0, -3.0, 0.0]  # 5 of 21 frames with a wild shin
    rig = build_rig(KINECT_V1, p)
    assert bone_lengths(rig)[rig.names.index("LeftFoot")] == pytest.approx(100 * lengths[ankle])
    valid = np.ones(p.shape[:2], bool)
    valid[:, ankle] = False  # never observed: every frame counts
    rig = build_rig(KINECT_V1, p, valid=valid)
    assert bone_lengths(rig)[rig.names.index("LeftFoot")] == pytest.approx(100 * lengths[ankle])


def test_kinect_rest_pose_from_reference_frame():
    p, _ = synthetic_take(KINECT_V2)
    valid = np.ones(p.shape[:2], bool)
    valid[:3, 5] = False  # the first complete frame is frame 3
    rig = build_rig(KINECT_V2, p, profile="kinect", valid=valid)
    ref = camera_to_bvh(p[3])
    for j in range(1, len(rig)):
        a, b = rig.source[rig.parents[j]], rig.source[j]
        if a != b:
            bone = ref[b] - ref[a]
            np.testing.assert_allclose(rig.offsets[j] / np.linalg.norm(rig.offsets[j]),
                                       bone / np.linalg.norm(bone), atol=1e-12)


@pytest.mark.parametrize("profile", PROFILES)
def test_units(profile):
    p, _ = synthetic_take(NITE2)
    cm = build_rig(NITE2, p, profile=profile)
    m = build_rig(NITE2, p, profile=profile, units="m")
    assert m.units == "m" and m.scale == 1.0 and cm.scale == 100.0
    np.testing.assert_allclose(cm.offsets, 100 * m.offsets, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(cm.end_sites, 100 * m.end_sites, rtol=1e-12, atol=1e-12)


def test_rotation_order_and_bad_arguments():
    p, _ = synthetic_take(KINECT_V1)
    assert build_rig(KINECT_V1, p, rotation_order="yzx").rotation_order == "YZX"
    with pytest.raises(ConvertError, match="rotation order"):
        build_rig(KINECT_V1, p, rotation_order="ZZY")
    with pytest.raises(ConvertError, match="units"):
        build_rig(KINECT_V1, p, units="mm")
    with pytest.raises(ConvertError, match="profile"):
        build_rig(KINECT_V1, p, profile="maya")
    with pytest.raises(ConvertError, match=r"\(frames, 20, 3\)"):
        build_rig(KINECT_V1, p[:, :15])
    bad = p.copy()
    bad[3, 4, 1] = np.nan
    with pytest.raises(ConvertError, match="finite"):
        build_rig(KINECT_V1, bad)
    with pytest.raises(ConvertError, match="without frames"):
        build_rig(KINECT_V1, p[:0])


def custom_set() -> JointSet:
    return JointSet.custom("tripod", ["Base", "Mast", "LeftLeg", "RightLeg", "Top", "Flag"],
                           [-1, 0, 0, 0, 1, 1])


def test_custom_set_kinect_profile():
    js = custom_set()
    p, _ = synthetic_take(js)
    rig = build_rig(js, p, profile="kinect")
    check_structure(rig)
    assert rig.names == ("Base", "Base_Mast", "Mast", "Mast_Top", "Top", "Mast_Flag", "Flag",
                         "Base_LeftLeg", "LeftLeg", "Base_RightLeg", "RightLeg")
    with pytest.raises(ConvertError, match="motionbuilder.*kinect"):
        build_rig(js, p)
    source, end_source = source_mapping(rig.names, js)
    assert np.array_equal(source, rig.source) and np.array_equal(end_source, rig.end_source)


@pytest.mark.parametrize("joint_set, profile", COMBOS, ids=lambda x: getattr(x, "name", x))
def test_inverse_mapping(joint_set, profile):
    rig = build_rig(joint_set, synthetic_take(joint_set)[0], profile=profile)
    source, end_source = source_mapping(list(rig.names), joint_set)
    assert np.array_equal(source, rig.source) and np.array_equal(end_source, rig.end_source)
    assert guess_joint_set(rig.names) is joint_set
    assert identify_rig(rig.names) == (joint_set, profile)


def test_inverse_mapping_rejects_foreign_names():
    with pytest.raises(ConvertError, match="not a dancecap skeleton"):
        guess_joint_set(["Hips", "Chest", "Neck"])
    rig = build_rig(KINECT_V1, synthetic_take(KINECT_V1)[0])
    with pytest.raises(ConvertError, match="kinect_v2"):
        source_mapping(rig.names, KINECT_V2)


def complete_frames(motion):
    p = motion.positions_m[:, 0].astype(np.float64)
    return p[np.isfinite(p).all(axis=(1, 2))]


@pytest.mark.parametrize("file, joint_set", [("msrc-12/P1_1_1_p06.csv", KINECT_V1),
                                             ("keraal/G3-Kinect-CTK-P1T1-Unknown-C-0.txt", KINECT_V2)])
@pytest.mark.parametrize("profile", PROFILES)
def test_real_takes(data_dir, file, joint_set, profile):
    p = complete_frames(read_dataset(data_dir / file))
    assert len(p) > 20
    rig = build_rig(joint_set, p, profile=profile)
    check_structure(rig)
    for j in range(1, len(rig)):
        a, b = rig.source[rig.parents[j]], rig.source[j]
        median = 100 * np.median(np.linalg.norm(p[:, b] - p[:, a], axis=1))
        assert bone_lengths(rig)[j] == pytest.approx(median, rel=1e-9, abs=1e-9)
    # Plausible human proportions: thigh 25-60 cm, upper arm 15-45 cm.
    thigh = rig.names[rig.joint_of_source[joint_set.index("KneeLeft")]]
    upper_arm = rig.names[rig.joint_of_source[joint_set.index("ElbowLeft")]]
    assert 25 < bone_lengths(rig)[rig.names.index(thigh)] < 60
    assert 15 < bone_lengths(rig)[rig.names.index(upper_arm)] < 45
    if profile == "kinect":
        # Rest pose from the take: the head is above the hips, facing +Z means
        # the dancer's left (sensor's right) is +X.
        rest = rig.rest_positions
        head = rig.joint_of_source[joint_set.index("Head")]
        left = rig.joint_of_source[joint_set.index("ShoulderLeft")]
        right = rig.joint_of_source[joint_set.index("ShoulderRight")]
        assert rest[head][1] > rest[0][1] and rest[left][0] > rest[right][0]


@pytest.mark.parametrize("units", ["cm", "m"])
def test_bvh_to_camera_inverts_camera_to_bvh(units):
    p_m = np.random.default_rng(3).normal(size=(7, 5, 3))
    p_bvh = camera_to_bvh(p_m, units)
    np.testing.assert_allclose(p_bvh[..., 1], p_m[..., 1] * (100.0 if units == "cm" else 1.0))
    np.testing.assert_allclose(np.sign(p_bvh[..., [0, 2]]), -np.sign(p_m[..., [0, 2]]))
    np.testing.assert_allclose(bvh_to_camera(p_bvh, units), p_m, atol=1e-12)


def test_units_are_checked_and_matched_in_one_place():
    assert check_units("cm") == "cm"
    with pytest.raises(ConvertError, match=r"unknown units 'ft' \(choose from cm, m\)"):
        check_units("ft")
    with pytest.raises(ConvertError, match="unknown units"):
        build_rig(KINECT_V1, np.ones((1, 20, 3)), units="mm")
    assert units_for_ratio(97.0) == "cm" and units_for_ratio(1.3) == "m"
    assert units_for_ratio(0.9, {"in": 39.37, "m": 1.0, "cm": 100.0}) == "m"
    assert units_for_ratio(30.0, {"in": 39.37, "m": 1.0, "cm": 100.0}) == "in"

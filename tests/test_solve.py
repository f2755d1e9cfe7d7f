"""The exact solver: synthetic skeletons, the no-flip property, the real recordings.

``python tests/test_solve.py`` prints the measured figures for every real
recording, profile and method (bone direction error through the written BVH
file, flips, Euler jumps).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from convert.bvh import format_bvh, forward_kinematics, parse_bvh
from convert.check import flips_at_joint
from convert.rig import Rig
from convert.rotations import quat_to_matrix
from convert.skeleton import JointSet
from convert.solve import Pose, solve_exact

# A small skeleton: pelvis with two legs and a spine to a chest with two arms.
TOY = JointSet.custom("toy", (
    "Pelvis", "Chest", "Head", "LeftShoulder", "LeftElbow", "LeftWrist",
    "RightShoulder", "RightElbow", "RightWrist", "LeftHip", "LeftKnee", "LeftAnkle",
    "RightHip", "RightKnee", "RightAnkle"), [-1, 0, 1, 1, 3, 4, 1, 6, 7, 0, 9, 10, 0, 12, 13])
TOY_REST = np.array([  # BVH space, cm, a T-pose facing +Z
    [0, 0, 0], [0, 40, 0], [0, 60, 0], [18, 35, 0], [45, 35, 0], [70, 35, 0],
    [-18, 35, 0], [-45, 35, 0], [-70, 35, 0], [9, -5, 0], [9, -45, 0], [9, -85, 0],
    [-9, -5, 0], [-9, -45, 0], [-9, -85, 0]], dtype=float)


def toy_rig(rest=TOY_REST, *, end_source_wrists=False) -> Rig:
    """The toy set as a rig with a branch joint per bone of every fork."""
    names, parents, source, offsets = [], [], [], []

    def add(name, parent, src, offset):
        names.append(name)
        parents.append(parent)
        source.append(src)
        offsets.append(offset)
        return len(names) - 1

    def visit(j, parent):
        offset = np.zeros(3) if parent < 0 else rest[j] - rest[source[parent]]
        me = add(TOY.names[j], parent, j, offset)
        children = TOY.children(j)
        for c in children:
            under = add(f"{TOY.names[j]}_{TOY.names[c]}", me, j, np.zeros(3)) if len(children) > 1 else me
            visit(int(c), under)

    visit(0, -1)
    n = len(names)
    end_sites = np.full((n, 3), np.nan)
    end_source = np.full(n, -1)
    for j in range(n):
        if j not in parents:
            end_sites[j] = [0.0, 8.0, 0.0]
    return Rig(joint_set=TOY, profile="kinect", names=tuple(names), parents=np.array(parents),
               offsets=np.array(offsets), end_sites=end_sites, source=np.array(source),
               end_source=end_source)


def forward(rig: Rig, root_position: np.ndarray, R_local: np.ndarray):
    """BVH forward kinematics: (positions (F, N, 3), world rotations (F, N, 3, 3))."""
    frames, n = R_local.shape[:2]
    pos = np.empty((frames, n, 3))
    rot = np.empty((frames, n, 3, 3))
    for j in range(n):
        parent = rig.parents[j]
        if parent < 0:
            pos[:, j], rot[:, j] = root_position, R_local[:, j]
        else:
            pos[:, j] = pos[:, parent] + rot[:, parent] @ rig.offsets[j]
            rot[:, j] = rot[:, parent] @ R_local[:, j]
    return pos, rot


def sources_of(rig: Rig, pos: np.ndarray) -> np.ndarray:
    p = np.empty((len(pos), len(rig.joint_set), 3))
    for j in range(len(rig)):
        p[:, rig.source[j]] = pos[:, j]
    return p


def _angles(a, b):
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, axis=-1)))


def direction_errors(rig: Rig, p_bvh: np.ndarray, pose: Pose, valid=None, *, through_file=True):
    """(samples,) degrees between every BVH bone (and sourced End Site) and the input bone.

    With ``through_file`` the pose is written with format_bvh, parsed back
    and its forward kinematics measured: what a BVH client sees.
    """
    if through_file:
        bvh = parse_bvh(format_bvh(rig, pose.root_position, pose.euler_deg(rig.rotation_order), 1 / 30))
        pos, ends = forward_kinematics(bvh)
    else:
        pos, rot = forward(rig, pose.root_position, quat_to_matrix(pose.local_rotations))
        ends = pos + np.einsum("fnij,nj->fni", rot, np.nan_to_num(rig.end_sites))
    valid = np.ones(p_bvh.shape[:2], bool) if valid is None else valid
    errors = []
    for j in range(1, len(rig)):
        parent, a, b = rig.parents[j], rig.source[rig.parents[j]], rig.source[j]
        if a != b and np.any(rig.offsets[j]):
            ok = valid[:, a] & valid[:, b]
            errors.append(_angles((p_bvh[:, b] - p_bvh[:, a])[ok], (pos[:, j] - pos[:, parent])[ok]))
    for j in np.flatnonzero(rig.end_source >= 0):
        a, b = rig.source[j], rig.end_source[j]
        ok = valid[:, a] & valid[:, b]
        errors.append(_angles((p_bvh[:, b] - p_bvh[:, a])[ok], (ends[:, j] - pos[:, j])[ok]))
    return np.concatenate(errors)


def flips(rig: Rig, p_bvh: np.ndarray, pose: Pose, valid=None) -> int:
    """Flips by convert.check's definition, over all joints of the rig."""
    valid = np.ones(p_bvh.shape[:2], bool) if valid is None else valid
    return sum(flips_at_joint(pose.local_rotations[:, j], int(rig.source[j]), p_bvh, valid,
                              rig.joint_set.parents)
               for j in range(len(rig)))


# ------------------------------------------------------------------ synthetic

def test_exact_recovers_random_poses_of_a_hand_built_rig():
    rig = toy_rig()
    rng = np.random.default_rng(11)
    frames = 300
    R_local = Rotation.random(frames * len(rig), random_state=12).as_matrix().reshape(frames, -1, 3, 3)
    pos, _ = forward(rig, rng.normal(0, 50, (frames, 3)), R_local)
    p = sources_of(rig, pos)
    pose = solve_exact(rig, p)
    assert pose.local_rotations.shape == (frames, len(rig), 4)
    np.testing.assert_allclose(pose.root_position, p[:, 0])
    assert direction_errors(rig, p, pose, through_file=False).max() < 1e-6
    # Through the written file the 6-decimal Euler angles limit the precision.
    assert direction_errors(rig, p, pose).max() < 1e-4


def test_exact_reproduces_the_rest_pose_with_identity_rotations():
    rig = toy_rig()
    p = np.repeat(TOY_REST[None], 3, axis=0)
    pose = solve_exact(rig, p)
    np.testing.assert_allclose(np.abs(pose.local_rotations[..., 3]), 1.0, atol=1e-9)


def test_exact_with_a_sourced_end_site():
    # A chain whose last source joint (the wrist) is the End Site of the elbow.
    js = JointSet.custom("chain", ("Pelvis", "Chest", "LeftShoulder", "LeftElbow", "LeftWrist"),
                         [-1, 0, 1, 2, 3])
    rest = TOY_REST[[0, 1, 3, 4, 5]]
    rig = Rig(joint_set=js, profile="kinect", names=js.names[:4], parents=np.array([-1, 0, 1, 2]),
              offsets=np.concatenate([[[0.0, 0, 0]], np.diff(rest[:4], axis=0)]),
              end_sites=np.array([[np.nan] * 3] * 3 + [rest[4] - rest[3]]),
              source=np.arange(4), end_source=np.array([-1, -1, -1, 4]))
    rng = np.random.default_rng(13)
    p = np.repeat(rest[None], 50, axis=0) + rng.normal(0, 5, (50, 5, 3))
    pose = solve_exact(rig, p)
    assert direction_errors(rig, p, pose, through_file=False).max() < 1e-6


def test_no_flips_when_a_limb_bends_through_straight_repeatedly():
    rig = toy_rig()
    frames = 2000
    t = np.linspace(0, 40 * np.pi, frames)
    rng = np.random.default_rng(14)
    R_local = np.broadcast_to(np.eye(3), (frames, len(rig), 3, 3)).copy()
    names = rig.names
    # The left elbow and knee swing from -40 to +40 degrees about their hinge
    # (through straight, 20 times), the shoulder lifts and turns slowly.
    bend = np.radians(40) * np.sin(t)
    R_local[:, names.index("LeftElbow")] = Rotation.from_rotvec(bend[:, None] * [0, 1.0, 0]).as_matrix()
    R_local[:, names.index("LeftKnee")] = Rotation.from_rotvec(bend[:, None] * [1.0, 0, 0]).as_matrix()
    R_local[:, names.index("LeftShoulder")] = Rotation.from_rotvec(
        np.stack([0.5 * np.sin(t / 7), 0.3 * np.cos(t / 5), 0.6 * np.sin(t / 3)], axis=-1)).as_matrix()
    pos, _ = forward(rig, np.zeros((frames, 3)), R_local)
    p = sources_of(rig, pos) + rng.normal(0, 0.5, (frames, len(TOY), 3))  # 5 mm noise
    pose = solve_exact(rig, p)
    assert flips(rig, p, pose) == 0
    assert direction_errors(rig, p, pose, through_file=False).max() < 1e-6
    E = pose.euler_deg(rig.rotation_order)
    assert np.abs(np.diff(E, axis=0)).max() <= 180


def test_threads_give_the_same_pose_as_one(monkeypatch):
    # Long enough for the threaded paths (subtrees, the fork's SVD, Euler per joint).
    from convert import parallel

    rig = toy_rig()
    frames = 2 * parallel.MIN_FRAMES
    R_local = Rotation.random(frames * len(rig), random_state=15).as_matrix().reshape(frames, -1, 3, 3)
    pos, _ = forward(rig, np.zeros((frames, 3)), R_local)
    p = sources_of(rig, pos)
    monkeypatch.setattr(parallel.os, "cpu_count", lambda: 2)
    threaded = solve_exact(rig, p)
    E_threaded = threaded.euler_deg(rig.rotation_order)
    monkeypatch.setattr(parallel.os, "cpu_count", lambda: 1)
    single = solve_exact(rig, p)
    np.testing.assert_array_equal(threaded.local_rotations, single.local_rotations)
    np.testing.assert_array_equal(E_threaded, single.euler_deg(rig.rotation_order))
    assert direction_errors(rig, p, threaded, through_file=False).max() < 1e-6


def test_the_twist_drift_filter_is_a_gaussian_of_the_stated_width():
    from convert.solve import _smooth

    sigma = 45.0
    impulse = np.zeros(2001)
    impulse[1000] = 1.0
    response = _smooth(impulse, sigma)
    x = np.arange(2001) - 1000
    assert response.sum() == pytest.approx(1.0)
    assert np.sqrt(np.sum(response * x * x)) == pytest.approx(sigma, rel=0.02)
    assert response.min() > -1e-12 and response.argmax() == 1000  # (running sums round)
    gaussian = np.exp(-0.5 * (x / sigma) ** 2) / (sigma * np.sqrt(2 * np.pi))
    assert np.abs(response - gaussian).max() < 0.1 * gaussian.max()


def test_exact_rejects_bad_input():
    from convert.errors import ConvertError

    rig = toy_rig()
    with pytest.raises(ConvertError, match="positions must be"):
        solve_exact(rig, np.zeros((4, 3, 3)))
    bad = np.repeat(TOY_REST[None], 2, axis=0)
    bad[1, 3] = np.nan
    with pytest.raises(ConvertError, match="finite"):
        solve_exact(rig, bad)


# ------------------------------------------------------------------ real data

DATASETS = ("msrc-12", "utkinect-action3d", "msr-action3d", "precog-2016", "keraal",
            "labanotation-kinect2")
PROFILES = ("motionbuilder", "kinect")


def recordings(data_dir: Path, dataset: str) -> list[Path]:
    """The Kinect recordings of a dataset folder (not its READMEs, labels, Vicon takes)."""
    skip = ("README.md", "joints.csv", "actionLabel.txt", "files_used_in_cvpr12_paper.txt")
    return [f for f in sorted((data_dir / dataset).iterdir())
            if f.is_file() and f.name not in skip and "Vicon" not in f.name]


def solve_recording(path: Path, profile: str, method):
    """(rig, p_bvh, pose, measured) for one recording; measured (frames, S) marks
    observed samples in frames where every joint was observed; None if unusable."""
    from convert.errors import DancecapError
    from convert.profiles import build_rig
    from convert.rig import camera_to_bvh
    from convert.timing import resample_body
    from kinect.datasets import read_dataset

    motion = read_dataset(path)
    try:
        sampled = resample_body(motion, 0, fps=motion.fps_nominal)
    except DancecapError:
        return None
    rig = build_rig(motion.joint_set, sampled.positions_m, profile=profile, valid=sampled.valid)
    p = camera_to_bvh(sampled.positions_m, rig.units)
    pose = method(rig, p, orientations=sampled.orientations_abs)
    measured = sampled.valid & sampled.valid.all(axis=1)[:, None]
    return rig, p, pose, measured


@pytest.mark.parametrize("profile", PROFILES)
@pytest.mark.parametrize("dataset", DATASETS)
def test_exact_on_real_recordings(data_dir, dataset, profile):
    errors = []
    for path in recordings(data_dir, dataset):
        solved = solve_recording(path, profile, solve_exact)
        if solved is None:
            continue
        rig, p, pose, measured = solved
        errors.append(direction_errors(rig, p, pose, measured))
        E = pose.euler_deg(rig.rotation_order)
        assert np.abs(np.diff(E, axis=0)).max() <= 180, path.name
    errors = np.concatenate(errors)
    assert errors.mean() <= 0.1 and np.percentile(errors, 99) <= 0.5


@pytest.mark.parametrize("profile", PROFILES)
def test_exact_has_no_flips_on_real_recordings(data_dir, profile):
    total = 0
    for dataset in DATASETS:
        for path in recordings(data_dir, dataset):
            solved = solve_recording(path, profile, solve_exact)
            if solved is not None:
                total += flips(solved[0], solved[1], solved[2], solved[3])
    assert total == 0


def report(data_dir: Path) -> None:
    """Print the figures per dataset, profile and method."""
    from convert.paper import solve_paper

    print(f"{'dataset':22s} {'profile':13s} {'method':6s} {'frames':>7s} {'mean':>8s} {'p99':>8s} "
          f"{'max':>8s} {'flips':>5s} {'jumps':>5s}")
    for dataset in DATASETS:
        for profile in PROFILES:
            for name, method in (("exact", solve_exact), ("paper", solve_paper)):
                errors, n_flips, jumps, frames = [], 0, 0, 0
                for path in recordings(data_dir, dataset):
                    solved = solve_recording(path, profile, method)
                    if solved is None:
                        continue
                    rig, p, pose, measured = solved
                    errors.append(direction_errors(rig, p, pose, measured))
                    n_flips += flips(rig, p, pose, measured)
                    E = pose.euler_deg(rig.rotation_order)
                    jumps += int(np.count_nonzero(np.abs(np.diff(E, axis=0)) > 180))
                    frames += int(measured.any(axis=1).sum())
                e = np.concatenate(errors)
                print(f"{dataset:22s} {profile:13s} {name:6s} {frames:7d} {e.mean():8.4f} "
                      f"{np.percentile(e, 99):8.4f} {e.max():8.4f} {n_flips:5d} {jumps:5d}")


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from conftest import SHARED_DATA

    report(SHARED_DATA)


def test_dancecap_own_bvh_converts_again_without_a_floating_point_warning(tmp_path):
    # Its hips hold left and right at one place: a fork with no left/right line, which once
    # divided zero by zero (hidden from users only by the CLI's warning filter).
    import warnings

    from convert.pipeline import convert_to_bvh_files
    from kinect.recordings import open_recording
    from resources import DEMO_TAKE

    demo = open_recording(DEMO_TAKE)
    first = convert_to_bvh_files(demo, tmp_path, name="own", clean=False)[0]
    own = open_recording(first.path)
    with warnings.catch_warnings(), np.errstate(all="raise"):
        warnings.simplefilter("error", RuntimeWarning)
        again = convert_to_bvh_files(own, tmp_path / "again", name="again", profile="kinect",
                                     clean=False)
    assert again[0].frames == first.frames

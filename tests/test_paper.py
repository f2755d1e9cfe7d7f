"""The paper's method: its formulas, and its (larger) errors on the real recordings."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from convert.paper import paper_euler, paper_matrix, solve_paper
from convert.rig import CAMERA_TO_BVH
from convert.rotations import quat_to_matrix
from convert.solve import solve_exact
from test_solve import (DATASETS, PROFILES, TOY_REST, direction_errors, recordings, solve_recording,
                        toy_rig)

D = CAMERA_TO_BVH


def test_paper_angles_are_intrinsic_zyx():
    Q = Rotation.random(300, random_state=21).as_quat()
    a, b, g = paper_euler(Q)
    # Rz(g) Ry(b) Rx(a) is scipy's intrinsic "ZYX" with angles (g, b, a).
    zyx = Rotation.from_quat(Q).as_euler("ZYX")
    np.testing.assert_allclose(np.stack([g, b, a], axis=-1), zyx, atol=1e-9)
    np.testing.assert_allclose(paper_matrix(a, b, g), quat_to_matrix(Q), atol=1e-12)


def test_small_rotations_give_the_rotation_vector():
    # For small angles a, b, g are the rotation's components about X, Y and Z.
    rotvec = np.array([[0.01, 0.0, 0.0], [0.0, -0.02, 0.0], [0.0, 0.0, 0.015]])
    a, b, g = paper_euler(Rotation.from_rotvec(rotvec).as_quat())
    np.testing.assert_allclose(np.stack([a, b, g], axis=-1), rotvec, atol=1e-12)


def test_written_triple_is_the_camera_to_bvh_conjugation():
    Q = Rotation.random(50, random_state=22).as_quat()
    a, b, g = paper_euler(Q)
    np.testing.assert_allclose(paper_matrix(-a, b, -g), D @ quat_to_matrix(Q) @ D, atol=1e-12)
    # The solver's closed-form quaternion of that triple is the same rotation.
    from convert.paper import _written

    np.testing.assert_allclose(quat_to_matrix(_written(a, b, g).T), paper_matrix(-a, b, -g), atol=1e-12)


def test_root_rotation_comes_from_the_orientation_when_given():
    rig = toy_rig()
    frames = 20
    p = np.repeat(TOY_REST[None], frames, axis=0)
    R_cam = Rotation.random(frames, random_state=24)
    orientations = np.full((frames, len(rig.joint_set), 4), np.nan)
    orientations[:, 0] = R_cam.as_quat()
    orientations[:5, 0] = np.nan  # no orientation: from the hips and the spine
    pose = solve_paper(rig, p, orientations=orientations)
    R_root = quat_to_matrix(pose.local_rotations[:, 0])
    np.testing.assert_allclose(R_root[5:], D @ R_cam.as_matrix()[5:] @ D, atol=1e-9)
    np.testing.assert_allclose(R_root[:5], np.broadcast_to(np.eye(3), (5, 3, 3)), atol=1e-9)


def test_paper_rest_pose_and_turn_about_the_vertical():
    rig = toy_rig()
    rest = solve_paper(rig, TOY_REST[None])
    np.testing.assert_allclose(np.abs(rest.local_rotations[..., 3]), 1.0, atol=1e-9)
    # Turning the whole body about Y: the root (from the hips and the spine)
    # follows exactly; the joints below use only their parent's own b, so
    # (the paper's approximation) the turn is not carried further down.
    angle = np.linspace(0, 3, 30)
    turn = Rotation.from_rotvec(angle[:, None] * [0, 1.0, 0])
    pose = solve_paper(rig, np.einsum("fij,sj->fsi", turn.as_matrix(), TOY_REST))
    root = Rotation.from_quat(pose.local_rotations[:, 0])
    np.testing.assert_allclose((root.inv() * turn).magnitude(), 0, atol=1e-9)


@pytest.mark.parametrize("profile", PROFILES)
@pytest.mark.parametrize("dataset", DATASETS)
def test_paper_on_real_recordings_is_finite_and_worse_than_exact(data_dir, dataset, profile):
    paper, exact = [], []
    for path in recordings(data_dir, dataset):
        solved = solve_recording(path, profile, solve_paper)
        if solved is None:
            continue
        rig, p, pose, measured = solved
        assert np.isfinite(pose.local_rotations).all()
        assert np.isfinite(pose.euler_deg(rig.rotation_order)).all()
        paper.append(direction_errors(rig, p, pose, measured))
        exact.append(direction_errors(rig, p, solve_exact(rig, p), measured))
    paper, exact = np.concatenate(paper), np.concatenate(exact)
    print(f"{dataset} {profile}: paper mean {paper.mean():.2f} p99 {np.percentile(paper, 99):.2f} "
          f"max {paper.max():.2f} degrees; exact mean {exact.mean():.5f}")
    assert np.isfinite(paper).all()
    assert exact.mean() < paper.mean()

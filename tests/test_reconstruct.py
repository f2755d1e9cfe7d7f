"""The pose a BVH reproduces, read back (BvhReconstruction) and solved live (LiveSolver).

The real MSRC-12 recording is converted with the pipeline, so these pin what
the preview pane shows: the written file's forward kinematics beside the
raw joints.
"""

from __future__ import annotations

import numpy as np
import pytest

from convert.check import angles_deg
from convert.bvh import format_bvh, parse_bvh, read_bvh
from convert.errors import ConvertError
from convert.motion import NOT_TRACKED
from convert.pipeline import convert_to_bvh_files
from convert.profiles import build_rig
from convert.reconstruct import BvhReconstruction, LiveSolver, joint_errors_m
from convert.rig import camera_to_bvh
from convert.solve import solve_exact
from convert.timing import resample_body
from kinect.datasets import read_dataset

RECORDING = "msrc-12/P1_1_1_p06.csv"


@pytest.fixture(scope="module")
def motion(data_dir):
    return read_dataset(data_dir / RECORDING)


@pytest.mark.parametrize("profile, units", [("motionbuilder", "cm"), ("kinect", "m")])
def test_reconstruction_matches_the_raw_joints(motion, tmp_path, profile, units):
    [converted] = convert_to_bvh_files(motion, tmp_path, name="p06", profile=profile, units=units,
                                         clean=False)
    bvh = read_bvh(converted.path)
    rec = BvhReconstruction.from_bvh(bvh, motion.joint_set)
    assert rec.units == units
    assert rec.fps == 30.0
    assert rec.positions_m.shape == (bvh.n_frames, len(motion.joint_set), 3)
    # Every source joint is reached (HandLeft/HandRight by End Sites in motionbuilder).
    assert np.isfinite(rec.positions_m).all()

    grid = resample_body(motion, 0, fps=rec.fps)
    assert rec.n_frames == grid.n_frames
    np.testing.assert_allclose(rec.times_s, grid.times_s - motion.times_s[0], atol=1e-9)
    valid = grid.valid

    bones = motion.joint_set.bones
    seen = valid[:, bones[:, 0]] & valid[:, bones[:, 1]]
    angle = angles_deg(rec.positions_m[:, bones[:, 1]] - rec.positions_m[:, bones[:, 0]],
                        grid.positions_m[:, bones[:, 1]] - grid.positions_m[:, bones[:, 0]])
    assert np.max(angle[seen]) < 0.01, "bone directions are exact"

    error = joint_errors_m(grid.positions_m, rec.positions_m)[valid]
    print(f"{profile}/{units}: position error mean {1000 * error.mean():.1f} mm, "
          f"p99 {1000 * np.percentile(error, 99):.1f} mm")
    assert error.mean() < 0.03, "bone lengths are medians: small position error"

    # Times line up: frame k belongs to grid time k, not to its neighbours.
    def mean_error(shift: int) -> float:
        a = rec.positions_m[max(shift, 0):rec.n_frames + min(shift, 0)]
        b = grid.positions_m[max(-shift, 0):grid.n_frames + min(-shift, 0)]
        return float(np.mean(np.linalg.norm(a - b, axis=-1)))
    assert mean_error(0) < mean_error(1) and mean_error(0) < mean_error(-1)

    # Units given, or detected against the recording, agree with the detection.
    against = BvhReconstruction.from_bvh(bvh, motion.joint_set, reference_m=motion.positions_m[:, 0])
    assert against.units == units
    given = BvhReconstruction.from_bvh(bvh, motion.joint_set, units=units)
    np.testing.assert_array_equal(given.positions_m, rec.positions_m)


def test_frame_at_rounds_to_the_nearest_frame_and_clamps(motion, tmp_path):
    [converted] = convert_to_bvh_files(motion, tmp_path, name="p06")
    rec = BvhReconstruction.from_bvh(read_bvh(converted.path), motion.joint_set)
    assert rec.frame_at(0.0) == 0
    assert rec.frame_at(-5.0) == 0
    assert rec.frame_at(10 / 30 + 0.01) == 10
    assert rec.frame_at(10 / 30 + 0.02) == 11
    assert rec.frame_at(1e6) == rec.n_frames - 1


def test_a_bvh_of_another_skeleton_is_refused(data_dir, motion):
    bvh = read_bvh(data_dir / "cmu-bvh-subject131" / "131_01.bvh")
    with pytest.raises(ConvertError, match="not a dancecap rig"):
        BvhReconstruction.from_bvh(bvh, motion.joint_set)


def test_joint_errors_are_distances_nan_where_missing():
    raw = np.array([[[0.0, 0.0, 0.0], [1.0, 1.0, 1.0], [np.nan, np.nan, np.nan]]])
    rec = np.array([[0.0, 0.0, 3.0], [1.0, 1.0, 1.0], [0.0, 0.0, 0.0]])
    errors = joint_errors_m(raw, rec)
    assert errors.shape == (1, 3)
    np.testing.assert_array_equal(errors[0, :2], [3.0, 0.0])
    assert np.isnan(errors[0, 2])


def _valid(motion, body: int = 0) -> np.ndarray:
    return (motion.states[:, body] != NOT_TRACKED) & np.isfinite(motion.positions_m[:, body]).all(-1)


def test_live_solver_gives_the_exact_solve_of_each_frame(motion):
    valid = _valid(motion)
    solver = LiveSolver(motion.joint_set, warmup_frames=30)
    warm = np.flatnonzero(valid.all(axis=1))[:30]
    outputs = {}
    for i in range(warm[-1] + 200):
        out = solver.update(motion.positions_m[i, 0], valid[i])
        assert (out is None) == (i < warm[-1])
        if out is not None:
            outputs[i] = out
    # The rig is the one the pipeline would build from those frames.
    expected_rig = build_rig(motion.joint_set, motion.positions_m[warm, 0].astype(np.float64))
    np.testing.assert_allclose(solver.rig.offsets, expected_rig.offsets)

    rig = solver.rig
    errors = []
    for i in list(outputs)[::20]:
        if not valid[i].all():
            continue
        p = motion.positions_m[i:i + 1, 0].astype(np.float64)
        pose = solve_exact(rig, camera_to_bvh(p, rig.units))
        # What a BVH file of that solve holds, read back.
        text = format_bvh(rig, pose.root_position, pose.euler_deg(rig.rotation_order), 1 / 30)
        written = BvhReconstruction.from_bvh(parse_bvh(text), motion.joint_set, units=rig.units)
        np.testing.assert_allclose(outputs[i], written.positions_m[0], atol=1e-6)
        errors.append(joint_errors_m(p[0], outputs[i]))
    errors = np.concatenate(errors)
    print(f"live solve: position error mean {1000 * errors.mean():.1f} mm, max {1000 * errors.max():.1f} mm")
    assert errors.mean() < 0.03


def test_live_solver_holds_joints_that_drop_out(motion):
    valid = _valid(motion)
    solver = LiveSolver(motion.joint_set, warmup_frames=5)
    full = np.flatnonzero(valid.all(axis=1))
    for i in full[:5]:
        last = solver.update(motion.positions_m[i, 0], valid[i])
    assert last is not None and solver.ready
    missing = valid[full[5]].copy()
    missing[motion.joint_set.index("HandLeft")] = False
    p = motion.positions_m[full[5], 0].copy()
    p[motion.joint_set.index("HandLeft")] = np.nan
    out = solver.update(p, missing)
    assert np.isfinite(out).all()


def test_live_solver_works_each_frame_on_the_calling_thread(motion, monkeypatch):
    # A single frame is too little work for a pool: starting threads per frame would
    # cost more than the solve (its speed is measured by benchmarks/bench_solve.py).
    from convert import parallel

    def no_pool(*args, **kwargs):
        raise AssertionError("a thread pool was started for one frame")

    valid = _valid(motion)
    solver = LiveSolver(motion.joint_set, warmup_frames=5)
    monkeypatch.setattr(parallel, "ThreadPoolExecutor", no_pool)
    poses = [solver.update(motion.positions_m[i, 0], valid[i]) for i in range(motion.n_frames)[:300]]
    assert solver.ready and sum(pose is not None for pose in poses) > 200

"""The solver helpers of convert.rotations: swing, Kabsch, frames, continuous Euler."""

import warnings

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from convert.errors import ConvertError
from convert.rotations import (ROTATION_ORDERS, c_quat_apply, c_quat_multiply, c_quat_to_euler_deg,
                               c_quat_to_matrix, c_swing_quat, check_rotation_order,
                               frame_from_two_vectors, kabsch, quat_apply, quat_continuous,
                               quat_multiply, quat_to_euler_continuous, swing_quat)

ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")


def test_rotation_orders_are_the_six_orders_of_three_axes():
    assert sorted(ROTATION_ORDERS) == sorted(ORDERS) and len(set(ROTATION_ORDERS)) == 6


@pytest.mark.parametrize("given, expected", [("zxy", "ZXY"), ("YxZ", "YXZ"), ("XYZ", "XYZ")])
def test_check_rotation_order_uppercases(given, expected):
    assert check_rotation_order(given) == expected


@pytest.mark.parametrize("bad", ["XXY", "XY", "ZXYZ", "", "abc", 3])
def test_check_rotation_order_refuses_anything_else(bad):
    with pytest.raises(ConvertError, match=r"rotation order must be one of XYZ, XZY, YXZ, YZX, "
                                           r"ZXY, ZYX, not "):
        check_rotation_order(bad)


def _angle_deg(R1, R2):
    return np.degrees(Rotation.from_matrix(np.swapaxes(R1, -1, -2) @ R2).magnitude())


def test_swing_maps_direction_exactly_and_minimally():
    rng = np.random.default_rng(1)
    u, v = rng.normal(size=(2, 500, 3))
    R = Rotation.from_quat(swing_quat(u, v)).as_matrix()
    got = (R @ (u / np.linalg.norm(u, axis=-1, keepdims=True))[..., None])[..., 0]
    np.testing.assert_allclose(got, v / np.linalg.norm(v, axis=-1, keepdims=True), atol=1e-12)
    # Minimal: the rotation angle is the angle between the vectors.
    cos = np.sum(u * v, axis=-1) / np.linalg.norm(u, axis=-1) / np.linalg.norm(v, axis=-1)
    np.testing.assert_allclose(Rotation.from_matrix(R).magnitude(), np.arccos(cos), atol=1e-9)


def test_swing_of_opposite_and_zero_vectors():
    u = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    R = Rotation.from_quat(swing_quat(u, -u)).as_matrix()
    np.testing.assert_allclose(R[0] @ u[0], -u[0], atol=1e-12)
    np.testing.assert_allclose(R[1] @ u[1], -u[1], atol=1e-12)
    np.testing.assert_allclose(R[2], np.eye(3), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0)


def test_kabsch_exact_and_noisy():
    rng = np.random.default_rng(2)
    truth = Rotation.random(200, random_state=3)
    rest = rng.normal(size=(4, 3))
    observed = np.einsum("fij,kj->fki", truth.as_matrix(), rest)
    np.testing.assert_array_less(_angle_deg(kabsch(rest, observed), truth.as_matrix()), 1e-9)
    noisy = observed + rng.normal(0, 0.05, observed.shape)
    R = kabsch(rest, noisy)
    reference = np.stack([Rotation.align_vectors(noisy[f], rest)[0].as_matrix() for f in range(200)])
    np.testing.assert_array_less(_angle_deg(R, reference), 1e-6)


def test_kabsch_never_returns_a_reflection():
    # Observed points that are a mirror image of the rest ones: the best
    # orthogonal fit is a reflection; Kabsch must give the best rotation instead.
    rng = np.random.default_rng(8)
    rest = rng.normal(size=(5, 3)) * [3.0, 2.0, 1.0]
    mirrored = rest * [1.0, 1.0, -1.0]
    R = kabsch(rest, mirrored[None])[0]
    np.testing.assert_allclose(np.linalg.det(R), 1.0)
    best = Rotation.align_vectors(mirrored, rest)[0].as_matrix()
    assert _angle_deg(R, best) < 1e-6


def test_frame_from_two_vectors_is_orthonormal_with_first_axis_exact():
    rng = np.random.default_rng(4)
    a, b = rng.normal(size=(2, 100, 3))
    F = frame_from_two_vectors(a, b)
    np.testing.assert_allclose(F.swapaxes(-1, -2) @ F, np.broadcast_to(np.eye(3), F.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(F), 1.0)
    np.testing.assert_allclose(F[..., 0], a / np.linalg.norm(a, axis=-1, keepdims=True), atol=1e-12)
    assert np.all(np.sum(F[..., 1] * b, axis=-1) > 0)


def test_swing_from_one_direction_to_many():
    v = np.random.default_rng(5).normal(size=(50, 3))
    Q = swing_quat([0.0, -1.0, 0.0], v)
    np.testing.assert_allclose(quat_apply(Q, [0.0, -1.0, 0.0]), v / np.linalg.norm(v, axis=-1, keepdims=True),
                               atol=1e-12)


def test_quat_continuous_keeps_consecutive_dots_positive():
    Q = Rotation.from_rotvec(np.linspace(0, 3, 300)[:, None] * [0, 0, 1.0]).as_quat()
    signs = np.where(np.random.default_rng(6).random(300) < 0.5, -1.0, 1.0)
    C = quat_continuous(Q * signs[:, None])
    assert np.all(np.sum(C[1:] * C[:-1], axis=-1) >= 0)
    np.testing.assert_allclose(np.abs(np.sum(C * Q, axis=-1)), 1.0)


def _smooth_path(frames=400, seed=7):
    rng = np.random.default_rng(seed)
    rotvec = np.cumsum(rng.normal(0, 0.08, (frames, 2, 3)), axis=0)
    return Rotation.from_rotvec(rotvec.reshape(-1, 3)).as_quat().reshape(frames, 2, 4)


@pytest.mark.parametrize("order", ORDERS)
def test_continuous_euler_round_trip(order):
    Q = _smooth_path()
    E = quat_to_euler_continuous(Q, order)
    back = Rotation.from_euler(order, E.reshape(-1, 3), degrees=True)
    np.testing.assert_array_less((back.inv() * Rotation.from_quat(Q.reshape(-1, 4))).magnitude(), 1e-9)
    assert np.abs(np.diff(E, axis=0)).max() < 180


@pytest.mark.parametrize("order", ORDERS)
@pytest.mark.parametrize("middle", (90.0, -90.0))
def test_gimbal_lock_stays_exact_and_quiet(order, middle):
    # A path that passes through the locked middle angle.
    frames = 200
    E_in = np.stack([np.linspace(-30, 60, frames), middle + np.linspace(-20, 20, frames),
                     np.linspace(10, -50, frames)], axis=-1)
    Q = Rotation.from_euler(order, E_in, degrees=True).as_quat()[:, None]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        E = quat_to_euler_continuous(Q, order)
    assert np.isfinite(E).all()
    back = Rotation.from_euler(order, E[:, 0], degrees=True)
    np.testing.assert_array_less((back.inv() * Rotation.from_quat(Q[:, 0])).magnitude(), 1e-6)
    assert np.abs(np.diff(E, axis=0)).max() <= 180


def test_unwrap_removes_360_jumps():
    # Two full turns about Z: the Z channel climbs to 720 degrees without jumps.
    angle = np.linspace(0, 4 * np.pi, 500)
    Q = Rotation.from_rotvec(angle[:, None] * [0, 0, 1.0]).as_quat()[:, None]
    E = quat_to_euler_continuous(Q, "ZXY")
    np.testing.assert_allclose(E[:, 0, 0], np.degrees(angle), atol=1e-6)
    np.testing.assert_allclose(E[:, 0, 1:], 0, atol=1e-6)


@pytest.mark.parametrize("order", ORDERS)
def test_euler_triples_are_scipys(order):
    # Random rotations, rotations next to gimbal lock, and unnormalised quaternions.
    rotations = Rotation.random(2000, random_state=9)
    near = Rotation.from_euler(order, np.stack([np.linspace(-170, 170, 200),
                                                np.full(200, 89.9999), np.linspace(20, -20, 200)],
                                               axis=-1), degrees=True)
    locked = Rotation.from_euler(order, np.stack([np.linspace(-170, 170, 50), np.full(50, -90.0),
                                                  np.linspace(40, -40, 50)], axis=-1), degrees=True)
    Q = np.concatenate([rotations.as_quat(), near.as_quat(), locked.as_quat()])
    scale = np.random.default_rng(10).uniform(0.5, 2.0, (len(Q), 1))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        expected = Rotation.from_quat(Q).as_euler(order, degrees=True)
    E = c_quat_to_euler_deg(np.ascontiguousarray((Q * scale).T), order).T
    np.testing.assert_allclose((E - expected + 180) % 360 - 180, 0, atol=1e-6)


def test_component_first_kernels_match_scipy():
    rng = np.random.default_rng(12)
    A, B = Rotation.random(300, random_state=13), Rotation.random(300, random_state=14)
    v = rng.normal(size=(300, 3))
    np.testing.assert_allclose(np.abs(np.sum(c_quat_multiply(A.as_quat().T, B.as_quat().T).T
                                             * (A * B).as_quat(), axis=-1)), 1.0, atol=1e-12)
    np.testing.assert_allclose(c_quat_apply(A.as_quat().T, v.T).T, A.apply(v), atol=1e-12)
    np.testing.assert_allclose(np.moveaxis(c_quat_to_matrix(A.as_quat().T), -1, 0), A.as_matrix(),
                               atol=1e-12)
    # A constant as a (3, 1) column broadcasts over the frames.
    rest = np.array([0.0, -1.0, 0.0])
    Q = c_swing_quat(rest[:, None], v.T)
    np.testing.assert_allclose(c_quat_apply(Q, rest[:, None]).T, v / np.linalg.norm(v, axis=-1)[:, None],
                               atol=1e-12)
    # The components-last helpers are the same kernels.
    np.testing.assert_allclose(quat_multiply(A.as_quat(), B.as_quat()[0]), (A * B[0]).as_quat()
                               * np.sign(np.sum(quat_multiply(A.as_quat(), B.as_quat()[0])
                                                * (A * B[0]).as_quat(), axis=-1))[:, None], atol=1e-12)


def test_component_first_swing_of_opposite_and_zero_vectors():
    u = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 2.0]]).T
    Q = c_swing_quat(u, -u)
    R = np.moveaxis(c_quat_to_matrix(Q), -1, 0)
    for k in (0, 1, 3):
        np.testing.assert_allclose(R[k] @ u[:, k], -u[:, k], atol=1e-12)
    np.testing.assert_allclose(R[2], np.eye(3), atol=1e-12)
    np.testing.assert_allclose(np.sum(Q * Q, axis=0), 1.0)


@pytest.mark.parametrize("order", ORDERS + ("Z", "X", "YX", "ZY"))
def test_euler_to_matrix_is_scipys_from_euler(order):
    from convert.rotations import euler_to_matrix

    E = np.random.default_rng(16).uniform(-400, 400, (500, len(order)))
    np.testing.assert_allclose(euler_to_matrix(E, order),
                               Rotation.from_euler(order, E, degrees=True).as_matrix(), atol=1e-12)
    # Any leading shape, and a wrong number of angles is a clear error.
    assert euler_to_matrix(E.reshape(50, 10, -1), order).shape == (50, 10, 3, 3)
    with pytest.raises(ValueError, match="last axis"):
        euler_to_matrix(np.zeros((4, len(order) + 1)), order)

"""The paper's method, reproduced on purpose: the reference ``exact`` is measured against.

It is measured, never tuned.  Input and output as :func:`convert.solve.solve_exact`.

The paper, for a Kinect skeleton in camera space (the bone vectors are taken
there, so its formulas apply as printed, and every rotation R found there is
written as the Euler triple (-a, b, -g), which is the conjugation D R D by the
X/Z negation D = diag(-1, 1, -1): Rz(g) Ry(b) Rx(a) becomes Rz(-g) Ry(b) Rx(-a)):

- Root: from the root joint's absolute orientation quaternion (w, x, y, z)::

      a = atan2(2(wx + yz), 1 - 2(x^2 + y^2))
      b = asin(2(wy - zx))          (the paper prints -asin(2wy - 2zx); the sign is fixed)
      g = atan2(2(wz + xy), 1 - 2(y^2 + z^2))
      R = Rz(g) Ry(b) Rx(a)

  Where a frame has no valid orientation, the root rotation comes from the hip
  joints and the spine: the frame with the hip line (left minus right) exact
  and the spine fixing the rotation about it, against the same frame in the
  rest pose.
- Every other joint: its bone vector, rotated into the parent's frame using
  only the parent's b (a rotation about Y, the approximation of the paper:
  the parent's other angles and the grandparents are ignored), the minimal
  rotation (quaternion) from the rest direction of the bone (its rig offset
  direction; the paper's HipRight example has (0, -1, 0)) onto it, and the
  same Euler formulas.

Generalisation to a rig (documented choices): a joint with several bones uses
the first (depth-first; branch joints seen through), so a fork's other bones
follow it as the paper's skeleton has them; branch joints get the identity
and pass their parent's b on; a leaf without a sourced End Site gets the
identity.  The result is given as quaternions of R in BVH space, so the
writer's conversion reproduces the paper's rotation in any channel order.
"""

from __future__ import annotations

import numpy as np

from convert.rig import CAMERA_TO_BVH, Rig
from convert.rotations import (c_quat_continuous, c_swing_quat, frame_from_two_vectors,
                               matrix_to_quat, quat_to_matrix, quat_valid)
from convert.solve import Pose, check_input, mirrored_pair, rig_aims


def paper_euler(Q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The paper's angles (a, b, g) in radians, each (...,), from xyzw quaternions (..., 4)."""
    return _paper_angles(*np.moveaxis(np.asarray(Q, dtype=np.float64), -1, 0))


def _paper_angles(x, y, z, w) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`paper_euler` of the quaternion components (each (...,))."""
    a = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    b = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    g = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return a, b, g


def paper_matrix(a: np.ndarray, b: np.ndarray, g: np.ndarray) -> np.ndarray:
    """Rz(g) Ry(b) Rx(a), (..., 3, 3), written out as the paper composes it."""
    ca, sa, cb, sb, cg, sg = np.cos(a), np.sin(a), np.cos(b), np.sin(b), np.cos(g), np.sin(g)
    return np.stack([
        np.stack([cg * cb, cg * sb * sa - sg * ca, cg * sb * ca + sg * sa], axis=-1),
        np.stack([sg * cb, sg * sb * sa + cg * ca, sg * sb * ca - cg * sa], axis=-1),
        np.stack([-sb, cb * sa, cb * ca], axis=-1),
    ], axis=-2)


def _ry_transpose_apply(b: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Ry(b)^T v for angles (frames,) and component-first vectors (3, frames): into a frame turned by b about Y."""
    c, s = np.cos(b), np.sin(b)
    return np.stack([c * v[0] - s * v[2], v[1], s * v[0] + c * v[2]])


def _root_from_hips_and_spine(rig: Rig, p_cam: np.ndarray, aims) -> np.ndarray:
    """(frames, 3, 3) camera-space root rotation from the hip line and the spine (identity without them)."""
    root_aims = aims[0]
    pair = mirrored_pair(rig, root_aims)
    others = [] if pair is None else [a for a in root_aims if a not in pair]
    if pair is None or not others:
        return np.broadcast_to(np.eye(3), (len(p_cam), 3, 3))
    left, right, spine = pair[0], pair[1], others[0]
    D = CAMERA_TO_BVH
    rest = frame_from_two_vectors(D @ (left.rest - right.rest), D @ spine.rest)
    observed = frame_from_two_vectors(p_cam[:, left.target] - p_cam[:, right.target],
                                      p_cam[:, spine.target] - p_cam[:, rig.source[0]])
    return observed @ rest.T


def solve_paper(rig: Rig, p_bvh: np.ndarray, *, orientations: np.ndarray | None = None) -> Pose:
    """The paper's rotations (module docstring) for ``rig``.

    ``p_bvh`` (frames, S, 3) float64 source positions in BVH space and rig
    units, finite; ``orientations`` (frames, S, 4) xyzw camera-space absolute
    orientations, NaN where none: only the root joint's is used.
    """
    p = check_input(rig, p_bvh, orientations)
    frames, n = len(p), len(rig)
    D = CAMERA_TO_BVH
    # Components first (S, 3, frames), in camera space (units do not matter for directions).
    p_cam = np.moveaxis(p, 0, -1) * np.diag(D)[:, None]
    aims = rig_aims(rig)

    R_root = _root_from_hips_and_spine(rig, np.moveaxis(p_cam, -1, 0), aims)
    if orientations is not None:
        q_root = np.asarray(orientations, dtype=np.float64)[:, rig.source[0]]
        ok = quat_valid(q_root)
        if ok.any():
            R_root = np.array(R_root)
            R_root[ok] = quat_to_matrix(q_root[ok])
    b_of = np.zeros((n, frames))
    # Written rotations joint by joint, components first; the Pose sees them as (frames, n, 4).
    Qc = np.empty((n, 4, frames))
    a, b_of[0], g = paper_euler(matrix_to_quat(R_root))
    Qc[0] = c_quat_continuous(_written(a, b_of[0], g))
    for j in range(1, n):
        parent = rig.parents[j]
        if rig.is_branch[j] or not aims[j]:
            Qc[j] = np.array([0.0, 0.0, 0.0, 1.0])[:, None]
            b_of[j] = b_of[parent]
            continue
        aim = aims[j][0]
        bone = p_cam[aim.target] - p_cam[rig.source[j]]
        q = c_swing_quat((D @ aim.rest)[:, None], _ry_transpose_apply(b_of[parent], bone))
        a, b_of[j], g = _paper_angles(*q)
        Qc[j] = c_quat_continuous(_written(a, b_of[j], g))
    return Pose(p[:, rig.source[0]].copy(), Qc.transpose(2, 0, 1))


def _written(a: np.ndarray, b: np.ndarray, g: np.ndarray) -> np.ndarray:
    """(4, ...) the BVH rotation (xyzw) that the paper's triple (-a, b, -g) stands for: D R D.

    That is Rz(-g) Ry(b) Rx(-a), as the product of the three axis
    quaternions written out in half angles.
    """
    cx, sx = np.cos(-0.5 * a), np.sin(-0.5 * a)
    cy, sy = np.cos(0.5 * b), np.sin(0.5 * b)
    cz, sz = np.cos(-0.5 * g), np.sin(-0.5 * g)
    return np.stack([sx * cy * cz - cx * sy * sz,
                     cx * sy * cz + sx * cy * sz,
                     cx * cy * sz - sx * sy * cz,
                     cx * cy * cz + sx * sy * sz])

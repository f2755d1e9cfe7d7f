"""The one module that knows rotation conventions.

Glossary (names used across dancecap):

- ``p``   position, (..., 3), metres unless the name says otherwise.
- ``R``   rotation matrix, (..., 3, 3), acting on column vectors: ``v' = R @ v``.
- ``Q``   unit quaternion, (..., 4), component order **(x, y, z, w)**, scalar
          last, as ``scipy.spatial.transform.Rotation.from_quat`` expects.  Data
          stored scalar-first (KERAAL, Kinect v2 ``Vector4`` dumps written as w x
          y z) is converted with :func:`quat_wxyz_to_xyzw` when it is read.  A
          missing orientation is all-NaN.
- ``E``   Euler angles in degrees, (..., 3), only at the BVH edge (a BVH joint
          with fewer rotation channels has (..., 1) or (..., 2)).  The order
          string is a BVH channel order such as ``"ZXY"``: channel values (z, x,
          y) written in that order mean the *intrinsic* rotation
          ``Rotation.from_euler("ZXY", [z, x, y], degrees=True)`` (uppercase =
          intrinsic; lowercase would be a different rotation).
- *components first*: for whole-take work, the same quantities with the
          component axis leading, vectors (3, ...) and quaternions (4, ...),
          so that each component is one contiguous array (the ``c_*``
          kernels below; :func:`components_first` and
          :func:`components_last` switch views).

Spaces:

- Kinect camera space: X to the sensor's left, Y up, Z away from the sensor
  (right-handed).  All positions in :class:`convert.motion.Motion` use it.
- Z-up worlds (Vicon) are turned into it at the reader with :data:`R_ZUP_TO_YUP`.
"""

from __future__ import annotations

from itertools import permutations

import numpy as np
from scipy.spatial.transform import Rotation

from convert.errors import ConvertError
from convert.parallel import thread_map

# The BVH rotation channel orders dancecap writes: every order of three distinct axes.
ROTATION_ORDERS = tuple("".join(axes) for axes in permutations("XYZ"))

# Maps a Z-up right-handed frame (x, y, z) onto a Y-up right-handed one: (x, z, -y).
R_ZUP_TO_YUP = np.array([[1.0, 0.0, 0.0],
                         [0.0, 0.0, 1.0],
                         [0.0, -1.0, 0.0]])


def check_rotation_order(order: str) -> str:
    """``order`` uppercased if it is one of :data:`ROTATION_ORDERS`; ConvertError otherwise."""
    upper = str(order).upper()
    if upper not in ROTATION_ORDERS:
        raise ConvertError(f"rotation order must be one of {', '.join(ROTATION_ORDERS)}, "
                           f"not {order!r}")
    return upper


def quat_wxyz_to_xyzw(Q_wxyz: np.ndarray) -> np.ndarray:
    """Reorder scalar-first quaternions to dancecap's scalar-last order."""
    Q_wxyz = np.asarray(Q_wxyz)
    return np.concatenate([Q_wxyz[..., 1:4], Q_wxyz[..., :1]], axis=-1)


def quat_valid(Q: np.ndarray, tol: float = 1e-3) -> np.ndarray:
    """(...,) bool: finite and of unit norm (a zero quaternion means 'no orientation')."""
    Q = np.asarray(Q, dtype=np.float64)
    norm = np.linalg.norm(Q, axis=-1)
    return np.isfinite(norm) & (np.abs(norm - 1.0) < tol)


def flat_apply(fn, a: np.ndarray, tail_in: int):
    """Call ``fn`` once on ``a`` with its leading dimensions flattened.

    ``tail_in`` is how many trailing dimensions belong to one item (1 for a
    quaternion, 2 for a matrix); the result gets the leading shape back.
    """
    a = np.asarray(a)
    lead = a.shape[: a.ndim - tail_in]
    out = np.asarray(fn(a.reshape((-1,) + a.shape[a.ndim - tail_in:])))
    return out.reshape(lead + out.shape[1:])


def quat_to_matrix(Q: np.ndarray) -> np.ndarray:
    """(..., 4) xyzw -> (..., 3, 3)."""
    return flat_apply(lambda q: Rotation.from_quat(q).as_matrix(), Q, 1)


def matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """(..., 3, 3) -> (..., 4) xyzw."""
    return flat_apply(lambda m: Rotation.from_matrix(m).as_quat(), R, 2)


def euler_to_matrix(E_deg: np.ndarray, order: str) -> np.ndarray:
    """(..., len(order)) degrees in BVH channel ``order`` (intrinsic) -> (..., 3, 3).

    ``order`` names one to three distinct axes (a BVH joint may have fewer
    than three rotation channels).  The result equals
    ``Rotation.from_euler(order, E_deg, degrees=True).as_matrix()``
    (computed through :func:`c_euler_to_quat`).
    """
    E_deg = np.asarray(E_deg, dtype=np.float64)
    if E_deg.shape[-1:] != (len(order),):
        raise ValueError(f"Euler angles for order {order!r} need a last axis of {len(order)}, "
                         f"got shape {E_deg.shape}")
    Q = c_euler_to_quat(components_first(E_deg), order)
    return np.moveaxis(c_quat_to_matrix(Q), (0, 1), (-2, -1))


def matrix_to_euler(R: np.ndarray, order: str) -> np.ndarray:
    """(..., 3, 3) -> (..., 3) degrees in BVH channel ``order`` (intrinsic)."""
    return flat_apply(lambda m: Rotation.from_matrix(m).as_euler(order.upper(), degrees=True), R, 2)


# ------------------------------------------------------------ solver helpers
#
# Two layouts, one set of formulas.  The public helpers take vectors (..., 3)
# and quaternions (..., 4), components last, with matching leading shapes.
# Their kernels, the ``c_*`` functions, take the components *first*: vectors
# (3, ...), quaternions (4, ...) as rows x, y, z(, w), so that for a long take
# every component is one contiguous array and each formula is a handful of
# whole-array operations (several times faster than on interleaved
# components).  The solvers keep whole takes in that layout; a constant such as
# a rest direction is given as (3, 1) so that it broadcasts over frames.

def components_first(a: np.ndarray) -> np.ndarray:
    """(..., k) -> (k, ...) view (float64): a components-last array seen by the kernels."""
    return np.moveaxis(np.asarray(a, dtype=np.float64), -1, 0)


def components_last(a: np.ndarray) -> np.ndarray:
    """(k, ...) -> (..., k) view: a kernel's result seen components last."""
    return np.moveaxis(a, 0, -1)


def c_dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Dot products of component-first vectors (3, ...) -> (...)."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _rows(n: int, *parts: np.ndarray) -> np.ndarray:
    """An empty (n, ...) float64 array for rows shaped like the broadcast of ``parts``."""
    return np.empty((n,) + np.broadcast_shapes(*(np.shape(p) for p in parts)))


def c_cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross products of component-first vectors (3, ...) -> (3, ...)."""
    a0, a1, a2 = a
    b0, b1, b2 = b
    # Each row is written in place: no temporary rows to stack.
    out = _rows(3, a0, b0)
    # (out[k, ...] stays an array, a writable view, even for single vectors.)
    np.subtract(a1 * b2, a2 * b1, out=out[0, ...])
    np.subtract(a2 * b0, a0 * b2, out=out[1, ...])
    np.subtract(a0 * b1, a1 * b0, out=out[2, ...])
    return out


def c_normalize(v: np.ndarray, eps: float = 1e-12) -> tuple[np.ndarray, np.ndarray]:
    """(3, ...) -> (unit vectors, (...) norms); a vector shorter than ``eps`` stays zero."""
    norm = np.sqrt(c_dot(v, v))
    return v / np.where(norm > eps, norm, np.inf), norm


def c_quat_multiply(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Hamilton product of component-first xyzw quaternions (4, ...): B followed by A."""
    x1, y1, z1, w1 = A
    x2, y2, z2, w2 = B
    out = _rows(4, x1, x2)
    # (out[k, ...] stays an array, a writable view, even for a single quaternion.)
    x, y, z, w = (out[k, ...] for k in range(4))
    np.multiply(w1, x2, out=x)
    x += x1 * w2
    x += y1 * z2
    x -= z1 * y2
    np.multiply(w1, y2, out=y)
    y -= x1 * z2
    y += y1 * w2
    y += z1 * x2
    np.multiply(w1, z2, out=z)
    z += x1 * y2
    z -= y1 * x2
    z += z1 * w2
    np.multiply(w1, w2, out=w)
    w -= x1 * x2
    w -= y1 * y2
    w -= z1 * z2
    return out


def c_quat_inverse(Q: np.ndarray) -> np.ndarray:
    """Inverse (conjugate) of unit component-first quaternions (4, ...)."""
    out = -Q
    out[3] = Q[3]
    return out


def c_quat_apply(Q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Unit component-first quaternions (4, ...) applied to vectors (3, ...)."""
    q, w = Q[:3], Q[3]
    t = 2.0 * c_cross(q, v)
    return v + w * t + c_cross(q, t)


def c_quat_from_axis_angle(axis: np.ndarray, angle_rad: np.ndarray) -> np.ndarray:
    """(4, ...) rotation by ``angle_rad`` (...) about unit ``axis`` (3, ...)."""
    half = 0.5 * np.asarray(angle_rad, dtype=np.float64)
    s = np.sin(half)
    return np.stack(np.broadcast_arrays(axis[0] * s, axis[1] * s, axis[2] * s, np.cos(half)))


def c_swing_quat(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(4, ...) minimal rotation taking the direction of ``u`` onto that of ``v`` (both (3, ...)).

    Opposite vectors (where the axis ``u x v`` is undefined) get a half turn
    about an axis perpendicular to ``u``; a zero vector gives the identity.
    """
    u, _ = c_normalize(np.asarray(u, dtype=np.float64))
    v, _ = c_normalize(np.asarray(v, dtype=np.float64))
    u, v = np.broadcast_arrays(u, v)
    # (u x v, 1 + u.v) is twice cos(angle/2) times the rotation's quaternion.
    Q = np.empty((4,) + u.shape[1:])
    Q[:3] = c_cross(u, v)
    Q[3] = 1.0 + c_dot(u, v)
    norm = np.sqrt(Q[0] * Q[0] + Q[1] * Q[1] + Q[2] * Q[2] + Q[3] * Q[3])
    small = norm < 1e-9
    if np.any(small):
        u_s, v_s = u[:, small], v[:, small]
        opposite = np.any(u_s != 0, axis=0) & np.any(v_s != 0, axis=0)
        fix = np.tile(np.array([0.0, 0.0, 0.0, 1.0])[:, None], (1, u_s.shape[1]))
        if np.any(opposite):
            # Any axis perpendicular to u: cross with the coordinate axis least aligned with it.
            least = np.eye(3)[np.argmin(np.abs(u_s[:, opposite]), axis=0)].T
            fix[:3, opposite] = c_normalize(c_cross(u_s[:, opposite], least))[0]
            fix[3, opposite] = 0.0
        Q[:, small] = fix
        norm = np.where(small, 1.0, norm)
    return Q / norm


def c_quat_continuous(Q: np.ndarray) -> np.ndarray:
    """Component-first (4, frames, ...) with signs continuous along the frames axis (1)."""
    if Q.shape[1] < 2:
        return Q.copy()
    dots = Q[0, 1:] * Q[0, :-1] + Q[1, 1:] * Q[1, :-1] + Q[2, 1:] * Q[2, :-1] + Q[3, 1:] * Q[3, :-1]
    flip = np.concatenate([np.zeros((1,) + dots.shape[1:], bool), dots < 0])
    # The sign of frame t is the parity of the sign changes up to t.
    negative = np.logical_xor.accumulate(flip, axis=0)
    return np.where(negative, -Q, Q)


def _axes(order: str) -> tuple[int, int, int, float]:
    """Axis indices (i, j, k) of a three-axis order and its parity: +1 cyclic (XYZ, YZX, ZXY), else -1."""
    order = order.upper()
    if len(order) != 3 or set(order) != set("XYZ"):
        raise ValueError(f"continuous Euler needs three distinct axes, got {order!r}")
    i, j, k = ("XYZ".index(a) for a in order)
    return i, j, k, (1.0 if (j - i) % 3 == 1 else -1.0)


def _c_matrix_element(Q: np.ndarray, a: int, b: int) -> np.ndarray:
    """Element R[a, b] of the rotation of component-first quaternions (4, ...), times |Q|^2."""
    w = Q[3]
    if a == b:
        c, d = (n for n in range(3) if n != a)
        return w * w + Q[a] * Q[a] - Q[c] * Q[c] - Q[d] * Q[d]
    c = 3 - a - b
    sign = 1.0 if (b - a) % 3 == 1 else -1.0
    return 2.0 * (Q[a] * Q[b] - sign * Q[c] * w)


def c_euler_to_quat(E_deg: np.ndarray, order: str) -> np.ndarray:
    """Component-first Euler angles (len(order), ...) in degrees, BVH channel ``order``
    (intrinsic, one to three distinct axes) -> (4, ...) xyzw.

    The rotation R_a(e0) R_b(e1) R_c(e2) is the product of the three axis
    quaternions, each (sin(e/2) on its axis, cos(e/2)).
    """
    order = order.upper()
    E_deg = np.asarray(E_deg, dtype=np.float64)
    if len(order) != len(set(order)) or not set(order) <= set("XYZ") or len(E_deg) != len(order):
        raise ValueError(f"Euler angles for order {order!r} need {len(order)} distinct axes of XYZ "
                         f"and a component axis of {len(order)}, got shape {E_deg.shape}")
    Q = np.zeros((4,) + E_deg.shape[1:])
    Q[3] = 1.0
    for k, axis in enumerate(order):
        half = np.radians(E_deg[k]) * 0.5
        step = np.zeros_like(Q)
        step[3] = np.cos(half)
        step["XYZ".index(axis)] = np.sin(half)
        Q = step if k == 0 else c_quat_multiply(Q, step)
    return Q


def c_quat_to_matrix(Q: np.ndarray) -> np.ndarray:
    """Unit component-first quaternions (4, ...) -> rotation matrices (3, 3, ...), element [a, b] first."""
    return np.stack([np.stack(np.broadcast_arrays(*(_c_matrix_element(Q, a, b) for b in range(3))))
                     for a in range(3)])


def c_quat_to_euler_deg(Q: np.ndarray, order: str) -> np.ndarray:
    """(4, ...) xyzw -> (3, ...) degrees in BVH channel ``order`` (intrinsic), as scipy gives them.

    For order (i, j, k) with parity s the rotation is R_i(a) R_j(b) R_k(c), so
    R[i, k] = s sin b, and a, c come from the rest of row i and column k.  At
    gimbal lock (cos b = 0) only a + s c is defined: c = 0 and a takes the
    whole turn, as scipy does.  The quaternions need not be normalised.
    """
    i, j, k, s = _axes(order)
    R_ik = _c_matrix_element(Q, i, k)
    R_ii = _c_matrix_element(Q, i, i)
    R_ij = _c_matrix_element(Q, i, j)
    cos_b = np.hypot(R_ii, R_ij)
    E = np.empty((3,) + np.shape(R_ik))
    E[0] = np.arctan2(-s * _c_matrix_element(Q, j, k), _c_matrix_element(Q, k, k))
    E[1] = np.arctan2(s * R_ik, cos_b)
    E[2] = np.arctan2(-s * R_ij, R_ii)
    lock = cos_b <= 1e-7 * np.abs(R_ik)
    if np.any(lock):
        Q_lock = Q[:, lock]
        E[0][lock] = np.arctan2(s * _c_matrix_element(Q_lock, k, j), _c_matrix_element(Q_lock, j, j))
        E[2][lock] = 0.0
    return np.degrees(E, out=E)


def normalize(v: np.ndarray, eps: float = 1e-12) -> tuple[np.ndarray, np.ndarray]:
    """(..., 3) -> (unit vectors, (...,) norms); a vector shorter than ``eps`` stays zero."""
    unit, norm = c_normalize(components_first(v), eps)
    return components_last(unit), norm


def quat_multiply(Q1: np.ndarray, Q2: np.ndarray) -> np.ndarray:
    """Hamilton product of xyzw quaternions (..., 4): the rotation Q2 followed by Q1."""
    Q1, Q2 = np.broadcast_arrays(np.asarray(Q1, dtype=np.float64), np.asarray(Q2, dtype=np.float64))
    return components_last(c_quat_multiply(components_first(Q1), components_first(Q2)))


def quat_apply(Q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Unit xyzw quaternions (..., 4) applied to vectors (..., 3): R(Q) @ v."""
    Q = np.asarray(Q, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    lead = np.broadcast_shapes(Q.shape[:-1], v.shape[:-1])
    Q, v = np.broadcast_to(Q, lead + (4,)), np.broadcast_to(v, lead + (3,))
    return components_last(c_quat_apply(components_first(Q), components_first(v)))


def quat_from_axis_angle(axis: np.ndarray, angle_rad: np.ndarray) -> np.ndarray:
    """xyzw (..., 4) of the rotation by ``angle_rad`` (...,) about unit ``axis`` (..., 3)."""
    return components_last(c_quat_from_axis_angle(components_first(axis), angle_rad))


def swing_quat(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """xyzw (..., 4) of the minimal rotation taking the direction of ``u`` onto that of ``v``.

    ``u`` and ``v`` broadcast against each other (see :func:`c_swing_quat`).
    """
    u, v = np.broadcast_arrays(np.asarray(u, dtype=np.float64), np.asarray(v, dtype=np.float64))
    return components_last(c_swing_quat(components_first(u), components_first(v)))


def _det3(M: np.ndarray) -> np.ndarray:
    """(...,) determinants of (..., 3, 3), without LAPACK's per-matrix overhead."""
    return np.sum(M[..., 0, :] * np.cross(M[..., 1, :], M[..., 2, :]), axis=-1)


def kabsch(rest: np.ndarray, observed: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """Rotation R minimising sum_k w_k |R rest_k - observed_k|^2 (a proper rotation, det +1).

    ``rest`` (K, 3) or (..., K, 3), ``observed`` (..., K, 3), ``weights`` (K,)
    -> (..., 3, 3).
    """
    w = np.ones(np.shape(rest)[-2]) if weights is None else np.asarray(weights, dtype=np.float64)
    return kabsch_from_covariance(np.einsum("...ki,k,...kj->...ij", np.asarray(rest, dtype=np.float64),
                                            w, np.asarray(observed, dtype=np.float64)))


def kabsch_from_covariance(H: np.ndarray) -> np.ndarray:
    """(..., 3, 3) the rotation R maximising trace(R H), for H = sum_k w_k rest_k observed_k^T.

    One batched SVD; the sign fix keeps reflections out.
    """
    U, _, Vt = np.linalg.svd(H)
    # R = V diag(1, 1, d) U^T with d = det(V U^T) = det(U) det(V).
    d = np.sign(_det3(U) * _det3(Vt))
    d = np.where(d == 0, 1.0, d)
    Vt[..., 2, :] *= d[..., None]
    return np.swapaxes(Vt, -1, -2) @ np.swapaxes(U, -1, -2)


def frame_from_two_vectors(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Orthonormal right-handed frame (..., 3, 3) whose columns are a^, (b perp a)^, their cross.

    ``a`` is kept exactly; ``b`` only fixes the rotation about it.
    """
    e1, _ = normalize(np.asarray(a, dtype=np.float64))
    b = np.asarray(b, dtype=np.float64)
    e2, _ = normalize(b - np.sum(b * e1, axis=-1)[..., None] * e1)
    return np.stack([e1, e2, np.cross(e1, e2)], axis=-1)


def quat_continuous(Q: np.ndarray) -> np.ndarray:
    """(frames, ..., 4) with signs flipped so that consecutive frames have dot >= 0.

    q and -q are the same rotation; choosing the sign continuously along the
    first axis (the parity of the sign changes of consecutive dot products)
    keeps interpolation and Euler conversion free of jumps.
    """
    return components_last(c_quat_continuous(components_first(Q)))


def _wrap_deg(a: np.ndarray) -> np.ndarray:
    """Angles (degrees) wrapped into [-180, 180]."""
    return a - 360.0 * np.round(a / 360.0)


def c_euler_continuous(E: np.ndarray) -> np.ndarray:
    """Component-first Euler triples (3, frames) in degrees made continuous along the frames, in place.

    Per frame either of the two equivalent triples (a, b, c) and
    (a + 180, 180 - b, c + 180) may be used; the one nearer the previous frame
    is kept (a switch between them is detected where the other triple is
    nearer, and the switches are accumulated as a parity, so the choice needs
    no loop over frames).  Then each channel is unwrapped with period 360, so
    no channel jumps by 180 degrees or more between frames.
    """
    if E.shape[1] < 2:
        return E
    step = _wrap_deg(np.diff(E, axis=1))
    # Switching to the other triple of the previous frame turns the first
    # angle by about 180: only such steps are examined.
    where = np.flatnonzero(np.abs(step[0]) > 90.0)
    if where.size:
        now, before = E[:, where + 1], E[:, where]
        other = (np.abs(_wrap_deg(now[0] - before[0] - 180.0))
                 + np.abs(_wrap_deg(now[1] + before[1] - 180.0))
                 + np.abs(_wrap_deg(now[2] - before[2] - 180.0)))
        switch = np.zeros(E.shape[1], bool)
        switch[where + 1] = other < np.abs(step[:, where]).sum(axis=0)
        parity = np.logical_xor.accumulate(switch)
        E[0, parity] += 180.0
        E[2, parity] += 180.0
        E[1, parity] = 180.0 - E[1, parity]
        step = _wrap_deg(np.diff(E, axis=1))
    # Unwrap with period 360: each step taken as its nearest equivalent.
    np.cumsum(step, axis=1, out=step)
    E[:, 1:] = E[:, :1] + step
    return E


def quat_to_euler_continuous(Q: np.ndarray, order: str) -> np.ndarray:
    """(frames, ..., 4) xyzw -> (frames, ..., 3) degrees in BVH channel ``order``, continuous in time.

    ``order`` is a three-axis BVH order (intrinsic, e.g. ``"ZXY"``); the
    triples are scipy's (:func:`c_quat_to_euler_deg`) made continuous by
    :func:`c_euler_continuous`.  At gimbal lock (middle angle +-90) the whole
    rotation is in the first angle; the triple is still exact.
    """
    _axes(order)
    Q = np.asarray(Q, dtype=np.float64)
    out = np.empty(Q.shape[:-1] + (3,))

    def joint(at: tuple) -> None:
        # Components first: each is one contiguous array (no copy for a solver's Pose).
        Q_joint = np.ascontiguousarray(components_first(Q[at]))
        out[at] = components_last(c_euler_continuous(c_quat_to_euler_deg(Q_joint, order)))

    thread_map(joint, [(slice(None),) + index for index in np.ndindex(Q.shape[1:-1])], len(Q))
    return out

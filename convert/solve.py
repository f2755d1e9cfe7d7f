"""Joint rotations of a rig from source-joint positions (the ``exact`` method).

Input and output, with a concrete example (one minute of a Kinect v1 take on
a rig of 24 BVH joints)::

    p_bvh            (frames, S, 3)  (1800, 20, 3) float64, BVH space, rig units
    orientations     (frames, S, 4)  optional float64 xyzw, camera space, NaN where none
    Pose.root_position    (frames, 3)      (1800, 3) float64, rig units
    Pose.local_rotations  (frames, N, 4)   (1800, 24, 4) float64 xyzw, relative to the parent

``p_bvh`` is already in BVH space (:func:`convert.rig.camera_to_bvh`) and
finite (gaps filled).  The rotations reproduce the pose under BVH forward
kinematics: ``world_rot[j] = world_rot[parent] @ R_j`` and ``world_pos[j] =
world_pos[parent] + world_rot[parent] @ offset[j]``.

Whole takes are worked on components first (see :mod:`convert.rotations`):
``p_bvh`` as (S, 3, frames), which costs no copy for the positions
:func:`convert.timing.resample_body` gives (they are stored that way), and
each joint's rotations as (4, frames).

How every joint's world rotation W is found (:func:`solve_exact`), walking
the rig parents first, one joint at a time and all frames at once:

- *Aims.*  A joint aims at each child with a non-zero rest offset (target: the
  child's source position) and at a sourced End Site.  Branch joints
  (zero-length, one per bone of a fork) are transparent here: a fork aims at
  the bones below its branches, so a fork's own rotation (pelvis, chest) is the
  fit of all its bones whether or not the profile inserts branch joints.
- *Several distinct aims* with a left/right pair among them (pelvis, chest):
  Kabsch (least squares on unit directions, so every bone counts alike).
  Below the root a weak prior towards the parent's frame keeps a nearly
  degenerate fork from spinning.  The branch joints then point each bone
  exactly.  A fork without such a pair (a Kinect v2 wrist: hand and thumb,
  almost parallel and the thumb glitching) follows its first bone instead.
- *One aim*: the minimal rotation (swing) of the parent-carried rest bone onto
  the observed one, so the bone direction is exact.  The twist about the bone:

  * torso bones (the chain below reaches a fork with a left/right pair of
    bones, e.g. Spine -> ShoulderCenter): from the line between that pair
    (ShoulderLeft - ShoulderRight), against its rest direction; where that line
    is nearly parallel to the bone (|sin| < 0.2) it is noise, so the angle is
    interpolated over time from the well-conditioned frames;
  * every other bone (limbs, hands, feet, branch joints): transported.  The
    bone's last orientation is carried along its own motion in the world
    (parallel transport), which never jumps, and drawn back to the
    parent-relative swing over a few seconds, which keeps it from drifting
    (:func:`_transported_twist`).  A twist taken from the plane of the next
    bone was tried and measured: on the real Kinect recordings it flipped
    (98 and 87 flips, by convert.check, for the two profiles) wherever a limb
    passed through straight or a hand or foot glitched; the transported twist
    gives none.
- *Leaves without a sourced End Site*: the parent's rotation (local identity).

Sensor orientations (Kinect v2, KERAAL) are not used by this method: bone
directions do not depend on them; ``orientations`` is accepted so both methods
share one signature, and is only checked for shape.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scipy.ndimage import uniform_filter1d

from convert.errors import ConvertError
from convert.parallel import run_tree, thread_map, workers
from convert.rig import Rig
from convert.rotations import (c_cross, c_dot, c_normalize, c_quat_apply, c_quat_continuous,
                               c_quat_from_axis_angle, c_quat_inverse, c_quat_multiply,
                               c_quat_to_matrix, c_swing_quat, components_first,
                               kabsch_from_covariance, matrix_to_quat, quat_to_euler_continuous)

# Below this |sin| of the angle between a bone and its twist reference, the
# reference's direction about the bone is dominated by noise.
WELL_CONDITIONED_SIN = 0.2
# Weight of the parent-frame prior in a fork's Kabsch fit (its bones weigh 1 each).
FORK_PRIOR_WEIGHT = 0.3
# Transported twist drifts back to the minimal swing's over about this time (s).
TWIST_DRIFT_S = 1.5
# Rest directions closer than this (radians) count as the same aim.
SAME_DIRECTION_RAD = 1e-6


@dataclass(frozen=True, eq=False)
class Pose:
    """A rig's motion as root positions and local joint rotations.

    - ``root_position``   (frames, 3) float64, rig units, BVH space.
    - ``local_rotations`` (frames, N, 4) float64 xyzw quaternions, each joint's
      rotation relative to its parent (the root's relative to the world), signs
      continuous in time.  The solvers give a view of (N, 4, frames) storage,
      so that each joint's components are contiguous for the Euler conversion.
    """

    root_position: np.ndarray
    local_rotations: np.ndarray

    @property
    def n_frames(self) -> int:
        return self.root_position.shape[0]

    def euler_deg(self, order: str) -> np.ndarray:
        """(frames, N, 3) degrees in BVH channel ``order`` (intrinsic), unwrapped along time."""
        return quat_to_euler_continuous(self.local_rotations, order)


@dataclass(frozen=True, eq=False)
class Aim:
    """A bone a joint points: to rig joint ``joint`` (-1 for an End Site) sitting
    at source joint ``target``; ``rest`` (3,) is the bone in the joint's rest
    frame, in rig units."""

    joint: int
    target: int
    rest: np.ndarray


@dataclass(frozen=True, eq=False)
class Twist:
    """Where a single-aim joint's twist comes from.

    The line from source ``b`` to source ``a`` (a left/right pair);
    ``rest_axis`` (3,) is its unit rest counterpart, perpendicular to the rest
    bone.
    """

    a: int
    b: int
    rest_axis: np.ndarray


def rig_aims(rig: Rig) -> list[list[Aim]]:
    """For each joint, its distinct aims (see the module docstring), branch joints seen through."""
    return [_distinct(_aims_of(rig, j)) for j in range(len(rig))]


def _aims_of(rig: Rig, j: int) -> list[Aim]:
    out: list[Aim] = []
    for c in rig.children(j):
        if rig.is_branch[c]:
            out += _aims_of(rig, c)
        elif np.any(rig.offsets[c] != 0):
            out.append(Aim(int(c), int(rig.source[c]), rig.offsets[c]))
    if rig.end_source[j] >= 0:
        out.append(Aim(-1, int(rig.end_source[j]), rig.end_sites[j]))
    return out


def _distinct(aims: list[Aim]) -> list[Aim]:
    kept: list[Aim] = []
    for aim in aims:
        d = aim.rest / np.linalg.norm(aim.rest)
        if all(np.arccos(np.clip(d @ k.rest / np.linalg.norm(k.rest), -1, 1)) > SAME_DIRECTION_RAD
               for k in kept):
            kept.append(aim)
    return kept


def mirrored_pair(rig: Rig, aims: list[Aim]) -> tuple[Aim, Aim] | None:
    """The first two aims whose targets are left/right counterparts (hips, shoulders)."""
    mirror = rig.joint_set.mirror
    for i, first in enumerate(aims):
        for second in aims[i + 1:]:
            if first.target != second.target and mirror[first.target] == second.target:
                return first, second
    return None


def check_input(rig: Rig, p_bvh: np.ndarray, orientations: np.ndarray | None) -> np.ndarray:
    """``p_bvh`` as float64 after checking shapes against the rig's joint set."""
    p = np.asarray(p_bvh, dtype=np.float64)
    n_source = len(rig.joint_set)
    if p.ndim != 3 or p.shape[1:] != (n_source, 3):
        raise ConvertError(f"positions must be (frames, {n_source}, 3) for joint set "
                           f"{rig.joint_set.name!r}, got {p.shape}")
    if not np.isfinite(p).all():
        raise ConvertError("positions must be finite: fill gaps before solving")
    if orientations is not None and np.shape(orientations) != p.shape[:2] + (4,):
        raise ConvertError(f"orientations must be {p.shape[:2] + (4,)}, got {np.shape(orientations)}")
    return p


def _bones_leaving(rig: Rig, aims: list[list[Aim]], rest_pos: np.ndarray) -> list[list[tuple]]:
    """Per source joint, the distinct bones leaving it: (aim, rest position of its start).

    Several BVH joints may sit at one source joint (a fork's branch joints, or
    the motionbuilder profile's neck and clavicles at ShoulderCenter); their
    bones are pooled here so that a fork is seen whatever the profile.
    """
    out: list[list[tuple]] = [[] for _ in range(len(rig.joint_set))]
    for j in range(len(rig)):
        for aim in aims[j]:
            bones = out[rig.source[j]]
            if all(aim.target != other.target for other, _ in bones):
                bones.append((aim, rest_pos[j]))
    return out


def _twist_sources(rig: Rig, aims: list[list[Aim]], rest_pos: np.ndarray) -> list[Twist | None]:
    """Each single-aim joint's twist reference (module docstring), None for pure swing."""
    leaving = _bones_leaving(rig, aims, rest_pos)
    out: list[Twist | None] = []
    for j in range(len(rig)):
        twist = None
        if len(aims[j]) == 1 and len(leaving[rig.source[j]]) == 1:
            twist = _lateral(rig, leaving, aims[j][0])
        out.append(twist)
    return out


def _lateral(rig: Rig, leaving: list[list[tuple]], aim: Aim) -> Twist | None:
    """The left/right line of the first fork down a chain of single bones, if any."""
    bone = aim.rest / np.linalg.norm(aim.rest)
    s = aim.target
    while len(leaving[s]) == 1:
        s = leaving[s][0][0].target
    pair = mirrored_pair(rig, [a for a, _ in leaving[s]])
    if pair is None:
        return None
    start = {a.target: start for a, start in leaving[s]}
    left, right = pair
    line = (start[left.target] + left.rest) - (start[right.target] + right.rest)
    axis = line - (line @ bone) * bone
    # "<=": left and right at one place (a zero line, as dancecap's own BVH has at its
    # hips) is no left/right line at all.
    if np.linalg.norm(axis) <= WELL_CONDITIONED_SIN * np.linalg.norm(line):
        return None
    return Twist(left.target, right.target, axis / np.linalg.norm(axis))


def _twist_angle(twist: Twist, pc: np.ndarray, v_unit: np.ndarray,
                 carried_axis: np.ndarray) -> np.ndarray:
    """(frames,) radians about the bone taking the swing-carried rest axis onto the reference.

    Component first: ``pc`` (S, 3, frames), ``v_unit`` and ``carried_axis`` (3, frames).
    """
    ref, _ = c_normalize(pc[twist.a] - pc[twist.b])
    across = c_cross(v_unit, ref)
    sin = np.sqrt(c_dot(across, across))
    ref, _ = c_normalize(ref - c_dot(ref, v_unit) * v_unit)
    angle = np.arctan2(c_dot(c_cross(carried_axis, ref), v_unit), c_dot(carried_axis, ref))
    good = np.flatnonzero(sin >= WELL_CONDITIONED_SIN)
    if good.size == 0:
        return np.zeros(pc.shape[-1])
    return np.interp(np.arange(pc.shape[-1]), good, np.unwrap(angle[good]))


def _unit(rest: np.ndarray) -> np.ndarray:
    """A rest vector (3,) as a unit column (3, 1), to broadcast over frames."""
    return (rest / np.linalg.norm(rest))[:, None]


def _fork_rotation(pc: np.ndarray, source: int, aims: list[Aim],
                   W_parent: np.ndarray | None) -> np.ndarray:
    """(4, frames) world rotation of a fork: Kabsch over its unit bones (and the parent prior)."""
    frames = pc.shape[-1]
    # H[a, b] = sum_k w_k rest_k[a] observed_k[b]: Kabsch's R maximises trace(R H).
    H = np.zeros((frames, 3, 3))
    for aim in aims:
        rest = _unit(aim.rest)[:, 0]
        observed, _ = c_normalize(pc[aim.target] - pc[source])
        for a in range(3):
            H[:, a] += rest[a] * observed.T
    if W_parent is not None:
        # The parent's axes as three extra, light "bones": rest e_k -> W_parent e_k,
        # which adds the weight times R(W_parent)^T.
        R_parent = np.moveaxis(c_quat_to_matrix(W_parent), -1, 0)
        H += FORK_PRIOR_WEIGHT * R_parent.swapaxes(-1, -2)
    # LAPACK releases the GIL: the frames are shared between threads.
    parts = thread_map(kabsch_from_covariance, np.array_split(H, workers(frames)), frames)
    return components_first(matrix_to_quat(np.concatenate(parts)))


def _bone_rotation(pc: np.ndarray, source: int, aim: Aim, twist: Twist | None,
                   W_parent: np.ndarray | None, sigma_frames: float,
                   need_world: bool = True) -> tuple[np.ndarray | None, np.ndarray]:
    """(world, local) rotations (4, frames) of a joint with one aim; the world one
    may be None unless ``need_world`` (a joint without children does not need it)."""
    v = pc[aim.target] - pc[source]
    rest = _unit(aim.rest)
    if twist is not None:
        W = c_swing_quat(rest, v) if W_parent is None else \
            c_quat_multiply(c_swing_quat(c_quat_apply(W_parent, rest), v), W_parent)
        v_unit, _ = c_normalize(v)
        angle = _twist_angle(twist, pc, v_unit, c_quat_apply(W, twist.rest_axis[:, None]))
        W = c_quat_multiply(c_quat_from_axis_angle(v_unit, angle), W)
        return W, (W if W_parent is None else c_quat_multiply(c_quat_inverse(W_parent), W))
    # No reliable reference: the minimal swing of the rest bone onto the bone
    # seen in the parent's frame, with the twist transported along the bone's
    # own motion in the world (see _transported_twist).
    swing = c_swing_quat(rest, v if W_parent is None else c_quat_apply(c_quat_inverse(W_parent), v))
    W = swing if W_parent is None else c_quat_multiply(W_parent, swing)
    twist_q = c_quat_from_axis_angle(rest, _transported_twist(W, v, rest, sigma_frames))
    return (c_quat_multiply(W, twist_q) if need_world else None), c_quat_multiply(swing, twist_q)


def _transported_twist(W: np.ndarray, v: np.ndarray, rest: np.ndarray, sigma_frames: float) -> np.ndarray:
    """(frames,) twist about the rest bone that keeps a swing-only rotation ``W`` smooth.

    ``W`` (4, frames) maps the ``rest`` direction (3, 1) onto the observed
    bone ``v`` (3, frames) with the least turn from the parent's frame.  It
    jumps about the bone where the bone passes near the opposite of its rest
    direction, or where the parent's frame jumps (a glitching clavicle).
    Carrying last frame's rotation along the bone's own motion in the world
    (parallel transport) does neither, but drifts in twist over loops.  Its
    twist relative to ``W``, ``phi``, is the running sum of per-frame
    increments; high-passing it (minus a near-Gaussian of ``sigma_frames``)
    keeps the fast part, which cancels the jumps, and drops the slow drift,
    so the twist returns to the parent-relative swing's within a few
    ``sigma_frames``.
    """
    frames = W.shape[-1]
    if frames < 2:
        return np.zeros(frames)
    step = c_swing_quat(v[:, :-1], v[:, 1:])
    # Both W[t] and step[t-1] W[t-1] take rest onto v[t]: they differ by a twist about rest.
    r = c_quat_multiply(c_quat_inverse(W[:, 1:]), c_quat_multiply(step, W[:, :-1]))
    dphi = 2.0 * np.arctan2(c_dot(r[:3], rest), r[3])
    dphi = (dphi + np.pi) % (2 * np.pi) - np.pi
    phi = np.concatenate([[0.0], np.cumsum(dphi)])
    return phi - _smooth(phi, sigma_frames)


def _smooth(x: np.ndarray, sigma: float) -> np.ndarray:
    """``x`` (frames,) through three box filters: together a near-Gaussian of standard deviation ``sigma``.

    Three passes of odd width w have variance 3 (w^2 - 1) / 12; a pass costs
    the same whatever its width (a running sum), unlike a Gaussian kernel.
    """
    width = 2 * round(0.5 * (np.sqrt(4.0 * sigma * sigma + 1.0) - 1.0)) + 1
    for _ in range(3):
        x = uniform_filter1d(x, width, mode="nearest")
    return x


def solve_exact(rig: Rig, p_bvh: np.ndarray, *, orientations: np.ndarray | None = None,
                frame_time_s: float = 1.0 / 30.0) -> Pose:
    """Rotations that point every bone of ``rig`` exactly along the observed one.

    ``p_bvh`` (frames, S, 3) float64 source positions in BVH space and rig
    units, finite; ``orientations`` (frames, S, 4) is accepted and not used
    (module docstring).  Returns a :class:`Pose` with N = ``len(rig)`` joints.
    """
    p = check_input(rig, p_bvh, orientations)
    frames, n = len(p), len(rig)
    aims = rig_aims(rig)
    twists = _twist_sources(rig, aims, rig.rest_positions)
    sigma_frames = TWIST_DRIFT_S / frame_time_s
    # Components first (S, 3, frames): every coordinate of a joint is one contiguous array.
    pc = np.ascontiguousarray(np.moveaxis(p, 0, -1))
    # Local rotations joint by joint, components first; the Pose sees them as (frames, n, 4).
    Qc = np.empty((n, 4, frames))

    has_children = np.bincount(rig.parents[rig.parents >= 0], minlength=n) > 0

    def solve_joint(j: int, W_parent: np.ndarray | None) -> np.ndarray | None:
        """Joint j's local rotation into Qc; returns its world rotation (4, frames) for
        its children (None: the identity)."""
        source = int(rig.source[j])
        if len(aims[j]) > 1 and (W_parent is None or mirrored_pair(rig, aims[j]) is not None):
            W = _fork_rotation(pc, source, aims[j], W_parent)
            local = W if W_parent is None else c_quat_multiply(c_quat_inverse(W_parent), W)
        elif aims[j]:
            # A fork without a left/right pair (a Kinect v2 wrist: hand and thumb)
            # follows its first bone; the thumb's branch joint points the thumb.
            W, local = _bone_rotation(pc, source, aims[j][0], twists[j], W_parent, sigma_frames,
                                      need_world=has_children[j])
        else:
            W, local = W_parent, None
        Qc[j] = np.array([0.0, 0.0, 0.0, 1.0])[:, None] if local is None else c_quat_continuous(local)
        return W

    # Each joint once its parent is solved; numpy releases the GIL on whole-take
    # arrays, so the branches of the skeleton share the cores.
    run_tree(solve_joint, rig.parents, frames)
    return Pose(p[:, rig.source[0]].copy(), Qc.transpose(2, 0, 1))

"""How faithfully a BVH file reproduces the recording it was made from.

``dancecap check OUT.bvh --against INPUT`` reads the file, runs forward
kinematics (:func:`convert.bvh.forward_kinematics`) and compares it, frame
by frame, with the input resampled on the file's own time grid
(:func:`convert.timing.resample_body`).  Only input samples that were
observed count (``valid``): what the converter filled is not measured.

Measures (:class:`CheckReport`):

- bone direction error per source bone (parent -> child of the input's joint
  set), in degrees: the angle between the BVH bone and the input bone;
- position error in metres, absolute (camera space) and root-relative;
- duration difference: BVH frames x frame time - the input's duration;
- flips: a joint's local rotation turning by more than 90 degrees between
  two frames while the input does not: a local rotation follows the angles
  between the input bones meeting at its source joint (the bones leaving it
  and the bone into it), and those can only change by as much as the two
  largest of their turns together;
- Euler jumps: a rotation channel changing by more than 180 degrees between
  two frames (an unwrap failure, even if the rotation itself is continuous).

Time: frame k of the BVH is at ``t_0 + k / fps`` (``t_0`` the input's first
timestamp).  By default ``fps`` is ``1 / Frame Time``, snapped to the
nearest whole rate when the frame time is that rate's, rounded to six
decimals (``0.033333`` is 30 fps), so that a rounded frame time does not
slide the grid.

Units: the BVH's positions are turned back to camera-space metres with
:func:`convert.rig.bvh_to_camera`.  The units (``cm`` or ``m``)
are detected from the median ratio of the BVH's bone lengths to the
input's, or given with ``units=``; the measured ratio is reported.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from convert.bvh import Bvh, forward_kinematics, joint_rotations
from convert.errors import ConvertError
from convert.motion import Motion
from convert.rig import bvh_to_camera, check_units, units_for_ratio
from convert.timing import dancers, resample_body

FLIP_DEG = 90.0
EULER_JUMP_DEG = 180.0

# A frame time written with six decimals is within this of its rate's true one.
_FRAME_TIME_ROUNDING_S = 5e-7

# Bone vectors shorter than this (metres) have no direction to compare.
_MIN_BONE_M = 1e-6


@dataclass(frozen=True, eq=False)
class CheckReport:
    """The result of :func:`check_bvh`.

    ``bones`` maps ``"Parent->Child"`` (input joint names) to error statistics
    in degrees, ``overall`` pools every bone sample; each statistics dict is
    ``{"mean", "p99", "max", "samples"}`` (None for no samples).
    ``position`` holds ``"absolute_m"`` and ``"root_relative_m"`` statistics.
    ``flips`` and ``euler_jumps`` are totals, ``*_by_joint`` the non-zero
    counts per BVH joint.  ``scale_ratio`` is the measured BVH/input bone
    length ratio (about 100 for centimetres).
    """

    path: str | None
    body: int
    fps: float
    units: str
    scale_ratio: float
    frames_compared: int
    bones: dict[str, dict]
    overall: dict
    position: dict[str, dict]
    duration_diff_s: float
    flips: int
    flips_by_joint: dict[str, int]
    euler_jumps: int
    euler_jumps_by_joint: dict[str, int]
    unmapped_bones: tuple[str, ...]

    def to_json(self) -> dict:
        """One JSON-able dict with every field."""
        return {"path": self.path, "body": self.body, "fps": self.fps, "units": self.units,
                "scale_ratio": self.scale_ratio, "frames_compared": self.frames_compared,
                "bones": self.bones, "overall": self.overall, "position": self.position,
                "duration_diff_s": self.duration_diff_s, "flips": self.flips,
                "flips_by_joint": self.flips_by_joint, "euler_jumps": self.euler_jumps,
                "euler_jumps_by_joint": self.euler_jumps_by_joint,
                "unmapped_bones": list(self.unmapped_bones)}

    def format(self) -> str:
        """A text table for the command line."""
        title = "bone direction error (deg)"
        width = max([len(title), *map(len, self.bones)]) + 2
        lines = [f"{self.path or 'BVH'}: body {self.body}, {self.fps:g} fps, units {self.units} "
                 f"(bones x{self.scale_ratio:.3g} the input's), {self.frames_compared} frames compared",
                 f"{title:<{width}}{'mean':>9}{'p99':>9}{'max':>9}{'samples':>9}"]
        for name, stats in [*self.bones.items(), ("overall", self.overall)]:
            lines.append(f"{name:<{width}}{_row(stats, '.2f')}")
        lines.append(f"{'position error (m)':<{width}}")
        for name, stats in (("absolute", self.position["absolute_m"]),
                            ("root-relative", self.position["root_relative_m"])):
            lines.append(f"{name:<{width}}{_row(stats, '.4f')}")
        lines.append(f"duration difference: {self.duration_diff_s:+.4f} s")
        lines.append(f"flips: {self.flips}{_by_joint(self.flips_by_joint)}")
        lines.append(f"Euler jumps: {self.euler_jumps}{_by_joint(self.euler_jumps_by_joint)}")
        if self.unmapped_bones:
            lines.append(f"not in the BVH: {', '.join(self.unmapped_bones)}")
        return "\n".join(lines)


def check_bvh(bvh: Bvh, motion: Motion, *, body: int | None = 0, fps: float | None = None,
              source: np.ndarray | None = None, end_source: np.ndarray | None = None,
              units: str | None = None, max_gap_s: float = 0.5) -> CheckReport:
    """Compare ``bvh`` with body slot ``body`` of ``motion`` (module docstring).

    ``source`` and ``end_source`` (N,) give, for each of the N BVH joints, the
    input joint it sits at and the input joint its End Site reaches (-1 for
    none); by default :func:`convert.profiles.source_mapping` derives them
    from the joint names dancecap writes.  ``body=None`` checks against the
    dancer the file matches best (smallest mean absolute position error).
    ``fps`` is the file's frame rate (by default from its Frame Time), ``units``
    ``"cm"``, ``"m"`` or None to detect them, ``max_gap_s`` as in
    :func:`convert.timing.resample_body` (it decides what input counts as filled).
    """
    sk = bvh.skeleton
    if source is None or end_source is None:
        # Imported here: profiles depends on much more than checking needs.
        from convert.profiles import source_mapping
        source, end_source = source_mapping(sk.names, motion.joint_set, path=bvh.path)
    source = np.asarray(source, dtype=np.int64)
    end_source = np.asarray(end_source, dtype=np.int64)
    if source.shape != (sk.n_joints,) or end_source.shape != (sk.n_joints,):
        raise ConvertError(f"the joint mapping needs {sk.n_joints} entries per array, got "
                           f"{source.shape} and {end_source.shape}", path=bvh.path)
    if units is not None:
        check_units(units)
    if bvh.n_frames == 0:
        raise ConvertError("the BVH file has no frames to check", path=bvh.path)
    if fps is None:
        fps = file_fps(bvh)
    positions, end_sites = forward_kinematics(bvh)
    points = source_points(positions, end_sites, source, end_source, len(motion.joint_set))
    del positions, end_sites  # 100 MB an hour; the points are all that is compared
    if not np.any(np.isfinite(points[0, :, 0])):
        raise ConvertError("no BVH joint matches a joint of the input", path=bvh.path)
    bodies = dancers(motion) if body is None else [body]
    if not bodies:
        raise ConvertError("no usable skeleton: no dancer to check against",
                           path=motion.meta.get("source"))
    reports = [_check_body(bvh, motion, b, fps, points, source, end_source, units, max_gap_s)
               for b in bodies]
    return min(reports, key=lambda r: _or_inf(r.position["absolute_m"]["mean"]))


def _check_body(bvh: Bvh, motion: Motion, body: int, fps: float, points_bvh: np.ndarray,
                source: np.ndarray, end_source: np.ndarray, units: str | None,
                max_gap_s: float) -> CheckReport:
    sampled = resample_body(motion, body, fps=fps, max_gap_s=max_gap_s)
    js = motion.joint_set
    n = min(bvh.n_frames, sampled.n_frames)
    points_bvh = points_bvh[:n]
    p_in = sampled.positions_m[:n]
    valid = sampled.valid[:n]
    bones = js.bones
    mapped = np.isfinite(points_bvh[0, :, 0])
    in_bvh = mapped[bones[:, 0]] & mapped[bones[:, 1]]

    ratio = scale_ratio(points_bvh, p_in, valid, bones[in_bvh], bvh.path)
    if units is None:
        units = units_for_ratio(ratio)
    p_bvh = bvh_to_camera(points_bvh, units)

    bone_stats, pooled = {}, []
    for parent, child in bones[in_bvh]:
        angle = angles_deg(p_bvh[:, child] - p_bvh[:, parent], p_in[:, child] - p_in[:, parent])
        angle = angle[valid[:, child] & valid[:, parent] & np.isfinite(angle)]
        bone_stats[f"{js.names[parent]}->{js.names[child]}"] = _stats(angle)
        pooled.append(angle)

    seen = valid & mapped
    error = p_bvh - p_in
    absolute = np.linalg.norm(error, axis=-1)
    root = int(js.roots[0])
    # (p_bvh - p_bvh[root]) - (p_in - p_in[root]), from the one difference array.
    relative = np.linalg.norm(error - error[:, root:root + 1], axis=-1)
    del error
    relative_seen = seen & seen[:, root:root + 1]
    relative_seen[:, root] = False

    flips = _flips(bvh, source, p_in, valid, js.parents, n)
    jumps = _euler_jumps(bvh)
    names = bvh.skeleton.names
    return CheckReport(
        path=bvh.path, body=body, fps=float(fps), units=units, scale_ratio=float(ratio),
        frames_compared=n, bones=bone_stats,
        overall=_stats(np.concatenate(pooled) if pooled else np.empty(0)),
        position={"absolute_m": _stats(absolute[seen]),
                  "root_relative_m": _stats(relative[relative_seen])},
        duration_diff_s=float(bvh.n_frames * bvh.frame_time_s - motion.duration_s),
        flips=int(flips.sum()),
        flips_by_joint={names[j]: int(c) for j, c in enumerate(flips) if c},
        euler_jumps=int(jumps.sum()),
        euler_jumps_by_joint={names[j]: int(c) for j, c in enumerate(jumps) if c},
        unmapped_bones=tuple(f"{js.names[p]}->{js.names[c]}" for p, c in bones[~in_bvh]))


def file_fps(bvh: Bvh) -> float:
    """The file's frame rate, a whole rate when the frame time is that rate's rounded."""
    frame_time_s = bvh.frame_time_s
    if not frame_time_s > 0:
        raise ConvertError(f"Frame Time must be positive to check timing, got {frame_time_s}",
                           path=bvh.path)
    whole = round(1.0 / frame_time_s)
    if whole > 0 and abs(1.0 / whole - frame_time_s) <= _FRAME_TIME_ROUNDING_S:
        return float(whole)
    return 1.0 / frame_time_s


def source_points(positions: np.ndarray, end_sites: np.ndarray, source: np.ndarray,
                   end_source: np.ndarray, n_source: int) -> np.ndarray:
    """(frames, S, 3) BVH position of each input joint, in file units; NaN where none.

    An input joint is where the first BVH joint sitting at it is (branch
    joints come after the joint they split), else where an End Site reaching
    it is.
    """
    frames, n_joints, _ = positions.shape
    column = np.full(n_source, -1, dtype=np.int64)
    for j in range(n_joints - 1, -1, -1):
        if 0 <= end_source[j] < n_source:
            column[end_source[j]] = n_joints + j
    for j in range(n_joints - 1, -1, -1):
        if 0 <= source[j] < n_source:
            column[source[j]] = j
    # Components first (S, 3, frames), as forward_kinematics stores its results:
    # each input joint is one contiguous copy, without joining both arrays first.
    out = np.full((n_source, 3, frames), np.nan)
    for s in np.flatnonzero(column >= 0):
        j = column[s]
        out[s] = (positions[:, j] if j < n_joints else end_sites[:, j - n_joints]).T
    return out.transpose(2, 0, 1)


def scale_ratio(points_bvh: np.ndarray, p_in: np.ndarray, valid: np.ndarray,
                 bones: np.ndarray, path: str | None) -> float:
    """Median over bones of BVH bone length / input median bone length."""
    ratios = []
    for parent, child in bones:
        length_bvh = np.median(np.linalg.norm(points_bvh[:, child] - points_bvh[:, parent], axis=-1))
        seen = valid[:, child] & valid[:, parent]
        if not seen.any():
            continue
        length_in = np.median(np.linalg.norm(p_in[seen, child] - p_in[seen, parent], axis=-1))
        if length_in > _MIN_BONE_M and length_bvh > 0:
            ratios.append(length_bvh / length_in)
    if not ratios:
        raise ConvertError("cannot compare: no bone of the BVH file is observed in the input",
                           path=path)
    return float(np.median(ratios))


def angles_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(...,) angle between vectors (..., 3) in degrees; NaN where either is too short."""
    angle = np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, axis=-1)))
    short = (np.linalg.norm(a, axis=-1) < _MIN_BONE_M) | (np.linalg.norm(b, axis=-1) < _MIN_BONE_M)
    return np.where(short, np.nan, angle)


def _flips(bvh: Bvh, source: np.ndarray, p_in: np.ndarray, valid: np.ndarray,
           parents: np.ndarray, n: int) -> np.ndarray:
    """(N,) per BVH joint: frame pairs with a local turn > FLIP_DEG the input does not make."""
    counts = np.zeros(bvh.skeleton.n_joints, dtype=np.int64)
    if n < 2:
        return counts
    for j in range(bvh.skeleton.n_joints):
        Q = joint_rotations(bvh, j)
        if Q is not None:
            counts[j] = flips_at_joint(Q.T[:n], source[j], p_in, valid, parents)
    return counts


def flips_at_joint(Q_local: np.ndarray, s: int, p_in: np.ndarray, valid: np.ndarray,
                   parents: np.ndarray) -> int:
    """Frame pairs where one joint's local rotation turns by more than FLIP_DEG
    while the input does not.

    ``Q_local`` (frames, 4) the joint's local rotations (xyzw); ``s`` its source
    joint (-1: none, always counted); ``p_in`` (frames, S, 3) and ``valid``
    (frames, S) the input on the same time grid; ``parents`` the input's parent
    table.  The input turn is the sum of the two largest turns among the bones
    meeting at ``s`` (leaving it, and the one into it): a local rotation follows
    the angles between those bones, and an angle between two bones changes by
    at most the sum of their turns.  A pair counts only where those joints are
    observed in both frames.
    """
    # The turn between consecutive frames: 2 acos |q0 . q1| (either sign is the same rotation).
    Q = np.asarray(Q_local, dtype=np.float64)
    dot = np.abs(np.sum(Q[:-1] * Q[1:], axis=-1)) / (np.linalg.norm(Q[:-1], axis=-1)
                                                     * np.linalg.norm(Q[1:], axis=-1))
    candidate = np.degrees(2.0 * np.arccos(np.clip(dot, 0.0, 1.0))) > FLIP_DEG
    if 0 <= s < p_in.shape[1]:
        children = np.flatnonzero(parents == s)
        involved = np.concatenate([[s], children])
        bones = [p_in[:, c] - p_in[:, s] for c in children]
        if parents[s] >= 0:
            bones.append(p_in[:, s] - p_in[:, parents[s]])
            involved = np.append(involved, parents[s])
        observed = valid[:, involved].all(axis=1)
        candidate &= observed[:-1] & observed[1:]
        if bones:
            turns = np.sort([angles_deg(b[:-1], b[1:]) for b in bones], axis=0)
            candidate &= ~(turns[-2:].sum(axis=0) > FLIP_DEG)
    return int(np.count_nonzero(candidate))


def _euler_jumps(bvh: Bvh) -> np.ndarray:
    """(N,) per BVH joint: (frame pair, channel) changes of more than EULER_JUMP_DEG."""
    sk = bvh.skeleton
    counts = np.zeros(sk.n_joints, dtype=np.int64)
    for j in range(sk.n_joints):
        columns = sk.channel_index[j, 3:]
        columns = columns[columns >= 0]
        if columns.size:
            step = np.abs(np.diff(bvh.motion[:, columns], axis=0))
            counts[j] = np.count_nonzero(step > EULER_JUMP_DEG)
    return counts


def _stats(values: np.ndarray) -> dict:
    """``{"mean", "p99", "max", "samples"}`` of a 1-D array (None for an empty one)."""
    if values.size == 0:
        return {"mean": None, "p99": None, "max": None, "samples": 0}
    return {"mean": float(np.mean(values)), "p99": float(np.percentile(values, 99)),
            "max": float(np.max(values)), "samples": int(values.size)}


def _or_inf(value: float | None) -> float:
    return np.inf if value is None else value


def _row(stats: dict, fmt: str) -> str:
    cells = ["-" if stats[k] is None else format(stats[k], fmt) for k in ("mean", "p99", "max")]
    return "".join(f"{c:>9}" for c in cells) + f"{stats['samples']:>9}"


def _by_joint(counts: dict[str, int]) -> str:
    return f" ({', '.join(f'{k} {v}' for k, v in counts.items())})" if counts else ""

"""The pose a BVH file reproduces, at the source joints, for previewing it beside the raw joints.

Two ways to get it, both giving camera-space metres at the S source joints of
a joint set (the Kinect convention of :mod:`convert.motion`):

- :class:`BvhReconstruction`: a written file, read back.  Forward kinematics
  of exactly what the file holds (:func:`convert.bvh.forward_kinematics`),
  mapped to the source joints with :func:`convert.profiles.source_mapping`
  (an End Site stands for a source joint the rig has no joint at, e.g.
  HandLeft in the motionbuilder profile), turned back from BVH space with the
  inverse of :func:`convert.rig.camera_to_bvh`.
- :class:`LiveSolver`: a live frame, solved on its own.  A rig is built from
  the first frames, then every frame is solved with
  :func:`convert.solve.solve_exact` and put through the same Euler channels
  and forward kinematics a BVH reader would use.

Shapes, with a concrete example (the two-dancer demo take converted at
30 fps with the motionbuilder profile: 599 frames, 20 Kinect v1 joints)::

    BvhReconstruction.times_s      (F,)       (599,)       float64, seconds from the first frame
    BvhReconstruction.positions_m  (F, S, 3)  (599, 20, 3) float64, camera space, NaN where
                                                           the rig does not reach a joint
    LiveSolver.update(...)         (S, 3)     (20, 3)      float64, camera space
    joint_errors_m(raw, rec)       (..., S)   (20,)        float64 metres, NaN where raw is missing
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from convert.bvh import Bvh, format_bvh, forward_kinematics, guess_bvh_units, parse_bvh
from convert.check import file_fps, scale_ratio, source_points
from convert.errors import ConvertError
from convert.profiles import build_rig, source_mapping
from convert.rig import UNITS_PER_M, bvh_to_camera, camera_to_bvh, check_units, units_for_ratio
from convert.skeleton import JointSet
from convert.solve import solve_exact

# The rig units as guess_bvh_units takes its choices: metres per unit.
_RIG_UNITS = {units: 1.0 / per_m for units, per_m in UNITS_PER_M.items()}


def joint_errors_m(raw_m: np.ndarray, reconstructed_m: np.ndarray) -> np.ndarray:
    """Distance per joint between raw positions (..., S, 3) and reconstructed ones (S, 3).

    Leading axes (bodies) broadcast; NaN where either position is missing.
    """
    raw = np.asarray(raw_m, dtype=np.float64)
    return np.linalg.norm(raw - np.asarray(reconstructed_m, dtype=np.float64), axis=-1)


def _units_of(bvh: Bvh, points_bvh: np.ndarray, joint_set: JointSet,
              reference_m: np.ndarray | None) -> str:
    """``"cm"`` or ``"m"``: the unit nearest (in log) to the file's measured scale.

    Against ``reference_m`` (frames, S, 3) camera-space metres, NaN where
    missing, the scale is the bone length ratio :func:`convert.check.check_bvh`
    measures; without a reference, the skeleton's span
    (:func:`convert.bvh.guess_bvh_units`).
    """
    if reference_m is None:
        guess = guess_bvh_units(bvh, _RIG_UNITS)
        if not guess.span > 0:
            raise ConvertError("the BVH skeleton has no length", path=bvh.path)
        return guess.name
    bones = joint_set.bones
    mapped = np.isfinite(points_bvh[0, :, 0])
    bones = bones[mapped[bones[:, 0]] & mapped[bones[:, 1]]]
    if not len(bones):
        raise ConvertError("no bone of the BVH file joins two joints of the input", path=bvh.path)
    reference = np.asarray(reference_m, dtype=np.float64)
    ratio = scale_ratio(points_bvh, reference, np.isfinite(reference).all(axis=-1), bones, bvh.path)
    return units_for_ratio(ratio)


@dataclass(frozen=True, eq=False)
class BvhReconstruction:
    """A BVH file's motion at the source joints (module docstring).

    ``fps`` is the file's rate (a whole rate when ``Frame Time`` is one
    rounded, as the checker reads it); frame k is at ``times_s[k] = k / fps``
    seconds after the first.  ``units`` are the file's (``"cm"`` or ``"m"``).
    """

    joint_set: JointSet
    times_s: np.ndarray
    positions_m: np.ndarray
    fps: float
    units: str
    path: str | None = None

    @property
    def n_frames(self) -> int:
        return self.times_s.shape[0]

    @classmethod
    def from_bvh(cls, bvh: Bvh, joint_set: JointSet, *, units: str | None = None,
                 reference_m: np.ndarray | None = None) -> "BvhReconstruction":
        """Reconstruct ``bvh``, a dancecap rig of ``joint_set`` (either profile).

        ``units`` ``"cm"``, ``"m"`` or None to detect them: from the bone
        lengths against ``reference_m`` (frames, S, 3) camera-space metres
        (the recording the file was made from, NaN where missing) when given,
        else from the skeleton's span.
        Raises ConvertError when the file is not such a rig, has no frames or
        no positive frame time.
        """
        if units is not None:
            check_units(units)
        if bvh.n_frames == 0:
            raise ConvertError("the BVH file has no frames", path=bvh.path)
        try:
            source, end_source = source_mapping(bvh.skeleton.names, joint_set)
        except ConvertError as exc:
            # Name the file: the mapping only sees joint names.
            raise ConvertError(exc.message, path=exc.path or bvh.path) from None
        fps = file_fps(bvh)
        positions, end_sites = forward_kinematics(bvh)
        points = source_points(positions, end_sites, source, end_source, len(joint_set))
        if units is None:
            units = _units_of(bvh, points, joint_set, reference_m)
        times_s = np.arange(bvh.n_frames, dtype=np.float64) / fps
        return cls(joint_set=joint_set, times_s=times_s, positions_m=bvh_to_camera(points, units),
                   fps=fps, units=units, path=bvh.path)

    def frame_at(self, time_s: float) -> int:
        """The frame nearest ``time_s`` seconds after the first, clamped to the file."""
        return int(np.clip(np.rint(time_s * self.fps), 0, self.n_frames - 1))


class LiveSolver:
    """Per-frame exact solve of one dancer's live joints (module docstring).

    The first ``warmup_frames`` frames with every joint valid give the rig
    (median bone lengths, :func:`convert.profiles.build_rig`); until then
    :meth:`update` returns None.  Afterwards a joint that is not valid in a
    frame holds its last valid position, so the solver always gets a whole
    skeleton.  Not thread-safe: one solver per dancer, called from one thread.
    """

    def __init__(self, joint_set: JointSet, *, profile: str = "motionbuilder", units: str = "cm",
                 rotation_order: str = "ZXY", warmup_frames: int = 30):
        if warmup_frames < 1:
            raise ConvertError(f"warmup_frames must be at least 1, got {warmup_frames}")
        self.joint_set = joint_set
        self.profile = profile
        self.units = units
        self.rotation_order = rotation_order
        self.warmup_frames = int(warmup_frames)
        self.rig = None
        self._warmup: list[np.ndarray] = []
        self._last_m: np.ndarray | None = None
        self._skeleton = None

    @property
    def ready(self) -> bool:
        """True once the rig is built and :meth:`update` returns poses."""
        return self.rig is not None

    def update(self, positions_m: np.ndarray, valid: np.ndarray) -> np.ndarray | None:
        """The reconstructed pose (S, 3) camera-space metres of this frame, or None while warming up.

        ``positions_m`` (S, 3) camera-space metres, ``valid`` (S,) bool (tracked
        or inferred, finite).
        """
        p = np.asarray(positions_m, dtype=np.float64)
        n = len(self.joint_set)
        if p.shape != (n, 3):
            raise ConvertError(f"positions must be ({n}, 3) for joint set "
                               f"{self.joint_set.name!r}, got {p.shape}")
        valid = np.asarray(valid, dtype=bool) & np.isfinite(p).all(axis=-1)
        if self.rig is None:
            if valid.all():
                self._warmup.append(p.copy())
                if len(self._warmup) >= self.warmup_frames:
                    self._build()
                    self._last_m = p.copy()
            if self.rig is None:
                return None
        self._last_m[valid] = p[valid]
        return self._solve(self._last_m)

    def _build(self) -> None:
        self.rig = build_rig(self.joint_set, np.stack(self._warmup), profile=self.profile,
                             units=self.units, rotation_order=self.rotation_order)
        self._warmup.clear()
        rig = self.rig
        # The skeleton a BVH reader would see, parsed once: every frame then goes
        # through the file's own channel layout and forward kinematics.
        text = format_bvh(rig, np.zeros((1, 3)), np.zeros((1, len(rig), 3)), 1.0)
        self._skeleton = parse_bvh(text).skeleton

    def _solve(self, p_m: np.ndarray) -> np.ndarray:
        rig = self.rig
        pose = solve_exact(rig, camera_to_bvh(p_m[None], self.units))
        row = np.concatenate([pose.root_position, pose.euler_deg(rig.rotation_order).reshape(1, -1)],
                             axis=1)
        positions, end_sites = forward_kinematics(Bvh(self._skeleton, 1.0, row))
        points = source_points(positions, end_sites, rig.source, rig.end_source,
                                len(self.joint_set))
        return bvh_to_camera(points[0], self.units)

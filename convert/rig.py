"""The BVH skeleton (rig) a motion is written onto.

A :class:`Rig` is plain data: joint names, a parent table, rest offsets and
End Sites, and for every BVH joint the source (sensor) joint whose position it
sits at.  Builders for the profiles live in :mod:`convert.profiles`; the
solvers (:mod:`convert.solve`) turn source positions into rotations of a rig,
and :mod:`convert.bvh` writes it.

BVH space: Y up, the rest pose faces +Z, right-handed.  Kinect camera space
maps onto it by negating X and Z (the paper's convention; a rotation of 180
degrees about Y, so handedness is kept): see :func:`camera_to_bvh` and its
inverse :func:`bvh_to_camera`.  The units a rig is written in are
:data:`UNITS_PER_M`'s (checked by :func:`check_units`).

A *branch joint* is a zero-length joint (offset 0, same source as its parent)
with exactly one child: where a source joint has several children, each bone
gets its own branch joint so that every bone has its own rotation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from convert.errors import ConvertError
from convert.skeleton import JointSet

UNITS_PER_M = {"cm": 100.0, "m": 1.0}

# Kinect camera space (X to the sensor's left, Y up, Z away) -> BVH space.
CAMERA_TO_BVH = np.diag([-1.0, 1.0, -1.0])


def check_units(units: str) -> str:
    """``units`` if it is one of :data:`UNITS_PER_M`; ConvertError otherwise."""
    if units not in UNITS_PER_M:
        raise ConvertError(f"unknown units {units!r} (choose from {', '.join(UNITS_PER_M)})")
    return units


def camera_to_bvh(p_m: np.ndarray, units: str = "cm") -> np.ndarray:
    """(..., 3) camera-space metres -> BVH space in ``units`` (X and Z negated)."""
    return np.asarray(p_m, dtype=np.float64) * (np.diag(CAMERA_TO_BVH) * UNITS_PER_M[units])


def bvh_to_camera(p_bvh: np.ndarray, units: str) -> np.ndarray:
    """(..., 3) BVH space in ``units`` -> camera-space metres (inverse of :func:`camera_to_bvh`)."""
    return np.asarray(p_bvh, dtype=np.float64) * (np.diag(CAMERA_TO_BVH) / UNITS_PER_M[units])


def units_for_ratio(ratio: float, units_per_m: dict[str, float] = UNITS_PER_M) -> str:
    """The unit whose units per metre are nearest in log to a measured ``ratio``
    (file units per metre); ``units_per_m`` maps unit names to their scale."""
    return min(units_per_m, key=lambda u: abs(np.log(ratio / units_per_m[u])))


@dataclass(frozen=True, eq=False)
class Rig:
    """A BVH hierarchy for one source joint set and profile.

    N joints in depth-first order, which is also the BVH channel order; joint 0
    is the only root.

    - ``names``      (N,) BVH joint names.
    - ``parents``    (N,) int, -1 for the root.
    - ``offsets``    (N, 3) float64 rest offset from the parent, in ``units``.
    - ``end_sites``  (N, 3) float64 End Site offset of each leaf, NaN elsewhere.
    - ``source``     (N,) int, the source joint whose position this joint sits at.
    - ``end_source`` (N,) int, the source joint a leaf's End Site reaches, -1 when
      the End Site only extends the bone (no source joint there).
    - ``rotation_order``: BVH rotation channel order, e.g. ``"ZXY"``.
    """

    joint_set: JointSet
    profile: str
    names: tuple[str, ...]
    parents: np.ndarray
    offsets: np.ndarray
    end_sites: np.ndarray
    source: np.ndarray
    end_source: np.ndarray
    units: str = "cm"
    rotation_order: str = "ZXY"

    def __len__(self) -> int:
        return len(self.names)

    @property
    def scale(self) -> float:
        """Rig units per metre."""
        return UNITS_PER_M[self.units]

    def children(self, joint: int) -> np.ndarray:
        return np.flatnonzero(self.parents == joint)

    @property
    def is_branch(self) -> np.ndarray:
        """(N,) bool: zero-length joints that give one bone of a fork its own rotation."""
        has_parent = self.parents >= 0
        same_source = np.zeros(len(self), bool)
        same_source[has_parent] = self.source[has_parent] == self.source[self.parents[has_parent]]
        return same_source & ~np.any(self.offsets != 0, axis=1)

    @property
    def joint_of_source(self) -> np.ndarray:
        """(S,) the BVH joint that stands for each source joint (-1 if none).

        That is the first joint in depth-first order sitting at the source
        joint (branch joints share their parent's source, and come later)."""
        out = np.full(len(self.joint_set), -1, dtype=np.int64)
        for j in range(len(self) - 1, -1, -1):
            if not self.is_branch[j]:
                out[self.source[j]] = j
        return out

    @property
    def rest_positions(self) -> np.ndarray:
        """(N, 3) joint positions in the rest pose (all rotations zero), in ``units``,
        the root at its offset."""
        out = np.empty((len(self), 3))
        for j, parent in enumerate(self.parents):
            out[j] = self.offsets[j] + (out[parent] if parent >= 0 else 0.0)
        return out

"""Motion as arrays: the data model every layer of dancecap shares.

Shapes, with a concrete example (a 10-second two-dancer Kinect v1 take)::

    positions_m       (frames, bodies, joints, 3)  (300, 2, 20, 3) float32, metres
    states            (frames, bodies, joints)     (300, 2, 20)    int8, NOT_TRACKED/INFERRED/TRACKED
    times_s           (frames,)                    (300,)          float64, device clock, seconds
    body_ids          (frames, bodies)             (300, 2)        uint64, 0 = no body in this slot
    orientations_abs  (frames, bodies, joints, 4)  optional float32 quaternion (x, y, z, w), camera space
    orientations_hier (frames, bodies, joints, 4)  optional float32 quaternion (x, y, z, w), parent space
    floor_planes      (frames, 4)                  optional float32 (A, B, C, D): Ax + By + Cz + D = 0
    gravity           (3,)                         optional float32, sensor accelerometer, in g
    frame_values      {name: (frames,)}            per-frame numbers such as a dataset's action id

Positions are in the sensor's camera space with the Kinect convention: X to
the sensor's left, Y up, Z away from the sensor.  Device coordinates are
converted to this once, at the ``kinect/`` boundary.  A joint that was not
seen is NaN (never zeros) and has state ``NOT_TRACKED``; an orientation that
the sensor did not give is NaN.  Quaternion component order is explained in
:mod:`convert.rotations`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from convert.errors import ConvertError
from convert.skeleton import JointSet

NOT_TRACKED = 0
INFERRED = 1
TRACKED = 2

STATE_NAMES = {NOT_TRACKED: "missing", INFERRED: "inferred", TRACKED: "tracked"}


@dataclass(frozen=True, eq=False)
class Frame:
    """One time step of a motion, as a frame source delivers it.

    The arrays are read-only; shapes as in :class:`Motion` without the frames axis.
    """

    index: int
    time_s: float
    positions_m: np.ndarray
    states: np.ndarray
    body_ids: np.ndarray
    orientations_abs: np.ndarray | None = None
    orientations_hier: np.ndarray | None = None
    floor_plane: np.ndarray | None = None
    values: dict[str, float] = field(default_factory=dict)

    @property
    def tracked_bodies(self) -> np.ndarray:
        """Indices of the body slots holding a dancer in this frame."""
        return np.flatnonzero(self.body_ids != 0)


@dataclass(frozen=True, eq=False)
class Motion:
    """A recording: a joint set, per-frame arrays and metadata (see module docstring).

    ``fps_nominal`` is the sensor's nominal rate; the real timing is ``times_s``.
    ``meta`` holds JSON-able facts about the take (sensor, title, dancer, notes,
    start time, source file, source format, ...).
    """

    joint_set: JointSet
    positions_m: np.ndarray
    states: np.ndarray
    times_s: np.ndarray
    body_ids: np.ndarray
    fps_nominal: float = 30.0
    orientations_abs: np.ndarray | None = None
    orientations_hier: np.ndarray | None = None
    floor_planes: np.ndarray | None = None
    gravity: np.ndarray | None = None
    frame_values: dict[str, np.ndarray] = field(default_factory=dict)
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        self.validate()

    @classmethod
    def from_positions(cls, joint_set: JointSet, positions_m, times_s=None, *, states=None,
                       body_ids=None, fps_nominal: float = 30.0, **kwargs) -> "Motion":
        """Build a motion from positions, deriving what is not given.

        ``positions_m`` is (frames, bodies, joints, 3) or (frames, joints, 3) for
        one body.  Missing ``states`` are TRACKED where the position is finite and
        NOT_TRACKED where it is NaN; missing ``times_s`` are ``index / fps_nominal``;
        missing ``body_ids`` are slot + 1 where the body has any joint, else 0.
        """
        p = np.asarray(positions_m, dtype=np.float32)
        if p.ndim == 3:
            p = p[:, None]
        if p.ndim != 4 or p.shape[-1] != 3:
            raise ConvertError(f"positions must be (frames, bodies, joints, 3), got {p.shape}")
        present = np.isfinite(p).all(axis=-1)
        if states is None:
            states = np.where(present, TRACKED, NOT_TRACKED).astype(np.int8)
        else:
            states = np.asarray(states, dtype=np.int8)
            if states.ndim == 2:
                states = states[:, None]
        if times_s is None:
            times_s = np.arange(p.shape[0], dtype=np.float64) / fps_nominal
        if body_ids is None:
            slots = np.arange(1, p.shape[1] + 1, dtype=np.uint64)
            body_ids = np.where(present.any(axis=2), slots, 0).astype(np.uint64)
        return cls(joint_set, p, states, np.asarray(times_s, dtype=np.float64),
                   np.asarray(body_ids, dtype=np.uint64), fps_nominal=fps_nominal, **kwargs)

    def validate(self) -> None:
        """Check shapes and dtypes; raises ConvertError naming the offending array."""
        p = self.positions_m
        if not isinstance(p, np.ndarray) or p.ndim != 4 or p.shape[-1] != 3:
            raise ConvertError(f"positions_m must be (frames, bodies, joints, 3), got {np.shape(p)}")
        frames, bodies, joints, _ = p.shape
        if joints != len(self.joint_set):
            raise ConvertError(f"positions_m has {joints} joints but joint set "
                               f"{self.joint_set.name!r} has {len(self.joint_set)}")
        expect = {
            "positions_m": ((frames, bodies, joints, 3), np.float32),
            "states": ((frames, bodies, joints), np.int8),
            "times_s": ((frames,), np.float64),
            "body_ids": ((frames, bodies), np.uint64),
            "orientations_abs": ((frames, bodies, joints, 4), np.float32),
            "orientations_hier": ((frames, bodies, joints, 4), np.float32),
            "floor_planes": ((frames, 4), np.float32),
            "gravity": ((3,), np.float32),
        }
        for name, (shape, dtype) in expect.items():
            a = getattr(self, name)
            if a is None:
                continue
            if not isinstance(a, np.ndarray) or a.shape != shape or a.dtype != dtype:
                got = f"{getattr(a, 'shape', '?')} {getattr(a, 'dtype', type(a).__name__)}"
                raise ConvertError(f"{name} must be {shape} {np.dtype(dtype).name}, got {got}")
        for name, a in self.frame_values.items():
            if not isinstance(a, np.ndarray) or a.shape != (frames,):
                raise ConvertError(f"frame value {name!r} must be ({frames},), got {np.shape(a)}")
        if frames > 1 and np.any(np.diff(self.times_s) < 0):
            raise ConvertError("times_s must not decrease")
        if not self.fps_nominal > 0:
            raise ConvertError(f"fps_nominal must be positive, got {self.fps_nominal}")

    @property
    def n_frames(self) -> int:
        return self.positions_m.shape[0]

    @property
    def n_bodies(self) -> int:
        return self.positions_m.shape[1]

    @property
    def frame_time_s(self) -> float:
        """The nominal time between frames."""
        return 1.0 / self.fps_nominal

    @property
    def duration_s(self) -> float:
        """From the first frame to the end of the last one (0 for an empty motion)."""
        if self.n_frames == 0:
            return 0.0
        return float(self.times_s[-1] - self.times_s[0]) + self.frame_time_s

    @property
    def bodies_seen(self) -> int:
        """How many body slots hold a dancer in at least one frame."""
        return int(np.count_nonzero((self.body_ids != 0).any(axis=0))) if self.n_frames else 0

    def frame(self, i: int) -> Frame:
        """Frame ``i`` as read-only views into this motion's arrays."""
        if not -self.n_frames <= i < self.n_frames:
            raise IndexError(f"frame {i} out of range (0..{self.n_frames - 1})")
        i %= self.n_frames

        def view(a):
            if a is None:
                return None
            v = a[i].view()
            v.flags.writeable = False
            return v

        return Frame(index=i, time_s=float(self.times_s[i]), positions_m=view(self.positions_m),
                     states=view(self.states), body_ids=view(self.body_ids),
                     orientations_abs=view(self.orientations_abs),
                     orientations_hier=view(self.orientations_hier),
                     floor_plane=view(self.floor_planes),
                     values={k: float(v[i]) for k, v in self.frame_values.items()})

    def state_fractions(self) -> dict[str, np.ndarray]:
        """Per joint, the fraction of body-frames that are tracked, inferred or missing.

        Only body slots that hold a dancer count (every slot when no dancer was
        ever seen, so an empty take is 100 % missing); returns ``{"tracked":
        (joints,), "inferred": (joints,), "missing": (joints,)}``, each summing
        to 1 per joint (all zero for a take without frames).
        """
        occupied = self.body_ids != 0
        if not occupied.any():
            occupied = np.ones_like(occupied, dtype=bool)
        s = self.states[occupied]
        total = max(s.shape[0], 1)
        return {STATE_NAMES[value]: np.count_nonzero(s == value, axis=0) / total
                for value in (TRACKED, INFERRED, NOT_TRACKED)}

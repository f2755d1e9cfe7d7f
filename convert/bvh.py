"""Reading BVH files into arrays, forward kinematics, and writing BVH files.

Parsing returns plain data (:class:`Bvh`, holding a :class:`BvhSkeleton`);
turning it into joint positions is a separate, vectorised step
(:func:`forward_kinematics`, :func:`bvh_to_motion`).  Shapes, with a concrete
example (CMU ``131_01.bvh``: 31 joints, 96 channels, 994 frames)::

    names            (joints,)             31 joint names, file (depth-first) order
    parents          (joints,)      (31,)   int64, -1 for a ROOT
    offsets          (joints, 3)    (31, 3) float64, file units, in the parent's frame
    end_sites        (joints, 3)    (31, 3) float64, End Site OFFSET of the joint, NaN if none
    channel_index    (joints, 6)    (31, 6) int64 column into ``motion`` for Xposition,
                                            Yposition, Zposition, Xrotation, Yrotation,
                                            Zrotation; -1 where the joint lacks that channel
    rotation_orders  (joints,)              the order of the joint's rotation channels
                                            in the file, e.g. "ZXY" (see convert.rotations)
    motion           (frames, channels)     (994, 96) float64, as written (degrees, file units)

Accepted input: ``HIERARCHY``, one or more ``ROOT``s, ``JOINT``, ``End Site``,
``OFFSET``, ``CHANNELS`` (0 to 6 distinct channels, position channels on any
joint), ``MOTION``, ``Frames:``, ``Frame Time:``; keywords in any letter case;
LF, CRLF or CR line ends; tabs or spaces; braces on their own line or after a
joint name; blank lines anywhere; a UTF-8 byte order mark.  A joint name with
spaces has them joined by underscores, as Blender's importer does, so that
names stay single tokens; a name is then checked by :func:`joint_name_problem`
(printable, any script, no braces), the rule the writer applies too.  A joint
may have at most one End Site (the array has one slot per joint).

The file is untrusted: it is read only if it is a regular file, and no
further than its size (:func:`convert.fileio.read_input`); numbers are plain
ASCII decimals (no ``1_000``, no full-width digits, no inf or nan, nothing
beyond float range); ``Frame Time`` lies in :data:`MIN_FRAME_TIME_S` to
:data:`MAX_FRAME_TIME_S`; every walk over the hierarchy is iterative, so any
depth is read, walked and written.

Anything else raises :class:`~convert.errors.ConvertError` with the file and
line: ``walk.bvh:12: OFFSET needs 3 numbers, got 2``.  A file cut off in its
motion block (fewer frame lines than ``Frames:``, the last one perhaps cut
mid-row) is refused too, unless it is read with ``strict=False``: then its
complete frames are kept and ``report`` is told, in one line naming the file
and line, how many (a file cut inside its HIERARCHY is refused either way).

Units: a BVH file does not say its length unit.  :func:`guess_bvh_units`
infers it from the skeleton's span (one of :data:`BVH_UNITS`), so that a file
in centimetres or CMU's units is not read as a giant; :func:`bvh_to_motion`
takes the scale.  :func:`read_bvh` takes the unit (``units=``) or guesses it,
keeps it in ``Bvh.units``, and refuses, at their line, values no skeleton has
in it: a bone beyond :data:`MAX_BONE_M`, a position beyond
:data:`MAX_POSITION_M`, a rotation beyond :data:`MAX_ANGLE_DEG`; and a
``Frames:`` count more than the file's bytes can hold, before anything is
allocated for it.

Writing (:func:`format_bvh`, :func:`write_bvh`) takes a
:class:`~convert.rig.Rig` and per-frame root positions and Euler angles, and
formats the motion block with array operations (an hour at 30 fps in a
fraction of a second; ``benchmarks/bench_bvh_write.py``).
"""

from __future__ import annotations

import io
import os
import re
import warnings
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable

import numpy as np

from convert.errors import ConvertError, OutputExists, located
from convert.fileio import atomic_write, read_input
from convert.limits import MAX_FRAME_TIME_S, MIN_FRAME_TIME_S
from convert.motion import TRACKED, Motion
from convert.parallel import thread_imap
from convert.rig import Rig, units_for_ratio
from convert.rotations import c_euler_to_quat, c_quat_apply, c_quat_multiply
from convert.skeleton import JointSet

# Where non-fatal findings go: a callable taking one line that names the file.
Report = Callable[[str], None]

CHANNEL_NAMES = ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")
_CHANNEL_SLOT = {name.lower(): slot for slot, name in enumerate(CHANNEL_NAMES)}

_LINE_END = re.compile(rb"\r\n|\r|\n")
_BOM = b"\xef\xbb\xbf"
# A decimal number as BVH writers print it: ASCII digits only (Python's float()
# also takes "1_000", full-width and other Unicode digits); no inf, nan, hex.
_NUMBER = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?\Z")
_COUNT = re.compile(r"[0-9]+\Z")

# Values no skeleton has, in metres once the file's unit is known: a bone
# (a joint's OFFSET from its parent, an End Site) longer than MAX_BONE_M, or a
# position (a root's OFFSET, a position channel) further than MAX_POSITION_M
# from the origin (a stage, a field; a BVH origin need not be a sensor's) is a
# damaged file, not a dancer.
MAX_BONE_M = 20.0
MAX_POSITION_M = 1000.0
# A rotation channel beyond this has lost its precision (float64 spacing
# 1e-7 degrees here) and cannot come from a solver or a sensor.
MAX_ANGLE_DEG = 1e9
# The longest joint name accepted (and so written).
MAX_NAME_CHARS = 256


@dataclass(frozen=True, eq=False)
class BvhSkeleton:
    """A BVH hierarchy (see the module docstring for the shapes).

    Joints are in file order, which is depth-first, so every parent comes
    before its children.  ``channel_index`` numbers the columns of the motion
    block; a joint's channels in file order are :meth:`channels`.
    """

    names: tuple[str, ...]
    parents: np.ndarray
    offsets: np.ndarray
    end_sites: np.ndarray
    channel_index: np.ndarray
    rotation_orders: tuple[str, ...]

    @property
    def n_joints(self) -> int:
        return len(self.names)

    @property
    def n_channels(self) -> int:
        return int(np.count_nonzero(self.channel_index >= 0))

    @property
    def n_end_sites(self) -> int:
        return int(np.count_nonzero(np.isfinite(self.end_sites[:, 0])))

    def channels(self, joint: int) -> list[str]:
        """Joint ``joint``'s channel names in the order the file lists them."""
        row = self.channel_index[joint]
        slots = [s for s in np.argsort(row, kind="stable") if row[s] >= 0]
        return [CHANNEL_NAMES[s] for s in slots]

    def joint_set(self, name: str = "bvh") -> JointSet:
        """The hierarchy as a :class:`JointSet` (left/right paired by name)."""
        return JointSet.custom(name, self.names, self.parents)


@dataclass(frozen=True, eq=False)
class Bvh:
    """A parsed BVH file: its skeleton and its motion block as written.

    ``motion`` is (frames, channels) float64; ``frame_time_s`` is the file's
    ``Frame Time`` (seconds per frame); ``path`` is where it was read from, if
    anywhere; ``units`` the length unit it was read in (given or guessed, see
    :func:`read_bvh`), None for a Bvh not read from text.
    """

    skeleton: BvhSkeleton
    frame_time_s: float
    motion: np.ndarray
    path: str | None = None
    units: BvhUnits | None = None

    @property
    def n_frames(self) -> int:
        return self.motion.shape[0]


def read_bvh(path: str | os.PathLike, *, strict: bool = True, report: Report | None = None,
             units: str | None = None) -> Bvh:
    """Read and parse the BVH file at ``path``.

    ``strict=False`` keeps the complete frames of a file cut off in its
    motion block and passes one line saying so to ``report`` (module
    docstring); by default such a file is refused.  ``units`` (a key of
    :data:`BVH_UNITS`) is the file's length unit; by default it is guessed
    (:func:`guess_bvh_units`).  Either way the result's ``units`` holds it,
    and bones and positions beyond :data:`MAX_BONE_M` and :data:`MAX_POSITION_M`
    in it are refused at their line.
    """
    return _parse(read_input(path), os.fspath(path), strict, report, _known_units(units, path))


def parse_bvh(text: str | bytes, path: str | os.PathLike | None = None, *, strict: bool = True,
              report: Report | None = None, units: str | None = None) -> Bvh:
    """Parse BVH ``text``; ``path`` only names the source in errors and in the result.

    ``strict``, ``report`` and ``units`` as in :func:`read_bvh`.
    """
    data = text.encode("utf-8") if isinstance(text, str) else bytes(text)
    return _parse(data, None if path is None else os.fspath(path), strict, report,
                  _known_units(units, path))


def _known_units(units: str | None, path: str | os.PathLike | None) -> str | None:
    if units is not None and units not in BVH_UNITS:
        raise ConvertError(f"unknown BVH units {units!r} (known: {', '.join(BVH_UNITS)})", path=path)
    return units


def forward_kinematics(bvh: Bvh) -> tuple[np.ndarray, np.ndarray]:
    """World positions of every joint and End Site, in the file's units.

    Returns ``(positions, end_sites)``, both (frames, joints, 3) float64;
    ``end_sites[:, j]`` is NaN where joint j has no End Site.

    A joint's rotation is the product of its rotation channels in the order
    they appear (intrinsic, see :mod:`convert.rotations`).  Its translation
    from the parent is its OFFSET, unless it has position channels: then, as in
    Blender's importer, the channel values replace the OFFSET entirely (an
    absent position channel counts as 0).  So a ROOT with position channels
    sits at the channel values, and its OFFSET is ignored.
    """
    sk = bvh.skeleton
    frames = bvh.n_frames
    motion = bvh.motion
    # Components first: positions (joints, 3, frames), rotations (4, frames),
    # each component one contiguous array; returned as (frames, joints, 3) views.
    pos = np.empty((sk.n_joints, 3, frames))
    ends = np.full((sk.n_joints, 3, frames), np.nan)
    # World rotations (None: the identity) are kept until the last child has used them.
    rot_world: dict[int, np.ndarray | None] = {}
    waiting = np.bincount(sk.parents[sk.parents >= 0], minlength=sk.n_joints)
    for j in range(sk.n_joints):
        index = sk.channel_index[j]
        if np.any(index[:3] >= 0):
            local = np.zeros((3, frames))
            for axis in np.flatnonzero(index[:3] >= 0):
                local[axis] = motion[:, index[axis]]
        else:
            local = sk.offsets[j][:, None]
        rot_local = joint_rotations(bvh, j)
        parent = sk.parents[j]
        if parent < 0:
            pos[j] = local
            rot = rot_local
        else:
            parent_rot = rot_world[parent]
            pos[j] = pos[parent] + (local if parent_rot is None else c_quat_apply(parent_rot, local))
            rot = parent_rot if rot_local is None else \
                rot_local if parent_rot is None else c_quat_multiply(parent_rot, rot_local)
            waiting[parent] -= 1
            if not waiting[parent]:
                del rot_world[parent]
        if np.isfinite(sk.end_sites[j, 0]):
            end = sk.end_sites[j][:, None]
            ends[j] = pos[j] + (end if rot is None else c_quat_apply(rot, end))
        if waiting[j]:
            rot_world[j] = rot
    return pos.transpose(2, 0, 1), ends.transpose(2, 0, 1)


def joint_rotations(bvh: Bvh, joint: int) -> np.ndarray | None:
    """(4, frames) components-first xyzw rotation of ``joint`` relative to its parent,
    from its rotation channels (intrinsic, in file order); None without any."""
    sk = bvh.skeleton
    order = sk.rotation_orders[joint]
    if not order:
        return None
    columns = [sk.channel_index[joint, 3 + "XYZ".index(axis)] for axis in order]
    return c_euler_to_quat(bvh.motion[:, columns].T, order)


_FK_CHUNK_FRAMES = 8192


def bvh_to_motion(bvh: Bvh, *, scale: float = 1.0) -> Motion:
    """One-body :class:`Motion` of the BVH's joints (not its End Sites).

    Positions are forward kinematics in metres = file units x ``scale`` (the
    file's metres per unit, see :func:`guess_bvh_units`), in the file's own
    axes (a Y-up BVH stays Y-up; there is no sensor to face).
    Frame i is at ``i * frame_time_s``; every joint is TRACKED.
    """
    if not bvh.frame_time_s > 0:
        raise ConvertError(f"Frame Time must be positive to make a motion, got {bvh.frame_time_s}",
                           path=bvh.path)
    frames = bvh.n_frames
    positions_m = np.empty((frames, 1, bvh.skeleton.n_joints, 3), dtype=np.float32)
    # A chunk of frames at a time: forward kinematics' float64 temporaries stay small.
    for start in range(0, frames, _FK_CHUNK_FRAMES):
        stop = min(start + _FK_CHUNK_FRAMES, frames)
        positions, _ = forward_kinematics(replace(bvh, motion=bvh.motion[start:stop]))
        positions_m[start:stop, 0] = positions * scale
    return Motion.from_positions(
        bvh.skeleton.joint_set(), positions_m,
        np.arange(frames, dtype=np.float64) * bvh.frame_time_s,
        states=np.full(positions_m.shape[:3], TRACKED, dtype=np.int8),
        fps_nominal=1.0 / bvh.frame_time_s,
        meta={"format": "bvh", "source": bvh.path, "sensor": "bvh"})


# Metres per unit of the length units a BVH file may use.  "cmu" is the CMU
# motion capture database's (mocap.cs.cmu.edu FAQ: (1.0 / 0.45) * 2.54 / 100
# metres per ASF unit), which its BVH conversions keep.
BVH_UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": 0.0254, "cmu": 1.0 / 0.45 * 2.54 / 100.0}
BVH_UNIT_NAMES = {"m": "metres", "cm": "centimetres", "mm": "millimetres", "in": "inches",
                  "cmu": "CMU motion capture units"}
# A dancer's span: the longest chain of bones from one end of the skeleton to
# another (hand to foot), which no pose changes.  Measured 1.84-2.53 m on the
# BVH files in the shared data (CMU's in its units) and on dancecap's own
# output; the units differ by a factor of 2.2 or more, so any adult is nearest
# the right one.
NOMINAL_SPAN_M = 2.2


@dataclass(frozen=True)
class BvhUnits:
    """The length unit of a BVH file and what it was judged from.

    ``name`` is a key of :data:`BVH_UNITS`, ``metres_per_unit`` its scale;
    ``span`` is the skeleton's span in file units (the longest chain of bones
    between two of its ends, End Sites included, see :func:`skeleton_span`),
    0 when the skeleton has no size to judge by.
    """

    name: str
    metres_per_unit: float
    span: float

    @property
    def span_m(self) -> float:
        return self.span * self.metres_per_unit

    def finding(self) -> str:
        """The guess and what it rests on, for the user: ``units look like
        centimetres (skeleton 248 cm end to end along its bones); read as such``."""
        title = BVH_UNIT_NAMES.get(self.name, self.name)
        if not self.span > 0:
            return f"units unknown (the skeleton has no size); read as {title}"
        size = f"{self.span:.0f}" if self.span >= 100 else f"{self.span:.3g}"
        size += " units" if self.name == "cmu" else f" {self.name}"
        if self.name not in ("m", "cm", "mm"):
            size += f" = {self.span_m:.2f} m"
        return f"units look like {title} (skeleton {size} end to end along its bones); read as such"


def guess_bvh_units(bvh: Bvh, choices: dict[str, float] = BVH_UNITS) -> BvhUnits:
    """The unit of ``choices`` (name -> metres per unit) that makes the skeleton's
    span nearest :data:`NOMINAL_SPAN_M` (in log); the first unit of one metre when
    the skeleton has no size."""
    span = skeleton_span(bvh)
    if not span > 0:
        name = next((n for n, scale in choices.items() if scale == 1.0), next(iter(choices)))
        return BvhUnits(name, choices[name], 0.0)
    name = units_for_ratio(span / NOMINAL_SPAN_M, {n: 1.0 / m for n, m in choices.items()})
    return BvhUnits(name, choices[name], span)


def skeleton_span(bvh: Bvh) -> float:
    """The longest chain of bones between two ends of the skeleton, in file units.

    A bone is a joint's OFFSET, or for a joint with position channels (which
    replace its OFFSET) the median length of its channel translation; End
    Sites are bones too, roots' OFFSETs are not.  Every pose of the skeleton
    has the same span.
    """
    sk = bvh.skeleton
    bone = np.linalg.norm(sk.offsets, axis=1)
    for j in np.flatnonzero(np.any(sk.channel_index[:, :3] >= 0, axis=1)):
        columns = sk.channel_index[j, :3][sk.channel_index[j, :3] >= 0]
        if bvh.n_frames:
            bone[j] = np.median(np.linalg.norm(bvh.motion[:, columns], axis=1))
    bone[sk.parents < 0] = 0.0
    end = np.where(np.isfinite(sk.end_sites[:, 0]),
                   np.linalg.norm(np.nan_to_num(sk.end_sites), axis=1), 0.0)
    # Children follow their parents, so one backward pass sees every subtree
    # whole: below[j] is the longest chain down from j, and the span the
    # longest two chains below any one joint, joined there.
    below = end.copy()
    span = 0.0
    children = _children(sk.parents)
    for j in range(sk.n_joints - 1, -1, -1):
        chains = sorted([end[j], *(bone[c] + below[c] for c in children[j])], reverse=True)
        below[j] = chains[0]
        span = max(span, chains[0] + (chains[1] if len(chains) > 1 else 0.0))
    return float(span)


class _Tokens:
    """The header as whitespace-separated tokens, read lazily line by line.

    Tokens know their line; :meth:`rest_of_line` takes what is left on the
    current line, for keywords whose arguments fill the line (names, OFFSET,
    CHANNELS).  :attr:`offset` is where the next unread line starts.
    """

    def __init__(self, data: bytes, path: str | None):
        self._data = data
        self._path = path
        self._ends = _LINE_END.finditer(data)
        self._pending: list[str] = []
        self.offset = 0
        self.line = 0

    def error(self, message: str) -> ConvertError:
        """An error at the current line."""
        return ConvertError(message, path=self._path, line=max(1, self.line))

    def next(self, expected: str) -> str:
        """The next token; at the end of the file, an error saying ``expected``."""
        while not self._pending:
            if not self._next_line():
                raise self.error(f"unexpected end of file, expected {expected}")
        return self._pending.pop()

    def rest_of_line(self) -> list[str]:
        rest = self._pending[::-1]
        self._pending = []
        return rest

    def push(self, token: str) -> None:
        """Put ``token`` back to be read next."""
        self._pending.append(token)

    def _next_line(self) -> bool:
        if self.offset >= len(self._data):
            return False
        start = self.offset
        end = next(self._ends, None)
        if end is None:
            stop = self.offset = len(self._data)
        else:
            stop, self.offset = end.span()
        self.line += 1
        self._pending = [_decode(t) for t in reversed(self._data[start:stop].split())]
        return True


def _decode(token: bytes) -> str:
    try:
        return token.decode("utf-8")
    except UnicodeDecodeError:
        return token.decode("latin-1")


def _number(tokens: _Tokens, text: str, what: str) -> float:
    if not _NUMBER.match(text):
        raise tokens.error(f"{what}: {text!r} is not a number")
    value = float(text)
    if not np.isfinite(value):
        raise tokens.error(f"{what}: {text!r} is out of range")
    return value


def _expect(tokens: _Tokens, keyword: str) -> None:
    token = tokens.next(repr(keyword))
    if token.lower() != keyword.lower():
        raise tokens.error(f"expected {keyword!r}, got {token!r}")


def _name_line(tokens: _Tokens, keyword: str) -> str:
    """A joint name: the rest of the line, without an opening brace at its end."""
    words = tokens.rest_of_line()
    if words and words[-1] == "{":
        words.pop()
        tokens.push("{")
    if not words:
        raise tokens.error(f"{keyword} without a name")
    name = "_".join(words)
    problem = joint_name_problem(name)
    if problem:
        raise tokens.error(f"joint name {name!r} {problem}")
    return name


def joint_name_problem(name: str) -> str | None:
    """Why ``name`` cannot be a BVH joint name, or None when it can.

    A name is one word of printable characters (any script: ``LHüfte`` is
    fine, and is written as UTF-8), without braces, at most
    :data:`MAX_NAME_CHARS` long.  Read and written by the same rule, so the
    writer takes every name the reader accepted.
    """
    if not name:
        return "is empty"
    if len(name) > MAX_NAME_CHARS:
        return f"is {len(name)} characters long, more than {MAX_NAME_CHARS}"
    if any(c.isspace() for c in name):
        return "has a space in it (a name is one word)"
    if not name.isprintable():
        return "has a control or other unprintable character in it"
    if "{" in name or "}" in name:
        return "has a brace in it"
    return None


class _Joint:
    __slots__ = ("index", "name", "line", "has_offset", "has_channels", "has_children")

    def __init__(self, index: int, name: str, line: int):
        self.index = index
        self.name = name
        self.line = line
        self.has_offset = False
        self.has_channels = False
        self.has_children = False


def _parse(data: bytes, path: str | None, strict: bool = True, report: Report | None = None,
           units: str | None = None) -> Bvh:
    if data.startswith(_BOM):
        data = data[len(_BOM):]
    tokens = _Tokens(data, path)
    if re.fullmatch(rb"\s*", data):
        raise ConvertError("empty file", path=path, line=1)
    first = tokens.next("HIERARCHY")
    if first.lower() != "hierarchy":
        raise tokens.error(f"not a BVH file: expected 'HIERARCHY', got {first!r}")

    names: list[str] = []
    seen_names: set[str] = set()   # a list lookup would make a file of many joints quadratic
    parents: list[int] = []
    offsets: list[list[float]] = []
    end_sites: dict[int, list[float]] = {}
    # Where each OFFSET was read, to locate a value found absurd once the unit is known.
    offset_lines: list[int] = []
    end_lines: dict[int, int] = {}
    channel_index: list[list[int]] = []
    orders: list[str] = []
    open_joints: list[_Joint] = []
    n_channels = 0

    while True:
        top = open_joints[-1] if open_joints else None
        expected = "'ROOT' or 'MOTION'" if top is None else f"'}}' closing joint {top.name!r}"
        token = tokens.next(expected)
        word = token.lower()
        if word in ("root", "joint"):
            if (word == "root") != (top is None):
                raise tokens.error(f"{token} {'inside' if top else 'outside'} a joint; expected {expected}")
            if top is not None:
                _require_header(tokens, top, token)
                top.has_children = True
            name = _name_line(tokens, token)
            if name in seen_names:
                raise tokens.error(f"joint name {name!r} is used twice")
            line = tokens.line
            _expect(tokens, "{")
            open_joints.append(_Joint(len(names), name, line))
            names.append(name)
            seen_names.add(name)
            parents.append(-1 if top is None else top.index)
            offsets.append([0.0, 0.0, 0.0])
            offset_lines.append(line)
            channel_index.append([-1] * 6)
            orders.append("")
        elif top is None:
            if word == "motion":
                if not names:
                    raise tokens.error("MOTION before any ROOT")
                break
            raise tokens.error(f"expected {expected}, got {token!r}")
        elif word == "offset":
            if top.has_offset:
                raise tokens.error(f"second OFFSET in joint {top.name!r}")
            offsets[top.index] = _offset(tokens)
            offset_lines[top.index] = tokens.line
            top.has_offset = True
        elif word == "channels":
            if top.has_channels:
                raise tokens.error(f"second CHANNELS in joint {top.name!r}")
            if top.has_children:
                raise tokens.error(f"CHANNELS of joint {top.name!r} after its children")
            channel_index[top.index], orders[top.index] = _channels(tokens, n_channels)
            n_channels += sum(c >= 0 for c in channel_index[top.index])
            top.has_channels = True
        elif word == "end":
            _require_header(tokens, top, "End Site")
            site = tokens.rest_of_line()
            if site and site[-1] == "{":
                site.pop()
                tokens.push("{")
            if not site or site[0].lower() != "site":
                raise tokens.error(f"expected 'End Site', got {' '.join([token, *site])!r}")
            if top.index in end_sites:
                raise tokens.error(f"second End Site in joint {top.name!r} (one per joint is supported)")
            _expect(tokens, "{")
            _expect(tokens, "OFFSET")
            end_sites[top.index] = _offset(tokens)
            end_lines[top.index] = tokens.line
            _expect(tokens, "}")
            top.has_children = True
        elif word == "}":
            _require_header(tokens, top, "'}'")
            open_joints.pop()
        elif word == "motion":
            raise tokens.error(f"MOTION inside joint {top.name!r}: missing '}}' for the joint "
                               f"opened at line {top.line}")
        else:
            raise tokens.error(f"unknown keyword {token!r} in joint {top.name!r} (expected OFFSET, "
                               "CHANNELS, JOINT, End Site or '}')")
    if tokens.rest_of_line():
        raise tokens.error("unexpected text after MOTION")

    frames = _frames_line(tokens)
    # Forward kinematics makes (frames, joints, 3) arrays whether or not the
    # joints have channels; a file must spend at least a byte on each.
    if frames * len(names) > len(data):
        raise tokens.error(f"Frames: {frames} of {len(names)} joints is more than a file of "
                           f"{len(data)} bytes can hold")
    frame_time_s = _frame_time_line(tokens)
    motion_line = tokens.line + 1
    motion = _motion(data, tokens.offset, frames, n_channels, motion_line, path, strict, report)

    end_array = np.full((len(names), 3), np.nan)
    for j, offset in end_sites.items():
        end_array[j] = offset
    skeleton = BvhSkeleton(tuple(names), np.asarray(parents, dtype=np.int64),
                           np.asarray(offsets, dtype=np.float64).reshape(-1, 3), end_array,
                           np.asarray(channel_index, dtype=np.int64).reshape(-1, 6), tuple(orders))
    bvh = Bvh(skeleton, frame_time_s, motion, path)
    if units is None:
        # A file's absurd values make an absurd span (inf at worst): the check
        # below refuses them, so their overflow here says nothing new.
        with np.errstate(over="ignore", invalid="ignore"):
            found = guess_bvh_units(bvh)
    else:
        with np.errstate(over="ignore", invalid="ignore"):
            found = BvhUnits(units, BVH_UNITS[units], skeleton_span(bvh))
    _check_values(bvh, found, offset_lines, end_lines, data, tokens.offset, motion_line)
    return replace(bvh, units=found)


def _check_values(bvh: Bvh, units: BvhUnits, offset_lines: list[int], end_lines: dict[int, int],
                  data: bytes, start: int, first_line: int) -> None:
    """ConvertError at the first OFFSET or channel value no skeleton has, in ``units``.

    Bones within :data:`MAX_BONE_M` and positions within :data:`MAX_POSITION_M`
    once scaled to metres; rotations within :data:`MAX_ANGLE_DEG`.  One
    comparison per array; located only on failure.
    """
    sk = bvh.skeleton
    path = bvh.path
    read_as = f"read as {BVH_UNIT_NAMES.get(units.name, units.name)}"
    root = sk.parents < 0
    # Position channels replace a joint's OFFSET (forward_kinematics): such an OFFSET is unused.
    used = ~np.any(sk.channel_index[:, :3] >= 0, axis=1)
    offsets_m = np.where(used[:, None], np.abs(sk.offsets) * units.metres_per_unit, 0.0)
    for values_m, limit_m, lines, what in (
            (np.where(root[:, None], 0.0, offsets_m), MAX_BONE_M, offset_lines, "OFFSET"),
            (np.where(root[:, None], offsets_m, 0.0), MAX_POSITION_M, offset_lines, "OFFSET"),
            (np.abs(np.nan_to_num(sk.end_sites)) * units.metres_per_unit, MAX_BONE_M, end_lines,
             "End Site OFFSET")):
        far = np.flatnonzero(np.any(values_m > limit_m, axis=1))
        if far.size:
            j = int(far[0])
            kind = "a position" if limit_m == MAX_POSITION_M else "a bone"
            raise ConvertError(f"{what} of joint {sk.names[j]!r}: {values_m[j].max():.3g} m {read_as}, "
                               f"beyond the {limit_m:g} m of {kind} in any skeleton", path=path,
                               line=lines[j])
    if not bvh.n_frames:
        return
    has = sk.channel_index >= 0
    for slots, bound, unit in ((slice(0, 3), MAX_POSITION_M / units.metres_per_unit, "length"),
                               (slice(3, 6), MAX_ANGLE_DEG, "angle")):
        columns = np.sort(sk.channel_index[:, slots][has[:, slots]])
        if not columns.size:
            continue
        far = _first_beyond(bvh.motion, columns, bound)
        if far is None:
            continue
        frame, k = far
        column = int(columns[k])
        joint, slot = (int(i) for i in np.argwhere(sk.channel_index == column)[0])
        value = float(bvh.motion[frame, column])
        if unit == "length":
            why = (f"{abs(value) * units.metres_per_unit:.3g} m {read_as}, beyond the "
                   f"{MAX_POSITION_M:g} m any dancer is from the origin")
        else:
            why = f"beyond the {MAX_ANGLE_DEG:g} degrees any rotation channel holds"
        raise ConvertError(f"value {column} (joint {sk.names[joint]!r} {CHANNEL_NAMES[slot]}): "
                           f"{value:g} is {why}", path=path,
                           line=_frame_line(data[start:], first_line, frame),
                           where=f"frame {frame}")


def _first_beyond(motion: np.ndarray, columns: np.ndarray, bound: float,
                  chunk_frames: int = 8192) -> tuple[int, int] | None:
    """(frame, index into ``columns``) of the first value beyond ``bound`` in magnitude, or None.

    Looked at a chunk of frames at a time: an hour's motion needs no copy of itself.
    """
    for start in range(0, len(motion), chunk_frames):
        values = np.abs(motion[start:start + chunk_frames, columns])
        if values.max() > bound:
            frame, k = (int(i) for i in np.argwhere(values > bound)[0])
            return start + frame, k
    return None


def _frame_line(block: bytes, first_line: int, frame: int) -> int:
    """The line of the motion block holding frame ``frame`` (0-based; blank lines skipped)."""
    seen = -1
    for line, text in enumerate(_LINE_END.split(block), start=first_line):
        if text.strip():
            seen += 1
            if seen == frame:
                return line
    return first_line


def _require_header(tokens: _Tokens, joint: _Joint, before: str) -> None:
    for present, keyword in ((joint.has_offset, "OFFSET"), (joint.has_channels, "CHANNELS")):
        if not present:
            raise tokens.error(f"joint {joint.name!r} has no {keyword} before {before}")


def _offset(tokens: _Tokens) -> list[float]:
    values = tokens.rest_of_line()
    if len(values) != 3:
        raise tokens.error(f"OFFSET needs 3 numbers, got {len(values)}")
    return [_number(tokens, v, "OFFSET") for v in values]


def _channels(tokens: _Tokens, first_column: int) -> tuple[list[int], str]:
    """A CHANNELS line: the joint's 6-slot index map and its rotation order."""
    words = tokens.rest_of_line()
    if not words or not _COUNT.match(words[0]):
        raise tokens.error(f"CHANNELS needs a count, got {' '.join(words[:1])!r}")
    count = int(words[0])
    names = words[1:]
    if len(names) != count:
        raise tokens.error(f"CHANNELS {count} lists {len(names)} channels")
    index = [-1] * 6
    order = ""
    for column, name in enumerate(names, start=first_column):
        slot = _CHANNEL_SLOT.get(name.lower())
        if slot is None:
            raise tokens.error(f"bad channel name {name!r} (expected one of {', '.join(CHANNEL_NAMES)})")
        if index[slot] >= 0:
            raise tokens.error(f"channel {name!r} listed twice")
        index[slot] = column
        if slot >= 3:
            order += "XYZ"[slot - 3]
    return index, order


def _labelled_value(tokens: _Tokens, label: str) -> str:
    """The value after ``label`` (e.g. 'frames:'), also when written without a space."""
    words = tokens.rest_of_line()
    text = " ".join(words)
    match = re.fullmatch(label + r"\s*(\S+)", text, flags=re.IGNORECASE)
    if match is None:
        wanted = {"frames:": "Frames: <count>", r"frame\s+time:": "Frame Time: <seconds>"}[label]
        raise tokens.error(f"expected {wanted!r}, got {text!r}")
    return match.group(1)


def _frames_line(tokens: _Tokens) -> int:
    tokens.push(tokens.next("'Frames:'"))
    value = _labelled_value(tokens, "frames:")
    if not _COUNT.match(value):
        raise tokens.error(f"Frames: {value!r} is not a whole number")
    return int(value)


def _frame_time_line(tokens: _Tokens) -> float:
    tokens.push(tokens.next("'Frame Time:'"))
    seconds = _number(tokens, _labelled_value(tokens, r"frame\s+time:"), "Frame Time")
    if not MIN_FRAME_TIME_S <= seconds <= MAX_FRAME_TIME_S:
        raise tokens.error(f"Frame Time {seconds:g} s is outside {MIN_FRAME_TIME_S:g} to "
                           f"{MAX_FRAME_TIME_S:g} s per frame")
    return seconds


def _motion(data: bytes, start: int, frames: int, channels: int, first_line: int,
            path: str | None, strict: bool = True, report: Report | None = None) -> np.ndarray:
    """The motion block (``data`` from ``start``) as (frames, channels) float64, validated.

    The block is converted by numpy a chunk of lines at a time into one
    array; only if that fails, or the shape or values are wrong, is it
    looked at again: a cut-off block is kept up to its last complete frame
    when not ``strict``; otherwise the block is read line by line to find
    the first bad line.
    """
    values = _rows(data, start, channels, frames)
    if values is not None and len(values) == frames:
        return values
    block = data[start:]  # past here the file is cut short or bad: a copy costs nothing new
    if b"\r" in block:
        block = block.replace(b"\r\n", b"\n").replace(b"\r", b"\n")
    if channels == 0 and not block.strip():
        return np.zeros((frames, 0))
    if not strict and frames and channels:
        kept = _complete_frames(block, frames, channels, first_line, path, report)
        if kept is not None:
            return kept
    return _motion_by_line(block, frames, channels, first_line, path)


# Bytes of motion block numpy converts at a time (cut at a line end).
_CHUNK_BYTES = 1 << 22


def _rows(data: bytes, start: int, channels: int, max_rows: int) -> np.ndarray | None:
    """The rows of ``data[start:]``: (rows <= max_rows, channels) float64, or None if numpy
    fails on a chunk, or finds rows of another width, values not finite or more rows.

    The array is allocated once, for no more rows than the bytes can hold
    (a value and a blank each); chunks are converted into it.
    """
    if not (channels and max_rows):
        return None
    capacity = min(max_rows, (len(data) - start + 1) // (2 * channels))
    out = np.empty((capacity, channels))
    row = 0
    while start < len(data):
        end = data.find(b"\n", min(start + _CHUNK_BYTES, len(data)))
        end = len(data) if end < 0 else end + 1
        chunk = data[start:end]
        start = end
        if b"\r" in chunk:
            chunk = chunk.replace(b"\r\n", b"\n").replace(b"\r", b"\n")
        if chunk.isspace():
            continue
        try:
            values = np.loadtxt(io.BytesIO(chunk), dtype=np.float64, comments=None, ndmin=2)
        except ValueError:
            return None
        if values.shape[1] != channels or row + len(values) > capacity:
            return None
        if not np.isfinite(values).all():
            return None
        out[row:row + len(values)] = values
        row += len(values)
    return out[:row]


# What is left of a number cut anywhere: a sign, digits, a point, an exponent mark.
_NUMBER_START = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]*)?(?:[eE][+-]?[0-9]*)?\Z")


def _complete_frames(block: bytes, frames: int, channels: int, first_line: int,
                     path: str | None, report: Report | None) -> np.ndarray | None:
    """The complete frames of a motion block cut off before its end, reported; None
    when the block is not simply cut off (a bad line, too many lines), so that the
    line-by-line reader names the fault.

    A frame is complete when its line ends with a line end: in a file that
    stops early, the last line without one may have lost values or digits.
    """
    last_end = block.rfind(b"\n")
    tail = block[last_end + 1:]
    complete = block[:last_end + 1]
    if tail.strip():
        words = [_decode(w) for w in tail.split()]
        cut_row = len(words) <= channels and all(_NUMBER.match(w) for w in words[:-1]) and (
            _NUMBER_START.match(words[-1]))
        if not cut_row:
            return None
        end_line = first_line + block.count(b"\n")
    else:
        end_line = first_line + complete.rstrip().count(b"\n")
    values = _rows(complete, 0, channels, frames) if complete.strip() else np.zeros((0, channels))
    if values is None or values.shape[0] >= frames:
        return None
    if values.shape[0] == 0:
        raise ConvertError(f"the file ends before its first complete frame (of {frames})",
                           path=path, line=end_line)
    if report is not None:
        report(located(f"the file ends after {values.shape[0]} of {frames} frames: loaded the "
                       "complete ones", path=path, line=end_line))
    return values


def _motion_by_line(block: bytes, frames: int, channels: int, first_line: int,
                    path: str | None) -> np.ndarray:
    """The slow path: the first bad line's error (``where`` is the 0-based frame), or the values."""
    rows: list[list[float]] = []
    last_line = first_line - 1
    for line, text in enumerate(block.split(b"\n"), start=first_line):
        words = [_decode(w) for w in text.split()]
        if not words:
            continue
        last_line = line
        where = f"frame {len(rows)}"
        if len(rows) == frames:
            raise ConvertError(f"more motion lines than 'Frames: {frames}'", path=path, line=line)
        if len(words) != channels:
            raise ConvertError(f"{len(words)} values, expected {channels} (one per channel)",
                               path=path, line=line, where=where)
        for column, word in enumerate(words):
            if not _NUMBER.match(word):
                raise ConvertError(f"value {column}: {word!r} is not a number",
                                   path=path, line=line, where=where)
            if not np.isfinite(float(word)):
                raise ConvertError(f"value {column}: {word!r} is out of range",
                                   path=path, line=line, where=where)
        rows.append([float(w) for w in words])
    if len(rows) < frames:
        raise ConvertError(f"file ends after {len(rows)} of {frames} frames ('Frames: {frames}')",
                           path=path, line=max(1, last_line))
    return np.array(rows, dtype=np.float64).reshape(frames, channels)


# --- writing ------------------------------------------------------------------------------------

# Rows per formatting block: small enough to stay in cache, large enough to
# keep numpy's per-call overhead small.
_BLOCK_ROWS = 2000
# The largest magnitude the digit tables below can print (four groups of three).
_MAX_VALUE = 1e12


def _word(text: str) -> int:
    """Up to 4 ASCII characters as a little-endian uint32, NUL-padded in front."""
    return int.from_bytes(text.encode("ascii").rjust(4, b"\0"), "little")


# Numbers are assembled from 4-byte words looked up in these tables: an
# integer group of three digits, signed and unpadded when it leads the number
# (_INT_LEAD[negative, group]) or zero-padded below it (_INT_PAD); the six
# decimals as ".ddd" and "ddd " (the trailing space separates values).  The
# NUL padding is squeezed out at the end, so each value costs a few array
# operations instead of a Python format call.
_INT_LEAD = np.array([[_word(sign + str(i)) for i in range(1000)] for sign in ("", "-")],
                     dtype=np.uint32)
_INT_PAD = np.array([_word(f"{i:03d}") for i in range(1000)], dtype=np.uint32)
_DECIMALS_HI = np.array([_word(f".{i:03d}") for i in range(1000)], dtype=np.uint32)
_DECIMALS_LO = np.array([int.from_bytes(f"{i:03d} ".encode("ascii"), "little") for i in range(1000)],
                        dtype=np.uint32)


def _format_rows(values: np.ndarray) -> bytes:
    """(rows, columns) finite float64 -> ``%.6f`` text, space-separated, one LF-ended line per row.

    Rounds to 6 decimals like ``%.6f`` (the integer part is split off first so
    that only the fraction is scaled); a value that rounds to zero prints as
    ``0.000000``, never ``-0.000000``.  Magnitudes must be below 1e12.
    """
    rows, columns = values.shape
    magnitude = np.abs(values)
    whole = np.floor(magnitude)
    decimals = np.rint((magnitude - whole) * 1e6)
    carry = decimals >= 1e6
    whole += carry
    decimals -= carry * 1e6
    whole_i = whole.astype(np.int64)
    decimals_i = decimals.astype(np.int64)
    negative = ((values < 0) & ((whole_i > 0) | (decimals_i > 0))).view(np.uint8)
    top = int(whole_i.max()) if whole_i.size else 0
    groups = (len(str(top)) + 2) // 3
    words = np.empty((rows, columns, groups + 2), dtype=np.uint32)
    if groups == 1:
        words[..., 0] = _INT_LEAD[negative, whole_i]
    else:
        rest = whole_i
        for g in range(groups):
            rest, group = np.divmod(rest, 1000)
            word = np.where(rest == 0, _INT_LEAD[negative, group], _INT_PAD[group])
            if g:
                word[whole_i < 1000 ** g] = 0  # above the number's leading group
            words[..., groups - 1 - g] = word
    high, low = np.divmod(decimals_i, 1000)
    words[..., -2] = _DECIMALS_HI[high]
    words[..., -1] = _DECIMALS_LO[low]
    text = words.view(np.uint8).reshape(rows, -1)
    text[:, -1] = ord("\n")
    return text[text != 0].tobytes()


def _format_offset(offset: np.ndarray) -> str:
    return " ".join("0.000000" if s == "-0.000000" else s for s in (f"{v:.6f}" for v in offset))


def _hierarchy(rig: Rig) -> list[str]:
    """The HIERARCHY lines of ``rig``; ConvertError unless the joints are depth-first.

    Walked with an explicit stack, so a hierarchy of any depth is written."""
    rotations = " ".join(f"{axis}rotation" for axis in rig.rotation_order)
    roots = np.flatnonzero(rig.parents < 0)
    if roots.tolist() != [0]:
        raise ConvertError(f"a rig needs joint 0 as its only root, got roots {roots.tolist()}")
    for name in rig.names:
        problem = joint_name_problem(name)
        if problem:
            raise ConvertError(f"joint name {name!r} cannot be written to BVH: it {problem}")
    children = _children(rig.parents)
    lines = ["HIERARCHY"]
    order: list[int] = []
    # (joint, depth, opening): a joint is visited twice, to open it and, after
    # its children, to close it.
    stack = [(0, 0, True)]
    while stack:
        j, depth, opening = stack.pop()
        tab = "\t" * depth
        if not opening:
            if np.isfinite(rig.end_sites[j]).all():
                lines.extend([f"{tab}\tEnd Site", f"{tab}\t{{",
                              f"{tab}\t\tOFFSET {_format_offset(rig.end_sites[j])}", f"{tab}\t}}"])
            lines.append(f"{tab}}}")
            continue
        order.append(j)
        name = rig.names[j]
        if depth == 0:
            lines.extend([f"ROOT {name}", "{", f"\tOFFSET {_format_offset(rig.offsets[j])}",
                          f"\tCHANNELS 6 Xposition Yposition Zposition {rotations}"])
        else:
            lines.extend([f"{tab}JOINT {name}", f"{tab}{{",
                          f"{tab}\tOFFSET {_format_offset(rig.offsets[j])}",
                          f"{tab}\tCHANNELS 3 {rotations}"])
        stack.append((j, depth, False))
        stack.extend((c, depth + 1, True) for c in reversed(children[j]))
    if order != list(range(len(rig))):
        raise ConvertError("rig joints are not in depth-first order (the BVH channel order)")
    return lines


def _children(parents: np.ndarray) -> list[list[int]]:
    """Each joint's children in index order, from a parent table (-1 for a root)."""
    children: list[list[int]] = [[] for _ in range(len(parents))]
    for j, parent in enumerate(parents.tolist()):
        if parent >= 0:
            children[parent].append(j)
    return children


def _bvh_chunks(rig: Rig, root_position: np.ndarray, euler_deg: np.ndarray, frame_time_s: float):
    """The file as byte chunks: the header (UTF-8), then blocks of motion lines (ASCII).

    Everything is validated before the first chunk, so a caller writing the
    chunks never leaves half a file for bad input.
    """
    root_position = np.asarray(root_position, dtype=np.float64)
    euler_deg = np.asarray(euler_deg, dtype=np.float64)
    frames = root_position.shape[0] if root_position.ndim == 2 else -1
    if root_position.shape != (frames, 3):
        raise ConvertError(f"root_position must be (frames, 3), got {root_position.shape}")
    if euler_deg.shape != (frames, len(rig), 3):
        raise ConvertError(f"euler_deg must be ({frames}, {len(rig)}, 3) for this rig, "
                           f"got {euler_deg.shape}")
    frame_time_s = float(frame_time_s)
    if not (np.isfinite(frame_time_s) and frame_time_s > 0):
        raise ConvertError(f"frame time must be a positive number of seconds, got {frame_time_s}")
    angles = euler_deg.reshape(frames, 3 * len(rig))
    # One reduction per array for the common case (NaN fails the comparison too);
    # locate only on failure.
    for values, first_column in ((root_position, 0), (angles, 3)):
        if values.size and not np.abs(values).max() < _MAX_VALUE:
            frame, column = np.argwhere(~(np.abs(values) < _MAX_VALUE))[0]
            column += first_column
            joint = 0 if column < 6 else (column - 3) // 3
            raise ConvertError(f"frame {frame}: joint {rig.names[joint]!r}: cannot write value "
                               f"{values[frame, column - first_column]} (not finite or too large)")
    header = _hierarchy(rig)
    # '#' keeps trailing zeros: always 10 significant digits, so 1/30 s stays exact to 1e-10.
    header += ["MOTION", f"Frames: {frames}", f"Frame Time: {frame_time_s:#.10g}"]
    yield ("\n".join(header) + "\n").encode("utf-8")
    # Blocks of whole motion lines, joined only as they are formatted.  numpy
    # releases the GIL in the array operations, so blocks format in parallel;
    # only a few run ahead of the writer, so the text of the whole file is
    # never in memory at once.
    blocks = [(root_position[start:start + _BLOCK_ROWS], angles[start:start + _BLOCK_ROWS])
              for start in range(0, frames, _BLOCK_ROWS)]
    yield from thread_imap(_format_block, blocks, frames)


def _format_block(block: tuple[np.ndarray, np.ndarray]) -> bytes:
    root, angles = block
    return _format_rows(np.concatenate([root, angles], axis=1))


def format_bvh(rig: Rig, root_position: np.ndarray, euler_deg: np.ndarray,
               frame_time_s: float) -> str:
    """The BVH text of a motion on ``rig``.

    ``root_position`` (frames, 3) is the root's position in rig units, BVH
    space; ``euler_deg`` (frames, N, 3) the joints' rotations in degrees, each
    triple in the rig's ``rotation_order`` (the channel order, see
    :mod:`convert.rotations`); ``frame_time_s`` seconds per frame.  The root
    has 6 channels (position, then rotations), every other joint 3.  Values
    are printed with 6 decimals, the frame time with 10 significant digits;
    tabs indent, lines end with LF.  Raises ConvertError for wrong shapes,
    non-finite values, names with spaces or a rig not in depth-first order.
    """
    return b"".join(_bvh_chunks(rig, root_position, euler_deg, frame_time_s)).decode("utf-8")


def write_bvh(path: str | os.PathLike, rig: Rig, root_position: np.ndarray, euler_deg: np.ndarray,
              frame_time_s: float, *, overwrite: bool = False) -> None:
    """Write :func:`format_bvh`'s text to ``path`` atomically (:func:`convert.fileio.atomic_write`).

    ``path`` is never left half-written, and gets the permissions a plain
    ``open()`` would give it.  An existing file is replaced only with
    ``overwrite=True``; otherwise OutputExists.  Any I/O failure is a
    ConvertError naming the file.
    """
    path = Path(path)
    if not overwrite and path.exists():
        raise OutputExists("already exists", path=path)
    chunks = _bvh_chunks(rig, root_position, euler_deg, frame_time_s)
    header = next(chunks)  # validates the input before any file is created
    try:
        with atomic_write(path, overwrite=overwrite) as f:
            f.write(header)
            for chunk in chunks:
                f.write(chunk)
    except OSError as exc:
        raise ConvertError(f"cannot write: {exc.strerror or exc}", path=path) from None

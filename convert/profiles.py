"""Rig builders: a source joint set and a take -> a :class:`~convert.rig.Rig`.

Two profiles (:data:`PROFILES`):

``motionbuilder`` (the default)
    HumanIK joint names, so that MotionBuilder characterises the skeleton in
    one step, and a clean T-pose rest (Y up, facing +Z, the left arm along +X,
    the right along -X, legs straight down, feet forward).  Known joint sets
    only; the structures are the tables below (:data:`_MOTIONBUILDER`).
``kinect``
    A BVH joint named exactly like each source joint and sitting at it, rest
    pose from the take; works for any joint set.

Both give every bone its own rotation: where a source joint has several
children at different points (a fork), each child bone gets a *branch joint*
(offset 0, same source as its parent, one child; see :mod:`convert.rig`), so a
solver can match every bone direction exactly.  Where a fork's children all
sit at one point, one bone direction serves them all and no branch is needed.

Offsets are median bone lengths over the take (observed samples only, see
:func:`build_rig`) times the unit scale, along the profile's rest directions.
Every leaf gets an End Site along its bone: at the source joint it stands for
when the profile names one (``end_source``, e.g. Kinect v1 HandLeft as the End
Site of LeftHand), else :data:`END_SITE_FRACTION` of the leaf's bone length
further on.

Kinect v1 in the motionbuilder profile follows the structure of CMU's
MotionBuilder-friendly BVH release::

    Hips (HipCenter)
      LHipJoint (branch) - LeftUpLeg (HipLeft) - LeftLeg (KneeLeft)
          - LeftFoot (AnkleLeft) - LeftToeBase (FootLeft) - End Site
      RHipJoint ... likewise
      LowerBack (branch) - Spine (Spine)
          Neck (ShoulderCenter) - Head (Head) - End Site
          LeftShoulder (clavicle, at ShoulderCenter) - LeftArm (ShoulderLeft)
              - LeftForeArm (ElbowLeft) - LeftHand (WristLeft) - End Site (HandLeft)
          RightShoulder ... likewise

Spine's three children all sit at ShoulderCenter, so Spine has one bone
direction (the solver takes its twist from the shoulder line) and needs no
branch.  The hips are offset along +-X only (no downward component): the
LHipJoint/RHipJoint branches rotate to the sensor's real hip direction.

Kinect v2 uses the same scheme: SpineBase=Hips, SpineMid=Spine,
SpineShoulder=Spine1, Neck=Neck, Head=Head, HandLeft=LeftHandMiddle1 (the hand
joint is the middle of the palm, where the middle finger's base is the closest
HumanIK node) with HandTipLeft its End Site, ThumbLeft=LeftHandThumb1 with an
End Site along the thumb.  The wrist is a fork (hand, thumb), so LeftHand gets
the branch joints LHandMiddleJoint and LHandThumbJoint.  The clavicles hang
from Spine, not Spine1, and sit at SpineShoulder, exactly as they do at
ShoulderCenter for v1: Spine's children (Spine1 and both clavicles) then all
sit at SpineShoulder (one bone direction), Spine1's one child is Neck, and
each clavicle has its own real bone to the shoulder, so every bone is matched
exactly without zero-length clavicles.  Hanging them from Spine1 would need
zero-length clavicles at SpineShoulder (also exact, but HumanIK would see
clavicles without length).

NiTE2 has no hip centre and nothing between TORSO and NECK: TORSO is the
root, named Hips, with the branches LHipJoint, RHipJoint and LowerBack; the
one torso bone TORSO-NECK ends in Spine (Spine=NECK, as HumanIK requires a
Spine).  NECK is a fork (head, two shoulders), so Neck, LeftShoulder and
RightShoulder are zero-length branch joints at NECK hanging from Spine, and
Head=HEAD hangs from Neck: the HumanIK chain Hips-Spine-Neck-Head with the
clavicles on the spine, every bone with its own rotation.  (A zero-length
Spine at TORSO with Neck at NECK would leave Spine with three children, which
a branch joint may not have.)  The feet (LEFT_FOOT) are leaves with an End
Site down along the shin (NiTE2 has no toe).

In the kinect profile the branch joint for the bone from fork P to child C is
named ``P_C`` (e.g. ``HipCenter_HipLeft``); the rest pose takes bone
directions from one reference frame of the take (the earliest in which every
joint was observed, else the one with most observed joints), in BVH space.

:func:`source_mapping` and :func:`identify_rig` invert the builders for a
BVH read back from a file; they use the same tables.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from convert.errors import ConvertError
from convert.rig import UNITS_PER_M, Rig, camera_to_bvh, check_units
from convert.rotations import check_rotation_order
from convert.skeleton import JOINT_SETS, KINECT_V1, KINECT_V2, NITE2, JointSet

PROFILES = ("motionbuilder", "kinect")

# An End Site without a source joint extends its leaf's bone by this fraction
# of the bone's length (half a head, half a foot, half a thumb).
END_SITE_FRACTION = 0.5

# Rest directions in BVH space (Y up, facing +Z, the dancer's left is +X).
_UP, _DOWN, _LEFT, _RIGHT, _FORWARD = (0, 1, 0), (0, -1, 0), (1, 0, 0), (-1, 0, 0), (0, 0, 1)


@dataclass(frozen=True, eq=False)
class _Table:
    """One (joint set, profile) structure; N BVH joints in depth-first order.

    ``directions`` (N, 3) are unit rest directions of the offsets (zero for
    branch joints and the root), or None when the rest pose comes from the take.
    """

    names: tuple[str, ...]
    parents: np.ndarray
    source: np.ndarray
    end_source: np.ndarray
    directions: np.ndarray | None


def _leg(side: str, short: str, hip: str, knee: str, ankle: str, foot: str | None, direction):
    """Rows (name, parent, source, rest direction) of one leg; None marks a branch."""
    rows = [(f"{short}HipJoint", "Hips", None, None),
            (f"{side}UpLeg", f"{short}HipJoint", hip, direction),
            (f"{side}Leg", f"{side}UpLeg", knee, _DOWN),
            (f"{side}Foot", f"{side}Leg", ankle, _DOWN)]
    if foot is not None:
        rows.append((f"{side}ToeBase", f"{side}Foot", foot, _FORWARD))
    return rows


def _arm(side: str, parent: str, centre: str | None, shoulder: str, elbow: str, wrist: str,
         direction):
    """Rows of one arm; ``centre`` None makes the clavicle a branch at its parent's source."""
    return [(f"{side}Shoulder", parent, centre, None if centre is None else _UP),
            (f"{side}Arm", f"{side}Shoulder", shoulder, direction),
            (f"{side}ForeArm", f"{side}Arm", elbow, direction),
            (f"{side}Hand", f"{side}ForeArm", wrist, direction)]


def _v1_rows():
    rows = [("Hips", None, "HipCenter", None)]
    rows += _leg("Left", "L", "HipLeft", "KneeLeft", "AnkleLeft", "FootLeft", _LEFT)
    rows += _leg("Right", "R", "HipRight", "KneeRight", "AnkleRight", "FootRight", _RIGHT)
    rows += [("LowerBack", "Hips", None, None), ("Spine", "LowerBack", "Spine", _UP),
             ("Neck", "Spine", "ShoulderCenter", _UP), ("Head", "Neck", "Head", _UP)]
    rows += _arm("Left", "Spine", "ShoulderCenter", "ShoulderLeft", "ElbowLeft", "WristLeft", _LEFT)
    rows += _arm("Right", "Spine", "ShoulderCenter", "ShoulderRight", "ElbowRight", "WristRight",
                 _RIGHT)
    return rows, {"LeftHand": "HandLeft", "RightHand": "HandRight"}


def _v2_rows():
    rows = [("Hips", None, "SpineBase", None)]
    rows += _leg("Left", "L", "HipLeft", "KneeLeft", "AnkleLeft", "FootLeft", _LEFT)
    rows += _leg("Right", "R", "HipRight", "KneeRight", "AnkleRight", "FootRight", _RIGHT)
    rows += [("LowerBack", "Hips", None, None), ("Spine", "LowerBack", "SpineMid", _UP),
             ("Spine1", "Spine", "SpineShoulder", _UP), ("Neck", "Spine1", "Neck", _UP),
             ("Head", "Neck", "Head", _UP)]
    for side, short, direction in (("Left", "L", _LEFT), ("Right", "R", _RIGHT)):
        rows += _arm(side, "Spine", "SpineShoulder", f"Shoulder{side}", f"Elbow{side}",
                     f"Wrist{side}", direction)
        # The thumb rests parallel to the X axis, as HumanIK's T-stance asks.
        rows += [(f"{short}HandMiddleJoint", f"{side}Hand", None, None),
                 (f"{side}HandMiddle1", f"{short}HandMiddleJoint", f"Hand{side}", direction),
                 (f"{short}HandThumbJoint", f"{side}Hand", None, None),
                 (f"{side}HandThumb1", f"{short}HandThumbJoint", f"Thumb{side}", direction)]
    return rows, {"LeftHandMiddle1": "HandTipLeft", "RightHandMiddle1": "HandTipRight"}


def _nite2_rows():
    rows = [("Hips", None, "TORSO", None)]
    rows += _leg("Left", "L", "LEFT_HIP", "LEFT_KNEE", "LEFT_FOOT", None, _LEFT)
    rows += _leg("Right", "R", "RIGHT_HIP", "RIGHT_KNEE", "RIGHT_FOOT", None, _RIGHT)
    rows += [("LowerBack", "Hips", None, None), ("Spine", "LowerBack", "NECK", _UP),
             ("Neck", "Spine", None, None), ("Head", "Neck", "HEAD", _UP)]
    rows += _arm("Left", "Spine", None, "LEFT_SHOULDER", "LEFT_ELBOW", "LEFT_HAND", _LEFT)
    rows += _arm("Right", "Spine", None, "RIGHT_SHOULDER", "RIGHT_ELBOW", "RIGHT_HAND", _RIGHT)
    return rows, {}


_MOTIONBUILDER = {KINECT_V1.name: _v1_rows, KINECT_V2.name: _v2_rows, NITE2.name: _nite2_rows}
_TABLES: dict[tuple[str, str], _Table] = {}


def _table_from_rows(joint_set: JointSet, rows, end_rows: dict[str, str]) -> _Table:
    names = tuple(row[0] for row in rows)
    index = {name: i for i, name in enumerate(names)}
    parents = np.array([-1 if parent is None else index[parent] for _, parent, _, _ in rows])
    source = np.empty(len(rows), dtype=np.int64)
    directions = np.zeros((len(rows), 3))
    for j, (_, _, src, direction) in enumerate(rows):
        # A branch joint (no source of its own) sits at its parent's source.
        source[j] = source[parents[j]] if src is None else joint_set.index(src)
        if direction is not None:
            directions[j] = direction
    end_source = np.full(len(rows), -1, dtype=np.int64)
    for name, src in end_rows.items():
        end_source[index[name]] = joint_set.index(src)
    return _Table(names, parents, source, end_source, directions)


def _kinect_table(joint_set: JointSet) -> _Table:
    """Source names, and a branch joint ``P_C`` for each bone of a fork P."""
    if len(joint_set.roots) != 1:
        raise ConvertError(f"joint set {joint_set.name!r} has {len(joint_set.roots)} roots; "
                           "a rig needs exactly one")
    names: list[str] = []
    parents: list[int] = []
    source: list[int] = []

    def add(name: str, parent: int, src: int) -> int:
        names.append(name)
        parents.append(parent)
        source.append(src)
        return len(names) - 1

    # Depth-first; an item is (joint, BVH parent, the fork it leaves or -1).
    stack = [(int(joint_set.roots[0]), -1, -1)]
    while stack:
        j, parent, fork = stack.pop()
        if fork >= 0:
            parent = add(f"{joint_set.names[fork]}_{joint_set.names[j]}", parent, fork)
        me = add(joint_set.names[j], parent, j)
        children = joint_set.children(j)
        is_fork = j if len(children) > 1 else -1
        # Reversed, so that children come off the stack in index order.
        stack.extend((int(c), me, is_fork) for c in children[::-1])
    if len(set(names)) != len(names):
        raise ConvertError(f"joint set {joint_set.name!r}: branch joint names clash with joint "
                           "names (a joint is called 'Parent_Child')")
    return _Table(tuple(names), np.asarray(parents), np.asarray(source, dtype=np.int64),
                  np.full(len(names), -1, dtype=np.int64), None)


def _table(joint_set: JointSet, profile: str) -> _Table:
    if profile not in PROFILES:
        raise ConvertError(f"unknown profile {profile!r} (known: {', '.join(PROFILES)})")
    known = JOINT_SETS.get(joint_set.name) == joint_set
    key = (joint_set.name, profile)
    if known and key in _TABLES:
        return _TABLES[key]
    if profile == "kinect":
        table = _kinect_table(joint_set)
    elif known:
        table = _table_from_rows(joint_set, *_MOTIONBUILDER[joint_set.name]())
    else:
        raise ConvertError(f"profile 'motionbuilder' needs a known joint set "
                           f"({', '.join(JOINT_SETS)}), not {joint_set.name!r}; "
                           "use profile 'kinect' for other skeletons")
    if known:
        _TABLES[key] = table
    return table


def build_rig(joint_set: JointSet, positions_m: np.ndarray, *, profile: str = "motionbuilder",
              units: str = "cm", rotation_order: str = "ZXY", valid: np.ndarray | None = None) -> Rig:
    """The rig of one dancer's take.

    ``positions_m`` (frames, joints, 3) float, Kinect camera space, metres,
    finite (gaps already filled); ``valid`` (frames, joints) bool marks the
    observed samples (default: all).  A bone's length is its median over the
    frames where both ends were observed (over all frames if there are none).
    ``units`` is ``"cm"`` or ``"m"``; ``rotation_order`` a BVH channel order
    such as ``"ZXY"``.  Raises ConvertError for bad shapes, non-finite
    positions, an unknown profile, units or order, and for the motionbuilder
    profile with a joint set it has no table for.
    """
    table = _table(joint_set, profile)
    check_units(units)
    order = check_rotation_order(rotation_order)
    p = np.asarray(positions_m, dtype=np.float64)
    if p.ndim != 3 or p.shape[1:] != (len(joint_set), 3):
        raise ConvertError(f"positions for joint set {joint_set.name!r} must be "
                           f"(frames, {len(joint_set)}, 3), got {p.shape}")
    if p.shape[0] == 0:
        raise ConvertError("cannot build a rig from a take without frames")
    if not np.isfinite(p).all():
        raise ConvertError("positions must be finite (fill the gaps first)")
    if valid is None:
        valid = np.ones(p.shape[:2], dtype=bool)
    else:
        valid = np.asarray(valid, dtype=bool)
        if valid.shape != p.shape[:2]:
            raise ConvertError(f"valid must be {p.shape[:2]}, got {valid.shape}")

    # Lengths do not depend on the axes: measured in metres, then scaled.
    scale = UNITS_PER_M[units]
    parent_source = np.where(table.parents >= 0, table.source[table.parents], table.source)
    lengths = scale * _median_lengths(p, valid, parent_source, table.source)
    if table.directions is None:
        directions = _take_directions(p, valid, parent_source, table.source)
    else:
        directions = table.directions
    offsets = directions * lengths[:, None]

    end_sites = np.full((len(table.names), 3), np.nan)
    leaves = np.setdiff1d(np.arange(len(table.names)), table.parents)
    for j in leaves:
        if table.end_source[j] >= 0:
            length = scale * _median_lengths(p, valid, table.source[j:j + 1],
                                             table.end_source[j:j + 1])[0]
        else:
            length = END_SITE_FRACTION * lengths[j]
        direction = directions[j]
        if not length > 0 or not np.any(direction):
            # A lone root, or a bone that never had length: a short stub upwards.
            direction, length = np.array(_UP, float), 0.05 * UNITS_PER_M[units]
        end_sites[j] = direction * length
    return Rig(joint_set=joint_set, profile=profile, names=table.names,
               parents=table.parents.astype(np.int64), offsets=offsets, end_sites=end_sites,
               source=table.source.copy(), end_source=table.end_source.copy(), units=units,
               rotation_order=order)


def _median_lengths(p: np.ndarray, valid: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(bones,) median |p[:, b] - p[:, a]| over frames where both ends are valid."""
    out = np.zeros(len(a))
    # One bone at a time: a (frames, bones, 3) difference of an hour-long take
    # would cost hundreds of MB.  A bone from a joint to itself (a branch
    # joint) has length 0.
    for k in np.flatnonzero(a != b):
        bone = p[:, b[k]] - p[:, a[k]]
        # Per component: contiguous for the components-first arrays resample_body gives.
        length = np.sqrt(bone[:, 0] ** 2 + bone[:, 1] ** 2 + bone[:, 2] ** 2)
        observed = length[valid[:, a[k]] & valid[:, b[k]]]
        out[k] = np.median(observed if observed.size else length)
    return out


def _take_directions(p_m: np.ndarray, valid: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(bones, 3) unit bone directions in BVH space in the reference frame (zero for zero-length bones)."""
    counts = valid.sum(axis=1)
    reference = int(np.argmax(counts))  # the earliest frame with the most observed joints
    p = camera_to_bvh(p_m[reference], "m")
    bone = p[b] - p[a]
    norm = np.linalg.norm(bone, axis=-1, keepdims=True)
    return np.divide(bone, norm, out=np.zeros_like(bone), where=norm > 1e-12)


def identify_rig(names) -> tuple[JointSet, str]:
    """The known joint set and profile whose rig has these BVH joint names.

    ``names`` are in file order, as :func:`convert.bvh.read_bvh` gives them.
    Raises ConvertError when the names are not those of a rig dancecap builds.
    """
    names = tuple(names)
    for joint_set in JOINT_SETS.values():
        for profile in PROFILES:
            if _table(joint_set, profile).names == names:
                return joint_set, profile
    raise ConvertError(f"not a dancecap skeleton: joints {', '.join(names[:4])}... match no "
                       f"profile ({', '.join(PROFILES)}) of {', '.join(JOINT_SETS)}")


def guess_joint_set(names) -> JointSet:
    """The known joint set a dancecap BVH with these joint names was made from."""
    return identify_rig(names)[0]


def source_mapping(names, joint_set: JointSet, *, path=None) -> tuple[np.ndarray, np.ndarray]:
    """(source (N,), end_source (N,)) int64 for the BVH joint ``names`` of a rig
    built from ``joint_set`` by either profile, as in :class:`~convert.rig.Rig`.

    Raises ConvertError, naming the BVH file ``path``, when the names are not
    those of such a rig.
    """
    names = tuple(names)
    for profile in PROFILES:
        try:
            table = _table(joint_set, profile)
        except ConvertError:
            continue
        if table.names == names:
            return table.source.copy(), table.end_source.copy()
    raise ConvertError(f"the BVH joints are not a dancecap rig of joint set {joint_set.name!r}",
                       path=path)

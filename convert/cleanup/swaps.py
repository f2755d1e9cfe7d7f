"""Left/right label swaps undone: the whole body, then each pair of limbs.

A Kinect labels every body as if it faced the sensor.  When a dancer turns
her back to it, every left/right pair trades labels within a frame, and the
torso's facing direction (from the shoulder and hip lines and the up axis)
seems to flip by about 180 degrees in 33 ms, which no body does.  Limbs
crossing in the sensor's view (legs in a turn) trade labels on their own.

Method.  Each swap is a two-state path over the take, "labels as recorded"
or "labels mirrored", chosen by dynamic programming (Viterbi); first for the
torso (shoulders and hips, whose labels are the whole body's: every joint is
mirrored with them), then for each pair of limbs below it (the arms from the
elbows, the legs from the knees) against the torso so labelled.  The costs:

- a *switch cost* between consecutive frames where the joints are seen: how
  much better the recorded labels continue the previous frame than the
  mirrored ones, from each joint (a Cauchy term ``log(1 + (d / s)^2)`` of its
  distance ``d`` to the previous frame's joint, the scale ``s`` growing with
  the time between the frames, so that a long gap costs nothing either way
  and resets continuity), plus, for the torso, its turn between the frames
  against its turn if mirrored; a negative switch cost is a swap's edge.  A
  change of labels also costs ``SWITCH_PRIOR`` while the sensor tracks the
  body (nothing across a gap, after which a sensor labels it afresh);
- a small *cost of mirroring* each frame, which places each stretch that
  continuity alone cannot (after a long gap, at the start): the sensor's
  labels are believed by default; a torso whose recorded labels face away
  from the sensor (more than ``AWAY_LIMIT_DEG``) is a dancer's true back,
  since a Kinect's swap makes a back look like a front; feet point forward,
  so feet pointing against the recorded facing favour mirroring.  For a pair
  of limbs, the bones that attach them (hip to knee, shoulder to elbow) keep
  their lengths only with the right labels.

Only the path's *switches* need continuity, so a full turn stays one
continuous turn: the stretch facing away is mirrored back, the stretches
facing the sensor are kept, and a genuine turn recorded with the right
labels has no edge to undo.  The path costs one scalar pass per pass (about
25 ms for an hour's 108,000 frames); everything else is vectorised, in
chunks of frames to bound memory.

Measured (``tests/test_cleanup_swaps.py``).  On the real recordings of
``../shared/data`` (MSRC-12, PRECOG, UTKinect, MSR Action3D, Labanotation,
KERAAL: all facing the sensor) the recorded facing stays within 76 degrees of
the sensor and never turns more than 90 degrees in a frame, and the feet
point along it in 84-100 % of the frames (the feet's reliability): no swap is
found there.  The bundled demo take (CMU salsa made Kinect-like with its true
labels: half its frames face away, spins of up to 20 degrees a frame) is left
as it is; with its labels mirrored wherever it faces away, as a Kinect's,
every frame comes back, the follow's first stretch (facing away from the
first frame) placed by the feet.  The simulator's streams (its four
profiles x four motions x eight seeds: whole-body swaps while facing away,
limbs swapped where they cross in the sensor's view, drop-outs, lost frames)
come back with every frame's labels right.
"""

from __future__ import annotations

import numpy as np

from convert.cleanup import StepReport, Track
from convert.motion import INFERRED
from convert.skeleton import JointSet

STEP = "swaps"

# How far a tracked joint may disagree with itself one frame later, at rest (metres): above
# the jitter of every recording in the table (7-32 mm RMS; 115 mm in MSR Action3D
# is its outliers, which the Cauchy terms cap).
POSITION_NOISE_M = 0.04
# An INFERRED joint is the sensor's guess (often pulled toward the torso): this much more.
INFERRED_NOISE_M = 0.10
# How fast the continuity scale grows with the time between two frames (m/s): a limb's
# typical speed in dance, not its peak, so that a gap of a second or more (2+ m) costs
# nothing either way.
JOINT_SPEED_M_S = 2.0
# The torso's facing noise (degrees) and how fast it may turn (degrees per second): three
# turns a second, above a dancer's fastest pirouettes (the demo's salsa spins reach 600).
FACING_NOISE_DEG = 20.0
TURN_RATE_DEG_S = 1080.0
# A torso whose recorded labels face further than this from the sensor (degrees) is the
# dancer's true back: a Kinect's swap makes a back look like a front (within 76 degrees of
# the sensor in every real recording here).
AWAY_LIMIT_DEG = 110.0
# Costs of mirroring one frame, in the units of the Cauchy terms (one term ~ 2-4 at a swap's
# edge): small, so that one clear edge (~ 10-60) outweighs minutes of them.  Mirrored is the
# sensor's labels doubted (SWAP_PRIOR), a torso whose recorded labels face away believed
# (AWAY_COST), feet believed, per unit of their mean cosine with the recorded facing
# (FOOT_WEIGHT: in the real recordings they point along it in 84-100 % of the frames).
SWAP_PRIOR = 0.001
AWAY_COST = 0.1
FOOT_WEIGHT = 0.02
# A foot shorter than this on the floor plane (metres) points nowhere.
FOOT_MIN_M = 0.02
# The cost of a change of labels while the sensor tracks the body, and the gap (in the take's
# median frame intervals) after which the sensor relabels from scratch, so that a change
# there costs nothing.  Without it the real recordings show 4 limb swaps, all false (weak
# edges in UTKinect's 7 frames a second); at 1-2 none, and every simulated stream keeps all
# its frames right; at 4 the simulator's weakest limb swaps are missed (0.15 % of frames).
SWITCH_PRIOR = 2.0
GAP_FRAMES = 2.5
# A limb's attaching bone: its length noise (metres; at least the take's own spread), its
# weight per frame against continuity, and the window (seconds) whose median is its length.
# Bone lengths breathe (13 % in UTKinect, over a second or two in the simulator), so a frame's
# evidence is not independent of the next: weighed low, the length places a stretch that
# continuity cannot (after a gap).  Against the median of the whole take it found 7-10 false
# leg swaps in each UTKinect file; over 4 s it put 0.25 % of the simulator's frames wrong
# (legs after a drop-out, while the bones breathed); over 1 s none.
LENGTH_NOISE_M = 0.03
LENGTH_WEIGHT = 0.05
LENGTH_WINDOW_S = 1.0
# Frames enough to find the body's up axis and which limbs are arms.
SAMPLE_FRAMES = 10000
# Frames processed at once (memory: about 1 MB per 1,000 frames and 16 joints).
CHUNK_FRAMES = 16384


def undo_swaps(track: Track, *, limbs: bool = True) -> tuple[Track, StepReport]:
    """``track`` with its left/right label swaps undone (module docstring).

    Positions, states and orientations trade places together.  ``limbs=False``
    undoes whole-body swaps only.  The report counts the stretches repaired
    (``figures``: ``swaps``, ``whole_body``, ``arm``, ``leg``, ``frames``) and
    marks the first frame of each with ``"swap"``.
    """
    js = track.joint_set
    body = _Body(js, track)
    seen = track.seen
    swapped_whole = np.zeros(track.n_frames, dtype=bool)
    limb_swaps: list[tuple[str, np.ndarray]] = []
    if len(body.lateral) and track.n_frames > 1:
        swapped_whole = _whole_body_path(track, seen, body)
        track, seen = _relabelled(track, seen, swapped_whole, js.mirror)
        for kind, left, right in body.limb_pairs if limbs else ():
            swapped = _limb_path(track, seen, body, left, right)
            if swapped.any():
                limb_swaps.append((kind, swapped))
                traded = np.arange(len(js))
                traded[left], traded[right] = right, left
                track, seen = _relabelled(track, seen, swapped, traded)
    return track, _report(swapped_whole, limb_swaps)


class _Body:
    """What the method needs of a joint set: its left/right pairs, the limbs, the up axis."""

    def __init__(self, js: JointSet, track: Track):
        mirror = js.mirror
        self.lateral = np.flatnonzero(mirror != np.arange(len(js)))
        # A limb starts at a lateral joint whose parent is on the midline (shoulder, hip).
        roots = [j for j in self.lateral
                 if js.parents[j] >= 0 and mirror[js.parents[j]] == js.parents[j]]
        pairs = []
        for r in roots:
            m = int(mirror[r])
            if r < m:
                pairs.append(_sided(js, r, m))
        self.root_pairs = pairs                  # (left, right) or (a, b) when sides are unnamed
        self.sided = all(_side(js.names[a]) == "left" for a, _ in pairs) and bool(pairs)
        # Frames enough for the body's axes (every frame of a short take).
        sample = track.positions_m[::max(1, track.n_frames // SAMPLE_FRAMES)]
        self.up = _up_axis(track.floor_plane, sample, pairs)
        # The higher pair of limb roots carries the arms (shoulders above hips).
        heights = [_median_height(sample, self.up, pair) for pair in pairs]
        self.limb_pairs = []
        for (left_root, _), height in zip(pairs, heights):
            left = _descendants(js, left_root)
            if len(left):
                arm = len(pairs) > 1 and height >= np.nanmax(heights)
                self.limb_pairs.append(("arm" if arm else "leg", left, mirror[left]))
        self.feet = [(int(js.parents[leaf]), leaf) for kind, chain, _ in self.limb_pairs
                     if kind == "leg" and len(chain) >= 3
                     for leaf in (int(chain[-1]), int(mirror[chain[-1]]))]
        # The limb root each limb's first joints hang from (knee -> hip): the attaching bones.
        limb_roots = {j for pair in pairs for j in pair}
        self.root_of = {int(c): int(js.parents[c]) for c in range(len(js))
                        if js.parents[c] in limb_roots}


def _median_height(positions_m: np.ndarray, up: np.ndarray, joints) -> float:
    h = positions_m[:, list(joints)] @ up
    return float(np.nanmedian(h)) if np.isfinite(h).any() else -np.inf


def _side(name: str) -> str | None:
    low = name.lower()
    if "left" in low or (len(name) > 1 and name[0] in "lL" and name[1].isupper()):
        return "left"
    if "right" in low or (len(name) > 1 and name[0] in "rR" and name[1].isupper()):
        return "right"
    return None


def _sided(js: JointSet, a: int, b: int) -> tuple[int, int]:
    """(left, right) of a mirrored pair when the names say which is which, else (a, b)."""
    return (b, a) if _side(js.names[a]) == "right" and _side(js.names[b]) == "left" else (a, b)


def _descendants(js: JointSet, joint: int) -> np.ndarray:
    """Every joint below ``joint``, parents before children."""
    order = js.topological_order()
    below = np.zeros(len(js), dtype=bool)
    for j in order:
        p = js.parents[j]
        if p >= 0 and (p == joint or below[p]):
            below[j] = True
    return np.asarray([j for j in order if below[j]], dtype=np.int64)


def _up_axis(floor_plane: np.ndarray | None, positions_m: np.ndarray, root_pairs) -> np.ndarray:
    """The floor's normal when the take has one, else the median direction from the hips'
    midpoint to the shoulders' (the spine) over ``positions_m`` (F, J, 3), else +Y."""
    if floor_plane is not None and np.all(np.isfinite(floor_plane[:3])):
        n = np.asarray(floor_plane[:3], dtype=np.float64)
        if np.linalg.norm(n) > 0:
            return n / np.linalg.norm(n)
    if len(root_pairs) >= 2:
        mids = [(positions_m[:, a] + positions_m[:, b]) / 2 for a, b in root_pairs]
        heights = [np.nanmedian(m[:, 1]) if np.isfinite(m[:, 1]).any() else np.nan for m in mids]
        if np.all(np.isfinite(heights)):
            order = np.argsort(heights)
            spine = mids[order[-1]] - mids[order[0]]
            spine = spine[np.isfinite(spine).all(axis=1)]
            if len(spine):
                spine /= np.maximum(np.linalg.norm(spine, axis=1, keepdims=True), 1e-9)
                up = np.median(spine, axis=0)
                if np.linalg.norm(up) > 0.5:
                    return up / np.linalg.norm(up)
    return np.array([0.0, 1.0, 0.0])


def _cauchy(d: np.ndarray, scale) -> np.ndarray:
    """The Cauchy cost log(1 + (d / scale)^2) of a distance ``d``."""
    return np.log1p((d / scale) ** 2)


def _square(v: np.ndarray) -> np.ndarray:
    """(...,) squared lengths of vectors (..., 3)."""
    return np.einsum("...k,...k->...", v, v)


def _cauchy_sq(d2: np.ndarray, scale) -> np.ndarray:
    """The Cauchy cost of a squared distance ``d2``."""
    return np.log1p(d2 / scale ** 2)


def _key_frames(seen: np.ndarray, joints: np.ndarray) -> np.ndarray:
    """Frames where any of ``joints`` is seen: the path is decided on these alone."""
    return np.flatnonzero(seen[:, joints].any(axis=1))


def _switch_costs(track: Track, seen: np.ndarray, keys: np.ndarray, joints: np.ndarray,
                  partner: np.ndarray) -> np.ndarray:
    """(len(keys) - 1,) how much more the mirrored labels of each key frame cost than the
    recorded ones, continuing the key frame before.

    ``partner[i]`` is the index in ``joints`` of joint ``joints[i]``'s mirror.  Each
    joint seen in both frames with its mirror seen too gives a term, from the
    earlier frame's side and from the later's (module docstring); terms where a
    joint is unseen are left out of both labellings alike.
    """
    out = np.zeros(max(len(keys) - 1, 0))
    every = len(keys) == track.n_frames
    for lo in range(0, len(keys) - 1, CHUNK_FRAMES):
        k = slice(lo, lo + CHUNK_FRAMES + 1) if every else keys[lo:lo + CHUNK_FRAMES + 1, None]
        g = track.positions_m[k, joints]                            # (n + 1, joints, 3)
        ok = seen[k, joints]
        guess = track.states[k, joints] == INFERRED
        guess |= guess[:, partner]
        dt = np.diff(track.times_s[keys[lo:lo + CHUNK_FRAMES + 1]])[:, None]
        scale = POSITION_NOISE_M + INFERRED_NOISE_M * (guess[:-1] | guess[1:]) + JOINT_SPEED_M_S * dt
        with np.errstate(invalid="ignore"):
            same = _cauchy_sq(_square(g[1:] - g[:-1]), scale)
            # The later frame's mirror against the earlier frame's joint; the other side's
            # term (later joint against earlier mirror) is the same array at the mirror.
            earlier = _cauchy_sq(_square(g[1:, partner] - g[:-1]), scale)
        both = ok[:-1] & ok[1:]
        diff = (np.where(both & ok[1:, partner], earlier - same, 0.0)
                + np.where(both & ok[:-1, partner], earlier[:, partner] - same, 0.0))
        out[lo:lo + len(dt)] = 0.5 * diff.sum(axis=1)
    return out


def _whole_body_path(track: Track, seen: np.ndarray, body: _Body) -> np.ndarray:
    """(F,) bool: the frames whose labels are mirrored."""
    # The whole body's labels are the torso's (shoulders, hips): limbs also trade labels on
    # their own (crossing in the sensor's view, even at the very frame the torso's swap
    # ends), which the limb passes then undo.
    torso = np.asarray([j for pair in body.root_pairs for j in pair])
    keys = _key_frames(seen, torso)
    if len(keys) < 1:
        return np.zeros(track.n_frames, dtype=bool)
    switch = _switch_costs(track, seen, keys, torso, np.arange(len(torso)) ^ 1)
    points, ok = _gather(track, seen, keys, torso)
    facing = _facing(points, ok, body.up)
    if len(keys) > 1:
        turn = np.degrees(np.arccos(np.clip(np.sum(facing[1:] * facing[:-1], axis=1), -1.0, 1.0)))
        scale = FACING_NOISE_DEG + TURN_RATE_DEG_S * np.diff(track.times_s[keys])
        with np.errstate(invalid="ignore"):
            cost = _cauchy(180.0 - turn, scale) - _cauchy(turn, scale)
        switch += np.where(np.isfinite(cost), cost, 0.0)
    mirror_cost = np.full(len(keys), SWAP_PRIOR)
    if body.sided:
        mirror_cost += AWAY_COST * _faces_away(points, ok, facing, body.up)
        if body.feet:
            feet, feet_ok = _gather(track, seen, keys, np.asarray(body.feet).ravel())
            mirror_cost += FOOT_WEIGHT * _feet_agree(feet, feet_ok, facing, body.up)
    return _path(track, keys, mirror_cost, switch)


def _gather(track: Track, seen: np.ndarray, keys: np.ndarray, joints: np.ndarray):
    """(K, n, 3) positions of ``joints`` at the key frames, 0 where unseen, and (K, n) seen."""
    rows = slice(None) if len(keys) == track.n_frames else keys[:, None]
    ok = seen[rows, joints]
    return np.where(ok[..., None], track.positions_m[rows, joints], 0.0), ok


def _facing(torso: np.ndarray, ok: np.ndarray, up: np.ndarray) -> np.ndarray:
    """(K, 3) unit facing direction on the floor plane from the recorded labels of the
    torso (K, 4, 3) (left and right shoulder, left and right hip): left minus right,
    crossed with up, toward the sensor when it faces it; NaN where no pair is seen."""
    pairs = ok[:, 0::2] & ok[:, 1::2]
    across = np.sum(np.where(pairs[..., None], torso[:, 0::2] - torso[:, 1::2], 0.0), axis=1)
    f = np.cross(across, up)
    norm = np.linalg.norm(f, axis=1)
    good = pairs.any(axis=1) & (norm > 1e-6)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(good[:, None], f / norm[:, None], np.nan)


def _path(track: Track, keys: np.ndarray, mirror_cost: np.ndarray, switch: np.ndarray) -> np.ndarray:
    """(F,) bool: the cheapest two-state path over the key frames, on every frame."""
    on_keys = _two_state_path(mirror_cost, switch + _switch_prior(track, keys))
    return _spread(track.n_frames, keys, on_keys)


def _switch_prior(track: Track, keys: np.ndarray) -> np.ndarray:
    """(K - 1,) SWITCH_PRIOR between key frames the sensor saw in a row, 0 across gaps."""
    steps = np.diff(track.times_s[keys])
    return np.where(steps <= GAP_FRAMES * _frame_s(track), SWITCH_PRIOR, 0.0)


def _faces_away(torso: np.ndarray, ok: np.ndarray, facing: np.ndarray, up: np.ndarray) -> np.ndarray:
    """(K,) 1.0 where the recorded labels face further than AWAY_LIMIT_DEG from the sensor
    (at the camera's origin), seen from the torso's centre."""
    count = ok.sum(axis=1)
    to_sensor = -torso.sum(axis=1) / np.maximum(count, 1)[:, None]
    to_sensor -= (to_sensor @ up)[:, None] * up
    with np.errstate(invalid="ignore", divide="ignore"):
        cos = np.sum(facing * to_sensor, axis=1) / np.linalg.norm(to_sensor, axis=1)
    return ((count > 0) & (cos < np.cos(np.radians(AWAY_LIMIT_DEG)))).astype(np.float64)


def _feet_agree(feet: np.ndarray, ok: np.ndarray, facing: np.ndarray, up: np.ndarray) -> np.ndarray:
    """(K,) mean cosine between the feet (K, 4, 3: ankle, toe, ankle, toe) on the floor
    plane and the recorded facing, 0 where no foot is seen: positive when the labels
    look right."""
    v = feet[:, 1::2] - feet[:, 0::2]
    v -= (v @ up)[..., None] * up
    norm = np.linalg.norm(v, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        cos = np.sum(v * facing[:, None], axis=-1) / norm
    good = ok[:, 1::2] & ok[:, 0::2] & (norm > FOOT_MIN_M) & np.isfinite(cos)
    count = good.sum(axis=1)
    return np.where(count > 0, np.where(good, cos, 0.0).sum(axis=1) / np.maximum(count, 1), 0.0)


def _limb_path(track: Track, seen: np.ndarray, body: _Body, left: np.ndarray,
               right: np.ndarray) -> np.ndarray:
    """(F,) bool: the frames where limb ``left`` and its mirror ``right`` trade labels."""
    joints = np.concatenate([left, right])
    partner = np.concatenate([np.arange(len(left)) + len(left), np.arange(len(left))])
    keys = _key_frames(seen, joints)
    if len(keys) < 1:
        return np.zeros(track.n_frames, dtype=bool)
    switch = _switch_costs(track, seen, keys, joints, partner)
    mirror_cost = SWAP_PRIOR + LENGTH_WEIGHT * _attach_cost(track, seen, body, keys, left, right)
    return _path(track, keys, mirror_cost, switch)


def _attach_cost(track: Track, seen: np.ndarray, body: _Body, keys: np.ndarray,
                 left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """(K,) how much worse the bones attaching the limbs (hip to knee) fit their lengths
    with the limbs' labels traded than as recorded.  A bone's length is its median
    over the LENGTH_WINDOW_S around (lengths drift with the pose and the sensor's
    view), its noise the take's spread about that."""
    out = np.zeros(len(keys))
    per_block = max(1, int(round(LENGTH_WINDOW_S / max(_frame_s(track), 1e-9))))
    for cl, cr in zip(left, right):
        rl, rr = body.root_of.get(int(cl)), body.root_of.get(int(cr))
        if rl is None or rr is None:
            continue
        points, ok = _gather(track, seen, keys, np.array([rl, cl, rr, cr]))
        ok = ok.all(axis=1)
        if not ok.any():
            continue
        points = points[ok]
        kept = traded = 0.0
        for root, child, other in ((0, 1, 3), (2, 3, 1)):
            length = np.sqrt(_square(points[:, child] - points[:, root]))
            typical = _local_median(length, track.times_s[keys[ok]], per_block)
            scale = max(LENGTH_NOISE_M, 1.4826 * float(np.median(np.abs(length - typical))))
            kept = kept + _cauchy(length - typical, scale)
            swapped = np.sqrt(_square(points[:, other] - points[:, root]))
            traded = traded + _cauchy(swapped - typical, scale)
        out[ok] += traded - kept
    return out


def _local_median(values: np.ndarray, times_s: np.ndarray, per_block: int) -> np.ndarray:
    """(n,) the median of ``values`` (n,) over blocks of ``per_block`` samples,
    interpolated linearly between the blocks' mean times."""
    n = len(values)
    whole = n // per_block * per_block
    medians = list(np.median(values[:whole].reshape(-1, per_block), axis=1))
    centres = list(times_s[:whole].reshape(-1, per_block).mean(axis=1))
    if whole < n:
        medians.append(np.median(values[whole:]))
        centres.append(times_s[whole:].mean())
    return np.interp(times_s, centres, medians)


def _frame_s(track: Track) -> float:
    """The take's median frame interval (seconds)."""
    return float(np.median(np.diff(track.times_s))) if track.n_frames > 1 else 0.0


def _two_state_path(mirror_cost: np.ndarray, switch_cost: np.ndarray) -> np.ndarray:
    """(K,) bool, the cheapest path of two states (False: as recorded, True: mirrored).

    ``mirror_cost`` (K,) is the cost of the mirrored state at each step (the
    recorded one costs 0), ``switch_cost`` (K - 1,) the cost of changing state
    between steps k and k + 1 (negative where the recorded labels swap).

    Viterbi on ``D = V(mirrored) - V(recorded)``, which both states' costs reduce
    to: ``D_k = u_k + min(D, c) - min(0, D + c)`` with ``D = D_{k-1}``, ``c`` the
    switch cost.  That recursion is a scalar loop over plain floats (numpy calls
    per step would be ten times slower: 25 ms an hour); the backtrack is
    vectorised.
    """
    u = mirror_cost.tolist()
    s = switch_cost.tolist()
    diff = [0.0] * len(u)
    d = u[0]
    diff[0] = d
    for k in range(1, len(u)):
        c = s[k - 1]
        d = u[k] + (d if d < c else c) - (d + c if d + c < 0.0 else 0.0)
        diff[k] = d
    before = np.asarray(diff[:-1])
    # Step k's state given step k + 1's: from "recorded" the best predecessor is
    # "mirrored" when D + c < 0; from "mirrored" it is "recorded" when c < D.
    if_recorded = before + switch_cost < 0.0
    if_mirrored = ~(switch_cost < before)
    return _backtrack(if_recorded, if_mirrored, diff[-1] < 0.0)


def _backtrack(if_recorded: np.ndarray, if_mirrored: np.ndarray, last: bool) -> np.ndarray:
    """(K,) the states of a path from its last one and, for each step k < K - 1, the state
    at k when step k + 1 is recorded (``if_recorded``) or mirrored (``if_mirrored``).

    Where both agree, step k's state is fixed whatever follows; elsewhere it is step
    k + 1's, flipped where ``if_recorded`` is True (then the two disagree as
    "flip").  So each state is the next fixed state ahead (or the last), flipped
    once per flip in between.
    """
    n = len(if_recorded) + 1
    fixed = np.append(if_recorded == if_mirrored, True)
    value = np.append(if_recorded, last)
    flip = np.append(~fixed[:-1] & if_recorded, False)
    # The nearest fixed step at or after each step, and the flips from each step up to it.
    ahead = np.minimum.accumulate(np.where(fixed, np.arange(n), n)[::-1])[::-1]
    flips = np.cumsum(flip[::-1])[::-1]
    parity = (flips - flips[ahead]) % 2 == 1
    return value[ahead] ^ parity


def _spread(n_frames: int, keys: np.ndarray, on_keys: np.ndarray) -> np.ndarray:
    """(F,) the path on every frame: a frame between key frames keeps the one before."""
    at = np.clip(np.searchsorted(keys, np.arange(n_frames), side="right") - 1, 0, len(keys) - 1)
    return on_keys[at]


def _relabelled(track: Track, seen: np.ndarray, frames: np.ndarray,
                labels: np.ndarray) -> tuple[Track, np.ndarray]:
    """``track`` and its ``seen`` mask with label j of each frame in ``frames`` (F,) bool
    taken from joint ``labels[j]`` (the inputs are not changed)."""
    rows = np.flatnonzero(frames)
    if not len(rows):
        return track, seen
    arrays = {name: getattr(track, name) for name in ("positions_m", "states", "orientations_abs")}
    arrays = {name: a for name, a in arrays.items() if a is not None}
    arrays["seen"] = seen
    out = {name: a.copy() for name, a in arrays.items()}
    for lo in range(0, len(rows), CHUNK_FRAMES):
        r = rows[lo:lo + CHUNK_FRAMES, None]
        for name, a in arrays.items():
            out[name][r[:, 0]] = a[r, labels]
    seen = out.pop("seen")
    return track.replace(**out), seen


def _runs(mask: np.ndarray) -> np.ndarray:
    """First frame of each run of True."""
    return np.flatnonzero(mask & ~np.concatenate([[False], mask[:-1]]))


def _report(whole: np.ndarray, limbs: list[tuple[str, np.ndarray]]) -> StepReport:
    starts = [("whole-body", _runs(whole))] + [(kind, _runs(mask)) for kind, mask in limbs]
    counts = {"whole-body": 0, "arm": 0, "leg": 0}
    for kind, first in starts:
        counts[kind] += len(first)
    total = sum(counts.values())
    frames = whole.copy()
    for _, mask in limbs:
        frames |= mask
    parts = [f"{n} {kind}" for kind, n in counts.items() if n]
    summary = f"{total} swap{'s' if total != 1 else ''} undone"
    if parts:
        summary += f" ({', '.join(parts)})"
    marks = tuple(sorted((int(f), "swap") for _, first in starts for f in first))
    figures = {"swaps": float(total), "whole_body": float(counts["whole-body"]),
               "arm": float(counts["arm"]), "leg": float(counts["leg"]),
               "frames": float(np.count_nonzero(frames))}
    return StepReport(STEP, summary, figures, marks)

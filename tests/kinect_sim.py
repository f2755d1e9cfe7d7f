"""A Kinect-noise simulator: clean optical mocap turned into Kinect v1 streams with known truth.

Issue 10 is judged on held-out optical mocap turned into Kinect-like streams;
this is the project's own version of that bench.  It has three parts, used
by ``tests/test_kinect_sim.py`` and ``benchmarks/bench_cleanup.py``:

1. **The issue's table** (:func:`stream_figures`): one-frame bone turns over
   45 and 90 degrees per minute, the bone-length variation (median over
   bones of each bone's coefficient of variation) and the jitter (RMS
   distance of a joint from the midpoint of its neighbours in time).  The
   same functions measure the real recordings in ``../shared/data`` and the
   simulated streams, so the simulator is calibrated against what the real
   sensor does (:func:`calibrate`).
2. **Truth** (:func:`truth_world`): the CMU BVH files of
   ``cmu-bvh-subject131`` (cgspeed skeleton) and ``cmu-bvh-salsa-scaled``
   (Daz skeleton, mapped as ``tools/make_demo.py`` does) as the 20 Kinect v1
   joints in metres at 30 fps, Y up, floor at y = 0, with a programme of
   extra turns (pivoting on the stance foot) so that every take has a
   stretch facing away from the sensor and at least one full turn.
3. **The sensor** (:func:`simulate`): the truth placed in front of a sensor
   (2.5-3 m away, 0.8-1 m above the floor, pitched a little) in Kinect
   camera space, then the failure modes of the issue added by a seeded
   :class:`NoiseProfile`: breathing bone lengths, self-occluded arm joints
   pulled toward the torso and marked INFERRED, distal-joint glitches of 1-5
   frames (often still TRACKED), jitter worst in depth (Z), the whole body
   labelled mirrored while the dancer faces away (a Kinect assumes a body
   facing it), single limbs swapped while they cross in the sensor's view,
   whole-skeleton drop-outs, lost frames and timestamp jitter.

Definitions of the table (:func:`stream_figures`), over consecutive records
of the stream (a lost frame makes its neighbours consecutive, as a reader
sees them) and only samples seen (tracked or inferred): a *bone* is the
parent -> child vector of the joint set; its *turn* the angle between two
consecutive records; *per minute* counts per 1,800 consecutive pairs (a
minute at the nominal 30 fps); the *CV* of a bone its standard deviation
over its mean length, the table's figure the median over bones; the
*jitter* of a joint ``|p[k] - (p[k-1] + p[k+1]) / 2|`` over consecutive
triples, RMS over joints and records, in mm.

Calibration (:func:`calibrate`) fits five fields of a profile to five
figures: the table's four, measured over the stream's *calm* records (the
dancer facing the sensor and labelled right, as the datasets' subjects are:
a stretch facing away is the swaps' own failure mode, whose rate is the
dance's), and the median jitter of the sensor's error alone, which is what
the datasets' median distance from the neighbours' midpoint shows (the
table's RMS is led by glitches).  Two corrections make the rows fit a v1
skeleton: the Kinect v2 rows (KERAAL) are taken on the joints a v1 skeleton
has (:data:`V1_SHARE`: the v2 hand tips and thumbs make 68 % of KERAAL's
one-frame turns over 45 degrees), and the MSRC-12 row's jitter (6.8 mm) is
below what dance itself shows (the noiseless truth: 6.7 mm), which the
tests allow for.

Shapes: truth ``(T, 20, 3)`` float64 metres on the grid ``t_k = k / 30``;
the stream a one-slot :class:`convert.motion.Motion` whose record ``i`` was
sampled at grid frame ``frame_of_record[i]``.  Deterministic: the same
motion, profile and seed give the same stream.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import os
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.signal import lfilter

from convert.bvh import BVH_UNITS, read_bvh
# The angle between vectors, NaN where either has no direction: the one check measures with.
from convert.check import angles_deg as angle_deg
from convert.motion import INFERRED, NOT_TRACKED, TRACKED, Motion
from convert.skeleton import KINECT_V1, KINECT_V2, JointSet
from tools import make_demo
from tools.make_demo import Dancer, occluded, resample

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = Path(os.environ.get("DANCECAP_SHARED_DATA", REPO.parent / "shared" / "data"))
FPS = 30.0
# Records per minute at the nominal rate: the table's "per minute".
PAIRS_PER_MINUTE = 60.0 * FPS
J = KINECT_V1.index


# --- 1. the issue's table ---------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class StreamFigures:
    """The issue's table figures of one stream, or of several pooled.

    Kept as counts and samples so that streams pool exactly: ``turns45`` and
    ``turns90`` counts over ``pairs`` consecutive record pairs, ``bone_cv``
    every bone's CV (one entry per bone per stream), ``jitter_m`` every
    joint's distance from its neighbours' midpoint (metres).
    """

    turns45: int
    turns90: int
    pairs: int
    bone_cv: np.ndarray
    jitter_m: np.ndarray

    @property
    def turns45_per_min(self) -> float:
        return self.turns45 / max(self.pairs, 1) * PAIRS_PER_MINUTE

    @property
    def turns90_per_min(self) -> float:
        return self.turns90 / max(self.pairs, 1) * PAIRS_PER_MINUTE

    @property
    def bone_cv_pct(self) -> float:
        return 100.0 * float(np.median(self.bone_cv)) if self.bone_cv.size else float("nan")

    @property
    def jitter_mm(self) -> float:
        """The table's jitter: RMS distance from the neighbours' midpoint."""
        return 1000.0 * float(np.sqrt(np.mean(np.square(self.jitter_m)))) if self.jitter_m.size else float("nan")

    @property
    def jitter_median_mm(self) -> float:
        """The typical (median) distance from the neighbours' midpoint: the jitter
        proper, which the RMS (led by glitches and swaps) does not show."""
        return 1000.0 * float(np.median(self.jitter_m)) if self.jitter_m.size else float("nan")

    def row(self) -> tuple[float, float, float, float]:
        """(turns > 45 per min, turns > 90 per min, bone CV %, jitter mm), the table's columns."""
        return (self.turns45_per_min, self.turns90_per_min, self.bone_cv_pct, self.jitter_mm)

    def format(self) -> str:
        a, b, c, d = self.row()
        return f"{a:7.0f} {b:6.0f} {c:6.1f} % {d:6.1f} mm (median {self.jitter_median_mm:.1f} mm)"

    @staticmethod
    def pooled(figures: list["StreamFigures"]) -> "StreamFigures":
        return StreamFigures(
            turns45=sum(f.turns45 for f in figures), turns90=sum(f.turns90 for f in figures),
            pairs=sum(f.pairs for f in figures),
            bone_cv=np.concatenate([f.bone_cv for f in figures]) if figures else np.empty(0),
            jitter_m=np.concatenate([f.jitter_m for f in figures]) if figures else np.empty(0))


# The issue's table: (turns > 45 per min, turns > 90 per min, bone CV %, jitter mm).
ISSUE_TABLE = {
    "msrc12": (10.0, 1.0, 3.9, 6.8),
    "precog": (213.0, 24.0, 9.2, 22.0),
    "utkinect": (457.0, 69.0, 13.0, 32.0),
    "msr_action3d": (1888.0, 571.0, 1.3, 115.0),
    "labanotation": (275.0, 76.0, 6.6, 10.0),
    "keraal": (821.0, 149.0, 11.0, 33.0),
}

# A bone needs this many samples for its CV to count.
_MIN_CV_SAMPLES = 10
def stream_figures(positions_m: np.ndarray, seen: np.ndarray, joint_set: JointSet,
                   records: np.ndarray | None = None, joints: np.ndarray | None = None) -> StreamFigures:
    """The table's figures of one dancer's records (module docstring).

    ``positions_m`` (N, J, 3) metres in record order, ``seen`` (N, J) bool;
    ``records`` (N,) bool, if given, the records that count (a pair or triple
    counts when all its records do); ``joints``, if given, the joints that count
    (a bone counts when both its ends do).
    """
    if records is not None:
        seen = seen & records[:, None]
    bones = joint_set.bones
    if joints is not None:
        counted = np.zeros(len(joint_set), dtype=bool)
        counted[joints] = True
        seen = seen & counted
        bones = bones[counted[bones[:, 0]] & counted[bones[:, 1]]]
    p = np.where(seen[..., None], np.asarray(positions_m, dtype=np.float64), np.nan)
    v = p[:, bones[:, 1]] - p[:, bones[:, 0]]
    turns = angle_deg(v[:-1], v[1:])
    turns = turns[np.isfinite(turns)]
    length = np.linalg.norm(v, axis=-1)
    cv = []
    for b in range(len(bones)):
        lb = length[:, b][np.isfinite(length[:, b])]
        if lb.size >= _MIN_CV_SAMPLES and lb.mean() > 0:
            cv.append(lb.std() / lb.mean())
    jitter = np.linalg.norm(p[1:-1] - 0.5 * (p[:-2] + p[2:]), axis=-1)
    pairs = (max(len(p) - 1, 0) if records is None
             else int(np.count_nonzero(records[:-1] & records[1:])))
    return StreamFigures(turns45=int(np.count_nonzero(turns > 45.0)),
                         turns90=int(np.count_nonzero(turns > 90.0)),
                         pairs=pairs, bone_cv=np.asarray(cv),
                         jitter_m=jitter[np.isfinite(jitter)].astype(np.float32))


def motion_figures(motion: Motion, body: int = 0, records: np.ndarray | None = None, *,
                   v1_joints: bool = False) -> StreamFigures:
    """:func:`stream_figures` of body slot ``body``: its joints seen (finite, not
    NOT_TRACKED) in the records where the slot holds a dancer.  ``v1_joints``: of a
    Kinect v2 skeleton only the joints a v1 skeleton has too (:data:`V2_ONLY`)."""
    p = motion.positions_m[:, body]
    seen = (np.isfinite(p).all(axis=-1) & (motion.states[:, body] != NOT_TRACKED)
            & (motion.body_ids[:, body] != 0)[:, None])
    joints = None
    if v1_joints and motion.joint_set == KINECT_V2:
        joints = np.flatnonzero(~np.isin(KINECT_V2.names, V2_ONLY))
    return stream_figures(p, seen, motion.joint_set, records, joints)


# Kinect v2 joints a v1 skeleton lacks: the hand tips and thumbs, 5 cm bones that flip
# constantly (in the KERAAL files, 68 % of the one-frame turns over 45 degrees).
V2_ONLY = ("HandTipLeft", "ThumbLeft", "HandTipRight", "ThumbRight")


# Real recordings per dataset of the table: (folder, file pattern).
REAL_DATASETS = {
    "msrc12": ("msrc-12", "*.csv"),
    "precog": ("precog-2016", "*.csv"),
    "utkinect": ("utkinect-action3d", "joints_*.txt"),
    "msr_action3d": ("msr-action3d", "a*_skeleton3D.txt"),
    "labanotation": ("labanotation-kinect2", "Ges*.csv"),
    "keraal": ("keraal", "G3-Kinect-*.txt"),
}


def real_files(dataset: str, data_dir: Path = SHARED_DATA) -> list[Path]:
    folder, pattern = REAL_DATASETS[dataset]
    return sorted((data_dir / folder).glob(pattern))


# --- 2. truth -----------------------------------------------------------------------------------

# Kinect v1 joint -> the cgspeed (CMU subject 131) joint it sits at; ("end", name) is that
# joint's End Site.  Hips is the pelvis centre, Chest the first spine joint above it, Neck the
# base of the neck between the shoulders, Head's End Site the middle of the head (18 cm above
# the neck, as a Kinect's Head), LFingers' End Site the middle of the hand (7 cm from the
# wrist), LeftToe the ball of the foot.
CGSPEED = {
    "HipCenter": "Hips", "Spine": "Chest", "ShoulderCenter": "Neck", "Head": ("end", "Head"),
    "ShoulderLeft": "LeftShoulder", "ElbowLeft": "LeftElbow", "WristLeft": "LeftWrist",
    "HandLeft": ("end", "LFingers"),
    "ShoulderRight": "RightShoulder", "ElbowRight": "RightElbow", "WristRight": "RightWrist",
    "HandRight": ("end", "RFingers"),
    "HipLeft": "LeftHip", "KneeLeft": "LeftKnee", "AnkleLeft": "LeftAnkle", "FootLeft": "LeftToe",
    "HipRight": "RightHip", "KneeRight": "RightKnee", "AnkleRight": "RightAnkle",
    "FootRight": "RightToe",
}
@dataclass(frozen=True)
class TruthSpec:
    """One motion of the bench: its BVH file(s), skeleton and turn programme.

    ``turns``: extra turns about the vertical as (start_s, duration_s, degrees),
    a cosine ease each, pivoting on the stance foot; ``facing_deg``: the
    dancer's facing at the first frame, 0 = facing the sensor, 90 = its left
    shoulder towards the sensor.
    """

    name: str
    folder: str
    file: str
    skeleton: str
    facing_deg: float
    turns: tuple[tuple[float, float, float], ...] = ()
    start_s: float = 0.0
    stop_s: float | None = None
    description: str = ""


MOTIONS = {
    # Start, walk toward the sensor, stop, with a natural turn of ~110 degrees and back at
    # 2.5-3.5 s; a pirouette and a half turn away added.
    "131_01": TruthSpec("131_01", "cmu-bvh-subject131", "131_01.bvh", "cgspeed", 0.0,
                        turns=((4.6, 1.5, 360.0), (6.4, 0.8, 180.0)),
                        description="CMU 131_01 walk and stop, + a pirouette and a half turn"),
    # Start, walk, stop in a straight line; a half turn away, a pirouette facing away, and
    # a half turn back to the sensor added.
    "131_02": TruthSpec("131_02", "cmu-bvh-subject131", "131_02.bvh", "cgspeed", 0.0,
                        turns=((2.5, 0.8, 180.0), (5.5, 1.5, 360.0), (8.0, 1.0, 180.0)),
                        description="CMU 131_02 walk and stop, + half turns and a pirouette"),
    # Salsa lead from 6.5 s: a full turn of its own (9-15 s).  Before 6.5 s the optical
    # capture itself loses both feet twice (20 m/s jumps at 5.1 and 5.9 s): no truth.
    "salsa_lead": TruthSpec("salsa_lead", "cmu-bvh-salsa-scaled", "60_10_scaled.bvh", "daz", 0.0,
                            start_s=6.5, description="CMU 60_10 salsa lead (a turn of its own)"),
    # Salsa follow: spins of its own, over 2.5 turns in all.  Its first frame is not yet
    # the capture (the left upper arm 50 degrees off the next frame's).
    "salsa_follow": TruthSpec("salsa_follow", "cmu-bvh-salsa-scaled", "61_10_scaled.bvh", "daz",
                              0.0, start_s=0.1,
                              description="CMU 61_10 salsa follow (spins of its own)"),
}


def _quiet(fn, *args):
    """Run one of make_demo's deciders without its printed evidence."""
    with contextlib.redirect_stdout(io.StringIO()):
        return fn(*args)


@lru_cache(maxsize=None)
def _salsa_fps_and_scale(folder: Path) -> tuple[float, float]:
    """make_demo's decisions for the salsa pair: the true frame rate (60, not the
    header's 120) and metres per file unit."""
    dancers = {role: Dancer(read_bvh(folder / name)) for role, name in make_demo.FILES.items()}
    scale = _quiet(make_demo.decide_scale, dancers["lead"])
    return _quiet(make_demo.decide_frame_rate, dancers, scale), scale


# A Kinect hand joint: this far beyond the wrist (the hand's middle, as a Kinect v1's).
_HAND_M = 0.07


def _kinect_joints(dancer: Dancer, skeleton: str, scale: float) -> np.ndarray:
    """(frames, 20, 3) Kinect v1 joints in metres, the file's axes."""
    if skeleton == "daz":
        return make_demo.kinect_joints(dancer) * scale
    out = np.empty((dancer.bvh.n_frames, len(KINECT_V1), 3))
    for name, spec in CGSPEED.items():
        out[:, KINECT_V1.index(name)] = dancer.joint(spec)
    out *= scale
    # The cgspeed hands' rotations flip (17 one-frame turns over 45 degrees of the right
    # hand in 131_01), which no hand does: the hand continues the forearm instead (a
    # Kinect v1 barely sees the wrist bend).
    for side in ("Left", "Right"):
        elbow, wrist = out[:, J(f"Elbow{side}")], out[:, J(f"Wrist{side}")]
        forearm = wrist - elbow
        out[:, J(f"Hand{side}")] = wrist + _HAND_M * forearm / np.linalg.norm(forearm, axis=1,
                                                                             keepdims=True)
    return out


def _rot_y(angle_rad: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotations about +Y (right-handed: +Z turns toward +X)."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    z, o = np.zeros_like(c), np.ones_like(c)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1),
                     np.stack([-s, z, c], -1)], -2)


def forward_of(p: np.ndarray, up=(0.0, 1.0, 0.0)) -> np.ndarray:
    """(T, 3) the body's forward direction (not normalised, perpendicular to ``up``),
    from the shoulder and hip lines of Kinect v1 joints ``p`` (T, 20, 3)."""
    left = (p[:, J("ShoulderLeft")] - p[:, J("ShoulderRight")]
            + p[:, J("HipLeft")] - p[:, J("HipRight")])
    # Facing +Z with +Y up, the left is +X: forward = left x up.
    return np.cross(left, np.asarray(up))


def _yaw_of(v: np.ndarray) -> np.ndarray:
    """(T,) the heading of horizontal vectors (T, 3) about +Y, radians, unwrapped; 0 = +Z."""
    return np.unwrap(np.arctan2(v[:, 0], v[:, 2]))


def _turn_programme(times_s: np.ndarray, turns) -> np.ndarray:
    """(T,) extra yaw (radians) of a programme of cosine-eased turns."""
    yaw = np.zeros_like(times_s)
    for start, duration, degrees in turns:
        u = np.clip((times_s - start) / duration, 0.0, 1.0)
        yaw += np.radians(degrees) * 0.5 * (1.0 - np.cos(np.pi * u))
    return yaw


# How the stance foot is chosen for a turn's pivot: a soft minimum of the ankle heights
# (metres), smoothed over frames, so that the pivot glides from foot to foot.
_PIVOT_SOFTNESS_M = 0.02
_PIVOT_SMOOTHING_FRAMES = 3.0


def _pivot_turns(p: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """Turn the body by ``yaw`` (T,) about +Y, each frame's increment pivoting on the
    stance foot, so that a planted foot stays planted."""
    if not np.any(yaw):
        return p
    ankles = p[:, [J("AnkleLeft"), J("AnkleRight")]]
    weight = np.exp(-(ankles[:, :, 1] - ankles[:, :, 1].min(axis=1, keepdims=True)) / _PIVOT_SOFTNESS_M)
    pivot = np.sum(ankles * weight[..., None], axis=1) / weight.sum(axis=1, keepdims=True)
    pivot = gaussian_filter1d(pivot, _PIVOT_SMOOTHING_FRAMES, axis=0, mode="nearest")
    R = _rot_y(yaw)
    # p'_t = R_t p_t + o_t with o_t - o_{t-1} = (R_{t-1} - R_t) q_t: the pivot q_t does not move.
    step = np.einsum("tij,tj->ti", R[:-1] - R[1:], pivot[1:])
    offset = np.concatenate([np.zeros((1, 3)), np.cumsum(step, axis=0)])
    return np.einsum("tij,tkj->tki", R, p) + offset[:, None]


@lru_cache(maxsize=None)
def truth_world(name: str, data_dir: Path = SHARED_DATA) -> np.ndarray:
    """(T, 20, 3) float64 Kinect v1 joints of motion ``name`` in metres at 30 fps: Y up,
    the floor at y = 0 (the files'), the turn programme applied, facing +Z at the first frame,
    the first frame's hip centre above the origin.  Read-only (cached)."""
    spec = MOTIONS[name]
    folder = data_dir / spec.folder
    bvh = read_bvh(folder / spec.file)
    dancer = Dancer(bvh)
    if spec.skeleton == "daz":
        fps_in, scale = _salsa_fps_and_scale(folder)
    else:
        fps_in, scale = 1.0 / bvh.frame_time_s, BVH_UNITS["cmu"]
    # y = 0 is the floor in both sets of files (make_demo checks the salsa pair; in 131_0x the
    # toe joints come down to 0-3 cm, the ankles to 8 cm).
    p = resample(_kinect_joints(dancer, spec.skeleton, scale), fps_in, FPS)
    first = int(round(spec.start_s * FPS))
    last = len(p) if spec.stop_s is None else int(round(spec.stop_s * FPS))
    p = p[first:last]
    p = _pivot_turns(p, _turn_programme(np.arange(len(p)) / FPS, spec.turns))
    p = np.einsum("ij,tkj->tki", _rot_y(-_yaw_of(forward_of(p[:1]))[0]), p)
    p[..., [0, 2]] -= p[0, J("HipCenter"), [0, 2]]
    p.flags.writeable = False
    return p


# --- 3. the sensor ------------------------------------------------------------------------------

HANDS = (J("WristLeft"), J("HandLeft"), J("WristRight"), J("HandRight"))
FEET = (J("AnkleLeft"), J("FootLeft"), J("AnkleRight"), J("FootRight"))
DISTAL = HANDS + FEET
# Joints a glitch may take with it: a wrist's hand, an ankle's foot.
_GLITCH_CHILD = {J("WristLeft"): J("HandLeft"), J("WristRight"): J("HandRight"),
                 J("AnkleLeft"): J("FootLeft"), J("AnkleRight"): J("FootRight")}
ARM_JOINTS = (J("ElbowLeft"), J("WristLeft"), J("HandLeft"),
              J("ElbowRight"), J("WristRight"), J("HandRight"))
# Single limbs that trade labels with their mirror (left side listed): legs crossing, arms.
LIMBS = {"leg": (J("KneeLeft"), J("AnkleLeft"), J("FootLeft")),
         "arm": (J("ElbowLeft"), J("WristLeft"), J("HandLeft"))}
# The joint of each limb whose sides are compared in the sensor's view.
_LIMB_END = {"leg": J("AnkleLeft"), "arm": J("WristLeft")}


@dataclass(frozen=True)
class NoiseProfile:
    """How a simulated sensor fails (every failure mode of issue 10).

    - ``jitter_m``: per-axis SD (X, Y, Z) of the jitter, metres, depth (Z) worst;
      ``jitter_rho``: its correlation from one frame to the next (AR(1));
      ``distal_jitter``: hands, wrists, feet and ankles jitter this much more.
    - ``breathing``: SD of a bone's relative length change, slow (``breathing_hz``).
    - ``glitches_per_min``: distal joints jumping ``glitch_m`` (min, max) away for
      1-``glitch_frames`` frames; ``glitch_tracked`` the fraction still TRACKED;
      ``glitch_child``: how often a wrist's hand or an ankle's foot goes along.
    - ``swap_away``: the chance that a stretch facing away (> 90 degrees from the
      sensor) is labelled mirrored, as a Kinect labels a body it takes to face it;
      ``limb_swap``: the chance that a stretch where two limbs (legs, arms) cross
      in the sensor's view trades their labels.
    - ``occlusion_pull``: how far (fraction of the way) an arm joint hidden behind
      the torso is pulled toward it, marked INFERRED.
    - ``dropouts_per_min`` whole-skeleton drop-outs of 1-``dropout_frames`` frames.
    - ``lost_frames``: the fraction of frames lost (never delivered);
      ``time_jitter_s`` the SD of the timestamps' jitter.
    - ``tilt_deg``: the sensor's pitch (down); ``floor_plane``: the stream carries
      the sensor's floor plane, as the Kinect SDK's skeleton frames do.
    """

    name: str
    jitter_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    jitter_rho: float = 0.0
    distal_jitter: float = 1.0
    breathing: float = 0.0
    breathing_hz: float = 0.5
    glitches_per_min: float = 0.0
    glitch_m: tuple[float, float] = (0.15, 0.5)
    glitch_frames: int = 5
    glitch_tracked: float = 0.7
    glitch_child: float = 0.6
    swap_away: float = 0.0
    limb_swap: float = 0.0
    occlusion_pull: float = 0.0
    dropouts_per_min: float = 0.0
    dropout_frames: int = 30
    lost_frames: float = 0.0
    time_jitter_s: float = 0.0
    tilt_deg: float = 0.0
    floor_plane: bool = False
    description: str = ""

    def scaled(self, **factors: float) -> "NoiseProfile":
        """A copy with the named numeric fields multiplied (tuples element-wise)."""
        changes = {}
        for key, factor in factors.items():
            value = getattr(self, key)
            changes[key] = (tuple(v * factor for v in value) if isinstance(value, tuple)
                            else value * factor)
        return dataclasses.replace(self, **changes)


# The profiles, one per row of the issue's table that a Kinect v1 stream can follow (MSR
# Action3D's row is not what its files show: see tests/test_kinect_sim.py), named after it.
# The five fitted fields are calibrate()'s (python tests/kinect_sim.py prints them); the
# others are set by hand, milder to worse.
PROFILES = {
    "msrc12": NoiseProfile(
        "msrc12", jitter_m=(0.00034, 0.00034, 0.00069), jitter_rho=0.3, distal_jitter=7.55,
        breathing=0.0345, glitches_per_min=5.08, glitch_m=(0.1, 0.2), swap_away=1.0,
        limb_swap=0.02, occlusion_pull=0.3, dropouts_per_min=1.0, dropout_frames=10,
        lost_frames=0.005, time_jitter_s=0.001, tilt_deg=4.0, floor_plane=True,
        description="mild, as MSRC-12: the sensor's floor plane known"),
    "precog": NoiseProfile(
        "precog", jitter_m=(0.00101, 0.00101, 0.00202), jitter_rho=0.3, distal_jitter=8.51,
        breathing=0.0838, glitches_per_min=56.4, glitch_m=(0.1, 0.413), swap_away=1.0,
        limb_swap=0.1, occlusion_pull=0.4, dropouts_per_min=3.0, dropout_frames=20,
        lost_frames=0.01, time_jitter_s=0.002, tilt_deg=8.0,
        description="middle, as PRECOG"),
    "keraal": NoiseProfile(
        "keraal", jitter_m=(0.00051, 0.00051, 0.00103), jitter_rho=0.3, distal_jitter=9.13,
        breathing=0.0713, glitches_per_min=263.0, glitch_m=(0.101, 0.253), swap_away=1.0,
        limb_swap=0.15, occlusion_pull=0.4, dropouts_per_min=3.0, dropout_frames=30,
        lost_frames=0.01, time_jitter_s=0.002, tilt_deg=6.0,
        description="middle, as KERAAL on the joints a v1 skeleton has"),
    "utkinect": NoiseProfile(
        "utkinect", jitter_m=(0.00227, 0.00227, 0.00454), jitter_rho=0.3, distal_jitter=4.36,
        breathing=0.117, glitches_per_min=128.0, glitch_m=(0.1, 0.418), swap_away=1.0,
        limb_swap=0.3, occlusion_pull=0.5, dropouts_per_min=6.0, dropout_frames=45,
        lost_frames=0.02, time_jitter_s=0.003, tilt_deg=12.0,
        description="bad, as UTKinect"),
}
# Within this of facing the sensor (degrees), a record counts for the table's figures: the
# datasets' subjects face the sensor, and a stretch facing away is the swaps' failure mode.
FACING_SENSOR_DEG = 60.0
# The table row each profile is calibrated to.
PROFILE_TARGETS = {name: name for name in PROFILES}
# No noise at all: the truth as a perfect sensor would see it.
CLEAN = NoiseProfile("clean", description="the truth itself, every joint tracked")


@dataclass(frozen=True, eq=False)
class SimulatedTake:
    """A simulated stream and its truth.

    ``motion``: the sensor's one-slot stream (records); ``truth_m`` (T, 20, 3)
    camera-space truth on the grid ``k / 30`` (true labels); ``frame_of_record``
    (N,) the grid frame record i was sampled at.  ``events`` holds per-grid-frame
    masks of what was done: ``swapped`` (T,) whole body mirrored, ``limb_swapped``
    (T, 20) joints labelled as their mirror by a single-limb swap, ``glitch``
    (T, 20) and ``occluded`` (T, 20) by true joint, ``dropout`` (T,), ``lost`` (T,);
    ``facing_deg`` (T,) the true facing, 0 = the sensor, unwrapped.
    ``floor_plane`` (4,) the true floor in camera space (unit normal up).
    """

    name: str
    profile: NoiseProfile
    seed: int
    motion: Motion
    truth_m: np.ndarray
    frame_of_record: np.ndarray
    events: dict[str, np.ndarray]
    facing_deg: np.ndarray
    floor_plane: np.ndarray

    def calm_records(self, max_deg: float = FACING_SENSOR_DEG) -> np.ndarray:
        """(N,) bool per record: the dancer faces the sensor (within ``max_deg``) and is
        not labelled mirrored, as the subjects of the table's datasets are."""
        away = np.abs((self.facing_deg + 180.0) % 360.0 - 180.0)
        return ((away <= max_deg) & ~self.events["swapped"])[self.frame_of_record]

    def figures(self) -> StreamFigures:
        """The table's figures of the stream, over its calm records."""
        return motion_figures(self.motion, 0, self.calm_records())

    def jitter_figures(self) -> StreamFigures:
        """The figures of the sensor's error alone (stream - truth) over the calm records,
        where a joint is neither glitched, occluded nor swapped: its ``jitter_median_mm``
        is the jitter proper."""
        frames = self.frame_of_record
        clean = ~(self.events["glitch"] | self.events["occluded"] | self.events["limb_swapped"])[frames]
        error = self.motion.positions_m[:, 0] - self.truth_m[frames]
        seen = np.isfinite(error).all(axis=-1) & clean
        return stream_figures(error, seen, KINECT_V1, self.calm_records())

    @property
    def truth_times_s(self) -> np.ndarray:
        return np.arange(len(self.truth_m)) / FPS

    def truth_motion(self) -> Motion:
        """The truth as a perfect sensor's stream: every grid frame, every joint TRACKED,
        the true floor plane when the profile gives one."""
        frames = len(self.truth_m)
        floor = (np.tile(self.floor_plane.astype(np.float32), (frames, 1))
                 if self.profile.floor_plane else None)
        return Motion.from_positions(KINECT_V1, self.truth_m[:, None], fps_nominal=FPS,
                                     floor_planes=floor,
                                     meta={"source": f"{self.name}-truth", "format": "simulated"})


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) of each run of True in a 1-D bool array."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(np.int8), [0]])))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist()))


def _events(rng, frames: int, per_min: float, max_len: int, start: int = 0) -> list[tuple[int, int]]:
    """Random (start, stop) events at ``per_min`` a minute, lengths 1..max_len
    (log-uniform: short ones common)."""
    n = rng.poisson(per_min * frames / PAIRS_PER_MINUTE)
    starts = rng.integers(start, frames, size=n) if frames > start else np.empty(0, int)
    lengths = np.floor(np.exp(rng.uniform(0.0, np.log(max_len + 1), size=n))).astype(int)
    return [(int(s), int(min(frames, s + max(1, length)))) for s, length in zip(starts, lengths)]


def _sensor_pose(rng, profile: NoiseProfile) -> tuple[np.ndarray, np.ndarray, float]:
    """The sensor: (R (3, 3) world -> camera, its position in the world, its height)."""
    height = rng.uniform(0.8, 1.0)
    distance = rng.uniform(2.5, 3.0)
    pitch = np.radians(profile.tilt_deg)
    c, s = np.cos(pitch), np.sin(pitch)
    # Rows: the camera's axes in the world; pitched down, its Z looks down by ``pitch``.
    R = np.array([[1.0, 0.0, 0.0], [0.0, c, s], [0.0, -s, c]])
    return R, np.array([0.0, height, -distance]), height


def _breathe(rng, p: np.ndarray, profile: NoiseProfile) -> np.ndarray:
    """Bone lengths that change slowly: each bone scaled by (1 + e(t)), top-down (a copy)."""
    if profile.breathing <= 0:
        return p.copy()
    sigma = FPS / (2 * np.pi * profile.breathing_hz)
    e = gaussian_filter1d(rng.normal(size=(len(p), len(KINECT_V1))), sigma, axis=0, mode="wrap")
    e *= profile.breathing / np.maximum(e.std(axis=0), 1e-12)
    out = p.copy()
    for j in KINECT_V1.topological_order()[1:]:
        parent = KINECT_V1.parents[j]
        out[:, j] = out[:, parent] + (1.0 + e[:, j, None]) * (p[:, j] - p[:, parent])
    return out


def _occlude(p: np.ndarray, states: np.ndarray, profile: NoiseProfile, occluded_mask: np.ndarray):
    """Arm joints hidden behind the dancer's own torso: INFERRED, pulled toward it."""
    hidden = occluded(p, p)
    a, b = p[:, J("HipCenter")], p[:, J("ShoulderCenter")]
    for j in ARM_JOINTS:
        for start, stop in _runs(hidden[:, j]):
            occluded_mask[start:stop, j] = True
            states[start:stop, j] = INFERRED
            ab = b[start:stop] - a[start:stop]
            u = np.clip(np.sum((p[start:stop, j] - a[start:stop]) * ab, axis=-1)
                        / np.sum(ab * ab, axis=-1), 0.0, 1.0)
            nearest = a[start:stop] + u[:, None] * ab
            # In and out over three frames: the sensor's guess drifts, it does not jump.
            k = np.arange(stop - start)
            ramp = np.minimum(1.0, np.minimum(k + 1, stop - start - k) / 3.0)
            p[start:stop, j] += (profile.occlusion_pull * ramp)[:, None] * (nearest - p[start:stop, j])


def _glitch(rng, p: np.ndarray, states: np.ndarray, profile: NoiseProfile, glitch_mask: np.ndarray):
    """Distal joints thrown away for a few frames, often still marked TRACKED."""
    for start, stop in _events(rng, len(p), profile.glitches_per_min, profile.glitch_frames):
        stop = min(stop, start + profile.glitch_frames)
        j = int(rng.choice(DISTAL))
        joints = [j]
        if j in _GLITCH_CHILD and rng.random() < profile.glitch_child:
            joints.append(_GLITCH_CHILD[j])
        direction = rng.normal(size=3)
        jump = direction / np.linalg.norm(direction) * rng.uniform(*profile.glitch_m)
        state = TRACKED if rng.random() < profile.glitch_tracked else INFERRED
        for g in joints:
            p[start:stop, g] += jump
            states[start:stop, g] = state
            glitch_mask[start:stop, g] = True


def _jitter(rng, p: np.ndarray, profile: NoiseProfile) -> np.ndarray:
    if not any(profile.jitter_m):
        return p
    white = rng.normal(size=p.shape)
    rho = profile.jitter_rho
    noise = lfilter([np.sqrt(1.0 - rho * rho)], [1.0, -rho], white, axis=0)
    scale = np.ones(len(KINECT_V1))
    scale[list(DISTAL)] = profile.distal_jitter
    return p + noise * np.asarray(profile.jitter_m) * scale[:, None]


def _mirrored_when_away(rng, facing_deg: np.ndarray, profile: NoiseProfile) -> np.ndarray:
    """(T,) the whole body labelled mirrored: stretches facing away from the sensor
    (more than 90 degrees from it, entered past 100 and left before 80: the
    tracker holds on), each with the chance ``swap_away``, starting and ending
    0-3 frames late."""
    away_deg = np.abs((facing_deg + 180.0) % 360.0 - 180.0)
    state = np.zeros(len(facing_deg), dtype=bool)
    on = False
    for t, a in enumerate(away_deg):
        on = a > 100.0 if not on else a > 80.0
        state[t] = on
    out = np.zeros_like(state)
    for start, stop in _runs(state):
        if rng.random() < profile.swap_away:
            out[min(start + rng.integers(0, 4), stop):min(stop + rng.integers(0, 4), len(out))] = True
    return out


# The least time between two records' stamps (seconds).
_MIN_STEP_S = 1e-3
# Two limbs cross in the sensor's view when the labelled-left end is this far (metres) on the
# sensor's left of the labelled-right one.
_CROSSED_M = 0.03


def _limb_swaps(rng, labelled: np.ndarray, profile: NoiseProfile) -> np.ndarray:
    """(T, 20) joints whose limb trades labels with its mirror: stretches of at least
    two frames where the labelled-left end of a limb (ankle, wrist) is on the sensor's
    left (+X) of the labelled-right one, i.e. the limbs cross in its view, each with
    the chance ``limb_swap``."""
    swapped = np.zeros(labelled.shape[:2], dtype=bool)
    if profile.limb_swap <= 0:
        return swapped
    mirror = KINECT_V1.mirror
    for limb, joints in LIMBS.items():
        end = _LIMB_END[limb]
        crossed = labelled[:, end, 0] > labelled[:, mirror[end], 0] + _CROSSED_M
        for start, stop in _runs(crossed):
            if stop - start >= 2 and rng.random() < profile.limb_swap:
                for j in joints:
                    swapped[start:stop, j] = swapped[start:stop, mirror[j]] = True
    return swapped


def simulate(name: str, profile: NoiseProfile | str, seed: int = 0, *,
             data_dir: Path = SHARED_DATA) -> SimulatedTake:
    """Motion ``name`` (:data:`MOTIONS`) as seen by a sensor failing as ``profile``
    (a :class:`NoiseProfile` or a key of :data:`PROFILES`) with random seed ``seed``."""
    if isinstance(profile, str):
        profile = CLEAN if profile == "clean" else PROFILES[profile]
    rng = np.random.default_rng([seed, *name.encode()])
    spec = MOTIONS[name]
    # Facing the sensor (which stands on -Z) at spec.facing_deg at the first frame.
    world = np.einsum("ij,tkj->tki", _rot_y(np.asarray(np.pi + np.radians(spec.facing_deg))),
                      truth_world(name, data_dir))
    frames = len(world)
    R, sensor, height = _sensor_pose(rng, profile)
    # The dancer's path centred in the sensor's view.
    hip = world[:, J("HipCenter")]
    world[..., [0, 2]] -= 0.5 * (hip.min(axis=0) + hip.max(axis=0))[[0, 2]]
    to_sensor = sensor - world[:, J("HipCenter")]
    to_sensor[:, 1] = 0.0
    facing_deg = np.degrees(_yaw_of(forward_of(world)) - _yaw_of(to_sensor))
    facing_deg -= 360.0 * np.round(facing_deg[0] / 360.0)
    truth = np.einsum("ij,tkj->tki", R, world - sensor)
    floor_plane = np.array([*(R @ [0.0, 1.0, 0.0]), height])

    p = _breathe(rng, truth, profile)
    states = np.full((frames, len(KINECT_V1)), TRACKED, dtype=np.int8)
    events = {key: np.zeros((frames, len(KINECT_V1)), dtype=bool)
              for key in ("glitch", "occluded", "limb_swapped")}
    if profile.occlusion_pull > 0:
        _occlude(p, states, profile, events["occluded"])
    _glitch(rng, p, states, profile, events["glitch"])
    p = _jitter(rng, p, profile)

    # Labels, as the sensor gives them: the whole body mirrored while facing away...
    mirror = KINECT_V1.mirror
    swapped = _mirrored_when_away(rng, facing_deg, profile)
    p[swapped] = p[swapped][:, mirror]
    states[swapped] = states[swapped][:, mirror]
    # ...and single limbs trading sides where they cross in the sensor's view.
    limb = _limb_swaps(rng, p, profile)
    index = np.where(limb, mirror[None, :], np.arange(len(KINECT_V1))[None, :])
    p = np.take_along_axis(p, index[..., None], axis=1)
    states = np.take_along_axis(states, index, axis=1)
    events["swapped"] = swapped
    events["limb_swapped"] = limb

    dropout = np.zeros(frames, dtype=bool)
    for start, stop in _events(rng, frames, profile.dropouts_per_min, profile.dropout_frames, start=1):
        dropout[start:stop] = True
    lost = rng.random(frames) < profile.lost_frames
    lost[0] = False
    dropout[0] = False
    events["dropout"], events["lost"] = dropout, lost

    keep = np.flatnonzero(~lost)
    times_s = keep / FPS
    if profile.time_jitter_s > 0 and len(keep) > 1:
        times_s = times_s + np.concatenate([[0.0], rng.normal(0.0, profile.time_jitter_s, len(keep) - 1)])
        # A timestamp never goes back: at least 1 ms after the one before.
        step = np.arange(len(keep)) * _MIN_STEP_S
        times_s = np.maximum.accumulate(times_s - step) + step
    positions = p[keep].astype(np.float32)
    states_out = states[keep]
    gone = dropout[keep]
    positions[gone] = np.nan
    states_out[gone] = NOT_TRACKED
    body_ids = np.where(gone, 0, 1).astype(np.uint64)[:, None]
    floor = None
    if profile.floor_plane:
        floor = np.tile(floor_plane.astype(np.float32), (len(keep), 1))
    motion = Motion(KINECT_V1, positions[:, None], states_out[:, None], times_s, body_ids,
                    fps_nominal=FPS, floor_planes=floor,
                    meta={"source": f"{name}-{profile.name}-{seed}", "format": "simulated",
                          "sensor": "simulated kinect_v1",
                          "title": f"{spec.description} as a {profile.name} Kinect"})
    return SimulatedTake(name=name, profile=profile, seed=seed, motion=motion, truth_m=truth,
                         frame_of_record=keep, events=events, facing_deg=facing_deg,
                         floor_plane=floor_plane)


# --- calibration --------------------------------------------------------------------------------

# The jitter proper of the table's datasets: their median distance from the neighbours'
# midpoint, measured by stream_figures over every file of the dataset (tests/test_kinect_sim.py
# checks it).  The table's jitter column is an RMS, led by glitches and swaps.
REAL_JITTER_MEDIAN_MM = {"msrc12": 1.1, "precog": 3.2, "utkinect": 6.7, "msr_action3d": 8.1,
                         "labanotation": 0.5, "keraal": 1.6}
# The Kinect v2 datasets' figures on the joints a v1 skeleton has, as a share of the
# table's (all 25 joints), measured by motion_figures(v1_joints=True) over their files: the
# v1 simulator is calibrated to the table's row times this share.
V1_SHARE = {"keraal": (0.32, 0.46, 0.73, 0.74), "labanotation": (0.22, 0.06, 0.81, 0.66)}

# The figures calibrate() fits, each with the profile field that moves it most: the distal
# joints' extra jitter flips the short hand and foot bones (turns over 45 degrees), the glitch
# rate makes the turns over 90, the breathing the bone CV, the glitches' size the RMS jitter,
# and the jitter SD the median jitter of the sensor's error.
_KNOBS = (("distal_jitter", "turns45_per_min"), ("glitches_per_min", "turns90_per_min"),
          ("breathing", "bone_cv_pct"), ("glitch_m", "jitter_mm"), ("jitter_m", "jitter_median_mm"))


# The smallest jump a glitch makes (metres): smaller is jitter.
MIN_GLITCH_M = 0.1


@dataclass(frozen=True)
class Calibration:
    """What a profile reaches: ``figures`` the table's, over its calm records
    (:meth:`SimulatedTake.figures`), ``noise`` the sensor's error alone
    (:meth:`SimulatedTake.jitter_figures`), both pooled."""

    figures: StreamFigures
    noise: StreamFigures

    def value(self, name: str) -> float:
        return getattr(self.noise if name == "jitter_median_mm" else self.figures, name)


def simulated_figures(profile: NoiseProfile, seeds=range(10), motions=tuple(MOTIONS),
                      data_dir: Path = SHARED_DATA) -> Calibration:
    """The figures of ``profile`` pooled over ``motions`` x ``seeds``."""
    takes = [simulate(m, profile, s, data_dir=data_dir) for m in motions for s in seeds]
    return Calibration(StreamFigures.pooled([t.figures() for t in takes]),
                       StreamFigures.pooled([t.jitter_figures() for t in takes]))


def profile_target(dataset: str) -> dict[str, float]:
    """What a profile following ``dataset``'s row of the table must reach (:data:`_KNOBS`)."""
    row = np.multiply(ISSUE_TABLE[dataset], V1_SHARE.get(dataset, 1.0))
    return {"turns45_per_min": row[0], "turns90_per_min": row[1], "bone_cv_pct": row[2],
            "jitter_mm": row[3], "jitter_median_mm": REAL_JITTER_MEDIAN_MM[dataset]}


def calibrate(profile: NoiseProfile, target: dict[str, float], *, iterations: int = 12,
              seeds=range(10), data_dir: Path = SHARED_DATA, report=None) -> NoiseProfile:
    """``profile`` with its knobs (:data:`_KNOBS`) scaled so that its pooled figures
    approach ``target`` (:func:`profile_target`): a fixed-point iteration, each knob
    multiplied by (target / measured) ** 0.5 of the figure it moves most (at most a
    factor of 2 a step).  ``report`` gets a line per iteration.
    """
    for i in range(iterations):
        reached = simulated_figures(profile, seeds, data_dir=data_dir)
        if report:
            report(f"{profile.name} {i}: " + "  ".join(
                f"{name} {reached.value(name):.3g}/{target[name]:.3g}" for _, name in _KNOBS))
        factors = {knob: float(np.clip((target[name] / max(reached.value(name), 1e-3)) ** 0.5, 0.5, 2.0))
                   for knob, name in _KNOBS}
        profile = profile.scaled(**factors)
        # The distal joints jitter at least as much as the others; a glitch is a jump.
        small, large = profile.glitch_m
        profile = dataclasses.replace(profile, distal_jitter=max(profile.distal_jitter, 1.0),
                                      glitch_m=(max(small, MIN_GLITCH_M), max(large, 2 * MIN_GLITCH_M)))
    return profile


def print_calibration(report=print) -> None:
    """Calibrate every profile of :data:`PROFILES` from where it stands and print the
    fields to write back (``benchmarks/calibrate_sim.py`` runs this)."""
    for name, profile in PROFILES.items():
        fitted = calibrate(profile, profile_target(PROFILE_TARGETS[name]), report=report)
        report(f"{name}: jitter_m=({', '.join(f'{v:.5f}' for v in fitted.jitter_m)}), "
               f"distal_jitter={fitted.distal_jitter:.3f}, breathing={fitted.breathing:.4f}, "
               f"glitches_per_min={fitted.glitches_per_min:.2f}, "
               f"glitch_m=({', '.join(f'{v:.3f}' for v in fitted.glitch_m)})")

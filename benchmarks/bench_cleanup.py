"""Issue 10's judging bench: does cleanup bring the BVH closer to the dancer?

Simulated Kinect v1 streams with known truth (``tests/kinect_sim.py``: CMU
optical mocap with every failure mode of the issue, calibrated to its table)
are converted to BVH with cleanup (``convert_to_bvh_files(..., clean=True)``)
and without (``clean=False``, the exact conversion); each BVH is read back
(:func:`convert.bvh.read_bvh`, forward kinematics, the Kinect joints found as
``convert.check`` finds them, :func:`convert.rig.bvh_to_camera`) and measured
against the truth on the same time grid (BVH frame k is truth frame k: the
simulated stream starts at t = 0 with the truth):

1. bone-direction error (degrees) over the 19 Kinect bones, every frame:
   mean and p99; target clean/off: mean <= 40 %, p99 <= 30 %;
2. joint position error (metres) after one similarity alignment over the
   whole take (Umeyama: scale, rotation, translation): mean; target <= 60 %;
3. rotation flips of the BVH's own: a local joint rotation turning by more
   than 90 degrees in one frame while the truth's bones there do not
   (:func:`convert.check.flips_at_joint`); target clean/off <= 5 %;
4. clean dance passes through: the noiseless truth itself (every joint
   TRACKED) converted with cleanup stays within 1 degree mean and 5 degrees
   p99 of the truth;
5. real recordings (every Kinect dataset file in ``../shared/data``): one-frame
   rotation jumps over 90 degrees with cleanup <= 20 % of those without.

Bone directions are compared after the rotation of the same alignment: a
levelled floor turns the whole take (the simulated sensors are pitched 4-12
degrees) and is not an error; one rotation for the whole take hides no
frame's error.  ``align`` in the tables is that rotation in degrees.

Each motion x profile is one row (off, clean, the ratios and whether each
meets its target), then the rows pooled per profile.  A Blender spot check
imports one cleaned BVH into Blender 3.4 (``tests/blender/fk_dump.py``) and
compares its joints with our forward kinematics (within 1e-4 of the bone
length).  Exits 0 whatever the figures: a benchmark prints them.

    .venv/bin/python benchmarks/bench_cleanup.py [--quick] [--steps swaps,glitches]
        [--motions 131_01,...] [--profiles keraal,...] [--seed N] [--no-real] [--no-blender]

``--steps`` runs only those cleanup steps (in the given order, through
:func:`convert.cleanup.clean_body`) instead of the default cleanup, so that
a step's own effect shows; ``--quick`` keeps the first 6 s of each motion,
one seed, and skips Blender.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from convert.bvh import Bvh, forward_kinematics, joint_rotations, read_bvh  # noqa: E402
from convert.check import angles_deg, flips_at_joint, source_points  # noqa: E402
from convert.errors import ConvertError  # noqa: E402
from convert.motion import Motion  # noqa: E402
from convert.profiles import source_mapping  # noqa: E402
from convert.rig import bvh_to_camera  # noqa: E402
from convert.rotations import kabsch_from_covariance  # noqa: E402
from convert.skeleton import KINECT_V1  # noqa: E402
from tests.kinect_sim import (  # noqa: E402
    CLEAN, FPS, MOTIONS, PROFILES, REAL_DATASETS, SHARED_DATA, SimulatedTake, real_files, simulate)

# Cleanup steps by the name --steps uses: (module, function), in the default order.
STEPS = {"swaps": ("convert.cleanup.swaps", "undo_swaps"),
         "glitches": ("convert.cleanup.glitches", "remove_glitches"),
         "smooth": ("convert.cleanup.smooth", "smooth_track"),
         "floor": ("convert.cleanup.floor", "level_floor"),
         "contact": ("convert.cleanup.contact", "hold_planted_feet")}

# The targets: clean / off ratios, and the pass-through in degrees.
TARGETS = {"bone_mean": 0.40, "bone_p99": 0.30, "position": 0.60, "flips": 0.05}
PASS_MEAN_DEG, PASS_P99_DEG = 1.0, 5.0
REAL_JUMPS = 0.20
BLENDER_TOLERANCE = 1e-4
QUICK_S = 6.0


# --- converting --------------------------------------------------------------------------------

def add_steps_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--steps", help=f"only these cleanup steps, in order ({','.join(STEPS)})")


def chosen_steps(parser: argparse.ArgumentParser, option: str | None) -> tuple | None:
    """The step functions ``--steps`` names (every step by default) that exist, after
    saying which do not; None for the whole default cleanup, when it is all there (the
    pipeline's own ``clean=True`` and :func:`convert.cleanup.clean_track` run it)."""
    wanted = option.split(",") if option else list(STEPS)
    found, missing = [], []
    for name in wanted:
        if name not in STEPS:
            parser.error(f"unknown step {name!r} (known: {', '.join(STEPS)})")
        module, function = STEPS[name]
        try:
            found.append(getattr(importlib.import_module(module), function))
        except (ImportError, AttributeError):
            missing.append(name)
    if missing:
        print(f"cleanup steps not there yet: {', '.join(missing)}; cleaning with "
              f"{', '.join(n for n in wanted if n not in missing) or 'none'}")
    return None if not option and not missing else tuple(found)


@dataclasses.dataclass
class Conversion:
    path: Path
    seconds: float
    summary: str = ""


def convert(motion: Motion, out: Path, *, clean: bool, steps: tuple | None) -> Conversion:
    """``motion`` to the BVH file ``out``: the exact conversion (``clean`` False), the
    default cleanup (``steps`` None), or only ``steps`` before the exact conversion."""
    from convert.cleanup import clean_body
    from convert.pipeline import convert_to_bvh_files

    start = time.perf_counter()
    summary = ""
    if clean and steps is not None:
        motion, report = clean_body(motion, 0, steps=steps)
        summary = report.summary()
        clean = False
    converted = convert_to_bvh_files(motion, out, clean=clean, overwrite=True)
    if converted[0].cleanup is not None:
        summary = converted[0].cleanup.summary()
    return Conversion(out, time.perf_counter() - start, summary)


# --- measuring ---------------------------------------------------------------------------------

def kinect_points(bvh: Bvh) -> np.ndarray:
    """(frames, 20, 3) camera-space metres of the Kinect v1 joints in a dancecap BVH file."""
    source, end_source = source_mapping(bvh.skeleton.names, KINECT_V1)
    positions, end_sites = forward_kinematics(bvh)
    points = source_points(positions, end_sites, source, end_source, len(KINECT_V1))
    return bvh_to_camera(points, "cm")


def similarity(x: np.ndarray, y: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """(s, R, t) minimising sum |s R x + t - y|^2 over points (K, 3) (Umeyama 1991)."""
    mx, my = x.mean(axis=0), y.mean(axis=0)
    xc, yc = x - mx, y - my
    H = xc.T @ yc
    R = kabsch_from_covariance(H)
    s = float(np.trace(R @ H) / np.sum(xc * xc))
    return s, R, my - s * R @ mx


def flips(bvh: Bvh, truth_m: np.ndarray) -> int:
    """The BVH's local rotations turning > 90 degrees in one frame where the truth does not."""
    source, _ = source_mapping(bvh.skeleton.names, KINECT_V1)
    n = len(truth_m)
    valid = np.ones(truth_m.shape[:2], dtype=bool)
    total = 0
    for j in range(bvh.skeleton.n_joints):
        Q = joint_rotations(bvh, j)
        if Q is not None:
            total += flips_at_joint(Q.T[:n], int(source[j]), truth_m, valid, KINECT_V1.parents)
    return total


def jumps(bvh: Bvh) -> int:
    """Every local rotation turning > 90 degrees in one frame (no truth to excuse one)."""
    none = np.zeros((bvh.n_frames, 0, 3))
    return sum(flips_at_joint(Q.T, -1, none, np.zeros((bvh.n_frames, 0), bool), KINECT_V1.parents)
               for Q in (joint_rotations(bvh, j) for j in range(bvh.skeleton.n_joints))
               if Q is not None)


@dataclasses.dataclass
class Errors:
    """One BVH against the truth: every bone-direction error (degrees), every joint's
    aligned position error (metres), the flips, and the alignment's rotation (degrees)."""

    bone_deg: np.ndarray
    position_m: np.ndarray
    flips: int
    align_deg: float
    bone_camera_deg: np.ndarray | None = None  # without the alignment, in the sensor's frame

    @property
    def bone_mean(self) -> float:
        return float(np.mean(self.bone_deg))

    @property
    def bone_p99(self) -> float:
        return float(np.percentile(self.bone_deg, 99))

    @property
    def position(self) -> float:
        return float(np.mean(self.position_m))

    @staticmethod
    def pooled(errors: list["Errors"]) -> "Errors":
        return Errors(np.concatenate([e.bone_deg for e in errors]),
                      np.concatenate([e.position_m for e in errors]),
                      sum(e.flips for e in errors), float(np.mean([e.align_deg for e in errors])),
                      np.concatenate([e.bone_camera_deg for e in errors]))

    @property
    def bone_camera_mean(self) -> float:
        return float(np.mean(self.bone_camera_deg))

    @property
    def bone_camera_p99(self) -> float:
        return float(np.percentile(self.bone_camera_deg, 99))


def measure(path: Path, truth_m: np.ndarray) -> Errors:
    bvh = read_bvh(path)
    n = min(bvh.n_frames, len(truth_m))
    p = kinect_points(bvh)[:n]
    truth = truth_m[:n]
    s, R, t = similarity(p.reshape(-1, 3), truth.reshape(-1, 3))
    aligned = s * p @ R.T + t
    bones = KINECT_V1.bones
    bone = angles_deg(aligned[:, bones[:, 1]] - aligned[:, bones[:, 0]],
                      truth[:, bones[:, 1]] - truth[:, bones[:, 0]])
    align_deg = float(np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1.0, 1.0))))
    # The same without the alignment: the BVH's bones against the truth in the sensor's own
    # frame (where a levelled take differs by the tilt it corrected).
    camera = angles_deg(p[:, bones[:, 1]] - p[:, bones[:, 0]],
                        truth[:, bones[:, 1]] - truth[:, bones[:, 0]])
    return Errors(bone[np.isfinite(bone)].ravel(), np.linalg.norm(aligned - truth, axis=-1).ravel(),
                  flips(bvh, truth), align_deg, camera[np.isfinite(camera)].ravel())


# --- the simulated takes -----------------------------------------------------------------------

def first_seconds(take: SimulatedTake, seconds: float) -> SimulatedTake:
    """The take cut to its first ``seconds`` (records and truth alike)."""
    m = take.motion
    keep = m.times_s < seconds
    cut = {name: getattr(m, name)[keep] for name in ("positions_m", "states", "times_s", "body_ids")}
    if m.floor_planes is not None:
        cut["floor_planes"] = m.floor_planes[keep]
    frames = int(seconds * FPS)
    return dataclasses.replace(take, motion=dataclasses.replace(m, **cut),
                               truth_m=take.truth_m[:frames],
                               frame_of_record=take.frame_of_record[keep],
                               facing_deg=take.facing_deg[:frames])


def ratio(clean: float, off: float) -> float:
    return clean / off if off > 0 else (0.0 if clean == 0 else np.inf)


def verdicts(off: Errors, clean: Errors) -> dict[str, tuple[float, bool]]:
    out = {}
    for key, target in TARGETS.items():
        r = ratio(getattr(clean, key), getattr(off, key))
        out[key] = (r, r <= target)
    return out


def row(label: str, off: Errors, clean: Errors) -> str:
    v = verdicts(off, clean)
    cells = "  ".join(f"{v[k][0]:5.0%} {'ok' if v[k][1] else 'MISS'}" for k in TARGETS)
    return (f"{label:<22} off {off.bone_mean:5.1f} {off.bone_p99:6.1f} {100 * off.position:5.1f} "
            f"{off.flips:4d} | clean {clean.bone_mean:5.1f} {clean.bone_p99:6.1f} "
            f"{100 * clean.position:5.1f} {clean.flips:4d} {clean.align_deg:4.1f} | {cells}")


HEADER = (f"{'motion / profile':<22} off mean    p99 pos cm flips | clean mean   p99 pos cm "
          f"flips align | mean <=40%  p99 <=30%  pos <=60%  flips <=5%")


def simulated(motions, profiles, seeds, steps, folder: Path, quick: bool) -> dict[str, list]:
    """Prints a row per motion x profile x seed, then pooled per motion, per profile and
    over all; returns the pooled (off, clean) pairs by label."""
    print(f"Simulated streams ({', '.join(motions)} x {', '.join(profiles)}, seeds "
          f"{', '.join(map(str, seeds))}): bone direction error (deg) mean and p99, position "
          f"error after similarity alignment (cm), flips; clean/off ratios")
    print(HEADER)
    by_profile: dict[str, list] = {p: [] for p in profiles}
    by_motion: dict[str, list] = {m: [] for m in motions}
    for profile in profiles:
        for motion in motions:
            for seed in seeds:
                take = simulate(motion, profile, seed)
                if quick:
                    take = first_seconds(take, QUICK_S)
                stem = f"{motion}-{profile}-{seed}"
                off = convert(take.motion, folder / f"{stem}-off.bvh", clean=False, steps=None)
                on = convert(take.motion, folder / f"{stem}-clean.bvh", clean=True, steps=steps)
                e_off, e_on = measure(off.path, take.truth_m), measure(on.path, take.truth_m)
                by_profile[profile].append((e_off, e_on))
                by_motion[motion].append((e_off, e_on))
                print(row(f"{motion} / {profile}" + (f" #{seed}" if len(seeds) > 1 else ""),
                          e_off, e_on))
                print(f"{'':<22} cleanup {on.seconds - off.seconds:+.2f} s: {on.summary or '-'}")
    print("Pooled (every bone sample, joint sample and flip of the rows):")
    print(HEADER)
    pooled = {f"{m} / all": pairs for m, pairs in by_motion.items()}
    pooled.update({f"all / {p}": pairs for p, pairs in by_profile.items()})
    pooled["all / all"] = [pair for pairs in by_profile.values() for pair in pairs]
    for label, pairs in pooled.items():
        off, clean = Errors.pooled([o for o, _ in pairs]), Errors.pooled([c for _, c in pairs])
        print(row(label, off, clean))
        if label == "all / all":
            print(f"{'':<22} without the alignment, in the sensor's frame: bone mean "
                  f"{off.bone_camera_mean:.1f} -> {clean.bone_camera_mean:.1f} "
                  f"({ratio(clean.bone_camera_mean, off.bone_camera_mean):.0%}), p99 "
                  f"{off.bone_camera_p99:.1f} -> {clean.bone_camera_p99:.1f} "
                  f"({ratio(clean.bone_camera_p99, off.bone_camera_p99):.0%})")
    return pooled


def pass_through(motions, steps, folder: Path, quick: bool) -> list[Errors]:
    print(f"Clean dance passes through: the noiseless truth (every joint tracked) cleaned; "
          f"targets mean <= {PASS_MEAN_DEG:g} deg, p99 <= {PASS_P99_DEG:g} deg")
    results = []
    for motion in motions:
        take = simulate(motion, CLEAN)
        if quick:
            take = first_seconds(take, QUICK_S)
        on = convert(take.truth_motion(), folder / f"{motion}-truth-clean.bvh", clean=True, steps=steps)
        e = measure(on.path, take.truth_m)
        results.append(e)
        ok = e.bone_mean <= PASS_MEAN_DEG and e.bone_p99 <= PASS_P99_DEG
        print(f"  {motion:<14} mean {e.bone_mean:5.2f}  p99 {e.bone_p99:5.2f}  position "
              f"{100 * e.position:5.2f} cm  {'ok' if ok else 'MISS'}  ({on.summary or '-'})")
    return results


# Kinect recordings beyond the table's datasets: KERAAL's file without orientations.
MORE_REAL = ("keraal/positions_only/*.txt",)


def kinect_files() -> list[Path]:
    """Every Kinect dataset file in ../shared/data."""
    files = [path for dataset in REAL_DATASETS for path in real_files(dataset)]
    return files + [path for pattern in MORE_REAL for path in sorted(SHARED_DATA.glob(pattern))]


def real_recordings(steps, folder: Path) -> tuple[int, int]:
    from kinect.recordings import open_recording

    print(f"Real recordings: one-frame rotation jumps > 90 deg in the BVH, clean vs off "
          f"(target <= {REAL_JUMPS:.0%})")
    total_off = total_on = 0
    for path in kinect_files():
        motion = open_recording(path)
        try:
            off = convert(motion, folder / f"{path.stem}-off.bvh", clean=False, steps=None)
            on = convert(motion, folder / f"{path.stem}-clean.bvh", clean=True, steps=steps)
        except ConvertError as exc:
            print(f"  {path.name:<38} not converted: {exc}")
            continue
        j_off, j_on = jumps(read_bvh(off.path)), jumps(read_bvh(on.path))
        total_off += j_off
        total_on += j_on
        print(f"  {path.name:<38} off {j_off:5d}  clean {j_on:5d}")
    r = ratio(total_on, total_off)
    print(f"  all files: off {total_off}, clean {total_on}: {r:.0%} "
          f"{'ok' if r <= REAL_JUMPS else 'MISS'}")
    return total_off, total_on


def blender_check(motion: str, profile: str, steps, folder: Path) -> None:
    from tests.test_blender import BLENDER, compare, load_dump, run_blender, spread_frames

    if BLENDER is None:
        print("Blender spot check: skipped (Blender is not on PATH)")
        return
    take = simulate(motion, profile, 0)
    on = convert(take.motion, folder / f"{motion}-{profile}-blender.bvh", clean=True, steps=steps)
    dump = folder / "blender.npz"
    try:
        seconds = run_blender([(on.path, dump, spread_frames(read_bvh(on.path).n_frames, 12))])
        # compare() insists on 1e-3 of the bone length (tests/test_blender.py's tolerance).
        worst = compare(on.path, load_dump(dump))
    except AssertionError as failure:
        print(f"Blender spot check ({motion} / {profile}): MISS: {failure}")
        return
    print(f"Blender spot check ({motion} / {profile}, cleaned, 12 frames): joints within "
          f"{worst:.1e} of their bone length of our FK ({'ok' if worst <= BLENDER_TOLERANCE else 'MISS'}"
          f" against {BLENDER_TOLERANCE:g}; Blender {seconds:.1f} s)")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help=f"the first {QUICK_S:g} s of each "
                        "motion, one seed, no Blender")
    add_steps_option(parser)
    parser.add_argument("--motions", default=",".join(MOTIONS), help="motions (default: all)")
    parser.add_argument("--profiles", default=",".join(PROFILES), help="profiles (default: all)")
    parser.add_argument("--seeds", type=int, default=1, help="seeds per motion and profile")
    parser.add_argument("--no-real", action="store_true", help="skip the real recordings")
    parser.add_argument("--no-blender", action="store_true", help="skip the Blender spot check")
    args = parser.parse_args(argv)
    motions = args.motions.split(",")
    profiles = args.profiles.split(",")
    for name in motions:
        if name not in MOTIONS:
            parser.error(f"unknown motion {name!r} (known: {', '.join(MOTIONS)})")
    for name in profiles:
        if name not in PROFILES:
            parser.error(f"unknown profile {name!r} (known: {', '.join(PROFILES)})")
    steps = chosen_steps(parser, args.steps)
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        simulated(motions, profiles, range(1 if args.quick else args.seeds), steps, folder, args.quick)
        print()
        pass_through(motions, steps, folder, args.quick)
        if not args.no_real:
            print()
            real_recordings(steps, folder)
        if not (args.quick or args.no_blender):
            print()
            blender_check("salsa_follow", "keraal", steps, folder)
    print(f"\n{time.perf_counter() - start:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Kinect v2 against Vicon on the KERAAL takes: segment directions before and after cleanup.

``../shared/data/keraal`` holds two exercises (CTK, ELK) captured at the same
time by a Kinect v2 and a Vicon system whose rigid bodies ride on the
forearms, upper arms, thighs and tibias (see that folder's README).  For
each segment this prints the angle between the Kinect's bone (shoulder ->
elbow, elbow -> wrist, hip -> knee, knee -> ankle) and the Vicon segment's
direction, mean and p95 over the take, for the raw Kinect stream and for
the cleaned one (:func:`convert.cleanup.clean_track` on
:func:`convert.cleanup.track_of`).

The two systems share neither clock nor frame, so both are fitted first:

- **Time**: the Vicon rows are about twice the Kinect's and start elsewhere.
  Vicon row = offset + ratio x Kinect frame, with (ratio, offset) maximising
  the correlation of the wrists' and elbows' heights (Kinect WristX/ElbowX,
  Vicon XHand/XForearm, rotation-free signals) over a grid search.
- **Frame**: a Vicon rigid body's frame is fixed on its segment but not
  along it, so each segment's direction is a constant unit axis ``u`` in its
  body's frame, turned by the body's orientation ``R(t)``: ``d(t) = A R(t)
  u`` with ``A`` one rotation from the Vicon world to the Kinect's camera
  space.  ``A`` and every ``u`` are fitted to the stream being measured (raw
  and cleaned alike: cleanup levels the floor, which turns the whole take)
  by alternating least squares (``u``: the mean Kinect direction in the body
  frame; ``A``: Kabsch over every segment and frame), the worst 10 % of
  samples left out of each fit, started from the torso's lines (hips ->
  chest, right -> left shoulder and hip).  A constant offset between the
  Kinect's bone and the Vicon's axis is thereby not counted: the error is
  what changes over the take.

The Vicon quaternions are (x, y, z, w), as the dataset's documentation says
and the folder's README doubted: read so, the forearm -> hand vector is
constant in the forearm's frame (the consistency printed first; read as (w,
x, y, z) it is not).

    .venv/bin/python benchmarks/bench_keraal.py [--steps swaps,smooth]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from benchmarks.bench_cleanup import add_steps_option, chosen_steps  # noqa: E402
from convert.check import angles_deg  # noqa: E402
from convert.motion import Motion  # noqa: E402
from convert.rotations import kabsch  # noqa: E402
from convert.skeleton import KINECT_V2  # noqa: E402
from tests.kinect_sim import SHARED_DATA  # noqa: E402

FOLDER = SHARED_DATA / "keraal"
EXERCISES = ("CTK", "ELK")

# Segment: (Kinect v2 joint at its start, at its end, Vicon rigid body).
SEGMENTS = {
    f"{side.lower()} {part}": (f"{a}{side}", f"{b}{side}", f"{side}{body}")
    for side in ("Right", "Left")
    for part, a, b, body in (("arm", "Shoulder", "Elbow", "Arm"), ("forearm", "Elbow", "Wrist", "Forearm"),
                             ("thigh", "Hip", "Knee", "Thigh"), ("tibia", "Knee", "Ankle", "Tibia"))}
# Heights that move together in both systems, for the time fit: (Kinect joint, Vicon body).
TIME_SIGNALS = (("WristRight", "RightHand"), ("WristLeft", "LeftHand"),
                ("ElbowRight", "RightForearm"), ("ElbowLeft", "LeftForearm"))
# Torso lines to start the frame fit from: (Kinect from, to), (Vicon from, to).
TORSO_LINES = ((("SpineBase", "SpineShoulder"), ("Hips", "Chest")),
               (("ShoulderRight", "ShoulderLeft"), ("RightShoulder", "LeftShoulder")),
               (("HipRight", "HipLeft"), ("RightThigh", "LeftThigh")))
# The time fit's first grid: Vicon rows per Kinect frame, and the Vicon row of Kinect frame 0.
RATIOS = np.arange(1.80, 2.20 + 1e-9, 0.01)
OFFSETS = np.arange(-60.0, 60.0 + 1e-9, 2.0)
# The two takes must overlap over this fraction of the Kinect's frames.
MIN_OVERLAP = 0.7
TRIM = 0.9
FIT_ROUNDS = 20


def read(exercise: str) -> tuple[Motion, Motion]:
    from kinect.recordings import open_recording

    return (open_recording(FOLDER / f"G3-Kinect-{exercise}-P1T1-Unknown-C-0.txt"),
            open_recording(FOLDER / f"G3-Vicon-{exercise}-P1T1-Unknown-C-0.txt"))


def quaternion_order_evidence(vicon_path: Path) -> dict[str, float]:
    """How constant the forearm -> hand vector is in the forearm's frame (1 = constant),
    reading the file's quaternions as (x, y, z, w) and as (w, x, y, z)."""
    from kinect.datasets import KERAAL_VICON

    rows = np.loadtxt(vicon_path).reshape(-1, len(KERAAL_VICON), 7)
    forearm, hand = KERAAL_VICON.index("RightForearm"), KERAAL_VICON.index("RightHand")
    d = rows[:, hand, :3] - rows[:, forearm, :3]
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    out = {}
    for order, columns in (("xyzw", [3, 4, 5, 6]), ("wxyz", [4, 5, 6, 3])):
        local = Rotation.from_quat(rows[:, forearm][:, columns]).inv().apply(d)
        out[order] = float(np.linalg.norm(local.mean(axis=0)))
    return out


def time_fit(kinect: np.ndarray, vicon: Motion) -> tuple[float, float, float]:
    """(ratio, offset, correlation): Vicon row = offset + ratio x Kinect frame.

    ``kinect`` (F, 25, 3) positions (the raw stream's: time does not depend on
    cleanup).  A grid search over :data:`RATIOS` x :data:`OFFSETS`, then again on a
    grid ten times finer around the best.
    """
    k = np.stack([kinect[:, KINECT_V2.index(a), 1] for a, _ in TIME_SIGNALS], axis=1)
    v = np.stack([vicon.positions_m[:, 0, vicon.joint_set.index(b), 1] for _, b in TIME_SIGNALS], axis=1)
    frames = np.arange(len(k))
    rows = np.arange(len(v))

    def correlation(ratio: float, offset: float) -> float:
        at = offset + ratio * frames
        inside = (at >= 0) & (at <= rows[-1]) & np.isfinite(k).all(axis=1)
        if inside.sum() < MIN_OVERLAP * len(frames):
            return -np.inf
        return float(np.mean([np.corrcoef(k[inside, c], np.interp(at[inside], rows, v[:, c]))[0, 1]
                              for c in range(k.shape[1])]))

    ratios, offsets = RATIOS, OFFSETS
    for _ in range(2):
        corr, ratio, offset = max((correlation(r, o), r, o) for r in ratios for o in offsets)
        dr, do = (ratios[1] - ratios[0]), (offsets[1] - offsets[0])
        ratios = ratio + np.linspace(-dr, dr, 21)
        offsets = offset + np.linspace(-do, do, 21)
    return float(ratio), float(offset), corr


def vicon_rotations(vicon: Motion, at: np.ndarray) -> dict[str, np.ndarray]:
    """(F, 3, 3) each segment body's rotation at the (fractional) Vicon rows ``at``
    (NaN outside the Vicon take)."""
    rows = np.arange(vicon.n_frames)
    inside = (at >= 0) & (at <= rows[-1])
    out = {}
    for _, _, body in SEGMENTS.values():
        Q = vicon.orientations_abs[:, 0, vicon.joint_set.index(body)].astype(np.float64)
        R = np.full((len(at), 3, 3), np.nan)
        R[inside] = Slerp(rows, Rotation.from_quat(Q))(at[inside]).as_matrix()
        out[body] = R
    return out


def kinect_directions(positions_m: np.ndarray) -> dict[str, np.ndarray]:
    """(F, 3) unit direction of each segment's Kinect bone, NaN where missing."""
    out = {}
    for name, (a, b, _) in SEGMENTS.items():
        d = positions_m[:, KINECT_V2.index(b)] - positions_m[:, KINECT_V2.index(a)]
        out[name] = d / np.linalg.norm(d, axis=1, keepdims=True)
    return out


def torso_start(positions_m: np.ndarray, vicon: Motion, at: np.ndarray) -> np.ndarray:
    """The rotation A (Vicon world -> Kinect camera) fitting the torso's lines."""
    rows = np.arange(vicon.n_frames)
    v_pos = vicon.positions_m[:, 0].astype(np.float64)
    ks, vs = [], []
    for (ka, kb), (va, vb) in TORSO_LINES:
        k = positions_m[:, KINECT_V2.index(kb)] - positions_m[:, KINECT_V2.index(ka)]
        line = v_pos[:, vicon.joint_set.index(vb)] - v_pos[:, vicon.joint_set.index(va)]
        v = np.stack([np.interp(at, rows, line[:, c]) for c in range(3)], axis=1)
        ok = np.isfinite(k).all(axis=1) & (at >= 0) & (at <= rows[-1])
        ks.append(k[ok] / np.linalg.norm(k[ok], axis=1, keepdims=True))
        vs.append(v[ok] / np.linalg.norm(v[ok], axis=1, keepdims=True))
    return kabsch(np.concatenate(vs), np.concatenate(ks))


def fit_frame(k_dirs: dict, R_body: dict, A: np.ndarray) -> tuple[np.ndarray, dict]:
    """Alternating least squares for A and each segment's body axis u (module docstring)."""
    u: dict[str, np.ndarray] = {}
    keep = {name: np.isfinite(k_dirs[name]).all(axis=1) & np.isfinite(R_body[body][:, 0, 0])
            for name, (_, _, body) in SEGMENTS.items()}
    for _ in range(FIT_ROUNDS):
        for name, (_, _, body) in SEGMENTS.items():
            # The Kinect direction in the body's frame: R^T A^T k.
            local = np.einsum("tji,tj->ti", R_body[body][keep[name]], k_dirs[name][keep[name]] @ A)
            mean = local.mean(axis=0)
            u[name] = mean / np.linalg.norm(mean)
        vicon = np.concatenate([R_body[body][keep[name]] @ u[name] for name, (_, _, body) in SEGMENTS.items()])
        kinect = np.concatenate([k_dirs[name][keep[name]] for name in SEGMENTS])
        A = kabsch(vicon, kinect)
        # Trim: the next round fits only the samples within the TRIM quantile of error.
        errors = {name: errors_deg(k_dirs[name], R_body[body], A, u[name])
                  for name, (_, _, body) in SEGMENTS.items()}
        limit = np.nanpercentile(np.concatenate(list(errors.values())), 100 * TRIM)
        keep = {name: np.isfinite(e) & (e <= limit) for name, e in errors.items()}
    return A, u


def errors_deg(k_dir: np.ndarray, R_body: np.ndarray, A: np.ndarray, u: np.ndarray) -> np.ndarray:
    """(F,) angle between the Kinect bone and the Vicon segment, NaN where either is missing."""
    return angles_deg(k_dir, (R_body @ u) @ A.T)


def measure(positions_m: np.ndarray, vicon: Motion, at: np.ndarray) -> tuple[dict, np.ndarray]:
    """Per segment the errors (degrees, every frame both see), and the fitted A."""
    k_dirs = kinect_directions(positions_m)
    R_body = vicon_rotations(vicon, at)
    A, u = fit_frame(k_dirs, R_body, torso_start(positions_m, vicon, at))
    out = {}
    for name, (_, _, body) in SEGMENTS.items():
        e = errors_deg(k_dirs[name], R_body[body], A, u[name])
        out[name] = e[np.isfinite(e)]
    return out, A


def cleaned_positions(kinect: Motion, steps) -> tuple[np.ndarray, str, float]:
    """The cleaned stream's (F, 25, 3) positions, cleanup's summary and its seconds."""
    from convert.cleanup import clean_track, track_of

    start = time.perf_counter()
    track, report = clean_track(track_of(kinect, 0), steps=steps)
    positions = np.where(track.seen[..., None], track.positions_m, np.nan)
    return positions, report.summary(), time.perf_counter() - start


def stats(e: np.ndarray) -> str:
    return f"{np.mean(e):6.1f} {np.percentile(e, 95):6.1f}" if e.size else f"{'-':>6} {'-':>6}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_steps_option(parser)
    args = parser.parse_args(argv)
    steps = chosen_steps(parser, args.steps)
    start = time.perf_counter()
    evidence = quaternion_order_evidence(FOLDER / "G3-Vicon-CTK-P1T1-Unknown-C-0.txt")
    print(f"Vicon quaternion order: forearm -> hand constancy in the forearm's frame "
          f"{evidence['xyzw']:.3f} read as (x, y, z, w), {evidence['wxyz']:.3f} as (w, x, y, z)")
    pooled = {"raw": {n: [] for n in SEGMENTS}, "clean": {n: [] for n in SEGMENTS}}
    for exercise in EXERCISES:
        kinect, vicon = read(exercise)
        raw = kinect.positions_m[:, 0].astype(np.float64)
        ratio, offset, corr = time_fit(raw, vicon)
        at = offset + ratio * np.arange(kinect.n_frames)
        print(f"\n{exercise}: {kinect.n_frames} Kinect frames, {vicon.n_frames} Vicon rows; "
              f"Vicon row = {offset:+.1f} + {ratio:.3f} x Kinect frame (heights correlate {corr:.3f})")
        streams = {"raw": raw}
        clean, summary, seconds = cleaned_positions(kinect, steps)
        streams["clean"] = clean
        print(f"  cleanup ({seconds:.2f} s): {summary or '-'}")
        results = {}
        for label, positions in streams.items():
            results[label], A = measure(positions, vicon, at)
            results[label + "_A"] = A
        turn = np.degrees(Rotation.from_matrix(results["raw_A"].T @ results["clean_A"]).magnitude())
        print(f"  frame fits of raw and cleaned differ by {turn:.1f} deg (levelling and refit)")
        print(f"  {'segment (deg)':<16}{'raw mean':>9}{'p95':>7}{'clean mean':>12}{'p95':>7}{'frames':>8}")
        for name in SEGMENTS:
            for label in ("raw", "clean"):
                pooled[label][name].append(results[label][name])
            print(f"  {name:<16} {stats(results['raw'][name])}     {stats(results['clean'][name])}"
                  f"{results['raw'][name].size:8d}")
        every = {label: np.concatenate([results[label][n] for n in SEGMENTS]) for label in ("raw", "clean")}
        print(f"  {'all segments':<16} {stats(every['raw'])}     {stats(every['clean'])}")
    print("\nBoth exercises pooled:")
    print(f"  {'segment (deg)':<16}{'raw mean':>9}{'p95':>7}{'clean mean':>12}{'p95':>7}")
    for name in SEGMENTS:
        r, c = (np.concatenate(pooled[label][name]) for label in ("raw", "clean"))
        print(f"  {name:<16} {stats(r)}     {stats(c)}")
    r, c = (np.concatenate([np.concatenate(pooled[label][n]) for n in SEGMENTS]) for label in ("raw", "clean"))
    print(f"  {'all segments':<16} {stats(r)}     {stats(c)}")
    print(f"\n{time.perf_counter() - start:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Why convert.cleanup.smooth smooths as it does: the candidates measured side by side.

Each candidate smooths the same simulated Kinect v1 streams (``tests/kinect_sim.py``: CMU
optical mocap as Kinect joints with known truth), with one failure mode at a time:

- ``jitter``: the jitter of the simulator's ``precog`` and ``utkinect`` profiles alone
  (per axis, depth worst, distal joints worse, correlated from frame to frame);
- ``inferred``: the ``utkinect`` jitter plus arm joints hidden behind the torso, pulled
  40 % of the way toward it and marked INFERRED;
- ``gaps``: the ``precog`` jitter plus holes of 2-12 frames in the limbs' joints (as the
  glitch step leaves them), 20 per take;
- ``clean``: the noiseless truth (every joint tracked), which must pass through;
- ``kick``: a still pose whose right leg kicks (foot at 8 m/s at the fastest), clean and
  with the ``utkinect`` jitter: the foot's peak speed kept;

and prints, against the truth: the bone-direction error (mean and p99, degrees, over the
19 bones), the joint position error (RMS, mm), the jitter (the issue's measure, mm RMS)
and the time to smooth a 1-hour take (108,000 frames, 20 joints; CPU seconds, best of 3).

The candidates:

- ``raw``: no smoothing;
- ``rts-jerk``: :func:`convert.cleanup.smooth.smooth_track` (the RTS smoother of a
  constant-acceleration model as one banded system per joint, weights from the
  tracking state, short gaps filled, bones kept), one jerk penalty for a joint's three
  axes from their mean noise;
- ``rts-jerk-axes``: the same with a penalty per axis (three factorisations per joint);
- ``butter``: Butterworth, 3rd order, ``scipy.signal.filtfilt`` (so 6th-order zero-phase,
  the same roll-off as ``rts-jerk``) at the same data-chosen cutoff, on each gap-free
  stretch after short gaps are filled by linear interpolation; INFERRED taken as tracked;
- ``savgol``: Savitzky-Golay, cubic, window from the same cutoff (Schafer's rule), on
  the same linearly filled stretches.

    .venv/bin/python benchmarks/bench_smooth_choice.py [--seeds N]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from scipy.signal import butter, filtfilt, savgol_filter

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from convert.cleanup import Track, track_of  # noqa: E402
from convert.cleanup import smooth as sm  # noqa: E402
from convert.motion import INFERRED, NOT_TRACKED, TRACKED  # noqa: E402
from convert.skeleton import KINECT_V1  # noqa: E402
from scipy.linalg.lapack import dpbtrf, dpbtrs  # noqa: E402
from tests import kinect_sim  # noqa: E402
from tests.fast_moves import kick  # noqa: E402

FPS = kinect_sim.FPS
J = KINECT_V1.index
BONES = KINECT_V1.bones
LIMBS = [J(n) for n in ("ElbowLeft", "WristLeft", "HandLeft", "ElbowRight", "WristRight",
                        "HandRight", "KneeLeft", "AnkleLeft", "FootLeft", "KneeRight",
                        "AnkleRight", "FootRight")]


# --- candidates --------------------------------------------------------------------------------

def rts_jerk(track: Track) -> np.ndarray:
    return sm.smooth_track(track)[0].positions_m


def _smooth_joint_per_axis(y, w, stretch, penalty, lam, variances):
    bands_unit = penalty.bands(stretch, 1.0)
    rhs = np.where(w > 0, y.T, 0.0) * w
    out = np.empty((3, len(y)))
    for axis in range(3):
        bands = lam * variances[axis] / np.mean(variances) * bands_unit
        bands[:, 0] += w + (stretch < 0)
        factor, _ = dpbtrf(bands.T, lower=1, overwrite_ab=1)
        out[axis], _ = dpbtrs(factor, rhs[axis], lower=1)
    return out.T


def rts_jerk_axes(track: Track) -> np.ndarray:
    """smooth_track with a jerk penalty per axis: its noise kept as it measures it, and its
    _smooth_joint swapped for one that factorises per axis (the joints come in order)."""
    original_noise, original_smooth = sm._noise_m, sm._smooth_joint
    measured = {}

    def noise(*args):
        measured["noise"] = original_noise(*args)
        measured["joints"] = iter(range(len(measured["noise"])))
        return measured["noise"]

    def per_axis(y, w, stretch, penalty, lam):
        j = next(measured["joints"])
        while not np.any(np.isfinite(track.positions_m[:, j])):
            j = next(measured["joints"])
        return _smooth_joint_per_axis(y, w, stretch, penalty, lam, measured["noise"][j] ** 2)

    sm._noise_m, sm._smooth_joint = noise, per_axis
    try:
        return sm.smooth_track(track)[0].positions_m
    finally:
        sm._noise_m, sm._smooth_joint = original_noise, original_smooth


def _cutoffs_hz(track: Track) -> np.ndarray:
    """(J,) the cutoff rts-jerk's penalty gives each joint: half gain where
    sigma^2 / q * step * omega^6 = 1 (uniform steps, every sample tracked)."""
    seen = track.seen
    stretch = np.stack([sm._stretches(track.times_s, seen[:, j], sm.MAX_FILL_GAP_S)
                        for j in range(seen.shape[1])], axis=1)
    penalty = sm._Penalty(sm._regular_steps(track.times_s))
    noise = sm._noise_m(penalty.jerk, track.positions_m, track.states == TRACKED, stretch)
    variance = np.mean(noise ** 2, axis=1)
    step_s = np.median(np.diff(track.times_s))
    return (sm.JERK_DENSITY_M2_S5 / (variance * step_s)) ** (1.0 / 6.0) / (2 * np.pi)


def _filled_pieces(track: Track, j: int):
    """Joint j's stretches, short gaps filled linearly: (frames, values (n, 3)) each."""
    seen = track.seen[:, j]
    stretch = sm._stretches(track.times_s, seen, sm.MAX_FILL_GAP_S)
    for label in np.unique(stretch[stretch >= 0]):
        frames = np.flatnonzero(stretch == label)
        known = frames[seen[frames]]
        values = np.stack([np.interp(track.times_s[frames], track.times_s[known],
                                     track.positions_m[known, j, axis]) for axis in range(3)], 1)
        yield frames, values


def butterworth(track: Track) -> np.ndarray:
    out = np.full_like(track.positions_m, np.nan)
    nyquist = 0.5 * FPS
    for j, cutoff in enumerate(_cutoffs_hz(track)):
        b, a = butter(3, min(cutoff / nyquist, 0.99))
        for frames, values in _filled_pieces(track, j):
            # filtfilt needs more than 3 * max(len(a), len(b)) samples.
            out[frames, j] = (filtfilt(b, a, values, axis=0) if len(frames) > 12 else values)
    return out


def savitzky_golay(track: Track) -> np.ndarray:
    out = np.full_like(track.positions_m, np.nan)
    nyquist = 0.5 * FPS
    for j, cutoff in enumerate(_cutoffs_hz(track)):
        # Schafer (2011): a cubic's half window M for a cutoff fc (of Nyquist):
        # fc = (N + 1) / (3.2 M - 4.6).
        half = max(2, int(round((4.0 * nyquist / cutoff + 4.6) / 3.2)))
        for frames, values in _filled_pieces(track, j):
            window = min(2 * half + 1, len(frames) - (1 - len(frames) % 2))
            out[frames, j] = (savgol_filter(values, window, 3, axis=0) if window > 4 else values)
    return out


CANDIDATES = {"raw": lambda track: track.positions_m, "rts-jerk": rts_jerk,
              "rts-jerk-axes": rts_jerk_axes, "butter": butterworth, "savgol": savitzky_golay}


# --- streams -----------------------------------------------------------------------------------

def jitter_of(profile: str, **extra) -> kinect_sim.NoiseProfile:
    p = kinect_sim.PROFILES[profile]
    return kinect_sim.NoiseProfile(f"{profile}-jitter", jitter_m=p.jitter_m,
                                   jitter_rho=p.jitter_rho, distal_jitter=p.distal_jitter, **extra)


def with_gaps(track: Track, rng, count: int = 20) -> Track:
    positions, states = track.positions_m.copy(), track.states.copy()
    for _ in range(count):
        j = rng.choice(LIMBS)
        start = rng.integers(1, len(states) - 14)
        stop = start + rng.integers(2, 13)
        positions[start:stop, j] = np.nan
        states[start:stop, j] = NOT_TRACKED
    return track.replace(positions_m=positions, states=states)


def scenario(name: str, seeds):
    """(track, truth (F, 20, 3), samples to measure (F, 20)) of every motion and seed."""
    for motion in kinect_sim.MOTIONS:
        for seed in seeds:
            rng = np.random.default_rng([seed, 7])
            if name == "clean":
                take = kinect_sim.simulate(motion, kinect_sim.CLEAN)
                yield track_of(take.truth_motion(), 0), take.truth_m, None
                break
            profile = {"jitter-precog": jitter_of("precog"),
                       "jitter-utkinect": jitter_of("utkinect"),
                       "inferred": jitter_of("utkinect", occlusion_pull=0.4),
                       "gaps": jitter_of("precog")}[name]
            take = kinect_sim.simulate(motion, profile, seed)
            track = track_of(take.motion, 0)
            if name == "gaps":
                track = with_gaps(track, rng)
            measured = ~track.seen if name == "gaps" else (track.states == INFERRED
                                                            if name == "inferred" else None)
            yield track, take.truth_m[take.frame_of_record], measured


def figures(positions: np.ndarray, truth: np.ndarray, measured: np.ndarray | None):
    ok = np.isfinite(positions).all(-1)
    a = positions[:, BONES[:, 1]] - positions[:, BONES[:, 0]]
    b = truth[:, BONES[:, 1]] - truth[:, BONES[:, 0]]
    both = ok[:, BONES[:, 1]] & ok[:, BONES[:, 0]]
    if measured is not None:
        both &= measured[:, BONES[:, 1]] | measured[:, BONES[:, 0]]
        ok &= measured
    cos = np.sum(a[both] * b[both], -1) / (np.linalg.norm(a[both], axis=-1)
                                          * np.linalg.norm(b[both], axis=-1))
    angles = np.degrees(np.arccos(np.clip(cos, -1, 1)))
    error_m = np.linalg.norm(positions[ok] - truth[ok], axis=-1)
    return angles, error_m


def kick_track(pose: np.ndarray, rng, sd_m) -> tuple[Track, np.ndarray]:
    t, p, _ = kick(pose)
    noisy = p + rng.normal(size=p.shape) * sd_m
    return Track(KINECT_V1, t, noisy, np.full(p.shape[:2], TRACKED, np.int8)), p


def hour_track(rng) -> Track:
    take = kinect_sim.simulate("salsa_follow", jitter_of("precog"), 0)
    base = track_of(take.motion, 0).positions_m
    frames = 108_000
    p = np.concatenate([base, base[::-1]] * (frames // (2 * len(base)) + 1))[:frames]
    states = np.full((frames, 20), TRACKED, np.int8)
    states[rng.random((frames, 20)) < 0.02] = INFERRED
    missing = rng.random((frames, 20)) < 0.01
    states[missing] = NOT_TRACKED
    p = p.copy()
    p[missing] = np.nan
    times = np.arange(frames) / FPS + rng.normal(0, 0.002, frames)
    return Track(KINECT_V1, np.sort(times), p, states)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=int, default=2)
    args = parser.parse_args()
    seeds = range(args.seeds)
    names = list(CANDIDATES)
    print(f"{'':18s}" + "".join(f"{n:>22s}" for n in names))
    print(f"{'':18s}" + "".join(f"{'dir mean/p99, pos mm':>22s}" for _ in names))
    for case in ("jitter-precog", "jitter-utkinect", "inferred", "gaps", "clean"):
        angles = {n: [] for n in names}
        errors = {n: [] for n in names}
        jitter = {n: [] for n in names}
        for track, truth, measured in scenario(case, seeds):
            for n in names:
                positions = CANDIDATES[n](track)
                a, e = figures(positions, truth, measured)
                angles[n].append(a)
                errors[n].append(e)
                jitter[n].append(sm.jitter_rms_m(positions, track.seen))
        row = ""
        for n in names:
            a, e = np.concatenate(angles[n]), np.concatenate(errors[n])
            if not len(a):
                row += f"{'(none)':>22s}"
                continue
            rms_mm = 1000 * np.sqrt(np.mean(e ** 2))
            row += f"{a.mean():8.2f}{np.percentile(a, 99):7.1f}{rms_mm:7.1f}"
        print(f"{case:18s}{row}")
        print(f"{'  jitter mm':18s}" + "".join(f"{1000 * np.mean(jitter[n]):22.1f}" for n in names))

    rng = np.random.default_rng(11)
    pose = kinect_sim.simulate("131_02", kinect_sim.CLEAN).truth_m[0]
    for label, sd_m in (("kick clean", np.zeros(3)),
                        ("kick in jitter", np.array([0.004, 0.004, 0.008]))):
        track, truth = kick_track(pose, rng, sd_m)
        foot = J("FootRight")
        true_peak = np.max(np.linalg.norm(np.diff(truth[:, foot], axis=0), axis=-1)) * FPS
        row = ""
        for n in names:
            positions = CANDIDATES[n](track)
            peak = np.max(np.linalg.norm(np.diff(positions[:, foot], axis=0), axis=-1)) * FPS
            row += f"{100 * peak / true_peak:21.1f}%"
        print(f"{label + ' peak':18s}{row}")

    track = hour_track(rng)
    row = ""
    for n in names:
        best = np.inf
        for _ in range(3):
            start = time.process_time()
            CANDIDATES[n](track)
            best = min(best, time.process_time() - start)
        row += f"{best:21.2f}s"
    print(f"{'1 hour, CPU':18s}{row}")


if __name__ == "__main__":
    main()

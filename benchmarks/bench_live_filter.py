"""The live view's One Euro filter (convert.cleanup.live): jitter removed against lag.

For each (min_cutoff_hz, beta, d_cutoff_hz) of a grid the filter runs
causally, frame by frame as the live view does, over:

- ``jitter``: the simulator's four CMU motions as Kinect v1 streams with the jitter of
  its ``precog`` and ``utkinect`` profiles alone (``tests/kinect_sim.py``): the jitter
  left (the issue's measure, mm RMS; the raw streams' first) and the error against the
  truth (mm RMS: jitter left plus lag);
- ``still``: the pose held still for 10 s with the ``utkinect`` jitter: the error left
  against it (mm RMS), what a dancer standing still sees tremble;
- ``kick``: a still pose whose right leg kicks, the foot at 8 m/s at the fastest, no
  jitter: the foot's lag at its fastest (mm behind the truth, and that as a time, ms);
- ``step``: a joint jumping 30 cm and staying: frames until it is within 10 % of the
  jump.

Then the cost per frame for two dancers (microseconds, best of 5 runs of 3,000 frames).

    .venv/bin/python benchmarks/bench_live_filter.py
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
from scipy.signal import lfilter

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from convert.cleanup import live  # noqa: E402
from convert.cleanup.live import LiveFilter  # noqa: E402
from convert.cleanup.smooth import jitter_rms_m  # noqa: E402
from convert.skeleton import KINECT_V1  # noqa: E402
from tests import kinect_sim  # noqa: E402
from tests.fast_moves import kick  # noqa: E402

FPS = kinect_sim.FPS
J = KINECT_V1.index
# (min_cutoff_hz, beta, d_cutoff_hz): Casiez et al.'s d_cutoff of 1 Hz, then the
# neighbourhood of the default.
GRID = ([(1.0, b, 1.0) for b in (1.0, 3.0, 10.0, 30.0)]
        + [(m, b, d) for m in (0.5, 1.0) for b in (20.0, 30.0, 50.0, 100.0)
           for d in (0.2, 0.3, 0.5)])


def run(filt: LiveFilter, times_s, positions_m, states=None) -> np.ndarray:
    """(F, J, 3) the filter's output, fed one frame (one body) at a time."""
    filt.reset()
    out = np.empty_like(positions_m)
    for i, t in enumerate(times_s):
        out[i] = filt.update(t, positions_m[i][None],
                             None if states is None else states[i][None])[0]
    return out


def jitter_streams():
    streams = []
    for profile in ("precog", "utkinect"):
        p = kinect_sim.PROFILES[profile]
        noise = kinect_sim.NoiseProfile(f"{profile}-jitter", jitter_m=p.jitter_m,
                                        jitter_rho=p.jitter_rho, distal_jitter=p.distal_jitter)
        for motion in kinect_sim.MOTIONS:
            take = kinect_sim.simulate(motion, noise, 0)
            streams.append((take.motion.times_s, take.motion.positions_m[:, 0].astype(np.float64),
                            take.truth_m[take.frame_of_record]))
    return streams


def still_jitter(frames: int, profile: kinect_sim.NoiseProfile) -> np.ndarray:
    """(frames, 20, 3) jitter as the simulator makes it: per axis, distal joints worse,
    AR(1)-correlated from frame to frame."""
    rng = np.random.default_rng(1)
    rho = profile.jitter_rho
    noise = lfilter([np.sqrt(1.0 - rho * rho)], [1.0, -rho], rng.normal(size=(frames, 20, 3)),
                    axis=0)
    scale = np.ones(20)
    scale[list(kinect_sim.DISTAL)] = profile.distal_jitter
    return noise * np.asarray(profile.jitter_m) * scale[:, None]


def main() -> None:
    streams = jitter_streams()
    pose = kinect_sim.simulate("131_02", kinect_sim.CLEAN).truth_m[0]
    kick_t, kick_p, _ = kick(pose)
    foot = J("FootRight")
    speed = np.linalg.norm(np.gradient(kick_p[:, foot], kick_t, axis=0), axis=-1)
    fastest = int(np.argmax(speed))
    still_t = np.arange(300) / FPS
    still_truth = np.repeat(pose[None], len(still_t), axis=0)
    still_p = still_truth + still_jitter(len(still_t), kinect_sim.PROFILES["utkinect"])
    raw_still = np.sqrt(np.mean(np.sum((still_p - still_truth) ** 2, -1)))
    step_t = np.arange(60) / FPS
    step_p = np.repeat(pose[None], 60, axis=0)
    step_p[20:, J("HandLeft")] += [0.3, 0.0, 0.0]

    raw_jitter = np.mean([jitter_rms_m(p, np.isfinite(p).all(-1)) for _, p, _ in streams])
    raw_error = np.sqrt(np.mean([np.nanmean(np.sum((p - truth) ** 2, -1))
                                 for _, p, truth in streams]))
    print(f"raw streams: jitter {1000 * raw_jitter:.1f} mm, error {1000 * raw_error:.1f} mm RMS; "
          f"still: error {1000 * raw_still:.1f} mm RMS")
    print(f"{'min_cutoff Hz':>13s} {'beta':>5s} {'d Hz':>5s} {'jitter mm':>10s} {'error mm':>9s} "
          f"{'still mm':>9s} {'kick lag mm':>12s} {'ms':>5s} {'step frames':>12s}")
    for min_cutoff, beta, d_cutoff in GRID:
        filt = LiveFilter(KINECT_V1, min_cutoff_hz=min_cutoff, beta=beta, d_cutoff_hz=d_cutoff)
        jitters, errors = [], []
        for times, p, truth in streams:
            out = run(filt, times, p)
            jitters.append(jitter_rms_m(out, np.isfinite(out).all(-1)))
            errors.append(np.nanmean(np.sum((out - truth) ** 2, -1)))
        out = run(filt, still_t, still_p)
        still = np.sqrt(np.mean(np.sum((out - still_truth) ** 2, -1)))
        out = run(filt, kick_t, kick_p)
        lag_m = np.linalg.norm(out[fastest, foot] - kick_p[fastest, foot])
        out = run(filt, step_t, step_p)
        moved = out[20:, J("HandLeft"), 0] - pose[J("HandLeft")][0]
        settled = int(np.argmax(moved >= 0.27)) + 1 if np.any(moved >= 0.27) else -1
        default = (" (default)" if (min_cutoff, beta, d_cutoff)
                   == (live.MIN_CUTOFF_HZ, live.BETA_S_PER_M, live.D_CUTOFF_HZ) else "")
        print(f"{min_cutoff:13.1f} {beta:5.1f} {d_cutoff:5.1f} {1000 * np.mean(jitters):10.1f} "
              f"{1000 * np.sqrt(np.mean(errors)):9.1f} {1000 * still:9.1f} "
              f"{1000 * lag_m:12.1f} "
              f"{1000 * lag_m / speed[fastest]:5.1f} {settled:12d}{default}")

    filt = LiveFilter(KINECT_V1)
    rng = np.random.default_rng(0)
    frames = pose[None, None] + 0.005 * rng.normal(size=(3000, 2, 20, 3))
    states = np.full((2, 20), 2, np.int8)
    ids = np.array([1, 2], np.uint64)
    best = np.inf
    for _ in range(5):
        filt.reset()
        start = time.perf_counter()
        for i, frame in enumerate(frames):
            filt.update(i / FPS, frame, states, ids)
        best = min(best, (time.perf_counter() - start) / len(frames))
    print(f"cost per frame, two dancers: {1e6 * best:.0f} us")


if __name__ == "__main__":
    main()

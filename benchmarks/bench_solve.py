"""Speed and memory of the solvers on a synthetic one-hour Kinect v1 take.

Run: ``.venv/bin/python benchmarks/bench_solve.py [--frames 108000] [--live-frames 300]``

The take: the motionbuilder rig of Kinect v1 with realistic bone lengths
(1.75 m dancer), every joint turning by a smooth random walk (up to about 40
degrees from rest, plus a slow turn of the whole body), so the source positions
come from forward kinematics.  Prints frames per second of ``solve_exact`` and
``solve_paper``, of the Euler conversion and of ``format_bvh``, the total for
solve + Euler + write, and the peak memory that this adds (tracemalloc; numpy
reports its buffers to it), next to the process's peak resident set.

Then the live preview's per-frame solve (:class:`convert.reconstruct.LiveSolver`)
on the first frames of the same take: the median time of one ``update`` and
the share of the UI thread it takes for two dancers at 30 fps (target: 3 ms a
call).  The test suite only checks that it stays on the calling thread: a
time bound there would race a loaded machine.
"""

from __future__ import annotations

import argparse
import resource
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from convert.bvh import format_bvh  # noqa: E402
from convert.paper import solve_paper  # noqa: E402
from convert.profiles import build_rig  # noqa: E402
from convert.reconstruct import LiveSolver  # noqa: E402
from convert.rig import bvh_to_camera, camera_to_bvh  # noqa: E402
from convert.skeleton import KINECT_V1  # noqa: E402
from convert.solve import solve_exact  # noqa: E402

# A standing Kinect v1 skeleton in camera space (metres), facing the sensor:
# the dancer's left is camera -X.
STANDING_M = np.array([
    [0.0, 0.95, 2.5], [0.0, 1.05, 2.5], [0.0, 1.45, 2.5], [0.0, 1.62, 2.5],
    [-0.18, 1.40, 2.5], [-0.45, 1.40, 2.5], [-0.70, 1.40, 2.5], [-0.78, 1.40, 2.5],
    [0.18, 1.40, 2.5], [0.45, 1.40, 2.5], [0.70, 1.40, 2.5], [0.78, 1.40, 2.5],
    [-0.09, 0.90, 2.5], [-0.09, 0.50, 2.5], [-0.09, 0.08, 2.5], [-0.09, 0.03, 2.40],
    [0.09, 0.90, 2.5], [0.09, 0.50, 2.5], [0.09, 0.08, 2.5], [0.09, 0.03, 2.40],
])


def synthetic_take(frames: int, seed: int = 0) -> tuple[object, np.ndarray]:
    """(rig, p_bvh (frames, 20, 3) cm): forward kinematics of random-walk joint rotations."""
    rng = np.random.default_rng(seed)
    rig = build_rig(KINECT_V1, STANDING_M[None], profile="motionbuilder")
    n = len(rig)
    world_rot: list[np.ndarray] = []
    pos = np.empty((frames, n, 3))
    p_bvh = np.empty((frames, len(KINECT_V1), 3))
    for j in range(n):
        # A smooth random walk of a rotation vector, kept within ~0.7 rad.
        walk = np.cumsum(rng.normal(0, 0.01, (frames, 3)), axis=0)
        walk = 0.7 * np.tanh(walk)
        if j == 0:
            walk[:, 1] += np.linspace(0, 20 * np.pi, frames)  # the dancer turns round
        local = Rotation.from_rotvec(walk).as_matrix()
        parent = rig.parents[j]
        if parent < 0:
            pos[:, j] = camera_to_bvh(STANDING_M[0])
            world_rot.append(local)
        else:
            pos[:, j] = pos[:, parent] + world_rot[parent] @ rig.offsets[j]
            world_rot.append(world_rot[parent] @ local)
        p_bvh[:, rig.source[j]] = pos[:, j]
    for j in np.flatnonzero(rig.end_source >= 0):
        p_bvh[:, rig.end_source[j]] = pos[:, j] + world_rot[j] @ rig.end_sites[j]
    return rig, p_bvh


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=108_000)
    parser.add_argument("--live-frames", type=int, default=300,
                        help="frames the live solver times after its warm-up")
    args = parser.parse_args()
    rig, p_bvh = synthetic_take(args.frames)
    frames = args.frames
    print(f"{frames} frames, {len(KINECT_V1)} source joints, {len(rig)} BVH joints")

    tracemalloc.start()
    t0 = time.perf_counter()
    pose = solve_exact(rig, p_bvh)
    t1 = time.perf_counter()
    euler = pose.euler_deg(rig.rotation_order)
    t2 = time.perf_counter()
    text = format_bvh(rig, pose.root_position, euler, 1 / 30)
    t3 = time.perf_counter()
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    del text, euler
    print(f"solve_exact   {t1 - t0:6.3f} s  {frames / (t1 - t0):12,.0f} frames/s")
    print(f"euler_deg     {t2 - t1:6.3f} s  {frames / (t2 - t1):12,.0f} frames/s")
    print(f"format_bvh    {t3 - t2:6.3f} s  {frames / (t3 - t2):12,.0f} frames/s")
    print(f"exact total   {t3 - t0:6.3f} s  (solve + euler + write; budget 2 s)")
    print(f"peak memory added by the conversion: {peak / 2**20:.0f} MB (budget 400 MB with the input "
          f"of {p_bvh.nbytes / 2**20:.0f} MB)")

    t0 = time.perf_counter()
    solve_paper(rig, p_bvh)
    t1 = time.perf_counter()
    print(f"solve_paper   {t1 - t0:6.3f} s  {frames / (t1 - t0):12,.0f} frames/s")
    rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"process peak resident set (incl. making the take): {rss_mb:.0f} MB")
    bench_live(bvh_to_camera(p_bvh[:args.live_frames + 30], rig.units))


def bench_live(p_m: np.ndarray) -> None:
    """Median time of LiveSolver.update on camera-space frames (frames, S, 3), after its warm-up."""
    solver = LiveSolver(KINECT_V1)
    valid = np.ones(p_m.shape[1], bool)
    timings = []
    for frame in p_m:
        t0 = time.perf_counter()
        pose = solver.update(frame, valid)
        if pose is not None:
            timings.append(time.perf_counter() - t0)
    ms = 1000 * float(np.median(timings))
    print(f"LiveSolver.update  {ms:6.2f} ms per frame (median of {len(timings)}; target 3 ms), "
          f"{2 * 30 * ms / 10:.0f} % of the UI thread for 2 dancers at 30 fps")


if __name__ == "__main__":
    main()

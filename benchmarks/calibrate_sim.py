"""Calibrate the Kinect-noise simulator's profiles against issue 10's table.

Runs :func:`tests.kinect_sim.calibrate` on every profile of
``tests.kinect_sim.PROFILES`` from its current values and prints each
iteration (figure reached / target) and the fitted fields to write back into
``PROFILES``.  About 20 s.

    .venv/bin/python benchmarks/calibrate_sim.py
"""

from __future__ import annotations

import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from tests.kinect_sim import print_calibration  # noqa: E402

if __name__ == "__main__":
    print_calibration()

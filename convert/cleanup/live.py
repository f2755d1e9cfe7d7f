"""A causal, low-latency filter for the live view: the One Euro filter, per body slot.

The offline cleanup (:mod:`convert.cleanup.smooth`) looks at the whole take; a live
view can only look back.  The One Euro filter (Casiez, Roussel and Vogel, "1 euro
filter: a simple speed-based low-pass filter for noisy input in interactive
systems", CHI 2012) is a first-order low-pass filter whose cutoff rises with the
speed: ::

    cutoff = min_cutoff_hz + beta * |filtered velocity|        (Hz, velocity in m/s)
    alpha  = 1 / (1 + 1 / (2 pi cutoff dt))
    x_hat  = x_hat + alpha * (x - x_hat)

so a joint held still is smoothed hard (jitter removed) and a joint in a fast move
is barely smoothed (little lag).  The velocity is itself low-passed at
``d_cutoff_hz``; its magnitude is the joint's 3-D speed, so the three axes of a
joint share one cutoff and the filter does not depend on how the camera is turned.

:class:`LiveFilter` keeps the state of every body slot and joint, vectorised over
both (no Python loop per joint).  A slot starts afresh when its body changes (a
new body id), after a gap of :data:`MAX_GAP_S` without it, or when time goes back
(a replay looping or seeking); a joint starts afresh when it comes back after being
missing.  Missing in (NaN, or NOT_TRACKED) is missing out.  It is for display only:
the take file always keeps the raw frames.

The defaults were chosen by measurement (``.venv/bin/python
benchmarks/bench_live_filter.py``: the simulator's four CMU motions with the
jitter of its ``precog`` and ``utkinect`` profiles, fed frame by frame; a still
pose with the ``utkinect`` jitter; a kick with the foot at 8 m/s)::

    min_cutoff  beta  d_cutoff   jitter   error vs truth   still   kick lag        step
    Hz          s/m   Hz         mm RMS   mm RMS           mm RMS  mm (ms)         frames
    raw                          15.6     14.7             16.1
    1.0         1     1.0         5.7     44.4              7.2    215 (29.0)      5
    1.0         10    1.0         9.4     16.7             10.0     43 (5.9)       2
    0.5         30    0.3        10.7     15.7              9.7     40 (5.5)       2
    0.5         50    0.3        11.7     14.4             10.8     25 (3.4)       2   default
    0.5         100   0.3        12.9     13.9             12.1     13 (1.8)       1

A Kinect's jitter makes a still joint seem to move (centimetres per frame), so
the speed that opens the filter is itself low-passed at 0.3 Hz rather than the
paper's 1 Hz, and a large ``beta`` lets a real move open it at once.  The
default removes a third of a still dancer's tremble (16.1 -> 10.8 mm) and a
quarter of the jitter while a kick at full speed lags 3.4 ms (a tenth of a
frame) and a jump settles in 2 frames; over whole dances it is nearer the
truth than the raw frames (14.4 against 14.7 mm).  Smoothing harder costs lag
that shows: at ``beta`` 1 the kick lags nearly a frame (29 ms) and a still
dancer gains only 4 mm more.  The cost is 0.05-0.06 ms a frame for two
dancers.

Shapes, with a concrete example (two dancers, Kinect v1)::

    positions_m  (B, J, 3)  (2, 20, 3)  camera-space metres, NaN where missing
    states       (B, J)     (2, 20)     int8 NOT_TRACKED / INFERRED / TRACKED
    body_ids     (B,)       (2,)        uint64, 0 for an empty slot
"""

from __future__ import annotations

import numpy as np

from convert.errors import ConvertError
from convert.motion import NOT_TRACKED
from convert.skeleton import JointSet

# The One Euro filter's parameters (module docstring): the cutoff of a still joint,
# how fast the cutoff rises with speed (Hz per m/s), and the velocity's own cutoff.
MIN_CUTOFF_HZ = 0.5
BETA_S_PER_M = 50.0
D_CUTOFF_HZ = 0.3
# A slot not updated for this long (seconds) starts afresh: a body gone for a
# moment is not slid back from where it was.
MAX_GAP_S = 0.25


class LiveFilter:
    """One Euro filter state for every body slot and joint of a live stream.

    ``update`` takes one frame and returns its filtered positions; ``reset``
    forgets everything (the source changed).
    """

    def __init__(self, joint_set: JointSet, *, min_cutoff_hz: float = MIN_CUTOFF_HZ,
                 beta: float = BETA_S_PER_M, d_cutoff_hz: float = D_CUTOFF_HZ):
        for name, value in (("min_cutoff_hz", min_cutoff_hz), ("d_cutoff_hz", d_cutoff_hz)):
            if not (np.isfinite(value) and value > 0):
                raise ConvertError(f"live filter: {name} must be a positive number, not {value!r}")
        if not (np.isfinite(beta) and beta >= 0):
            raise ConvertError(f"live filter: beta must not be negative, not {beta!r}")
        self.joint_set = joint_set
        self.min_cutoff_hz = float(min_cutoff_hz)
        self.beta = float(beta)
        self.d_cutoff_hz = float(d_cutoff_hz)
        self.reset()

    def reset(self) -> None:
        """Forget every slot."""
        self._time_s: np.ndarray | None = None   # (B,) last update per slot, NaN: none
        self._body: np.ndarray | None = None     # (B,) uint64
        self._x: np.ndarray | None = None        # (B, J, 3) filtered positions, NaN: none
        self._dx: np.ndarray | None = None       # (B, J, 3) filtered velocity, m/s

    def update(self, time_s: float, positions_m: np.ndarray, states: np.ndarray | None = None,
               body_ids: np.ndarray | None = None) -> np.ndarray:
        """Filtered ``positions_m`` (B, J, 3), a new array; NaN where the input is missing
        (NaN, or ``states`` NOT_TRACKED).  ``body_ids`` (B,), when given, starts a slot
        afresh when its body changes; a slot with id 0 is empty."""
        p = np.asarray(positions_m, dtype=np.float64)
        slots = p.shape[0]
        if p.ndim != 3 or p.shape[1:] != (len(self.joint_set), 3):
            raise ConvertError(f"live filter: positions must be "
                               f"(bodies, {len(self.joint_set)}, 3), got {p.shape}")
        seen = np.isfinite(p).all(axis=-1)
        if states is not None:
            seen &= np.asarray(states) != NOT_TRACKED
        bodies = (np.ones(slots, dtype=np.uint64) if body_ids is None
                  else np.asarray(body_ids, dtype=np.uint64))
        seen &= (bodies != 0)[:, None]
        if self._x is None or self._x.shape[0] != slots:
            self._time_s = np.full(slots, np.nan)
            self._body = bodies.copy()
            self._x = np.full(p.shape, np.nan)
            self._dx = np.zeros(p.shape)

        dt = time_s - self._time_s
        # Slots starting afresh: nothing yet, time going back, a long gap, a new body.
        fresh = ~(dt >= 0) | (dt > MAX_GAP_S) | (bodies != self._body)
        # A frame at the same time again changes nothing.
        repeat = ~fresh & (dt == 0)
        self._x[fresh] = np.nan
        self._dx[fresh] = 0.0

        x, dx = self._x, self._dx
        step = np.where(fresh | repeat, 1.0, dt)[:, None, None]
        dx_new = dx + _alpha(self.d_cutoff_hz, step) * ((p - x) / step - dx)
        speed = np.sqrt(np.einsum("bjk,bjk->bj", dx_new, dx_new))[..., None]
        x_new = x + _alpha(self.min_cutoff_hz + self.beta * speed, step) * (p - x)

        begin = seen & np.isnan(x[..., 0])
        go_on = seen & ~begin & ~repeat[:, None]
        x[go_on], dx[go_on] = x_new[go_on], dx_new[go_on]
        x[begin], dx[begin] = p[begin], 0.0
        # A joint missing now keeps no state: it starts afresh when it comes back.
        gone = ~seen & ~repeat[:, None]
        x[gone], dx[gone] = np.nan, 0.0
        self._time_s[~repeat] = time_s
        self._body = bodies.copy()
        return np.where(seen[..., None], x, np.nan)


def _alpha(cutoff_hz, dt_s):
    """The smoothing factor of a first-order low-pass filter at ``cutoff_hz`` for a step
    of ``dt_s``."""
    tau = 1.0 / (2.0 * np.pi * cutoff_hz)
    return 1.0 / (1.0 + tau / dt_s)

"""Replay of a recorded :class:`convert.motion.Motion` as a frame source.

Timing is the playback clock's (:class:`kinect.playback.PlaybackClock`, the
one place that rule lives): frame n is due when the clock's position reaches
its recorded time, ``anchor_clock + (t_n - anchor_t) / speed``, where the
anchor pair changes only on start, seek, speed change, pause and resume.
Nothing accumulates between frames, so there is no drift over a long take,
and gaps in ``times_s`` are kept (a 2 s gap is a 2 s pause).  At ``speed``
None there is no schedule: every frame goes as soon as the consumers take it.

A replay has no deadline (``live = False``, see :mod:`kinect.source`): a
full consumer makes it wait rather than drop, so recording a replay at any
speed copies every frame.

The thread sleeps through the source's ``wait_until`` (on an Event, so stop,
seek and pause take effect at once).

Delivered frames are read-only views into the motion (no copies).  Their
``index`` is the motion's frame index.  Their ``time_s`` is the recorded
time on a timeline that goes on across loops: each pass starts
:data:`LOOP_GAP_S` after the end of the previous one (its last frame plus
one nominal frame period), in ``time_s`` and in the schedule alike.  The
seam is a jump in the motion (the dancers are elsewhere when the take
starts again), and a gap longer than the converter's ``max_gap_s`` (0.5 s)
marks it as such in a take recorded across it: the converter holds over it
and reports it, rather than interpolating a leap.  The display pauses that
long at the seam, which is honest.  A seek keeps the pass: seeking back
makes ``time_s`` go back too.
"""

from __future__ import annotations

import dataclasses
import threading
import time
from typing import Callable

import numpy as np

from convert.motion import Motion
from convert.skeleton import JointSet
from kinect.errors import KinectError
from kinect.playback import PlaybackClock, check_speed
from kinect.source import FrameSource, SourceState, WaitUntil

# The pause between the end of one pass of a looping replay and the start of
# the next, in recorded time; longer than the converter's max_gap_s (0.5 s).
LOOP_GAP_S = 1.0


class ReplaySource(FrameSource):
    """Plays ``motion`` at its recorded timing from its own thread.

    ``speed`` is the playback rate (2.0 plays twice as fast) or None to
    deliver every frame as fast as the consumers take it, with no pacing.
    At any speed a full consumer makes the replay wait, never drop.

    ``motion`` must have at least one frame (KinectError otherwise).
    ``loop`` wraps from the last frame to frame 0, :data:`LOOP_GAP_S` later.
    Playback begins at ``start_frame``; ``start()`` after a stop continues
    where it stopped, after the end was reached it plays again from
    ``start_frame``.  ``clock`` and ``wait_until`` as for
    :class:`kinect.source.FrameSource`.
    """

    live = False

    def __init__(self, motion: Motion, *, speed: float | None = 1.0, loop: bool = False,
                 start_frame: int = 0, clock: Callable[[], float] = time.perf_counter,
                 wait_until: WaitUntil | None = None, name: str | None = None):
        super().__init__(name=name or "ReplaySource", clock=clock, wait_until=wait_until)
        _check_speed(speed)
        if motion.n_frames == 0:
            raise KinectError("nothing to replay: the motion has no frames")
        self._motion = motion
        self._check_frame(start_frame)
        self._loop = bool(loop)
        self._start_frame = start_frame
        self._times_s = motion.times_s
        # Recorded time from the start of one pass to the start of the next.
        self._pass_s = motion.duration_s + LOOP_GAP_S
        self._play_lock = threading.Lock()
        self._speed = speed
        # Paused until the thread runs; at speed None it is not consulted.
        self._playback = PlaybackClock(clock, speed=speed or 1.0,
                                       position_s=float(self._times_s[start_frame]))
        self._cursor = start_frame  # next frame to deliver
        self._position = start_frame
        self._loop_count = 0
        self._paused = False
        # Bumped by every control change, so the thread drops a plan made before it.
        self._generation = 0

    # -- FrameSource ------------------------------------------------------------------

    @property
    def joint_set(self) -> JointSet:
        return self._motion.joint_set

    @property
    def meta(self) -> dict:
        return dict(self._motion.meta)

    @property
    def max_bodies(self) -> int:
        return self._motion.n_bodies

    @property
    def fps_nominal(self) -> float:
        return self._motion.fps_nominal

    # -- playback state -----------------------------------------------------------------

    @property
    def motion(self) -> Motion:
        return self._motion

    @property
    def loop(self) -> bool:
        return self._loop

    @property
    def position(self) -> int:
        """The playhead's frame index: the last frame delivered, or the frame a
        seek moved to (delivered next)."""
        with self._play_lock:
            return self._position

    @property
    def loop_count(self) -> int:
        """Completed passes when looping (0 during the first)."""
        with self._play_lock:
            return self._loop_count

    @property
    def speed(self) -> float | None:
        with self._play_lock:
            return self._speed

    @property
    def paused(self) -> bool:
        with self._play_lock:
            return self._paused

    # -- controls (any thread) -------------------------------------------------------------

    def seek(self, frame_index: int) -> None:
        """Move the playhead to ``frame_index``; it is delivered at once (on
        resume if paused) and the following frames at their recorded timing."""
        self._check_frame(frame_index)
        with self._play_lock:
            self._cursor = self._position = frame_index
            self._playback.seek(self._timeline_s(frame_index))
            self._generation += 1
        self._wakeup.set()

    def seek_time(self, offset_s: float) -> None:
        """Seek to the last frame recorded at or before ``offset_s`` seconds
        after the first frame (the first frame if ``offset_s`` is earlier)."""
        i = int(np.searchsorted(self._times_s, self._times_s[0] + offset_s, side="right")) - 1
        self.seek(min(max(i, 0), self._motion.n_frames - 1))

    def set_speed(self, speed: float | None) -> None:
        """Change the rate from now on, keeping the playhead where it is."""
        _check_speed(speed)
        with self._play_lock:
            t = self._playhead_s()
            self._speed = speed
            if speed is not None:
                self._playback.set_speed(speed)
            self._playback.seek(t)
            self._generation += 1
        self._wakeup.set()

    def pause(self) -> None:
        """Hold delivery; the time already waited towards the next frame is kept."""
        with self._play_lock:
            if not self._paused:
                self._paused = True
                self._playback.pause()
                self._generation += 1
        self._wakeup.set()

    def resume(self) -> None:
        with self._play_lock:
            if self._paused:
                self._paused = False
                self._playback.resume()
                self._generation += 1
        self._wakeup.set()

    # -- the source thread ---------------------------------------------------------------

    def _run(self) -> None:
        n = self._motion.n_frames
        with self._play_lock:
            if self._cursor >= n:
                self._cursor = self._position = self._start_frame
                self._loop_count = 0
            self._playback.seek(self._timeline_s(self._cursor))
            if not self._paused:
                self._playback.resume()
        self._set_state(SourceState.RUNNING)
        while True:
            # Clear before checking, so a stop or control change after this
            # point leaves the Event set and the next wait returns at once.
            self._wakeup.clear()
            if self._stopping:
                return
            with self._play_lock:
                if self._cursor >= n:
                    if not self._loop:
                        return
                    self._cursor = 0
                    self._loop_count += 1
                paused = self._paused
                i = self._cursor
                t = self._timeline_s(i)
                due = None if self._speed is None else self._playback.due(t)
                generation = self._generation
            if paused:
                self._wait(None)
                continue
            if due is not None and self._clock() < due:
                # Woken at the due time or by a control: plan again either way.
                self._wait_until(due)
                continue
            frame = self._motion.frame(i)
            if t != frame.time_s:
                frame = dataclasses.replace(frame, time_s=t)
            with self._play_lock:
                if generation != self._generation:
                    continue
                self._cursor = i + 1
                self._position = i
            self._deliver(frame, due)

    # -- internals (call with _play_lock held) ---------------------------------------------

    def _timeline_s(self, i: int) -> float:
        """Recorded time of frame ``i`` in the current pass."""
        return float(self._times_s[i]) + self._loop_count * self._pass_s

    def _playhead_s(self) -> float:
        """Where on the recorded timeline playback is now."""
        if self._speed is None or not self.running:
            return self._timeline_s(min(self._cursor, self._motion.n_frames - 1))
        return self._playback.position_s

    def _check_frame(self, frame_index: int) -> None:
        n = self._motion.n_frames
        if not 0 <= frame_index < n:
            raise IndexError(f"frame {frame_index} out of range (0..{n - 1})")


def _check_speed(speed: float | None) -> None:
    """``speed`` must be None (as fast as possible) or what the playback clock accepts."""
    if speed is not None:
        check_speed(speed)

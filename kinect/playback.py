"""The playback clock: where on a recording's timeline playback is, at any moment.

One rule, used by the replay source (:class:`kinect.replay.ReplaySource`)
and by the app's review pane: the position is absolute,
``position = anchor_t + (clock() - anchor_clock) * speed`` while playing,
frozen while paused, and the anchor pair changes only on seek, speed change,
pause and resume.  Nothing accumulates from tick to tick, so playback does
not drift however long it runs, and a gap in the recorded times lasts as
long as it did.

Both classes take the clock (monotonic seconds) as an argument, so tests
step a fake clock and never sleep.  Neither is thread-safe: the owner holds
its own lock if several threads use one.

- :class:`PlaybackClock`: timeline position from the clock, with speed and pause.
- :class:`Playback`: a recording's frames on that clock (which frame shows
  now, stop at the end or loop, step, seek): the review pane's model.
"""

from __future__ import annotations

import math
import time
from typing import Callable

import numpy as np

Clock = Callable[[], float]


def check_speed(speed: float) -> float:
    """``speed`` as a float, or ValueError unless it is a positive finite number."""
    speed = float(speed)
    if not (math.isfinite(speed) and speed > 0):
        raise ValueError(f"speed must be a positive number, got {speed!r}")
    return speed


class PlaybackClock:
    """A position on a recorded timeline (seconds) driven by ``clock``.

    Starts paused at ``position_s``.  ``speed`` is the playback rate (2.0
    plays twice as fast).
    """

    def __init__(self, clock: Clock = time.monotonic, *, speed: float = 1.0,
                 position_s: float = 0.0):
        self._clock = clock
        self._speed = check_speed(speed)
        self._paused = True
        self._anchor_clock = clock()
        self._anchor_t = float(position_s)

    @property
    def clock(self) -> Clock:
        return self._clock

    @property
    def speed(self) -> float:
        return self._speed

    @property
    def paused(self) -> bool:
        return self._paused

    @property
    def position_s(self) -> float:
        """Where playback is on the timeline now."""
        if self._paused:
            return self._anchor_t
        return self._anchor_t + (self._clock() - self._anchor_clock) * self._speed

    def due(self, t_s: float) -> float:
        """The clock reading at which the position reaches ``t_s`` (inf while paused)."""
        if self._paused:
            return math.inf
        return self._anchor_clock + (t_s - self._anchor_t) / self._speed

    def seek(self, t_s: float) -> None:
        """Make ``t_s`` the position now; playing or paused stays as it is."""
        self._anchor_clock = self._clock()
        self._anchor_t = float(t_s)

    def set_speed(self, speed: float) -> None:
        """Change the rate from now on, keeping the position."""
        speed = check_speed(speed)
        self.seek(self.position_s)
        self._speed = speed

    def pause(self) -> None:
        """Freeze the position where it is now."""
        if not self._paused:
            self.seek(self.position_s)
            self._paused = True

    def resume(self) -> None:
        """Go on from the frozen position."""
        if self._paused:
            self._anchor_clock = self._clock()
            self._paused = False


class Playback:
    """Which frame of a recording shows, played at the recording's own timing.

    ``times_s`` (frames,) are the frames' recorded times, not decreasing.
    Frame i shows from its time until the next frame's; the last one for a
    nominal ``frame_time_s``, so a recording's duration is
    ``times_s[-1] - times_s[0] + frame_time_s`` as :attr:`Motion.duration_s`.
    Call :meth:`update` on a display timer: it moves the current frame to
    the clock's position, stops on the last frame at the end, or wraps when
    :attr:`loop` is set (keeping the overshoot, so looping does not drift).
    """

    def __init__(self, times_s: np.ndarray, *, frame_time_s: float, clock: Clock = time.monotonic,
                 speed: float = 1.0):
        times_s = np.asarray(times_s, dtype=np.float64)
        self._times_rel_s = times_s - times_s[0] if times_s.size else times_s
        self._duration_s = (float(self._times_rel_s[-1]) + frame_time_s) if times_s.size else 0.0
        self._clock = PlaybackClock(clock, speed=speed)
        self._frame = 0
        self.loop = False

    @property
    def n_frames(self) -> int:
        return len(self._times_rel_s)

    @property
    def duration_s(self) -> float:
        return self._duration_s

    @property
    def frame(self) -> int:
        """The frame showing (as of the last :meth:`update` or control)."""
        return self._frame

    @property
    def playing(self) -> bool:
        return not self._clock.paused

    @property
    def speed(self) -> float:
        return self._clock.speed

    def time_of(self, frame: int) -> float:
        """Frame ``frame``'s time since the first frame."""
        return float(self._times_rel_s[frame])

    def frame_at(self, t_s: float) -> int:
        """The frame showing at ``t_s`` seconds after the first frame (clamped)."""
        i = int(np.searchsorted(self._times_rel_s, t_s, side="right")) - 1
        return min(max(i, 0), self.n_frames - 1)

    def play(self) -> None:
        """Play from the current frame (from the first if on the last and not looping)."""
        if self.n_frames < 2 or self.playing:
            return
        if self._frame == self.n_frames - 1 and not self.loop:
            self._frame = 0
        self._clock.seek(self.time_of(self._frame))
        self._clock.resume()

    def pause(self) -> None:
        self._clock.pause()

    def toggle(self) -> None:
        if self.playing:
            self.pause()
        else:
            self.play()

    def seek(self, frame: int) -> None:
        """Show ``frame`` (clamped); playback, if on, goes on from there."""
        if self.n_frames == 0:
            return
        self._frame = min(max(int(frame), 0), self.n_frames - 1)
        self._clock.seek(self.time_of(self._frame))

    def seek_time(self, t_s: float) -> None:
        """Show the frame at ``t_s`` seconds after the first."""
        if self.n_frames:
            self.seek(self.frame_at(t_s))

    def step(self, n: int) -> None:
        """Pause and move ``n`` frames (negative: back), stopping at either end."""
        self.pause()
        self.seek(self._frame + int(n))

    def set_speed(self, speed: float) -> None:
        self._clock.set_speed(speed)

    def update(self) -> int:
        """Move to the clock's position and return the frame showing."""
        if not self.playing or self.n_frames == 0:
            return self._frame
        t = self._clock.position_s
        if t >= self._duration_s:
            if not self.loop:
                self._clock.pause()
                self._frame = self.n_frames - 1
                self._clock.seek(self.time_of(self._frame))
                return self._frame
            t %= self._duration_s
            self._clock.seek(t)
        self._frame = self.frame_at(t)
        return self._frame

"""The rules of a recording session that depend on time: countdown, auto-start, auto-stop.

Plain classes without Qt, told the time by their caller, so that their tests
step a fake clock and never sleep; the app's capture controller polls them
from a timer and does what they say.

- :class:`Countdown` counts whole seconds down to the start of a take on a
  monotonic clock (seconds), so a late poll never loses or doubles a beep.
- :class:`AutoRecord` decides when auto-start starts and auto-stop stops a
  take, from the frames' own timestamps (the sensor's clock, which a replay
  pauses and seeks), never from the wall clock.
"""

from __future__ import annotations

import enum
import math
import time
from typing import Callable


class Countdown:
    """Counts ``seconds`` down to zero on ``clock``; idle until :meth:`start`.

    :meth:`poll` returns the numbers to announce since the last poll: the
    start value at once (3), then each whole second as it is reached (2, 1),
    and finally 0, when :attr:`running` turns False and the take begins.
    """

    def __init__(self, clock: Callable[[], float] = time.monotonic):
        self._clock = clock
        self._start_s = 0.0
        self._seconds = 0
        self._announced: int | None = None

    @property
    def running(self) -> bool:
        return self._announced is not None

    @property
    def seconds_left(self) -> int | None:
        """The last number announced (None when idle)."""
        if self._announced is None:
            return None
        return min(self._announced, self._seconds)

    def start(self, seconds: int) -> None:
        if seconds < 0:
            raise ValueError(f"a countdown cannot be negative, got {seconds}")
        self._start_s = self._clock()
        self._seconds = int(seconds)
        self._announced = self._seconds + 1  # nothing announced yet

    def cancel(self) -> None:
        self._announced = None

    def poll(self) -> list[int]:
        """The numbers reached since the last poll, in order (empty if none or idle)."""
        if self._announced is None:
            return []
        elapsed_s = self._clock() - self._start_s
        now_left = max(self._seconds - math.floor(elapsed_s), 0)
        ticks = list(range(self._announced - 1, now_left - 1, -1))
        if ticks:
            self._announced = ticks[-1]
        if self._announced == 0:
            self._announced = None
        return ticks

    def due_s(self) -> float | None:
        """Seconds until the next number is reached (None when idle)."""
        if self._announced is None:
            return None
        next_at_s = self._start_s + self._seconds - (self._announced - 1)
        return max(next_at_s - self._clock(), 0.0)


class AutoState(enum.Enum):
    """What auto-start is doing, for the views to show."""

    OFF = "off"                  # auto-start not ticked, or a take is under way
    WAITING_CLEAR = "waiting"    # ticked, but dancers are in view: arms once nobody is
    ARMED = "armed"              # the next dancer to appear starts a take


class AutoRecord:
    """Auto-start when a dancer appears, auto-stop after ``stop_after_s`` with nobody.

    Call :meth:`observe` with each new frame's time (seconds, the frames'
    own clock) and whether anyone is in it, plus whether a take is being
    recorded (or counted down to) now.  It returns "start", "stop" or None.

    Auto-start is armed by a frame with nobody in view, so that a manual
    stop with a dancer still in view does not start the next take at once.
    A frame time that goes back (a seek, a new source, a replay's loop)
    restarts the "nobody since" reckoning.
    """

    def __init__(self):
        self.start_enabled = False
        self.stop_after_s = 0.0
        self._armed = False
        self._nobody_since_s: float | None = None
        self._last_time_s = -math.inf
        self._anyone = False

    @property
    def state(self) -> AutoState:
        if not self.start_enabled:
            return AutoState.OFF
        return AutoState.ARMED if self._armed else AutoState.WAITING_CLEAR

    def reset(self) -> None:
        """Forget what was seen (a new source): the next frame starts the reckoning."""
        self._armed = False
        self._nobody_since_s = None
        self._last_time_s = -math.inf

    def recording_started(self) -> None:
        """A take began (by hand or by auto-start): nobody-time counts from now on."""
        self._armed = False
        self._nobody_since_s = None

    def observe(self, time_s: float, anyone: bool, *, recording: bool) -> str | None:
        if time_s < self._last_time_s:
            self._nobody_since_s = None
        self._last_time_s = time_s
        self._anyone = anyone
        if anyone:
            self._nobody_since_s = None
        elif self._nobody_since_s is None:
            self._nobody_since_s = time_s
        if recording:
            self._armed = False
            if (self.stop_after_s > 0 and self._nobody_since_s is not None
                    and time_s - self._nobody_since_s >= self.stop_after_s):
                return "stop"
            return None
        if not self.start_enabled:
            self._armed = False
            return None
        if not anyone:
            self._armed = True
            return None
        if self._armed:
            self._armed = False
            return "start"
        return None

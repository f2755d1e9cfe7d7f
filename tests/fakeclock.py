"""A clock the test steps by hand, for frame sources and anything else that sleeps on time.

A :class:`kinect.source.FrameSource` built with ``clock=fake,
wait_until=fake.wait_until`` measures due times on the fake clock and sleeps
until the test moves it.  The test asserts the rule (frame n goes at the
first clock reading at or after its due time), never the machine's speed:
a loaded machine makes such a test slower, not wrong.

Real time appears only as generous timeouts for conditions that must
become true (a thread reaching its next wait), and as the slice in which a
sleeping thread looks at its Event (``stop()``, ``seek()``), which cannot
notify this clock's condition.
"""

from __future__ import annotations

import math
import threading

_EVENT_POLL_S = 0.005


class FakeClock:
    """Monotonic seconds that move only by :meth:`advance`.

    ``deadlines`` lists every deadline a thread slept towards, in order:
    the schedule the source asked for.
    """

    def __init__(self, t: float = 1000.0):
        self._t = float(t)
        self._cond = threading.Condition()
        self._sleeping: dict[int, tuple[float, threading.Event]] = {}  # thread id -> its wait
        self.deadlines: list[float] = []

    def __call__(self) -> float:
        return self._t

    def advance(self, dt: float) -> None:
        with self._cond:
            self._t += dt
            self._cond.notify_all()

    def advance_to(self, t: float) -> None:
        with self._cond:
            self._t = max(self._t, float(t))
            self._cond.notify_all()

    def wait_until(self, event: threading.Event, deadline: float) -> None:
        """Return once ``event`` is set or the clock reads ``deadline`` (a WaitUntil)."""
        me = threading.get_ident()
        with self._cond:
            self.deadlines.append(deadline)
            self._sleeping[me] = (deadline, event)
            self._cond.notify_all()
            try:
                while not event.is_set() and self._t < deadline:
                    self._cond.wait(_EVENT_POLL_S)
            finally:
                del self._sleeping[me]
                self._cond.notify_all()

    def wait_idle(self, threads: int = 1, timeout_s: float = 20.0) -> float:
        """Wait until ``threads`` threads sleep towards a deadline still ahead
        (math.inf counts: paused) on an Event not set (a thread woken by a
        control is not asleep); returns the earliest such deadline.

        A replay sleeping towards a deadline ahead has delivered every frame
        due by now, so after ``advance(); wait_idle()`` the frames delivered
        are exactly those due.
        """
        def asleep():
            return [d for d, event in self._sleeping.values() if d > self._t and not event.is_set()]

        with self._cond:
            # Polled as well: an Event being set does not notify this condition.
            assert self._cond.wait_for(lambda: len(asleep()) >= threads, timeout_s), (
                f"no thread went back to sleep within {timeout_s} s (clock at {self._t})")
            return min(asleep())

    def run_to(self, t: float, step_s: float, threads: int = 1) -> None:
        """Advance in steps of ``step_s`` up to ``t``, letting the sleepers catch up each step."""
        while self._t + step_s <= t:
            self.advance(step_s)
            self.wait_idle(threads)
        if self._t < t:
            self.advance_to(t)
            self.wait_idle(threads)

    def skip_to_next(self, threads: int = 1) -> float:
        """Move the clock to the earliest deadline a sleeper waits for, and
        wait until they sleep again; returns the time moved to."""
        deadline = self.wait_idle(threads)
        assert math.isfinite(deadline), "the only sleeper waits for an Event, not the clock"
        self.advance_to(deadline)
        self.wait_idle(threads)
        return deadline

"""The frame-source interface every sensor backend and the replay implement.

A :class:`FrameSource` owns one thread per run.  That thread owns whatever
the source reads from (a device handle, a motion), produces
:class:`convert.motion.Frame` objects and hands each one to every consumer
(see :mod:`kinect.buffers`): ``LatestFrame`` for the display, ``FrameQueue``
for the recorder.

Who waits for whom is the source's rule, set by :attr:`FrameSource.live`:

- A live source (a sensor, ``live = True``) has a deadline: the device does
  not wait, so every frame is handed over with ``put``, which never blocks.
  A full consumer refuses the frame (``put`` returns False) and the source
  counts it in ``frames_dropped``: a slow disk costs counted frames, never a
  stalled sensor thread.
- A replay (``live = False``) has no deadline, at any speed, ``None`` (as
  fast as possible) included: a consumer that can be full offers
  ``put_wait``, and the source waits there until the frame is taken, so an
  offline copy never drops.  The wait stays stoppable: ``put_wait`` gets the
  source's stop Event and gives up once it is set (``stop()`` then returns
  promptly), or when the consumer is closed.  A consumer that is never full
  (``LatestFrame``) needs only ``put`` and never makes anyone wait.

State machine (``status.state``)::

    STOPPED --start()--> STARTING --> RUNNING <--> DISCONNECTED (reason; live only)
                                        |
              stop() ------------------>+--> STOPPED
              end of a replay --------->+--> FINISHED
              exception --------------->+--> FAILED (reason)

Status listeners are called from the source thread on every state change
with the new :class:`SourceStatus`; the app bridges them to a Qt signal.

Thread hygiene (after napari's ``StatusChecker``): the thread stops on an
Event, sleeps on an Event so that stop is immediate, turns any exception
into ``FAILED`` with the reason (and logs it), and is never a daemon, so a
source that was not stopped keeps the process from exiting instead of being
killed in the middle of a write.

Time.  Due times and waits are measured on the injected ``clock``; the
thread sleeps through ``wait_until(event, deadline)``, so a test passes a
fake clock with its own ``wait_until`` (``tests/fakeclock.py``), steps time
and asserts the rule, not the machine's speed.
"""

from __future__ import annotations

import abc
import enum
import logging
import math
import threading
import time
from dataclasses import dataclass
from typing import Callable, Protocol

from convert.motion import Frame
from convert.skeleton import JointSet
from kinect.errors import KinectError

log = logging.getLogger(__name__)

# How long before a deadline the real-time wait stops sleeping on its Event
# and yields in a loop instead: an Event wait can overshoot by a fraction of
# a millisecond, more on a loaded machine.
_SPIN_S = 0.0015


class SourceState(enum.Enum):
    STOPPED = "stopped"
    STARTING = "starting"
    RUNNING = "running"
    FINISHED = "finished"
    DISCONNECTED = "disconnected"
    FAILED = "failed"


@dataclass(frozen=True)
class SourceStatus:
    """A snapshot of a source, taken under its lock.

    ``reason`` says why the source is DISCONNECTED or FAILED (empty otherwise).
    The counters cover the current (or last) run and restart at ``start()``:

    - ``frames_delivered``: frames handed to the consumers.
    - ``frames_dropped``: ``put`` calls that returned False (a full
      consumer of a live source); one frame refused by two consumers counts
      twice.  A replay waits instead of dropping, so it has none.
    - ``frames_late``: frames handed over more than one nominal frame period
      (``1 / fps_nominal`` seconds of wall time, 33 ms at 30 fps) after they
      were due, i.e. after the next frame should already have been shown.
      A source without a schedule (replay at ``speed=None``) has no late frames.
    """

    state: SourceState
    reason: str = ""
    frames_delivered: int = 0
    frames_dropped: int = 0
    frames_late: int = 0


class FrameConsumer(Protocol):
    """What a source hands frames to (see the module docstring for who waits).

    A consumer that can be full (``FrameQueue``) also has
    ``put_wait(frame, stop: threading.Event) -> bool``: take ``frame``,
    waiting for room while ``stop`` is not set; False, without taking it,
    once ``stop`` is set or the consumer is closed.  A replay uses it when
    present; a consumer without it must never be full.
    """

    def put(self, frame: Frame) -> bool:
        """Take ``frame`` without blocking; False if it had to be dropped."""


StatusListener = Callable[[SourceStatus], None]
WaitUntil = Callable[[threading.Event, float], None]
"""``wait_until(event, deadline)``: return once ``event`` is set or the
clock reads ``deadline`` or later (``math.inf``: only the event)."""


def real_time_wait_until(clock: Callable[[], float]) -> WaitUntil:
    """The wait for a real clock: sleeps on the Event for all but the last
    :data:`_SPIN_S`, then yields (``sleep(0)``) until the deadline, so a
    frame is handed over on time to within microseconds."""
    def wait_until(event: threading.Event, deadline: float) -> None:
        while not event.is_set():
            remaining = deadline - clock()
            if remaining <= 0:
                return
            if remaining > _SPIN_S:
                event.wait(None if math.isinf(remaining) else remaining - _SPIN_S)
            else:
                time.sleep(0)
    return wait_until


class FrameSource(abc.ABC):
    """Base of all frame sources: the thread scaffolding and the fan-out.

    A subclass implements the four properties and :meth:`_run`, which runs on
    the source thread, calls ``_set_state(SourceState.RUNNING)`` once it
    produces frames, hands each to :meth:`_deliver`, sleeps only through
    :meth:`_wait` and returns as soon as :attr:`_stopping` is set (or when it
    has no more frames).  Frames must be read-only: arrays with
    ``writeable=False``, copied where the underlying buffer is reused.

    ``clock`` is the monotonic clock (seconds) that due times are measured
    in, ``wait_until`` how the thread sleeps on it (default: real time, see
    :func:`real_time_wait_until`); a fake clock brings its own.
    """

    #: A sensor with a deadline (True) or a replay without one (False): see
    #: the module docstring.  Also what the recorder reads :attr:`meta` as:
    #: facts of this capture (live) or of the recording replayed.
    live: bool = True

    def __init__(self, *, name: str | None = None, clock: Callable[[], float] = time.perf_counter,
                 wait_until: WaitUntil | None = None):
        self._name = name or type(self).__name__
        self._clock = clock
        self._wait_until_fn = wait_until or real_time_wait_until(clock)
        self._status_lock = threading.Lock()
        self._state = SourceState.STOPPED
        self._reason = ""
        self._delivered = 0
        self._dropped = 0
        self._late = 0
        self._late_after_s = 0.0
        # (consumer, its put, its put_wait or None), resolved once when added.
        self._consumers: tuple[tuple[FrameConsumer, Callable, Callable | None], ...] = ()
        self._listeners: tuple[StatusListener, ...] = ()
        # Image consumers (kinect.images): (consumer, its put, its put_wait or None).
        self._image_consumers: tuple[tuple[object, Callable, Callable | None], ...] = ()
        self._images_dropped = 0
        self._stop_event = threading.Event()
        # Set by stop() and by subclass controls (seek, pause, ...) to cut a _wait short.
        self._wakeup = threading.Event()
        self._thread: threading.Thread | None = None

    # -- what the source delivers -------------------------------------------------

    @property
    @abc.abstractmethod
    def joint_set(self) -> JointSet:
        """The topology of the frames' joint axis."""

    @property
    @abc.abstractmethod
    def meta(self) -> dict:
        """JSON-able facts about the source (sensor, serial, take title, ...)."""

    @property
    @abc.abstractmethod
    def max_bodies(self) -> int:
        """Length of the frames' bodies axis."""

    @property
    @abc.abstractmethod
    def fps_nominal(self) -> float:
        """The nominal frame rate in frames per second."""

    @abc.abstractmethod
    def _run(self) -> None:
        """Produce frames until :attr:`_stopping` is set or there are no more."""

    # -- images (kinect.images) ------------------------------------------------------

    @property
    def image_kinds(self) -> tuple[str, ...]:
        """The images this source delivers besides skeletons ("depth", "color"); none by default."""
        return ()

    def camera(self, kind: str):
        """The :class:`kinect.images.CameraModel` of the ``kind`` stream."""
        raise KinectError(f"{self._name} has no {kind} image")

    @property
    def images_dropped(self) -> int:
        """Images a full image consumer refused (a live source never waits for one)."""
        with self._status_lock:
            return self._images_dropped

    def add_image_consumer(self, consumer) -> None:
        """Hand every :class:`kinect.images.ImageFrame` to ``consumer`` (its ``put``, or
        ``put_wait`` for a replay, as for skeleton frames)."""
        entry = (consumer, consumer.put, getattr(consumer, "put_wait", None))
        with self._status_lock:
            self._image_consumers = (*self._image_consumers, entry)

    def remove_image_consumer(self, consumer) -> None:
        with self._status_lock:
            self._image_consumers = tuple(c for c in self._image_consumers if c[0] is not consumer)

    def _deliver_image(self, image) -> None:
        """Hand ``image`` to every image consumer by this source's rule (:attr:`live`).

        Images never hold up skeletons: a live source drops (and counts) an
        image a consumer refuses.
        """
        stop = None if self.live else self._stop_event
        dropped = 0
        for consumer, put, put_wait in self._image_consumers:
            try:
                if stop is not None and put_wait is not None:
                    put_wait(image, stop)
                    continue
                dropped += not put(image)
            except Exception as exc:
                raise KinectError(f"image consumer {consumer!r} failed: {type(exc).__name__}: {exc}",
                                  where=f"{image.kind} image {image.index}") from exc
        if dropped:
            with self._status_lock:
                self._images_dropped += dropped

    # -- control ------------------------------------------------------------------

    @property
    def status(self) -> SourceStatus:
        with self._status_lock:
            return self._snapshot()

    @property
    def running(self) -> bool:
        """Whether the source thread is alive."""
        return self._thread is not None and self._thread.is_alive()

    def start(self) -> None:
        """Start the source thread; the state becomes STARTING at once.

        A stopped, finished or failed source can be started again; raises
        RuntimeError if it is still running.
        """
        if self.running:
            raise RuntimeError(f"{self._name} is already running")
        self._stop_event.clear()
        self._wakeup.clear()
        with self._status_lock:
            self._state = SourceState.STARTING
            self._reason = ""
            self._delivered = self._dropped = self._late = self._images_dropped = 0
            self._late_after_s = 1.0 / self.fps_nominal
        self._thread = threading.Thread(target=self._thread_main, name=self._name, daemon=False)
        self._thread.start()

    def stop(self, timeout: float = 1.0) -> bool:
        """Ask the thread to stop and join it for up to ``timeout`` seconds.

        Returns True if the thread has ended.  Called from the source thread
        itself (say, by a status listener) it only asks, since a thread
        cannot join itself.
        """
        self._stop_event.set()
        self._wakeup.set()
        thread = self._thread
        if thread is None or thread is threading.current_thread():
            return thread is None
        thread.join(timeout)
        if thread.is_alive():
            log.warning("%s did not stop within %.3f s", self._name, timeout)
            return False
        return True

    def __enter__(self):
        self.start()
        return self

    def __exit__(self, *exc_info):
        self.stop()

    def add_consumer(self, consumer: FrameConsumer) -> None:
        entry = (consumer, consumer.put, getattr(consumer, "put_wait", None))
        with self._status_lock:
            self._consumers = (*self._consumers, entry)

    def remove_consumer(self, consumer: FrameConsumer) -> None:
        """Stop handing frames to ``consumer`` (no-op if it is not added).

        Idempotent because a recorder's own thread and its ``stop()`` both
        unsubscribe.  A frame being delivered while this is called may still
        reach the consumer.
        """
        with self._status_lock:
            self._consumers = tuple(c for c in self._consumers if c[0] is not consumer)

    def add_status_listener(self, callback: StatusListener) -> None:
        """Call ``callback(status)`` from the source thread on every state change.

        A listener that raises is logged and does not affect the source: a
        broken display must not stop a recording.
        """
        with self._status_lock:
            self._listeners = (*self._listeners, callback)

    def remove_status_listener(self, callback: StatusListener) -> None:
        """Stop calling ``callback`` (no-op if it is not added)."""
        with self._status_lock:
            # Equality, not identity: each access to a bound method makes a new object.
            self._listeners = tuple(c for c in self._listeners if c != callback)

    # -- for subclasses, on the source thread ---------------------------------------

    @property
    def _stopping(self) -> bool:
        return self._stop_event.is_set()

    def _wait(self, timeout: float | None) -> None:
        """Sleep up to ``timeout`` seconds (None: until woken); returns early on
        stop() or a control change, after which the caller re-plans."""
        self._wait_until(math.inf if timeout is None else self._clock() + timeout)

    def _wait_until(self, deadline: float) -> None:
        """Sleep until :attr:`_clock` reads ``deadline``, or less as :meth:`_wait`."""
        self._wait_until_fn(self._wakeup, deadline)

    def _set_state(self, state: SourceState, reason: str = "") -> None:
        with self._status_lock:
            if state is self._state and reason == self._reason:
                return
            self._state = state
            self._reason = reason
            status = self._snapshot()
        self._notify(status)

    def _deliver(self, frame: Frame, due: float | None = None) -> None:
        """Hand ``frame`` to every consumer, by this source's rule (:attr:`live`);
        ``due`` is when it should have been handed over (on :attr:`_clock`), to
        count it late.

        A consumer that raises makes the run fail: the KinectError names it.
        """
        late = due is not None and self._clock() - due > self._late_after_s
        dropped = 0
        stop = None if self.live else self._stop_event
        for consumer, put, put_wait in self._consumers:
            try:
                if stop is not None and put_wait is not None:
                    # Refused only when stopping or closed: not a drop.
                    put_wait(frame, stop)
                    continue
                accepted = put(frame)
            except Exception as exc:
                raise KinectError(f"consumer {consumer!r} failed: {type(exc).__name__}: {exc}",
                                  where=f"frame {frame.index}") from exc
            if not accepted:
                dropped += 1
        with self._status_lock:
            self._delivered += 1
            self._dropped += dropped
            self._late += late

    # -- internals --------------------------------------------------------------------

    def _snapshot(self) -> SourceStatus:
        return SourceStatus(self._state, self._reason, self._delivered, self._dropped, self._late)

    def _notify(self, status: SourceStatus) -> None:
        for listener in self._listeners:
            try:
                listener(status)
            except Exception:
                log.exception("%s: status listener %r failed", self._name, listener)

    def _thread_main(self) -> None:
        self._notify(self.status)
        try:
            self._run()
        except Exception as exc:
            reason = str(exc) if isinstance(exc, KinectError) else f"{type(exc).__name__}: {exc}"
            log.exception("%s failed: %s", self._name, reason)
            self._set_state(SourceState.FAILED, reason)
        else:
            self._set_state(SourceState.STOPPED if self._stopping else SourceState.FINISHED)

"""Consumers that carry frames from a source thread to the threads that use them.

Both are :class:`kinect.source.FrameConsumer`; which hand-over a source uses
is the source's rule (see :mod:`kinect.source`): a live sensor calls
:meth:`~FrameQueue.put`, which never blocks, a replay calls
:meth:`~FrameQueue.put_wait`, which waits for room.

- :class:`LatestFrame` for the display: holds only the newest frame and never
  blocks anyone; the GUI reads it on a paint timer and uses the serial to
  skip repaints.
- :class:`FrameQueue` for the recorder: lossless while it has room, bounded
  so that a stalled writer costs a live source counted drops (not unbounded
  memory) and makes a replay wait.
"""

from __future__ import annotations

import collections
import threading

from convert.motion import Frame

# How often a put_wait blocked on a full queue looks at its stop Event; the
# source's stop() therefore ends such a wait within this long.
STOP_POLL_S = 0.01


class LatestFrame:
    """The newest frame only.

    ``serial`` numbers the frames put (1 for the first); ``overwritten``
    counts frames replaced before anyone called :meth:`get`.  It has no
    ``put_wait``: it is never full, so no source ever waits for it.
    """

    def __init__(self):
        self._lock = threading.Lock()
        self._frame: Frame | None = None
        self._serial = 0
        self._read_serial = 0
        self._overwritten = 0

    def put(self, frame: Frame) -> bool:
        """Replace the held frame; never blocks, never refuses (returns True)."""
        with self._lock:
            if self._serial != self._read_serial:
                self._overwritten += 1
            self._frame = frame
            self._serial += 1
        return True

    def get(self) -> tuple[Frame, int] | None:
        """``(frame, serial)`` of the newest frame, or None if none was put yet.

        The caller compares ``serial`` with the one it last painted to tell
        whether the frame is new.
        """
        with self._lock:
            if self._frame is None:
                return None
            self._read_serial = self._serial
            return self._frame, self._serial

    @property
    def serial(self) -> int:
        with self._lock:
            return self._serial

    @property
    def overwritten(self) -> int:
        with self._lock:
            return self._overwritten


class FrameQueue:
    """A bounded first-in first-out queue of frames; thread-safe.

    Size it for the longest stall the reader may have: ``30 * 60`` holds a
    minute of frames at 30 fps.  When full, :meth:`put` drops the new frame,
    counts it in :attr:`dropped` and returns False, so a live source is never
    held up; :meth:`put_wait` waits until the reader has made room.  The
    reader loops ``while (frame := q.get()) is not None``; :meth:`close` ends
    that loop once the queued frames are read, and releases a waiting writer.
    """

    def __init__(self, maxsize: int):
        if maxsize < 1:
            raise ValueError(f"maxsize must be at least 1, got {maxsize}")
        self.maxsize = maxsize
        self._frames: collections.deque[Frame] = collections.deque()
        lock = threading.Lock()
        self._not_empty = threading.Condition(lock)
        self._not_full = threading.Condition(lock)
        self._dropped = 0
        self._closed = False

    def put(self, frame: Frame) -> bool:
        """Append ``frame`` without blocking.

        Returns False if the queue is full (the frame is dropped and counted)
        or closed (refused and not counted: it is after the end of what this
        queue's reader takes).
        """
        with self._not_empty:
            if self._closed:
                return False
            if len(self._frames) >= self.maxsize:
                self._dropped += 1
                return False
            self._frames.append(frame)
            self._not_empty.notify()
        return True

    def put_wait(self, frame: Frame, stop: threading.Event) -> bool:
        """Append ``frame``, waiting as long as the queue is full; never drops.

        Returns False, without taking the frame, once ``stop`` is set (looked
        at every :data:`STOP_POLL_S`) or the queue is closed; neither counts
        as a drop.
        """
        with self._not_full:
            while len(self._frames) >= self.maxsize and not self._closed:
                if stop.is_set():
                    return False
                self._not_full.wait(STOP_POLL_S)
            if self._closed or stop.is_set():
                return False
            self._frames.append(frame)
            self._not_empty.notify()
        return True

    def get(self, timeout: float | None = None) -> Frame | None:
        """The oldest frame, waiting up to ``timeout`` seconds (None: forever).

        Returns None on timeout, or at once when the queue is closed and empty.
        """
        with self._not_empty:
            self._not_empty.wait_for(lambda: self._frames or self._closed, timeout)
            if not self._frames:
                return None
            frame = self._frames.popleft()
            self._not_full.notify()
            return frame

    def drain(self) -> list[Frame]:
        """All queued frames, oldest first, without waiting."""
        with self._not_empty:
            frames = list(self._frames)
            self._frames.clear()
            self._not_full.notify_all()
        return frames

    def close(self) -> None:
        """Refuse further frames, wake readers and release waiting writers;
        queued frames can still be read."""
        with self._not_empty:
            self._closed = True
            self._not_empty.notify_all()
            self._not_full.notify_all()

    @property
    def closed(self) -> bool:
        with self._not_empty:
            return self._closed

    @property
    def dropped(self) -> int:
        """Frames dropped by :meth:`put` because the queue was full."""
        with self._not_empty:
            return self._dropped

    def __len__(self) -> int:
        with self._not_empty:
            return len(self._frames)

"""Record a running frame source into a take file, off the source thread.

The source thread puts frames into a bounded :class:`FrameQueue`; the
recorder's own thread drains the queue into a :class:`TakeWriter`, which
syncs to disk at least once per second.  Who waits is the source's rule
(:mod:`kinect.source`): a live sensor never waits on a disk, so a disk more
than ``queue_s`` behind costs counted drops (:attr:`Recorder.dropped`); a
replay waits for room, so a copy at any speed keeps every frame.  Whatever
happens (a full disk, Ctrl+C, the sensor unplugged), every frame already
written stays in the take.  Once the take is closed, its SHA-256 goes into
its journal (:mod:`kinect.library.journal`): the fixity an archive checks
it against from then on.

Metadata.  The take's ``start_time`` is the capture clock's: the local wall
time (with its UTC offset) when the first frame was recorded; a source's
own ``start_time`` never becomes the take's.  A live source's
:attr:`~kinect.source.FrameSource.meta` describes this capture (sensor,
device) and is the take's own; a replay's describes the recording replayed
(its title, notes and credits, format, file), which is kept under
``recorded_from`` and never becomes the take's own title or notes.  The
``meta`` given to the recorder (title, dancer, dance, notes, ``body_names``)
is the take's own and wins.
"""

from __future__ import annotations

import math
import os
import threading
from pathlib import Path

from convert.motion import Frame
from kinect.buffers import FrameQueue
from kinect.errors import KinectError
from kinect.library.catalogue import record_written
from kinect.source import FrameSource
from kinect.take import TakeWriter, joint_set_problem


# The fastest rate a queue is sized for: a file's stated rate is untrusted
# (a BVH's "Frame Time: 1e-9" would size a queue of 60 billion frames), and
# no sensor dancecap records from comes near it.
MAX_QUEUE_FPS = 240.0


def queue_frames(fps_nominal: float, queue_s: float) -> int:
    """How many frames ``queue_s`` seconds of a source are, at no more than
    :data:`MAX_QUEUE_FPS` (and at 30 fps for a rate that is not a number)."""
    fps = fps_nominal if math.isfinite(fps_nominal) and fps_nominal > 0 else 30.0
    return max(1, int(min(fps, MAX_QUEUE_FPS) * queue_s))


class Recorder:
    """Writes every frame ``source`` delivers to a new take at ``path``.

    ``max_duration_s`` ends the recording by itself once that much recorded
    time (from the first frame's timestamp) has been written.  ``queue_s`` is
    how many seconds of frames may wait for the disk before a live source
    drops frames (counted in :attr:`dropped`) or a replay waits.  ``meta`` is
    the take's own (see the module docstring); ``start_time`` in it is
    ignored: the writer stamps the capture clock's.
    """

    def __init__(self, source: FrameSource, path: str | os.PathLike, *, meta: dict | None = None,
                 max_duration_s: float | None = None, queue_s: float = 60.0):
        self.source = source
        self.path = Path(path)
        self.meta = {k: v for k, v in (meta or {}).items() if k != "start_time"}
        self.max_duration_s = max_duration_s
        self._queue = FrameQueue(queue_frames(source.fps_nominal, queue_s))
        self._writer: TakeWriter | None = None
        self._first_time_s: float | None = None
        self._last_time_s: float | None = None
        self._thread = threading.Thread(target=self._run, name=f"recorder {self.path.name}")
        self._stop = threading.Event()
        self.finished = threading.Event()
        self.error: Exception | None = None
        self.warnings: list[str] = []

    def start(self) -> None:
        """Checks the path, subscribes to the source and starts the writing thread."""
        # lexists: a dangling symbolic link is a name already taken, too.
        if os.path.islink(self.path) and not self.path.exists():
            raise KinectError(f"already exists as a link to {os.readlink(self.path)}, which does "
                              "not; choose another name (a take is never written through a link)",
                              path=self.path)
        if os.path.lexists(self.path):
            raise KinectError("already exists; choose another name (takes are never overwritten)",
                              path=self.path)
        if not self.path.parent.is_dir():
            raise KinectError("folder does not exist", path=self.path.parent)
        problem = joint_set_problem(self.source.joint_set)
        if problem:
            raise KinectError(problem, path=self.path)
        self.source.add_consumer(self._queue)
        self._thread.start()

    def stop(self, timeout: float | None = 10.0) -> None:
        """Unsubscribes, writes what is still queued, closes the take."""
        self.source.remove_consumer(self._queue)
        self._stop.set()
        self._queue.close()
        if self._thread.is_alive():
            self._thread.join(timeout)

    @property
    def frames_written(self) -> int:
        return 0 if self._writer is None else self._writer.frames_written

    @property
    def dropped(self) -> int:
        """Frames a live source lost because the disk fell more than ``queue_s``
        behind (always 0 for a replay, which waits instead)."""
        return self._queue.dropped

    @property
    def recorded_s(self) -> float:
        """Recorded time span so far, from the first frame's timestamp to the last's."""
        # Nothing is written until the first frame is: a writer that failed to
        # open (a full disk, a bad path) leaves the first time without a last.
        if self._first_time_s is None or self._last_time_s is None:
            return 0.0
        return self._last_time_s - self._first_time_s

    def _take_meta(self) -> dict:
        """The take's metadata, as the module docstring says (``start_time``
        is added by the writer when the first frame arrives)."""
        src = self.source
        if src.live:
            own = {k: v for k, v in src.meta.items() if k != "start_time"}
        else:
            origin = {k: v for k, v in src.meta.items() if v is not None}
            own = {"recorded_from": origin} if origin else {}
        return {**own, **self.meta}

    def _open_writer(self, frame: Frame) -> TakeWriter:
        # Created on the first frame, when the layout (orientations, floor) is
        # known; the writer stamps start_time then.
        src = self.source
        return TakeWriter(self.path, src.joint_set, max_bodies=src.max_bodies,
                          fps_nominal=src.fps_nominal, meta=self._take_meta(),
                          orientations_abs=frame.orientations_abs is not None,
                          orientations_hier=frame.orientations_hier is not None,
                          floor_planes=frame.floor_plane is not None,
                          gravity=getattr(src, "gravity", None),
                          frame_values=tuple(frame.values))

    def _run(self) -> None:
        try:
            while True:
                frame = self._queue.get(timeout=0.1)
                if frame is None:
                    if self._stop.is_set():
                        break
                    if self._writer is not None:
                        self._writer.sync_if_due()
                    continue
                if self._first_time_s is None:
                    self._first_time_s = frame.time_s
                # Half a frame of slack: device clocks tick in whole microseconds,
                # so S seconds are round(S * fps) frames, not one more.
                if (self.max_duration_s is not None and frame.time_s - self._first_time_s
                        >= self.max_duration_s - 0.5 / self.source.fps_nominal):
                    break
                if self._writer is None:
                    self._writer = self._open_writer(frame)
                self._writer.append(frame)
                self._last_time_s = frame.time_s
                self._writer.sync_if_due()
        except Exception as exc:  # noqa: BLE001 - kept and reported by whoever stops us
            self.error = exc
        finally:
            self.source.remove_consumer(self._queue)
            # Releases a replay waiting for room: nobody will read this queue again.
            self._queue.close()
            if self._writer is not None:
                try:
                    self._writer.close()
                except OSError as exc:
                    self.error = self.error or exc
                self._record_fixity()
            self.finished.set()

    def _record_fixity(self) -> None:
        """The finished take's SHA-256 into its journal: its fixity from now on.

        A failure here costs the checksum, not the take: it is a warning.
        """
        try:
            record_written(self.path, self.path, "take")
        except KinectError as exc:
            self.warnings.append(f"{exc}: the take is complete, but its checksum was not "
                                 "recorded (dancecap library verify --accept-unknown records it)")

"""Background work off the UI thread: superqt's ``thread_worker``, as napari uses it.

:func:`conversion_worker` runs :func:`convert.pipeline.convert_steps` (open
the recording if given a path, then solve and write dancer by dancer) on
Qt's global thread pool.  It is a superqt ``GeneratorWorker``: ``quit()``
asks it to stop, which happens between two steps (a BVH file being written
is finished first), and its signals, delivered on the UI thread, are::

    yielded(Progress | Notice)   progress on the way, and non-fatal findings
    returned(list[Converted])    the BVH files written (not after quit())
    errored(Exception)           bad input (a DancecapError) or a bug
    aborted()                    quit() took effect
    finished()                   always last, whatever happened

:func:`error_line` turns what ``errored`` carries into the one line a user
reads.  :class:`WorkerProgress` is the progress dialog that goes with a
worker: it closes for good when the worker finishes, however it finishes.

A worker never logs from its own thread (``logging`` calls
``threading.current_thread()``, which leaves a ``_DummyThread`` behind for
a pool thread); it hands everything to the UI thread as signals.
"""

from __future__ import annotations

import os
import traceback
from dataclasses import dataclass
from pathlib import Path

from PySide6 import QtCore, QtWidgets
from superqt.utils import GeneratorWorker, thread_worker

from convert.errors import DancecapError
from convert.motion import Motion
from convert.pipeline import convert_steps
from kinect.recordings import open_recording


@dataclass(frozen=True)
class Progress:
    """How far a worker got (0..1) and what it is doing."""

    fraction: float
    what: str


@dataclass(frozen=True)
class Notice:
    """A non-fatal finding, one line naming the file (a dropped torn tail, say)."""

    text: str


class WorkerBug(Exception):
    """An unexpected exception in a worker, with its traceback for the log.

    superqt's worker treats a RuntimeError from the work as "the worker was
    deleted" and then emits neither ``errored`` nor ``finished``: every
    exception that is not bad input is wrapped in this, so a progress dialog
    always hears the end.
    """

    def __init__(self, exc: BaseException):
        self.original = exc
        self.traceback = "".join(traceback.format_exception(exc))
        super().__init__(f"{type(exc).__name__}: {exc}")


# Errors go to whoever connects errored (without ignore_errors superqt re-raises them on
# the UI thread, out of an event handler).
@thread_worker(start_thread=False, ignore_errors=True)
def _convert(recording, out: Path, name: str, options: dict, overwrite: bool):
    try:
        motion = recording
        if not isinstance(motion, Motion):
            yield Progress(0.0, f"reading {Path(recording).name}")
            notices: list[str] = []
            motion = open_recording(recording, report=notices.append)
            for text in notices:
                yield Notice(text)
        steps = convert_steps(motion, out, name=name, overwrite=overwrite, **options)
        while True:
            try:
                fraction, what = next(steps)
            except StopIteration as done:
                return done.value
            yield Progress(fraction, what)
    except DancecapError:
        raise
    except Exception as exc:  # noqa: BLE001 - a bug must reach the user, not vanish
        raise WorkerBug(exc) from exc


@thread_worker(start_thread=False, ignore_errors=True)
def _clean(motion: Motion):
    from convert.cleanup import clean_bodies
    from convert.timing import dancers

    try:
        bodies = dancers(motion)
        yield Progress(0.0, "cleaning up the motion")
        cleaned = clean_bodies(motion, bodies)
        return motion, {body: (one.positions_m[:, 0], report)
                        for body, (one, report) in zip(bodies, cleaned)}
    except DancecapError:
        raise
    except Exception as exc:  # noqa: BLE001 - a bug must reach the user, not vanish
        raise WorkerBug(exc) from exc


def cleanup_worker(motion: Motion) -> GeneratorWorker:
    """A worker (not started) cleaning every dancer of ``motion`` as a conversion would
    (:func:`convert.cleanup.clean_bodies`: one floor for all); returns ``(motion, {body
    slot: (cleaned positions (frames, joints, 3), CleanupReport)})``, on ``motion``'s
    frames and in the cleaned (levelled) frame."""
    return _clean(motion)


def conversion_worker(recording: Motion | str | os.PathLike, out: str | os.PathLike, *, name: str,
                      options: dict, overwrite: bool = False) -> GeneratorWorker:
    """A worker (not started) converting ``recording`` to BVH files in folder ``out``.

    ``recording`` is a Motion, or the path of a recording, opened on the
    worker's thread (its non-fatal findings are yielded as Notice).
    ``name`` is the files' stem, ``options`` the pipeline's keyword options
    (method, profile, units, fps, rotation_order); existing files are
    replaced only with ``overwrite``.
    """
    if not isinstance(recording, Motion):
        recording = Path(recording)
    return _convert(recording, Path(out), name, dict(options), overwrite)


def fill_summary(results: list) -> str:
    """What the conversion repaired for each dancer, one line: what cleanup did and
    what resampling still filled (the sensor's gaps); "" if nothing at all."""
    parts = []
    for k, r in enumerate(results, 1):
        said = [f"cleanup: {r.cleanup.summary()}"] if r.cleanup is not None and r.cleanup.summary() else []
        if r.report.filled_fraction > 0:
            said.append(r.report.summary())
        if said:
            parts.append(f"dancer {k}: {'; '.join(said)}")
    return " | ".join(parts)


def start_worker(worker: GeneratorWorker) -> None:
    """Start ``worker`` on Qt's global thread pool now.

    superqt's own ``start()`` defers to the next pass of the event loop when
    called from the UI thread, so a worker asked to quit right after could
    still begin after its owner stopped waiting; started here, it is in the
    pool at once and :func:`wait_for_workers` covers it.
    """
    QtCore.QThreadPool.globalInstance().start(worker)


def wait_for_workers(timeout_ms: int = -1) -> bool:
    """Wait for every worker in the pool to end (-1: as long as it takes); True if they did."""
    return QtCore.QThreadPool.globalInstance().waitForDone(timeout_ms)


def error_line(exc: BaseException, label: str | os.PathLike) -> str:
    """The one line for a worker's ``errored`` exception; ``label`` names the input
    when the error names no file."""
    if isinstance(exc, DancecapError):
        return str(exc) if exc.path else f"{label}: {exc}"
    if isinstance(exc, OSError):
        return f"{exc.filename or label}: {exc.strerror or exc}"
    return f"{label}: failed: {exc}"


class WorkerProgress(QtWidgets.QProgressDialog):
    """A window-modal progress dialog for ``worker``; Cancel asks it to quit.

    It follows the worker's Progress and closes, for good, on its
    ``finished``: whatever happened (a result, an error, a cancel), no
    empty dialog is ever left on screen.  (A QProgressDialog shows itself
    from a timer; closed but not reset, that timer can bring it back inside
    the next message box.)
    """

    def __init__(self, worker: GeneratorWorker, title: str, label: str, parent=None):
        super().__init__(label, "Cancel", 0, 1000, parent)
        self.setWindowTitle(title)
        self.setWindowModality(QtCore.Qt.WindowModality.WindowModal)
        self.setAutoClose(False)
        self.setAutoReset(False)
        self._worker = worker
        self.canceled.connect(worker.quit)
        worker.yielded.connect(self._yielded)
        worker.finished.connect(self.done_with_worker)
        self.show()

    def _yielded(self, item) -> None:
        if isinstance(item, Progress) and self._worker is not None:
            self.setLabelText(item.what)
            self.setValue(int(round(1000 * item.fraction)))

    def done_with_worker(self) -> None:
        """Close for good (also safe to call twice)."""
        if self._worker is None:
            return
        self._worker = None
        self.canceled.disconnect()
        self.reset()  # stops the show timer
        self.hide()
        self.deleteLater()


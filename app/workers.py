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

:func:`task_worker` runs a plain function that reports progress through a
callback (``Library.verify``, the batch export) as a :class:`TaskWorker`:
its ``yielded(Progress)``, ``returned``, ``errored`` and ``finished`` are
those of a generator worker, so the same progress dialog serves it, and
``quit()`` makes its ``cancelled()`` true: the function stops early and
``returned`` still carries what it did (the files checked, the files
written).

A worker never logs from its own thread (``logging`` calls
``threading.current_thread()``, which leaves a ``_DummyThread`` behind for
a pool thread); it hands everything to the UI thread as signals.
"""

from __future__ import annotations

import os
import threading
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from PySide6 import QtCore, QtWidgets
from superqt.utils import FunctionWorker, GeneratorWorker, thread_worker
from superqt.utils._qthreading import WorkerBase, WorkerBaseSignals

from convert.errors import DancecapError
from convert.motion import Motion
from convert.pipeline import convert_steps
from app.paths import keeps_journal
from kinect.library import record_written
from kinect.recordings import open_recording
from kinect.take import TAKE_SUFFIX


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
def _convert(recording, out: Path, name: str, options: dict, overwrite: bool,
             fixity_take: Path | None):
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
                results = done.value
                break
            yield Progress(fraction, what)
        if fixity_take is not None:
            for result in results:
                try:
                    record_written(fixity_take, result.path, "bvh")
                except DancecapError as exc:
                    # The BVH file is written and good; only its checksum is not on record.
                    yield Notice(f"{exc} (the checksum of {result.path.name} is not recorded)")
        return results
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
                      options: dict, overwrite: bool = False,
                      fixity_take: str | os.PathLike | None = None) -> GeneratorWorker:
    """A worker (not started) converting ``recording`` to BVH files in folder ``out``.

    ``recording`` is a Motion, or the path of a recording, opened on the
    worker's thread (its non-fatal findings are yielded as Notice).
    ``name`` is the files' stem, ``options`` the pipeline's keyword options
    (method, profile, units, fps, rotation_order); existing files are
    replaced only with ``overwrite``.  Each BVH file written is checksummed
    into the journal of ``fixity_take`` (default: ``recording`` itself when
    it is a take file; never the bundled demo's), so the library knows it for
    what it was written as.
    """
    if not isinstance(recording, Motion):
        recording = Path(recording)
        if fixity_take is None and recording.name.endswith(TAKE_SUFFIX):
            fixity_take = recording
    if fixity_take is not None and not keeps_journal(fixity_take):
        fixity_take = None
    return _convert(recording, Path(out), name, dict(options), overwrite,
                    None if fixity_take is None else Path(fixity_take))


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


class _TaskSignals(WorkerBaseSignals):
    yielded = QtCore.Signal(object)  # Progress, from the function's progress callback


class TaskWorker(FunctionWorker):
    """A function worker whose function reports progress and can be cancelled (see
    :func:`task_worker`)."""

    def __init__(self, func: Callable, *args, **kwargs):
        # WorkerBase's own __init__, for its signals class (FunctionWorker's makes the plain one).
        WorkerBase.__init__(self, SignalsClass=_TaskSignals)
        self._func, self._args, self._kwargs = func, args, kwargs
        self._cancel = threading.Event()
        self._per_mille = -1

    def quit(self) -> None:
        """Ask the function to stop (its ``cancelled()`` turns true); what it returns
        still arrives on ``returned``."""
        self._cancel.set()

    @property
    def cancel_requested(self) -> bool:
        return self._cancel.is_set()

    def _progress(self, fraction: float, what: str) -> None:
        # Called on the worker's thread; a signal per thousandth at most.
        per_mille = int(1000 * min(max(fraction, 0.0), 1.0))
        if per_mille != self._per_mille:
            self._per_mille = per_mille
            self.signals.yielded.emit(Progress(per_mille / 1000, what))

    def work(self):
        try:
            return self._func(*self._args, progress=self._progress, cancelled=self._cancel.is_set,
                              **self._kwargs)
        except (DancecapError, OSError):
            raise
        except Exception as exc:  # noqa: BLE001 - a bug must reach the user, not vanish
            raise WorkerBug(exc) from exc


def task_worker(func: Callable, *args, **kwargs) -> TaskWorker:
    """A worker (not started) calling ``func(*args, progress=..., cancelled=..., **kwargs)``
    on the thread pool: ``progress(fraction 0..1, what)`` reaches ``yielded`` as a
    Progress, ``cancelled()`` is true once ``quit()`` was called.  Bad input (a
    DancecapError, an OSError) reaches ``errored`` as it is, anything else as a
    WorkerBug."""
    return TaskWorker(func, *args, **kwargs)


def start_worker(worker: GeneratorWorker | FunctionWorker) -> None:
    """Start ``worker`` on Qt's global thread pool now.

    superqt's own ``start()`` defers to the next pass of the event loop when
    called from the UI thread, so a worker asked to quit right after could
    still begin after its owner stopped waiting; started here, it is in the
    pool at once and :func:`wait_for_workers` covers it.  As superqt's start()
    does, the worker is kept alive until its very last signal: its owner may
    let go of it on ``finished``, while the pool thread still emits after it.
    """
    WorkerBase._worker_set.add(worker)
    worker._finished.connect(WorkerBase._set_discard)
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

    def __init__(self, worker: GeneratorWorker | TaskWorker, title: str, label: str, parent=None):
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


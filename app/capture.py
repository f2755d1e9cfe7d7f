"""The capture controller: the model behind the live view and the record panel.

It owns the frame source (the demo, a replayed file or the Kinect), the
recorder, the session's takes folder and the conversion workers; views
receive it and subscribe to its signals.  Every signal is emitted on the UI
thread.

Threads: the source thread only puts frames into a :class:`LatestFrame` and
the recorder's queue, and calls a status listener that does nothing but emit
a queued signal.  The recorder writes the take on its own thread.  The UI
thread polls at :data:`POLL_INTERVAL_MS`: the frame rate, the recording's
progress, and the time rules, which live in Qt-free models
(:class:`kinect.session.Countdown` on the monotonic clock,
:class:`kinect.session.AutoRecord` on the frames' own clock).  BVH
conversion runs in :func:`app.workers.conversion_worker`, one take at a time.

Video.  When a take starts, the source's colour stream (else its depth)
and the reference webcam, if one is set (``Settings.reference_camera``), are
recorded beside it by :class:`kinect.video.VideoRecorder`, each on its own
thread, started after the take's recorder and stopped with it; a video that
cannot be written is a notice and the take goes on.  A finished video is
checksummed into the take's journal.

Nothing recorded is lost: the take file is written as frames arrive (see
:mod:`kinect.take`), a failed conversion leaves the take in place, an
unreadable source file leaves the current source (and any recording from
it) running, and a take not converted when the app closes is converted at
the next start (``Settings.pending_conversions``).
"""

from __future__ import annotations

import collections
import logging
import re
import sqlite3
import time
import weakref
from pathlib import Path

from PySide6.QtCore import QObject, QTimer, Signal
from PySide6.QtWidgets import QApplication

from app.paths import keeps_journal
from app.settings import Settings
from app.workers import (Notice, Progress, WorkerBug, conversion_worker, error_line, fill_summary,
                         start_worker, wait_for_workers)
from convert.errors import DancecapError
from convert.motion import Frame
from convert.names import existing_bvh_files
from kinect.buffers import LatestFrame
from kinect.images import COLOR, DEPTH, WEBCAM
from kinect.library import Library, record_written
from kinect.library.journal import current_user
from kinect.nite import open_device_source
from kinect.oni import OniSource
from kinect.recorder import Recorder
from kinect.recordings import open_recording
from kinect.replay import ReplaySource
from kinect.session import AutoRecord, AutoState, Countdown
from kinect.source import FrameSource, SourceState, SourceStatus
from kinect.take import TAKE_SUFFIX
from kinect.video import VideoRecorder
from kinect.webcam import WebcamSource

log = logging.getLogger(__name__)

POLL_INTERVAL_MS = 100
COUNTDOWN_POLL_MS = 20  # the beeps a dancer counts along with keep to 20 ms
FPS_WINDOW_S = 1.0
DEMO, DEVICE = "demo", "device"
ONI_SUFFIX = ".oni"
WEBCAM_OPTIONS = {"video_size": "640x480", "framerate": "30"}
_ENDED = (SourceState.FAILED, SourceState.FINISHED)
TAKE_FIELDS = ("title", "dancer", "dance", "notes")


def slugify(text: str, *, max_length: int = 40) -> str:
    """A file-name-safe lower-case slug of ``text`` ("take" if nothing is left)."""
    slug = re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")[:max_length].strip("-")
    return slug or "take"


def source_label(spec: str | None) -> str:
    """What a source spec is called in the app: the Source box and the status bar."""
    if spec is None:
        return "none"
    if spec == DEMO:
        return "Demo (salsa duet)"
    if spec == DEVICE:
        return "Kinect sensor"
    return Path(spec).name


def bvh_files_of(take: Path) -> list[Path]:
    """The BVH files converted from ``take`` (none for a file that is not a take)."""
    take = Path(take)
    return existing_bvh_files(take.parent, take.stem) if take.suffix == TAKE_SUFFIX else []


class CaptureController(QObject):
    """Source, recording and conversion for the app; see the module docstring.

    ``output_dir`` (from ``--output``) is the session's takes folder instead
    of ``settings.output_dir``, until the user chooses another one
    (:meth:`set_takes_dir`).  Call :meth:`shutdown` before the window closes.

    Signals: ``status_changed(SourceStatus)``, ``source_changed(FrameSource)``
    (:attr:`source_spec` names what plays), ``recording_changed(bool)``,
    ``countdown_tick(seconds_left)`` (0 when recording starts),
    ``countdown_cancelled()``, ``recording_progress(elapsed_s, frames)``
    (10 Hz while recording: the one source of both figures),
    ``auto_state_changed(AutoState)``, ``take_saved(Path)``,
    ``conversion_started(take Path)``, ``conversion_progress(fraction, what)``,
    ``conversion_finished(take Path, [BVH Paths])``,
    ``conversion_cancelled(take Path)``, ``conversion_failed(take Path, message)``,
    ``takes_dir_changed(Path)``, ``reference_changed(source or None)`` (the
    reference webcam opened or closed), ``error(message)`` (one line naming the file
    and the place, for a dialog) and ``notice(message)`` (a non-fatal
    finding: a recovered take, a filled gap, a folder created).
    """

    status_changed = Signal(object)
    source_changed = Signal(object)
    recording_changed = Signal(bool)
    countdown_tick = Signal(int)
    countdown_cancelled = Signal()
    recording_progress = Signal(float, int)
    auto_state_changed = Signal(object)
    take_saved = Signal(object)
    conversion_started = Signal(object)
    conversion_progress = Signal(float, str)
    conversion_finished = Signal(object, list)
    conversion_cancelled = Signal(object)
    conversion_failed = Signal(object, str)
    takes_dir_changed = Signal(object)
    reference_changed = Signal(object)
    error = Signal(str)
    notice = Signal(str)

    # Emitted on the source thread, delivered queued on the UI thread.
    _status_arrived = Signal(object, object)

    def __init__(self, settings: Settings, *, output_dir: Path | None = None, parent=None,
                 clock=time.monotonic, open_webcam=WebcamSource):
        super().__init__(parent)
        self.settings = settings
        self._clock = clock
        # How the reference camera is opened: WebcamSource(device, skeleton_source=..., ...);
        # a test passes one that opens FFmpeg's test pattern instead.
        self._open_webcam = open_webcam
        self._takes_dir = Path(output_dir) if output_dir is not None else settings.output_dir
        self._source: FrameSource | None = None
        self._source_spec: str | None = None
        self._listener = None
        self._reference = None
        self._latest = LatestFrame()
        self._recorder: Recorder | None = None
        self._last_recorder: Recorder | None = None
        self._videos: list[VideoRecorder] = []
        self._last_videos: list[VideoRecorder] = []
        self._video_failures_said: set[str] = set()
        self._take_path: Path | None = None
        self._take_info = {key: "" for key in TAKE_FIELDS}
        self._body_names: list[str] = []
        self._pending_info: dict | None = None
        self._countdown = Countdown(clock)
        self._auto = AutoRecord()
        self._auto_state = AutoState.OFF
        self._worker = None
        self._worker_take: Path | None = None
        self._worker_outcome: tuple | None = None
        self._queued_takes: collections.deque[Path] = collections.deque()
        self._last_polled_serial = 0
        self._serials: collections.deque[tuple[float, int]] = collections.deque()
        self._measured_fps = 0.0
        self._shut_down = False

        self._status_arrived.connect(self._on_status)
        settings.changed.connect(self._setting_changed)
        self._load_auto_settings()
        self._countdown_timer = QTimer(self)
        self._countdown_timer.setInterval(COUNTDOWN_POLL_MS)
        self._countdown_timer.timeout.connect(self._count_down)
        self._poll_timer = QTimer(self)
        self._poll_timer.setInterval(POLL_INTERVAL_MS)
        self._poll_timer.timeout.connect(self._poll)
        self._poll_timer.start()

    # -- the takes folder ---------------------------------------------------------------

    @property
    def takes_dir(self) -> Path:
        """The session's takes folder: ``--output``, else the one in the settings.

        New takes, their BVH files, the takes list and every file dialog's
        starting folder use it.
        """
        return self._takes_dir

    @property
    def output_dir(self) -> Path:
        """The same as :attr:`takes_dir` (the name ``--output`` gives it)."""
        return self._takes_dir

    def ensure_takes_dir(self) -> bool:
        """Create the takes folder (with its parents) if it is missing; True if it was
        created (a notice says so), False if it existed; an error if it cannot be."""
        folder = self._takes_dir
        if folder.is_dir():
            return False
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            self.error.emit(error_line(exc, folder) + " (cannot create the takes folder)")
            return False
        self.notice.emit(f"Created the takes folder {folder}")
        return True

    def set_takes_dir(self, folder: str | Path) -> None:
        """Use ``folder`` for takes from now on (created if missing) and keep it in the
        settings; the ``--output`` of this session no longer applies."""
        folder = Path(folder).expanduser()
        if folder == self._takes_dir and folder.is_dir():
            return
        self._takes_dir = folder
        self.settings.output_dir = str(folder)
        self.ensure_takes_dir()
        self.takes_dir_changed.emit(folder)

    def _setting_changed(self, name: str) -> None:
        if name in ("auto_start", "auto_stop_s"):
            self._load_auto_settings()
        elif name == "reference_camera" and self._source is not None and not self._shut_down:
            if self.is_recording:
                self.notice.emit("The reference camera changes after this take")
            self._open_reference()

    def _load_auto_settings(self) -> None:
        self._auto.start_enabled = self.settings.auto_start
        self._auto.stop_after_s = self.settings.auto_stop_s
        self._update_auto_state()

    # -- the source -------------------------------------------------------------------------

    @property
    def source(self) -> FrameSource | None:
        """The current source (None before the first open_source; stopped after shutdown)."""
        return self._source

    @property
    def source_spec(self) -> str | None:
        """What plays: "demo", "device" or a file's path (None before the first source)."""
        return self._source_spec

    @property
    def source_label(self) -> str:
        return source_label(self._source_spec)

    def open_source(self, spec) -> None:
        """Replace the source with ``spec``: "demo", "device" or a recording's path.

        "demo" replays the bundled salsa take and a file replays in a loop, at
        the recorded speed; an OpenNI2 recording (``.oni``) plays its depth
        (and colour) images through libOpenNI2.  "device" opens the Kinect through OpenNI2 and
        NiTE2; when it is missing, or a runtime is, the error says what to do
        and the demo replays instead.  A file that cannot be read, or a
        change of source while recording, emits ``error`` and keeps the
        current source (and the recording) running.  ``source_changed`` is
        emitted when, and only when, the source changed.
        """
        if self._shut_down:
            return
        spec = str(spec)
        if self.is_recording or self.is_counting_down:
            self.error.emit(f"{source_label(spec)}: stop the recording before switching to "
                            f"another source")
            return
        source = None
        if spec == DEVICE:
            try:
                source = open_device_source()
            except DancecapError as exc:
                self.error.emit(f"{exc}; replaying the demo instead")
                spec = DEMO
        if spec == DEMO and self._source_spec == DEMO and self._source is not None:
            return
        if source is None:
            if spec == DEMO:
                from resources import DEMO_TAKE
                path = DEMO_TAKE
            else:
                path = Path(spec)
            notices: list[str] = []
            try:
                if path.suffix.lower() == ONI_SUFFIX:
                    source = OniSource(path, speed=1.0, loop=True)
                else:
                    motion = open_recording(path, strict=False, report=notices.append)
                    source = ReplaySource(motion, speed=1.0, loop=True, name=f"replay {path.name}")
            except (DancecapError, OSError) as exc:
                self.error.emit(error_line(exc, path))
                return
            for text in notices:
                self.notice.emit(text)
        self._install_source(source, spec)
        self.settings.last_source = spec

    def play_source(self, source: FrameSource, *, label: str) -> None:
        """Replace the source with ``source``, made elsewhere (a test's or a benchmark's
        sensor), called ``label``; it is not remembered for the next start."""
        if self._shut_down:
            return
        if self.is_recording or self.is_counting_down:
            self.error.emit(f"{label}: stop the recording before switching to another source")
            return
        self._install_source(source, label)

    def _install_source(self, source: FrameSource, spec: str) -> None:
        self._stop_source()
        self._source, self._source_spec = source, spec
        self._listener = _status_listener(self, source)
        # A new holder: the last frame of the old source (another joint set, perhaps) is
        # never shown as the new one's.
        self._latest = LatestFrame()
        self._last_polled_serial = 0
        source.add_consumer(self._latest)
        source.add_status_listener(self._listener)
        self._serials.clear()
        self._measured_fps = 0.0
        self._auto.reset()
        self._update_auto_state()
        source.start()
        self._open_reference()
        self.source_changed.emit(source)

    @property
    def reference_source(self) -> WebcamSource | None:
        """The reference webcam's image source (None when none is set or it would not open)."""
        return self._reference

    def _open_reference(self) -> None:
        """(Re)open the reference webcam of the settings on the current source's clock;
        one that will not open is an error, and the session goes on without it."""
        self._close_reference()
        device = self.settings.reference_camera
        if device and self._source is not None:
            webcam = self._open_webcam(device, skeleton_source=self._source, options=WEBCAM_OPTIONS)
            try:
                webcam.start()
            except DancecapError as exc:
                self.error.emit(f"Reference camera: {exc}")
            else:
                self._reference = webcam
        self.reference_changed.emit(self._reference)

    def _close_reference(self) -> None:
        webcam, self._reference = self._reference, None
        if webcam is not None and not webcam.stop():
            log.warning("the reference camera %s did not stop", webcam.device)

    def latest(self) -> tuple[Frame, int] | None:
        """``(frame, serial)`` of the newest frame (see :class:`LatestFrame`), or None."""
        return self._latest.get()

    @property
    def measured_fps(self) -> float:
        """Frames per second that arrived over the last second of wall time."""
        return self._measured_fps

    @property
    def frames_dropped(self) -> int:
        """Frames a consumer (the recorder's queue) had to drop in this run of the source."""
        return 0 if self._source is None else self._source.status.frames_dropped

    @property
    def dancers_tracked(self) -> int:
        """Dancers in the newest frame."""
        latest = self._latest.get()
        return 0 if latest is None else len(latest[0].tracked_bodies)

    # -- recording ---------------------------------------------------------------------------

    @property
    def take_info(self) -> dict:
        """Title, dancer, dance and notes for the next take (the record panel keeps them)."""
        return dict(self._take_info)

    def set_take_info(self, **info: str) -> None:
        """Set some of ``title``, ``dancer``, ``dance`` and ``notes`` for the next take."""
        unknown = set(info) - set(self._take_info)
        if unknown:
            raise TypeError(f"unknown take fields: {', '.join(sorted(unknown))}")
        self._take_info.update({k: str(v).strip() for k, v in info.items()})

    @property
    def body_names(self) -> list[str]:
        """The names given to the body slots for the next take ("" for unnamed)."""
        return list(self._body_names)

    def set_body_name(self, slot: int, name: str) -> None:
        """Name body slot ``slot`` (0-based) for the next take."""
        if slot < 0:
            raise ValueError(f"a body slot is 0 or more, got {slot}")
        names = self._body_names + [""] * (slot + 1 - len(self._body_names))
        names[slot] = str(name).strip()
        while names and not names[-1]:
            names.pop()
        self._body_names = names

    @property
    def is_recording(self) -> bool:
        return self._recorder is not None

    @property
    def is_counting_down(self) -> bool:
        return self._countdown.running

    @property
    def countdown_left(self) -> int | None:
        """The seconds the countdown shows now (None when not counting down)."""
        return self._countdown.seconds_left

    @property
    def auto_state(self) -> AutoState:
        """What auto-start is doing (OFF while recording or counting down)."""
        return self._auto_state

    @property
    def is_converting(self) -> bool:
        """Whether a conversion is under way or waiting (False once its result is out)."""
        return self._worker_take is not None or bool(self._queued_takes)

    @property
    def converting_take(self) -> Path | None:
        """The take being converted now."""
        return self._worker_take

    @property
    def queued_takes(self) -> list[Path]:
        """Takes waiting for their conversion (not the one under way)."""
        return list(self._queued_takes)

    @property
    def recording_elapsed_s(self) -> float:
        """Recorded time of the take being recorded (of the last one when stopped), on the
        frames' clock and counted as a take's duration is (first frame to the end of
        the last): the figure every view shows."""
        recorder = self._recorder or self._last_recorder
        if recorder is None or not recorder.frames_written:
            return 0.0
        return recorder.recorded_s + 1.0 / recorder.source.fps_nominal

    @property
    def recording_frames(self) -> int:
        """Frames written to the take so far (of the last take when stopped)."""
        recorder = self._recorder or self._last_recorder
        return 0 if recorder is None else recorder.frames_written

    @property
    def video_counts(self) -> list[tuple[str, int, int]]:
        """(kind, frames written, images dropped) of each video of the take being recorded
        (of the last take when stopped)."""
        videos = self._videos if self._recorder is not None else self._last_videos
        return [(v.kind, v.frames_written, v.dropped) for v in videos]

    @property
    def take_path(self) -> Path | None:
        """The take being recorded, else the last one recorded."""
        return self._take_path

    def start_recording(self, *, title: str = "", dancer: str = "", dance: str = "") -> None:
        """Run the countdown, then record the current source into a new take.

        Empty fields take their value from :attr:`take_info`.  Does nothing
        while counting down or recording.
        """
        if self._shut_down or self.is_recording or self.is_counting_down:
            return
        if self._source is None:
            self.error.emit("no source to record: open the demo, a file or a sensor first")
            return
        given = {"title": title, "dancer": dancer, "dance": dance, "notes": ""}
        self._pending_info = {k: v.strip() or self._take_info[k] for k, v in given.items()}
        self._countdown.start(self.settings.countdown_s)
        self._update_auto_state()
        self._count_down()
        if self._countdown.running:
            self._countdown_timer.start()

    def stop_recording(self) -> None:
        """Stop the recording (or cancel the countdown); the take is then converted.

        The recorder writes what is still queued before this returns; the
        take's BVH files are made beside it by a background worker.
        """
        if self.is_counting_down:
            self._cancel_countdown()
            return
        path = self._finish_recording()
        if path is not None:
            self.convert_take(path)

    def toggle_recording(self) -> None:
        """What Ctrl+R and the record button do."""
        if self.is_recording or self.is_counting_down:
            self.stop_recording()
        else:
            self.start_recording()

    # -- conversion ---------------------------------------------------------------------------

    def convert_take(self, path: Path) -> None:
        """Convert a take to BVH files beside it, after any conversion under way
        (a take already waiting or being converted is not queued twice)."""
        path = Path(path)
        if self._shut_down or path == self._worker_take or path in self._queued_takes:
            return
        self._queued_takes.append(path)
        self._save_pending()
        if self._worker is None:
            self._start_next_conversion()

    def cancel_conversion(self) -> None:
        """Cancel the conversion under way and those waiting; the takes stay (unconverted)."""
        while self._queued_takes:
            self.conversion_cancelled.emit(self._queued_takes.popleft())
        if self._worker is not None:
            self._worker.quit()
        self._save_pending()

    def resume_pending_conversions(self) -> list[Path]:
        """Queue the takes a previous session left unconverted (those that still exist
        without BVH files); returns them."""
        pending = [Path(p) for p in self.settings.pending_conversions]
        resumed = [p for p in pending if p.is_file() and not bvh_files_of(p)]
        for path in resumed:
            self.convert_take(path)
        if not resumed:
            self.settings.pending_conversions = []
        else:
            self.notice.emit(f"Converting {len(resumed)} take(s) left unconverted by the last "
                             f"session: {', '.join(p.name for p in resumed)}")
        return resumed

    # -- shutting down ---------------------------------------------------------------------------

    def shutdown(self) -> None:
        """Stop the countdown, the recording (the take is kept), the conversions
        (those not finished are converted at the next start) and the source, and
        wait for their threads; safe to call twice."""
        if self._shut_down:
            return
        self._poll_timer.stop()
        self._cancel_countdown()
        path = self._finish_recording()
        if path is not None:
            self._queued_takes.append(path)
        unfinished = ([self._worker_take] if self._worker_take is not None else []) + list(
            self._queued_takes)
        self.settings.pending_conversions = [str(p) for p in unfinished]
        self._shut_down = True
        self._queued_takes.clear()
        worker = self._worker
        if worker is not None:
            worker.quit()
            wait_for_workers()
            self._worker = self._worker_take = None
        self._stop_source()

    # -- internals: the source ------------------------------------------------------------------

    def _stop_source(self) -> None:
        self._close_reference()
        source = self._source
        if source is None or self._listener is None:
            return
        source.remove_status_listener(self._listener)
        source.remove_consumer(self._latest)
        if not source.stop(timeout=2.0):
            log.warning("%s did not stop", source)
        # The stopped source stays as .source (views may still read its joint
        # set) until open_source replaces it.
        self._listener = None

    def _on_status(self, source: FrameSource, status: SourceStatus) -> None:
        if source is not self._source:
            return  # from a source already replaced
        self.status_changed.emit(status)
        if status.state is SourceState.FAILED:
            self.error.emit(f"{self.source_label}: the source failed: {status.reason}")
        if status.state in _ENDED and self.is_recording:
            self.stop_recording()

    def _poll(self) -> None:
        """10 Hz on the UI thread: the frame rate, the recording, auto-start and auto-stop."""
        if self._recorder is not None and self._recorder.finished.is_set():
            # The recorder ended by itself: a write failed (a full disk, say).
            self.stop_recording()
        if self._recorder is not None:
            self._say_video_failures(self._videos)
            self.recording_progress.emit(self.recording_elapsed_s, self.recording_frames)
        now = self._clock()
        serial = self._latest.serial
        self._serials.append((now, serial))
        while self._serials[0][0] < now - FPS_WINDOW_S:
            self._serials.popleft()
        t0, s0 = self._serials[0]
        self._measured_fps = (serial - s0) / (now - t0) if now > t0 else 0.0
        if serial == self._last_polled_serial:
            return
        self._last_polled_serial = serial
        latest = self._latest.get()
        if latest is None:
            return
        frame = latest[0]
        busy = self.is_recording or self.is_counting_down
        decision = self._auto.observe(frame.time_s, frame.tracked_bodies.size > 0, recording=busy)
        self._update_auto_state()
        if decision == "start":
            self.start_recording()
        elif decision == "stop" and self.is_recording:
            self.stop_recording()

    def _update_auto_state(self) -> None:
        busy = self.is_recording or self.is_counting_down
        state = AutoState.OFF if busy else self._auto.state
        if state is not self._auto_state:
            self._auto_state = state
            self.auto_state_changed.emit(state)

    # -- internals: recording ---------------------------------------------------------------------

    def _count_down(self) -> None:
        for left in self._countdown.poll():
            if self.settings.beep:
                QApplication.beep()
            self.countdown_tick.emit(left)
            if left == 0:
                self._countdown_timer.stop()
                self._begin_recording()

    def _cancel_countdown(self) -> None:
        if not self.is_counting_down:
            return
        self._countdown.cancel()
        self._countdown_timer.stop()
        self._pending_info = None
        self._update_auto_state()
        self.countdown_cancelled.emit()

    def _begin_recording(self) -> None:
        info, self._pending_info = self._pending_info or {}, None
        if self._source is None or not self._source.running:
            self.error.emit(f"{self.source_label}: the source is not running, nothing to record")
            self._update_auto_state()
            return
        folder = self._takes_dir
        self.ensure_takes_dir()
        meta = {k: v for k, v in info.items() if v}
        meta.setdefault("recorded_by", current_user())
        number = self._next_take_number(folder, meta["title"]) if meta.get("title") else None
        if number is not None:
            meta["take_number"] = number
        if self._body_names:
            meta["body_names"] = list(self._body_names)
            meta.setdefault("dancer", ", ".join(n for n in self._body_names if n))
        try:
            path = self._new_take_path(folder, info)
            recorder = Recorder(self._source, path, meta=meta)
            recorder.start()
        except (DancecapError, OSError) as exc:
            self.error.emit(error_line(exc, folder))
            self._update_auto_state()
            return
        self._recorder = self._last_recorder = recorder
        self._take_path = path
        self._videos = self._last_videos = self._start_videos(path)
        self._auto.recording_started()
        self._update_auto_state()
        self.recording_changed.emit(True)
        self.recording_progress.emit(0.0, 0)

    def _start_videos(self, take: Path) -> list[VideoRecorder]:
        """Videos beside ``take``: the source's colour (else depth) stream and the
        reference webcam; one that cannot start is a notice (the take goes on)."""
        kinds = self._source.image_kinds
        wanted = [(self._source, kind) for kind in (COLOR, DEPTH) if kind in kinds][:1]
        if self._reference is not None:
            wanted.append((self._reference, WEBCAM))
        videos = []
        for source, kind in wanted:
            try:
                video = VideoRecorder(source, take, kind)
                video.start()
            except Exception as exc:  # a video must never cost the take
                log.exception("the %s video of %s did not start", kind, take.name)
                self.notice.emit(f"{take.name}: the {kind} video did not start ({exc}); "
                                 f"the take records without it")
                continue
            videos.append(video)
        self._video_failures_said = set()
        self._say_video_failures(videos)
        return videos

    def _say_video_failures(self, videos: list[VideoRecorder]) -> None:
        """A notice, once, for each video that ended by itself (a full disk, a bad frame)."""
        for video in videos:
            if video.error is not None and video.path.name not in self._video_failures_said:
                self._video_failures_said.add(video.path.name)
                self.notice.emit(f"{video.error}; the take goes on without this video")

    def _finish_videos(self, take: Path) -> None:
        """Stop the take's videos, say what went wrong, checksum each one written into
        the take's journal."""
        videos, self._videos = self._videos, []
        for video in videos:
            video.stop()
        self._say_video_failures(videos)
        for video in videos:
            for warning in video.warnings:
                self.notice.emit(warning)
            if not video.finished.is_set():
                self.notice.emit(f"{video.path.name}: still being written (the disk is slow); "
                                 f"it is not checksummed into the take's journal")
                continue
            if video.frames_written and video.path.is_file() and keeps_journal(take):
                try:
                    record_written(take, video.path, "video")
                except (DancecapError, OSError) as exc:
                    self.notice.emit(f"{error_line(exc, video.path)} (its checksum is not in "
                                     f"the take's journal)")

    def _next_take_number(self, folder: Path, title: str) -> int | None:
        """"take 4" after the folder's "take 3" of ``title``, from its catalogue as it is
        (the library pane keeps it current; a take it has not seen yet is numbered
        by the catalogue later, in its journal)."""
        try:
            with Library(folder, refresh=False) as library:
                return library.next_take_number(title)
        except (DancecapError, OSError, sqlite3.Error) as exc:
            self.notice.emit(f"{folder}: the take is recorded without a take number ({exc})")
            return None

    @staticmethod
    def _new_take_path(folder: Path, info: dict) -> Path:
        stem = f"{time.strftime('%Y%m%d-%H%M%S')}_{slugify(info.get('title') or info.get('dance') or '')}"
        path, n = folder / f"{stem}{TAKE_SUFFIX}", 1
        while path.exists():
            n += 1
            path = folder / f"{stem}-{n}{TAKE_SUFFIX}"
        return path

    def _finish_recording(self) -> Path | None:
        """Stop the recorder; the take's path if it holds frames and can be converted."""
        recorder = self._recorder
        if recorder is None:
            return None
        recorder.stop()
        self._finish_videos(recorder.path)
        self._recorder = None
        self._update_auto_state()
        self.recording_changed.emit(False)
        self.recording_progress.emit(self.recording_elapsed_s, self.recording_frames)
        if recorder.frames_written:
            self.take_saved.emit(recorder.path)
        for warning in recorder.warnings:
            self.notice.emit(warning)
        if recorder.error is not None:
            # The frames written so far are in the take; a full disk would fail the BVH too.
            self.error.emit(error_line(recorder.error, recorder.path))
            return None
        if not recorder.finished.is_set():
            # A disk that stalls for longer than stop() waits: converting now would read
            # half a take.  The writer goes on; the take stays listed as not converted.
            self.error.emit(f"{recorder.path}: the disk is slow and the take is still being "
                            f"written; convert it from the takes list once it is done")
            return None
        if recorder.dropped:
            self.error.emit(f"{recorder.path}: {recorder.dropped} frames were dropped: "
                            f"the disk was too slow")
        if not recorder.frames_written:
            self.error.emit(f"{recorder.path.name}: no frames arrived, so no take was written")
            return None
        return recorder.path

    # -- internals: conversion ---------------------------------------------------------------------

    def _save_pending(self) -> None:
        """Keep the unfinished conversions in the settings, in case the app dies."""
        unfinished = ([self._worker_take] if self._worker_take is not None else []) + list(
            self._queued_takes)
        self.settings.pending_conversions = [str(p) for p in unfinished]

    def _start_next_conversion(self) -> None:
        if not self._queued_takes or self._shut_down:
            return
        take = self._queued_takes.popleft()
        worker = conversion_worker(take, take.parent, name=take.stem,
                                   options=self.settings.conversion_options())
        # Bound methods of this QObject: Qt queues the worker's signals to the UI thread.
        worker.yielded.connect(self._conversion_yielded)
        worker.returned.connect(self._conversion_returned)
        worker.errored.connect(self._conversion_errored)
        worker.aborted.connect(self._conversion_aborted)
        worker.finished.connect(self._conversion_over)
        self._worker, self._worker_take, self._worker_outcome = worker, take, None
        self.conversion_started.emit(take)
        start_worker(worker)

    def _conversion_yielded(self, item) -> None:
        if isinstance(item, Progress):
            self.conversion_progress.emit(item.fraction, item.what)
        elif isinstance(item, Notice):
            self.notice.emit(item.text)

    def _conversion_returned(self, results: list) -> None:
        self._worker_outcome = ("ok", results)

    def _conversion_errored(self, exc: Exception) -> None:
        if isinstance(exc, WorkerBug):
            log.error("conversion failed: %s", exc.traceback)
        self._worker_outcome = ("failed", error_line(exc, self._worker_take))

    def _conversion_aborted(self) -> None:
        self._worker_outcome = ("cancelled",)

    def _conversion_over(self) -> None:
        """The worker's last signal: announce its outcome, then start the next one.

        The take is let go of before the signal goes out, so a view sees
        is_converting False with the last result.
        """
        take, outcome = self._worker_take, self._worker_outcome or ("cancelled",)
        self._worker = self._worker_take = self._worker_outcome = None
        if self._shut_down or take is None:
            return
        self._save_pending()
        if outcome[0] == "ok":
            results = outcome[1]
            self.conversion_finished.emit(take, [r.path for r in results])
            filled = fill_summary(results)
            if filled:
                self.notice.emit(f"{take.name}: {filled}")
        elif outcome[0] == "failed":
            self.conversion_failed.emit(take, outcome[1])
            self.error.emit(outcome[1])
        else:
            self.conversion_cancelled.emit(take)
        self._start_next_conversion()


def _status_listener(controller: CaptureController, source: FrameSource):
    """A listener for ``source``'s thread that only emits the controller's queued signal.

    It holds a weak reference, so a source outliving the controller does not
    keep it alive (after napari's StatusChecker).
    """
    ref = weakref.ref(controller)

    def listener(status: SourceStatus) -> None:
        c = ref()
        if c is None:
            return
        try:
            c._status_arrived.emit(source, status)
        except RuntimeError:
            pass  # the controller's C++ object is gone: the app is closing
    return listener

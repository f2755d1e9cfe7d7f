"""Batch export of takes: BVH, CSV, C3D and the take itself, on worker processes, resumable.

:func:`plan_export` says what an export would write and, for every file,
whether it is new, already done or in the way; :func:`run_export` writes
it.  The formats are in :mod:`kinect.library.formats`; BVH is
:func:`convert.pipeline.convert_to_bvh_files` with the conversion settings
given.

Names: each take's files are named after its title and take number
(``Jota take 3.csv``, ``Jota take 3_dancer1.bvh``, ``Jota take 3.ktake``),
made safe for every system by :func:`convert.names.safe_name`, or after
the take's file name when it has no title; two takes that would share a
name (case aside: macOS and Windows ignore it) get ``-2``, ``-3``, ...

The export folder keeps two files of its own:

- ``SHA256SUMS``: the checksum of every file written, in ``sha256sum``
  format, so ``sha256sum -c SHA256SUMS`` checks the folder without dancecap;
- ``dancecap-export.json``: which take and which settings made each file.

A file that exists is *done* when both say it is this take's, made with
these settings, and its checksum still matches; any other existing file
is a *conflict*, and :func:`run_export` refuses to start (nothing
written) unless ``force``.  A rerun after a cancel, a crash or a failure
therefore writes only what is missing.  Both files are rewritten whole
(atomically) as each job finishes, by the calling process only.

Work runs in worker processes (spawned, never forked: the app has
threads), one job per take and format; progress and the two files above
are handled in the caller's process, which also records each file's
checksum in its take's journal (:func:`kinect.library.record_written`) so
the library's fixity covers exports.
"""

from __future__ import annotations

import inspect
import json
import multiprocessing
import os
import re
import signal
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field, replace
from pathlib import Path, PurePosixPath
from typing import Callable, Iterable

from convert.errors import DancecapError, OutputExists
from convert.fileio import atomic_write
from convert.names import bvh_paths, safe_name
from convert.pipeline import Cancelled, check_options, convert_to_bvh_files
from convert.timing import dancers
from kinect.errors import KinectError
from kinect.library import formats
from kinect.library import journal as journals
from kinect.library.catalogue import record_written, take_metadata
from kinect.library.fixity import sha256_file
from kinect.take import TAKE_SUFFIX, open_take
from kinect.video import video_paths

FORMATS = ("bvh", "csv", "c3d", "raw")
MANIFEST_NAME = "SHA256SUMS"
INDEX_NAME = "dancecap-export.json"
NEW, DONE, CONFLICT = "new", "done", "conflict"

_BVH_KEYS = ("method", "profile", "units", "fps", "rotation_order")
# The conversion's own defaults (what `dancecap convert` uses unless told), read
# from the function so that they are written in one place.
BVH_DEFAULTS = {k: inspect.signature(convert_to_bvh_files).parameters[k].default for k in _BVH_KEYS}
# A format's files made by an older writer are not "done": bump when output changes.
_FORMAT_VERSIONS = {"bvh": 1, "csv": 1, "c3d": 1, "raw": 1}
# Longest jobs first, so that two workers finish close together.
_COST_ORDER = {"bvh": 0, "c3d": 1, "csv": 2, "raw": 3}
_MAX_INDEX_BYTES = 64 * 2**20
_MANIFEST_LINE = re.compile(r"^([0-9a-fA-F]{64}) [ *](.+)$")

Progress = Callable[[int, int, str], None]


def dancecap_version() -> str:
    """This dancecap's version, as installed."""
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version("dancecap")
    except PackageNotFoundError:
        return "unknown"


# -- the plan ---------------------------------------------------------------------------------

@dataclass
class PlannedFile:
    """One file an export would write: where, and whether it is new, done or a conflict."""

    path: Path          # absolute
    name: str           # relative to the export folder, with /: as SHA256SUMS names it
    status: str         # NEW, DONE or CONFLICT
    reason: str = ""    # why a conflict


@dataclass
class Job:
    """One take in one format: the unit of work of a worker process."""

    take: Path
    format: str
    stem: str
    files: list[PlannedFile]
    settings: dict
    recorded_sha256: str | None = None  # the take's checksum in its journal (raw)
    # raw: the files copied (the take, then its videos) and their checksums in the journal
    sources: tuple[Path, ...] = ()
    source_sha256: tuple[str | None, ...] = ()

    @property
    def status(self) -> str:
        statuses = {f.status for f in self.files}
        if CONFLICT in statuses:
            return CONFLICT
        return DONE if statuses == {DONE} else NEW


@dataclass
class ExportPlan:
    """What :func:`run_export` would do; ``failed`` are takes that cannot be exported
    and ``warnings`` what is worth knowing (a damaged journal line), one line each
    naming the file, as found while planning."""

    to: Path
    jobs: list[Job]
    failed: list[str]
    formats: tuple[str, ...]
    clean: bool
    bvh_options: dict
    warnings: list[str] = field(default_factory=list)

    @property
    def files(self) -> list[PlannedFile]:
        return [f for job in self.jobs for f in job.files]

    @property
    def conflicts(self) -> list[PlannedFile]:
        return [f for f in self.files if f.status == CONFLICT]

    def count(self, status: str) -> int:
        return sum(f.status == status for f in self.files)

    def without_conflicts(self) -> "ExportPlan":
        """This plan less every job with a file in the way ("skip those, export the rest")."""
        return replace(self, jobs=[job for job in self.jobs if job.status != CONFLICT])


@dataclass
class ExportResult:
    """What :func:`run_export` did: files written and skipped (already done), failures
    and warnings as one line each, and whether it was cancelled."""

    written: list[Path] = field(default_factory=list)
    skipped: list[Path] = field(default_factory=list)
    failed: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    cancelled: bool = False

    def summary(self) -> str:
        text = (f"{len(self.written)} written, {len(self.skipped)} skipped (already done), "
                f"{len(self.failed)} failed")
        return text + (" (cancelled: run it again to finish)" if self.cancelled else "")


def plan_export(takes: Iterable[str | os.PathLike], to: str | os.PathLike, *,
                formats: Iterable[str] = FORMATS, clean: bool = True,
                bvh_options: dict | None = None) -> ExportPlan:
    """The files exporting ``takes`` to the folder ``to`` would write (module docstring).

    ``formats`` from :data:`FORMATS`; ``clean`` and ``bvh_options``
    (method, profile, units, fps, rotation_order; :data:`BVH_DEFAULTS` for
    any not given) are the BVH conversion's.  Bad options raise at once; a
    take that cannot be read is listed in ``failed`` and the others planned.
    """
    return _plan(takes, Path(to), formats=formats, clean=clean, bvh_options=bvh_options)


def _plan(takes, to: Path, *, formats, clean: bool, bvh_options: dict | None,
          folders: str | None = None) -> ExportPlan:
    """:func:`plan_export`; with ``folders``, each take's files go in ``folders/STEM/``
    (a bag's payload) instead of straight into ``to``."""
    chosen = tuple(dict.fromkeys(formats))
    unknown = [f for f in chosen if f not in FORMATS]
    if unknown or not chosen:
        raise KinectError(f"unknown export format {', '.join(unknown) or '(none)'} "
                          f"(choose from {', '.join(FORMATS)})")
    options = {**BVH_DEFAULTS, **(bvh_options or {})}
    if set(options) - set(_BVH_KEYS):
        raise KinectError(f"unknown conversion setting {', '.join(set(options) - set(_BVH_KEYS))} "
                          f"(settings: {', '.join(_BVH_KEYS)})")
    try:
        options["fps"] = float(options["fps"])
    except (TypeError, ValueError):
        raise KinectError(f"the BVH frame rate must be a number, not {options['fps']!r}") from None
    check_options(clean=clean, **options)
    to = to.absolute()
    if to.exists() and not to.is_dir():
        raise KinectError("not a folder", path=to)
    manifest = _read_manifest(to)
    index = _read_index(to)
    plan = ExportPlan(to, [], [], chosen, clean, options)
    # Stems already given, case-folded: by this plan, and by earlier exports to other takes.
    taken: dict[str, str] = {}
    for entry in index.values():
        taken.setdefault(_fold(entry["stem"]), entry["take"])
    seen: set[Path] = set()
    for take in takes:
        take = Path(take).absolute()
        if take.resolve() in seen:
            continue
        seen.add(take.resolve())
        try:
            _plan_take(plan, take, taken, manifest, index, folders)
        except (DancecapError, OSError) as exc:
            plan.failed.append(_one_line(exc, take))
    return plan


def _plan_take(plan: ExportPlan, take: Path, taken: dict, manifest: dict, index: dict,
               folders: str | None) -> None:
    with open_take(take) as t:
        motion = t.motion
        n_dancers = len(dancers(motion))
        md, problems = take_metadata(take, motion.meta)
    plan.warnings += problems
    identity = str(take.resolve())
    stem = _stem(md, take, identity, taken)
    taken[_fold(stem)] = identity
    prefix = "" if folders is None else f"{folders}/{stem}/"
    recorded_files = journals.read(take).files
    recorded = recorded_files.get(take.name)
    videos = sorted(video_paths(take).values())
    for fmt in plan.formats:
        if fmt != "raw" and n_dancers == 0:
            plan.failed.append(f"{take}: no dancer was tracked in any frame: no {fmt.upper()} "
                               "to export")
            continue
        if fmt == "bvh":
            names = [p.name for p in bvh_paths(".", stem, n_dancers)]
            settings = {"clean": plan.clean, **plan.bvh_options}
        elif fmt == "raw":
            # The original recording: the take and the sensor's videos beside it.
            names = [stem + TAKE_SUFFIX] + [stem + v.name[len(take.name) - len(TAKE_SUFFIX):]
                                            for v in videos]
            settings = {}
        else:
            suffix = {"csv": formats.CSV_SUFFIX, "c3d": formats.C3D_SUFFIX}[fmt]
            names = [stem + suffix]
            settings = {}
        settings = {"format": fmt, "version": _FORMAT_VERSIONS[fmt], **settings}
        files = []
        for name in names:
            relative = prefix + name
            path = plan.to / relative
            status, reason = _status(path, relative, identity, settings, manifest, index)
            files.append(PlannedFile(path, relative, status, reason))
        if any(f.path.resolve() == take.resolve() for f in files):
            plan.failed.append(f"{take}: its {fmt} export would replace the take itself; "
                               "export to another folder")
            continue
        if fmt == "raw":
            sources = (take, *videos)
            sums = tuple(getattr(recorded_files.get(p.name), "sha256", None) for p in sources)
            plan.jobs.append(Job(take, fmt, stem, files, settings, sums[0], sources, sums))
        else:
            plan.jobs.append(Job(take, fmt, stem, files, settings,
                                 recorded.sha256 if recorded and recorded.kind == "take" else None))


def _stem(md: dict, take: Path, identity: str, taken: dict) -> str:
    """The take's file stem: its title and number, safe, distinct from other takes'."""
    title = md["title"]
    if title and md["take_number"]:
        title = f"{title} take {md['take_number']}"
    own = take.name[:-len(TAKE_SUFFIX)] if take.name.endswith(TAKE_SUFFIX) else take.stem
    base = safe_name(title or own, fallback=safe_name(own))
    for k in range(1, 100_000):
        stem = base if k == 1 else f"{base}-{k}"
        if taken.get(_fold(stem), identity) == identity:
            return stem
    raise KinectError(f"no free export name left for {base}", path=take)


def _fold(name: str) -> str:
    return name.casefold()


def _status(path: Path, name: str, identity: str, settings: dict, manifest: dict,
            index: dict) -> tuple[str, str]:
    if not os.path.lexists(path):
        return NEW, ""
    if not path.is_file() or path.is_symlink():
        return CONFLICT, "exists and is not a regular file"
    entry = index.get(name)
    if name not in manifest or entry is None:
        return CONFLICT, "exists and was not written by an export to this folder"
    if entry["take"] != identity:
        return CONFLICT, f"was exported from another take ({entry['take']})"
    if entry["settings"] != settings:
        return CONFLICT, "was exported with other settings"
    try:
        digest, _ = sha256_file(path)
    except KinectError:
        return CONFLICT, "cannot be read"
    if digest != manifest[name]:
        return CONFLICT, "changed since it was exported (its SHA-256 differs)"
    return DONE, ""


# -- the export folder's own files ------------------------------------------------------------

def _safe_relative(name: str) -> bool:
    p = PurePosixPath(name)
    return bool(name) and not p.is_absolute() and ".." not in p.parts and "\\" not in name


def _read_manifest(folder: Path) -> dict[str, str]:
    """``{relative name: sha256}`` from the folder's SHA256SUMS (lines it cannot use ignored:
    a file they name is then not ours, and a conflict)."""
    try:
        text = (folder / MANIFEST_NAME).read_text(encoding="utf-8", errors="replace")
    except (FileNotFoundError, NotADirectoryError):
        return {}
    except OSError as exc:
        raise KinectError(f"cannot read: {exc.strerror}", path=folder / MANIFEST_NAME) from None
    manifest = {}
    for line in text.splitlines():
        match = _MANIFEST_LINE.match(line)
        if match and _safe_relative(match.group(2)):
            manifest[match.group(2)] = match.group(1).lower()
    return manifest


def _read_index(folder: Path) -> dict[str, dict]:
    """``{relative name: {"take", "stem", "settings"}}`` from dancecap-export.json."""
    path = folder / INDEX_NAME
    try:
        with open(path, "rb") as f:
            data = json.loads(f.read(_MAX_INDEX_BYTES))
    except (FileNotFoundError, NotADirectoryError):
        return {}
    except (OSError, ValueError):
        return {}  # every file it described is then a conflict, never overwritten unasked
    files = data.get("files") if isinstance(data, dict) else None
    if not isinstance(files, dict):
        return {}
    return {name: e for name, e in files.items()
            if _safe_relative(name) and isinstance(e, dict) and isinstance(e.get("take"), str)
            and isinstance(e.get("stem"), str) and isinstance(e.get("settings"), dict)}


def _save_state(folder: Path, manifest: dict[str, str], index: dict[str, dict]) -> None:
    text = "".join(f"{manifest[name]}  {name}\n" for name in sorted(manifest))
    with atomic_write(folder / MANIFEST_NAME, overwrite=True) as f:
        f.write(text.encode("utf-8"))
    data = {"format": "dancecap-export", "version": 1, "dancecap": dancecap_version(),
            "files": {name: index[name] for name in sorted(index)}}
    with atomic_write(folder / INDEX_NAME, overwrite=True) as f:
        f.write(json.dumps(data, ensure_ascii=False, indent=1).encode("utf-8"))


# -- running ----------------------------------------------------------------------------------

@dataclass(frozen=True)
class _Task:
    """What a worker process needs for a job (plain, picklable)."""

    take: str
    format: str
    stem: str
    folder: str
    paths: tuple[str, ...]
    overwrite: bool
    clean: bool
    bvh_options: dict
    recorded_sha256: str | None
    software: str
    sources: tuple[str, ...] = ()
    source_sha256: tuple[str | None, ...] = ()


@dataclass
class _Outcome:
    """What a worker did: ``written`` (path, sha256, size), warnings, an error line."""

    written: list[tuple[str, str, int]] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    error: str | None = None
    cancelled: bool = False


_cancel_event = None


def _init_worker(event) -> None:
    global _cancel_event
    _cancel_event = event
    # Ctrl+C reaches the whole process group: the caller decides, and tells by the event.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _cancelled() -> bool:
    return _cancel_event is not None and _cancel_event.is_set()


def _run_task(task: _Task) -> _Outcome:
    """One job, in a worker process; every error becomes one line."""
    from kinect.recordings import open_recording

    outcome = _Outcome()
    steps = _Steps()
    try:
        if _cancelled():
            raise Cancelled()
        if task.format == "raw":
            for source, path, recorded in zip(task.sources, task.paths, task.source_sha256):
                w = formats.copy_raw(source, path, overwrite=task.overwrite,
                                     recorded_sha256=recorded, report=outcome.warnings.append)
                outcome.written.append((str(w.path), w.sha256, w.size))
            return outcome
        motion = open_recording(task.take, fmt="ktake", report=outcome.warnings.append)
        if task.format == "csv":
            w = formats.write_csv(motion, task.paths[0], overwrite=task.overwrite,
                                  cancelled=_cancelled, report=outcome.warnings.append)
            outcome.written.append((str(w.path), w.sha256, w.size))
        elif task.format == "c3d":
            w = formats.write_c3d(motion, task.paths[0], overwrite=task.overwrite,
                                  report=outcome.warnings.append, software=task.software)
            outcome.written.append((str(w.path), w.sha256, w.size))
        else:
            results = convert_to_bvh_files(motion, task.folder, name=task.stem, clean=task.clean,
                                           overwrite=task.overwrite, progress=steps,
                                           cancel=_cancel_event, **task.bvh_options)
            if [str(r.path) for r in results] != list(task.paths):
                raise KinectError("the conversion wrote other files than planned: "
                                  + ", ".join(r.path.name for r in results), path=task.take)
            for r in results:
                digest, size = sha256_file(r.path)
                outcome.written.append((str(r.path), digest, size))
    except Cancelled:
        outcome.cancelled = True
        _keep_whole_bvh(task, steps, outcome)
    except (DancecapError, OSError) as exc:
        outcome.error = f"{task.format}: {_one_line(exc, task.take)}"
        _keep_whole_bvh(task, steps, outcome)
    return outcome


class _Steps:
    """A conversion's progress steps, to tell which BVH files it finished: it says
    "writing X" before it writes X, so X is whole once the next step comes."""

    def __init__(self):
        self.finished: set[str] = set()
        self._writing: str | None = None

    def __call__(self, fraction: float, what: str) -> None:
        if self._writing is not None:
            self.finished.add(self._writing)
        self._writing = what[len("writing "):] if what.startswith("writing ") else None


def _keep_whole_bvh(task: _Task, steps: _Steps, outcome: _Outcome) -> None:
    """The BVH files written whole before a conversion stopped: they stay, and are
    recorded (a rerun finds them done)."""
    if task.format != "bvh" or outcome.written:
        return
    for path in task.paths:
        if Path(path).name in steps.finished:
            digest, size = sha256_file(path)
            outcome.written.append((path, digest, size))


def _one_line(exc: BaseException, path) -> str:
    text = str(exc)
    if isinstance(exc, OSError) and not isinstance(exc, DancecapError):
        text = f"{exc.filename or path}: {exc.strerror or exc}"
    elif isinstance(exc, DancecapError) and exc.path is None:
        text = f"{path}: {text}"
    return " ".join(text.split())


def run_export(plan: ExportPlan, *, force: bool = False, workers: int | None = None,
               progress: Progress | None = None, cancelled: Callable[[], bool] | None = None
               ) -> ExportResult:
    """Write what ``plan`` says is not done yet; see the module docstring.

    A conflict without ``force`` raises OutputExists naming the first file
    in the way (and how many more), before anything is written; with
    ``force`` conflicting files are replaced.  ``workers`` processes
    (default: one per core) run one job each at a time;
    ``progress(done_jobs, total_jobs, message)`` is called in this process
    as each job ends.  When ``cancelled()`` turns true no job is started,
    the running ones stop at their next step, and every file already
    written whole stays and is recorded: a rerun skips it.  A job that
    fails is one line in ``failed``; the others go on.
    """
    return _run(plan, force=force, workers=workers, progress=progress, cancelled=cancelled,
                record=True)


def refuse_conflicts(plan: ExportPlan) -> None:
    """OutputExists naming the first file in the way, if any (nothing is written)."""
    conflicts = plan.conflicts
    if conflicts:
        more = f" ({len(conflicts) - 1} more files are in the way)" if len(conflicts) > 1 else ""
        raise OutputExists(conflicts[0].reason + more, path=conflicts[0].path)


def _run(plan: ExportPlan, *, force: bool, workers: int | None, progress: Progress | None,
         cancelled: Callable[[], bool] | None, record: bool) -> ExportResult:
    if workers is not None and (not isinstance(workers, int) or workers < 1):
        raise KinectError(f"the number of workers must be a whole number from 1, not {workers!r}")
    if not force:
        refuse_conflicts(plan)
    result = ExportResult(failed=list(plan.failed), warnings=list(plan.warnings))
    todo = [job for job in plan.jobs if job.status != DONE]
    result.skipped = [f.path for job in plan.jobs if job.status == DONE for f in job.files]
    if not todo:
        return result
    plan.to.mkdir(parents=True, exist_ok=True)
    manifest = _read_manifest(plan.to)
    index = _read_index(plan.to)
    # Lines for files gone since would make `sha256sum -c` fail.
    manifest = {n: h for n, h in manifest.items() if (plan.to / n).is_file()}
    index = {n: e for n, e in index.items() if n in manifest}
    for job in todo:
        job.files[0].path.parent.mkdir(parents=True, exist_ok=True)
    todo.sort(key=lambda job: (_COST_ORDER[job.format], -_size(job.take)))
    software = f"dancecap {dancecap_version()}"
    tasks = [_Task(take=str(job.take), format=job.format, stem=job.stem,
                   folder=str(job.files[0].path.parent),
                   paths=tuple(str(f.path) for f in job.files),
                   overwrite=force or any(f.status != NEW for f in job.files), clean=plan.clean,
                   bvh_options=dict(plan.bvh_options), recorded_sha256=job.recorded_sha256,
                   software=software, sources=tuple(str(p) for p in job.sources),
                   source_sha256=job.source_sha256) for job in todo]
    n_workers = max(1, min(workers or os.cpu_count() or 1, len(tasks)))
    context = multiprocessing.get_context("spawn")
    event = context.Event()
    total = len(tasks)
    finished = 0
    by_path = {str(f.path): (job, f) for job in todo for f in job.files}

    def settle(job: Job, outcome: _Outcome) -> None:
        nonlocal finished
        finished += 1
        result.warnings += outcome.warnings
        for path, digest, size in outcome.written:
            _, planned = by_path[path]
            manifest[planned.name] = digest
            index[planned.name] = {"take": str(job.take.resolve()), "stem": job.stem,
                                   "settings": job.settings}
            result.written.append(Path(path))
        if outcome.written:
            _save_state(plan.to, manifest, index)
            if record:
                for path, _, _ in outcome.written:
                    try:
                        record_written(job.take, Path(path), job.format)
                    except KinectError as exc:
                        result.warnings.append(f"{exc} (the export is written; its checksum "
                                               "is not in the take's journal)")
        if outcome.error:
            result.failed.append(outcome.error)
        if progress is not None:
            what = (f"failed: {outcome.error}" if outcome.error else
                    "cancelled" if outcome.cancelled and not outcome.written else
                    "wrote " + ", ".join(Path(p).name for p, _, _ in outcome.written))
            progress(finished, total, what)

    if progress is not None:
        progress(0, total, f"exporting {total} files on {n_workers} worker process(es)")
    waiting = list(zip(todo, tasks))
    with ProcessPoolExecutor(max_workers=n_workers, mp_context=context,
                             initializer=_init_worker, initargs=(event,)) as pool:
        running: dict[Future, Job] = {}
        try:
            while waiting or running:
                if cancelled is not None and not event.is_set() and cancelled():
                    event.set()
                    result.cancelled = True
                    # Submitted but not started: never started, as if still waiting.
                    for future in [f for f in running if f.cancel()]:
                        waiting.append((running.pop(future), None))
                while waiting and len(running) < n_workers and not event.is_set():
                    job, task = waiting.pop(0)
                    try:
                        running[pool.submit(_run_task, task)] = job
                    except BrokenProcessPool:
                        waiting.insert(0, (job, task))
                        break
                if not running:
                    break
                done, _ = wait(running, timeout=0.1, return_when=FIRST_COMPLETED)
                for future in done:
                    job = running.pop(future)
                    try:
                        outcome = future.result()
                    except BrokenProcessPool:
                        outcome = _Outcome(error=f"{job.format}: {job.take}: the worker process "
                                                 "died (out of memory?)")
                    except Exception as exc:  # a bug in a worker: said, not lost
                        outcome = _Outcome(error=f"{job.format}: {job.take}: unexpected error "
                                                 f"{type(exc).__name__}: {exc}")
                    settle(job, outcome)
        finally:
            event.set()
    for job, _ in waiting:
        if not result.cancelled:
            result.failed.append(f"{job.format}: {job.take}: not exported: the worker "
                                 "processes died")
    if result.cancelled and progress is not None:
        progress(finished, total, f"cancelled: {len(waiting)} jobs not started")
    return result


def _size(path: Path) -> int:
    try:
        return path.stat().st_size
    except OSError:
        return 0


__all__ = ["BVH_DEFAULTS", "CONFLICT", "DONE", "FORMATS", "INDEX_NAME", "MANIFEST_NAME", "NEW",
           "ExportPlan", "ExportResult", "Job", "PlannedFile", "dancecap_version", "plan_export",
           "refuse_conflicts", "run_export"]

"""The ``dancecap`` command line.

Headless commands (``info``, ``record``, ``convert``, ``check``, ``devices``) import no Qt.
Bad input gives one line on stderr naming the file and the place, and exit
code 2; never a traceback.  What a reader finds and mends without refusing
the file (a torn tail dropped, repeated frames, inferred BVH units) is
printed as it is found, one ``dancecap: warning: ...`` line each on stderr.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import signal
import sys
import threading
import time
import warnings
from pathlib import Path

import numpy as np

from convert.errors import ConvertError, DancecapError, OutputExists
from convert.motion import Motion
from convert.names import dancer_number
from convert.pipeline import CLEAN_DEFAULT, METHODS, UNITS
from convert.profiles import PROFILES
from app.cli_library import printable
from app.paths import keeps_journal
from convert.rotations import ROTATION_ORDERS, check_rotation_order
from convert.bvh import BVH_UNITS
from kinect.errors import DamagedTake
from kinect.recordings import FORMATS, open_recording, sniff

EXIT_OK = 0
EXIT_BAD_INPUT = 2
# The shell's code for a command stopped by Ctrl+C (128 + SIGINT).
EXIT_INTERRUPTED = 130


class CliError(Exception):
    """A usage problem the user can fix; printed as one line."""


def _demo_take() -> Path:
    from resources import DEMO_TAKE
    return DEMO_TAKE


def _resolve_source(name: str) -> Path:
    return _demo_take() if name == "demo" else Path(name)


def _on_off(text: str) -> bool:
    if text not in ("on", "off"):
        raise argparse.ArgumentTypeError(f"expected on or off, not {text!r}")
    return text == "on"


def _text(text: str) -> str:
    """A text option (a title, a note): bytes that are not UTF-8 arrive as
    lone surrogates, which no take, journal or terminal can hold."""
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        raise argparse.ArgumentTypeError(
            f"not UTF-8 text: {text.encode('utf-8', 'backslashreplace').decode('ascii', 'replace')}"
        ) from None
    return text


@contextlib.contextmanager
def _naming(path) -> None:
    """An error about this input that names no file names it: one line with file and place."""
    try:
        yield
    except DancecapError as exc:
        if exc.path is None:
            exc.path = os.fspath(path)
            exc.args = (exc._format(),)
        raise


def _open_input(path: Path, args, **options) -> Motion:
    """``open_recording`` with the command's input options; its clock checked
    before anything is sized from it."""
    from convert.timing import check_clock

    options.setdefault("fmt", args.from_)
    if args.skip_damaged:
        # Damaged take frames are refused by default; these leave them out,
        # reported, and a gap in their place.
        options["skip_damaged"] = True
    with _naming(path):
        try:
            motion = open_recording(path, fps_in=args.fps_in, report=_warn,
                                    bvh_units=args.units_in, **options)
        except DamagedTake as exc:
            raise CliError(f"{exc} (--skip-damaged reads the take without its damaged "
                           "frames)") from None
        check_clock(motion)
    return motion


def _speed(text: str) -> float | None:
    return None if text == "max" else _positive(text)


def _warn(line: str) -> None:
    """A reader's non-fatal finding, printed at once (``open_recording(report=...)``)."""
    print(f"dancecap: warning: {printable(line)}", file=sys.stderr, flush=True)


def _rotation_order(text: str) -> str:
    try:
        return check_rotation_order(text)
    except ConvertError as exc:
        raise argparse.ArgumentTypeError(exc.message) from None


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, not {text!r}") from None
    if not (value > 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"expected a positive number, not {text!r}")
    return value


# -- info ---------------------------------------------------------------------------------------

def summarize(motion: Motion, fmt: str) -> dict:
    """The figures ``dancecap info`` prints, as a JSON-able dict."""
    fractions = motion.state_fractions()
    steps = np.diff(motion.times_s)
    gaps = steps[steps > 2.0 * motion.frame_time_s]
    summary = {
        "format": fmt,
        "joint_set": motion.joint_set.name,
        "joints": len(motion.joint_set),
        "frames": motion.n_frames,
        "duration_s": round(motion.duration_s, 6),
        "bodies": motion.bodies_seen,
        "body_slots": motion.n_bodies,
        "fps_nominal": motion.fps_nominal,
        "timing": motion.meta.get("timing", "timestamps"),
        "gaps": {"count": int(gaps.size), "longest_s": round(float(gaps.max()), 6) if gaps.size else 0.0},
        "orientations": motion.orientations_abs is not None or motion.orientations_hier is not None,
        "joint_states": {name: {state: round(float(fractions[state][j]), 4)
                                for state in ("tracked", "inferred", "missing")}
                         for j, name in enumerate(motion.joint_set.names)},
        "meta": {k: v for k, v in motion.meta.items() if _jsonable(v)},
    }
    return summary


def _jsonable(value) -> bool:
    try:
        json.dumps(value)
    except (TypeError, ValueError):
        return False
    return True


def _print_info(path: Path, s: dict) -> None:
    from app.text import body_label

    out = sys.stdout
    meta = s["meta"]

    def line(label: str, text) -> None:
        print(printable(f"{label + ':':<14}{text}"), file=out)

    line("file", path)
    line("format", f"{s['format']} ({FORMATS.get(s['format'], '')})")
    line("joint set", f"{s['joint_set']} ({s['joints']} joints)")
    line("frames", s["frames"])
    line("duration", f"{s['duration_s']:.3f} s ({s['timing']}; nominal {s['fps_nominal']:g} fps)")
    gaps = s["gaps"]
    if gaps["count"]:
        line("gaps", f"{gaps['count']} longer than two frame times (longest {gaps['longest_s']:.3f} s)")
    line("bodies", f"{s['bodies']} seen in {s['body_slots']} slot(s)")
    line("orientations", "yes" if s["orientations"] else "no")
    if "dropped_bytes" in s:
        line("recovered", f"{s['dropped_bytes']} incomplete bytes at the end were dropped"
             if s["dropped_bytes"] else "complete (no bytes dropped)")
    if s.get("damaged_frames_skipped"):
        n = s["damaged_frames_skipped"]
        line("damaged", f"{n} frame{'s' if n > 1 else ''} with a checksum mismatch, left out of "
                        "this summary (--skip-damaged)")
    if meta.get("duplicate_frames"):
        line("duplicates", f"{meta['duplicate_frames']} frames repeat the frame index of the "
                           "line before (kept as extra frames at the same time)")
    library = s.get("library")
    if library is not None:
        _print_library(line, library)
    else:
        for key in ("title", "dancer", "dance", "sensor", "start_time", "notes"):
            if meta.get(key):
                line(key.replace("_", " "), meta[key])
        names = meta.get("body_names")
        if isinstance(names, list) and any(isinstance(n, str) and n.strip() for n in names):
            line("body names", ", ".join(body_label(slot, names) for slot in range(len(names))))
    width = max(len(n) for n in s["joint_states"]) + 2
    print(f"\n{'joint':<{width}}{'tracked':>9}{'inferred':>10}{'missing':>9}", file=out)
    for name, f in s["joint_states"].items():
        name = printable(name)
        print(f"{name:<{width}}{f['tracked']:>9.1%}{f['inferred']:>10.1%}{f['missing']:>9.1%}", file=out)


def _print_library(line, library: dict) -> None:
    """A take's archive metadata (its header's, with the journal's edits)."""
    from app.cli_library import describe_dancers

    md = library["metadata"]
    if md["title"]:
        line("title", md["title"] + (f", take {md['take_number']}" if md["take_number"] else ""))
    if md["dancers"]:
        line("dancers", describe_dancers(md))
    dance = md["dance"]
    if any(dance.values()):
        line("dance", "; ".join(v for v in (dance["name"], dance["tradition"], dance["region"]) if v))
    for key in ("place", "recorded_at", "recorded_by", "notes", "rights", "licence", "consent"):
        if md[key]:
            line(key.replace("_", " "), md[key])
    if md["tags"]:
        line("tags", ", ".join(md["tags"]))
    # What an imported recording said about itself, apart from the take's own facts.
    for key in ("source", "credits"):
        if md[key]:
            line(key, md[key])
    edits = library["edits"]
    if edits:
        last = edits[-1]
        line("edits", f"{len(edits)} since it was recorded, the last by {last['by']} at "
                      f"{last['at']} (dancecap library history shows them)")


def cmd_info(args) -> int:
    path = _resolve_source(args.file)
    fmt = args.from_ or sniff(path)
    motion = _open_input(path, args, fmt=fmt)
    summary = summarize(motion, fmt)
    if summary["format"] == "ktake":
        from kinect.take import open_take
        from kinect.library import take_metadata
        from kinect.library.journal import read as read_journal

        # Every frame's checksum was checked by the read above: a damaged take was refused
        # there, or, with --skip-damaged, read without the damaged frames (counted here).
        with open_take(path) as take:
            summary["dropped_bytes"] = take.dropped_bytes
        summary["damaged_frames_skipped"] = motion.meta.get("damaged_frames_skipped", 0)
        md, problems = take_metadata(path, motion.meta)
        for problem in problems:
            _warn(problem)
        summary["library"] = {"metadata": md, "edits": read_journal(path).edits}
    if args.json:
        print(json.dumps(summary))
    else:
        _print_info(path, summary)
    return EXIT_OK


# -- record -------------------------------------------------------------------------------------

_TAKE_DETAILS = ("title", "dancer", "dance", "notes", "place", "recorded_by")


def cmd_record(args) -> int:
    from kinect.library import Library
    from kinect.library.journal import current_user
    from kinect.recorder import Recorder
    from kinect.replay import ReplaySource

    out = Path(args.output)
    meta = {key: getattr(args, key) for key in _TAKE_DETAILS if getattr(args, key)}
    meta.setdefault("recorded_by", current_user())
    if args.title and out.parent.is_dir():
        # "take 4" after the folder's "take 3" of the same title.
        with Library(out.parent, report=_warn) as library:
            meta["take_number"] = library.next_take_number(args.title)
    if args.source == "device":
        from kinect.nite import open_device_source
        source_path = "Kinect"
        source = open_device_source()
    elif args.source.lower().endswith(".oni"):
        from kinect.oni import OniSource
        source_path = Path(args.source)
        # OpenNI2's own recording: its depth (and colour) images; skeletons only with NiTE2.
        source = OniSource(source_path, speed=args.speed, loop=args.seconds is not None)
    else:
        source_path = _resolve_source(args.source)
        motion = _open_input(source_path, args)
        if motion.n_frames == 0:
            raise CliError(f"{source_path}: the recording has no frames")
        # A finite take plays in a loop until the requested time has been recorded.
        source = ReplaySource(motion, speed=args.speed, loop=args.seconds is not None)
    video_kind = _video_kind(args.video, source, source_path)
    recorder = Recorder(source, out, meta=meta, max_duration_s=args.seconds)
    recorder.start()
    interrupted = threading.Event()
    previous = signal.signal(signal.SIGINT, lambda *_: interrupted.set())
    video = None
    if video_kind is not None:
        from kinect.video import VideoRecorder
        # Started after the take's recorder: the take never waits for the video.
        video = VideoRecorder(source, out, video_kind)
        video.start()
    source.start()
    progress = sys.stderr.isatty()
    try:
        last_report = 0.0
        while not recorder.finished.is_set() and not interrupted.is_set():
            status = source.status
            # An unplugged sensor reconnects by itself: keep the take going.
            if status.state.name not in ("RUNNING", "STARTING", "DISCONNECTED"):
                break
            now = time.monotonic()
            if progress and now - last_report >= 0.5:
                # One line rewritten in place; a log or a pipe gets only the summary.
                print(f"\rrecorded {recorder.frames_written} frames", end="", file=sys.stderr,
                      flush=True)
                last_report = now
            recorder.finished.wait(0.05)
    finally:
        source.stop()
        # Nothing queued is given up: wait for the writer however long the disk takes.
        recorder.stop(timeout=None)
        if video is not None:
            video.stop(timeout=None)
        signal.signal(signal.SIGINT, previous)
        if progress:
            print("\r\033[K", end="", file=sys.stderr, flush=True)
    if video is not None:
        _finish_video(video, out)
    status = source.status
    if recorder.error is not None:
        # The error is the one line; what the take kept before it is a warning.
        if recorder.frames_written:
            _warn(f"{out}: keeps the {recorder.frames_written} frames "
                  f"({recorder.recorded_s:.2f} s) recorded before the error")
        raise recorder.error
    print(f"recorded {recorder.frames_written} frames ({recorder.recorded_s:.2f} s) to {out}, "
          f"{recorder.dropped} dropped" + (" (stopped by Ctrl+C)" if interrupted.is_set() else ""),
          file=sys.stderr)
    if recorder.dropped:
        _warn(f"{out}: {recorder.dropped} frames from the sensor were dropped: the disk fell "
              "more than a minute behind")
    for warning in recorder.warnings:
        _warn(warning)
    if status.state.name == "FAILED":
        raise CliError(f"{source_path}: {status.reason}")
    return EXIT_OK


def _video_kind(choice: str, source, source_path) -> str | None:
    """The image kind ``--video`` records: auto is colour where the source has it, else depth."""
    kinds = source.image_kinds
    if choice == "none" or (choice == "auto" and not kinds):
        return None
    if choice == "auto":
        return "color" if "color" in kinds else kinds[0]
    if choice not in kinds:
        have = ", ".join(kinds) or "no images"
        raise CliError(f"{source_path}: has no {choice} images ({have})")
    return choice


def _finish_video(video, take: Path) -> None:
    """Say what the video holds; its checksum into the take's journal."""
    from kinect.library import record_written

    for warning in video.warnings:
        _warn(warning)
    if video.error is not None:
        _warn(f"{video.error} (the take is complete without it)")
    if video.path.is_file():
        print(f"recorded {video.frames_written} {video.kind} images to {video.path}, "
              f"{video.dropped} dropped", file=sys.stderr)
        try:
            record_written(take, video.path, "video")
        except DancecapError as exc:
            _warn(f"{exc} (the video's checksum is not recorded)")


# -- convert and check ---------------------------------------------------------------------------

def _output_target(text: str | None, n_inputs: int) -> tuple[Path | None, bool]:
    """``-o``: None (beside each input), a folder (one that exists, or one
    ending with a slash, to be created with its parents) or a ``.bvh`` file;
    and whether it is a folder to create (:func:`_create_folder`)."""
    if text is None:
        return None, False
    out = Path(text)
    wants_folder = text.endswith(("/", os.sep)) or out.is_dir()
    if not wants_folder:
        if n_inputs > 1:
            raise CliError(f"{out}: with several inputs, -o must be a folder (end it with / to "
                           "create it)")
        return out, False
    if not out.is_dir() and out.exists():
        raise CliError(f"{out}: not a folder")
    return out, not out.is_dir()


def _create_folder(out: Path) -> None:
    """The ``-o`` folder, made once there is something to write into it (a bad input leaves none)."""
    if not out.is_dir():
        try:
            out.mkdir(parents=True)
        except OSError as exc:
            raise CliError(f"{out}: cannot create the folder: {exc.strerror}") from None
        print(f"created folder {out}", file=sys.stderr)


def cmd_convert(args) -> int:
    from convert.pipeline import check_options, convert_to_bvh_files

    options = dict(method=args.method, profile=args.profile, units=args.units, fps=args.fps,
                   rotation_order=args.rotation_order, clean=args.clean)
    check_options(**options)
    inputs = [_resolve_source(name) for name in args.inputs]
    out, create = _output_target(args.output, len(inputs))
    for path in inputs:
        motion = _open_input(path, args)
        if create:
            _create_folder(out)
            create = False
        try:
            with _naming(path):
                results = convert_to_bvh_files(motion, out if out is not None else path.parent,
                                               name=path.stem, overwrite=args.force,
                                               inputs=inputs, **options)
        except OutputExists as exc:
            raise CliError(f"{exc} (use --force to replace it)") from None
        for r in results:
            cleaned = f"; cleanup: {r.cleanup.summary()}" if r.cleanup is not None else "; no cleanup"
            print(f"wrote {r.path} ({r.frames} frames at {1 / r.frame_time_s:g} fps, {args.method}, "
                  f"{args.profile}, {args.units}; {r.report.summary()}{cleaned})", file=sys.stderr)
        if motion.meta.get("format") == "ktake" and keeps_journal(path):
            _record_fixity(path, [r.path for r in results])
    return EXIT_OK


def _record_fixity(take: Path, files: list[Path]) -> None:
    """The files' SHA-256 into the take's journal; a failure costs the record, not the files."""
    from kinect.library import record_written

    for file in files:
        try:
            record_written(take, file, "bvh")
        except DancecapError as exc:
            _warn(f"{exc} (the checksum of {file.name} is not recorded)")


def cmd_check(args) -> int:
    from convert.bvh import read_bvh
    from convert.check import check_bvh
    from convert.timing import dancers

    bvh = read_bvh(args.bvh, report=_warn)
    source_path = _resolve_source(args.against)
    motion = _open_input(source_path, args)
    found = dancers(motion)
    if not found:
        raise CliError(f"{source_path}: no dancer was tracked in any frame")
    number = args.dancer
    if number is None:
        number = dancer_number(args.bvh) or 1
    if not 1 <= number <= len(found):
        raise CliError(f"{source_path}: has {len(found)} dancer(s), not a dancer {number}")
    body = found[number - 1]
    against, cleanup = motion, None
    if args.clean:
        from convert.cleanup import clean_body, corrections

        # The solver is measured against what it was given: the cleaned motion.
        against, steps = clean_body(motion, body)
        cleanup = {"summary": steps.summary(), "moved": corrections(motion, body, against)}
        body = 0
    report = check_bvh(bvh, against, body=body)
    if args.json:
        print(json.dumps({**report.to_json(), "cleanup": cleanup}))
    else:
        print(report.format())
        if cleanup is None:
            print("cleanup: off (measured against the recording as it is)")
        else:
            moved = cleanup["moved"]
            print(f"cleanup (not the solver's error): {cleanup['summary'] or 'nothing to repair'}; "
                  f"joints moved {moved['mean_mm']:.1f} mm on average from the recording "
                  f"(p99 {moved['p99_mm']:.1f} mm, {100 * moved['moved_over_1cm']:.1f} % over 1 cm)")
    return EXIT_OK


# -- devices ---------------------------------------------------------------------------------

def cmd_devices(args) -> int:
    from kinect.discovery import discover, format_report

    print(format_report(discover()))
    return EXIT_OK


# -- entry point --------------------------------------------------------------------------------

def _error(line: str) -> None:
    """The one line of a failed command; what came from a file (names, titles) escaped."""
    print(f"dancecap: {printable(line)}", file=sys.stderr)


class _Parser(argparse.ArgumentParser):
    """Usage errors as one line, like every other bad input."""

    def error(self, message):
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="dancecap", description="Record dance with a Kinect and turn it into BVH. "
                     "Without a command, opens the desktop app.")
    parser.add_argument("--source", metavar="demo|device|FILE",
                        help="what the app shows: the bundled demo, a Kinect, or a file to replay "
                             "(default: the last one used, else the demo)")
    parser.add_argument("--output", type=Path, metavar="DIR",
                        help="folder for new takes and their BVH files (default: from the settings)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    def add_clean_option(p, what):
        p.add_argument("--clean", type=_on_off, default=CLEAN_DEFAULT, metavar="on|off",
                       help=f"{what} (default {'on' if CLEAN_DEFAULT else 'off'})")

    def add_input_options(p):
        p.add_argument("--from", dest="from_", choices=sorted(FORMATS), metavar="FORMAT",
                       help=f"read the input as this format instead of sniffing it ({', '.join(FORMATS)})")
        p.add_argument("--fps-in", type=_positive, metavar="F",
                       help="frame rate of dataset files without timing (default 30)")
        p.add_argument("--skip-damaged", action="store_true",
                       help="leave out a take's damaged frames (checksum mismatch), reported and "
                            "kept as a gap, instead of refusing the take")
        p.add_argument("--units-in", choices=BVH_UNITS, metavar="UNIT",
                       help=f"length unit of a BVH input ({', '.join(BVH_UNITS)}; default: "
                            "inferred from the skeleton's size, and said)")

    p = sub.add_parser("info", help="describe a take, BVH or dataset file")
    p.add_argument("file", help="a .ktake, .bvh or dataset file, or 'demo'")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    add_input_options(p)
    p.set_defaults(run=cmd_info)

    p = sub.add_parser("record", help="record a take headlessly from a source")
    p.add_argument("--source", required=True,
                   help="'device' for the Kinect, a take, dataset or OpenNI2 .oni file to replay, "
                        "or 'demo'")
    p.add_argument("--seconds", type=_positive, metavar="S", help="how long to record (default: the whole source)")
    p.add_argument("--speed", type=_speed, default=1.0, metavar="FACTOR|max",
                   help="replay speed factor, or 'max' for as fast as possible (default 1)")
    p.add_argument("-o", "--output", required=True, metavar="OUT.ktake",
                   help="the new take file (never overwritten)")
    p.add_argument("--title", type=_text, help="the take's title, e.g. 'Solo, second try'")
    p.add_argument("--dancer", type=_text, help="who dances (names per body slot can be set later in the app)")
    p.add_argument("--dance", type=_text, help="the dance or piece, e.g. 'Salsa' or 'Giselle, act 2'")
    p.add_argument("--notes", type=_text, help="anything else worth keeping with the take")
    p.add_argument("--place", type=_text, help="where it is recorded, e.g. 'Studio 2, Zaragoza'")
    p.add_argument("--recorded-by", type=_text, help="who records it (default: your user name)")
    p.add_argument("--video", choices=("auto", "color", "depth", "none"), default="auto",
                   help="the source's images recorded as a video beside the take (auto: colour "
                        "where the source has it, else depth; a source without images records none)")
    add_input_options(p)
    p.set_defaults(run=cmd_record)

    p = sub.add_parser("devices", help="list Kinects and the OpenNI2/NiTE2 runtimes, with fixes",
                       description="Lists the Kinect sensors on USB and the OpenNI2 and NiTE2 "
                                   "runtimes dancecap looks for (and where), then says what to "
                                   "fix, one line each, before a Kinect can be recorded from.")
    p.set_defaults(run=cmd_devices)

    p = sub.add_parser("convert", help="convert takes or dataset files to BVH")
    p.add_argument("inputs", nargs="+", metavar="INPUT", help="a .ktake, dataset file or 'demo'")
    p.add_argument("-o", "--output", metavar="OUT",
                   help="a .bvh file, or a folder: an existing one, or one ending with / "
                        "(created with its parents); default: beside the input")
    p.add_argument("--method", default="exact", choices=METHODS,
                   help="how joint rotations are solved: exact (default) or the paper's "
                        "method (a reference)")
    p.add_argument("--profile", default="motionbuilder", choices=PROFILES,
                   help="joint names and rest pose (default motionbuilder: HumanIK names, T-pose)")
    p.add_argument("--units", default="cm", choices=UNITS, help="length unit (default cm)")
    p.add_argument("--fps", type=_positive, default=30.0, help="BVH frame rate (default 30)")
    p.add_argument("--rotation-order", type=_rotation_order, default="ZXY", metavar="ORDER",
                   help=f"rotation channel order: {', '.join(ROTATION_ORDERS)} (default ZXY)")
    p.add_argument("--force", action="store_true", help="replace existing BVH files")
    add_clean_option(p, "repair the sensor's swaps, glitches, jitter, tilted floor and foot skate "
                        "before converting (off: the exact conversion of the recording)")
    add_input_options(p)
    p.set_defaults(run=cmd_convert)

    p = sub.add_parser("check", help="measure a BVH file against the recording it came from")
    p.add_argument("bvh", metavar="OUT.bvh",
                   help="the BVH file to measure, as dancecap convert wrote it")
    p.add_argument("--against", required=True, metavar="INPUT", help="the take or dataset file")
    p.add_argument("--dancer", type=int, metavar="K",
                   help="which dancer of the input (default: from the _dancerK file name, else 1)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    add_clean_option(p, "measure against the cleaned recording, as convert made the BVH from it, "
                        "and report the cleanup's corrections apart (off: against the raw recording)")
    add_input_options(p)
    p.set_defaults(run=cmd_check)

    from app.cli_export import add_parser as add_export_parser
    from app.cli_library import add_parsers as add_library_parsers
    add_library_parsers(sub, _Parser)
    add_export_parser(sub)
    return parser


# The fuzz tests set this to "1": numpy's floating-point warnings then reach stderr, so that
# one is fixed where it arises rather than hidden by main's filter (the users' last resort).
SHOW_NUMPY_WARNINGS = "DANCECAP_SHOW_NUMPY_WARNINGS"


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "run", None) is None:
        # A missing takes folder is created by the session (and said so in its status bar).
        if args.output is not None and args.output.exists() and not args.output.is_dir():
            print(f"dancecap: {args.output}: not a folder", file=sys.stderr)
            return EXIT_BAD_INPUT
        from app.gui import run_app
        return run_app(args.source, args.output)
    try:
        if os.environ.get(SHOW_NUMPY_WARNINGS) == "1":
            return args.run(args)
        # numpy's floating-point warnings on hostile numbers are no message for
        # the user: every reader reports what it refuses in its own words.
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.filterwarnings("ignore", category=RuntimeWarning, module="numpy")
            return args.run(args)
    except KeyboardInterrupt:
        # Files already written stay; the one in progress left no temporary file
        # (convert.fileio.atomic_write removes it on the way out).
        print("dancecap: stopped by Ctrl+C", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        # The reader (``| head``) went away: not an error of ours.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK
    except (DancecapError, CliError) as exc:
        _error(str(exc))
    except OSError as exc:
        where = f"{exc.filename}: " if exc.filename else ""
        _error(f"{where}{exc.strerror or exc}")
    return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())

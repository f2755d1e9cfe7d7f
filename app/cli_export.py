"""``dancecap export``: takes to BVH, CSV, C3D and raw copies, or a BagIt bag (no Qt).

Progress goes to stderr, one line per file; the last line sums up
(written / skipped / failed).  Exit 0 when nothing failed, 1 when some
exports failed (the others are written), 2 for bad input, including a
file in the way without ``--force`` (nothing is written then).  Ctrl+C
cancels: running exports stop at their next step, finished files stay,
and the same command again writes only what is missing.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from pathlib import Path

from convert.errors import OutputExists
from convert.pipeline import CLEAN_DEFAULT, METHODS, UNITS, Cancelled
from convert.profiles import PROFILES
from convert.rotations import ROTATION_ORDERS
from kinect.library.export import BVH_DEFAULTS, FORMATS, plan_export, run_export
from kinect.take import TAKE_SUFFIX

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_BAD_INPUT = 2


def _printable(line: str) -> str:
    from app.cli_library import printable
    return printable(line)


def _say(line: str) -> None:
    print(_printable(line), file=sys.stderr, flush=True)


def _warn(line: str) -> None:
    _say(f"dancecap: warning: {line}")


def _formats(text: str) -> tuple[str, ...]:
    chosen = tuple(f.strip().lower() for f in text.split(",") if f.strip())
    unknown = [f for f in chosen if f not in FORMATS]
    if unknown or not chosen:
        named = ", ".join(unknown) or "(none)"
        raise argparse.ArgumentTypeError(f"unknown format {named} (choose from "
                                         f"{', '.join(FORMATS)})")
    return chosen


def _workers(text: str) -> int:
    if not (text.isascii() and text.isdigit() and int(text) >= 1):
        raise argparse.ArgumentTypeError(f"expected a whole number from 1, not {text!r}")
    return int(text)


def _takes(args) -> list[Path]:
    """The take files named, and those a query (``dancer:ana``) finds in the library."""
    takes: list[Path] = []
    queries = []
    for name in args.takes:
        path = Path(name)
        if path.is_file() or name.endswith(TAKE_SUFFIX):
            takes.append(path)
        else:
            queries.append(name)
    if queries:
        from app.cli import CliError
        from kinect.library import Library

        folder = args.library
        if folder is None:
            from app.paths import takes_folder
            folder = takes_folder()
        with Library(folder, report=_warn) as library:
            for query in queries:
                found = [e.path for e in library.entries(query)]
                if not found:
                    raise CliError(f"{query}: no such take file, and no take in the library "
                                   f"{folder} matches it")
                takes += found
    return takes


def cmd_export(args) -> int:
    from app.cli import CliError
    from kinect.library.bag import make_bag

    takes = _takes(args)
    bvh_options = {"method": args.method, "profile": args.profile, "units": args.units,
                   "fps": args.fps, "rotation_order": args.rotation_order}
    interrupted = threading.Event()
    previous = signal.signal(signal.SIGINT, lambda *_: interrupted.set())

    def progress(done: int, total: int, message: str) -> None:
        _say(f"[{done}/{total}] {message}")

    try:
        if args.bag is not None:
            try:
                bag = make_bag(takes, args.bag, formats=args.format, clean=args.clean,
                               bvh_options=bvh_options, force=args.force, workers=args.workers,
                               progress=progress, cancelled=interrupted.is_set, report=_warn)
            except OutputExists as exc:
                raise CliError(f"{exc} (use --force to replace an earlier bag there)") from None
            except Cancelled:
                _say("cancelled: what was exported is kept; the same command again finishes "
                     "the bag")
                return EXIT_FAILED
            _say(f"made the bag {bag} (bagit.py --validate checks it)")
            return EXIT_OK
        plan = plan_export(takes, args.to, formats=args.format, clean=args.clean,
                           bvh_options=bvh_options)
        try:
            result = run_export(plan, force=args.force, workers=args.workers, progress=progress,
                                cancelled=interrupted.is_set)
        except OutputExists as exc:
            raise CliError(f"{exc} (use --force to replace it)") from None
    finally:
        signal.signal(signal.SIGINT, previous)
    for line in result.warnings:
        _warn(line)
    for line in result.failed:
        _say(f"dancecap: failed: {line}")
    _say(f"exported to {plan.to}: {result.summary()}")
    return EXIT_FAILED if result.failed or result.cancelled else EXIT_OK


def add_conversion_options(p: argparse.ArgumentParser) -> None:
    """The BVH conversion's options, with the conversion's defaults."""
    from app.cli import _positive, _rotation_order

    d = BVH_DEFAULTS
    p.add_argument("--method", default=d["method"], choices=METHODS,
                   help=f"how joint rotations are solved (default {d['method']})")
    p.add_argument("--profile", default=d["profile"], choices=PROFILES,
                   help=f"joint names and rest pose (default {d['profile']})")
    p.add_argument("--units", default=d["units"], choices=UNITS,
                   help=f"length unit (default {d['units']})")
    p.add_argument("--fps", type=_positive, default=float(d["fps"]),
                   help=f"BVH frame rate (default {d['fps']:g})")
    p.add_argument("--rotation-order", type=_rotation_order, default=d["rotation_order"],
                   metavar="ORDER", help=f"rotation channel order: {', '.join(ROTATION_ORDERS)} "
                                         f"(default {d['rotation_order']})")


def add_parser(sub) -> None:
    """The ``export`` command, on the CLI's subparsers."""
    from app.cli import _on_off

    p = sub.add_parser(
        "export", help="export takes to BVH, CSV, C3D and raw copies, or an archival BagIt bag",
        description="Exports each take in every format chosen, on worker processes. Files are "
                    "named after the take's title and number. The folder gets SHA256SUMS "
                    "(sha256sum -c checks it); running the same command again skips the files "
                    "already done (verified by their checksum) and writes the rest.")
    p.add_argument("takes", nargs="+", metavar="TAKE",
                   help="a .ktake file, or a library query (dancer:ana, dance:jota, ...)")
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--to", type=Path, metavar="DIR",
                       help="the export folder (created if missing)")
    where.add_argument("--bag", type=Path, metavar="DIR",
                       help="make a BagIt bag there instead: the takes, their exports, "
                            "metadata.json and a README")
    p.add_argument("--format", type=_formats, default=FORMATS, metavar="bvh,csv,c3d,raw",
                   help=f"formats, comma-separated (default {','.join(FORMATS)})")
    p.add_argument("--clean", type=_on_off, default=CLEAN_DEFAULT, metavar="on|off",
                   help="repair the sensor's errors before making the BVH files (default "
                        f"{'on' if CLEAN_DEFAULT else 'off'}; CSV and C3D are always the joints "
                        "as recorded)")
    p.add_argument("--force", action="store_true",
                   help="replace files in the way (or an earlier bag at --bag)")
    p.add_argument("--workers", type=_workers, metavar="N",
                   help="worker processes (default: one per core)")
    p.add_argument("--library", type=Path, metavar="DIR",
                   help="where a query looks for takes (default: the takes folder)")
    add_conversion_options(p)
    p.set_defaults(run=cmd_export)

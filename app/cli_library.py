"""``dancecap library ...``: the take library from the command line (no Qt).

``list [QUERY]`` prints the catalogue, ``rebuild`` recreates it from the
take files, ``verify`` recomputes every recorded checksum, ``edit TAKE
FIELD=VALUE...`` changes a take's metadata (kept as history) and
``history TAKE`` prints that history.  Every command takes ``--library
DIR`` (repeatable for ``list`` and ``verify``); the default is the takes
folder the app records into.
"""

from __future__ import annotations

import argparse
import json
import sys
import unicodedata
from pathlib import Path

from app.paths import takes_folder
from kinect.library import Library
from kinect.library.catalogue import SORT_KEYS
from kinect.library.metadata import FIELDS

EXIT_OK = 0
EXIT_BAD_INPUT = 2
EXIT_FIXITY = 1  # verify found changed or missing files


def printable(text: str) -> str:
    """``text`` safe for a terminal: control characters (ESC, CR, NUL) shown as ``\\xNN``."""
    return "".join(c if unicodedata.category(c) != "Cc" or c == "\t" else f"\\x{ord(c):02x}"
                   for c in str(text))


def _warn(line: str) -> None:
    print(f"dancecap: warning: {printable(line)}", file=sys.stderr, flush=True)


def _libraries(args) -> list[Library]:
    folders = args.library or [takes_folder()]
    return [Library(folder, report=_warn) for folder in folders]


def _library_of(args, take: Path) -> Library:
    """The library holding ``take``: the --library given, else the takes folder
    when the take is in it, else the take's own folder."""
    take = take.absolute()
    if args.library:
        return Library(args.library[0], report=_warn)
    home = takes_folder().absolute()
    folder = home if home in take.parents else take.parent
    return Library(folder, report=_warn)


def _clock(seconds) -> str:
    if seconds is None:
        return "?"
    m, s = divmod(int(round(seconds)), 60)
    return f"{m}:{s:02d}"


def describe_dancers(md: dict) -> str:
    return ", ".join(f"{d['name'] or 'dancer ' + str(d['slot'] + 1)}"
                     + (f" ({d['role']})" if d["role"] else "") for d in md["dancers"])


def cmd_list(args) -> int:
    query = " ".join(args.query)
    rows = []
    for library in _libraries(args):
        with library:
            rows += library.entries(query, order=args.sort, descending=args.reverse)
    if args.json:
        print(json.dumps([e.to_json() for e in rows], ensure_ascii=False))
        return EXIT_OK
    for e in rows:
        md = e.metadata
        title = md["title"] or e.path.stem
        if md["take_number"]:
            title += f", take {md['take_number']}"
        fields = [title, describe_dancers(md), md["dance"]["name"], _clock(e.duration_s),
                  md["recorded_at"][:16].replace("T", " "), e.fixity, str(e.path)]
        if e.problem:
            fields.append(f"problem: {e.problem}")
        print(printable(" | ".join(fields)))
    print(f"{len(rows)} take(s)", file=sys.stderr)
    return EXIT_OK


def cmd_rebuild(args) -> int:
    for library in _libraries(args):
        with library:
            report = library.rebuild()
            print(f"{library.catalogue_path}: {report.takes} take(s) indexed from the files",
                  file=sys.stderr)
    return EXIT_OK


def cmd_verify(args) -> int:
    result = {"ok": [], "changed": [], "missing": [], "unknown": []}
    for library in _libraries(args):
        with library:
            report = library.verify()
            accepted = library.accept_unknown(report.unknown) if args.accept_unknown else 0
            if accepted:
                print(f"recorded the checksums of {accepted} file(s) that had none", file=sys.stderr)
                report = library.verify()
            for key, paths in report.to_json().items():
                result[key] += paths
    if args.json:
        print(json.dumps(result, ensure_ascii=False))
    else:
        for key in ("changed", "missing", "unknown"):
            for path in result[key]:
                print(printable(f"{key}: {path}"))
        print(f"{len(result['ok'])} ok, {len(result['changed'])} changed, "
              f"{len(result['missing'])} missing, {len(result['unknown'])} unknown "
              "(no checksum recorded)", file=sys.stderr)
    return EXIT_FIXITY if result["changed"] or result["missing"] else EXIT_OK


def _assignment(text: str) -> tuple[str, str]:
    path, eq, value = text.partition("=")
    if not eq or not path:
        raise argparse.ArgumentTypeError(f"expected FIELD=VALUE, not {text!r}")
    return path.strip(), value


def cmd_edit(args) -> int:
    take = Path(args.take)
    with _library_of(args, take) as library:
        before = library.entry(take)
        entry = library.edit(take, dict(args.changes), by=args.by)
        n = entry.n_edits - before.n_edits
    print(f"{take}: " + ("changed " + ", ".join(p for p, _ in args.changes) if n
                         else "nothing changed"), file=sys.stderr)
    return EXIT_OK


def cmd_history(args) -> int:
    take = Path(args.take)
    with _library_of(args, take) as library:
        edits = library.history(take)
    if args.json:
        print(json.dumps(edits, ensure_ascii=False))
        return EXIT_OK
    for event in edits:
        for change in event["changes"]:
            print(printable(f"{event['at']}  {event['by']}  {change['path']}: "
                            f"{json.dumps(change['old'], ensure_ascii=False)} -> "
                            f"{json.dumps(change['new'], ensure_ascii=False)}"))
    if not edits:
        print(f"{take}: no edits since it was recorded", file=sys.stderr)
    return EXIT_OK


def add_parsers(sub, parser_class) -> None:
    """The ``library`` command and its subcommands, on the CLI's subparsers."""
    p = sub.add_parser("library", help="the take library: list, search, edit, verify, rebuild",
                       description="The catalogue of a library folder (default: the takes "
                                   "folder). The take files are the source of truth.")
    lib = p.add_subparsers(dest="library_command", metavar="SUBCOMMAND", parser_class=parser_class,
                           required=True)

    def library_option(q, many: bool):
        q.add_argument("--library", action="append", type=Path, metavar="DIR",
                       help="the library folder (default: the takes folder)"
                       + ("; repeat for several" if many else ""))

    q = lib.add_parser("list", help="print the takes, or those a query finds",
                       description="QUERY: words (anywhere, case and accents ignored) and "
                                   "dancer:, dance:, place:, title:, tag:, by:, fixity:, "
                                   "after:DATE, before:DATE (DATE: 2026, 2026-12, 2026-12-15)")
    q.add_argument("query", nargs="*", metavar="QUERY")
    q.add_argument("--json", action="store_true", help="print one JSON list")
    q.add_argument("--sort", choices=sorted(SORT_KEYS), default="recorded",
                   help="order (default: recorded)")
    q.add_argument("--reverse", action="store_true", help="newest / largest first")
    library_option(q, True)
    q.set_defaults(run=cmd_list)

    q = lib.add_parser("rebuild", help="recreate the catalogue from the take files alone")
    library_option(q, True)
    q.set_defaults(run=cmd_rebuild)

    q = lib.add_parser("verify", help="recompute every recorded SHA-256; list missing, changed, "
                                      "unknown files (exit 1 if any changed or went missing)")
    q.add_argument("--json", action="store_true", help="print one JSON object")
    q.add_argument("--accept-unknown", action="store_true",
                   help="record the checksums of takes and their files that have none yet")
    library_option(q, True)
    q.set_defaults(run=cmd_verify)

    q = lib.add_parser("edit", help="change a take's metadata (kept as history; the take file "
                                    "is not touched)",
                       description="FIELD is one of " + ", ".join(FIELDS) + ", dance.name, "
                                   "dance.tradition, dance.region, dancers.N.name, "
                                   "dancers.N.role (N: the dancer from 1); tags=a,b")
    q.add_argument("take", metavar="TAKE")
    q.add_argument("changes", nargs="+", type=_assignment, metavar="FIELD=VALUE")
    q.add_argument("--by", help="who makes the change (default: your user name)")
    library_option(q, False)
    q.set_defaults(run=cmd_edit)

    q = lib.add_parser("history", help="print a take's metadata edits: when, who, old -> new")
    q.add_argument("take", metavar="TAKE")
    q.add_argument("--json", action="store_true", help="print one JSON list")
    library_option(q, False)
    q.set_defaults(run=cmd_history)


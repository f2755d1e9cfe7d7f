"""Benchmark the take library and the app's Library pane on a generated library.

Run on demand (not part of the test suite)::

    QT_QPA_PLATFORM=offscreen .venv/bin/python benchmarks/bench_library.py [--takes N] [--dir DIR]

Generates a library of N takes (default 10,000): one small take (a second of
the demo duet) copied N times, each with a journal whose edit gives it its
own title, dancers, dance, place, date and tags (as an archive's edits do),
then prints the catalogue's rebuild, a refresh with nothing changed, opening
the catalogue, opening the pane (model filled and first paint), searches
(p50 / p95 / max over queries of every kind, through the pane's search box
and through the catalogue alone) and sorting by each column.  Targets (issue
11): the pane opens in < 1 s, a search answers in < 100 ms; exits 1 if one
is missed.  The page cache is warm (the files were just written).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")

from kinect.library import Library, journal  # noqa: E402
from kinect.recordings import open_recording  # noqa: E402
from kinect.take import write_take  # noqa: E402
from resources import DEMO_TAKE  # noqa: E402

OPEN_TARGET_S = 1.0
SEARCH_TARGET_S = 0.100
DANCERS = ("Ana", "Luis", "José", "Carmen", "Mariá", "Jordi", "Aitor", "Nerea", "Iñaki", "Laia",
           "Pilar", "Xabier", "Rocío", "Enric", "Maite", "Sergi")
DANCES = (("jota", "Aragonese folk", "Calanda"), ("sardana", "Catalan folk", "Empordà"),
          ("flamenco", "Andalusian", "Sevilla"), ("muiñeira", "Galician folk", "Lugo"),
          ("aurresku", "Basque", "Gipuzkoa"), ("salsa", "Cuban", "Havana"),
          ("fandango", "Andalusian", "Huelva"), ("seguidillas", "Castilian", "La Mancha"))
PLACES = ("Studio 2, Zaragoza", "Plaza Mayor, Calanda", "Teatro Central, Sevilla",
          "Casa de Cultura, Lugo", "Frontón, Tolosa", "Centre Cívic, Girona")
QUERIES = ("ana", "jose", "jota", "dancer:carmen", "dance:flamenco", "place:sevilla",
           "title:festival", "tag:duet", "by:maria", "after:2026-06", "before:2025",
           "after:2025-03 before:2025-09", "fixity:unknown", "ana jota", "dancer:luis dance:salsa",
           "place:studio after:2026", "calanda festival", "nothing-matches-this", "i", "take")


def generate(folder: Path, n: int) -> float:
    """``n`` takes with their journals in ``folder``; seconds taken."""
    start = time.perf_counter()
    demo = open_recording(DEMO_TAKE)
    frames = 30
    short = dataclasses.replace(
        demo, positions_m=demo.positions_m[:frames], states=demo.states[:frames],
        times_s=demo.times_s[:frames], body_ids=demo.body_ids[:frames],
        orientations_abs=None if demo.orientations_abs is None else demo.orientations_abs[:frames],
        orientations_hier=None if demo.orientations_hier is None else demo.orientations_hier[:frames],
        floor_planes=None if demo.floor_planes is None else demo.floor_planes[:frames],
        frame_values={k: v[:frames] for k, v in demo.frame_values.items()}, meta={})
    model = folder / ".model.ktake"
    write_take(model, short, title="take")
    for k in range(n):
        take = folder / f"take-{k:05d}.ktake"
        shutil.copyfile(model, take)
        dance = DANCES[k % len(DANCES)]
        year, month, day = 2024 + k % 3, 1 + k % 12, 1 + k % 28
        changes = {"title": f"{dance[0].capitalize()} {'festival' if k % 5 == 0 else 'class'} {k // 40}",
                   "dancers.1.name": DANCERS[k % len(DANCERS)],
                   "dancers.2.name": DANCERS[(3 * k + 5) % len(DANCERS)],
                   "dance.name": dance[0], "dance.tradition": dance[1], "dance.region": dance[2],
                   "place": PLACES[k % len(PLACES)],
                   "recorded_at": f"{year}-{month:02d}-{day:02d}T{9 + k % 10:02d}:30:00+01:00",
                   "recorded_by": ("maria", "jordi", "ane")[k % 3],
                   "tags": ["duet"] if k % 2 else ["solo", "festival"]}
        journal.append(take, {"event": "edit", "by": "bench", "changes": [
            {"path": path, "old": None, "new": value} for path, value in changes.items()]})
    model.unlink()
    return time.perf_counter() - start


def timed(fn, *args, **kwargs) -> tuple[float, object]:
    start = time.perf_counter()
    result = fn(*args, **kwargs)
    return time.perf_counter() - start, result


def line(label: str, seconds: float, target_s: float | None = None) -> bool:
    ok = None if target_s is None else seconds < target_s
    verdict = "" if ok is None else f"  {'ok' if ok else 'MISSED'} (target < {target_s * 1000:.0f} ms)"
    print(f"  {label:<52} {seconds * 1000:>10.1f} ms{verdict}")
    return ok is not False


def spread(label: str, times_s: list[float], target_s: float | None = None) -> bool:
    ordered = sorted(times_s)
    p95 = ordered[min(len(ordered) - 1, int(round(0.95 * (len(ordered) - 1))))]
    ok = None if target_s is None else ordered[-1] < target_s
    verdict = "" if ok is None else f"  {'ok' if ok else 'MISSED'} (max < {target_s * 1000:.0f} ms)"
    print(f"  {label:<30} p50 {statistics.median(ordered) * 1000:7.1f} ms   p95 {p95 * 1000:7.1f} ms"
          f"   max {ordered[-1] * 1000:7.1f} ms{verdict}")
    return ok is not False


def bench_catalogue(folder: Path) -> bool:
    print("catalogue (kinect.library.Library)")
    seconds, library = timed(Library, folder)  # no catalogue yet: indexes every take
    line("first open: catalogue built from the files", seconds)
    seconds, report = timed(library.refresh)
    line(f"refresh, nothing changed ({report.takes} takes)", seconds)
    seconds, _ = timed(library.rebuild)
    line("rebuild from the files", seconds)
    library.close()
    seconds, library = timed(Library, folder, refresh=False)
    line("Library(folder, refresh=False)", seconds)
    library.close()
    seconds, library = timed(Library, folder)
    line("Library(folder) with its refresh", seconds)
    seconds, entries = timed(library.entries)
    line(f"entries(): every take ({len(entries)})", seconds)
    times = []
    for query in QUERIES:
        seconds, _ = timed(library.entries, query)
        times.append(seconds)
    spread(f"entries(query), {len(QUERIES)} queries", times)
    library.close()
    return True


def bench_pane(folder: Path) -> bool:
    from PySide6 import QtCore, QtWidgets

    from app.capture import CaptureController
    from app.library import COLUMNS, LibraryPane
    from app.settings import Settings

    app = QtWidgets.QApplication.instance() or QtWidgets.QApplication([])
    # The offscreen platform says this of every window (tooltips, the pane): not a finding.
    QtCore.qInstallMessageHandler(
        lambda kind, context, text: None if "propagateSizeHints" in text else print(text))
    print(f"Library pane (Qt platform {app.platformName()})")
    settings = Settings(QtCore.QSettings(str(folder.parent / "bench-settings.ini"),
                                         QtCore.QSettings.Format.IniFormat))
    controller = CaptureController(settings, output_dir=folder)
    painted = []

    class Watch(QtCore.QObject):
        def eventFilter(self, obj, event):
            if event.type() == QtCore.QEvent.Type.Paint and not painted:
                painted.append(time.perf_counter())
            return False

    watch = Watch()
    start = time.perf_counter()
    pane = LibraryPane(controller, settings)
    pane.table.viewport().installEventFilter(watch)
    filled = time.perf_counter()
    pane.resize(1200, 500)
    pane.show()
    while not painted and time.perf_counter() - start < 30:
        app.processEvents()
    ok = line(f"pane built, model filled ({pane.model.rowCount()} rows)", filled - start)
    ok &= line("pane open: built, shown and first paint", painted[0] - start, OPEN_TARGET_S)
    while pane.refreshing and time.perf_counter() - start < 600:
        app.processEvents()
    line("  then its background refresh done", time.perf_counter() - start)

    times = []
    for query in QUERIES:
        t0 = time.perf_counter()
        pane.search.setText(query)
        app.processEvents()  # the table repainted with the rows found
        times.append(time.perf_counter() - t0)
    ok &= spread(f"search box, {len(QUERIES)} queries", times, SEARCH_TARGET_S)
    slowest = sorted(zip(times, QUERIES), reverse=True)[:3]
    print("    slowest: " + ", ".join(f"{q!r} {t * 1000:.0f} ms" for t, q in slowest))
    pane.search.setText("")
    sorts = []
    for column in range(len(COLUMNS)):
        for order in (QtCore.Qt.SortOrder.AscendingOrder, QtCore.Qt.SortOrder.DescendingOrder):
            t0 = time.perf_counter()
            pane.table.sortByColumn(column, order)
            app.processEvents()
            sorts.append(time.perf_counter() - t0)
    spread(f"sort by a header ({len(COLUMNS)} columns x 2)", sorts)
    pane.shutdown()
    while pane.refreshing or pane.busy_with_task:
        app.processEvents()
    pane.close()
    controller.shutdown()
    return ok


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--takes", type=int, default=10_000, help="how many takes (10,000)")
    parser.add_argument("--dir", type=Path, help="where to generate them (a temporary folder)")
    args = parser.parse_args(argv)
    base = Path(tempfile.mkdtemp(prefix="bench-library-", dir=args.dir))
    folder = base / "takes"
    folder.mkdir()
    try:
        print(f"{args.takes} takes in {folder}")
        seconds = generate(folder, args.takes)
        print(f"  generated in {seconds:.1f} s "
              f"({sum(p.stat().st_size for p in folder.iterdir()) / 2**20:.0f} MB)")
        ok = bench_catalogue(folder)
        ok &= bench_pane(folder)
    finally:
        shutil.rmtree(base, ignore_errors=True)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())

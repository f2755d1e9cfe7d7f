"""Batch export: names, the manifest, resume, conflicts, cancel, worker failures, the CLI."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from pathlib import Path

import pytest

from app import cli
from convert.errors import OutputExists
from convert.pipeline import convert_to_bvh_files
from kinect.library import Library
from kinect.library import journal as journals
from kinect.library.export import (CONFLICT, DONE, INDEX_NAME, MANIFEST_NAME, NEW, plan_export,
                                   run_export)
from kinect.recordings import open_recording
from resources import DEMO_TAKE
from tests.export_fixtures import JOTA, SALSA, recorded, takes  # noqa: F401 (fixtures)


def _sums(folder: Path) -> dict[str, str]:
    lines = (folder / MANIFEST_NAME).read_text(encoding="utf-8").splitlines()
    return {line[66:]: line[:64] for line in lines}


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _stamps(folder: Path) -> dict[str, int]:
    return {p.name: p.stat().st_mtime_ns for p in folder.iterdir()}


def test_export_every_format_named_checksummed_and_recorded(tmp_path, takes):
    out = tmp_path / "out"
    plan = plan_export(takes, out)
    jota, salsa = JOTA, SALSA
    expected = {f"{jota}.bvh", f"{jota}.csv", f"{jota}.c3d", f"{jota}.ktake",
                f"{salsa}_dancer1.bvh", f"{salsa}_dancer2.bvh", f"{salsa}.csv", f"{salsa}.c3d",
                f"{salsa}.ktake"}
    assert {f.name for f in plan.files} == expected and plan.count(NEW) == 9
    messages = []
    result = run_export(plan, workers=2, progress=lambda d, t, m: messages.append((d, t, m)))
    assert result.failed == [] and not result.cancelled
    assert {p.name for p in result.written} == expected and result.skipped == []
    assert messages[-1][:2] == (8, 8)  # 4 formats of 2 takes
    # SHA256SUMS in sha256sum's format names every file with its checksum.
    sums = _sums(out)
    assert set(sums) == expected
    assert all(sums[name] == _digest(out / name) for name in expected)
    assert (out / MANIFEST_NAME).read_text().splitlines()[0][64:66] == "  "
    # The raw copy is the take itself, byte for byte.
    assert (out / f"{jota}.ktake").read_bytes() == takes[0].read_bytes()
    # Each export's checksum is in its take's journal, and the library verifies it.
    recorded = {Path(r.path).name: r.kind for r in journals.read(takes[0]).files.values()}
    assert {n: k for n, k in recorded.items() if n != takes[0].name} == {
        f"{jota}.bvh": "bvh", f"{jota}.csv": "csv", f"{jota}.c3d": "c3d", f"{jota}.ktake": "raw"}
    with Library(takes[0].parent) as library:
        report = library.verify()
        assert not report.changed and not report.missing
        assert {p.name for p in report.ok} >= expected


def test_bvh_is_todays_conversion_with_the_settings_given(tmp_path, takes):
    options = {"units": "m", "fps": 25.0, "rotation_order": "XYZ"}
    plan = plan_export(takes[1:], tmp_path / "out", formats=["bvh"], clean=False,
                       bvh_options=options)
    run_export(plan, workers=1)
    direct = tmp_path / "direct"
    direct.mkdir()
    stem = plan.jobs[0].stem
    convert_to_bvh_files(open_recording(takes[1]), direct, name=stem, clean=False, **options)
    for f in plan.files:
        assert f.path.read_bytes() == (direct / f.path.name).read_bytes()


def test_resume_writes_only_what_is_missing(tmp_path, takes):
    out = tmp_path / "out"
    run_export(plan_export(takes, out, formats=["csv", "raw"]), workers=1)
    gone = out / "Jota de Calanda take 3.csv"
    gone.unlink()
    stamps = _stamps(out)
    plan = plan_export(takes, out, formats=["csv", "raw"])
    assert {f.name: f.status for f in plan.files if f.status != DONE} == {gone.name: NEW}
    result = run_export(plan, workers=1)
    assert result.written == [gone] and len(result.skipped) == 3
    own = (MANIFEST_NAME, INDEX_NAME)
    assert all(_stamps(out)[n] == t for n, t in stamps.items() if n not in own)
    assert _sums(out)[gone.name] == _digest(gone)


def test_a_changed_export_is_a_conflict_refused_before_anything_is_written(tmp_path, takes):
    out = tmp_path / "out"
    run_export(plan_export(takes, out, formats=["csv", "c3d"]), workers=1)
    changed = out / "Jota de Calanda take 3.csv"
    data = bytearray(changed.read_bytes())
    data[100] ^= 1
    changed.write_bytes(bytes(data))
    (out / "Jota de Calanda take 3.c3d").unlink()
    plan = plan_export(takes, out, formats=["csv", "c3d"])
    [conflict] = plan.conflicts
    assert conflict.path == changed and "changed since it was exported" in conflict.reason
    with pytest.raises(OutputExists) as info:
        run_export(plan, workers=1)
    assert str(changed) in str(info.value) and "\n" not in str(info.value)
    assert not (out / "Jota de Calanda take 3.c3d").exists()  # nothing written
    result = run_export(plan, force=True, workers=1)
    assert sorted(p.name for p in result.written) == ["Jota de Calanda take 3.c3d",
                                                      "Jota de Calanda take 3.csv"]
    assert _sums(out)[changed.name] == _digest(changed)
    assert plan_export(takes, out, formats=["csv", "c3d"]).count(DONE) == 4


def test_a_file_not_ours_and_other_settings_are_conflicts(tmp_path, takes):
    out = tmp_path / "out"
    out.mkdir()
    (out / "Jota de Calanda take 3.ktake").write_text("someone else's")
    plan = plan_export(takes[:1], out, formats=["raw"])
    assert plan.conflicts[0].reason == "exists and was not written by an export to this folder"
    with pytest.raises(OutputExists):
        run_export(plan, workers=1)
    assert (out / "Jota de Calanda take 3.ktake").read_text() == "someone else's"
    # "Skip those": the rest is exported, the file in the way kept.
    both = plan_export(takes[:1], out, formats=["raw", "csv"]).without_conflicts()
    assert [p.name for p in run_export(both, workers=1).written] == ["Jota de Calanda take 3.csv"]
    assert (out / "Jota de Calanda take 3.ktake").read_text() == "someone else's"
    run_export(plan_export(takes[:1], out, formats=["bvh"], clean=False), workers=1)
    again = plan_export(takes[:1], out, formats=["bvh"], clean=True)
    assert [f.reason for f in again.files] == ["was exported with other settings"]


def test_cancel_keeps_what_is_done_and_a_rerun_finishes(tmp_path, takes):
    out = tmp_path / "out"
    plan = plan_export(takes, out, formats=["csv", "c3d", "raw"])
    done = []
    result = run_export(plan, workers=1, progress=lambda d, t, m: done.append(d),
                        cancelled=lambda: max(done) >= 1)
    assert result.cancelled and len(result.written) == 1 and result.failed == []
    first = result.written[0]
    assert set(_sums(out)) == {first.name}
    again = plan_export(takes, out, formats=["csv", "c3d", "raw"])
    assert [f.path for f in again.files if f.status == DONE] == [first]
    rest = run_export(again, workers=2)
    assert len(rest.written) == 5 and rest.skipped == [first] and not rest.cancelled


def test_an_unreadable_take_fails_alone(tmp_path, takes):
    bad = takes[0].parent / "bad.ktake"
    bad.write_bytes(b"KTAKE\r\n\x1a" + b"\xff" * 100)
    out = tmp_path / "out"
    plan = plan_export([bad, *takes], out, formats=["csv", "raw"])
    assert len(plan.failed) == 1 and str(bad) in plan.failed[0]
    result = run_export(plan, workers=2)
    assert len(result.written) == 4
    [line] = result.failed
    assert str(bad) in line and "\n" not in line


def test_a_take_damaged_after_planning_fails_in_its_worker(tmp_path, takes):
    out = tmp_path / "out"
    plan = plan_export(takes, out, formats=["csv", "c3d"])
    data = bytearray(takes[1].read_bytes())
    data[20:40] = b"\x00" * 20  # the header: no longer a take
    takes[1].write_bytes(bytes(data))
    result = run_export(plan, workers=2)
    assert sorted(p.name for p in result.written) == ["Jota de Calanda take 3.c3d",
                                                      "Jota de Calanda take 3.csv"]
    assert len(result.failed) == 2
    assert all(str(takes[1]) in line and "\n" not in line for line in result.failed)
    assert sorted(line.split(":")[0] for line in result.failed) == ["c3d", "csv"]


def test_two_takes_one_title_get_distinct_names_case_aside(tmp_path, takes):
    folder = takes[0].parent
    for name, title in (("x.ktake", "Salsa"), ("y.ktake", "salsa")):
        shutil.copy(DEMO_TAKE, folder / name)
        with Library(folder) as library:
            library.edit(folder / name, {"title": title, "take_number": 1})
    plan = plan_export([folder / "x.ktake", folder / "y.ktake"], tmp_path / "out", formats=["raw"])
    assert [f.name for f in plan.files] == ["Salsa take 1.ktake", "salsa take 1-2.ktake"]
    # Later, another take of that title does not take over the first one's files.
    run_export(plan_export([folder / "x.ktake"], tmp_path / "out", formats=["raw"]), workers=1)
    later = plan_export([folder / "y.ktake"], tmp_path / "out", formats=["raw"])
    assert [(f.name, f.status) for f in later.files] == [("salsa take 1-2.ktake", NEW)]


def test_a_title_that_climbs_stays_inside_the_folder(tmp_path, takes):
    folder = takes[0].parent
    with Library(folder) as library:
        library.edit(takes[1], {"title": "../../x"})
    out = tmp_path / "deep" / "out"
    result = run_export(plan_export(takes[1:], out, formats=["csv", "bvh"]), workers=1)
    assert len(result.written) == 3
    for path in result.written:
        assert path.resolve().parent == out.resolve()
        assert path.name.startswith("_.._x")


def test_an_export_never_replaces_its_own_take(tmp_path):
    take = tmp_path / "walk take 1.ktake"
    shutil.copy(DEMO_TAKE, take)
    with Library(tmp_path) as library:
        library.edit(take, {"title": "walk", "take_number": 1})
    plan = plan_export([take], tmp_path, formats=["raw", "csv"])
    assert len(plan.failed) == 1 and "replace the take itself" in plan.failed[0]
    run_export(plan, force=True, workers=1)
    assert take.read_bytes() == DEMO_TAKE.read_bytes()


def test_bad_options_raise_at_once(tmp_path, takes):
    from convert.errors import ConvertError
    from kinect.errors import KinectError

    with pytest.raises(KinectError, match="unknown export format fbx"):
        plan_export(takes, tmp_path, formats=["csv", "fbx"])
    with pytest.raises(ConvertError, match="units"):
        plan_export(takes, tmp_path, bvh_options={"units": "furlong"})
    with pytest.raises(KinectError, match="workers"):
        run_export(plan_export(takes, tmp_path / "o", formats=["raw"]), workers=0)


def test_sha256sums_damaged_lines_mean_not_ours(tmp_path, takes):
    out = tmp_path / "out"
    run_export(plan_export(takes[:1], out, formats=["raw"]), workers=1)
    manifest = out / MANIFEST_NAME
    manifest.write_text("garbage\n" + manifest.read_text().replace("  ", "  ../"))
    plan = plan_export(takes[:1], out, formats=["raw"])
    assert [f.status for f in plan.files] == [CONFLICT]
    index = json.loads((out / INDEX_NAME).read_text())
    assert list(index["files"]) == ["Jota de Calanda take 3.ktake"]


# -- the command line -----------------------------------------------------------------------

def _main(argv: list[str], monkeypatch) -> int:
    """``dancecap ...``, with the export command registered if cli.py does not yet."""
    from app.cli_export import add_parser

    build = cli.build_parser

    def build_with_export():
        parser = build()
        sub = next(a for a in parser._actions if a.dest == "command")
        if "export" not in sub.choices:
            add_parser(sub)
        return parser

    monkeypatch.setattr(cli, "build_parser", build_with_export)
    return cli.main(argv)


def test_cli_export_summary_resume_and_conflict(tmp_path, takes, monkeypatch, capsys):
    out = tmp_path / "out"
    args = ["export", *map(str, takes), "--to", str(out), "--format", "csv,raw", "--workers", "1"]
    assert _main(args, monkeypatch) == 0
    err = capsys.readouterr().err.splitlines()
    assert err[0] == "[0/4] exporting 4 files on 1 worker process(es)"
    assert err[-1] == f"exported to {out}: 4 written, 0 skipped (already done), 0 failed"
    assert _main(args, monkeypatch) == 0
    last = capsys.readouterr().err.splitlines()[-1]
    assert last.endswith("0 written, 4 skipped (already done), 0 failed")
    csv_file = out / "Jota de Calanda take 3.csv"
    csv_file.write_text("edited by hand\n")
    assert _main(args, monkeypatch) == 2
    err = capsys.readouterr().err.strip()
    assert err == (f"dancecap: {csv_file}: changed since it was exported (its SHA-256 differs) "
                   "(use --force to replace it)")
    assert csv_file.read_text() == "edited by hand\n"
    assert _main(args + ["--force"], monkeypatch) == 0
    assert "1 written, 3 skipped" in capsys.readouterr().err


def test_cli_export_failure_exit_1_and_query(tmp_path, takes, monkeypatch, capsys):
    bad = takes[0].parent / "bad.ktake"
    bad.write_bytes(b"not a take")
    out = tmp_path / "out"
    code = _main(["export", str(bad), "dancer:ana", "--library", str(takes[0].parent),
                  "--to", str(out), "--format", "raw", "--workers", "1"], monkeypatch)
    err = capsys.readouterr().err.splitlines()
    assert code == 1
    [failed] = [line for line in err if line.startswith("dancecap: failed: ")]
    assert str(bad) in failed
    assert err[-1].endswith("1 written, 0 skipped (already done), 1 failed")
    assert os.listdir(out) and (out / "Jota de Calanda take 3.ktake").exists()


def test_cli_export_usage_errors(tmp_path, takes, monkeypatch, capsys):
    for args, said in ((["--format", "fbx", "--to", str(tmp_path)], "unknown format fbx (choose"),
                       (["--workers", "0", "--to", str(tmp_path)], "from 1, not '0'"),
                       ([], "one of the arguments --to --bag is required")):
        with pytest.raises(SystemExit) as info:
            _main(["export", str(takes[0]), *args], monkeypatch)
        assert info.value.code == 2 and said in capsys.readouterr().err
    assert _main(["export", "nothing:matches", "--library", str(takes[0].parent), "--to",
                  str(tmp_path / "o")], monkeypatch) == 2
    assert "no take in the library" in capsys.readouterr().err


def test_a_conversion_cancelled_between_dancers_keeps_the_first(tmp_path, takes, monkeypatch):
    """In the worker: cancel once dancer 1's file is whole; dancer 2 is never written, and
    dancer 1 is reported written (so a rerun finds it done)."""
    from kinect.library import export

    plan = plan_export(takes[1:], tmp_path / "out", formats=["bvh"])
    job = plan.jobs[0]
    first, second = (f.path for f in job.files)

    class FirstFileWritten:
        def is_set(self) -> bool:
            return first.exists()

    monkeypatch.setattr(export, "_cancel_event", FirstFileWritten())
    (tmp_path / "out").mkdir()
    outcome = export._run_task(export._Task(
        take=str(job.take), format="bvh", stem=job.stem, folder=str(tmp_path / "out"),
        paths=(str(first), str(second)), overwrite=False, clean=False,
        bvh_options=dict(plan.bvh_options), recorded_sha256=None, software="dancecap"))
    assert outcome.cancelled and outcome.error is None
    assert outcome.written == [(str(first), _digest(first), first.stat().st_size)]
    assert not second.exists()


def test_the_raw_export_and_the_bag_carry_the_takes_videos(tmp_path):
    """The original recording is the take and the sensor's video beside it."""
    import bagit

    from kinect.library import record_written
    from kinect.library.bag import make_bag
    from kinect.video import VideoRecorder, video_path
    from tests.video_fixtures import ImageFeed, code_image, image

    folder = tmp_path / "takes"
    folder.mkdir()
    take = folder / "duet.ktake"
    shutil.copy(DEMO_TAKE, take)
    feed = ImageFeed(live=False, camera=None)
    video = VideoRecorder(feed, take, "color")
    video.start()
    for i in range(30):
        feed.deliver(image("color", i, 100.0 + i / 30, code_image("color", i)))
    video.stop()
    assert video.error is None and video.path == video_path(take, "color")
    record_written(take, video.path, "video")
    plan = plan_export([take], tmp_path / "out", formats=["raw"])
    [job] = plan.jobs
    names = [f.name for f in job.files]
    assert len(names) == 2 and names[1] == names[0][:-len(".ktake")] + ".color.mp4"
    result = run_export(plan, workers=1)
    assert result.failed == [] and len(result.written) == 2
    assert (tmp_path / "out" / names[1]).read_bytes() == video.path.read_bytes()
    bag = make_bag([take], tmp_path / "bag", formats=["raw"], workers=1)
    assert any(p.name.endswith(".color.mp4") for p in (bag / "data").rglob("*"))
    bagit.Bag(str(bag)).validate()
    # A video changed since it was recorded is exported as it is, and said.
    with open(video.path, "r+b") as f:
        f.seek(-10, os.SEEK_END)
        f.write(b"x")
    again = run_export(plan_export([take], tmp_path / "out2", formats=["raw"]), workers=1)
    assert any("no longer matches" in w and "color.mp4" in w for w in again.warnings)

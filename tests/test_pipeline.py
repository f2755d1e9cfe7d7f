"""The conversion pipeline's steps: progress, cancel between dancers, never clobbering, messages."""

from __future__ import annotations

import re
import threading
from pathlib import Path

import numpy as np
import pytest

from convert import pipeline
from convert.bvh import read_bvh
from convert.errors import ConvertError, OutputExists
from convert.pipeline import Cancelled, convert_steps, convert_to_bvh_files, output_paths
from kinect.take import open_take
from resources import DEMO_TAKE

CONVERT_DIR = Path(pipeline.__file__).parent


@pytest.fixture(scope="module")
def duet():
    """The two-dancer demo take."""
    return open_take(DEMO_TAKE).motion


def run_steps(generator):
    """All the steps of a convert_steps generator, and its return value."""
    steps = []
    while True:
        try:
            steps.append(next(generator))
        except StopIteration as stop:
            return steps, stop.value


def test_steps_come_before_each_solve_and_write_and_return_the_files(duet, tmp_path):
    steps, results = run_steps(convert_steps(duet, tmp_path, name="duet", units="m", clean=False))
    assert steps == [(0.0, "solving dancer 1 of 2"), (0.25, "writing duet_dancer1.bvh"),
                     (0.5, "solving dancer 2 of 2"), (0.75, "writing duet_dancer2.bvh"),
                     (1.0, "done")]
    assert [r.path for r in results] == [tmp_path / "duet_dancer1.bvh", tmp_path / "duet_dancer2.bvh"]
    for r in results:
        assert read_bvh(r.path).n_frames == r.frames > 0 and r.cleanup is None


def test_with_cleanup_all_dancers_are_cleaned_first_on_one_floor(duet, tmp_path):
    steps, results = run_steps(convert_steps(duet, tmp_path, name="duet", units="m", clean=True))
    assert steps == [(0.0, "cleaning up the motion"), (0.2, "solving dancer 1 of 2"),
                     (0.4, "writing duet_dancer1.bvh"), (0.6, "solving dancer 2 of 2"),
                     (0.8, "writing duet_dancer2.bvh"), (1.0, "done")]
    assert [r.body for r in results] == [0, 1]
    reports = [r.cleanup for r in results]
    assert all(report is not None and report.summary() for report in reports)
    # One floor for the couple: both were levelled by the same change of frame.
    np.testing.assert_allclose(reports[0].frame_change, reports[1].frame_change)


def test_nothing_is_written_before_the_first_step_is_asked_for(duet, tmp_path):
    steps = convert_steps(duet, tmp_path, name="duet")
    assert list(tmp_path.iterdir()) == []
    assert next(steps) == (0.0, "cleaning up the motion")
    steps.close()
    assert list(tmp_path.iterdir()) == []


def test_closing_the_generator_between_dancers_keeps_the_first_file_only(duet, tmp_path):
    steps = convert_steps(duet, tmp_path, name="duet")
    for fraction, what in steps:
        if what == "solving dancer 2 of 2":
            steps.close()
    first = tmp_path / "duet_dancer1.bvh"
    assert sorted(tmp_path.iterdir()) == [first]
    assert read_bvh(first).n_frames == duet.n_frames


def test_cancel_between_dancers_leaves_the_first_file_complete_and_no_second(duet, tmp_path):
    cancel = threading.Event()
    seen = []

    def progress(fraction, what):
        seen.append(what)
        if what == "solving dancer 2 of 2":
            cancel.set()

    with pytest.raises(Cancelled):
        convert_to_bvh_files(duet, tmp_path, name="duet", progress=progress, cancel=cancel)
    assert seen == ["cleaning up the motion", "solving dancer 1 of 2", "writing duet_dancer1.bvh",
                    "solving dancer 2 of 2"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["duet_dancer1.bvh"]
    assert read_bvh(tmp_path / "duet_dancer1.bvh").n_frames == duet.n_frames


def test_cancel_before_writing_leaves_no_file(duet, tmp_path):
    cancel = threading.Event()

    def progress(fraction, what):
        if what.startswith("writing"):
            cancel.set()

    with pytest.raises(Cancelled):
        convert_to_bvh_files(duet, tmp_path, name="duet", progress=progress, cancel=cancel)
    assert list(tmp_path.iterdir()) == []


def test_a_cancel_at_the_last_step_does_not_deny_the_written_files(duet, tmp_path):
    cancel = threading.Event()

    def progress(fraction, what):
        if what == "done":
            cancel.set()

    results = convert_to_bvh_files(duet, tmp_path, name="duet", units="m", progress=progress,
                                   cancel=cancel)
    assert all(r.path.is_file() for r in results) and len(results) == 2


@pytest.mark.parametrize("existing", ["duet_dancer1.bvh", "duet_dancer2.bvh"])
def test_nothing_is_written_when_any_target_exists(duet, tmp_path, existing):
    (tmp_path / existing).write_text("precious")
    for run in (lambda: convert_to_bvh_files(duet, tmp_path, name="duet"),
                lambda: run_steps(convert_steps(duet, tmp_path, name="duet"))):
        with pytest.raises(OutputExists) as info:
            run()
        assert info.value.message == "already exists"
        assert info.value.path == str(tmp_path / existing)
        assert str(info.value) == f"{tmp_path / existing}: already exists"
        assert [p.name for p in tmp_path.iterdir()] == [existing]
        assert (tmp_path / existing).read_text() == "precious"


def test_overwrite_replaces_every_target(duet, tmp_path):
    (tmp_path / "duet_dancer2.bvh").write_text("old")
    results = convert_to_bvh_files(duet, tmp_path, name="duet", overwrite=True)
    assert [read_bvh(r.path).n_frames for r in results] == [duet.n_frames] * 2


def test_output_paths_for_a_file_and_a_folder(tmp_path):
    assert output_paths(tmp_path / "x.bvh", "take", 1) == [tmp_path / "x.bvh"]
    assert output_paths(tmp_path / "x.BVH", "take", 2) == [tmp_path / "x_dancer1.bvh",
                                                            tmp_path / "x_dancer2.bvh"]
    assert output_paths(tmp_path, "take", 1) == [tmp_path / "take.bvh"]
    assert output_paths(tmp_path / "plain", "take", 1) == [tmp_path / "plain.bvh"]
    with pytest.raises(ConvertError, match="nosuch: folder does not exist"):
        output_paths(tmp_path / "nosuch" / "x.bvh", "take", 1)


@pytest.mark.parametrize("options, fragment", [
    ({"method": "magic"}, "unknown method 'magic' (choose from exact, paper)"),
    ({"profile": "x"}, "unknown profile 'x'"),
    ({"units": "ft"}, "unknown units 'ft' (choose from cm, m)"),
    ({"fps": 0.0}, "the frame rate must be positive"),
    ({"rotation_order": "XXY"}, "rotation order must be one of XYZ, XZY, YXZ, YZX, ZXY, ZYX"),
])
def test_bad_options_fail_before_any_step(duet, tmp_path, options, fragment):
    with pytest.raises(ConvertError) as info:
        next(convert_steps(duet, tmp_path, **options))
    assert fragment in str(info.value)
    assert list(tmp_path.iterdir()) == []


def test_the_choices_are_exported_once():
    from convert.profiles import PROFILES
    from convert.rotations import ROTATION_ORDERS

    assert pipeline.METHODS == ("exact", "paper")
    assert pipeline.UNITS == ("cm", "m")
    assert pipeline.PROFILES is PROFILES and pipeline.ROTATION_ORDERS is ROTATION_ORDERS
    assert set(pipeline.__all__) >= {"METHODS", "PROFILES", "UNITS", "ROTATION_ORDERS"}


def test_no_convert_message_names_a_command_line_flag():
    # The CLI adds its own hints; the app's users have no flags.
    flag = re.compile(r"""(["'])(?:(?!\1).)*\s--[a-z](?:(?!\1).)*\1""")
    for path in sorted(CONVERT_DIR.glob("*.py")):
        text = path.read_text()
        code = re.sub(r'"""(?:.|\n)*?"""', "", text)  # docstrings may show a command line
        found = [m.group(0) for m in flag.finditer(code)]
        assert not found, f"{path.name}: {found}"

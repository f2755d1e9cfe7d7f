"""The preview pane: the BVH's pose beside and over the raw joints, with per-joint errors (GL);
who is who in the table, the paper method's warning, the redraw after an export, the layout."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

pytest.importorskip("PySide6")
pytest.importorskip("pyqtgraph")

from PySide6 import QtCore, QtWidgets  # noqa: E402

from app.palette import body_hex  # noqa: E402
from app.preview import PAPER_WARNING, RAW, RECONSTRUCTED, PreviewPane  # noqa: E402
from convert.bvh import read_bvh  # noqa: E402
from convert.pipeline import convert_to_bvh_files  # noqa: E402
from convert.reconstruct import BvhReconstruction  # noqa: E402
from kinect.recordings import open_recording  # noqa: E402
from resources import DEMO_TAKE  # noqa: E402


@pytest.fixture(scope="module")
def demo():
    return open_recording(DEMO_TAKE)


@pytest.fixture(scope="module")
def demo_bvh(demo, tmp_path_factory):
    out = tmp_path_factory.mktemp("bvh")
    return [r.path for r in convert_to_bvh_files(demo, out, name="demo", clean=False)]


@pytest.fixture
def pane(qtbot, gl_required):
    pane = PreviewPane()
    qtbot.addWidget(pane)
    pane.resize(1100, 420)
    pane.show()
    qtbot.waitExposed(pane)
    return pane


def _visible(view, name: str) -> bool:
    layer = view._layers.get(name)
    return layer is not None and layer.joints.visible()


def _table(pane) -> list[tuple[str, str, str]]:
    t = pane.table
    return [tuple(t.item(r, c).text() for c in range(3)) for r in range(t.rowCount())]


def test_recorded_take_shows_both_skeletons_with_small_errors(qtbot, pane, demo, demo_bvh):
    pane.set_recorded(demo, demo_bvh)
    assert pane.last_error is None
    all_errors = []
    for i in (0, 150, 300, demo.n_frames - 1):
        pane.show_recorded(i)
        assert _visible(pane.raw_view, RAW) and _visible(pane.reconstructed_view, RECONSTRUCTED)
        assert RECONSTRUCTED not in pane.raw_view.layer_names()
        rows = _table(pane)
        assert len(rows) == 2 * len(demo.joint_set)
        assert {(d, j) for d, j, _ in rows} == {(d, j) for d in ("Dancer 1", "Dancer 2")
                                                for j in demo.joint_set.names}
        errors_mm = [float(e) for _, _, e in rows]
        assert errors_mm == sorted(errors_mm, reverse=True)
        all_errors += errors_mm
    print(f"preview error on the demo take: mean {np.mean(all_errors):.1f} mm, "
          f"max {np.max(all_errors):.1f} mm")
    assert np.mean(all_errors) < 30 and np.max(all_errors) < 150
    # What is compared is the BVH frame at the motion frame's time.
    i = 333
    pane.show_recorded(i)
    rec = BvhReconstruction.from_bvh(read_bvh(demo_bvh[1]), demo.joint_set)
    k = rec.frame_at(demo.times_s[i] - demo.times_s[0])
    assert k == round((demo.times_s[i] - demo.times_s[0]) * 30)
    expected = np.linalg.norm(demo.positions_m[i, 1] - rec.positions_m[k], axis=-1)
    np.testing.assert_allclose(pane.errors_m[1], expected, rtol=1e-5)


def test_overlay_draws_both_layers_in_the_left_view(qtbot, pane, demo, demo_bvh):
    pane.set_recorded(demo, demo_bvh)
    pane.show_recorded(200)
    pane.set_overlay(True)
    assert _visible(pane.raw_view, RAW) and _visible(pane.raw_view, RECONSTRUCTED)
    assert RECONSTRUCTED not in pane.reconstructed_view.layer_names()
    assert not pane.reconstructed_view.isVisible()
    pane.show_recorded(201)
    assert _visible(pane.raw_view, RECONSTRUCTED)
    pane.set_overlay(False)
    assert RECONSTRUCTED not in pane.raw_view.layer_names()
    assert _visible(pane.reconstructed_view, RECONSTRUCTED)
    assert pane.reconstructed_view.isVisible()


def test_a_bvh_that_does_not_fit_is_reported_and_the_raw_joints_still_show(qtbot, pane, demo, data_dir):
    other = data_dir / "cmu-bvh-subject131" / "131_01.bvh"
    pane.set_recorded(demo, [other])
    assert pane.last_error is not None and str(other) in pane.last_error
    assert "\n" not in pane.last_error
    pane.show_recorded(10)
    assert _visible(pane.raw_view, RAW)
    assert not _visible(pane.reconstructed_view, RECONSTRUCTED)
    assert pane.table.rowCount() == 0


def test_live_frames_are_solved_after_the_warm_up(qtbot, pane, demo):
    pane.set_joint_set(demo.joint_set)
    for i in range(40):
        pane.show_live(demo.frame(i))
        qtbot.waitUntil(lambda: pane._live_frame is None, timeout=2000)
    assert _visible(pane.raw_view, RAW) and _visible(pane.reconstructed_view, RECONSTRUCTED)
    assert pane.table.rowCount() == 2 * len(demo.joint_set)
    errors = pane.errors_m[np.isfinite(pane.errors_m)]
    print(f"live preview error: mean {1000 * errors.mean():.1f} mm, max {1000 * errors.max():.1f} mm")
    assert errors.mean() < 0.03


def _dancer_cells(pane) -> list[tuple[str, str]]:
    """(text, colour) of the Dancer column."""
    t = pane.table
    return [(t.item(r, 0).text(), t.item(r, 0).foreground().color().name()) for r in range(t.rowCount())]


def test_the_table_names_and_colours_each_dancer(qtbot, pane, demo, demo_bvh):
    named = dataclasses.replace(demo, meta={**demo.meta, "body_names": ["Ana", ""]})
    pane.set_recorded(named, demo_bvh)
    pane.show_recorded(120)
    cells = set(_dancer_cells(pane))
    assert cells == {("Ana", body_hex(0)), ("Dancer 2", body_hex(1))}
    # The column is wide enough for the longest label.
    metrics = pane.table.fontMetrics()
    assert pane.table.columnWidth(0) >= metrics.horizontalAdvance("Dancer 2")


def test_live_names_are_used_until_a_recording_brings_its_own(qtbot, pane, demo, demo_bvh,
                                                             monkeypatch):
    told = {pane.raw_view: [], pane.reconstructed_view: []}
    for view, calls in told.items():
        monkeypatch.setattr(view, "set_body_names",
                            lambda names, _view=view, _calls=calls: (
                                _calls.append(list(names)), type(_view).set_body_names(_view, names)))
    pane.set_joint_set(demo.joint_set)
    pane.set_body_names(["", "Ben"])
    assert all(calls[-1] == ["", "Ben"] for calls in told.values())
    for i in range(35):
        pane.show_live(demo.frame(i))
        qtbot.waitUntil(lambda: pane._live_frame is None, timeout=2000)
    assert set(_dancer_cells(pane)) == {("Dancer 1", body_hex(0)), ("Ben", body_hex(1))}
    # Renaming redraws the table at once.
    pane.set_body_names(["Ana", "Ben"])
    assert set(_dancer_cells(pane)) == {("Ana", body_hex(0)), ("Ben", body_hex(1))}
    # A recording under review brings its own names, to the table and both views.
    named = dataclasses.replace(demo, meta={**demo.meta, "body_names": ["Cleo", "Dan"]})
    pane.set_recorded(named, demo_bvh)
    assert set(_dancer_cells(pane)) == {("Cleo", body_hex(0)), ("Dan", body_hex(1))}
    assert all(calls[-1] == ["Cleo", "Dan"] for calls in told.values())
    # Back to live frames: the live names again.
    pane.show_live(demo.frame(40))
    assert all(calls[-1] == ["Ana", "Ben"] for calls in told.values())


def test_new_files_for_the_shown_take_redraw_at_once(qtbot, pane, demo, demo_bvh):
    # As after an export: the take was shown without BVH files, then gets them.
    pane.set_recorded(demo, [])
    pane.show_recorded(200)
    assert _visible(pane.raw_view, RAW) and pane.table.rowCount() == 0
    pane.set_recorded(demo, demo_bvh)  # no show_recorded: nothing else would redraw
    assert _visible(pane.raw_view, RAW) and _visible(pane.reconstructed_view, RECONSTRUCTED)
    assert pane.table.rowCount() == 2 * len(demo.joint_set)
    drawn = pane.errors_m.copy()
    pane.show_recorded(200)
    np.testing.assert_array_equal(drawn, pane.errors_m)  # frame 200, not the first
    pane.show_recorded(0)
    assert not np.array_equal(drawn, pane.errors_m, equal_nan=True)


def test_the_paper_method_is_flagged(qtbot, pane):
    assert not pane.method_warning.isVisibleTo(pane)
    pane.set_method("paper")
    assert pane.method == "paper"
    assert pane.method_warning.isVisible() and PAPER_WARNING in pane.method_warning.text()
    assert "background" in pane.method_warning.styleSheet()
    pane.set_method("exact")
    assert not pane.method_warning.isVisibleTo(pane)
    with pytest.raises(ValueError, match="unknown method 'fast'"):
        pane.set_method("fast")
    flagged = PreviewPane(method="paper")
    qtbot.addWidget(flagged)
    assert flagged.method_warning.isVisibleTo(flagged)


def _heights(pane) -> tuple[int, int]:
    QtWidgets.QApplication.processEvents()
    views, errors = pane.split.sizes()
    return views, errors


def test_the_table_gives_way_before_the_views(qtbot, pane):
    views, errors = _heights(pane)  # as first shown
    assert views >= 2 * errors - 2
    pane.resize(900, 700)
    qtbot.waitUntil(lambda: pane.height() == 700, timeout=2000)
    views, errors = _heights(pane)
    assert views > 2 * errors
    # Growing gives the room to the views.
    pane.resize(900, 900)
    qtbot.waitUntil(lambda: pane.height() == 900, timeout=2000)
    bigger_views, same_errors = _heights(pane)
    assert bigger_views >= views + 190 and same_errors == errors
    # A table dragged tall gives way first when the pane shrinks.
    pane.split.setSizes([300, 600])
    pane.resize(900, 330)
    qtbot.waitUntil(lambda: pane.height() == 330, timeout=2000)
    views, errors = _heights(pane)
    assert views >= 2 * errors - 2
    assert views >= pane.raw_view.minimumHeight()
    # Down to its minimum the table keeps three rows.
    row_px = pane.table.verticalHeader().defaultSectionSize()
    assert pane.table.height() >= pane.table.horizontalHeader().height() + 3 * row_px


@pytest.mark.parametrize("bvh_cleaned", [False, True])
def test_with_a_cleaned_motion_every_layer_is_drawn_in_the_raw_frame(qtbot, pane, demo, tmp_path,
                                                                    bvh_cleaned):
    # A stand-in cleanup that only raised the take by 1 m (as levelling a floor does).
    lift = np.eye(4)
    lift[1, 3] = 1.0
    raised = dataclasses.replace(demo, positions_m=demo.positions_m + np.float32([0, 1, 0]))
    source = raised if bvh_cleaned else demo  # a BVH made with cleanup is in the raised frame
    paths = [r.path for r in convert_to_bvh_files(source, tmp_path, name="d", clean=False)]
    pane.set_recorded(demo, paths)
    cleaned = {b: raised.positions_m[:, b].astype(np.float64) for b in (0, 1)}
    pane.set_cleaned(demo, cleaned, frame_change=lift)
    pane.show_recorded(120)
    errors = pane.errors_m[np.isfinite(pane.errors_m)]
    assert errors.size and np.mean(errors) < 0.03
    assert "cleaned" in pane.raw_view.layer_names()
    assert pane.status.text().endswith("errors against the cleaned motion")

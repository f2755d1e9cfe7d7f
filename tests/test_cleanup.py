"""The cleanup package's shared plumbing: a body slot as a Track, steps in order, reports."""

from __future__ import annotations

import numpy as np
import pytest

from convert.cleanup import CleanupReport, StepReport, Track, clean_body, clean_track, track_of
from convert.errors import ConvertError
from convert.motion import NOT_TRACKED, TRACKED
from kinect.recordings import open_recording
from resources import DEMO_TAKE


@pytest.fixture(scope="module")
def demo():
    return open_recording(DEMO_TAKE)


def lift(by_m):
    """A step that raises every joint by ``by_m`` and marks frame 3."""
    def step(track):
        moved = track.positions_m + np.array([0.0, by_m, 0.0])
        return track.replace(positions_m=moved), StepReport(
            "lift", f"lifted {by_m * 100:g} cm", {"lift_m": by_m}, marks=((3, "lift"),))
    return step


def test_a_track_is_a_float64_copy_with_missing_as_nan(demo):
    track = track_of(demo, 1)
    assert track.positions_m.dtype == np.float64 and track.n_frames == demo.n_frames
    assert not np.shares_memory(track.positions_m, demo.positions_m)
    missing = track.states == NOT_TRACKED
    assert np.isnan(track.positions_m[missing]).all()
    assert np.isfinite(track.positions_m[~missing]).all()
    np.testing.assert_array_equal(track.seen, ~missing)


def test_frames_without_the_dancer_count_as_missing(demo):
    import dataclasses

    ids = demo.body_ids.copy()
    ids[10:20, 0] = 0
    track = track_of(dataclasses.replace(demo, body_ids=ids), 0)
    assert (track.states[10:20] == NOT_TRACKED).all() and np.isnan(track.positions_m[10:20]).all()


def test_shapes_are_checked(demo):
    track = track_of(demo, 0)
    with pytest.raises(ConvertError, match="needs positions_m"):
        Track(track.joint_set, track.times_s, track.positions_m[:, :5], track.states)


def test_steps_run_in_order_and_report(demo):
    cleaned, report = clean_track(track_of(demo, 0), steps=(lift(0.1), lift(0.02)))
    np.testing.assert_allclose(cleaned.positions_m, track_of(demo, 0).positions_m + [0, 0.12, 0])
    assert report.summary() == "lifted 10 cm; lifted 2 cm"
    assert report.marks == [(3, "lift"), (3, "lift")]
    assert report.figure("lift", "lift_m") == 0.1 and report.figure("none", "x", 7.0) == 7.0


def test_clean_body_gives_a_one_slot_motion_on_the_same_frames(demo):
    cleaned, report = clean_body(demo, 1, steps=(lift(0.05),))
    assert isinstance(report, CleanupReport)
    assert cleaned.n_bodies == 1 and cleaned.n_frames == demo.n_frames
    np.testing.assert_array_equal(cleaned.times_s, demo.times_s)
    seen = demo.states[:, 1] == TRACKED
    np.testing.assert_allclose(cleaned.positions_m[:, 0][seen],
                               demo.positions_m[:, 1][seen] + [0, 0.05, 0], atol=1e-6)
    np.testing.assert_array_equal(cleaned.body_ids[:, 0], demo.body_ids[:, 1])
    assert cleaned.meta == demo.meta


def test_convert_body_cleans_when_asked_and_not_otherwise(demo, monkeypatch):
    from convert import cleanup
    from convert.pipeline import convert_body

    monkeypatch.setattr(cleanup, "default_steps", lambda **_: (lift(0.3),))
    raw = convert_body(demo, 0, clean=False)
    lifted = convert_body(demo, 0, clean=True)
    assert raw.cleanup is None and lifted.cleanup.summary() == "lifted 30 cm"
    # The root rose by the step's 30 cm (the BVH is in cm).
    assert np.allclose(lifted.root_position[:, 1] - raw.root_position[:, 1], 30.0, atol=0.01)


def test_clean_must_be_a_bool():
    from convert.pipeline import check_options

    with pytest.raises(ConvertError, match="clean must be on or off"):
        check_options(method="exact", profile="kinect", units="m", fps=30, rotation_order="ZXY",
                      clean="yes")


def test_frames_cleanup_filled_keep_the_dancer_for_the_resampler(demo):
    import dataclasses

    from convert.pipeline import convert_body

    # The sensor loses the dancer for 10 frames (slot empty, id 0): a 0.37 s drop-out.
    positions, states, ids = demo.positions_m.copy(), demo.states.copy(), demo.body_ids.copy()
    positions[100:110, 0] = np.nan
    states[100:110, 0] = NOT_TRACKED
    ids[100:110, 0] = 0
    lost = dataclasses.replace(demo, positions_m=positions, states=states, body_ids=ids)
    cleaned, _ = clean_body(lost, 0)
    assert (cleaned.body_ids[100:110, 0] == demo.body_ids[99, 0]).all()
    assert np.isfinite(cleaned.positions_m[100:110, 0]).all()
    # So the resampler takes cleanup's bridge instead of holding a pose and jumping.
    converted = convert_body(lost, 0, clean=True)
    assert converted.report.held.sum() == 0 and converted.report.interpolated.sum() == 0
    assert convert_body(lost, 0, clean=False).report.interpolated.sum() > 0

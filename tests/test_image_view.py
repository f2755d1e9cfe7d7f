"""The image view: false colour, the skeleton projected onto the image, the user-map
tint, the hints, the message for a source without images, and no paint without a new
image.  A plain widget: no GL needed."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("PySide6")
pytest.importorskip("pytestqt")

from PySide6 import QtWidgets  # noqa: E402

from app.image_view import (DEPTH_FAR_MM, DEPTH_NEAR_MM, NO_IMAGE_MESSAGE, NO_READING_RGB,  # noqa: E402
                            TURBO_SPAN, USER_TINT_ALPHA, ImageCanvas, ImageView, depth_to_argb,
                            hint_lines, image_argb, overlay_on, turbo_rgb)
from app.palette import body_rgb  # noqa: E402
from app.viewport import STATE_COLORS  # noqa: E402
from convert.motion import INFERRED, TRACKED  # noqa: E402
from kinect.images import COLOR, DEPTH, CameraModel, ImageFrame  # noqa: E402
from kinect.recordings import open_recording  # noqa: E402
from kinect.replay import ReplaySource  # noqa: E402
from resources import DEMO_TAKE  # noqa: E402
from tests.image_sources import KINECT_DEPTH_CAMERA, SyntheticImageSource  # noqa: E402

CAMERA = CameraModel(640, 480, math.radians(60.0), math.radians(45.0))


def rgb_of(argb: np.ndarray) -> tuple[int, int, int]:
    value = int(argb)
    return ((value >> 16) & 0xFF, (value >> 8) & 0xFF, value & 0xFF)


@pytest.fixture(scope="module")
def demo():
    return open_recording(DEMO_TAKE)


# -- false colour ----------------------------------------------------------------------------

def test_no_reading_is_dark_grey_and_the_range_ends_are_the_maps_ends():
    depth = np.array([[0, DEPTH_NEAR_MM, DEPTH_FAR_MM, 200, 9000]], dtype=np.uint16)
    argb = depth_to_argb(depth)
    far, near = TURBO_SPAN
    assert rgb_of(argb[0, 0]) == NO_READING_RGB
    assert rgb_of(argb[0, 1]) == tuple(turbo_rgb(near))
    assert rgb_of(argb[0, 2]) == tuple(turbo_rgb(far))
    # Nearer than the range is its near colour, farther its far colour: never "no reading".
    assert argb[0, 3] == argb[0, 1] and argb[0, 4] == argb[0, 2]
    assert (argb >> 24 == 0xFF).all()  # opaque


def test_the_map_is_warm_near_and_cool_far_and_never_as_dark_as_no_reading():
    depth = np.linspace(DEPTH_NEAR_MM, DEPTH_FAR_MM, 200).astype(np.uint16)[None]
    rgb = np.array([rgb_of(v) for v in depth_to_argb(depth)[0]])
    assert rgb[0, 0] > rgb[0, 2] and rgb[-1, 2] > rgb[-1, 0]  # red near, blue far
    # Every depth in range is far from the dark grey of "no reading".
    assert np.linalg.norm(rgb - np.array(NO_READING_RGB), axis=1).min() > 100
    # A middle depth is the map's middle colour.
    mid = (DEPTH_NEAR_MM + DEPTH_FAR_MM) // 2
    x = TURBO_SPAN[1] + (TURBO_SPAN[0] - TURBO_SPAN[1]) * (mid - DEPTH_NEAR_MM) / (DEPTH_FAR_MM - DEPTH_NEAR_MM)
    assert rgb_of(depth_to_argb(np.array([[mid]], dtype=np.uint16))[0, 0]) == tuple(turbo_rgb(x))


def test_user_map_pixels_are_tinted_in_each_dancers_colour():
    depth = np.full((4, 6), 2000, dtype=np.uint16)
    users = np.zeros((4, 6), dtype=np.uint8)
    users[1, 1] = 1  # body slot 0
    users[2, 4] = 2  # body slot 1
    users[3, 5] = 7  # body slot 6: the palette wraps, as in every view
    argb = image_argb(ImageFrame(DEPTH, 0.0, 0, depth, users))
    plain = np.array(rgb_of(depth_to_argb(depth)[0, 0]), dtype=float)
    for (row, col), slot in (((1, 1), 0), ((2, 4), 1), ((3, 5), 6)):
        expected = np.rint(plain * (1 - USER_TINT_ALPHA) + np.array(body_rgb(slot)) * USER_TINT_ALPHA)
        assert rgb_of(argb[row, col]) == tuple(int(c) for c in expected)
    assert rgb_of(argb[0, 0]) == tuple(int(c) for c in plain)  # nobody there: untouched


def test_a_colour_image_shows_its_pixels_and_its_user_tint():
    pixels = np.zeros((2, 3, 3), dtype=np.uint8)
    pixels[0, 0] = (10, 200, 30)
    pixels[1, 2] = (100, 100, 100)
    users = np.zeros((2, 3), dtype=np.uint8)
    users[1, 2] = 1
    argb = image_argb(ImageFrame(COLOR, 0.0, 0, pixels, users))
    assert rgb_of(argb[0, 0]) == (10, 200, 30)
    tinted = np.rint(np.array([100.0] * 3) * (1 - USER_TINT_ALPHA)
                     + np.array(body_rgb(0)) * USER_TINT_ALPHA)
    assert rgb_of(argb[1, 2]) == tuple(int(c) for c in tinted)


def test_a_user_map_of_another_size_is_not_painted_onto_the_image():
    depth = np.full((4, 6), 2000, dtype=np.uint16)
    users = np.ones((2, 3), dtype=np.uint8)
    assert (image_argb(ImageFrame(DEPTH, 0.0, 0, depth, users)) == depth_to_argb(depth)).all()


# -- the skeleton on the image -------------------------------------------------------------------

def two_joint_skeleton(head_m, hand_m, hand_state=TRACKED):
    parents = np.array([-1, 0])
    positions = np.array([[head_m, hand_m]], dtype=np.float32)
    states = np.array([[TRACKED, hand_state]], dtype=np.int8)
    return parents, positions, states


def test_a_joint_straight_ahead_lands_on_the_image_centre_and_left_is_left():
    parents, positions, states = two_joint_skeleton((0.0, 0.0, 2.0), (0.5, 0.25, 2.0))
    overlay = overlay_on(CAMERA, parents, positions, states)
    fx, fy = CAMERA.focal_px
    np.testing.assert_allclose(overlay.joints_uv[0], (320.0, 240.0))
    # X is to the sensor's left: the image's left; Y up is up in the image.
    np.testing.assert_allclose(overlay.joints_uv[1], (320.0 - fx * 0.25, 240.0 - fy * 0.125))
    np.testing.assert_allclose(overlay.bones_uv[0], overlay.joints_uv)
    assert overlay.bone_slots.tolist() == [0]


def test_joints_take_their_tracking_states_colour_and_a_missing_one_cuts_its_bone():
    parents, positions, states = two_joint_skeleton((0.0, 0.0, 2.0), (0.5, 0.25, 2.0), INFERRED)
    overlay = overlay_on(CAMERA, parents, positions, states)
    expected = [tuple(int(round(c * 255)) for c in STATE_COLORS[s][:3]) for s in (TRACKED, INFERRED)]
    assert [tuple(c) for c in overlay.joint_rgb] == expected
    states[0, 1] = 0  # not tracked
    overlay = overlay_on(CAMERA, parents, positions, states)
    assert len(overlay.joints_uv) == 1 and len(overlay.bones_uv) == 0


def test_a_joint_behind_the_camera_is_left_out():
    parents, positions, states = two_joint_skeleton((0.0, 0.0, 2.0), (0.0, 0.0, -1.0))
    overlay = overlay_on(CAMERA, parents, positions, states)
    assert len(overlay.joints_uv) == 1 and len(overlay.bones_uv) == 0


def test_the_overlay_scales_to_an_image_of_another_size():
    parents, positions, states = two_joint_skeleton((0.0, 0.0, 2.0), (0.5, 0.25, 2.0))
    full = overlay_on(CAMERA, parents, positions, states)
    half = overlay_on(CAMERA, parents, positions, states, image_size=(320, 240))
    np.testing.assert_allclose(half.joints_uv, full.joints_uv / 2)


def test_the_canvas_maps_image_pixels_into_the_fitted_image(qtbot):
    canvas = ImageCanvas()
    qtbot.addWidget(canvas)
    canvas.resize(800, 300)  # wider than 4:3: the image is 400 x 300, centred
    canvas.show_image(ImageFrame(DEPTH, 0.0, 0, np.zeros((480, 640), dtype=np.uint16)))
    rect = canvas.image_rect()
    assert (rect.x(), rect.y(), rect.width(), rect.height()) == (200.0, 0.0, 400.0, 300.0)
    np.testing.assert_allclose(canvas.to_widget(np.array([320.0, 240.0])), (400.0, 150.0))
    np.testing.assert_allclose(canvas.to_widget(np.array([0.0, 0.0])), (200.0, 0.0))


def test_the_synthetic_images_dancers_are_under_their_projected_skeletons(demo):
    # The app's projection and the image agree: every tracked joint projected inside the
    # image falls on its own dancer's pixels of the user map.
    from tests.image_sources import render_depth

    frame = demo.frame(100)
    depth, users = render_depth(frame.positions_m, frame.states)
    overlay = overlay_on(KINECT_DEPTH_CAMERA, demo.joint_set.parents, frame.positions_m, frame.states)
    inside = KINECT_DEPTH_CAMERA.inside(overlay.joints_uv)
    u, v = overlay.joints_uv[inside].astype(int).T
    assert inside.sum() > 20
    assert (users[v, u] > 0).all()


# -- hints -----------------------------------------------------------------------------------------

def test_hint_lines_name_each_dancer_by_slot():
    assert hint_lines({1: "too close", 0: "not tracked"}) == [
        (0, "Dancer 1: not tracked"), (1, "Dancer 2: too close")]
    assert hint_lines({1: "too far"}, ["Ana", "Luis"]) == [(1, "Luis: too far")]


def test_the_view_shows_the_hints_it_is_given_for_the_frame(qtbot, demo):
    calls = []

    def hints(frame, camera):
        calls.append((frame.index, camera))
        return {1: "too close"}

    source = SyntheticImageSource(demo)
    view = ImageView(hints=hints)
    qtbot.addWidget(view)
    view.show()
    view.set_sources(source)
    view.set_body_names(["Ana", "Luis"])
    frame = demo.frame(5)
    source._deliver_image(ImageFrame(DEPTH, frame.time_s, 5, np.zeros((480, 640), np.uint16)))
    assert view.show_latest(frame, demo.joint_set.parents)
    assert calls == [(5, KINECT_DEPTH_CAMERA)]
    assert view.canvas.overlay.hints == {1: "too close"}
    assert hint_lines(view.canvas.overlay.hints, ["Ana", "Luis"]) == [(1, "Luis: too close")]


# -- the live view -------------------------------------------------------------------------------

def test_a_source_without_images_says_so_instead_of_black(qtbot, demo):
    view = ImageView()
    qtbot.addWidget(view)
    view.show()
    view.set_sources(ReplaySource(demo))
    assert view.canvas.message == NO_IMAGE_MESSAGE
    assert view.canvas.image is None and view.kinds == ()
    assert not view.kind_box.isVisible()
    assert not view.show_latest(demo.frame(0), demo.joint_set.parents)
    image = view.canvas.grab().toImage()
    # Text, not an empty dark box: some pixels of the middle rows are light.
    lightest = max(image.pixelColor(x, y).lightness() for x in range(image.width())
                   for y in range(image.height() // 2 - 20, image.height() // 2 + 20, 2))
    assert lightest > 120


def test_the_combo_offers_only_the_sources_kinds_and_remembers_the_choice(qtbot, demo):
    both = SyntheticImageSource(demo, kinds=(DEPTH, COLOR))
    view = ImageView(preferred_kind=COLOR)
    qtbot.addWidget(view)
    view.set_sources(both)
    assert view.kinds == (DEPTH, COLOR) and view.kind == COLOR
    assert [view.kind_box.itemText(i) for i in range(view.kind_box.count())] == ["Depth", "Colour"]
    with qtbot.waitSignal(view.kind_changed) as chosen:
        view.set_kind(DEPTH)
    assert chosen.args == [DEPTH] and view.kind == DEPTH
    view.set_sources(SyntheticImageSource(demo, kinds=(DEPTH,)))
    assert view.kinds == (DEPTH,) and not view.kind_box.isEnabled()
    view.shutdown()


def test_only_the_chosen_kind_is_shown(qtbot, demo):
    source = SyntheticImageSource(demo, kinds=(DEPTH, COLOR))
    view = ImageView(preferred_kind=DEPTH)
    qtbot.addWidget(view)
    view.show()
    view.set_sources(source)
    source._deliver_image(ImageFrame(DEPTH, 0.0, 1, np.zeros((480, 640), np.uint16)))
    source._deliver_image(ImageFrame(COLOR, 0.0, 2, np.zeros((480, 640, 3), np.uint8)))
    assert view.show_latest()
    assert view.canvas.image.kind == DEPTH and view.canvas.image.index == 1


def test_no_paint_without_a_new_image(qtbot, demo):
    source = SyntheticImageSource(demo)
    view = ImageView()
    qtbot.addWidget(view)
    view.show()
    qtbot.waitExposed(view)
    view.set_sources(source)
    frame = demo.frame(0)
    parents = demo.joint_set.parents
    assert not view.show_latest(frame, parents)  # nothing arrived yet
    assert "Waiting for the depth image" in view.canvas.message
    source._deliver_image(ImageFrame(DEPTH, frame.time_s, 0, np.full((480, 640), 1500, np.uint16)))
    assert view.show_latest(frame, parents)
    qtbot.waitUntil(lambda: view.canvas.paints > 0, timeout=5000)
    prepared = view.canvas.prepare_s_total
    painted = view.canvas.paints
    for _ in range(5):
        assert not view.show_latest(frame, parents)
    QtWidgets.QApplication.processEvents()
    assert view.canvas.prepare_s_total == prepared
    assert view.canvas.paints == painted
    source._deliver_image(ImageFrame(DEPTH, frame.time_s, 1, np.full((480, 640), 1600, np.uint16)))
    assert view.show_latest(frame, parents)
    assert view.canvas.image.index == 1
    qtbot.waitUntil(lambda: view.canvas.paints > painted, timeout=5000)


def test_a_live_synthetic_source_shows_depth_with_the_skeleton(qtbot, demo):
    source = SyntheticImageSource(demo, speed=1.0, loop=True)
    view = ImageView()
    qtbot.addWidget(view)
    view.show()
    view.set_sources(source)
    from kinect.buffers import LatestFrame

    latest = LatestFrame()
    source.add_consumer(latest)
    source.start()
    try:
        def shown():
            got = latest.get()
            return got is not None and view.show_latest(got[0], demo.joint_set.parents) \
                and len(view.canvas.overlay.joints_uv) > 10
        qtbot.waitUntil(shown, timeout=10000)
    finally:
        source.stop()
        view.shutdown()
    assert view.canvas.image.kind == DEPTH and view.canvas.image.user_map is not None
    assert set(np.unique(view.canvas.overlay.bone_slots)) == {0, 1}



def test_an_oni_recording_shows_its_depth_through_libopenni2(qtbot, tmp_path):
    from tests.oni_child import openni_available, record_dummy_oni

    why = openni_available()
    if why:
        pytest.skip(why)
    from kinect.buffers import LatestFrame
    from kinect.oni import OniSource

    path = tmp_path / "dummy.oni"
    record_dummy_oni(path, frames=20, color=True)
    source = OniSource(path, loop=True)
    view = ImageView()
    qtbot.addWidget(view)
    view.show()
    view.set_sources(source)
    assert view.kinds == (DEPTH, COLOR) and view.kind == DEPTH
    latest = LatestFrame()
    source.add_consumer(latest)
    source.start()
    try:
        qtbot.waitUntil(lambda: view.show_latest(*(latest.get() or (None,))[:1],
                                                 parents=source.joint_set.parents), timeout=20000)
    finally:
        source.stop()
        view.shutdown()
    image = view.canvas.image
    assert image.kind == DEPTH and image.pixels.dtype == np.uint16
    assert (image.width, image.height) == (source.camera(DEPTH).width, source.camera(DEPTH).height)
    assert view.canvas.message == ""

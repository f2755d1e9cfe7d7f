"""The 3D skeleton viewport: the pure geometry and legend rules, the camera's
framing, and what the GL view really paints (pixels of the right colour where
bones, joints, labels and the capture state should be)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pytestqt")
pytest.importorskip("pyqtgraph.opengl")

from PySide6 import QtCore, QtGui, QtWidgets  # noqa: E402

from app.palette import body_rgba_f  # noqa: E402
from app.viewport import (ARMED, ARMED_RGB, CAPTURE_STATES, COUNTDOWN, COUNTDOWN_RGB,  # noqa: E402
                          FLOOR_MAJOR_COLOR, IDLE, LAYER_STYLES, LEGEND_MARGIN_PX, LEGEND_POINT_SIZE,
                          RECORDING,
                          REC_RGB, STATE_COLORS, WAITING, SkeletonView, bone_palette,
                          error_colors, head_joint, layer_geometry, legend_layout, wrap_words)
from convert.motion import INFERRED, NOT_TRACKED, TRACKED  # noqa: E402
from convert.skeleton import KINECT_V1, KINECT_V2, NITE2  # noqa: E402
from kinect.recordings import open_recording  # noqa: E402
from kinect.take import open_take  # noqa: E402
from resources import DEMO_TAKE  # noqa: E402

PARENTS = KINECT_V1.parents
NAMES = KINECT_V1.names
BONES = KINECT_V1.bones
HEAD = KINECT_V1.index("Head")
COLOR_TOLERANCE = 40  # per 0-255 channel
LABANOTATION = "/work/shared/data/labanotation-kinect2/joints.csv"


def bone_colour(slot: int, layer: str = "raw"):
    """RGBA of body slot ``slot``'s bones in ``layer``."""
    return tuple(bone_palette(LAYER_STYLES[layer])[slot])


def rgb_f(rgb) -> tuple[float, float, float]:
    return tuple(c / 255 for c in rgb)


@pytest.fixture(scope="module")
def demo():
    """The demo take's motion (two salsa dancers, Kinect v1 joints)."""
    take = open_take(DEMO_TAKE)
    yield take.motion
    take.close()


@pytest.fixture
def view(qtbot):
    """A shown 640x480 SkeletonView without its legend, whose dots would count as joints."""
    v = SkeletonView()
    v.set_legend_visible(False)
    qtbot.addWidget(v)
    v.resize(640, 480)
    v.show()
    qtbot.waitExposed(v)
    return v


def frame_pixels(view: SkeletonView) -> np.ndarray:
    """The view's framebuffer as (height, width, 3) uint8 RGB, in logical pixels."""
    image = view.grabFramebuffer().convertToFormat(QtGui.QImage.Format.Format_RGB888)
    ratio = image.width() / view.width()
    if ratio != 1:
        image = image.scaled(view.width(), view.height())
    rows = np.frombuffer(image.constBits(), np.uint8).reshape(image.height(), image.bytesPerLine())
    # Copied: the array must not outlive the QImage whose memory it views.
    return rows[:, :image.width() * 3].reshape(image.height(), image.width(), 3).copy()


def colour_mask(pixels: np.ndarray, rgba) -> np.ndarray:
    target = np.array(rgba[:3]) * 255
    return np.abs(pixels.astype(int) - target).max(axis=-1) <= COLOR_TOLERANCE


def colour_near(pixels: np.ndarray, xy, rgba, radius: int = 3) -> bool:
    """Whether a pixel within ``radius`` of ``xy`` has the colour ``rgba`` (floats)."""
    x, y = int(round(xy[0])), int(round(xy[1]))
    h, w, _ = pixels.shape
    patch = pixels[max(y - radius, 0):min(y + radius + 1, h),
                   max(x - radius, 0):min(x + radius + 1, w)]
    return bool(patch.size) and bool(colour_mask(patch, rgba).any())


def count_colour(pixels: np.ndarray, rgba) -> int:
    return int(colour_mask(pixels, rgba).sum())


def bone_midpoints(positions_m: np.ndarray) -> np.ndarray:
    """(bodies * bones, 3) camera-space midpoints of every bone."""
    return ((positions_m[:, BONES[:, 0]] + positions_m[:, BONES[:, 1]]) / 2).reshape(-1, 3)


def drawn_fraction(view: SkeletonView, pixels: np.ndarray, points_m: np.ndarray, rgba,
                   radius: int = 3) -> float:
    xy = view.project(points_m)
    inside = np.isfinite(xy).all(axis=1)
    if not inside.any():
        return 0.0
    return float(np.mean([colour_near(pixels, p, rgba, radius) for p in xy[inside]]))


def all_inside(view: SkeletonView, points_m: np.ndarray) -> bool:
    xy = view.project(np.asarray(points_m).reshape(-1, 3))
    return bool(np.isfinite(xy).all() and (xy >= 0).all() and (xy[:, 0] <= view.width()).all()
                and (xy[:, 1] <= view.height()).all())


# -- pure geometry ---------------------------------------------------------

def two_bodies() -> np.ndarray:
    rng = np.random.default_rng(1)
    return rng.normal(0, 0.3, (2, len(PARENTS), 3)).astype(np.float32) + (0, 0, 2.5)


def test_geometry_draws_every_bone_and_joint_of_tracked_bodies():
    g = layer_geometry(PARENTS, two_bodies())
    assert g.bone_vertices_m.shape == (2 * 2 * len(BONES), 3)
    assert g.joint_positions_m.shape == (2 * len(PARENTS), 3)
    assert np.allclose(g.joint_colors, STATE_COLORS[TRACKED])


def test_geometry_colours_joints_by_state():
    p = two_bodies()
    states = np.full(p.shape[:2], TRACKED, np.int8)
    states[0, 3] = INFERRED
    g = layer_geometry(PARENTS, p, states)
    colors = g.joint_colors.reshape(2, len(PARENTS), 4)
    assert np.allclose(colors[0, 3], STATE_COLORS[INFERRED])
    assert np.allclose(colors[1, 3], STATE_COLORS[TRACKED])


def test_missing_joint_stays_at_its_last_known_position_and_loses_its_bones():
    p = two_bodies()
    first = layer_geometry(PARENTS, p)
    moved = p + 0.1
    moved[0, 7] = np.nan  # HandLeft lost on body 0
    g = layer_geometry(PARENTS, moved, last_known_m=first.last_known_m)
    joints = g.joint_positions_m.reshape(2, len(PARENTS), 3)
    colors = g.joint_colors.reshape(2, len(PARENTS), 4)
    assert np.allclose(joints[0, 7], p[0, 7])
    assert np.allclose(colors[0, 7], STATE_COLORS[NOT_TRACKED])
    assert np.allclose(joints[0, 6], moved[0, 6])
    assert len(g.bone_vertices_m) == 2 * (2 * len(BONES) - 1)


def test_state_missing_counts_as_missing_even_with_a_position():
    p = two_bodies()
    states = np.full(p.shape[:2], TRACKED, np.int8)
    states[1, 0] = NOT_TRACKED
    g = layer_geometry(PARENTS, p, states)  # never seen before: not drawn
    assert len(g.joint_positions_m) == 2 * len(PARENTS) - 1


def test_never_seen_joint_is_not_drawn_and_empty_body_is_hidden_and_forgotten():
    p = two_bodies()
    g = layer_geometry(PARENTS, p)
    gone = p.copy()
    gone[1] = np.nan
    gone[0, 5] = np.nan
    g2 = layer_geometry(PARENTS, gone, last_known_m=g.last_known_m)
    assert len(g2.joint_positions_m) == len(PARENTS)  # body 0 with a ghost elbow
    assert np.isnan(g2.last_known_m[1]).all()
    back = p.copy()
    back[1, 5] = np.nan
    g3 = layer_geometry(PARENTS, back, last_known_m=g2.last_known_m)
    # A new dancer in slot 1 gets no ghost from the one before.
    assert len(g3.joint_positions_m) == 2 * len(PARENTS) - 1


def test_errors_colour_joints_on_a_fixed_scale():
    p = two_bodies()
    errors = np.zeros(p.shape[:2], np.float32)
    errors[0, 1] = 0.05
    errors[0, 2] = 0.5
    errors[0, 3] = np.nan
    colors = layer_geometry(PARENTS, p, errors_m=errors).joint_colors.reshape(2, len(PARENTS), 4)
    green, red = error_colors(np.array([0.0, 0.05]))
    assert np.allclose(colors[1], green)
    assert np.allclose(colors[0, 1], red) and np.allclose(colors[0, 2], red)
    assert red[0] > 0.8 > red[1] and green[1] > 0.8 > green[0]
    assert np.allclose(colors[0, 3], STATE_COLORS[TRACKED])  # unknown error: its state
    assert np.isnan(error_colors(np.array([np.nan]))).all()


def test_geometry_rejects_wrong_shapes():
    with pytest.raises(ValueError, match="positions_m"):
        layer_geometry(PARENTS, np.zeros((2, 5, 3)))
    with pytest.raises(ValueError, match="states"):
        layer_geometry(PARENTS, two_bodies(), np.zeros((1, len(PARENTS)), np.int8))


def test_geometry_gives_each_bone_its_slot_and_each_slot_its_head():
    p = two_bodies()
    p[1, 3, 1] = -5.0  # slot 1's head below its feet: the named head still wins
    g = layer_geometry(PARENTS, p, head=HEAD)
    assert (np.bincount(g.bone_slots) == len(BONES)).all()
    assert np.allclose(g.heads_m, p[:, HEAD])
    # Without a head joint (or with the head unseen) the label goes to the highest joint.
    highest = np.argmax(p[..., 1], axis=1)
    g = layer_geometry(PARENTS, p)
    assert np.allclose(g.heads_m, p[[0, 1], highest])
    gone = p.copy()
    gone[1] = np.nan  # a hidden slot has no label place
    gone[0, HEAD] = np.nan
    g = layer_geometry(PARENTS, gone, head=HEAD)
    assert np.isnan(g.heads_m[1]).all()
    assert np.allclose(g.heads_m[0], gone[0, np.nanargmax(gone[0, :, 1])])
    assert (g.bone_slots == 0).all()


def test_head_joint_of_every_known_joint_set():
    for js in (KINECT_V1, KINECT_V2, NITE2):
        assert js.names[head_joint(js.names)].lower() == "head"
    assert head_joint(("Hips", "Spine")) is None and head_joint(None) is None


def test_layers_differ_in_style_and_slots_in_colour():
    raw, rec = bone_palette(LAYER_STYLES["raw"]), bone_palette(LAYER_STYLES["reconstructed"])
    assert np.allclose(raw[0], body_rgba_f(0)) and np.allclose(raw[1], body_rgba_f(1))
    assert (rec[:, :3] >= raw[:, :3]).all() and (rec[:, :3] > raw[:, :3]).any(axis=1).all()
    assert LAYER_STYLES["reconstructed"].bone_width_px < LAYER_STYLES["raw"].bone_width_px
    # Told apart on screen: every pair of slot/layer colours differs past the pixel tolerance.
    colours = np.concatenate([raw[:2], rec[:2]]) * 255
    gaps = np.abs(colours[:, None] - colours[None]).max(axis=-1)
    assert (gaps[~np.eye(4, dtype=bool)] > COLOR_TOLERANCE).all()


# -- legend layout (no GL: text metrics only) -------------------------------

class FixedMetrics:
    """Text metrics of a monospaced font: 7 px a character, 14 px a row."""

    def horizontalAdvance(self, text):
        return 7.0 * len(text)

    def height(self):
        return 14.0


LEGEND_LABELS = ["Dancer 1", "Dancer 2", "raw", "reconstructed", "tracked", "inferred", "missing",
                 "error 0\u20135 cm", "Maria-Jos\u00e9"]


@pytest.mark.parametrize("width_px", [160, 320, 640, 1200])
def test_legend_wraps_into_rows_and_never_cuts_a_label(width_px):
    metrics = FixedMetrics()
    rects = legend_layout(LEGEND_LABELS, width_px, 300, metrics)
    assert len(rects) == len(LEGEND_LABELS)
    for (x, y, w, h), label in zip(rects, LEGEND_LABELS):
        assert w >= metrics.horizontalAdvance(label)  # the whole label, and its swatch
        assert 0 <= x and x + w <= width_px - LEGEND_MARGIN_PX
        assert 0 <= y and y + h <= 300 - LEGEND_MARGIN_PX
    boxes = np.array(rects)
    for i in range(len(boxes)):
        for j in range(i + 1, len(boxes)):
            a, b = boxes[i], boxes[j]
            apart = (a[0] + a[2] <= b[0] or b[0] + b[2] <= a[0]
                     or a[1] + a[3] <= b[1] or b[1] + b[3] <= a[1])
            assert apart, (LEGEND_LABELS[i], LEGEND_LABELS[j])
    rows = len(set(boxes[:, 1]))
    assert (rows == 1) == (width_px >= 1200)  # one row only where it all fits
    assert boxes[:, 1].max() + 14 == 300 - LEGEND_MARGIN_PX  # the last row on the bottom
    assert legend_layout([], width_px, 300, metrics) == []


def test_words_wrap_to_the_width_between_words():
    metrics = FixedMetrics()
    text = "recording starts when a dancer appears"
    lines = wrap_words(text, 7.0 * 16, metrics)
    assert " ".join(lines) == text
    assert all(len(line) <= 16 for line in lines) and len(lines) == 3
    assert wrap_words(text, 1000, metrics) == [text]
    assert wrap_words("unbreakable", 7.0, metrics) == ["unbreakable"]  # a word is never cut


def test_legend_fits_320_px_with_the_real_font(qtbot):
    font = QtGui.QFont()
    font.setPointSizeF(LEGEND_POINT_SIZE)
    metrics = QtGui.QFontMetricsF(font)
    rects = legend_layout(LEGEND_LABELS, 320, 240, metrics)
    for (x, y, w, h), label in zip(rects, LEGEND_LABELS):
        assert x >= 0 and x + w <= 320 and y >= 0 and y + h <= 240, label
        assert w >= metrics.horizontalAdvance(label)


# -- camera and framing (no GL needed: the projection is computed, not drawn) --

def new_view(qtbot, size=(640, 480)) -> SkeletonView:
    v = SkeletonView()
    qtbot.addWidget(v)
    v.resize(*size)
    return v


def apart(positions_m: np.ndarray, gap_m: float) -> np.ndarray:
    """The two dancers moved so their hips are ``gap_m`` apart across the view."""
    p = positions_m.copy()
    hips = p[:, 0, 0]
    for body, x in zip(range(2), (-gap_m / 2, gap_m / 2) if hips[0] < hips[1] else (gap_m / 2, -gap_m / 2)):
        p[body, :, 0] += x - hips[body]
    return p


def test_front_view_looks_from_the_sensor(qtbot):
    v = new_view(qtbot)
    v.view_front()
    centre, left, up, far = v.project(np.array(
        [[0, 0, 3], [0.5, 0, 3], [0, 0.5, 3], [0.5, 0, 4]], np.float32))
    assert left[0] < centre[0] - 20 and abs(left[1] - centre[1]) < 1  # sensor's left: screen left
    assert up[1] < centre[1] - 20 and abs(up[0] - centre[0]) < 1     # up: screen up
    assert abs(far[0] - centre[0]) < abs(left[0] - centre[0])         # further away: smaller


VIEWS = ("reset_view", "view_front", "view_side", "view_top")


def test_views_frame_the_dancers(qtbot, demo):
    v = new_view(qtbot)
    v.set_layer("raw", PARENTS, demo.positions_m[0], demo.states[0])
    for name in VIEWS:
        getattr(v, name)()
        assert all_inside(v, demo.positions_m[0]), name
        xy = v.project(demo.positions_m[0].reshape(-1, 3))
        spread = xy.max(axis=0) - xy.min(axis=0)
        assert spread.max() > 300, name  # fills the view, not a speck


@pytest.mark.parametrize("size", [(640, 480), (320, 400), (640, 200)])
def test_every_view_holds_two_dancers_3_m_apart_over_the_last_seconds(qtbot, demo, size):
    v = new_view(qtbot, size)
    frames = [apart(demo.positions_m[i], 3.0) for i in range(0, 90, 3)]
    for p in frames:
        v.set_layer("raw", PARENTS, p, joint_names=NAMES)
    for name in VIEWS:
        getattr(v, name)()
        assert all_inside(v, np.array(frames)), (name, size)


def test_a_dancer_briefly_out_stays_in_the_top_view(qtbot, demo):
    # The issue: "Top view cuts dancer 2" when the last frame lacked that dancer.
    v = new_view(qtbot)
    both = apart(demo.positions_m[0], 3.0)
    for _ in range(10):
        v.set_layer("raw", PARENTS, both)
    alone = both.copy()
    alone[1] = np.nan
    v.set_layer("raw", PARENTS, alone)
    v.view_top()
    assert all_inside(v, both)


def test_the_first_dancer_seen_is_framed_wherever_it_stands(qtbot):
    # A Labanotation capture stands 0.5-1.4 m from the sensor, well outside
    # the area expected before anyone is seen: the view was empty until zoomed out.
    motion = open_recording(LABANOTATION)
    v = new_view(qtbot)
    v.reset_view()  # what the window does on a source change, before any frame
    first = motion.positions_m[0]
    before = v.project(first.reshape(-1, 3))
    v.clear_history()
    v.set_layer("raw", motion.joint_set.parents, first, motion.states[0])
    assert all_inside(v, first)
    xy = v.project(first.reshape(-1, 3))
    assert np.ptp(xy[:, 1]) > 0.5 * v.height() > np.ptp(before[:, 1])


def test_clear_history_forgets_the_last_source(qtbot, demo):
    v = new_view(qtbot)
    for i in range(10):
        v.set_layer("raw", PARENTS, demo.positions_m[i])
    far = demo.positions_m[0] + np.array([6.0, 0.0, 8.0], np.float32)
    v.clear_history()
    v.set_layer("raw", PARENTS, far)
    v.view_front()
    xy = v.project(far.reshape(-1, 3))
    assert all_inside(v, far) and np.ptp(xy[:, 0]) > 0.5 * v.width()  # the old dancers are not framed too


def test_an_outlier_joint_does_not_shrink_the_dancers(qtbot, demo):
    v = new_view(qtbot)
    for i in range(30):
        p = demo.positions_m[i].copy()
        p[0, 7] = (50.0, 0.0, 2.5)  # a hand 50 m away
        v.set_layer("raw", PARENTS, p)
    v.view_front()
    rest = np.delete(demo.positions_m[29], 7, axis=1)
    assert all_inside(v, rest)
    assert np.ptp(v.project(rest.reshape(-1, 3))[:, 0]) > 300


def test_a_fit_is_redone_when_the_view_is_resized_unless_the_user_moved(view, gl_required, demo):
    v = view  # shown: a hidden widget gets its resize events only when shown
    p = apart(demo.positions_m[0], 3.0)
    v.set_layer("raw", PARENTS, p)
    v.view_top()
    v.resize(640, 180)  # the splitter made it short and wide
    assert all_inside(v, p)
    zoomed = v.opts["distance"] / 3
    v.setCameraPosition(distance=zoomed)  # the user zoomed in
    v.resize(640, 480)
    assert v.opts["distance"] == zoomed  # left as the user had it


def test_floor_grid_lies_under_the_dancers_unless_the_sensor_knows_it(qtbot, demo):
    v = new_view(qtbot)
    v.set_floor(None)
    for i in range(20):
        v.set_layer("raw", PARENTS, demo.positions_m[i])
    lowest = np.nanmin(demo.positions_m[:20, ..., 1])
    assert v.floor_y_m == pytest.approx(lowest, abs=0.03)
    v.set_floor(-0.7)
    assert v.floor_y_m == -0.7
    v.set_floor(None)
    v.clear_history()
    assert v.floor_y_m == -1.0  # nothing seen, nothing known: the default


def test_project_gives_nan_for_nan_and_behind_the_camera(qtbot):
    v = new_view(qtbot)
    v.view_front()
    xy = v.project(np.array([[np.nan, 0, 3], [0, 0, -50]], np.float32))
    assert np.isnan(xy).all()


def test_capture_state_repaints_only_when_what_it_shows_changes(qtbot):
    v = new_view(qtbot)
    repaints = []
    v.update = lambda: repaints.append(v.capture_state)
    v.set_capture_state(IDLE)
    assert repaints == []
    v.set_capture_state(RECORDING, elapsed_s=12.31)
    v.set_capture_state(RECORDING, elapsed_s=12.34)  # the same tenth: same text
    v.set_capture_state(RECORDING, elapsed_s=12.36)
    v.set_capture_state(COUNTDOWN, seconds_left=3)
    v.set_capture_state(COUNTDOWN, seconds_left=3)
    v.set_capture_state(ARMED)
    v.set_capture_state(ARMED)
    assert repaints == [RECORDING, RECORDING, COUNTDOWN, ARMED]
    # While frames arrive, a new elapsed time rides along with their paints;
    # a new state still repaints at once.
    v.set_capture_state(RECORDING, elapsed_s=1.0)
    del repaints[:]
    for k in range(5):
        v.update = lambda: None  # the frame's own repaint
        v.set_layer("raw", PARENTS, two_bodies())
        v.update = lambda: repaints.append(v.capture_state)
        v.set_capture_state(RECORDING, elapsed_s=2.0 + k)
    assert repaints == [] and v.capture_state == RECORDING
    v.update = lambda: None
    v.set_layer("raw", PARENTS, two_bodies())
    v.update = lambda: repaints.append(v.capture_state)
    v.set_capture_state(IDLE)
    assert repaints == [IDLE]
    with pytest.raises(ValueError, match="capture state"):
        v.set_capture_state("paused")
    assert set(CAPTURE_STATES) == {IDLE, WAITING, ARMED, COUNTDOWN, RECORDING}


# -- what is painted -------------------------------------------------------

def test_each_dancer_has_its_own_bone_colour(view, gl_required, demo):
    p = demo.positions_m[0]
    view.set_layer("raw", PARENTS, p, demo.states[0])
    view.view_front()
    pixels = frame_pixels(view)
    for slot, other in ((0, 1), (1, 0)):
        mids = bone_midpoints(p[slot:slot + 1])
        assert drawn_fraction(view, pixels, mids, bone_colour(slot)) >= 0.8, slot
        assert drawn_fraction(view, pixels, mids, bone_colour(other), radius=1) <= 0.1, slot
    # The colour is there because of the bones, not everywhere.
    assert count_colour(pixels, bone_colour(0)) < 0.05 * pixels.shape[0] * pixels.shape[1]
    # Front view: body 0 stands on the sensor's right, so on screen right.
    xy = view.project(p[:, 0])
    assert xy[0, 0] > 320 > xy[1, 0]


def test_joints_show_their_state_colour(view, gl_required, demo):
    p = demo.positions_m[0]
    states = np.full(p.shape[:2], TRACKED, np.int8)
    inferred = [3, 7, 11, 15]  # head, hands, a foot: joints at the end of a chain
    states[:, inferred] = INFERRED
    view.set_layer("raw", PARENTS, p, states)
    view.view_front()
    pixels = frame_pixels(view)
    # Right at the joint (radius 1): the dot, not the bone under it.
    joints = p[1, inferred]  # slot 1 (sky blue): amber is its dots only
    assert drawn_fraction(view, pixels, joints, STATE_COLORS[INFERRED], radius=1) >= 0.75
    tracked = p[:, [0, 4, 13]].reshape(-1, 3)
    assert drawn_fraction(view, pixels, tracked, STATE_COLORS[TRACKED], radius=1) >= 0.6


def test_missing_joint_is_drawn_grey_at_its_last_known_place(view, gl_required, demo):
    p0 = demo.positions_m[0]
    view.set_layer("raw", PARENTS, p0, demo.states[0])
    later = demo.positions_m[20].copy()
    states = demo.states[20].copy()
    later[:, 3] = np.nan
    states[:, 3] = NOT_TRACKED
    view.set_layer("raw", PARENTS, later, states)
    view.view_front()
    pixels = frame_pixels(view)
    assert drawn_fraction(view, pixels, p0[:, 3], STATE_COLORS[NOT_TRACKED]) == 1.0


def test_error_colours_are_drawn(view, gl_required, demo):
    p = demo.positions_m[0]
    errors = np.zeros(p.shape[:2], np.float32)
    errors[:, 3] = 0.2
    view.set_layer("reconstructed", PARENTS, p, errors_m=errors)
    view.view_front()
    pixels = frame_pixels(view)
    red, green = error_colors(np.array([0.2, 0.0]))
    assert drawn_fraction(view, pixels, p[:, 3], red) == 1.0
    assert drawn_fraction(view, pixels, p[:, 0], green) == 1.0
    for slot in (0, 1):
        mids = bone_midpoints(p[slot:slot + 1])
        assert drawn_fraction(view, pixels, mids, bone_colour(slot, "reconstructed")) >= 0.8


def test_side_view_moves_the_projection_and_still_draws(view, gl_required, demo):
    p = demo.positions_m[0]
    view.set_layer("raw", PARENTS, p, demo.states[0])
    view.view_front()
    front = view.project(bone_midpoints(p))
    view.view_side()
    side = view.project(bone_midpoints(p))
    assert np.median(np.linalg.norm(side - front, axis=1)) > 20
    pixels = frame_pixels(view)
    assert drawn_fraction(view, pixels, bone_midpoints(p[:1]), bone_colour(0)) >= 0.6
    assert drawn_fraction(view, pixels, bone_midpoints(p[1:]), bone_colour(1)) >= 0.6
    # Side view from the sensor's right: the sensor on the left, depth to the right.
    near, far = view.project(np.array([[0, 0, 2], [0, 0, 3.5]], np.float32))
    assert near[0] < far[0]


def test_top_and_reset_views_still_draw(view, gl_required, demo):
    p = demo.positions_m[0]
    view.set_layer("raw", PARENTS, p, demo.states[0])
    for name in ("view_top", "reset_view"):
        getattr(view, name)()
        pixels = frame_pixels(view)
        for slot in (0, 1):
            mids = bone_midpoints(p[slot:slot + 1])
            assert drawn_fraction(view, pixels, mids, bone_colour(slot)) >= 0.6, (name, slot)


def test_a_second_view_draws_too(view, qtbot, gl_required, demo):
    other = SkeletonView()
    qtbot.addWidget(other)
    other.resize(640, 480)
    other.show()
    qtbot.waitExposed(other)
    p = demo.positions_m[0]
    for v in (view, other):
        v.set_layer("raw", PARENTS, p, demo.states[0])
        v.view_front()
    for v in (view, other):
        pixels = frame_pixels(v)
        assert drawn_fraction(v, pixels, bone_midpoints(p[:1]), bone_colour(0)) >= 0.8


def test_hidden_and_cleared_layers_draw_nothing(view, gl_required, demo):
    p = demo.positions_m[0]
    view.set_layer("raw", PARENTS, p, demo.states[0])
    view.view_front()
    assert count_colour(frame_pixels(view), bone_colour(0)) > 100
    view.set_layer("raw", PARENTS, None)
    pixels = frame_pixels(view)
    assert count_colour(pixels, bone_colour(0)) == 0
    assert count_colour(pixels, STATE_COLORS[TRACKED]) == 0
    view.set_layer("raw", PARENTS, p, demo.states[0])
    view.clear_layer("raw")
    assert view.layer_names() == []
    assert count_colour(frame_pixels(view), bone_colour(0)) == 0


def test_nan_body_is_hidden_with_its_label(view, gl_required, demo):
    p = demo.positions_m[0].copy()
    view.set_layer("raw", PARENTS, p, demo.states[0], joint_names=NAMES)
    view.view_front()
    gone = p.copy()
    gone[1] = np.nan
    view.set_layer("raw", PARENTS, gone, demo.states[0], joint_names=NAMES)
    pixels = frame_pixels(view)
    assert drawn_fraction(view, pixels, bone_midpoints(p[:1]), bone_colour(0)) >= 0.8
    assert count_colour(pixels, bone_colour(1)) == 0  # neither its bones nor its label
    assert drawn_fraction(view, pixels, p[1], STATE_COLORS[NOT_TRACKED]) == 0.0


def test_overlaid_layers_keep_their_styles(view, gl_required, demo):
    p = demo.positions_m[0]
    shifted = p + np.array([0, 0.25, 0], np.float32)  # a reconstruction 25 cm above
    view.set_layer("raw", PARENTS, p, demo.states[0])
    view.set_layer("reconstructed", PARENTS, shifted)
    view.view_front()
    pixels = frame_pixels(view)
    for slot in (0, 1):
        raw_mids, rec_mids = bone_midpoints(p[slot:slot + 1]), bone_midpoints(shifted[slot:slot + 1])
        assert drawn_fraction(view, pixels, raw_mids, bone_colour(slot)) >= 0.7
        assert drawn_fraction(view, pixels, rec_mids, bone_colour(slot, "reconstructed")) >= 0.7
        # Told apart: the paler colour is not where the raw bones are, right at them.
        assert drawn_fraction(view, pixels, raw_mids, bone_colour(slot, "reconstructed"),
                              radius=0) <= 0.2


def label_band(view, pixels, head_m, rgba, names_width_px=60):
    """Pixels of ``rgba`` in a band just above the projected head."""
    x, y = view.project(np.asarray(head_m, np.float32)[None])[0]
    x, y = int(round(x)), int(round(y))
    band = pixels[max(y - 45, 0):max(y - 6, 0),
                  max(x - names_width_px, 0):x + names_width_px]
    return colour_mask(band, rgba)


def test_each_dancer_is_labelled_above_the_head_in_its_colour(view, gl_required, demo):
    p = demo.positions_m[0]
    # The precondition of looking above the head: no hand raised above it.
    assert (p[:, [7, 11], 1] < p[:, [HEAD], 1]).all()
    view.set_layer("raw", PARENTS, p, demo.states[0], joint_names=NAMES)
    view.view_front()
    pixels = frame_pixels(view)
    widths = []
    for slot in (0, 1):
        band = label_band(view, pixels, p[slot, HEAD], bone_colour(slot))
        assert band.sum() > 15, slot  # the digit
        widths.append(np.ptp(np.flatnonzero(band.any(axis=0))))
    view.set_body_names(["Ana", ""])
    pixels = frame_pixels(view)
    named = label_band(view, pixels, p[0, HEAD], bone_colour(0))
    assert np.ptp(np.flatnonzero(named.any(axis=0))) > 2 * widths[0]  # "Ana", not "1"
    unnamed = label_band(view, pixels, p[1, HEAD], bone_colour(1))
    assert np.ptp(np.flatnonzero(unnamed.any(axis=0))) == widths[1]  # still "2"
    for junk in ("Ana", 7, [None, {"x": 1}]):  # body names read from a file: untrusted
        view.set_body_names(junk)
        pixels = frame_pixels(view)
        digit = label_band(view, pixels, p[0, HEAD], bone_colour(0))
        assert np.ptp(np.flatnonzero(digit.any(axis=0))) == widths[0], junk  # "1" again


def border(pixels: np.ndarray, px: int = 3) -> np.ndarray:
    return np.concatenate([pixels[:px].reshape(-1, 3), pixels[-px:].reshape(-1, 3),
                           pixels[:, :px].reshape(-1, 3), pixels[:, -px:].reshape(-1, 3)])


def test_recording_paints_a_red_frame_and_the_elapsed_time(view, gl_required, demo):
    view.set_layer("raw", PARENTS, demo.positions_m[0], demo.states[0])
    view.reset_view()
    red = rgb_f(REC_RGB)
    assert count_colour(frame_pixels(view), red) == 0
    view.set_capture_state(RECORDING, elapsed_s=83.25)
    pixels = frame_pixels(view)
    assert colour_mask(border(pixels)[:, None], red).mean() > 0.95
    corner = pixels[10:100, 10:400]  # "● REC 01:23.2" at the top-left
    assert count_colour(corner, red) > 300
    view.set_capture_state(IDLE)
    assert count_colour(frame_pixels(view), red) == 0


def test_armed_paints_an_amber_frame_distinct_from_recording(view, gl_required):
    view.set_capture_state(ARMED)
    pixels = frame_pixels(view)
    assert colour_mask(border(pixels)[:, None], rgb_f(ARMED_RGB)).mean() > 0.95
    assert count_colour(pixels, rgb_f(REC_RGB)) == 0
    view.set_capture_state(WAITING)  # auto-start ticked, dancers in view: text, no frame
    pixels = frame_pixels(view)
    assert colour_mask(border(pixels)[:, None], rgb_f(ARMED_RGB)).mean() < 0.05
    assert count_colour(pixels[:120], rgb_f(ARMED_RGB)) > 200


def test_countdown_number_is_large_and_centred(view, gl_required):
    white = rgb_f(COUNTDOWN_RGB)
    assert count_colour(frame_pixels(view), white) == 0
    view.set_capture_state(COUNTDOWN, seconds_left=3)
    ys, xs = np.nonzero(colour_mask(frame_pixels(view), white))
    assert np.ptp(ys) > 0.35 * 480  # large: a third of the view's height and more
    assert abs((xs.min() + xs.max()) / 2 - 320) < 12 and abs((ys.min() + ys.max()) / 2 - 240) < 12
    view.set_capture_state(COUNTDOWN, seconds_left=2)
    two = frame_pixels(view)
    view.set_capture_state(IDLE)
    assert count_colour(frame_pixels(view), white) == 0
    assert count_colour(two, white) > 1000


def test_follow_eases_to_the_dancers_without_overshoot(view, gl_required, demo):
    p = demo.positions_m[0]
    view.set_layer("raw", PARENTS, p)
    view.view_front()
    start = view.opts["distance"], view.opts["center"].x()
    moved = p + np.array([-2.0, 0.0, 2.5], np.float32)  # 2 m to the sensor's right, 2.5 m back
    view.set_follow(True)
    for _ in range(95):  # fill the history with the new place
        view.set_layer("raw", PARENTS, moved)
    goal = view._fit(view.opts["azimuth"], view.opts["elevation"])
    track = []
    for _ in range(40):
        frame_pixels(view)  # one paint, one step
        track.append((view.opts["distance"], view.opts["center"].x()))
    track = np.array(track)
    for k, (begin, end) in enumerate(zip(start, (goal.distance_m, goal.center_world[0]))):
        steps = np.diff(np.r_[begin, track[:, k]])
        assert (np.sign(steps) == np.sign(end - begin)).all() or np.allclose(steps, 0)
        assert ((track[:, k] - end) * (begin - end) >= -1e-6).all()  # never past the goal
        assert np.abs(steps).max() < 0.1 * abs(end - begin) + 1e-6  # no jump
    assert abs(track[-1, 0] - goal.distance_m) < 0.1 * abs(goal.distance_m - start[0])
    assert all_inside(view, moved)


def test_floor_grid_is_drawn_under_the_dancers(view, gl_required, demo):
    p = demo.positions_m[0]
    view.set_layer("raw", PARENTS, p)
    view.reset_view()
    assert count_colour(frame_pixels(view), FLOOR_MAJOR_COLOR) > 500
    # A grid line (whole metres) under the feet projects below the ankles.
    lowest = np.nanmin(p[..., 1])
    on_grid = view.project(np.array([[0.0, lowest, 3.0]], np.float32))[0]
    above = view.project(np.array([[0.0, lowest + 0.5, 3.0]], np.float32))[0]
    assert on_grid[1] > above[1]
    assert colour_near(frame_pixels(view), on_grid, FLOOR_MAJOR_COLOR, radius=2)


def test_legend_names_the_dancers_layers_and_states_without_cutting_any(qtbot, gl_required, demo):
    v = SkeletonView()
    qtbot.addWidget(v)
    v.resize(320, 300)  # a preview pane's half at the default window size
    v.show()
    qtbot.waitExposed(v)
    p = demo.positions_m[0]
    v.set_layer("raw", PARENTS, p, demo.states[0])
    v.set_layer("reconstructed", PARENTS, p + 0.03, errors_m=np.full(p.shape[:2], 0.1, np.float32))
    v.view_top()  # the dancers out of the bottom rows
    pixels = frame_pixels(v)
    bottom = pixels[-70:]
    for rgba in (STATE_COLORS[INFERRED], STATE_COLORS[NOT_TRACKED], bone_colour(0), bone_colour(1),
                 bone_colour(0, "reconstructed"), error_colors(np.array([0.1]))[0]):
        assert count_colour(bottom, rgba) > 10, rgba
    text = colour_mask(bottom, rgb_f((165, 170, 180)))
    columns = np.flatnonzero(text.any(axis=0))
    assert columns.max() < 320 - LEGEND_MARGIN_PX + 1  # nothing runs off the right edge
    assert len(np.unique(np.flatnonzero(text.any(axis=1)) // 10)) >= 2  # wrapped into rows
    v.set_layer("reconstructed", PARENTS, None)  # a hidden layer is not listed
    assert count_colour(frame_pixels(v)[-70:], bone_colour(0, "reconstructed")) == 0


def test_removing_the_last_layer_starts_the_framing_over(qtbot, demo):
    # The preview clears its layers for each new recording: the next one is framed.
    v = new_view(qtbot)
    v.set_layer("raw", PARENTS, demo.positions_m[0])
    v.clear_layer("raw")
    far = demo.positions_m[0] + np.array([0.0, 0.0, 9.0], np.float32)
    v.set_layer("raw", PARENTS, far)
    assert all_inside(v, far)
    assert np.ptp(v.project(far.reshape(-1, 3))[:, 0]) > 0.4 * v.width()


def test_after_the_first_dancer_the_camera_settles_on_the_whole_scene(view, gl_required, demo):
    p = demo.positions_m[0]
    first = p.copy()
    first[1] = np.nan  # dancer 2 not yet seen when the camera first fits
    view.clear_history()
    view.set_layer("raw", PARENTS, first)
    assert not all_inside(view, p)
    for _ in range(30):
        view.set_layer("raw", PARENTS, p)
        frame_pixels(view)  # a paint: one settling step
    assert all_inside(view, p)
    # The user zooms with the wheel: the camera is theirs, settling stops.
    event = QtGui.QWheelEvent(QtCore.QPointF(320, 240), QtCore.QPointF(320, 240), QtCore.QPoint(0, 0),
                              QtCore.QPoint(0, 120), QtCore.Qt.MouseButton.NoButton,
                              QtCore.Qt.KeyboardModifier.NoModifier, QtCore.Qt.ScrollPhase.NoScrollPhase,
                              False)
    view.clear_history()
    view.set_layer("raw", PARENTS, first)
    QtWidgets.QApplication.sendEvent(view, event)
    zoomed = view.opts["distance"]
    for _ in range(10):
        view.set_layer("raw", PARENTS, p)
        frame_pixels(view)
    assert view.opts["distance"] == zoomed


@pytest.mark.parametrize("size", [(240, 340), (320, 300), (640, 480), (640, 200)])
def test_framed_dancers_stay_clear_of_the_legend_and_labels(qtbot, demo, size):
    v = new_view(qtbot, size)
    p = demo.positions_m[0]
    v.set_layer("raw", PARENTS, p, demo.states[0], joint_names=NAMES)
    font = QtGui.QFont()
    font.setPointSizeF(LEGEND_POINT_SIZE)
    rects = legend_layout(["Dancer 1", "Dancer 2", "tracked", "inferred", "missing"], *size,
                          QtGui.QFontMetricsF(font))
    legend_top = min(r[1] for r in rects)
    for name in VIEWS:
        getattr(v, name)()
        xy = v.project(p.reshape(-1, 3))
        assert xy[:, 1].max() < legend_top, (name, size)
        heads = v.project(p[:, HEAD])
        assert (heads[:, 1] > 25).all(), (name, size)  # room for the label above

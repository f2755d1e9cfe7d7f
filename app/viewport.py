"""The 3D skeleton viewport: dancers as bones and joints over a floor grid.

A :class:`SkeletonView` draws named skeleton *layers* (the live view has one,
``"raw"``; the preview pane overlays ``"raw"`` and ``"reconstructed"``).  Each
layer owns three GL items created once (one line item for all its bones, one
scatter item for all its joints and one for the dark rings behind them), and
a new frame only calls ``setData`` on them, so the GUI thread can feed it at
the sensor's rate.  It never reads a frame source itself: whoever owns the
view keeps the latest frame and calls :meth:`SkeletonView.set_layer` from its
paint timer.

Coordinates.  Positions arrive in Kinect camera space (X to the sensor's
left, Y up, Z away from the sensor, metres); :func:`app.framing.camera_to_world`
maps them to pyqtgraph's Z-up GL world, and nothing else in the app needs
to.  In the front view the camera stands at the sensor's side looking at the
dancers, the sensor's left on screen left.  Orbit, zoom and pan are
GLViewWidget's own mouse handling.

Who is who.  Bones are coloured by body slot (the positions array's body
axis, 0-based), :func:`app.palette.body_rgba_f`, the colour that slot has in
every view and table; each layer has a :class:`LayerStyle`: ``raw`` bones
are the slot's colour, ``reconstructed`` bones the same colour paler and
thinner, so an overlay shows both and says which is which.  Each dancer
shown has a label at the head (:func:`app.text.body_label`, short: "1", "2"
or the name given by :meth:`SkeletonView.set_body_names`) in its colour.

What is drawn for a layer, per body slot (see :func:`layer_geometry`): a
joint seen in this frame (finite, and not state 0) in its state's colour,
or its error's colour when errors are given; a joint not seen at its last
known position for that slot in the missing colour, or nowhere if the slot
never saw it; a bone only where both its joints are seen, because a bone
to a stale position would show a pose that never happened.  A slot with no
joint seen is hidden and forgets its last known positions (the sensor has
lost that dancer; the next one in the slot is someone else).

Framing (:mod:`app.framing`).  The camera fits the points shown over the
last seconds, outliers dropped: on Front/Side/Top/Reset, when the first
dancer appears after :meth:`SkeletonView.clear_history` (and at the start),
easing on for a couple of seconds as more is seen, and continuously with
:meth:`SkeletonView.set_follow`.  The floor grid lies at the floor the
sensor reports (:meth:`SkeletonView.set_floor`) or else under the lowest
joint shown.

Painted over the 3D view with QPainter: the colour key (bottom-left, in as
many rows as the width needs), the dancers' labels, and the capture state
(:meth:`SkeletonView.set_capture_state`): a large countdown, a red frame
with "● REC mm:ss.s" while recording, amber "ARMED" while auto-start waits
for a dancer, so the state reads from across the room.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from math import ceil, floor

import numpy as np
import pyqtgraph.opengl as gl
from OpenGL import GL
from PySide6 import QtCore, QtGui

from app.framing import (Camera, Floor, PointHistory, camera_to_world, ease_camera, expected_points,
                         fit_camera, floor_under, scene_points)
from app.palette import DANCER_COLORS_RGB, body_rgba_f
from app.text import body_label, format_clock
from convert.motion import INFERRED, NOT_TRACKED, TRACKED

__all__ = ["SkeletonView", "camera_to_world", "error_colors", "layer_geometry", "legend_layout",
           "head_joint", "bone_palette", "wrap_words", "LayerGeometry", "LayerStyle", "LAYER_STYLES", "STATE_COLORS",
           "CAPTURE_STATES", "IDLE", "WAITING", "ARMED", "COUNTDOWN", "RECORDING"]

STATE_COLORS: dict[int, tuple[float, float, float, float]] = {
    TRACKED: (0.25, 0.86, 0.40, 1.0),      # green
    INFERRED: (1.00, 0.70, 0.10, 1.0),     # amber
    NOT_TRACKED: (0.80, 0.82, 0.86, 1.0),  # pale grey: a ghost at the last known place
}
BACKGROUND_COLOR = (22, 24, 28)
LEGEND_TEXT_COLOR = (165, 170, 180)
ERROR_FULL_SCALE_M = 0.05
"""Joint error colour scale: 0 is green, half of this amber, this and more red."""
ERROR_SCALE_COLORS = ((0.25, 0.86, 0.40, 1.0), (1.00, 0.70, 0.10, 1.0), (0.95, 0.22, 0.20, 1.0))


@dataclass(frozen=True)
class LayerStyle:
    """How a layer's bones differ from another layer's: ``tint`` of the way
    from the slot's colour to white, and the line width."""

    tint: float
    bone_width_px: float


LAYER_STYLES: dict[str, LayerStyle] = {
    "raw": LayerStyle(tint=0.0, bone_width_px=3.0),
    "reconstructed": LayerStyle(tint=0.5, bone_width_px=2.0),  # paler and thinner
    "cleaned": LayerStyle(tint=0.8, bone_width_px=1.5),        # almost white, over the raw
}
OTHER_LAYER_STYLE = LayerStyle(tint=0.25, bone_width_px=2.0)

JOINT_SIZE_PX = 9.0
JOINT_RING_PX = 2.0
"""A dark ring this wide round each joint dot, so a dot reads on a bone of any colour."""
JOINT_RING_RGBA = (0.05, 0.06, 0.07, 1.0)
DEFAULT_FLOOR_Y_M = -1.0
FLOOR_MINOR_STEP_M = 0.25
FLOOR_MAJOR_STEP_M = 1.0  # a brighter line each metre
FLOOR_MINOR_COLOR = (0.30, 0.32, 0.36, 1.0)
FLOOR_MAJOR_COLOR = (0.44, 0.47, 0.52, 1.0)
FLOOR_MOVE_M = 0.02
"""The grid follows the lowest joint only when it moved more than this (no re-upload per frame)."""
SENSOR_COLOR = (0.50, 0.53, 0.60, 1.0)
SENSOR_HFOV_DEG = 57.0  # Kinect v1 depth camera; shown as a wedge on the floor
SENSOR_WEDGE_M = 4.5

RESET_AZIMUTH_DEG = -90.0 + 30.0  # a three-quarter view from the sensor's right
RESET_ELEVATION_DEG = 15.0
SETTLE_PAINTS = 60
"""After the first dancer appears, the camera eases to the growing fit for this
many paints (2 s at 30 paints/s), unless the user takes the camera."""
FIT_RESERVE_PX = 36
"""Kept clear above and below the dancers when framing: the labels over the
heads, the legend under the feet."""
SCENE_REFRESH_PUSHES = 10
"""The framed points (and the floor under them) are recomputed every this many layer frames."""

# The capture state painted over the view (set_capture_state).
IDLE, WAITING, ARMED, COUNTDOWN, RECORDING = "idle", "waiting", "armed", "countdown", "recording"
CAPTURE_STATES = (IDLE, WAITING, ARMED, COUNTDOWN, RECORDING)
"""``waiting``: auto-start is ticked but dancers are in view (it arms once nobody
is); ``armed``: the next dancer to appear starts a take."""
REC_RGB = (235, 45, 45)
ARMED_RGB = (255, 176, 0)
COUNTDOWN_RGB = (255, 255, 255)
REC_FRAME_PX = 6
ARMED_FRAME_PX = 4
BADGE_RGBA = (14, 15, 18, 200)  # behind overlay texts and labels: readable over anything
OVERLAY_MARGIN_PX = 12
OVERLAY_TEXT_HEIGHT = 0.065  # of the view's height, for "● REC" and "ARMED"
OVERLAY_MIN_PX, OVERLAY_MAX_PX = 14, 56
COUNTDOWN_HEIGHT = 0.5       # of the view's smaller side

HEAD_LABEL_PX = 15
HEAD_LABEL_GAP_PX = 12  # between the head joint and the label's bottom edge

LEGEND_POINT_SIZE = 8.5
LEGEND_MARGIN_PX = 8
LEGEND_SWATCH_PX = 14  # the swatch and the space before the text
LEGEND_GAP_PX = 12     # between entries

# Both skeleton items test depth so that one dancer hides the other.  Joints
# are drawn with a depth range pulled ~1 % of the viewing distance towards
# the camera, so a joint's dot is not cut by its own bones meeting there, and
# their rings half as much, so a ring hides the bones but not its dot.
# Every item sets its depth range, as GL state outlives the item that set it.
_BONE_GL_OPTIONS = {GL.GL_DEPTH_TEST: True, GL.GL_BLEND: False, GL.GL_CULL_FACE: False,
                    "glDepthRange": (0.0, 1.0)}
_RING_GL_OPTIONS = {GL.GL_DEPTH_TEST: True, GL.GL_BLEND: False, GL.GL_CULL_FACE: False,
                    "glDepthRange": (0.0, 1.0 - 0.5e-5)}
_JOINT_GL_OPTIONS = {GL.GL_DEPTH_TEST: True, GL.GL_BLEND: False, GL.GL_CULL_FACE: False,
                     "glDepthRange": (0.0, 1.0 - 1e-5)}


def error_colors(errors_m: np.ndarray) -> np.ndarray:
    """RGBA (..., 4) for joint errors (...,) in metres: green at 0, amber at half of
    ERROR_FULL_SCALE_M, red from ERROR_FULL_SCALE_M; NaN for a NaN error."""
    e = np.asarray(errors_m, dtype=np.float32)
    t = np.clip(e / ERROR_FULL_SCALE_M, 0.0, 1.0)[..., None]
    green, amber, red = (np.array(c, dtype=np.float32) for c in ERROR_SCALE_COLORS)
    rgba = np.where(t < 0.5, green + (amber - green) * (2 * t), amber + (red - amber) * (2 * t - 1))
    return np.where(np.isfinite(e)[..., None], rgba, np.nan)


def bone_palette(style: LayerStyle) -> np.ndarray:
    """(palette size, 4) RGBA of every body slot's bones in ``style``; slot k
    takes row k modulo the palette size, as :func:`app.palette.body_rgba_f`."""
    rgba = np.array([body_rgba_f(k) for k in range(len(DANCER_COLORS_RGB))], dtype=np.float32)
    rgba[:, :3] += style.tint * (1.0 - rgba[:, :3])
    return rgba


def head_joint(joint_names: Sequence[str] | None) -> int | None:
    """The index of the joint named "head" (any case), or None."""
    for index, name in enumerate(joint_names or ()):
        if name.lower() == "head":
            return index
    return None


@dataclass(frozen=True)
class LayerGeometry:
    """What one layer draws, in camera space (see :func:`layer_geometry`).

    ``bone_vertices_m`` (2 * bones drawn, 3): segment end points, pairwise, for
    GL_LINES, and ``bone_slots`` (bones drawn,) the body slot of each;
    ``joint_positions_m`` (joints drawn, 3) and ``joint_colors`` (joints
    drawn, 4) RGBA; ``heads_m`` (bodies, 3) where each slot's label goes,
    NaN for a hidden slot; ``last_known_m`` (bodies, joints, 3), NaN where a
    slot never saw the joint: pass it back with the next frame.
    """

    bone_vertices_m: np.ndarray
    bone_slots: np.ndarray
    joint_positions_m: np.ndarray
    joint_colors: np.ndarray
    heads_m: np.ndarray
    last_known_m: np.ndarray


def layer_geometry(parents: np.ndarray, positions_m: np.ndarray, states: np.ndarray | None = None,
                   last_known_m: np.ndarray | None = None,
                   errors_m: np.ndarray | None = None, *, head: int | None = None) -> LayerGeometry:
    """Bones and coloured joints of one frame of a layer; pure, so testable without GL.

    ``positions_m`` (bodies, joints, 3), NaN = missing; ``parents`` (joints,),
    -1 for a root; ``states`` (bodies, joints) 0/1/2, or None for "tracked
    where finite"; ``last_known_m`` what the previous call returned, or None;
    ``errors_m`` (bodies, joints) metres, colouring seen joints instead of
    their state (where an error is NaN, the state still colours); ``head``
    the head joint's index (:func:`head_joint`), whose drawn position is a
    slot's label place, else the slot's highest joint drawn.  The rules are
    in the module docstring.
    """
    p = np.asarray(positions_m, dtype=np.float32)
    parents = np.asarray(parents)
    if p.ndim != 3 or p.shape[-1] != 3 or p.shape[1] != parents.shape[0]:
        raise ValueError(f"positions_m must be (bodies, {parents.shape[0]}, 3), got {p.shape}")
    seen = np.isfinite(p).all(axis=-1)
    if states is not None:
        states = np.asarray(states)
        if states.shape != seen.shape:
            raise ValueError(f"states must be {seen.shape}, got {states.shape}")
        seen &= states != NOT_TRACKED
    present = seen.any(axis=1)
    if last_known_m is None or last_known_m.shape != p.shape:
        last_known_m = np.full(p.shape, np.nan, dtype=np.float32)
    last_known = np.where(seen[..., None], p, last_known_m)
    last_known[~present] = np.nan

    shown = np.isfinite(last_known).all(axis=-1)
    colors = np.empty(p.shape[:2] + (4,), dtype=np.float32)
    colors[:] = STATE_COLORS[TRACKED]
    if states is not None:
        colors[states == INFERRED] = STATE_COLORS[INFERRED]
    if errors_m is not None:
        errors_m = np.asarray(errors_m, dtype=np.float32)
        if errors_m.shape != seen.shape:
            raise ValueError(f"errors_m must be {seen.shape}, got {errors_m.shape}")
        known = np.isfinite(errors_m)
        colors[known] = error_colors(errors_m[known])
    colors[~seen] = STATE_COLORS[NOT_TRACKED]

    child = np.flatnonzero(parents >= 0)
    parent = parents[child]
    drawn = seen[:, parent] & seen[:, child]  # (bodies, bones)
    segments = np.stack([p[:, parent], p[:, child]], axis=2)[drawn]  # (drawn, 2, 3)
    bodies = np.arange(p.shape[0])
    highest = np.argmax(np.where(shown, last_known[..., 1], -np.inf), axis=1)
    top = highest if head is None else np.where(shown[:, head], head, highest)
    heads = last_known[bodies, top]  # NaN for a hidden slot: nothing shown
    return LayerGeometry(bone_vertices_m=segments.reshape(-1, 3),
                         bone_slots=np.nonzero(drawn)[0],
                         joint_positions_m=last_known[shown], joint_colors=colors[shown],
                         heads_m=heads, last_known_m=last_known)


def legend_layout(labels: Sequence[str], width_px: float, height_px: float,
                  metrics) -> list[tuple[float, float, float, float]]:
    """Where each legend entry goes: (x, y, width, height) per label, widget
    pixels, bottom-left, rows filled left to right and wrapped wherever the
    next entry would cross the right margin, the last row on the bottom.
    ``metrics`` measures text (``horizontalAdvance(text)``, ``height()``, as
    QFontMetricsF).  An entry is its swatch and its whole label, never cut;
    only a label wider than the view itself overhangs."""
    row_height = float(metrics.height())
    right = width_px - LEGEND_MARGIN_PX
    rows: list[list[tuple[float, float]]] = [[]]
    x = LEGEND_MARGIN_PX
    for label in labels:
        width = LEGEND_SWATCH_PX + float(metrics.horizontalAdvance(label))
        if rows[-1] and x + width > right:
            rows.append([])
            x = LEGEND_MARGIN_PX
        rows[-1].append((x, width))
        x += width + LEGEND_GAP_PX
    top = height_px - LEGEND_MARGIN_PX - len(rows) * row_height
    return [(x, top + r * row_height, width, row_height)
            for r, row in enumerate(rows) for x, width in row]


def wrap_words(text: str, width_px: float, metrics) -> list[str]:
    """``text`` in lines no wider than ``width_px`` where its words allow
    (``metrics.horizontalAdvance``), breaking only between words."""
    lines: list[str] = []
    for word in text.split():
        if lines and metrics.horizontalAdvance(f"{lines[-1]} {word}") <= width_px:
            lines[-1] = f"{lines[-1]} {word}"
        else:
            lines.append(word)
    return lines


def _floor_vertices(grid: Floor) -> tuple[np.ndarray, np.ndarray]:
    """The floor grid as GL_LINES vertices (world) and their colours."""
    (x0, x1), (z0, z1) = grid.x_range_m, grid.z_range_m
    step = FLOOR_MINOR_STEP_M
    xs = np.arange(ceil(x0 / step), floor(x1 / step) + 1) * step
    zs = np.arange(ceil(z0 / step), floor(z1 / step) + 1) * step
    along_z = np.empty((len(xs), 2, 3), dtype=np.float32)  # lines of constant x
    along_z[:, :, 0] = xs[:, None]
    along_z[:, :, 2] = (z0, z1)
    along_x = np.empty((len(zs), 2, 3), dtype=np.float32)  # lines of constant z
    along_x[:, :, 0] = (x0, x1)
    along_x[:, :, 2] = zs[:, None]
    segments = np.concatenate([along_z, along_x])
    segments[:, :, 1] = grid.y_m
    at = np.concatenate([xs, zs]) / FLOOR_MAJOR_STEP_M
    major = np.abs(at - np.round(at)) < 1e-6
    colors = np.where(major[:, None], FLOOR_MAJOR_COLOR, FLOOR_MINOR_COLOR).astype(np.float32)
    return camera_to_world(segments.reshape(-1, 3)), np.repeat(colors, 2, axis=0)


def _sensor_vertices(floor_y_m: float) -> np.ndarray:
    """The sensor's horizontal field of view as a wedge on the floor (GL_LINES,
    world), its apex below the sensor, so a user sees where the dancers stand
    relative to it.  (No glyph of the sensor itself: the front view's camera
    is right behind it, and the glyph would fill the view.)"""
    reach = SENSOR_WEDGE_M
    side = reach * np.tan(np.radians(SENSOR_HFOV_DEG / 2))
    y = floor_y_m + 0.01  # just above the grid, whose lines it would z-fight
    wedge = [(0.0, y, 0.0), (side, y, reach), (0.0, y, 0.0), (-side, y, reach)]
    return camera_to_world(np.array(wedge, dtype=np.float32))


class _Layer:
    """The GL items, per-slot memory and framing history of one layer."""

    def __init__(self, style: LayerStyle):
        self.style = style
        self.palette = bone_palette(style)
        self.bones = gl.GLLinePlotItem(mode="lines", width=style.bone_width_px, antialias=True,
                                       glOptions=_BONE_GL_OPTIONS)
        self.rings = gl.GLScatterPlotItem(size=JOINT_SIZE_PX + 2 * JOINT_RING_PX, pxMode=True,
                                          color=JOINT_RING_RGBA, glOptions=_RING_GL_OPTIONS)
        self.joints = gl.GLScatterPlotItem(size=JOINT_SIZE_PX, pxMode=True,
                                           glOptions=_JOINT_GL_OPTIONS)
        for item in self.items():
            item.setVisible(False)
        self.last_known_m: np.ndarray | None = None
        self.has_errors = False  # coloured by error in the last frame: the legend says so
        self.heads_m = np.empty((0, 3), dtype=np.float32)  # where the labels go
        self.joint_names: Sequence[str] | None = None
        self.head: int | None = None
        self.history = PointHistory()

    def items(self):
        return (self.bones, self.rings, self.joints)

    def shown(self) -> bool:
        return self.joints.visible()


class SkeletonView(gl.GLViewWidget):
    """A 3D view of skeleton layers over a floor grid; see the module docstring.

    Call its methods from the GUI thread only.
    """

    def __init__(self, parent=None):
        super().__init__(parent)
        self._fitted: tuple | None = None  # the camera the last fit set, to fit again on resize
        self.setBackgroundColor(BACKGROUND_COLOR)
        self.setMinimumSize(160, 120)
        self._layers: dict[str, _Layer] = {}
        self._floor_item = gl.GLLinePlotItem(mode="lines", width=1.0, antialias=True,
                                             glOptions=_BONE_GL_OPTIONS)
        self._sensor = gl.GLLinePlotItem(mode="lines", width=1.5, color=SENSOR_COLOR,
                                         antialias=True, glOptions=_BONE_GL_OPTIONS)
        self.addItem(self._floor_item)
        self.addItem(self._sensor)
        self._known_floor_y_m: float | None = None
        self._floor: Floor | None = None
        self._scene: np.ndarray | None = None  # scene_points of every layer's history
        self._scene_version = 0
        self._pushes = 0  # layer frames kept since the scene was computed
        self._auto_frame = True  # fit once the first dancer appears
        self._settle_paints = 0
        self._follow = False
        self._target: tuple | None = None  # (scene and view, fitted camera) followed
        self._body_names: tuple[str, ...] | None = None
        self._legend_visible = True
        self._legend: tuple | None = None  # (key, image), redrawn when its content changes
        self._capture: tuple = (IDLE, None, None)  # state, countdown number, elapsed text
        self._layer_sets = 0  # set_layer calls, and as many as the last set_capture_state saw
        self._layer_sets_seen = 0
        self._fonts: dict[tuple, tuple[QtGui.QFont, QtGui.QFontMetricsF]] = {}
        self._labels: dict[tuple, QtGui.QImage] = {}  # the dancers' label badges
        self._place_floor()
        self.reset_view()

    # -- layers -----------------------------------------------------------

    def set_layer(self, name: str, parents: np.ndarray, positions_m: np.ndarray | None,
                  states: np.ndarray | None = None, *, errors_m: np.ndarray | None = None,
                  joint_names: Sequence[str] | None = None) -> None:
        """Draw (or update in place) one skeleton layer.

        ``positions_m`` (bodies, joints, 3) in Kinect camera space (metres; X
        to the sensor's left, Y up, Z away), NaN = missing; ``parents``
        (joints,) the parent table (-1 root); ``states`` (bodies, joints) int8
        0/1/2 colour the joints (missing, inferred, tracked; a missing joint is
        drawn at its last known position for that body slot in the missing
        colour, or not at all if never seen); ``errors_m`` (bodies, joints)
        colours seen joints by error instead (0 green, >= ERROR_FULL_SCALE_M
        red); ``joint_names`` (the joint set's names) find the head, where
        each dancer's label goes (else at the highest joint).  Bones take
        their body slot's colour in the layer's style (LAYER_STYLES).  A body
        slot with no joint seen is hidden; None positions hide the layer.
        """
        self._layer_sets += 1
        layer = self._layers.get(name)
        if layer is None:
            layer = _Layer(LAYER_STYLES.get(name, OTHER_LAYER_STYLE))
            self._layers[name] = layer
            for item in layer.items():
                self.addItem(item)
        if joint_names is not layer.joint_names:
            layer.joint_names = joint_names
            layer.head = head_joint(joint_names)
        if positions_m is None:
            for item in layer.items():
                item.setVisible(False)
            layer.heads_m = np.empty((0, 3), dtype=np.float32)
            return
        geometry = layer_geometry(parents, positions_m, states, layer.last_known_m, errors_m,
                                  head=layer.head)
        layer.last_known_m = geometry.last_known_m
        layer.has_errors = errors_m is not None
        layer.heads_m = geometry.heads_m
        # Empty arrays are hidden rather than uploaded: a zero-sized buffer is
        # not something every GL driver accepts.
        if len(geometry.bone_vertices_m):
            colors = layer.palette[geometry.bone_slots % len(layer.palette)]
            layer.bones.setData(pos=camera_to_world(geometry.bone_vertices_m),
                                color=np.repeat(colors, 2, axis=0))
        layer.bones.setVisible(len(geometry.bone_vertices_m) > 0)
        any_joint = len(geometry.joint_positions_m) > 0
        if any_joint:
            world = camera_to_world(geometry.joint_positions_m)
            layer.rings.setData(pos=world)
            layer.joints.setData(pos=world, color=geometry.joint_colors)
        layer.rings.setVisible(any_joint)
        layer.joints.setVisible(any_joint)
        if layer.history.push(geometry.last_known_m):
            self._kept_frame()

    def clear_layer(self, name: str) -> None:
        """Remove a layer: its items, its last known positions and its history
        (no-op if absent).  Without layers left the view starts over, as after
        :meth:`clear_history`."""
        layer = self._layers.pop(name, None)
        if layer is not None:
            for item in layer.items():
                self.removeItem(item)
            if self._layers:
                self._scene = None
            else:
                self.clear_history()

    def layer_names(self) -> list[str]:
        return list(self._layers)

    def set_body_names(self, names: Sequence[str] | None) -> None:
        """Name the body slots (indexed by slot, "" for unnamed), as the labels at
        the heads and the legend show them (:func:`app.text.body_label`).  From
        a file, so untrusted: anything but a list of strings names nobody."""
        if isinstance(names, (list, tuple)):
            names = tuple(n if isinstance(n, str) else "" for n in names)
        else:
            names = None
        if names != self._body_names:
            self._body_names = names
            self.update()

    @property
    def body_names(self) -> tuple[str, ...]:
        """The names the labels show, by body slot (empty when nobody is named)."""
        return self._body_names or ()

    # -- floor ------------------------------------------------------------

    def set_floor(self, floor_y_m: float | None) -> None:
        """The floor's camera-space height ``floor_y_m`` (metres), when the sensor
        knows it (its floor plane (0, 1, 0, D) is at height -D); None when not
        known: the grid then lies under the lowest joint shown."""
        self._known_floor_y_m = None if floor_y_m is None else float(floor_y_m)
        self._place_floor(force=True)

    @property
    def floor_y_m(self) -> float:
        """Where the grid is drawn (camera-space height, metres)."""
        return self._floor.y_m

    def _place_floor(self, force: bool = False) -> None:
        """Put the grid under the scene; re-uploaded only when it really moved."""
        scene = self._scene if self._scene is not None else np.empty((0, 3), np.float32)
        new = floor_under(scene, self._known_floor_y_m, DEFAULT_FLOOR_Y_M)
        old = self._floor
        if (not force and old is not None and abs(new.y_m - old.y_m) <= FLOOR_MOVE_M
                and new.x_range_m == old.x_range_m and new.z_range_m == old.z_range_m):
            return
        self._floor = new
        vertices, colors = _floor_vertices(new)
        self._floor_item.setData(pos=vertices, color=colors)
        self._sensor.setData(pos=_sensor_vertices(new.y_m))

    # -- framing ----------------------------------------------------------

    def clear_history(self) -> None:
        """Forget the points shown (a new source): the camera fits the next dancers
        as soon as the first appears, and the grid goes back to the known or
        default floor until then."""
        for layer in self._layers.values():
            layer.history.clear()
        self._scene = None
        self._pushes = 0
        self._auto_frame = True
        self._settle_paints = 0
        self._place_floor(force=True)

    def set_follow(self, follow: bool) -> None:
        """Keep the dancers framed as they move: each paint eases the camera's
        centre and distance towards the fit (FOLLOW_FRACTION of the way)."""
        self._follow = bool(follow)
        self.update()

    @property
    def follow(self) -> bool:
        return self._follow

    def _kept_frame(self) -> None:
        """A layer kept a frame with someone in it: refresh the scene now and then,
        and fit the camera if the first dancer since a clear just appeared."""
        self._pushes += 1
        if self._auto_frame:
            self._auto_frame = False
            self._scene = None
            self._frame()
            self._settle_paints = SETTLE_PAINTS
        elif self._pushes >= SCENE_REFRESH_PUSHES:
            self._scene = None
        if self._scene is None:
            self._scene_points()

    def _scene_points(self) -> np.ndarray:
        """(N, 3) camera space: every layer's history without outliers (cached)."""
        if self._scene is None:
            self._scene = scene_points(np.concatenate(
                [layer.history.points() for layer in self._layers.values()]
                + [np.empty((0, 3), dtype=np.float32)]))
            self._scene_version += 1
            self._pushes = 0
            self._place_floor()
        return self._scene

    def _fit(self, azimuth_deg: float, elevation_deg: float) -> Camera:
        points = self._scene_points()
        if len(points) == 0:
            points = expected_points(self._floor.y_m)
        height = max(self.height() - 2 * FIT_RESERVE_PX, self.height() / 2)
        return fit_camera(points, azimuth_deg=azimuth_deg, elevation_deg=elevation_deg,
                          fov_deg=self.opts["fov"], width_px=self.width(), height_px=height)

    def _frame(self, azimuth_deg: float | None = None, elevation_deg: float | None = None) -> None:
        """Aim at the dancers shown lately (or where dancers are expected) from this
        direction (default: the current one), at the distance where all fit."""
        az = self.opts["azimuth"] if azimuth_deg is None else azimuth_deg
        el = self.opts["elevation"] if elevation_deg is None else elevation_deg
        camera = self._fit(az, el)
        self.setCameraPosition(pos=QtGui.QVector3D(*camera.center_world),
                               distance=camera.distance_m, elevation=el, azimuth=az)
        self._fitted = self._camera_now()

    def _camera_now(self) -> tuple:
        c = self.opts["center"]
        return (c.x(), c.y(), c.z(), self.opts["distance"], self.opts["azimuth"], self.opts["elevation"])

    def _ease(self) -> None:
        """One follow step, on the camera options directly: no update() from a paint."""
        if len(self._scene_points()) == 0:
            return
        az, el = self.opts["azimuth"], self.opts["elevation"]
        key = (self._scene_version, az, el, self.width(), self.height())
        if self._target is None or self._target[0] != key:
            self._target = (key, self._fit(az, el))
        c = self.opts["center"]
        eased = ease_camera(Camera((c.x(), c.y(), c.z()), self.opts["distance"]), self._target[1])
        self.opts["center"] = QtGui.QVector3D(*eased.center_world)
        self.opts["distance"] = eased.distance_m
        self._fitted = self._camera_now()

    def _view(self, azimuth_deg: float, elevation_deg: float) -> None:
        """A view the user asked for: fitted now, and no settling after it."""
        self._settle_paints = 0
        self._frame(azimuth_deg, elevation_deg)

    def view_front(self) -> None:
        """Look from the sensor at the dancers: the sensor's left on screen left, up up."""
        self._view(-90.0, 0.0)

    def view_side(self) -> None:
        """Look from the sensor's right: the sensor on screen left, depth to the right."""
        self._view(0.0, 0.0)

    def view_top(self) -> None:
        """Look down from above: the sensor at the bottom of the screen, its left on the left."""
        self._view(-90.0, 90.0)

    def reset_view(self) -> None:
        """A raised three-quarter view from the sensor's side, framing the dancers."""
        self._view(RESET_AZIMUTH_DEG, RESET_ELEVATION_DEG)

    def resizeEvent(self, event) -> None:
        super().resizeEvent(event)
        # A fit is for a size: fit again, unless the user has moved the camera since.
        if self._fitted is not None and self._fitted == self._camera_now():
            self._frame()

    def mousePressEvent(self, event) -> None:
        self._settle_paints = 0  # the user takes the camera
        super().mousePressEvent(event)

    def wheelEvent(self, event) -> None:
        self._settle_paints = 0
        super().wheelEvent(event)

    def project(self, points_m: np.ndarray) -> np.ndarray:
        """Camera-space points (N, 3) -> widget pixel coordinates (N, 2), x right,
        y down, in logical pixels; NaN for NaN points and points behind the camera."""
        world = camera_to_world(np.asarray(points_m, dtype=np.float32).reshape(-1, 3))
        viewport = self.getViewport()
        mvp = self.projectionMatrix(viewport, viewport) * self.viewMatrix()
        m = np.array(mvp.data(), dtype=np.float64).reshape(4, 4).T  # data() is column-major
        clip = np.c_[world, np.ones(len(world))] @ m.T
        with np.errstate(invalid="ignore", divide="ignore"):
            ndc = clip[:, :2] / clip[:, 3:4]
        ndc[~(clip[:, 3] > 0)] = np.nan
        _, _, w, h = viewport
        return np.c_[(ndc[:, 0] + 1) * w / 2, (1 - ndc[:, 1]) * h / 2]

    # -- capture state ------------------------------------------------------

    def set_capture_state(self, state: str, *, seconds_left: int | None = None,
                          elapsed_s: float | None = None) -> None:
        """What the recorder is doing, painted over the view (CAPTURE_STATES):
        ``countdown`` shows ``seconds_left`` large in the middle; ``recording``
        a red frame and "● REC" with ``elapsed_s`` (app.text.format_clock);
        ``armed`` an amber frame and "ARMED: recording starts when a dancer
        appears"; ``waiting`` the amber text "AUTO-START: waits until nobody is
        in view"; ``idle`` nothing.  Repaints only when what is shown changes,
        so it can be called on a timer; a new elapsed time waits for the next
        frame's paint while frames arrive."""
        if state not in CAPTURE_STATES:
            raise ValueError(f"capture state must be one of {', '.join(CAPTURE_STATES)}, got {state!r}")
        shown = (state,
                 None if state != COUNTDOWN or seconds_left is None else int(seconds_left),
                 format_clock(elapsed_s or 0.0) if state == RECORDING else None)
        # While frames arrive (a layer was set since the last call), a new
        # elapsed time alone rides along with the next frame's paint: at 10
        # calls a second, repainting for each would add a third more paints.
        frames_arriving = self._layer_sets != self._layer_sets_seen
        self._layer_sets_seen = self._layer_sets
        if shown != self._capture:
            same_state = shown[0] == self._capture[0]
            self._capture = shown
            if not (same_state and frames_arriving):
                self.update()

    @property
    def capture_state(self) -> str:
        return self._capture[0]

    # -- painting ---------------------------------------------------------

    def set_legend_visible(self, visible: bool) -> None:
        """Show or hide the colour key along the bottom edge (shown by default)."""
        self._legend_visible = bool(visible)
        self.update()

    def paintGL(self):
        if self._follow or self._settle_paints > 0:
            self._settle_paints = max(self._settle_paints - 1, 0)
            self._ease()
        super().paintGL()
        painter = QtGui.QPainter(self)
        try:
            painter.setRenderHint(QtGui.QPainter.RenderHint.Antialiasing)
            slots = self._shown_slots()
            if self._legend_visible:
                self._paint_legend(painter, slots)
            self._paint_capture(painter)
            self._paint_labels(painter, slots)  # last: nothing covers who is who
        finally:
            painter.end()

    def _font(self, pixel_size: int, bold: bool = False) -> tuple[QtGui.QFont, QtGui.QFontMetricsF]:
        """A font of this pixel size and its metrics, made once (text is measured every paint)."""
        key = (int(pixel_size), bold)
        cached = self._fonts.get(key)
        if cached is None:
            font = QtGui.QFont(self.font())
            font.setPixelSize(max(int(pixel_size), 1))
            font.setBold(bold)
            cached = self._fonts[key] = (font, QtGui.QFontMetricsF(font))
        return cached

    def _legend_font(self) -> tuple[QtGui.QFont, QtGui.QFontMetricsF]:
        key = ("legend",)
        cached = self._fonts.get(key)
        if cached is None:
            font = QtGui.QFont(self.font())
            font.setPointSizeF(LEGEND_POINT_SIZE)
            cached = self._fonts[key] = (font, QtGui.QFontMetricsF(font))
        return cached

    def _shown_slots(self) -> list[tuple[int, np.ndarray]]:
        """(slot, head position) of each dancer shown, from the first layer showing it."""
        heads: dict[int, np.ndarray] = {}
        for layer in self._layers.values():
            if not layer.shown():
                continue
            for slot in np.flatnonzero(np.isfinite(layer.heads_m).all(axis=1)):
                heads.setdefault(int(slot), layer.heads_m[slot])
        return sorted(heads.items())

    def _legend_entries(self, slots: list[int]) -> list[tuple[str, str, tuple, float]]:
        """(label, swatch kind "line"/"dot"/"scale", RGBA (a tuple of them for a
        scale), line width) of the colour key:
        the dancers shown (``slots``), the layers when two are, joint states,
        error scale."""
        shown = [(name, layer) for name, layer in self._layers.items() if layer.shown()]
        raw = LAYER_STYLES["raw"]
        entries = [(body_label(slot, self._body_names), "line", body_rgba_f(slot), raw.bone_width_px)
                   for slot in slots]
        if len(shown) > 1:
            first = slots[0] if slots else 0
            entries += [(name, "line", tuple(layer.palette[first % len(layer.palette)]),
                         layer.style.bone_width_px) for name, layer in shown]
        if any(not layer.has_errors for _, layer in shown) or not shown:
            entries += [(label, "dot", STATE_COLORS[s], 0.0) for s, label in
                        ((TRACKED, "tracked"), (INFERRED, "inferred"), (NOT_TRACKED, "missing"))]
        if any(layer.has_errors for _, layer in shown):
            # One entry for the scale, its swatch the three colours side by side.
            entries.append((f"error 0\u2013{ERROR_FULL_SCALE_M * 100:g} cm", "scale",
                            ERROR_SCALE_COLORS, 0.0))
        return entries

    def _paint_legend(self, painter: QtGui.QPainter, slots) -> None:
        """The colour key, bottom-left, wrapped into as many rows as the width
        needs; drawn into an image only when its content or the size changes."""
        entries = self._legend_entries([slot for slot, _ in slots])
        key = (tuple(entries), self.width(), self.height(), self.devicePixelRatioF())
        if self._legend is None or self._legend[0] != key:
            self._legend = (key, self._legend_image(entries))
        if self._legend[1] is not None:
            painter.drawImage(*self._legend[1])

    def _legend_image(self, entries) -> tuple[QtCore.QPointF, QtGui.QImage] | None:
        """Where the legend goes and its picture (the view's width, its rows' height)."""
        font, metrics = self._legend_font()
        rects = [QtCore.QRectF(*r) for r in
                 legend_layout([e[0] for e in entries], self.width(), self.height(), metrics)]
        if not rects:
            return None
        top = floor(min(r.top() for r in rects))
        dpr = self.devicePixelRatioF()
        image = QtGui.QImage(int(self.width() * dpr), int((self.height() - top) * dpr),
                             QtGui.QImage.Format.Format_ARGB32_Premultiplied)
        image.setDevicePixelRatio(dpr)
        image.fill(QtCore.Qt.GlobalColor.transparent)
        painter = QtGui.QPainter(image)
        try:
            painter.translate(0, -top)
            painter.setRenderHint(QtGui.QPainter.RenderHint.Antialiasing)
            painter.setFont(font)
            text_pen = QtGui.QPen(QtGui.QColor(*LEGEND_TEXT_COLOR))
            for (label, kind, rgba, width), rect in zip(entries, rects):
                mid_y = rect.center().y()
                if kind == "line":
                    color = QtGui.QColor.fromRgbF(*rgba)
                    painter.setPen(QtGui.QPen(QtGui.QBrush(color), width + 1,
                                              QtCore.Qt.PenStyle.SolidLine,
                                              QtCore.Qt.PenCapStyle.FlatCap))
                    painter.drawLine(QtCore.QPointF(rect.x(), mid_y),
                                     QtCore.QPointF(rect.x() + 9, mid_y))
                elif kind == "dot":
                    painter.setPen(QtCore.Qt.PenStyle.NoPen)
                    painter.setBrush(QtGui.QColor.fromRgbF(*rgba))
                    painter.drawEllipse(QtCore.QPointF(rect.x() + 4, mid_y), 4, 4)
                else:
                    painter.setPen(QtCore.Qt.PenStyle.NoPen)
                    for k, band in enumerate(rgba):
                        painter.setBrush(QtGui.QColor.fromRgbF(*band))
                        painter.drawRect(QtCore.QRectF(rect.x() + 3.5 * k, mid_y - 4, 3.5, 8))
                painter.setPen(text_pen)
                painter.drawText(rect.adjusted(LEGEND_SWATCH_PX, 0, 0, 0),
                                 QtCore.Qt.AlignmentFlag.AlignLeft
                                 | QtCore.Qt.AlignmentFlag.AlignVCenter, label)
        finally:
            painter.end()
        return QtCore.QPointF(0, top), image

    def _paint_badge(self, painter: QtGui.QPainter, rect: QtCore.QRectF, text: str,
                     font: QtGui.QFont, rgb) -> None:
        """``text`` in ``rgb`` on a dark rounded patch filling ``rect``."""
        painter.setPen(QtCore.Qt.PenStyle.NoPen)
        painter.setBrush(QtGui.QColor(*BADGE_RGBA))
        radius = rect.height() / 4
        painter.drawRoundedRect(rect, radius, radius)
        painter.setFont(font)
        painter.setPen(QtGui.QColor(*rgb))
        painter.drawText(rect, QtCore.Qt.AlignmentFlag.AlignCenter, text)

    def _paint_labels(self, painter: QtGui.QPainter, slots) -> None:
        """Each dancer's label above its head, in its colour."""
        if not slots:
            return
        xy = self.project(np.array([head for _, head in slots], dtype=np.float32))
        for (slot, _), (x, y) in zip(slots, xy):
            if not (np.isfinite(x) and np.isfinite(y)):
                continue
            image = self._label_image(body_label(slot, self._body_names, short=True), slot)
            w, h = image.deviceIndependentSize().width(), image.deviceIndependentSize().height()
            left = min(max(x - w / 2, 0.0), self.width() - w)
            top = min(max(y - HEAD_LABEL_GAP_PX - h, 0.0), self.height() - h)
            painter.drawImage(QtCore.QPointF(left, top), image)

    def _label_image(self, text: str, slot: int) -> QtGui.QImage:
        """A dancer's label as a badge image, drawn once per text and slot."""
        key = (text, slot, self.devicePixelRatioF())
        image = self._labels.get(key)
        if image is None:
            if len(self._labels) > 64:  # names edited many times: start over
                self._labels.clear()
            font, metrics = self._font(HEAD_LABEL_PX, bold=True)
            pad = HEAD_LABEL_PX / 3
            w, h = metrics.horizontalAdvance(text) + 2 * pad, metrics.height() + pad / 2
            dpr = self.devicePixelRatioF()
            image = QtGui.QImage(ceil(w * dpr), ceil(h * dpr),
                                 QtGui.QImage.Format.Format_ARGB32_Premultiplied)
            image.setDevicePixelRatio(dpr)
            image.fill(QtCore.Qt.GlobalColor.transparent)
            painter = QtGui.QPainter(image)
            try:
                painter.setRenderHint(QtGui.QPainter.RenderHint.Antialiasing)
                self._paint_badge(painter, QtCore.QRectF(0, 0, w, h), text, font,
                                  DANCER_COLORS_RGB[slot % len(DANCER_COLORS_RGB)])
            finally:
                painter.end()
            self._labels[key] = image
        return image

    def _overlay_font(self, template: str) -> tuple[QtGui.QFont, QtGui.QFontMetricsF]:
        """The large overlay font, as tall as OVERLAY_TEXT_HEIGHT of the view
        but narrow enough for ``template`` to fit the width."""
        size = int(min(max(self.height() * OVERLAY_TEXT_HEIGHT, OVERLAY_MIN_PX), OVERLAY_MAX_PX))
        font, metrics = self._font(size, bold=True)
        room = self.width() - 4 * OVERLAY_MARGIN_PX
        width = metrics.horizontalAdvance(template)
        if width > room:
            font, metrics = self._font(max(int(size * room / width), 8), bold=True)
        return font, metrics

    def _paint_corner_text(self, painter: QtGui.QPainter, lines, rgb) -> None:
        """Lines of (text, font, metrics) stacked from the top-left corner, each on a badge."""
        x = y = 2.0 * OVERLAY_MARGIN_PX
        for text, font, metrics in lines:
            pad = metrics.height() / 6
            rect = QtCore.QRectF(x - pad, y, metrics.horizontalAdvance(text) + 2 * pad,
                                 metrics.height() + pad)
            self._paint_badge(painter, rect, text, font, rgb)
            y += rect.height() + pad

    def _paint_frame(self, painter: QtGui.QPainter, rgb, width_px: int) -> None:
        painter.setPen(QtGui.QPen(QtGui.QBrush(QtGui.QColor(*rgb)), width_px,
                                  QtCore.Qt.PenStyle.SolidLine, QtCore.Qt.PenCapStyle.SquareCap,
                                  QtCore.Qt.PenJoinStyle.MiterJoin))
        painter.setBrush(QtCore.Qt.BrushStyle.NoBrush)
        half = width_px / 2
        painter.drawRect(QtCore.QRectF(half, half, self.width() - width_px, self.height() - width_px))

    def _paint_capture(self, painter: QtGui.QPainter) -> None:
        state, seconds_left, elapsed = self._capture
        if state == RECORDING:
            self._paint_frame(painter, REC_RGB, REC_FRAME_PX)
            text = f"\u25cf REC {elapsed}"
            font, metrics = self._overlay_font("\u25cf REC 00:00.0")
            self._paint_corner_text(painter, [(text, font, metrics)], REC_RGB)
        elif state in (ARMED, WAITING):
            if state == ARMED:
                self._paint_frame(painter, ARMED_RGB, ARMED_FRAME_PX)
                title, detail = "ARMED", "recording starts when a dancer appears"
            else:
                title, detail = "AUTO-START", "waits until nobody is in view"
            big = self._overlay_font(title)
            small = self._font(max(int(big[0].pixelSize() * 0.45), 11), bold=True)
            lines = wrap_words(detail, self.width() - 4 * OVERLAY_MARGIN_PX, small[1])
            self._paint_corner_text(painter, [(title, *big)] + [(line, *small) for line in lines],
                                    ARMED_RGB)
        elif state == COUNTDOWN and seconds_left is not None:
            text = str(seconds_left)
            # In steps of 8 px: one cached font for many sizes of the view.
            size = max(int(min(self.width(), self.height()) * COUNTDOWN_HEIGHT) // 8 * 8, 8)
            font, metrics = self._font(size, bold=True)
            path = QtGui.QPainterPath()
            bounds = metrics.tightBoundingRect(text)
            origin = QtCore.QPointF(self.width() / 2 - bounds.center().x(),
                                    self.height() / 2 - bounds.center().y())
            path.addText(origin, font, text)
            painter.setPen(QtGui.QPen(QtGui.QColor(*BADGE_RGBA[:3]), max(size / 20, 2.0)))
            painter.setBrush(QtGui.QColor(*COUNTDOWN_RGB))
            painter.drawPath(path)

"""The sensor's own image beside the 3D view: depth in false colour, or colour, with
each dancer's skeleton drawn on it.

What a dancer sees there: the depth image (a fixed perceptual colour map,
Turbo, warm near and cool far over :data:`DEPTH_NEAR_MM`..:data:`DEPTH_FAR_MM`;
no reading is dark grey) or the colour image or a reference webcam, chosen in
a small combo that lists only the kinds the source has; over it each
dancer's bones in that dancer's colour (:mod:`app.palette`) and the joints
in their tracking state's colour, as the 3D view draws them
(:func:`app.viewport.layer_geometry`), projected with the stream's own
camera (:meth:`kinect.images.CameraModel.project`); a translucent tint of
each dancer's pixels where the image carries a user map; and one line per
dancer that is not well placed ("Dancer 1: too close", from
:func:`kinect.view_hints.hints`).  A source without images (the demo, a
replayed take, a dataset file) shows :data:`NO_IMAGE_MESSAGE` instead of a
black box.

Cost.  The image reaches the UI thread through a
:class:`kinect.buffers.LatestFrame` image consumer (the source thread only
puts into it; a live sensor never waits for the view).  The window's paint
timer calls :meth:`ImageView.show_latest`; when no new image arrived it
returns at once, else the image becomes a QImage with numpy alone (one
table look-up per depth pixel, :func:`depth_to_argb`, no per-pixel Python)
and is painted once, scaled to the widget without smoothing.

:class:`ImageCanvas` is the painting part alone (the review's video pane
uses it too); :class:`ImageView` adds the combo and the live plumbing.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import numpy as np
from PySide6 import QtCore, QtGui, QtWidgets

from app.palette import DANCER_COLORS_RGB, body_rgb
from app.text import body_label
from app.viewport import STATE_COLORS, layer_geometry
from kinect.buffers import LatestFrame
from kinect.images import COLOR, DEPTH, WEBCAM, CameraModel, ImageFrame

DEPTH_NEAR_MM = 500
DEPTH_FAR_MM = 4500
"""The colour map's range: nearer is its warm end, farther its cool end (clamped)."""
TURBO_SPAN = (0.08, 0.95)
"""The part of Turbo used, far to near: its darkest ends would read as "no reading"."""
NO_READING_RGB = (34, 35, 40)
"""Where the sensor has no depth (0): dark grey, darker than any colour of the map."""
USER_TINT_ALPHA = 0.45
"""How much of a dancer's colour covers their pixels of the user map."""

KIND_LABELS = {DEPTH: "Depth", COLOR: "Colour", WEBCAM: "Webcam"}
NO_IMAGE_MESSAGE = ("This source has no camera image: the demo and recordings carry "
                    "skeletons only")
WAITING_MESSAGE = "Waiting for the {kind} image…"

BONE_WIDTH_PX = 3.0
JOINT_RADIUS_PX = 3.5
JOINT_RING_RGB = (13, 15, 18)
BADGE_RGBA = (14, 15, 18, 200)
MARGIN_PX = 8
BACKGROUND_RGB = (22, 24, 28)


# -- false colour -------------------------------------------------------------------------

# Turbo (Anton Mikhailov, Google, 2019; Apache-2.0), as Ruofei Du's degree-5
# polynomial fit: rows red, green, blue; columns x**0 .. x**5.
_TURBO_COEFFS = np.array([
    [0.13572138, 4.61539260, -42.66032258, 132.13108234, -152.94239396, 59.28637943],
    [0.09140261, 2.19418839, 4.84296658, -14.18503333, 4.27729857, 2.82956604],
    [0.10667330, 12.64194608, -60.58204836, 110.36276771, -89.90310912, 27.34824973],
])


def turbo_rgb(x: np.ndarray) -> np.ndarray:
    """Turbo's colour at ``x`` (..., clamped to 0..1): (..., 3) uint8 RGB, dark blue at 0,
    dark red at 1."""
    x = np.clip(np.asarray(x, dtype=np.float64), 0.0, 1.0)
    powers = x[..., None] ** np.arange(6)
    rgb = powers @ _TURBO_COEFFS.T
    return np.clip(np.rint(rgb * 255.0), 0, 255).astype(np.uint8)


def _argb(rgb: np.ndarray) -> np.ndarray:
    """(..., 3) uint8 RGB as opaque 0xAARRGGBB uint32 (QImage.Format_RGB32)."""
    rgb = rgb.astype(np.uint32)
    return (0xFF000000 | (rgb[..., 0] << 16) | (rgb[..., 1] << 8) | rgb[..., 2]).astype(np.uint32)


def _depth_luts() -> np.ndarray:
    """(1 + palette size, 65536) uint32 ARGB for every depth in millimetres: row 0 the
    map's colour (warm near), row k + 1 the same under body slot k's tint."""
    depth_mm = np.arange(65536, dtype=np.float64)
    near_to_far = (depth_mm - DEPTH_NEAR_MM) / (DEPTH_FAR_MM - DEPTH_NEAR_MM)
    far, near = TURBO_SPAN
    rgb = turbo_rgb(near + (far - near) * np.clip(near_to_far, 0.0, 1.0))
    rgb[0] = NO_READING_RGB
    tints = np.array(DANCER_COLORS_RGB, dtype=np.float64)[:, None, :]
    tinted = np.rint(rgb * (1 - USER_TINT_ALPHA) + tints * USER_TINT_ALPHA).astype(np.uint8)
    return _argb(np.concatenate([rgb[None], tinted]))


DEPTH_LUTS_ARGB = _depth_luts()
DEPTH_LUT_ARGB = DEPTH_LUTS_ARGB[0]
_DEPTH_LUTS_FLAT = DEPTH_LUTS_ARGB.ravel()
# A user map's value k (body slot k - 1) to the start of its row of the flat tables
# (0, nobody, to row 0): one flat index per pixel, row start | depth.
_TINT_ROW_START = np.array([0] + [((k - 1) % len(DANCER_COLORS_RGB) + 1) << 16
                                  for k in range(1, 256)], dtype=np.uint32)


def depth_to_argb(depth_mm: np.ndarray, user_map: np.ndarray | None = None) -> np.ndarray:
    """(H, W) uint16 millimetres to (H, W) uint32 ARGB through :data:`DEPTH_LUTS_ARGB`:
    one table look-up per pixel, each dancer's pixels of ``user_map`` (H, W) uint8
    (0 nobody, k body slot k - 1) tinted in their colour."""
    if user_map is None:
        return DEPTH_LUT_ARGB[depth_mm]
    index = _TINT_ROW_START[user_map]
    index |= depth_mm
    return np.take(_DEPTH_LUTS_FLAT, index)


def tint_users(argb: np.ndarray, user_map: np.ndarray, alpha: float = USER_TINT_ALPHA) -> None:
    """Blend each dancer's colour over their pixels of ``user_map`` (0 nobody, k body slot
    k - 1), in place on the (H, W) uint32 ARGB ``argb`` (a colour image; depth has
    its tints in its table)."""
    mask = user_map > 0
    if not mask.any():
        return
    channels = argb.view(np.uint8).reshape(*argb.shape, 4)  # B, G, R, A in memory
    tint_bgr = np.array(DANCER_COLORS_RGB, dtype=np.float32)[:, ::-1]
    slots = (user_map[mask].astype(np.intp) - 1) % len(DANCER_COLORS_RGB)
    under = channels[mask, :3].astype(np.float32)
    channels[mask, :3] = np.rint(under * (1 - alpha) + tint_bgr[slots] * alpha).astype(np.uint8)


def image_argb(image: ImageFrame) -> np.ndarray:
    """What :class:`ImageCanvas` paints of ``image``: (H, W) uint32 ARGB, a new array
    (false colour for depth, the pixels for colour), the user map tinted in."""
    user_map = image.user_map
    if user_map is not None and user_map.shape != image.pixels.shape[:2]:
        user_map = None  # not registered to this image: no tint rather than a wrong one
    if image.kind == DEPTH:
        return depth_to_argb(image.pixels, user_map)
    argb = _argb(image.pixels)
    if user_map is not None:
        tint_users(argb, user_map)
    return argb


def to_qimage(argb: np.ndarray) -> QtGui.QImage:
    """A QImage over the (H, W) uint32 ``argb`` buffer (no copy: keep ``argb`` alive as
    long as the QImage)."""
    height, width = argb.shape
    return QtGui.QImage(argb.data, width, height, 4 * width, QtGui.QImage.Format.Format_RGB32)


# -- the skeleton on the image ----------------------------------------------------------------

@dataclass(frozen=True)
class Overlay:
    """A frame's skeletons in image pixels (u right, v down), from :func:`overlay_on`.

    ``bones_uv`` (bones, 2, 2) end points and ``bone_slots`` (bones,) each one's
    body slot; ``joints_uv`` (joints, 2) and ``joint_rgb`` (joints, 3) uint8 in
    the joint's tracking-state colour; ``hints`` body slot -> what is wrong
    with how that dancer stands in the view.
    """

    bones_uv: np.ndarray
    bone_slots: np.ndarray
    joints_uv: np.ndarray
    joint_rgb: np.ndarray
    hints: dict[int, str]


NO_OVERLAY = Overlay(np.zeros((0, 2, 2)), np.zeros(0, dtype=np.intp), np.zeros((0, 2)),
                     np.zeros((0, 3), dtype=np.uint8), {})


def overlay_on(camera: CameraModel, parents: np.ndarray, positions_m: np.ndarray,
               states: np.ndarray, *, hints: dict[int, str] | None = None,
               image_size: tuple[int, int] | None = None) -> Overlay:
    """Project one frame's skeletons (``positions_m`` (bodies, joints, 3) camera space,
    ``states`` (bodies, joints)) onto ``camera``'s image: the bones and joints the 3D
    view draws (no ghosts of lost joints), with ``hints`` (body slot -> text, as
    :func:`kinect.view_hints.hints` gives them) to say.  ``image_size`` (width, height)
    of the image drawn on, when it is not the camera's own (a scaled video).
    Points behind the camera are left out; points outside the image are kept (the
    painter clips them)."""
    geometry = layer_geometry(parents, positions_m, states)
    scale = (1.0 if image_size is None else
             np.array([image_size[0] / camera.width, image_size[1] / camera.height]))
    bones_uv = (camera.project(geometry.bone_vertices_m) * scale).reshape(-1, 2, 2)
    bones_ok = np.isfinite(bones_uv).all(axis=(1, 2))
    joints_uv = camera.project(geometry.joint_positions_m) * scale
    joints_ok = np.isfinite(joints_uv).all(axis=1)
    joint_rgb = np.rint(geometry.joint_colors[joints_ok, :3] * 255).astype(np.uint8)
    return Overlay(bones_uv[bones_ok], geometry.bone_slots[bones_ok], joints_uv[joints_ok],
                   joint_rgb, dict(hints or {}))


def hint_lines(hints: dict[int, str], names=None) -> list[tuple[int, str]]:
    """(body slot, "Dancer 1: too close") for each hint, by slot."""
    return [(slot, f"{body_label(slot, names)}: {text}") for slot, text in sorted(hints.items())]


# -- painting ----------------------------------------------------------------------------------

class ImageCanvas(QtWidgets.QWidget):
    """Paints one image, scaled to fit with its aspect ratio kept, with an
    :class:`Overlay`, or a message instead (:meth:`show_message`)."""

    def __init__(self, parent=None):
        super().__init__(parent)
        self.setMinimumSize(160, 120)
        self.setSizePolicy(QtWidgets.QSizePolicy.Policy.Expanding,
                           QtWidgets.QSizePolicy.Policy.Expanding)
        self._argb: np.ndarray | None = None
        self._qimage: QtGui.QImage | None = None
        self._image: ImageFrame | None = None
        self._overlay = NO_OVERLAY
        self._message = ""
        self._names = None
        self.prepare_s_total = 0.0
        """Seconds spent turning images into QImages (for the benchmark)."""
        self.paint_s_total = 0.0
        """Seconds spent in paintEvent."""
        self.paints = 0

    @property
    def image(self) -> ImageFrame | None:
        """The image shown (None while a message shows)."""
        return self._image

    @property
    def overlay(self) -> Overlay:
        return self._overlay

    @property
    def message(self) -> str:
        """The message shown instead of an image ("" while an image shows)."""
        return self._message

    def set_body_names(self, names) -> None:
        self._names = list(names) if isinstance(names, (list, tuple)) else None
        self.update()

    def show_image(self, image: ImageFrame, overlay: Overlay = NO_OVERLAY) -> None:
        started = time.perf_counter()
        self._argb = image_argb(image)
        self._qimage = to_qimage(self._argb)
        self._image, self._overlay, self._message = image, overlay, ""
        self.prepare_s_total += time.perf_counter() - started
        self.update()

    def show_message(self, text: str) -> None:
        if text == self._message and self._image is None:
            return
        self._argb = self._qimage = self._image = None
        self._overlay, self._message = NO_OVERLAY, text
        self.update()

    def image_rect(self) -> QtCore.QRectF:
        """Where the image is painted in the widget (fitted, centred)."""
        if self._image is None:
            return QtCore.QRectF()
        w, h = self._image.width, self._image.height
        scale = min(self.width() / w, self.height() / h)
        return QtCore.QRectF((self.width() - w * scale) / 2, (self.height() - h * scale) / 2,
                             w * scale, h * scale)

    def to_widget(self, uv: np.ndarray) -> np.ndarray:
        """Image pixels (..., 2) to widget coordinates (..., 2); a pixel's centre is at +0.5."""
        rect = self.image_rect()
        scale = rect.width() / self._image.width if self._image is not None else 1.0
        return np.asarray(uv, dtype=np.float64) * scale + np.array([rect.x(), rect.y()])

    def paintEvent(self, event: QtGui.QPaintEvent) -> None:
        started = time.perf_counter()
        painter = QtGui.QPainter(self)
        painter.fillRect(self.rect(), QtGui.QColor(*BACKGROUND_RGB))
        if self._qimage is not None:
            rect = self.image_rect()
            painter.drawImage(rect, self._qimage)
            painter.setClipRect(rect)
            painter.setRenderHint(QtGui.QPainter.RenderHint.Antialiasing)
            self._paint_overlay(painter)
            painter.setClipping(False)
            self._paint_hints(painter)
        elif self._message:
            self._paint_message(painter)
        painter.end()
        self.paints += 1
        self.paint_s_total += time.perf_counter() - started

    def _paint_overlay(self, painter: QtGui.QPainter) -> None:
        overlay = self._overlay
        if overlay.bones_uv.size:
            ends = self.to_widget(overlay.bones_uv)
            for slot in np.unique(overlay.bone_slots):
                painter.setPen(_pen(body_rgb(int(slot)), BONE_WIDTH_PX))
                lines = [QtCore.QLineF(*a, *b) for a, b in ends[overlay.bone_slots == slot]]
                painter.drawLines(lines)
        if overlay.joints_uv.size:
            centres = self.to_widget(overlay.joints_uv)
            painter.setPen(_pen(JOINT_RING_RGB, 1.5))
            for (x, y), rgb in zip(centres, overlay.joint_rgb):
                painter.setBrush(QtGui.QColor(*(int(c) for c in rgb)))
                painter.drawEllipse(QtCore.QPointF(x, y), JOINT_RADIUS_PX, JOINT_RADIUS_PX)

    def _paint_hints(self, painter: QtGui.QPainter) -> None:
        lines = hint_lines(self._overlay.hints, self._names)
        if not lines:
            return
        metrics = painter.fontMetrics()
        y = self.image_rect().top() + MARGIN_PX
        for slot, text in lines:
            box = QtCore.QRectF(self.image_rect().left() + MARGIN_PX, y,
                                metrics.horizontalAdvance(text) + 2 * MARGIN_PX,
                                metrics.height() + 6)
            painter.setPen(QtCore.Qt.PenStyle.NoPen)
            painter.setBrush(QtGui.QColor(*BADGE_RGBA))
            painter.drawRoundedRect(box, 3, 3)
            painter.setPen(QtGui.QColor(*body_rgb(slot)))
            painter.drawText(box, QtCore.Qt.AlignmentFlag.AlignCenter, text)
            y += box.height() + 4

    def _paint_message(self, painter: QtGui.QPainter) -> None:
        painter.setPen(QtGui.QColor(190, 194, 204))
        box = self.rect().adjusted(3 * MARGIN_PX, 3 * MARGIN_PX, -3 * MARGIN_PX, -3 * MARGIN_PX)
        painter.drawText(box, QtCore.Qt.AlignmentFlag.AlignCenter | QtCore.Qt.TextFlag.TextWordWrap,
                         self._message)


def _pen(rgb, width_px: float) -> QtGui.QPen:
    pen = QtGui.QPen(QtGui.QColor(*rgb), width_px)
    pen.setCapStyle(QtCore.Qt.PenCapStyle.RoundCap)
    return pen


# -- the live view --------------------------------------------------------------------------

class _OnlyKind:
    """An image consumer keeping the newest image of one kind (others pass by); the
    source thread only puts into it."""

    def __init__(self, kind: str):
        self.kind = kind
        self.latest = LatestFrame()

    def put(self, image: ImageFrame) -> bool:
        return self.latest.put(image) if image.kind == self.kind else True


class ImageView(QtWidgets.QWidget):
    """The live image beside the 3D view (module docstring).

    :meth:`set_sources` gives it the frame source and, if one is set, the
    reference webcam's image source (anything with ``image_kinds``,
    ``camera(kind)`` and image consumers); the combo then lists their kinds.
    The window's paint timer calls :meth:`show_latest` with the newest
    skeleton frame.  ``hints(frame, camera) -> {slot: text}`` says what is wrong
    with where each dancer stands (:func:`kinect.view_hints.hints`).  ``kind_changed(kind)`` says which kind the user chose
    (the window keeps it in the settings); :meth:`set_kind` chooses one.
    """

    kind_changed = QtCore.Signal(str)

    def __init__(self, parent=None, *, preferred_kind: str = DEPTH,
                 hints: Callable[..., dict[int, str]] | None = None):
        super().__init__(parent)
        self._hints = hints
        self._preferred = preferred_kind
        self._providers: dict[str, object] = {}  # kind -> the source that delivers it
        self._cameras: dict[str, CameraModel | None] = {}
        self._consumer: _OnlyKind | None = None
        self._provider = None
        self._shown_serial = 0
        self.images_shown = 0
        """New images painted (for the benchmark)."""
        self.kind_box = QtWidgets.QComboBox()
        self.kind_box.setToolTip("Which of the sensor's images to show")
        self.kind_box.activated.connect(lambda i: self._choose(self.kind_box.itemData(i)))
        self.canvas = ImageCanvas()
        row = QtWidgets.QHBoxLayout()
        row.setContentsMargins(0, 0, 0, 0)
        self.kind_label = QtWidgets.QLabel("Image:")
        row.addWidget(self.kind_label)
        row.addWidget(self.kind_box)
        row.addStretch(1)
        layout = QtWidgets.QVBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.setSpacing(2)
        layout.addLayout(row)
        layout.addWidget(self.canvas, 1)
        self.canvas.show_message(NO_IMAGE_MESSAGE)
        self._update_box()

    @property
    def kinds(self) -> tuple[str, ...]:
        """The kinds the combo offers, in its order."""
        return tuple(self._providers)

    @property
    def kind(self) -> str | None:
        """The kind shown (None without images)."""
        return None if self._consumer is None else self._consumer.kind

    def set_body_names(self, names) -> None:
        self.canvas.set_body_names(names)

    def set_sources(self, source, reference=None) -> None:
        """Show the images of ``source`` (a :class:`kinect.source.FrameSource`, or None)
        and of the ``reference`` camera's source (or None)."""
        self._detach()
        providers: dict[str, object] = {}
        for provider in (source, reference):
            for kind in (getattr(provider, "image_kinds", ()) if provider is not None else ()):
                providers.setdefault(kind, provider)
        self._providers = providers
        self._cameras = {}
        for kind, provider in providers.items():
            try:
                # A webcam stands elsewhere: the sensor's skeleton does not project onto it.
                self._cameras[kind] = provider.camera(kind) if kind != WEBCAM else None
            except Exception:  # no camera model: the image shows without the skeleton
                self._cameras[kind] = None
        self._update_box()
        if providers:
            self._attach(self._preferred if self._preferred in providers else next(iter(providers)))
        else:
            self.canvas.show_message(NO_IMAGE_MESSAGE)

    def set_kind(self, kind: str) -> None:
        """Show ``kind`` if the sources have it (else nothing changes)."""
        if kind in self._providers and kind != self.kind:
            self._choose(kind)

    def shutdown(self) -> None:
        """Stop taking images (for closing, and before the sources stop)."""
        self._detach()

    def show_latest(self, frame=None, parents: np.ndarray | None = None) -> bool:
        """Paint the newest image, with ``frame``'s skeletons (``parents``: its joint set's
        parent table) drawn on it; False, doing nothing, when no new image arrived."""
        consumer = self._consumer
        if consumer is None or not self.isVisible():
            return False
        latest = consumer.latest.get()
        if latest is None:
            self.canvas.show_message(WAITING_MESSAGE.format(kind=KIND_LABELS[consumer.kind].lower()))
            return False
        image, serial = latest
        if serial == self._shown_serial:
            return False
        self._shown_serial = serial
        camera = self._cameras.get(consumer.kind)
        overlay = NO_OVERLAY
        if camera is not None and frame is not None and parents is not None:
            found = self._hints(frame, camera) if self._hints is not None else None
            overlay = overlay_on(camera, parents, frame.positions_m, frame.states, hints=found,
                                 image_size=(image.width, image.height))
        self.canvas.show_image(image, overlay)
        self.images_shown += 1
        return True

    def _choose(self, kind: str) -> None:
        self._preferred = kind
        self._detach()
        self._attach(kind)
        self.kind_changed.emit(kind)

    def _attach(self, kind: str) -> None:
        provider = self._providers[kind]
        self._consumer, self._provider = _OnlyKind(kind), provider
        self._shown_serial = 0
        provider.add_image_consumer(self._consumer)
        self.canvas.show_message(WAITING_MESSAGE.format(kind=KIND_LABELS[kind].lower()))
        with QtCore.QSignalBlocker(self.kind_box):
            self.kind_box.setCurrentIndex(self.kind_box.findData(kind))

    def _detach(self) -> None:
        if self._consumer is not None and self._provider is not None:
            self._provider.remove_image_consumer(self._consumer)
        self._consumer = self._provider = None

    def _update_box(self) -> None:
        with QtCore.QSignalBlocker(self.kind_box):
            self.kind_box.clear()
            for kind in self._providers:
                self.kind_box.addItem(KIND_LABELS.get(kind, kind), kind)
        self.kind_box.setEnabled(len(self._providers) > 1)
        self.kind_box.setVisible(bool(self._providers))
        self.kind_label.setVisible(bool(self._providers))

"""One camera's live image with its POIs, zoom/pan and click-to-label.

Coordinates: image ``(x, y)`` px with pixel centres at integers (OpenCV). The
view shows image pixel ``i`` over the widget span ``[o + i s, o + (i + 1) s]``
(scale ``s``, offset ``o``), so the continuous image coordinate ``u`` sits at the
paint coordinate ``(u + 0.5) s + o``; a mouse event at widget pixel ``p`` is the
centre of that pixel, ``p + 0.5``. At scale 1 and offset 0, widget pixel ``p``
shows image pixel ``p`` and a click there names the point ``(p, p)``.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable, Collection, Mapping, Sequence
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from PySide6.QtCore import QPoint, QPointF, QRectF, Qt, QTimer, Signal
from PySide6.QtGui import (
    QAction,
    QColor,
    QFont,
    QFontMetricsF,
    QImage,
    QMouseEvent,
    QPainter,
    QPaintEvent,
    QPen,
    QPixmap,
    QResizeEvent,
    QStaticText,
    QWheelEvent,
)
from PySide6.QtWidgets import QFileDialog, QInputDialog, QMenu, QSizePolicy, QWidget

from openmocap_studio.gui.common import default_core, safe_disconnect

if TYPE_CHECKING:
    from openmocap_studio.runtime.core_api import StudioCore

UNLABELLED = QColor(235, 60, 50)
LABELLED = QColor(60, 220, 90)
COASTING = QColor(240, 200, 60)
#: A press that moves fewer widget px than this before release is a click, not a drag.
DRAG_THRESHOLD_PX = 4
#: A click picks the nearest POI within this many widget px (or 6 image px when zoomed out).
PICK_RADIUS_WIDGET_PX = 14.0
MIN_PICK_RADIUS_IMAGE_PX = 6.0
ZOOM_STEP = 1.25
MAX_ZOOM = 40.0
#: Rings are drawn as cached sprites of whole-pixel radii (a blit per marker costs
#: ~2 µs; an antialiased path of 18 rings cost 0.2 ms, three per pane per frame).
_MAX_SPRITES = 256


def _ring_sprite(colour: QColor, width: float, radius: int, *, cross: float = 0.0,
                 dashed: bool = False, dpr: float = 1.0) -> QPixmap:  # fmt: skip
    """A transparent pixmap with one antialiased ring of ``radius`` px (and a small
    cross at its centre when ``cross`` > 0), centred in a square of side
    ``2 * (radius + 2) + 1`` px (device-independent)."""
    half = radius + 2
    side = 2 * half + 1
    pixmap = QPixmap(max(1, round(side * dpr)), max(1, round(side * dpr)))
    pixmap.setDevicePixelRatio(dpr)
    pixmap.fill(Qt.GlobalColor.transparent)
    painter = QPainter(pixmap)
    painter.setRenderHint(QPainter.RenderHint.Antialiasing, True)
    pen = QPen(colour, width)
    if dashed:
        pen.setStyle(Qt.PenStyle.DashLine)
    painter.setPen(pen)
    centre = QPointF(half + 0.5, half + 0.5)
    painter.drawEllipse(centre, radius, radius)
    if cross > 0:
        painter.drawLine(centre - QPointF(cross, 0), centre + QPointF(cross, 0))
        painter.drawLine(centre - QPointF(0, cross), centre + QPointF(0, cross))
    painter.end()
    return pixmap


class NameChooser(QMenu):
    """The menu of marker names offered for one clicked marker (a camera pane's POI,
    a 3D marker): a disabled title, the names (checkable, ``data()`` the name,
    ``notes[name]`` appended to its text), then *Other name…* to type one.

    ``chosen(name)`` is called when a name is picked; ``closed(menu)`` once the menu
    has hidden (after ``chosen`` when a name was picked, so it is a cancel when
    none was). The menu hides before it emits the picked action's signal, hence the
    deferred call; while *Other name…*'s dialog is open, ``closed`` waits for it.
    """

    def __init__(
        self,
        parent: QWidget,
        title: str,
        names: Sequence[str],
        *,
        chosen: Callable[[str], None],
        closed: Callable[[NameChooser], None],
        notes: Mapping[str, str] | None = None,
        checked: Collection[str] = (),
    ) -> None:
        super().__init__(parent)
        self.setObjectName("nameChooser")
        self._chosen, self._closed = chosen, closed
        self._asking = False
        self._hidden_while_asking = False
        heading = self.addAction(title)
        heading.setEnabled(False)
        self.addSeparator()
        notes = notes or {}
        for name in names:
            note = notes.get(name)
            action = self.addAction(f"{name}  ({note})" if note else name)
            action.setCheckable(True)
            action.setChecked(name in checked)
            action.setData(name)
            action.triggered.connect(lambda _=False, n=name: self._chosen(n))
        if names:
            self.addSeparator()
        other = self.addAction("Other name…")
        other.setObjectName("otherName")
        other.triggered.connect(self._ask_name)
        self.aboutToHide.connect(lambda: QTimer.singleShot(0, self._after_hide))

    def action_for(self, name: str) -> QAction | None:
        """The action naming ``name`` (tests and scripts drive the menu with it)."""
        return next((a for a in self.actions() if a.data() == name), None)

    def _after_hide(self) -> None:
        if self._asking:
            self._hidden_while_asking = True  # closed() once the dialog has answered
        else:
            self._closed(self)

    def _ask_name(self) -> None:
        self._asking = True
        try:
            name, ok = QInputDialog.getText(self.parentWidget(), "Name the marker", "Marker name:")
        finally:
            self._asking = False
        if ok and name.strip():
            self._chosen(name.strip())
        if self._hidden_while_asking:
            self._hidden_while_asking = False
            self._closed(self)


class NameChooserHost:
    """What a view offering a :class:`NameChooser` for a clicked marker shares (a
    camera pane, the 3D view): one menu at a time, playback paused while it is
    open so the marker stays where it was clicked, and resumed once it closes.

    The view provides ``_core``, ``_chosen(name)`` (a name was picked),
    ``_drop_pending_choice()`` (True when a click was waiting for a name: the
    menu closed without one) and ``_after_choice()`` (after either).
    """

    chooser: NameChooser | None
    _core: Any
    _resume_after_choice: bool

    def _popup_chooser(
        self, title: str, placed: Collection[str], here: Collection[str], global_pos: QPoint
    ) -> NameChooser:
        """Offer the core's names under ``title``: the names ``placed`` now are
        checked and noted ("this marker" for those in ``here``, the clicked one)."""
        if self.chooser is not None:
            # Another marker clicked while a menu is open: that click is cancelled
            # now (its menu reports its close later, after this one has opened).
            self._drop_pending_choice()
            self.close_chooser()
        notes = {n: "this marker" if n in here else "on another marker: moves here" for n in placed}
        menu = NameChooser(
            self,  # type: ignore[arg-type]  # the host is a QWidget
            title,
            list(self._core.names),
            chosen=self._chosen,
            closed=self._chooser_closed,
            notes=notes,
            checked=placed,
        )
        self.chooser = menu
        if self._core.is_playing:
            self._core.pause()
            self._resume_after_choice = True
        menu.popup(global_pos)
        return menu

    def chooser_action(self, name: str) -> QAction | None:
        """The chooser's action for ``name`` (tests and scripts drive the menu with it)."""
        return self.chooser.action_for(name) if self.chooser is not None else None

    def close_chooser(self) -> None:
        if self.chooser is not None:
            self.chooser.close()

    def _chosen(self, name: str) -> None:
        raise NotImplementedError

    def _drop_pending_choice(self) -> bool:
        raise NotImplementedError

    def _after_choice(self) -> None:
        """After a name was picked or the menu cancelled (nothing by default)."""

    def _chooser_closed(self, menu: NameChooser) -> None:
        if menu is not self.chooser:  # one replaced by a newer menu
            menu.deleteLater()
            return
        if self._drop_pending_choice():  # hidden without a choice: cancelled
            self._finish_choice()
        if not menu.isVisible():
            menu.deleteLater()
            self.chooser = None

    def _finish_choice(self) -> None:
        if self._resume_after_choice:
            self._resume_after_choice = False
            self._core.play()
        self._after_choice()


class CameraView(NameChooserHost, QWidget):
    """The live view of camera ``camera_id`` of ``core`` (polled with :meth:`refresh`).

    Signals:
        message(str): a one-line note for the status bar (e.g. "no marker here").
        labelChosen(str, float, float): a name was given to the POI at (x, y) px.
        labelCancelled(float, float): the chooser for the POI at (x, y) was dismissed.
    """

    message = Signal(str)
    labelChosen = Signal(str, float, float)
    labelCancelled = Signal(float, float)

    def __init__(
        self, camera_id: str, parent: QWidget | None = None, core: StudioCore | None = None
    ) -> None:
        super().__init__(parent)
        self.camera_id = camera_id
        self._core = core if core is not None else default_core()
        self._snapshot: Any = None
        self._image: QImage | None = None
        self._array: np.ndarray | None = None  # keeps the QImage's pixels alive
        self._shown_index: int | None = None
        self._fit = True
        self._scale = 1.0
        self._offset = QPointF(0.0, 0.0)
        self._press: QPointF | None = None
        self._panning = False
        self._paint_times: deque[float] = deque(maxlen=256)
        #: paint events and new snapshots taken (tests and benches count repaints)
        self.paints = 0
        self.redraws = 0
        self._pending_new_frame = False
        self.chooser: NameChooser | None = None
        self.context_menu: QMenu | None = None
        self._choice: tuple[str, float, float] | None = None
        self._choosing_at: tuple[float, float] | None = None
        self._resume_after_choice = False
        self.setMinimumSize(160, 120)
        self.setSizePolicy(QSizePolicy.Policy.Expanding, QSizePolicy.Policy.Expanding)
        self.setMouseTracking(False)
        self.setFocusPolicy(Qt.FocusPolicy.ClickFocus)
        self.setAttribute(Qt.WidgetAttribute.WA_OpaquePaintEvent)
        self._label_font = QFont(self.font())
        self._label_font.setPointSizeF(max(7.0, self._label_font.pointSizeF() * 0.85))
        # Marker names drawn as cached static texts (laid out once, not every frame),
        # placed by their top-left corner: baseline minus the ascent.
        self._ascent = QFontMetricsF(self._label_font).ascent()
        self._static_texts: dict[str, QStaticText] = {}
        self._sprites: dict[tuple[str, int, float], QPixmap] = {}
        self._fit_key: tuple[int, int, int, int] | None = None
        w, h = self._resolution()
        self.setToolTip(f"{camera_id} ({w}x{h}): click a marker to name it, wheel to zoom")
        self._core.labelsChanged.connect(self._on_labels_changed)
        self.destroyed.connect(self._disconnect)

    # ------------------------------------------------------------------ core
    def _disconnect(self) -> None:
        safe_disconnect(self._core.labelsChanged, self._on_labels_changed)

    def _on_labels_changed(self, camera_id: str) -> None:
        if camera_id == self.camera_id:
            self.refresh(force=True)

    def _resolution(self) -> tuple[int, int]:
        try:
            w, h = self._core.camera_resolution(self.camera_id)
        except (KeyError, AttributeError, ValueError):
            return 640, 480
        return int(w), int(h)

    @property
    def snapshot(self) -> Any:
        """The CameraSnapshot drawn now (or None before the first frame)."""
        return self._snapshot

    def refresh(self, force: bool = False) -> bool:
        """Read the camera's latest snapshot; repaint if it is a new one (another
        image, labels or status than the one shown). True if new; else nothing is
        touched, so polling an idle camera costs no paint."""
        snap = self._core.latest_camera(self.camera_id)
        if snap is None:
            return False
        old = self._snapshot
        same = old is not None and (
            snap is old
            or (
                snap.image is old.image
                and snap.tracked is old.tracked
                and snap.status == old.status
            )
        )
        if same and not force:
            return False  # a copy of what is shown (e.g. new drop counters): no repaint
        new_frame = self._snapshot is None or snap.index != self._shown_index
        self._snapshot = snap
        image = np.ascontiguousarray(snap.image)
        if image is not self._array:
            h, w = image.shape
            self._array = image
            self._image = QImage(
                image.data, w, h, image.strides[0], QImage.Format.Format_Grayscale8
            )
        self._pending_new_frame = self._pending_new_frame or new_frame
        self.redraws += 1
        self.update()
        return True

    # ------------------------------------------------------------- transform
    def _image_size(self) -> tuple[int, int]:
        if self._array is not None:
            return self._array.shape[1], self._array.shape[0]
        return self._resolution()

    def _apply_fit(self) -> None:
        w, h = self._image_size()
        s = min(self.width() / w, self.height() / h)
        self._scale = s
        self._offset = QPointF((self.width() - w * s) / 2.0, (self.height() - h * s) / 2.0)

    @property
    def scale(self) -> float:
        """Widget px per image px."""
        if self._fit:
            w, h = self._image_size()
            key = (self.width(), self.height(), w, h)
            if key != self._fit_key:  # the fitted transform only changes with a size
                self._fit_key = key
                self._apply_fit()
        return self._scale

    def image_to_widget(self, x: float, y: float) -> QPointF:
        """Image ``(x, y)`` px → paint coordinate in the widget."""
        s = self.scale
        return QPointF((x + 0.5) * s + self._offset.x(), (y + 0.5) * s + self._offset.y())

    def widget_pixel(self, x: float, y: float) -> QPoint:
        """The widget pixel showing image point ``(x, y)`` (where to click it)."""
        p = self.image_to_widget(x, y)
        return QPoint(math.floor(p.x()), math.floor(p.y()))

    def widget_to_image(self, pos: QPointF | QPoint) -> tuple[float, float]:
        """A mouse position (widget pixel ``p``, centre ``p + 0.5``) → image ``(x, y)`` px."""
        s = self.scale
        px, py = float(pos.x()) + 0.5, float(pos.y()) + 0.5
        return (px - self._offset.x()) / s - 0.5, (py - self._offset.y()) / s - 0.5

    def zoom_by(self, factor: float, anchor: QPointF | None = None) -> None:
        """Zoom around ``anchor`` (widget point; default the centre), keeping it fixed."""
        s = self.scale
        anchor = anchor if anchor is not None else QPointF(self.width() / 2, self.height() / 2)
        fit = min(self.width() / self._image_size()[0], self.height() / self._image_size()[1])
        new = min(max(s * factor, fit * 0.25), MAX_ZOOM)
        u = (anchor.x() - self._offset.x()) / s
        v = (anchor.y() - self._offset.y()) / s
        self._fit = False
        self._scale = new
        self._offset = QPointF(anchor.x() - u * new, anchor.y() - v * new)
        self.update()

    def pan_by(self, dx: float, dy: float) -> None:
        self.scale  # noqa: B018 (settles the fitted transform before moving it)
        self._fit = False
        self._offset = QPointF(self._offset.x() + dx, self._offset.y() + dy)
        self.update()

    def reset_view(self) -> None:
        """Fit the whole image in the pane."""
        self._fit = True
        self._fit_key = None
        self.update()

    @property
    def zoom(self) -> float:
        """Scale relative to the fitted view."""
        w, h = self._image_size()
        return self.scale / min(self.width() / w, self.height() / h)

    # -------------------------------------------------------------- painting
    @property
    def display_fps(self) -> float:
        """New camera frames painted per second over the last second."""
        now = time.perf_counter()
        recent = [t for t in self._paint_times if now - t <= 1.0]
        if len(recent) < 2:
            return 0.0
        span = max(now - recent[0], 1e-3)
        return len(recent) / span if span > 0.5 else (len(recent) - 1) / (recent[-1] - recent[0])

    def paintEvent(self, event: QPaintEvent) -> None:
        self.paints += 1
        painter = QPainter(self)
        painter.fillRect(self.rect(), QColor(18, 18, 20))
        s = self.scale
        if self._image is not None:
            w, h = self._image_size()
            target = QRectF(self._offset.x(), self._offset.y(), w * s, h * s)
            # Smooth downscaling costs a software-rendered pass per pane: only for a
            # still picture (paused, zoomed, resized), not for every live frame.
            smooth = s < 1.0 and not self._pending_new_frame
            painter.setRenderHint(QPainter.RenderHint.SmoothPixmapTransform, smooth)
            painter.drawImage(target, self._image)
            painter.setPen(QPen(QColor(70, 75, 85), 1.0))
            painter.drawRect(target.adjusted(-1, -1, 0, 0))
        snap = self._snapshot
        if snap is not None:
            self._draw_points(painter, snap, s)
        self._draw_overlay(painter, snap)
        painter.end()
        if self._pending_new_frame and snap is not None:
            self._pending_new_frame = False
            self._shown_index = snap.index
            self._paint_times.append(time.perf_counter())

    def _draw_points(self, painter: QPainter, snap: Any, s: float) -> None:
        # Few Qt calls per paint: every Python → Qt call may hand the GIL to a worker
        # thread and wait for it back, so rings go in one path per colour.
        painter.setRenderHint(QPainter.RenderHint.Antialiasing, True)
        painter.setFont(self._label_font)
        pois, tracked = snap.pois, snap.tracked
        idx = tracked.poi_index
        used = np.zeros(len(pois), bool)
        used[idx[idx >= 0]] = True
        radius = np.sqrt(np.nan_to_num(pois.area, nan=12.0) / math.pi)
        free = np.flatnonzero(~used)
        finite = np.all(np.isfinite(tracked.xy), axis=1)
        measured = (idx >= 0) & finite
        coasting = (idx < 0) & finite
        r_free = np.maximum(5.0, radius[free] * s + 3.0)
        r_meas = np.maximum(5.0, radius[idx[measured]] * s + 3.0)
        free_w = self._to_widget(pois.xy[free])
        meas_w = self._to_widget(tracked.xy[measured])
        coast_w = self._to_widget(tracked.xy[coasting])
        r_coast = np.full(len(coast_w), max(5.0, 4.0 * s + 3.0))
        self._draw_rings(painter, "free", free_w, r_free)
        painter.setPen(QPen(UNLABELLED, 1.5))
        for (x, y), (wx, wy), r in zip(pois.xy[free], free_w, r_free, strict=True):
            painter.drawText(QPointF(wx + r + 2, wy - r), f"({x:.1f}, {y:.1f})")
        self._draw_rings(painter, "labelled", meas_w, r_meas)
        painter.setPen(QPen(LABELLED, 2.0))
        names = [n for n, ok in zip(tracked.names, measured, strict=True) if ok]
        ascent = self._ascent
        for name, (wx, wy), r in zip(names, meas_w, r_meas, strict=True):
            painter.drawStaticText(QPointF(wx + r + 2, wy - r - ascent), self._static_text(name))
        if len(coast_w):
            self._draw_rings(painter, "coasting", coast_w, r_coast)
            painter.setPen(QPen(COASTING, 1.5))
            names = [n for n, ok in zip(tracked.names, coasting, strict=True) if ok]
            for name, (wx, wy), r in zip(names, coast_w, r_coast, strict=True):
                painter.drawStaticText(
                    QPointF(wx + r + 2, wy - r - ascent), self._static_text(f"{name} ?")
                )

    #: kind → (colour, pen width, cross arm px, dashed) of its rings
    _RING_STYLES: ClassVar[dict[str, tuple[QColor, float, float, bool]]] = {
        "free": (UNLABELLED, 1.5, 0.0, False),
        "labelled": (LABELLED, 2.0, 3.0, False),
        "coasting": (COASTING, 1.5, 0.0, True),
    }

    def _draw_rings(
        self, painter: QPainter, kind: str, centres: np.ndarray, radii: np.ndarray
    ) -> None:
        """One ring sprite per marker: ``centres`` ``(N, 2)`` paint px, ``radii`` ``(N,)`` px."""
        if not len(centres):
            return
        colour, width, cross, dashed = self._RING_STYLES[kind]
        dpr = self.devicePixelRatioF()
        cache = self._sprites
        corners = np.floor(centres).astype(np.int64)
        for (x, y), r in zip(
            corners.tolist(), np.rint(radii).astype(np.int64).tolist(), strict=True
        ):
            key = (kind, r, dpr)
            sprite = cache.get(key)
            if sprite is None:
                if len(cache) > _MAX_SPRITES:
                    cache.clear()
                sprite = cache[key] = _ring_sprite(
                    colour, width, r, cross=cross, dashed=dashed, dpr=dpr
                )
            painter.drawPixmap(x - r - 2, y - r - 2, sprite)

    def _static_text(self, text: str) -> QStaticText:
        cache = self._static_texts
        static = cache.get(text)
        if static is None:
            if len(cache) > 1000:  # names come and go (a new rig): keep it bounded
                cache.clear()
            static = cache[text] = QStaticText(text)
            static.prepare(font=self._label_font)
        return static

    def _to_widget(self, xy: np.ndarray) -> np.ndarray:
        """``(N, 2)`` image px → ``(N, 2)`` paint coordinates (vectorised image_to_widget)."""
        s = self.scale
        off = np.array([self._offset.x(), self._offset.y()])
        return (np.asarray(xy, np.float64).reshape(-1, 2) + 0.5) * s + off

    def _draw_overlay(self, painter: QPainter, snap: Any) -> None:
        painter.setRenderHint(QPainter.RenderHint.Antialiasing, False)
        w, h = self._image_size()
        text = f"{self.camera_id}  {w}x{h}"
        if snap is not None:
            text += f"  frame {snap.index}  {snap.fps:.0f} fps  {len(snap.pois)} POIs"
            if snap.status != "ok":
                text += f"  [{snap.status.upper()}]"
        metrics = painter.fontMetrics()
        box = QRectF(4, 4, metrics.horizontalAdvance(text) + 10, metrics.height() + 6)
        painter.fillRect(box, QColor(0, 0, 0, 160))
        lost = snap is not None and snap.status != "ok"
        painter.setPen(QColor(255, 120, 100) if lost else QColor(230, 230, 230))
        painter.drawText(box.adjusted(5, 3, 0, 0), Qt.AlignmentFlag.AlignLeft, text)

    def resizeEvent(self, event: QResizeEvent) -> None:
        super().resizeEvent(event)
        self.update()

    # ----------------------------------------------------------------- mouse
    def wheelEvent(self, event: QWheelEvent) -> None:
        steps = event.angleDelta().y() / 120.0
        if steps:
            self.zoom_by(ZOOM_STEP**steps, event.position())
        event.accept()

    def mousePressEvent(self, event: QMouseEvent) -> None:
        if event.button() in (Qt.MouseButton.LeftButton, Qt.MouseButton.MiddleButton):
            self._press = event.position()
            self._last = event.position()
            self._panning = event.button() == Qt.MouseButton.MiddleButton
            event.accept()
        elif event.button() == Qt.MouseButton.RightButton:
            self.open_context_menu(event.globalPosition().toPoint())
            event.accept()
        else:
            super().mousePressEvent(event)

    def mouseMoveEvent(self, event: QMouseEvent) -> None:
        if self._press is None:
            return
        pos = event.position()
        if not self._panning:
            moved = pos - self._press
            if abs(moved.x()) + abs(moved.y()) >= DRAG_THRESHOLD_PX:
                self._panning = True
        if self._panning:
            delta = pos - self._last
            self.pan_by(delta.x(), delta.y())
        self._last = pos

    def mouseReleaseEvent(self, event: QMouseEvent) -> None:
        if self._press is None:
            return
        was_click = not self._panning and event.button() == Qt.MouseButton.LeftButton
        self._press = None
        self._panning = False
        if was_click:
            self.click_at(event.position())
        event.accept()

    def mouseDoubleClickEvent(self, event: QMouseEvent) -> None:
        if event.button() == Qt.MouseButton.MiddleButton:
            self.reset_view()
        else:
            self.mousePressEvent(event)

    # -------------------------------------------------------------- labelling
    def poi_at(self, pos: QPointF | QPoint) -> tuple[int, float, float] | None:
        """The POI under a widget position: ``(index, x, y)`` image px, or None."""
        snap = self._snapshot
        if snap is None or not len(snap.pois):
            return None
        x, y = self.widget_to_image(pos)
        i, d = snap.pois.nearest(x, y)
        radius = max(MIN_PICK_RADIUS_IMAGE_PX, PICK_RADIUS_WIDGET_PX / self.scale)
        if i < 0 or d > radius:
            return None
        px, py = snap.pois.xy[i]
        return i, float(px), float(py)

    def click_at(self, pos: QPointF | QPoint) -> None:
        """A left click: on a POI open the chooser of names, elsewhere say so."""
        hit = self.poi_at(pos)
        if hit is None:
            x, y = self.widget_to_image(pos)
            self.message.emit(f"{self.camera_id}: no marker at ({x:.1f}, {y:.1f})")
            return
        self.open_chooser(hit[0], hit[1], hit[2], self.mapToGlobal(QPointF(pos).toPoint()))

    def open_chooser(self, poi: int, x: float, y: float, global_pos: QPoint) -> QMenu:
        """Offer the core's names for the POI ``poi`` at ``(x, y)`` px (non-blocking menu).

        Names already on a POI of this camera are checked; the one on this POI says
        so. Playback pauses while the menu is open, so the marker waits for its name.
        """
        snap = self._snapshot
        on_poi: dict[str, int] = {}
        if snap is not None:
            for name, k in zip(snap.tracked.names, snap.tracked.poi_index, strict=True):
                if k >= 0:
                    on_poi[name] = int(k)
        here = {name for name, k in on_poi.items() if k == poi}
        title = f"Name the marker at ({x:.1f}, {y:.1f})"
        menu = self._popup_chooser(title, set(on_poi), here, global_pos)
        self._choice = None
        self._choosing_at = (x, y)
        return menu

    def _chosen(self, name: str) -> None:
        if self._choosing_at is None:
            return
        x, y = self._choosing_at
        self._choice = (name, x, y)
        self._choosing_at = None
        if not self._core.set_label(self.camera_id, name, x, y):
            self.message.emit(f"{self.camera_id}: no marker near ({x:.1f}, {y:.1f}) any more")
        else:
            self.labelChosen.emit(name, x, y)
            self.message.emit(f"{self.camera_id}: {name} at ({x:.1f}, {y:.1f})")
        self._finish_choice()

    def _drop_pending_choice(self) -> bool:
        if self._choosing_at is None:
            return False
        x, y = self._choosing_at
        self._choosing_at = None
        self.labelCancelled.emit(x, y)
        return True

    def _after_choice(self) -> None:
        self.refresh(force=True)

    # ---------------------------------------------------------- context menu
    def open_context_menu(self, global_pos: QPoint) -> QMenu:
        menu = QMenu(self)
        menu.addAction("Clear labels", lambda: self._core.clear_labels(self.camera_id))
        menu.addAction("Save frame as PNG…", self._save_frame_dialog)
        menu.addAction("Save view as PNG…", self._save_view_dialog)
        menu.addSeparator()
        menu.addAction("Zoom to fit", self.reset_view)
        menu.aboutToHide.connect(menu.deleteLater)
        self.context_menu = menu
        menu.popup(global_pos)
        return menu

    def save_frame(self, path: str) -> bool:
        """Save the camera's pixels (the frame shown, no overlay) as an 8-bit PNG."""
        if self._image is None:
            return False
        return self._image.save(str(path), "PNG")

    def save_view(self, path: str) -> bool:
        """Save what the pane shows (frame, zoom and POI overlay) as a PNG."""
        return self.grab().save(str(path), "PNG")

    def _save_frame_dialog(self) -> None:
        self._save_dialog(self.save_frame, f"{self.camera_id}_frame.png")

    def _save_view_dialog(self) -> None:
        self._save_dialog(self.save_view, f"{self.camera_id}_view.png")

    def _save_dialog(self, save: Any, default: str) -> None:
        path, _ = QFileDialog.getSaveFileName(self, "Save as PNG", default, "PNG images (*.png)")
        if path:
            ok = save(path)
            self.message.emit(f"saved {path}" if ok else f"could not save {path}")

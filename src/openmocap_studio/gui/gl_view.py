"""The 3D visualization window: floor grid (mm, Z up), markers, bones, camera
frustums, the unlabelled 3D markers (grey) and the rigid bodies' poses (RGB axes).

pyqtgraph's GL items, drawn off screen (gui/offscreen_gl.py: a QOpenGLWidget
would make Qt compose the whole window through OpenGL on every camera pane's
repaint); items are updated with ``setData`` from the main window's poll timer
(:meth:`VisualizationView.refresh`), never per camera frame, and only when the
core has a new frame set: under Xvfb the GL is software (llvmpipe), so a frame
drawn for nothing costs two cores' worth of threads.
Drag orbits, wheel zooms, right-click → "Reset view"; a click on a marker (named
or grey) opens the camera panes' name chooser and names it through
``core.set_label_3d``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import pyqtgraph.opengl as gl
from PySide6.QtCore import QPoint, QPointF, Qt, Signal
from PySide6.QtGui import QAction, QColor, QImage, QMouseEvent, QPainter, QVector3D
from PySide6.QtWidgets import QWidget

from openmocap_studio.gui.camera_view import DRAG_THRESHOLD_PX, NameChooser, NameChooserHost
from openmocap_studio.gui.common import default_core, safe_disconnect
from openmocap_studio.gui.offscreen_gl import OffscreenGLView

if TYPE_CHECKING:
    from openmocap_studio.runtime.core_api import StudioCore

#: Marker colour (RGBA 0–1); nothing else in the scene uses it, so its pixels can be counted.
MARKER_RGBA = (1.0, 0.55, 0.0, 1.0)
MARKER_RGB8 = (255, 140, 0)
BONE_RGBA = (0.85, 0.9, 0.95, 0.9)
FRUSTUM_RGBA = (0.3, 0.75, 1.0, 0.9)
MARKER_SIZE_PX = 9.0
#: Unlabelled 3D markers: grey and smaller than the named ones (no name fits them).
UNLABELLED_RGBA = (0.65, 0.65, 0.65, 1.0)
UNLABELLED_RGB8 = (166, 166, 166)
UNLABELLED_SIZE_PX = 6.0
#: A rigid body's axes: x red, y green, z blue, this long (mm), with its name.
BODY_AXIS_MM = 100.0
BODY_AXIS_RGBA = ((1.0, 0.0, 0.0, 1.0), (0.0, 1.0, 0.0, 1.0), (0.0, 0.0, 1.0, 1.0))
BODY_LABEL_RGB = (235, 235, 235)
#: A click picks the nearest drawn marker within this many widget px.
PICK_RADIUS_PX = 10.0
GRID_SPACING_MM = 500.0
BACKGROUND = (24, 26, 30)
CAMERA_LABEL_RGB = (120, 200, 255)


def frustum_segments(calibration: Any, depth_mm: float) -> np.ndarray:
    """``(S * 2, 3)`` mm line segment end points drawing each camera as a pyramid:
    centre ``C = -R^T t`` to the four image corners (rays through the outer pixel
    edges, cut at ``depth_mm`` along the optical axis), the far rectangle, and a
    tick on the top edge so the image's up is visible."""
    segments: list[np.ndarray] = []
    for cam in calibration.cameras:
        w, h = cam.width, cam.height
        corners_px = np.array([[-0.5, -0.5], [w - 0.5, -0.5], [w - 0.5, h - 0.5], [-0.5, h - 0.5]])
        centre, rays = cam.rays(corners_px)
        axis = cam.R[2]  # optical axis in the world
        far = centre + rays * (depth_mm / (rays @ axis))[:, None]
        for k in range(4):
            segments += [centre, far[k], far[k], far[(k + 1) % 4]]
        top_mid = 0.5 * (far[0] + far[1])
        up = top_mid - 0.5 * (far[2] + far[3])
        segments += [far[0] + 0.35 * (far[1] - far[0]), top_mid + 0.15 * up]
        segments += [top_mid + 0.15 * up, far[0] + 0.65 * (far[1] - far[0])]
    return np.asarray(segments, np.float64).reshape(-1, 3)


def body_axes_segments(poses: Any) -> tuple[np.ndarray, np.ndarray]:
    """``(6 P, 3)`` mm segment end points and ``(6 P, 4)`` RGBA of the P found poses'
    axes: from each body's origin along its rotation's columns (the body's x, y, z in
    the world), :data:`BODY_AXIS_MM` long, coloured x red, y green, z blue."""
    found = [p for p in poses if p is not None]
    pos = np.zeros((6 * len(found), 3))
    colour = np.zeros((6 * len(found), 4))
    for k, pose in enumerate(found):
        origin = np.asarray(pose.position_mm, np.float64)
        rotation = np.asarray(pose.rotation, np.float64)
        for a in range(3):
            row = 6 * k + 2 * a
            pos[row] = origin
            pos[row + 1] = origin + BODY_AXIS_MM * rotation[:, a]
            colour[row : row + 2] = BODY_AXIS_RGBA[a]
    return pos, colour


def count_colour_blobs(image: QImage, rgb: tuple[int, int, int], tolerance: int = 40) -> int:
    """Connected blobs of pixels within ``tolerance`` (per channel) of ``rgb`` in ``image``."""
    import cv2

    img = image.convertToFormat(QImage.Format.Format_RGB888)
    w, h = img.width(), img.height()
    arr = np.frombuffer(img.constBits(), np.uint8, count=img.bytesPerLine() * h)
    arr = arr.reshape(h, img.bytesPerLine())[:, : w * 3].reshape(h, w, 3).astype(np.int16)
    mask = np.all(np.abs(arr - np.array(rgb, np.int16)) <= tolerance, axis=2).astype(np.uint8)
    n, _ = cv2.connectedComponents(mask, connectivity=8)
    return int(n - 1)


class VisualizationView(NameChooserHost, OffscreenGLView):
    """The core's latest reconstruction in 3D, with the rig that sees it.

    Signals:
        message(str): a one-line note for the status bar (e.g. a name not taken).
    """

    message = Signal(str)

    def __init__(self, parent: QWidget | None = None, core: StudioCore | None = None) -> None:
        super().__init__(parent)
        self._core = core if core is not None else default_core()
        self.setBackgroundColor(BACKGROUND)
        self.setMinimumSize(200, 150)
        self._grid = gl.GLGridItem(color=(140, 140, 150, 90))
        self._grid.setSize(8000, 8000, 1)
        self._grid.setSpacing(GRID_SPACING_MM, GRID_SPACING_MM, 1)
        self.addItem(self._grid)
        self._axes = gl.GLAxisItem(size=QVector3D(400, 400, 400))
        self.addItem(self._axes)
        self._frustums = gl.GLLinePlotItem(mode="lines", color=FRUSTUM_RGBA, width=1.5)
        self._frustums.setVisible(False)
        self.addItem(self._frustums)
        self._bones = gl.GLLinePlotItem(mode="lines", color=BONE_RGBA, width=2.0)
        self._bones.setVisible(False)
        self.addItem(self._bones)
        self._markers = gl.GLScatterPlotItem(size=MARKER_SIZE_PX, color=MARKER_RGBA, pxMode=True)
        # Opaque, drawn last: every marker pixel keeps its exact colour.
        self._markers.setGLOptions("opaque")
        self._markers.setVisible(False)
        self.addItem(self._markers)
        self.unlabelled_item = gl.GLScatterPlotItem(
            size=UNLABELLED_SIZE_PX, color=UNLABELLED_RGBA, pxMode=True
        )
        self.unlabelled_item.setGLOptions("opaque")
        self.unlabelled_item.setVisible(False)
        self.addItem(self.unlabelled_item)
        self.body_axes_item = gl.GLLinePlotItem(mode="lines", width=3.0, glOptions="opaque")
        self.body_axes_item.setVisible(False)
        self.addItem(self.body_axes_item)
        #: (body name, (3,) mm) of each found rigid body, its name drawn over the scene
        self._body_labels: list[tuple[str, np.ndarray]] = []
        #: what a click can pick: (N, 3) mm of the drawn markers and their names
        #: (None for an unlabelled one), from the last refresh
        self._pick_xyz = np.zeros((0, 3))
        self._pick_names: list[str | None] = []
        self._press: QPointF | None = None
        self._dragged = False
        self.chooser: NameChooser | None = None
        self._choosing_xyz: np.ndarray | None = None
        self._resume_after_choice = False
        #: (camera id, (3,) mm) of each camera's label, drawn over the scene
        self._labels: list[tuple[str, np.ndarray]] = []
        self._shown: Any = None
        #: frames rendered (paintGL calls) and new frame sets drawn, for tests and benches
        self.paints = 0
        self.redraws = 0
        self._count = 0
        self._bone_count = 0
        reset = QAction("Reset view", self)
        reset.triggered.connect(self.reset_view)
        self.addAction(reset)
        self.reset_action = reset
        self.setContextMenuPolicy(Qt.ContextMenuPolicy.ActionsContextMenu)
        self._core.sourceChanged.connect(self._on_source_changed)
        self._core.namesChanged.connect(self._on_names_changed)
        self.destroyed.connect(self._disconnect)
        self._on_source_changed()

    def _disconnect(self) -> None:
        safe_disconnect(self._core.sourceChanged, self._on_source_changed)
        safe_disconnect(self._core.namesChanged, self._on_names_changed)

    # --------------------------------------------------------------- the rig
    def _on_source_changed(self) -> None:
        self._labels = []
        calibration = self._core.calibration
        if calibration is None or not len(calibration):
            self._frustums.setVisible(False)
        else:
            centres = np.array([c.center for c in calibration.cameras])
            spread = float(np.max(np.linalg.norm(centres - centres.mean(0), axis=1)))
            depth = max(150.0, 0.12 * spread)
            self._frustums.setData(pos=frustum_segments(calibration, depth))
            self._frustums.setVisible(True)
            self._labels = [
                (cam.id, c + np.array([0.0, 0.0, 80.0]))
                for cam, c in zip(calibration.cameras, centres, strict=True)
            ]
        self._shown = None
        self.reset_view()

    def _on_names_changed(self) -> None:
        self._shown = None
        self.refresh()

    def reset_view(self) -> None:
        """Look at the capture volume from above and behind, with every camera in view."""
        calibration = self._core.calibration
        if calibration is None or not len(calibration):
            self.setCameraPosition(
                pos=QVector3D(0, 0, 900), distance=6000, elevation=30, azimuth=-60
            )
            return
        centres = np.array([c.center for c in calibration.cameras])
        middle = centres.mean(axis=0)
        radius = float(np.max(np.linalg.norm(centres[:, :2] - middle[:2], axis=1)))
        # From outside the ring of cameras, slightly above: the volume fills the view.
        self.setCameraPosition(
            pos=QVector3D(float(middle[0]), float(middle[1]), 600.0),
            distance=max(2000.0, 1.9 * radius),
            elevation=28,
            azimuth=-60,
        )

    # --------------------------------------------------------------- markers
    def paintGL(self, *args: Any, **kwargs: Any) -> None:
        self.paints += 1
        super().paintGL(*args, **kwargs)

    def paint_overlay(self, painter: QPainter) -> None:
        for labels, rgb in ((self._labels, CAMERA_LABEL_RGB), (self._body_labels, BODY_LABEL_RGB)):
            if not labels:
                continue
            painter.setPen(QColor(*rgb))
            where = self.project(np.array([p for _, p in labels]))
            for (name, _), (x, y) in zip(labels, where, strict=True):
                if np.isfinite(x):
                    painter.drawText(QPointF(x, y), name)

    def refresh(self) -> bool:
        """Show the latest frame set and schedule one repaint, when it is a new one
        (another snapshot than the one shown); else touch nothing. True when new."""
        snap = self._core.latest_frame_set()
        if snap is None or snap is self._shown:
            return False
        self._shown = snap
        self.redraws += 1
        rec = snap.reconstruction
        valid = rec.valid
        pos = rec.xyz[valid]
        self._count = len(pos)
        if self._count:
            self._markers.setData(pos=pos, color=MARKER_RGBA, size=MARKER_SIZE_PX)
        if self._markers.visible() != bool(self._count):
            self._markers.setVisible(bool(self._count))
        segments = self._bone_segments(rec)
        self._bone_count = len(segments) // 2
        if self._bone_count:
            self._bones.setData(pos=segments)
        if self._bones.visible() != bool(self._bone_count):
            self._bones.setVisible(bool(self._bone_count))
        unlabelled = np.asarray(snap.unlabelled, np.float64).reshape(-1, 3)
        unlabelled = unlabelled[np.all(np.isfinite(unlabelled), axis=1)]
        if len(unlabelled):
            self.unlabelled_item.setData(
                pos=unlabelled, color=UNLABELLED_RGBA, size=UNLABELLED_SIZE_PX
            )
        if self.unlabelled_item.visible() != bool(len(unlabelled)):
            self.unlabelled_item.setVisible(bool(len(unlabelled)))
        self._draw_poses(snap.poses)
        self._pick_xyz = np.vstack([pos, unlabelled])
        self._pick_names = [n for n, ok in zip(rec.names, valid, strict=True) if ok]
        self._pick_names += [None] * len(unlabelled)
        self.update()  # setData asks too; Qt merges them into one frame
        return True

    def _draw_poses(self, poses: Any) -> None:
        segments, colours = body_axes_segments(poses)
        if len(segments):
            self.body_axes_item.setData(pos=segments, color=colours)
        if self.body_axes_item.visible() != bool(len(segments)):
            self.body_axes_item.setVisible(bool(len(segments)))
        # The name just off the tip of the body's z axis.
        self._body_labels = [
            (p.body, np.asarray(p.position_mm) + 1.1 * BODY_AXIS_MM * np.asarray(p.rotation)[:, 2])
            for p in poses
            if p is not None
        ]

    def _bone_segments(self, rec: Any) -> np.ndarray:
        bones = self._core.bones
        if not bones:
            return np.zeros((0, 3))
        where = {n: i for i, n in enumerate(rec.names)}
        valid = rec.valid
        ends = [
            (where[a], where[b])
            for a, b in bones
            if a in where and b in where and valid[where[a]] and valid[where[b]]
        ]
        if not ends:
            return np.zeros((0, 3))
        idx = np.array(ends).reshape(-1)
        return rec.xyz[idx]

    # ---------------------------------------------------------- click-to-name
    def mousePressEvent(self, ev: QMouseEvent) -> None:
        if ev.button() == Qt.MouseButton.LeftButton:
            self._press, self._dragged = ev.position(), False
        super().mousePressEvent(ev)

    def mouseMoveEvent(self, ev: QMouseEvent) -> None:
        if self._press is not None and not self._dragged:
            moved = ev.position() - self._press
            self._dragged = abs(moved.x()) + abs(moved.y()) >= DRAG_THRESHOLD_PX
        super().mouseMoveEvent(ev)  # orbits

    def mouseReleaseEvent(self, ev: QMouseEvent) -> None:
        click = ev.button() == Qt.MouseButton.LeftButton and self._press is not None
        if click and not self._dragged:
            self.click_at(ev.position())
        self._press = None
        super().mouseReleaseEvent(ev)

    def marker_at(self, pos: QPointF | QPoint) -> tuple[str | None, np.ndarray] | None:
        """The drawn marker nearest a widget position within :data:`PICK_RADIUS_PX`:
        ``(name or None when unlabelled, (3,) mm)``, or None."""
        if not len(self._pick_xyz):
            return None
        d = np.linalg.norm(self.project(self._pick_xyz) - [pos.x(), pos.y()], axis=1)
        d = np.where(np.isfinite(d), d, np.inf)
        k = int(np.argmin(d))
        if d[k] > PICK_RADIUS_PX:
            return None
        return self._pick_names[k], self._pick_xyz[k].copy()

    def click_at(self, pos: QPointF | QPoint) -> NameChooser | None:
        """A left click: on a marker open the chooser of names, elsewhere nothing
        (a click in empty space is how an orbit starts)."""
        hit = self.marker_at(pos)
        if hit is None:
            return None
        return self.open_chooser(hit[0], hit[1], self.mapToGlobal(QPointF(pos).toPoint()))

    def open_chooser(self, current: str | None, xyz: np.ndarray, global_pos: QPoint) -> NameChooser:
        """Offer the core's names for the 3D marker at ``xyz`` (mm) named ``current``
        (None: unlabelled). Names placed in the latest frame set are checked. Playback
        pauses while the menu is open, so the marker stays where it was clicked."""
        placed = {n for n in self._pick_names if n is not None}
        x, y, z = (float(v) for v in xyz)
        title = f"Name the 3D marker at ({x:.0f}, {y:.0f}, {z:.0f}) mm"
        menu = self._popup_chooser(title, placed, {current} - {None}, global_pos)
        self._choosing_xyz = np.asarray(xyz, np.float64)
        return menu

    def _chosen(self, name: str) -> None:
        xyz, self._choosing_xyz = self._choosing_xyz, None
        if xyz is None:
            return
        x, y, z = (float(v) for v in xyz)
        if self._core.set_label_3d(name, (x, y, z)):
            self.message.emit(f"3D: {name} at ({x:.0f}, {y:.0f}, {z:.0f}) mm")
        else:
            self.message.emit(
                f"3D: no camera has a marker at ({x:.0f}, {y:.0f}, {z:.0f}) mm to name {name}"
            )
        self._finish_choice()

    def _drop_pending_choice(self) -> bool:
        pending, self._choosing_xyz = self._choosing_xyz is not None, None
        return pending

    # ----------------------------------------------------------------- tests
    def drawn_point_count(self) -> int:
        """Markers given to the scatter item by the last refresh."""
        return self._count

    def drawn_bone_count(self) -> int:
        """Bones (line segments) drawn by the last refresh."""
        return self._bone_count

    def marker_blobs_on_screen(self) -> int:
        """Render now and count the marker-coloured blobs in the framebuffer."""
        return count_colour_blobs(self.readQImage(), MARKER_RGB8)

    def unlabelled_blobs_on_screen(self) -> int:
        """Render now and count the grey (unlabelled marker) blobs in the framebuffer."""
        return count_colour_blobs(self.readQImage(), UNLABELLED_RGB8, tolerance=25)

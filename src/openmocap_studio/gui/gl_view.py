"""The 3D visualization window: floor grid (mm, Z up), markers, bones, camera frustums.

pyqtgraph's GL items, drawn off screen (gui/offscreen_gl.py: a QOpenGLWidget
would make Qt compose the whole window through OpenGL on every camera pane's
repaint); items are updated with ``setData`` from the main window's poll timer
(:meth:`VisualizationView.refresh`), never per camera frame, and only when the
core has a new frame set: under Xvfb the GL is software (llvmpipe), so a frame
drawn for nothing costs two cores' worth of threads.
Drag orbits, wheel zooms, right-click → "Reset view".
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import pyqtgraph.opengl as gl
from PySide6.QtCore import QPointF, Qt
from PySide6.QtGui import QAction, QColor, QImage, QPainter, QVector3D
from PySide6.QtWidgets import QWidget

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


class VisualizationView(OffscreenGLView):
    """The core's latest reconstruction in 3D, with the rig that sees it."""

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
        if not self._labels:
            return
        painter.setPen(QColor(*CAMERA_LABEL_RGB))
        where = self.project(np.array([p for _, p in self._labels]))
        for (name, _), (x, y) in zip(self._labels, where, strict=True):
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
        self.update()  # setData asks too; Qt merges them into one frame
        return True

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

    def drawn_point_count(self) -> int:
        """Markers given to the scatter item by the last refresh."""
        return self._count

    def drawn_bone_count(self) -> int:
        """Bones (line segments) drawn by the last refresh."""
        return self._bone_count

    def marker_blobs_on_screen(self) -> int:
        """Render now and count the marker-coloured blobs in the framebuffer."""
        return count_colour_blobs(self.readQImage(), MARKER_RGB8)

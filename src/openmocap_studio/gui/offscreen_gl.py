"""A pyqtgraph 3D view rendered off screen and shown as an image in a plain widget.

A ``QOpenGLWidget`` anywhere in a window makes Qt compose that whole window
through OpenGL on every repaint of any of its widgets. Under software GL
(llvmpipe: Xvfb, a VM, a laptop without drivers) that composition of the studio
window — four camera panes repainted 30 times a second — cost half a core
(measured: the two llvmpipe threads at 0.26 + 0.27 of a core). Here the scene is
drawn into a framebuffer object of an off-screen context only when the view
asked for a repaint (new data, orbit, resize), read back into a QImage, and
painted like any other image: the rest of the window stays raster-only.

:class:`OffscreenGLView` is pyqtgraph's ``GLViewMixin`` (items, camera, mouse
orbit/zoom, ``readQImage``) over a ``QWidget`` with the few ``QOpenGLWidget``
methods the mixin calls (``context``, ``makeCurrent``, ``isValid``,
``grabFramebuffer``). Items that paint with a QPainter onto the view
(``GLTextItem``) are not supported: draw 2D text in :meth:`paint_overlay` with
:meth:`project` instead.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from OpenGL import GL
from pyqtgraph.opengl.GLViewWidget import GLViewMixin
from PySide6.QtGui import (
    QColor,
    QImage,
    QOffscreenSurface,
    QOpenGLContext,
    QPainter,
    QPaintEvent,
    QSurfaceFormat,
    QVector3D,
)
from PySide6.QtOpenGL import QOpenGLFramebufferObject
from PySide6.QtWidgets import QWidget

_SHARE_ROOT: QOpenGLContext | None = None


def _share_root() -> QOpenGLContext | None:
    """The context every view's context shares with: pyqtgraph compiles its shader
    programs once per item class, in whichever context is current the first time,
    so all views must share their GL objects (Qt's global share context when the
    application made one, else the first view's context)."""
    global _SHARE_ROOT
    shared = QOpenGLContext.globalShareContext()
    if shared is not None:
        return shared
    if _SHARE_ROOT is None:
        root = QOpenGLContext()
        root.setFormat(QSurfaceFormat.defaultFormat())
        if not root.create():
            return None
        _SHARE_ROOT = root
    return _SHARE_ROOT


class OffscreenGLView(GLViewMixin, QWidget):
    """pyqtgraph's GL view drawn off screen (see the module docstring)."""

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self._context = QOpenGLContext()
        self._context.setFormat(QSurfaceFormat.defaultFormat())
        self._surface = QOffscreenSurface()
        self._fbo: QOpenGLFramebufferObject | None = None
        self._frame = QImage()
        self._initialized = False
        self._dirty = True
        self._gl_error: str | None = None

    # -------------------------------------------- the QOpenGLWidget subset
    def context(self) -> QOpenGLContext:
        return self._context

    def isValid(self) -> bool:
        return self._initialized

    def makeCurrent(self) -> None:
        self._ensure_context()
        self._context.makeCurrent(self._surface)
        if self._fbo is not None:
            self._fbo.bind()

    def doneCurrent(self) -> None:
        self._context.doneCurrent()

    def grabFramebuffer(self) -> QImage:
        """The scene rendered now, at the widget's size."""
        self._render()
        return QImage(self._frame)

    def update(self, *args: Any) -> None:
        """Schedule a repaint; the scene is rendered again at the next paint."""
        self._dirty = True
        super().update(*args)

    @property
    def gl_error(self) -> str | None:
        """Why the scene cannot be rendered (no OpenGL context), or None."""
        return self._gl_error

    # ------------------------------------------------------------ rendering
    def _ensure_context(self) -> bool:
        if self._context.isValid():
            return True
        root = _share_root()
        if root is not None:
            self._context.setShareContext(root)
        if not self._context.create():
            self._gl_error = "no OpenGL context could be created"
            return False
        self._surface.setFormat(self._context.format())
        self._surface.create()
        return True

    def _render(self) -> None:
        dpr = self.devicePixelRatioF()
        w, h = max(1, round(self.width() * dpr)), max(1, round(self.height() * dpr))
        if not self._ensure_context() or not self._context.makeCurrent(self._surface):
            self._gl_error = self._gl_error or "the OpenGL context cannot be made current"
            return
        try:
            if self._fbo is None or (self._fbo.width(), self._fbo.height()) != (w, h):
                self._fbo = QOpenGLFramebufferObject(
                    w, h, QOpenGLFramebufferObject.Attachment.CombinedDepthStencil
                )
            self._fbo.bind()
            if not self._initialized:
                self._initialized = True
                self.initializeGL()
            GL.glViewport(0, 0, w, h)
            self.paintGL()
            GL.glFinish()
            self._frame = self._fbo.toImage()
            self._frame.setDevicePixelRatio(dpr)
            self._fbo.release()
        finally:
            self._context.doneCurrent()
        self._dirty = False

    def paintEvent(self, event: QPaintEvent) -> None:
        if self._dirty:
            self._render()
        painter = QPainter(self)
        if self._frame.isNull():
            painter.fillRect(self.rect(), QColor(24, 26, 30))
            if self._gl_error:
                painter.setPen(QColor(230, 230, 230))
                painter.drawText(self.rect().adjusted(8, 8, -8, -8), 0, self._gl_error)
        else:
            painter.drawImage(0, 0, self._frame)
        self.paint_overlay(painter)
        painter.end()

    def paint_overlay(self, painter: QPainter) -> None:
        """Draw 2D text or marks over the scene (after it; widget coordinates)."""

    def project(self, points: np.ndarray) -> np.ndarray:
        """``(N, 3)`` scene points → ``(N, 2)`` widget px (NaN behind the camera)."""
        region = self.getViewport()
        m = self.projectionMatrix(region, region) * self.viewMatrix()
        out = np.full((len(points), 2), np.nan)
        w, h = self.width(), self.height()
        for i, p in enumerate(np.asarray(points, np.float64).reshape(-1, 3)):
            v = m.map(QVector3D(float(p[0]), float(p[1]), float(p[2])))
            eye = self.viewMatrix().map(QVector3D(float(p[0]), float(p[1]), float(p[2])))
            if eye.z() >= 0:  # behind the eye (it looks down -z)
                continue
            out[i] = ((v.x() + 1.0) * 0.5 * w, (1.0 - v.y()) * 0.5 * h)
        return out

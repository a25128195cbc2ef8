"""Diagnostics window: per-stage processing time of the last seconds as a stacked
area plot (the OpenMoCap paper's Figure 13: detect, track, reconstruct, write),
the frame-to-3D latency, each camera's measured fps, latency and drops, and each
marker's label confidence in the latest frame set (lowest first: the names to
check).

The plot is the most expensive thing the GUI thread draws (pyqtgraph paths and
axes in Python), so it is redrawn only when a new frame set came, from at most
:data:`MAX_PLOT_POINTS` points per stage (the slowest frame set of each bin, so
a spike still shows), each stage one curve filled down to zero in front of the
stages above it (opaque colours: the same picture as filling between curves,
at a fraction of the cost)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import QModelIndex, QRect, Qt
from PySide6.QtGui import QColor, QPainter
from PySide6.QtWidgets import (
    QHeaderView,
    QLabel,
    QSplitter,
    QStyledItemDelegate,
    QStyleOptionViewItem,
    QTableWidget,
    QTableWidgetItem,
    QVBoxLayout,
    QWidget,
)

from openmocap_studio.gui.common import default_core

if TYPE_CHECKING:
    from openmocap_studio.runtime.core_api import StudioCore

#: Stage order of the stack (bottom first) and colours; other keys follow in order seen.
STAGE_ORDER = ("detect", "track", "reconstruct", "write")
STAGE_COLOURS = {
    "detect": (66, 133, 244),
    "track": (52, 168, 83),
    "reconstruct": (251, 188, 5),
    "write": (234, 67, 53),
}
EXTRA_COLOURS = [(156, 39, 176), (0, 172, 193), (255, 112, 67), (124, 179, 66)]
HISTORY_S = 5.0
#: Points per curve drawn at most (the history is binned down to it).
MAX_PLOT_POINTS = 250
PLOT_BACKGROUND = (250, 250, 250)
FILL_ALPHA = 150 / 255


def _opaque(rgb: tuple[int, int, int]) -> tuple[int, int, int]:
    """``rgb`` at FILL_ALPHA over the plot's background, as an opaque colour."""
    return tuple(  # type: ignore[return-value]
        round(FILL_ALPHA * c + (1 - FILL_ALPHA) * b)
        for c, b in zip(rgb, PLOT_BACKGROUND, strict=True)
    )


def binned_max(t: np.ndarray, cum: np.ndarray, points: int) -> tuple[np.ndarray, np.ndarray]:
    """At most ``points`` columns of ``(t (F,), cum (S, F))``: each bin of consecutive
    frame sets keeps its last time and its largest value per stage (still stacked:
    ``cum[k] >= cum[k - 1]`` holds for the maxima too)."""
    n = len(t)
    if n <= points:
        return t, cum
    k = -(-n // points)  # frame sets per bin
    pad = (-n) % k
    # Bins end at the newest frame set: pad at the front with the first value.
    tt = np.concatenate([np.full(pad, t[0]), t])
    cc = np.concatenate([np.repeat(cum[:, :1], pad, axis=1), cum], axis=1)
    return tt.reshape(-1, k)[:, -1], cc.reshape(len(cum), -1, k).max(axis=2)


CAMERA_COLUMNS = ("Camera", "Resolution", "fps", "Latency ms", "Dropped", "POIs", "Status")
CONFIDENCE_COLUMNS = ("Marker", "Label confidence")
#: Item data role holding a confidence cell's value (float 0–1, or None: not placed).
CONFIDENCE_ROLE = int(Qt.ItemDataRole.UserRole) + 1


def confidence_rows(snapshot: Any) -> list[tuple[str, float | None]]:
    """``(name, confidence 0–1)`` of a FrameSetSnapshot's placed markers, lowest
    first (ties by name), then its names not placed this frame set as ``(name,
    None)`` (their confidence is 0 by definition: nothing to judge)."""
    if snapshot is None:
        return []
    rec = snapshot.reconstruction
    conf = np.asarray(snapshot.confidence, np.float64).reshape(-1)
    if len(conf) != len(rec.names):  # a snapshot without confidences: nothing to show
        return []
    valid = rec.valid
    placed = sorted(
        (
            (float(np.clip(c, 0.0, 1.0)), n)
            for n, c, ok in zip(rec.names, conf, valid, strict=True)
            if ok
        )
    )
    missing = [(n, None) for n, ok in zip(rec.names, valid, strict=True) if not ok]
    return [(n, c) for c, n in placed] + missing


def confidence_colour(value: float) -> QColor:
    """Red (0) through yellow (0.5) to green (1)."""
    return QColor.fromHsvF(max(0.0, min(1.0, value)) / 3.0, 0.75, 0.85)


class ConfidenceBar(QStyledItemDelegate):
    """Draws a confidence cell as a bar as long as its value, in its colour, under the
    number (the text of the cell)."""

    def paint(self, painter: QPainter, option: QStyleOptionViewItem, index: QModelIndex) -> None:
        value = index.data(CONFIDENCE_ROLE)
        if isinstance(value, float):
            r = option.rect.adjusted(2, 3, -2, -3)
            bar = QRect(r.x(), r.y(), round(r.width() * value), r.height())
            painter.fillRect(bar, confidence_colour(value))
        super().paint(painter, option, index)


def stacked_series(history: list[Any]) -> tuple[np.ndarray, list[str], np.ndarray]:
    """From FrameSetSnapshots: ``(t (F,) s relative to the last, stages, cum (S, F) ms)``
    where ``cum[k]`` is the sum of the first k+1 stages' times."""
    if not history:
        return np.zeros(0), [], np.zeros((0, 0))
    keys = [k for k in STAGE_ORDER if any(k in h.stage_ms for h in history)]
    for h in history:
        keys += [k for k in h.stage_ms if k not in keys]
    t = np.array([h.time_s for h in history], np.float64)
    t -= t[-1]
    values = np.array([[h.stage_ms.get(k, 0.0) for h in history] for k in keys], np.float64)
    return t, keys, np.cumsum(np.nan_to_num(values), axis=0)


def sync_skew_text(history: list[Any]) -> str:
    """ " · sync skew median a ms, max b ms" over the frame sets (the spread of their
    cameras' timestamps), or "" when every frame set was exactly in sync."""
    skew = np.array([getattr(h, "skew_ms", 0.0) for h in history], np.float64)
    if not len(skew) or not skew.any():
        return ""
    return f" · sync skew median {np.median(skew):.2f} ms, max {skew.max():.2f} ms"


class DiagnosticsView(QWidget):
    """Live stage-time plot and per-camera table (refreshed by the main window's timer)."""

    def __init__(self, parent: QWidget | None = None, core: StudioCore | None = None) -> None:
        super().__init__(parent)
        self._core = core if core is not None else default_core()
        self.plot = pg.PlotWidget(background=PLOT_BACKGROUND)
        self.plot.setLabel("bottom", "time", units="s")
        self.plot.setLabel("left", "processing time per frame set (ms)")
        self.plot.showGrid(x=True, y=True, alpha=0.25)
        self.plot.setMouseEnabled(x=False, y=True)
        self.plot.setXRange(-HISTORY_S, 0.0, padding=0)
        self._legend = self.plot.addLegend(offset=(10, 10))
        self._curves: dict[str, pg.PlotDataItem] = {}
        self._plotted: Any = None  # the last frame set plotted (identity)
        self._y_top: float | None = None
        #: times the plot was redrawn with new frame sets (tests count them)
        self.redraws = 0
        self.summary = QLabel("no frames yet")
        self.summary.setWordWrap(True)
        self.summary.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
        self.table = QTableWidget(0, len(CAMERA_COLUMNS))
        self.table.setHorizontalHeaderLabels(list(CAMERA_COLUMNS))
        self.table.verticalHeader().setVisible(False)
        self.table.horizontalHeader().setSectionResizeMode(QHeaderView.ResizeMode.Stretch)
        self.table.setEditTriggers(QTableWidget.EditTrigger.NoEditTriggers)
        self.confidence_table = QTableWidget(0, len(CONFIDENCE_COLUMNS))
        self.confidence_table.setObjectName("labelConfidence")
        self.confidence_table.setHorizontalHeaderLabels(list(CONFIDENCE_COLUMNS))
        self.confidence_table.verticalHeader().setVisible(False)
        self.confidence_table.horizontalHeader().setSectionResizeMode(
            QHeaderView.ResizeMode.Stretch
        )
        self.confidence_table.setEditTriggers(QTableWidget.EditTrigger.NoEditTriggers)
        # No selection: its highlight would hide the bars.
        self.confidence_table.setSelectionMode(QTableWidget.SelectionMode.NoSelection)
        self.confidence_table.setItemDelegateForColumn(1, ConfidenceBar(self.confidence_table))
        self.confidence_table.setToolTip(
            "How well each named marker's distances to the others fit (1: as expected), "
            "lowest first; names not placed in the latest frame set at the end"
        )
        self._confidence_shown: Any = None  # the frame set listed (identity)
        top = QWidget()
        lay = QVBoxLayout(top)
        lay.setContentsMargins(0, 0, 0, 0)
        lay.addWidget(self.plot, 1)
        lay.addWidget(self.summary)
        split = QSplitter(Qt.Orientation.Vertical)
        split.addWidget(top)
        bottom = QSplitter(Qt.Orientation.Horizontal)
        bottom.addWidget(self.table)
        bottom.addWidget(self.confidence_table)
        bottom.setStretchFactor(0, 3)
        bottom.setStretchFactor(1, 1)
        split.addWidget(bottom)
        split.setStretchFactor(0, 3)
        split.setStretchFactor(1, 1)
        layout = QVBoxLayout(self)
        layout.setContentsMargins(2, 2, 2, 2)
        layout.addWidget(split)

    def _curve(self, key: str, level: int) -> pg.PlotDataItem:
        """The curve of stage ``key``, the ``level``-th of the stack (0 at the bottom):
        filled down to zero, drawn in front of the stages above it."""
        curve = self._curves.get(key)
        if curve is None:
            n = len(self._curves)
            rgb = STAGE_COLOURS.get(key, EXTRA_COLOURS[n % len(EXTRA_COLOURS)])
            curve = self.plot.plot(
                [0.0],
                [0.0],
                pen=pg.mkPen(rgb, width=1),
                fillLevel=0.0,
                brush=pg.mkBrush(*_opaque(rgb)),
                name=key,
            )
            self._curves[key] = curve
        curve.setZValue(-level)
        return curve

    def refresh(self) -> bool:
        """Redraw from ``core.stage_history()`` and the cameras' latest snapshots,
        only what changed: the plot when a new frame set came (True then), the
        table's cells whose text changed."""
        history = self._core.stage_history(HISTORY_S)
        last = history[-1] if history else None
        new = last is not None and last is not self._plotted
        if new:
            self._plotted = last
            self.redraws += 1
            self._plot(history)
        self._refresh_table()
        self._refresh_confidence()
        return new

    def _plot(self, history: list[Any]) -> None:
        t, keys, cum = stacked_series(history)
        if len(t):
            tb, cb = binned_max(t, cum, MAX_PLOT_POINTS)
            for k, key in enumerate(keys):
                self._curve(key, k).setData(tb, cb[k])
            latency = np.array([h.latency_ms for h in history], np.float64)
            total = cum[-1]
            self._scale_y(total)
            self.summary.setText(
                f"{len(history)} frame sets in {-t[0]:.1f} s · processing "
                f"{np.median(total):.2f} ms median · camera-frame→3D latency median "
                f"{np.median(latency):.2f} ms, p95 {np.percentile(latency, 95):.2f} ms"
                + sync_skew_text(history)
            )

    def _scale_y(self, total: np.ndarray) -> None:
        """Y range up to 1.3 x the 98th percentile of the total (a few slow frame sets,
        a GC pause, must not flatten the plot), changed only when that leaves
        [0.5, 1] of the range shown: every change re-lays the axis and the curves."""
        n = len(total)
        if n > 10:
            k = int(0.98 * (n - 1))
            top = float(np.partition(total, k)[k]) * 1.3
        else:
            top = float(total.max())
        top = max(top, 0.5)
        shown = self._y_top
        if shown is None or top > shown or top < 0.5 * shown:
            self._y_top = top * 1.25  # headroom: the next frames rarely rescale
            self.plot.setYRange(0.0, self._y_top, padding=0)

    def _refresh_table(self) -> None:
        ids = list(self._core.camera_ids)
        if self.table.rowCount() != len(ids):
            self.table.setRowCount(len(ids))
        for row, cid in enumerate(ids):
            snap = self._core.latest_camera(cid)
            w, h = self._core.camera_resolution(cid)
            cells = [cid, f"{w}x{h}"]
            if snap is None:
                cells += ["–", "–", "–", "–", "waiting"]
            else:
                cells += [
                    f"{snap.fps:.1f}",
                    f"{snap.latency_ms:.2f}",
                    str(snap.dropped),
                    str(len(snap.pois)),
                    snap.status,
                ]
            for col, text in enumerate(cells):
                item = self.table.item(row, col)
                if item is None:
                    self.table.setItem(row, col, QTableWidgetItem(text))
                elif item.text() != text:
                    item.setText(text)

    def _refresh_confidence(self) -> None:
        """List the latest frame set's names by confidence, for a new frame set only,
        setting only the cells whose text changed."""
        snap = self._core.latest_frame_set()
        if snap is self._confidence_shown:
            return
        self._confidence_shown = snap
        rows = confidence_rows(snap)
        table = self.confidence_table
        if table.rowCount() != len(rows):
            table.setRowCount(len(rows))
        for row, (name, value) in enumerate(rows):
            text = "not placed" if value is None else f"{value:.2f}"
            for col, cell in enumerate((name, text)):
                item = table.item(row, col)
                if item is None:
                    item = QTableWidgetItem(cell)
                    table.setItem(row, col, item)
                elif item.text() != cell:
                    item.setText(cell)
            item = table.item(row, 1)
            if item.data(CONFIDENCE_ROLE) != value:
                item.setData(CONFIDENCE_ROLE, value)
                item.setForeground(QColor(120, 120, 120) if value is None else QColor(20, 20, 20))

    def confidence_listed(self) -> list[tuple[str, str]]:
        """The confidence table's rows as shown: ``(name, text)``."""
        table = self.confidence_table
        return [(table.item(r, 0).text(), table.item(r, 1).text()) for r in range(table.rowCount())]

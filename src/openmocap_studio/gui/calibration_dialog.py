"""Camera calibration dialog: the original's "camera parameters estimation" and more.

Three tabs pick the method: differential evolution (the original's fields and
defaults), chessboard intrinsics of one camera, and the metric wand (with the
L-frame floor). Each tab's fields are built from the calibrator's ``Params``
(pipeline/calibration/params.py, as the ``calibrate`` command's options are).
Samples (pipeline/calibration/sample_store.py) come from the live studio
(Begin/Stop collecting polls ``core.latest_camera(id).pois`` on a QTimer) or
offline from a take folder (detected with the threshold-cc detector in a
worker). Calibrate runs in a worker (gui/worker.py) with a progress bar, a live
cost plot and Cancel (the original froze its window); the wand runs the wand +
floor flow the command line runs (pipeline/calibration/wand_floor.py). The
results box shows the quality summary and says when the focal length is not
determined. Apply hands the calibration to the core (``core.set_calibration``),
Save writes a calibration file.

API (for the main window's menu entry)::

    dialog = CalibrationDialog(parent=None, core=None)  # core: MocapCore (default instance)
    dialog.show()
    dialog.calibrationApplied  # Signal(object): the Calibration given to the core
"""

from __future__ import annotations

from collections.abc import Callable
from os import PathLike
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import QTimer, Signal
from PySide6.QtGui import QColor, QImage, QPainter, QPixmap
from PySide6.QtWidgets import (
    QComboBox,
    QDialog,
    QFileDialog,
    QFormLayout,
    QGridLayout,
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QPlainTextEdit,
    QProgressBar,
    QPushButton,
    QTabWidget,
    QVBoxLayout,
    QWidget,
)

from openmocap_studio.errors import InputError
from openmocap_studio.gui.params_form import ParamsFields
from openmocap_studio.gui.worker import Progress, Worker
from openmocap_studio.io.calibration_file import write_calibration
from openmocap_studio.io.labels_file import read_labels
from openmocap_studio.io.take import read_take
from openmocap_studio.model.calibration import Calibration
from openmocap_studio.model.camera_model import CameraModel
from openmocap_studio.pipeline.calibration import (
    CALIBRATORS,
    CalibrationCancelled,
    CalibrationResult,
)
from openmocap_studio.pipeline.calibration.chessboard import find_corners
from openmocap_studio.pipeline.calibration.params import (
    ChessboardParams,
    DEParams,
    WandFloorParams,
    WandParams,
)
from openmocap_studio.pipeline.calibration.quality import coverage_map
from openmocap_studio.pipeline.calibration.sample_store import MIN_LFRAME_VIEWS, SampleStore
from openmocap_studio.pipeline.calibration.take_samples import (
    DetectionCancelled,
    detect_take,
    follow_labels,
    lframe_views,
)
from openmocap_studio.pipeline.calibration.wand_floor import calibrate_wand_floor

if TYPE_CHECKING:
    from openmocap_studio.runtime.core_api import StudioCore

#: Live polling interval, ms (faster than any camera, so no frame set is missed twice).
POLL_MS = 20
#: Size of each camera's coverage picture, px.
COVERAGE_SIZE = (160, 120)
#: Live chessboard grabs: at most one image per this many seconds.
BOARD_INTERVAL_S = 0.5


def _plain(result: CalibrationResult) -> tuple[CalibrationResult, Calibration, float]:
    """A calibration without a floor, as the results box takes it."""
    return result, result.calibration, float("nan")


def _coverage_pixmap(points: np.ndarray, width: int, height: int) -> QPixmap:
    """A small picture of one camera's image: covered grid cells shaded, samples as dots."""
    w, h = COVERAGE_SIZE
    image = QImage(w, h, QImage.Format.Format_RGB32)
    image.fill(QColor(30, 30, 30))
    painter = QPainter(image)
    counts = coverage_map(points, width, height)
    gy, gx = counts.shape
    for r in range(gy):
        for c in range(gx):
            if counts[r, c]:
                painter.fillRect(
                    int(c * w / gx), int(r * h / gy), int(w / gx) + 1, int(h / gy) + 1,
                    QColor(40, 90, 40),
                )  # fmt: skip
    painter.setPen(QColor(120, 255, 120))
    p = np.asarray(points, np.float64).reshape(-1, 2)
    p = p[np.all(np.isfinite(p), axis=1)]
    if len(p) > 4000:  # the picture is 160 px wide: a subset shows the same
        p = p[np.linspace(0, len(p) - 1, 4000).astype(int)]
    for x, y in p:
        painter.drawPoint(int((x + 0.5) * w / width), int((y + 0.5) * h / height))
    painter.end()
    return QPixmap.fromImage(image)


class CalibrationDialog(QDialog):
    """Collect samples, calibrate in a worker, inspect, apply and save.

    Public state for scripts and tests: :attr:`store` (the samples),
    :attr:`result` (the last :class:`CalibrationResult`), :attr:`calibration`
    (what Apply/Save use: floor-aligned when an L-frame was given),
    :attr:`status` ("idle", "collecting", "detecting", "calibrating", "done",
    "cancelled", "failed").
    """

    calibrationApplied = Signal(object)
    #: emitted when a worker (take detection or calibration) ends: its status
    jobFinished = Signal(str)

    def __init__(self, parent: QWidget | None = None, core: StudioCore | None = None) -> None:
        super().__init__(parent)
        if core is None:
            from openmocap_studio.gui.common import default_core

            core = default_core()
        self.core = core
        self.setWindowTitle("Camera calibration")
        self.result: CalibrationResult | None = None
        self.calibration: Calibration | None = None
        self.status = "idle"
        self.costs: list[float] = []
        self._job: Worker | None = None
        self._seen_index: dict[str, int] = {}
        self._last_board = 0.0
        self._poll_count = 0
        self.store = self._new_store()
        self.timer = QTimer(self)
        self.timer.setObjectName("calibration-collect")
        self.timer.timeout.connect(self.poll)
        self._build()
        self.refresh()

    # ------------------------------------------------------------------ build
    def _new_store(self) -> SampleStore:
        ids = list(getattr(self.core, "camera_ids", []) or [])
        sizes = [tuple(self.core.camera_resolution(cid)) for cid in ids]
        return SampleStore(ids, sizes)

    def _build(self) -> None:
        self.tabs = QTabWidget()
        self.tabs.addTab(self._de_tab(), "Differential evolution")
        self.tabs.addTab(self._chessboard_tab(), "Chessboard")
        self.tabs.addTab(self._wand_tab(), "Wand")
        self.tabs.setCurrentIndex(2)
        self.tabs.currentChanged.connect(lambda _: self.refresh())

        # Samples: collect live or from a take, count, coverage per camera.
        self.collect_button = QPushButton("Begin collecting")
        self.collect_button.setCheckable(True)
        self.collect_button.toggled.connect(self._toggle_collecting)
        self.take_button = QPushButton("Collect from take folder…")
        self.take_button.clicked.connect(self._ask_take)
        self.clear_button = QPushButton("Clear samples")
        self.clear_button.clicked.connect(self.clear_samples)
        self.count_label = QLabel()
        self.coverage_box = QWidget()
        self.coverage_grid = QGridLayout(self.coverage_box)
        self.coverage_labels: list[QLabel] = []
        samples = QGroupBox("Samples")
        sl = QVBoxLayout(samples)
        row = QHBoxLayout()
        for w in (self.collect_button, self.take_button, self.clear_button):
            row.addWidget(w)
        sl.addLayout(row)
        sl.addWidget(self.count_label)
        sl.addWidget(self.coverage_box)
        self._rebuild_coverage()

        # Run: calibrate / cancel, progress, live cost.
        self.calibrate_button = QPushButton("Calibrate")
        self.calibrate_button.clicked.connect(self.start_calibration)
        self.cancel_button = QPushButton("Cancel")
        self.cancel_button.setEnabled(False)
        self.cancel_button.clicked.connect(self.cancel)
        self.progress = QProgressBar()
        self.progress.setRange(0, 1000)
        self.cost_plot = pg.PlotWidget(background=(250, 250, 250))
        self.cost_plot.setLabel("left", "cost")
        self.cost_plot.setLabel("bottom", "step")
        self.cost_plot.setMinimumHeight(120)
        self.cost_curve = self.cost_plot.plot([], [], pen=pg.mkPen((30, 90, 200), width=2))
        run = QGroupBox("Calibrate")
        rl = QVBoxLayout(run)
        row = QHBoxLayout()
        row.addWidget(self.calibrate_button)
        row.addWidget(self.cancel_button)
        row.addWidget(self.progress, 1)
        rl.addLayout(row)
        rl.addWidget(self.cost_plot)

        # Results: summary, warnings, apply / save.
        self.results_text = QPlainTextEdit()
        self.results_text.setReadOnly(True)
        self.results_text.setMinimumHeight(120)
        self.warning_label = QLabel()
        self.warning_label.setWordWrap(True)
        self.warning_label.setStyleSheet("color: #b00000; font-weight: bold")
        self.apply_button = QPushButton("Apply")
        self.apply_button.clicked.connect(self.apply)
        self.save_button = QPushButton("Save…")
        self.save_button.clicked.connect(self._ask_save)
        close = QPushButton("Close")
        close.clicked.connect(self.close)
        results = QGroupBox("Results")
        rsl = QVBoxLayout(results)
        rsl.addWidget(self.warning_label)
        rsl.addWidget(self.results_text)
        row = QHBoxLayout()
        row.addStretch(1)
        for w in (self.apply_button, self.save_button, close):
            row.addWidget(w)
        rsl.addLayout(row)

        layout = QVBoxLayout(self)
        layout.addWidget(self.tabs)
        layout.addWidget(samples)
        layout.addWidget(run)
        layout.addWidget(results)
        self.resize(760, 860)

    def _de_tab(self) -> QWidget:
        tab = QWidget()
        form = QFormLayout(tab)
        self.de_fields = ParamsFields(form, DEParams)
        form.addRow(
            QLabel(
                "Samples: wave one marker (frames where each camera sees exactly one blob), "
                "or collect a take folder that has a labels.json."
            )
        )
        return tab

    def _chessboard_tab(self) -> QWidget:
        tab = QWidget()
        form = QFormLayout(tab)
        self.board_camera = QComboBox()
        self.board_camera.addItems(self.store.camera_ids)
        form.addRow("Camera", self.board_camera)
        # The camera id is the chosen camera's.
        self.board_fields = ParamsFields(form, ChessboardParams, skip=("camera_id",))
        self.board_files = QPushButton("Add board images…")
        self.board_files.clicked.connect(self._ask_board_images)
        form.addRow("", self.board_files)
        form.addRow(
            QLabel(
                "Live: images of the chosen camera showing the whole board are kept "
                f"(at most one per {BOARD_INTERVAL_S:g} s). Apply replaces that camera's "
                "intrinsics."
            )
        )
        return tab

    def _wand_tab(self) -> QWidget:
        tab = QWidget()
        form = QFormLayout(tab)
        self.floor_fields = ParamsFields(form, WandFloorParams)
        wand_markers = self.floor_fields.editors["wand_mm"]
        assert isinstance(wand_markers, QLineEdit)
        wand_markers.editingFinished.connect(self.refresh)
        self.wand_fields = ParamsFields(form, WandParams)
        self.lframe_take_button = QPushButton("L-frame from take folder…")
        self.lframe_take_button.clicked.connect(self._ask_lframe_take)
        self.lframe_live_button = QPushButton("L-frame from live view")
        self.lframe_live_button.clicked.connect(self.grab_lframe_live)
        self.lframe_label = QLabel("floor: none (world = camera 0)")
        row = QHBoxLayout()
        row.addWidget(self.lframe_take_button)
        row.addWidget(self.lframe_live_button)
        form.addRow(row)
        form.addRow(self.lframe_label)
        return tab

    # ----------------------------------------------------------------- method
    @property
    def method(self) -> str:
        """``"differential-evolution"``, ``"chessboard"`` or ``"wand"`` (the current tab)."""
        return ("differential-evolution", "chessboard", "wand")[self.tabs.currentIndex()]

    def set_method(self, method: str) -> None:
        self.tabs.setCurrentIndex(("differential-evolution", "chessboard", "wand").index(method))

    def _spacing(self) -> np.ndarray:
        """``(K,)`` mm: the wand's marker positions (InputError when not valid)."""
        return np.array(self.floor_fields.params().wand_mm)

    def _inner(self) -> tuple[int, int]:
        """The board's inner corners (InputError when not valid)."""
        return self.board_fields.params().inner

    # --------------------------------------------------------------- samples
    def _toggle_collecting(self, on: bool) -> None:
        if on:
            self.begin_collecting()
        else:
            self.stop_collecting()

    def begin_collecting(self) -> None:
        """Poll the live cameras (every POLL_MS) and keep each new frame's POIs."""
        ids = list(getattr(self.core, "camera_ids", []) or [])
        if ids != self.store.camera_ids:
            self.store = self._new_store()
            self._rebuild_coverage()
        self._seen_index = {}
        self.status = "collecting"
        self.collect_button.blockSignals(True)
        self.collect_button.setChecked(True)
        self.collect_button.blockSignals(False)
        self.collect_button.setText("Stop collecting")
        self.timer.start(POLL_MS)

    def stop_collecting(self) -> None:
        self.timer.stop()
        self.collect_button.blockSignals(True)
        self.collect_button.setChecked(False)
        self.collect_button.blockSignals(False)
        self.collect_button.setText("Begin collecting")
        if self.status == "collecting":
            self.status = "idle"
        self.refresh()

    def poll(self) -> int:
        """Take the cameras' latest frames not seen yet; returns how many were new."""
        import time

        new = 0
        board_cam = self.board_camera.currentIndex() if self.method == "chessboard" else -1
        try:
            inner = self._inner() if board_cam >= 0 else None
        except InputError:
            inner = None  # the field says what is wrong when Calibrate is pressed
        for c, cid in enumerate(self.store.camera_ids):
            snap = self.core.latest_camera(cid)
            if snap is None or self._seen_index.get(cid) == snap.index:
                continue
            self._seen_index[cid] = snap.index
            self.store.add(snap.index, c, snap.pois.xy)
            new += 1
            due = c == board_cam and time.monotonic() - self._last_board >= BOARD_INTERVAL_S
            if due and inner is not None and find_corners(snap.image, inner) is not None:
                self.store.boards.setdefault(c, []).append(np.array(snap.image))
                self._last_board = time.monotonic()
        self._poll_count += 1
        if new and self._poll_count % 5 == 0:  # redraw ~10 times a second at most
            self.refresh()
        return new

    def clear_samples(self) -> None:
        self.store.clear()
        self._seen_index = {}
        self.refresh()

    def grab_lframe_live(self) -> None:
        """The L-frame's blobs from each camera's latest frame (it lies still on the floor)."""
        n = self._lframe_markers()
        views: list[np.ndarray | None] = []
        for cid in self.store.camera_ids:
            snap = self.core.latest_camera(cid)
            ok = snap is not None and len(snap.pois) == n
            views.append(np.array(snap.pois.xy) if ok else None)
        self._set_lframe(views, "live view")

    def _lframe_markers(self) -> int:
        """Markers of the L-frame layout (InputError when not valid)."""
        return len(self.floor_fields.params().lframe_mm)

    def _set_lframe(self, views: list[np.ndarray | None], source: str) -> None:
        self.store.lframe = views
        seen = self.store.lframe_seen
        self.lframe_label.setText(
            f"floor: L-frame from {source}, seen by {seen} of {len(views)} cameras"
            + ("" if seen >= MIN_LFRAME_VIEWS else " (show it, alone, to at least two cameras)")
        )

    def wand_counts(self) -> tuple[int, list[int]]:
        """Frames with the wand in ≥ 2 cameras, and wand frames per camera."""
        return self.store.wand_counts(self._spacing())

    def sample_count(self) -> int:
        """Samples the current method would use (wand frames, correspondences, boards)."""
        if self.method == "wand":
            return self.wand_counts()[0]
        if self.method == "differential-evolution":
            return int(self.store.de_points().shape[1])
        return len(self.store.boards.get(self.board_camera.currentIndex(), []))

    def _points_per_camera(self) -> list[np.ndarray]:
        C = len(self.store.camera_ids)
        if self.method == "wand":
            try:
                pts = self.store.wand_points(self._spacing())
            except InputError:
                return [np.zeros((0, 2))] * C
            return [pts[c].reshape(-1, 2) for c in range(C)]
        if self.method == "differential-evolution":
            pts = self.store.de_points()
            return [pts[c] for c in range(C)]
        try:
            inner = self._inner()
        except InputError:
            return [np.zeros((0, 2))] * C
        return [self.store.board_corners(c, inner) for c in range(C)]

    def _rebuild_coverage(self) -> None:
        while self.coverage_grid.count():
            item = self.coverage_grid.takeAt(0)
            if item.widget() is not None:
                item.widget().deleteLater()
        self.coverage_labels = []
        for c, cid in enumerate(self.store.camera_ids):
            box = QVBoxLayout()
            pic = QLabel()
            pic.setFixedSize(*COVERAGE_SIZE)
            cap = QLabel(cid)
            box.addWidget(pic)
            box.addWidget(cap)
            holder = QWidget()
            holder.setLayout(box)
            self.coverage_grid.addWidget(holder, c // 4, c % 4)
            self.coverage_labels.append(pic)
        if hasattr(self, "board_camera"):
            self.board_camera.clear()
            self.board_camera.addItems(self.store.camera_ids)

    def refresh(self) -> None:
        """Redraw the sample count and the coverage pictures."""
        try:
            count = self.sample_count()
        except InputError as exc:
            self.count_label.setText(str(exc))
            return
        what = {
            "wand": "frames with the wand in ≥ 2 cameras",
            "differential-evolution": "correspondences",
            "chessboard": "board images",
        }[self.method]
        text = f"{count} {what} ({len(self.store.frames)} frames collected)"
        if self.method == "wand":
            per = self.wand_counts()[1]
            text += "; per camera: " + ", ".join(
                f"{cid} {n}" for cid, n in zip(self.store.camera_ids, per, strict=True)
            )
        self.count_label.setText(text)
        for pic, pts, (w, h) in zip(
            self.coverage_labels, self._points_per_camera(), self.store.sizes, strict=True
        ):
            pic.setPixmap(_coverage_pixmap(pts, w, h))

    # ------------------------------------------------------------ take folders
    def _ask_take(self) -> None:
        path = QFileDialog.getExistingDirectory(self, "Take folder to collect samples from")
        if path:
            self.collect_from_take(path)

    def _ask_lframe_take(self) -> None:
        path = QFileDialog.getExistingDirectory(self, "L-frame take folder")
        if path:
            self.collect_from_take(path, lframe=True)

    def _ask_board_images(self) -> None:
        paths, _ = QFileDialog.getOpenFileNames(
            self, "Chessboard images", "", "Images (*.png *.jpg *.jpeg *.bmp *.tif *.tiff)"
        )
        if paths:
            self.add_board_images(paths)

    def add_board_images(self, paths: list[str | PathLike[str]]) -> int:
        """Board photos for the chessboard tab's camera; returns how many were read."""
        import cv2

        c = self.board_camera.currentIndex()
        n = 0
        for p in paths:
            image = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)
            if image is None:
                self._show_error(f"{p}: not an image OpenCV can read")
                continue
            self.store.boards.setdefault(c, []).append(image)
            n += 1
        self.refresh()
        return n

    def collect_from_take(self, path: str | PathLike[str], *, lframe: bool = False) -> None:
        """Detect a take folder's POIs (threshold-cc) in a worker and add them as
        samples (or, with ``lframe``, as the floor's L-frame). Its cameras must be
        the studio's (or, with no cameras in the studio, become the sample cameras)."""
        try:
            take = read_take(path)
        except InputError as exc:
            self._show_error(str(exc))
            return
        ids = [c.id for c in take.cameras]
        if not self.store.camera_ids or (not self.store.frames and not lframe):
            self.store = SampleStore(ids, [(c.width, c.height) for c in take.cameras])
            self._rebuild_coverage()
        elif ids != self.store.camera_ids:
            self._show_error(
                f"{path}: the take's cameras ({', '.join(ids)}) are not the samples' "
                f"({', '.join(self.store.camera_ids)}): clear the samples first"
            )
            return
        labels_path = Path(take.path) / "labels.json"
        with_labels = self.method == "differential-evolution" and labels_path.is_file()
        try:
            n_markers = self._lframe_markers()
        except InputError as exc:
            self._show_error(str(exc))
            return

        def work(progress: Progress) -> Any:
            pois = detect_take(take, progress=lambda d, t: progress(d / t, float("nan")))
            extra = None
            if with_labels:
                extra, _ = follow_labels(take, pois, read_labels(labels_path), labels_path)
            return pois, extra

        def done(out: Any) -> None:
            pois, extra = out
            if lframe:
                self._set_lframe(lframe_views(pois, n_markers), Path(path).name)
            else:
                self.store.add_take(str(Path(path).resolve()), pois)
                if extra is not None:
                    self.store.add_correspondences(extra)
            self.refresh()

        self._run("detecting", work, done)

    # -------------------------------------------------------------- calibrate
    def _calibration_job(self) -> Callable[[Progress], Any]:
        """The current tab's work, ``work(progress) -> (result, calibration, misfit)``;
        InputError (shown, nothing run) for a field or samples it cannot use."""
        method = self.method
        if method == "wand":
            samples = self.store.wand_samples(self._spacing())
            views = self.store.floor_views()
            floor = self.floor_fields.params()
            wand = self.wand_fields.overrides()

            def wand_floor(progress: Progress) -> Any:
                done = calibrate_wand_floor(
                    samples, views, floor=floor, params=wand, progress=progress
                )
                return done.result, done.calibration, done.lframe_misfit_mm

            return wand_floor
        if method == "differential-evolution":
            obs = self.store.correspondence_set()
            calibrator = CALIBRATORS.create("differential-evolution", self.de_fields.params())
            return lambda progress: _plain(calibrator.calibrate(obs, progress))
        c = self.board_camera.currentIndex()
        images = list(self.store.boards.get(c, []))
        camera_id = self.store.camera_ids[c] if self.store.camera_ids else "cam0"
        calibrator = CALIBRATORS.create("chessboard", self.board_fields.params(camera_id=camera_id))
        return lambda progress: _plain(calibrator.calibrate(images, progress))

    def start_calibration(self) -> None:
        """Calibrate with the current tab's method and samples, in a worker."""
        if self._job is not None:
            return
        try:
            job = self._calibration_job()
        except InputError as exc:
            self._show_error(str(exc))
            return
        self.costs = []
        self.cost_curve.setData([], [])
        self.result = None
        self.calibration = None
        self.results_text.setPlainText("calibrating…")
        self.warning_label.clear()
        self._run("calibrating", job, self._show_result)

    def _run(self, status: str, fn, on_success: Callable[[Any], None]) -> None:
        if self._job is not None:
            return
        self.status = status
        self.progress.setValue(0)
        job = Worker(fn, self, cancelled_by=(CalibrationCancelled, DetectionCancelled))
        job.progressed.connect(self._on_progress)
        job.succeeded.connect(lambda out: self._finish(job, "done", on_success, out))
        job.failed.connect(lambda msg: self._finish(job, "failed", self._show_error, msg))
        job.cancelled.connect(lambda: self._finish(job, "cancelled", None, None))
        self._job = job
        self._set_busy(True)
        job.start()

    def _finish(self, job: Worker, status: str, then, value) -> None:
        job.wait()
        if self._job is job:
            self._job = None
        self._set_busy(False)
        was = self.status
        self.status = status
        if status == "cancelled":
            what = "calibration" if was == "calibrating" else "detection"
            self.results_text.setPlainText(f"{what} cancelled")
        if then is not None:
            then(value)
        job.deleteLater()
        self.jobFinished.emit(status)

    def _on_progress(self, fraction: float, cost: float) -> None:
        self.progress.setValue(round(1000 * fraction))
        if np.isfinite(cost):
            self.costs.append(cost)
            self.cost_curve.setData(np.arange(len(self.costs)), np.array(self.costs))

    def _set_busy(self, busy: bool) -> None:
        self.cancel_button.setEnabled(busy)
        for w in (
            self.calibrate_button,
            self.take_button,
            self.lframe_take_button,
            self.apply_button,
            self.save_button,
            self.tabs,
        ):
            w.setEnabled(not busy)

    def cancel(self) -> None:
        """Stop the running worker (it ends at its next progress report)."""
        if self._job is not None:
            self._job.cancel()

    def is_busy(self) -> bool:
        return self._job is not None

    def _show_result(self, out: tuple[CalibrationResult, Calibration, float]) -> None:
        result, calibration, misfit = out
        self.result, self.calibration = result, calibration
        text = result.quality.summary()
        if np.isfinite(misfit):
            text += f"\nfloor: L-frame misfit {misfit:.2f} mm (origin at its corner, Z up)"
        elif self.method == "wand":
            text += "\nfloor: none (world = camera 0; give an L-frame for Z up)"
        self.results_text.setPlainText(text)
        if result.quality.focal_determined is False:
            self.warning_label.setText(
                "Focal length not determined: these samples do not fix it, so distances "
                "from this calibration cannot be trusted. Give the focal (chessboard, or "
                "tight focal bounds), add cameras, or use the wand."
            )
        else:
            self.warning_label.clear()

    def _show_error(self, message: str) -> None:
        self.results_text.setPlainText(message)

    # ---------------------------------------------------------- apply / save
    def _merged(self) -> Calibration | None:
        """What Apply gives the core: a chessboard result replaces one camera's
        intrinsics in the core's calibration; the others replace it all."""
        if self.calibration is None:
            return None
        if self.result is None or self.result.quality.method != "chessboard":
            return self.calibration
        current = getattr(self.core, "calibration", None)
        board = self.calibration.cameras[0]
        if current is None or board.id not in current:
            return None
        cams = []
        for cam in current.cameras:
            if cam.id == board.id:
                if (cam.width, cam.height) != (board.width, board.height):
                    raise InputError(
                        f"the board images are {board.width}x{board.height} px, "
                        f"{cam.id} is {cam.width}x{cam.height}"
                    )
                cam = CameraModel(cam.id, cam.width, cam.height, board.K, board.dist, cam.R, cam.t)
            cams.append(cam)
        return Calibration(tuple(cams), current.units, method=current.method)

    def apply(self) -> bool:
        """Give the calibration to the core (``core.set_calibration``)."""
        try:
            calibration = self._merged()
            if calibration is None:
                self._show_error("nothing to apply: calibrate first")
                return False
            self.core.set_calibration(calibration)
        except InputError as exc:
            self._show_error(f"not applied: {exc}")
            return False
        self.calibrationApplied.emit(calibration)
        self.results_text.appendPlainText("applied to the studio")
        return True

    def _ask_save(self) -> None:
        path, _ = QFileDialog.getSaveFileName(
            self, "Save calibration", "calibration.json", "Calibration (*.json)"
        )
        if path:
            self.save(path)

    def save(self, path: str | PathLike[str]) -> bool:
        """Write the calibration (spec §2) to ``path``."""
        if self.calibration is None:
            self._show_error("nothing to save: calibrate first")
            return False
        try:
            write_calibration(self.calibration, path)
        except (InputError, OSError) as exc:
            self._show_error(f"not saved: {exc}")
            return False
        self.results_text.appendPlainText(f"saved to {path}")
        return True

    # ------------------------------------------------------------------ close
    def done(self, code: int) -> None:  # close / reject / accept all end here
        self.shutdown()
        super().done(code)

    def closeEvent(self, event) -> None:
        self.shutdown()
        super().closeEvent(event)

    def shutdown(self) -> None:
        """Stop polling and any worker (waits for it)."""
        self.timer.stop()
        job = self._job
        if job is not None:
            job.cancel()
            job.wait()

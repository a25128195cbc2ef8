"""File → Cameras…: find the cameras plugged in, open several, see their settings live.

When the studio is the hub of camera nodes (``--hub``), the table lists the
nodes: connected or not, messages and bytes per second, frames dropped (by the
node / by the hub) and the clock offset's error.

The list comes from :func:`~openmocap_studio.cameras.discovery.discover_cameras`
(V4L2 / OpenCV devices and PS3 Eyes, with names). The checked ones are opened
with the size, rate, exposure and gain asked for and become the studio's source
(``MocapCore.use_cameras``; started at once when a calibration is given).
The table then shows what each driver really gave, refreshed twice a second,
and exposure / gain edits go to the cameras live (on their own threads).
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from PySide6.QtCore import Qt, QTimer
from PySide6.QtWidgets import (
    QComboBox,
    QDialog,
    QDoubleSpinBox,
    QFileDialog,
    QFormLayout,
    QHBoxLayout,
    QHeaderView,
    QLabel,
    QLineEdit,
    QListWidget,
    QListWidgetItem,
    QPushButton,
    QSpinBox,
    QTableWidget,
    QTableWidgetItem,
    QVBoxLayout,
    QWidget,
)

from openmocap_studio.cameras.discovery import CameraInfo, discover_cameras
from openmocap_studio.errors import InputError
from openmocap_studio.gui.common import default_core

if TYPE_CHECKING:
    from openmocap_studio.runtime.core_api import StudioCore

SETTINGS_COLUMNS = ("Camera", "Source", "Size", "fps", "Exposure", "Gain", "Status")
REFRESH_MS = 500
RESOLUTIONS = ("640x480", "320x240", "1280x720")


class CamerasDialog(QDialog):
    """The dialog (see the module docstring). ``discover`` is the function that lists
    the cameras (tests pass their own)."""

    def __init__(
        self,
        parent: QWidget | None = None,
        core: StudioCore | None = None,
        discover: Callable[[], Sequence[CameraInfo]] = discover_cameras,
    ) -> None:
        super().__init__(parent)
        self.setWindowTitle("Cameras")
        self._core = core if core is not None else default_core()
        self._discover = discover
        self._found: list[CameraInfo] = []
        self.opened: list[Any] = []
        self.last_error: str | None = None

        self.list = QListWidget()
        self.refresh_button = QPushButton("&Refresh")
        self.refresh_button.clicked.connect(self.refresh)
        self.resolution = QComboBox()
        self.resolution.addItems(list(RESOLUTIONS))
        self.fps = QDoubleSpinBox()
        self.fps.setRange(1.0, 300.0)
        self.fps.setValue(60.0)
        self.fps.setSuffix(" Hz")
        self.exposure = QSpinBox()
        self.exposure.setRange(-1, 10000)
        self.exposure.setValue(-1)
        self.exposure.setSpecialValueText("driver default")
        self.gain = QSpinBox()
        self.gain.setRange(-1, 255)
        self.gain.setValue(-1)
        self.gain.setSpecialValueText("driver default")
        self.calibration = QLineEdit()
        self.calibration.setPlaceholderText("optional: start at once with this calibration")
        browse = QPushButton("…")
        browse.clicked.connect(self._browse_calibration)
        cal_row = QHBoxLayout()
        cal_row.addWidget(self.calibration, 1)
        cal_row.addWidget(browse)
        self.open_button = QPushButton("&Open checked cameras")
        self.open_button.clicked.connect(self.open_checked)
        self.table = QTableWidget(0, len(SETTINGS_COLUMNS))
        self.table.setHorizontalHeaderLabels(list(SETTINGS_COLUMNS))
        self.table.verticalHeader().setVisible(False)
        self.table.horizontalHeader().setSectionResizeMode(QHeaderView.ResizeMode.Stretch)
        self.table.itemChanged.connect(self._edited)
        self.message = QLabel()
        self.message.setWordWrap(True)

        form = QFormLayout()
        form.addRow("Resolution", self.resolution)
        form.addRow("Frame rate", self.fps)
        form.addRow("Exposure", self.exposure)
        form.addRow("Gain", self.gain)
        form.addRow("Calibration", cal_row)
        top = QHBoxLayout()
        top.addWidget(QLabel("Found:"))
        top.addStretch(1)
        top.addWidget(self.refresh_button)
        layout = QVBoxLayout(self)
        layout.addLayout(top)
        layout.addWidget(self.list, 1)
        layout.addLayout(form)
        layout.addWidget(self.open_button)
        layout.addWidget(QLabel("Open cameras (exposure and gain can be edited live):"))
        layout.addWidget(self.table, 1)
        layout.addWidget(self.message)
        self._timer = QTimer(self)
        self._timer.setInterval(REFRESH_MS)
        self._timer.timeout.connect(self.refresh_settings)
        self.refresh()
        if getattr(self._core, "is_hub", False):
            # The studio is the hub of camera nodes: they are its open cameras.
            self.opened = list(self._core.camera_ids)
            self.refresh_settings()
            self._timer.start()

    # -------------------------------------------------------------- discovery
    def refresh(self) -> None:
        self._found = list(self._discover())
        self.list.clear()
        for info in self._found:
            item = QListWidgetItem(f"{info.label}  [{info.kind}]")
            item.setFlags(item.flags() | Qt.ItemFlag.ItemIsUserCheckable)
            item.setCheckState(Qt.CheckState.Unchecked)
            self.list.addItem(item)
        if not self._found:
            self.message.setText("No camera found (plugged in? permissions? see docs/cameras.md)")

    def check(self, row: int, checked: bool = True) -> None:
        state = Qt.CheckState.Checked if checked else Qt.CheckState.Unchecked
        self.list.item(row).setCheckState(state)

    def checked(self) -> list[CameraInfo]:
        return [
            info
            for row, info in enumerate(self._found)
            if self.list.item(row).checkState() == Qt.CheckState.Checked
        ]

    def _browse_calibration(self) -> None:
        path, _ = QFileDialog.getOpenFileName(self, "Calibration", "", "JSON (*.json)")
        if path:
            self.calibration.setText(path)

    # ---------------------------------------------------------------- opening
    def _settings_for(self, info: CameraInfo) -> dict[str, Any]:
        w, h = (int(v) for v in self.resolution.currentText().split("x"))
        settings: dict[str, Any] = {"fps": self.fps.value()}
        if info.kind == "ps3eye":
            settings["width"] = 320 if w <= 320 else 640
            if self.exposure.value() >= 0:
                settings["exposure"] = min(255, self.exposure.value())
            if self.gain.value() >= 0:
                settings["gain"] = min(63, self.gain.value())
        else:
            settings.update(width=w, height=h)
            if self.exposure.value() >= 0:
                settings["exposure"] = float(self.exposure.value())
            if self.gain.value() >= 0:
                settings["gain"] = float(self.gain.value())
        return settings

    def open_checked(self) -> bool:
        """Open the checked cameras as the studio's source; False (and a message)
        when nothing is checked or a camera cannot be opened."""
        chosen = self.checked()
        if not chosen:
            self._fail("check the cameras to open first")
            return False
        try:
            calibration = None
            if self.calibration.text().strip():
                from openmocap_studio.io.calibration_file import read_calibration

                calibration = read_calibration(Path(self.calibration.text().strip()))
            # Opened where the capture runs (the engine's process): a driver's
            # handle cannot move between processes.
            specs = [(info, self._settings_for(info)) for info in chosen]
            self._core.open_cameras(specs, calibration, sync="timestamp")
            if calibration is not None:
                self._core.start()
        except (InputError, RuntimeError) as exc:
            self._fail(str(exc))
            return False
        self.opened = list(self._core.camera_ids)
        self.message.setText(f"{len(self.opened)} camera(s) open")
        self.refresh_settings()
        self._timer.start()
        return True

    def _fail(self, message: str) -> None:
        self.last_error = message
        self.message.setText(message)

    # ------------------------------------------------------------ live table
    def refresh_settings(self) -> None:
        self.table.blockSignals(True)
        try:
            self.table.setRowCount(len(self.opened))
            for row, camera_id in enumerate(self.opened):
                cells = {key: "–" for key in SETTINGS_COLUMNS}
                with contextlib.suppress(InputError, RuntimeError):  # a camera just gone
                    cells.update(self._core.camera_settings(camera_id))
                cells["Camera"] = camera_id
                snap = None
                with contextlib.suppress(Exception):
                    snap = self._core.latest_camera(camera_id)
                cells["Status"] = snap.status if snap is not None else "open"
                if cells.get("Link"):
                    cells["Status"] = f"{cells['Status']} — {cells['Link']}"
                for col, key in enumerate(SETTINGS_COLUMNS):
                    item = self.table.item(row, col)
                    if item is None:
                        item = QTableWidgetItem()
                        editable = key in ("Exposure", "Gain")
                        flags = item.flags()
                        if not editable:
                            flags &= ~Qt.ItemFlag.ItemIsEditable
                        item.setFlags(flags)
                        self.table.setItem(row, col, item)
                    if item.text() != cells[key] and not self.table.isPersistentEditorOpen(item):
                        item.setText(cells[key])
        finally:
            self.table.blockSignals(False)

    def _edited(self, item: QTableWidgetItem) -> None:
        key = SETTINGS_COLUMNS[item.column()]
        if key not in ("Exposure", "Gain") or item.row() >= len(self.opened):
            return
        camera_id = self.opened[item.row()]
        try:
            value = float(item.text())
        except ValueError:
            self._fail(f"{key}: {item.text()!r} is not a number")
            return
        self.set_control(camera_id, key.lower(), value)

    def set_control(self, camera_id: str, name: str, value: float) -> float | None:
        """Set a control of an open camera (on its thread); the value read back."""
        if camera_id not in self.opened:
            self._fail(f"{camera_id}: no {name} control")
            return None
        try:
            got = self._core.set_camera_control(camera_id, name, value)
        except Exception as exc:  # a driver's refusal is shown, not raised into Qt
            self._fail(f"{camera_id}: {name}: {exc}")
            return None
        self.message.setText(
            f"{camera_id}: {name} = {float(got):g}"
            if isinstance(got, int | float)
            else f"{camera_id}: {name} = {got}"
        )
        self.refresh_settings()
        return got

    def done(self, result: int) -> None:
        self._timer.stop()
        super().done(result)

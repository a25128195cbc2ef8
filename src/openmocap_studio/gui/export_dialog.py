"""File → Export take…: a recorded TRC / C3D / CSV to TRC, C3D, CSV or BVH, in a worker.

A BVH export solves the markers into a skeleton
(:mod:`openmocap_studio.pipeline.skeleton_solve`): a chosen BVH file, or the studio's
skeleton (the core's names and bones, rest pose from the first complete frame).

Signals:
    exportFinished(str): the one-line summary (frames, and for BVH the FK RMS in mm).
    exportFailed(str): the error message.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from PySide6.QtCore import Signal
from PySide6.QtWidgets import (
    QComboBox,
    QDialog,
    QDialogButtonBox,
    QFileDialog,
    QFormLayout,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QProgressBar,
    QPushButton,
    QRadioButton,
    QVBoxLayout,
    QWidget,
)

from openmocap_studio.gui.worker import Worker, raising_progress
from openmocap_studio.pipeline.export import ExportResult, export_take

if TYPE_CHECKING:
    from openmocap_studio.runtime.core_api import StudioCore

#: Output types offered, in the combo's order.
FORMATS = ("trc", "c3d", "csv", "bvh")


class ExportDialog(QDialog):
    """Pick a trajectory file (or the current recording's), a format and, for BVH, a
    skeleton; Export runs in a worker with a progress bar."""

    exportFinished = Signal(str)
    exportFailed = Signal(str)

    def __init__(self, parent: QWidget | None = None, core: StudioCore | None = None) -> None:
        super().__init__(parent)
        self.setWindowTitle("Export take")
        self._core = core
        self._job: Worker | None = None
        self.result: ExportResult | None = None

        self.source_edit = QLineEdit()
        self.source_edit.setPlaceholderText("recorded .trc, .c3d or .csv")
        browse_source = QPushButton("Browse…")
        browse_source.clicked.connect(self._browse_source)
        self.recording_button = QPushButton("Current recording")
        self.recording_button.setToolTip("The file the studio is recording (or last recorded)")
        self.recording_button.clicked.connect(self.use_current_recording)
        source_row = QHBoxLayout()
        source_row.addWidget(self.source_edit, 1)
        source_row.addWidget(browse_source)
        source_row.addWidget(self.recording_button)

        self.format_combo = QComboBox()
        self.format_combo.addItems([f.upper() for f in FORMATS])
        self.format_combo.currentIndexChanged.connect(self._format_changed)
        self.output_edit = QLineEdit()
        browse_output = QPushButton("Browse…")
        browse_output.clicked.connect(self._browse_output)
        output_row = QHBoxLayout()
        output_row.addWidget(self.output_edit, 1)
        output_row.addWidget(browse_output)

        self.studio_skeleton = QRadioButton("Studio skeleton (names and bones)")
        self.bvh_skeleton = QRadioButton("BVH file:")
        self.studio_skeleton.setChecked(True)
        self.skeleton_edit = QLineEdit()
        self.skeleton_edit.textEdited.connect(lambda _: self.bvh_skeleton.setChecked(True))
        browse_skeleton = QPushButton("Browse…")
        browse_skeleton.clicked.connect(self._browse_skeleton)
        skeleton_row = QHBoxLayout()
        skeleton_row.addWidget(self.studio_skeleton)
        skeleton_row.addWidget(self.bvh_skeleton)
        skeleton_row.addWidget(self.skeleton_edit, 1)
        skeleton_row.addWidget(browse_skeleton)
        self.skeleton_box = QWidget()
        self.skeleton_box.setLayout(skeleton_row)
        skeleton_row.setContentsMargins(0, 0, 0, 0)

        form = QFormLayout()
        form.addRow("Take file", source_row)
        form.addRow("Format", self.format_combo)
        form.addRow("Export to", output_row)
        form.addRow("Skeleton", self.skeleton_box)
        self.progress = QProgressBar()
        self.progress.setRange(0, 1000)
        self.status_label = QLabel("")
        self.status_label.setWordWrap(True)
        self.buttons = QDialogButtonBox()
        self.export_button = self.buttons.addButton("Export", QDialogButtonBox.ButtonRole.ApplyRole)
        self.cancel_button = self.buttons.addButton(QDialogButtonBox.StandardButton.Cancel)
        self.close_button = self.buttons.addButton(QDialogButtonBox.StandardButton.Close)
        self.export_button.clicked.connect(self.start_export)
        self.cancel_button.clicked.connect(self.cancel_export)
        self.close_button.clicked.connect(self.close)
        self.cancel_button.setEnabled(False)
        layout = QVBoxLayout(self)
        layout.addLayout(form)
        layout.addWidget(self.progress)
        layout.addWidget(self.status_label)
        layout.addWidget(self.buttons)
        self._format_changed()
        if core is not None and getattr(core, "recording_path", None):
            self.use_current_recording()

    # ------------------------------------------------------------------ inputs
    def set_source(self, path: str | Path) -> None:
        self.source_edit.setText(str(path))
        if not self.output_edit.text():
            self.set_format(self.format())

    def set_format(self, name: str) -> None:
        """``"trc"``, ``"c3d"``, ``"csv"`` or ``"bvh"``; the output's extension follows."""
        self.format_combo.setCurrentIndex(FORMATS.index(name.lower()))
        self._format_changed()

    def format(self) -> str:
        return FORMATS[self.format_combo.currentIndex()]

    def set_output(self, path: str | Path) -> None:
        self.output_edit.setText(str(path))

    def set_skeleton(self, path: str | Path | None) -> None:
        """A BVH skeleton file, or None for the studio's names and bones."""
        self.skeleton_edit.setText("" if path is None else str(path))
        (self.studio_skeleton if path is None else self.bvh_skeleton).setChecked(True)

    def use_current_recording(self) -> bool:
        path = getattr(self._core, "recording_path", None) if self._core is not None else None
        if not path:
            self.status_label.setText("The studio is not recording (and has not recorded).")
            return False
        self.set_source(path)
        return True

    def _format_changed(self) -> None:
        fmt = self.format()
        self.skeleton_box.setEnabled(fmt == "bvh")
        source = self.source_edit.text().strip()
        current = self.output_edit.text().strip()
        if current:
            self.output_edit.setText(str(Path(current).with_suffix(f".{fmt}")))
        elif source:
            stem = Path(source)
            self.output_edit.setText(str(stem.with_name(f"{stem.stem}_export.{fmt}")))

    def _browse_source(self) -> None:
        path, _ = QFileDialog.getOpenFileName(
            self, "Take file", "", "Trajectories (*.trc *.c3d *.csv)"
        )
        if path:
            self.set_source(path)

    def _browse_output(self) -> None:
        fmt = self.format()
        path, _ = QFileDialog.getSaveFileName(
            self, "Export to", self.output_edit.text(), f"{fmt.upper()} (*.{fmt})"
        )
        if path:
            self.set_output(path)

    def _browse_skeleton(self) -> None:
        path, _ = QFileDialog.getOpenFileName(self, "BVH skeleton", "", "BVH (*.bvh)")
        if path:
            self.set_skeleton(path)

    # ------------------------------------------------------------------ export
    def is_running(self) -> bool:
        return self._job is not None and self._job.isRunning()

    def start_export(self) -> bool:
        """Start the worker; False (with the reason shown) when the inputs are not ready."""
        if self.is_running():
            return False
        source, output = self.source_edit.text().strip(), self.output_edit.text().strip()
        if not source or not output:
            self.status_label.setText("Choose a take file and where to export it.")
            return False
        kwargs: dict[str, Any] = {"source": source, "output": output}
        if self.format() == "bvh":
            if self.bvh_skeleton.isChecked():
                if not self.skeleton_edit.text().strip():
                    self.status_label.setText("Choose a BVH skeleton file.")
                    return False
                kwargs["skeleton"] = self.skeleton_edit.text().strip()
            else:
                bones = list(getattr(self._core, "bones", []) or [])
                if not bones:
                    self.status_label.setText(
                        "The studio has no bones: load a skeleton, or choose a BVH file."
                    )
                    return False
                kwargs["bones"] = bones
        self.result = None
        self.progress.setValue(0)
        self.status_label.setText("Exporting…")
        self._job = Worker(
            lambda progress: export_take(**kwargs, progress=raising_progress(progress)), self
        )
        self._job.progressed.connect(lambda f, _cost: self.progress.setValue(round(f * 1000)))
        self._job.succeeded.connect(self._succeeded)
        self._job.failed.connect(self._failed)
        self._job.cancelled.connect(lambda: self._failed("cancelled"))
        self._job.finished.connect(lambda: self._set_running(False))
        self._set_running(True)
        self._job.start()
        return True

    def cancel_export(self) -> None:
        if self._job is not None:
            self._job.cancel()

    def _set_running(self, running: bool) -> None:
        self.export_button.setEnabled(not running)
        self.cancel_button.setEnabled(running)

    def _succeeded(self, result: ExportResult) -> None:
        self.result = result
        self.progress.setValue(1000)
        text = result.summary()
        self.status_label.setText(f"Exported {text}")
        self.exportFinished.emit(text)

    def _failed(self, message: str) -> None:
        self.status_label.setText(f"Export failed: {message}")
        self.exportFailed.emit(message)

    def done(self, r: int) -> None:  # closing the dialog stops the worker
        if self._job is not None:
            self._job.cancel()
            self._job.wait()
        super().done(r)


def open_export_dialog(window: QWidget, core: StudioCore | None = None) -> ExportDialog:
    """File → Export take…: show the window's one (non-modal) export dialog."""
    dialog = window.findChild(ExportDialog)
    if dialog is None:
        dialog = ExportDialog(window, core)
    dialog.show()
    dialog.raise_()
    return dialog

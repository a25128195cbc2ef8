"""Small dialogs of the studio."""

from __future__ import annotations

from PySide6.QtWidgets import (
    QComboBox,
    QDialog,
    QDialogButtonBox,
    QDoubleSpinBox,
    QFormLayout,
    QSpinBox,
    QWidget,
)

from openmocap_studio.cameras.scenes import SCENE_NAMES

MAX_SYNTHETIC_CAMERAS = 16


class SyntheticRigDialog(QDialog):
    """Cameras, scene and frame rate of a synthetic rig (File → Synthetic rig…)."""

    def __init__(
        self,
        parent: QWidget | None = None,
        *,
        cameras: int = 4,
        scene: str = "walking",
        fps: float = 100.0,
    ) -> None:
        super().__init__(parent)
        self.setWindowTitle("Synthetic rig")
        self.cameras = QSpinBox()
        self.cameras.setRange(2, MAX_SYNTHETIC_CAMERAS)
        self.cameras.setValue(cameras)
        self.scene = QComboBox()
        self.scene.addItems(list(SCENE_NAMES))
        self.scene.setCurrentText(scene)
        self.fps = QDoubleSpinBox()
        self.fps.setRange(1.0, 1000.0)
        self.fps.setDecimals(1)
        self.fps.setSuffix(" Hz")
        self.fps.setValue(fps)
        form = QFormLayout(self)
        form.addRow("Cameras", self.cameras)
        form.addRow("Scene", self.scene)
        form.addRow("Frame rate", self.fps)
        buttons = QDialogButtonBox(
            QDialogButtonBox.StandardButton.Ok | QDialogButtonBox.StandardButton.Cancel
        )
        buttons.accepted.connect(self.accept)
        buttons.rejected.connect(self.reject)
        form.addRow(buttons)

    def values(self) -> tuple[int, str, float]:
        """``(cameras, scene name, fps)`` as chosen."""
        return self.cameras.value(), self.scene.currentText(), self.fps.value()

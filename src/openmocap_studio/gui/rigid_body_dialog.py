"""Labelling → Create rigid body…: pick named markers, name the body, make it.

The list holds the names placed in the core's latest frame set (the core makes
the body from their positions there: ``core.create_rigid_body``). What the core
refuses (fewer than 3 placed markers, a name taken, a body too like another)
comes back as an InputError, shown in a message box with its text; the dialog
stays open so the choice can be fixed.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

from PySide6.QtCore import Qt
from PySide6.QtWidgets import (
    QDialog,
    QDialogButtonBox,
    QFormLayout,
    QLabel,
    QLineEdit,
    QListWidget,
    QListWidgetItem,
    QMessageBox,
    QPushButton,
    QWidget,
)

from openmocap_studio.errors import InputError
from openmocap_studio.gui.common import default_core

if TYPE_CHECKING:
    from openmocap_studio.runtime.core_api import StudioCore


def placed_names(core: StudioCore) -> list[str]:
    """The names with a 3D position in the core's latest frame set, in its order."""
    snap = core.latest_frame_set()
    if snap is None:
        return []
    rec = snap.reconstruction
    return [n for n, ok in zip(rec.names, rec.valid, strict=True) if ok]


class RigidBodyDialog(QDialog):
    """Check the markers of a new rigid body and name it (see the module docstring).

    Attributes:
        last_error: the text of the core's last refusal ("" when none).
        error_box: the message box showing it (None until one was shown).
    """

    def __init__(self, parent: QWidget | None = None, core: StudioCore | None = None) -> None:
        super().__init__(parent)
        self._core = core if core is not None else default_core()
        self.setWindowTitle("Create rigid body")
        self.setObjectName("rigidBodyDialog")
        self.name_edit = QLineEdit()
        self.name_edit.setPlaceholderText("e.g. drone1")
        self.markers = QListWidget()
        self.markers.setObjectName("rigidBodyMarkers")
        self.reload_button = QPushButton("Latest frame set")
        self.reload_button.setToolTip("List the names placed in the latest frame set again")
        self.reload_button.clicked.connect(self.reload)
        self.hint = QLabel(
            "Check 3 or more markers that move together; the body is made from their "
            "positions in the latest frame set."
        )
        self.hint.setWordWrap(True)
        self.buttons = QDialogButtonBox(
            QDialogButtonBox.StandardButton.Ok | QDialogButtonBox.StandardButton.Cancel
        )
        self.buttons.button(QDialogButtonBox.StandardButton.Ok).setText("Create")
        self.buttons.accepted.connect(self.create)
        self.buttons.rejected.connect(self.reject)
        form = QFormLayout(self)
        form.addRow(self.hint)
        form.addRow("Name", self.name_edit)
        form.addRow("Markers", self.markers)
        form.addRow(self.reload_button)
        form.addRow(self.buttons)
        self.last_error = ""
        self.error_box: QMessageBox | None = None
        self.reload()

    def reload(self, checked: Sequence[str] = ()) -> None:
        """List the placed names of the latest frame set (``checked`` ticked;
        by default the ones ticked before that are still placed)."""
        keep = set(checked) or set(self.checked_names())
        self.markers.clear()
        for name in placed_names(self._core):
            item = QListWidgetItem(name)
            item.setFlags(item.flags() | Qt.ItemFlag.ItemIsUserCheckable)
            item.setCheckState(Qt.CheckState.Checked if name in keep else Qt.CheckState.Unchecked)
            self.markers.addItem(item)

    def names(self) -> list[str]:
        """Every name listed."""
        return [self.markers.item(i).text() for i in range(self.markers.count())]

    def checked_names(self) -> list[str]:
        """The names ticked, in the list's order."""
        items = (self.markers.item(i) for i in range(self.markers.count()))
        return [it.text() for it in items if it.checkState() == Qt.CheckState.Checked]

    def set_checked(self, names: Sequence[str]) -> None:
        """Tick exactly ``names`` (scripts and tests)."""
        wanted = set(names)
        for i in range(self.markers.count()):
            item = self.markers.item(i)
            state = Qt.CheckState.Checked if item.text() in wanted else Qt.CheckState.Unchecked
            item.setCheckState(state)

    def create(self) -> bool:
        """Ask the core for the body; close on success, show its refusal else."""
        name = self.name_edit.text().strip()
        markers = self.checked_names()
        try:
            self._core.create_rigid_body(name, markers)
        except InputError as exc:
            self._show_error(str(exc))
            return False
        self.last_error = ""
        parent = self.parent()
        status = getattr(parent, "statusBar", None)
        if callable(status):
            status().showMessage(f"rigid body {name}: {', '.join(markers)}", 5000)
        self.accept()
        return True

    def _show_error(self, message: str) -> None:
        self.last_error = message
        box = self.error_box
        if box is None:
            # Not exec(): the dialog's event loop keeps running (and tests need no timer).
            box = QMessageBox(
                QMessageBox.Icon.Warning,
                "Create rigid body",
                message,
                QMessageBox.StandardButton.Ok,
                self,
            )
            self.error_box = box
        box.setText(message)
        box.open()

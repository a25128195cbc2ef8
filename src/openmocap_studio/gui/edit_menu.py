"""The studio's Edit menu: undoable post-processing of a loaded trajectory file.

Edit → Open trajectories… loads a TRC / C3D / CSV into a :class:`TrajectoryEditor`
(shown as a table of markers: present samples, gaps, longest gap); Fill gaps…,
Rigid-body fill…, Remove spikes… and Low-pass… run the
:mod:`openmocap_studio.pipeline.postprocessing` steps, each one an entry on a
``QUndoStack`` named by its :class:`ChangeReport` summary (what it changed), so
Undo / Redo restore the trajectories before / after it. Save trajectories as…
writes the result.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from PySide6.QtCore import QObject, Signal
from PySide6.QtGui import QKeySequence, QUndoCommand, QUndoStack
from PySide6.QtWidgets import (
    QFileDialog,
    QInputDialog,
    QMenu,
    QTableWidget,
    QTableWidgetItem,
    QWidget,
)

from openmocap_studio.errors import InputError
from openmocap_studio.io.trajectory_file import read_trajectories, write_trajectories
from openmocap_studio.model.trajectory import MarkerTrajectories
from openmocap_studio.pipeline.postprocessing import (
    ChangeReport,
    fill_gaps_rigid,
    fill_gaps_spline,
    find_gaps,
    lowpass,
    remove_spikes,
)

_FILTER = "Trajectories (*.trc *.c3d *.csv)"


class _EditCommand(QUndoCommand):
    """One post-processing step: swaps the editor's trajectories between before and after."""

    def __init__(
        self,
        editor: TrajectoryEditor,
        before: MarkerTrajectories,
        after: MarkerTrajectories,
        report: ChangeReport,
    ) -> None:
        super().__init__(report.summary())
        self._editor, self._before, self._after, self.report = editor, before, after, report

    def redo(self) -> None:
        self._editor._set(self._after)

    def undo(self) -> None:
        self._editor._set(self._before)


class TrajectoryEditor(QObject):
    """A loaded trajectory file and its undo stack.

    Signals:
        changed(): the trajectories were replaced (load, a step, undo, redo).
        reported(str): a step's one-line summary of what it changed.
    """

    changed = Signal()
    reported = Signal(str)

    def __init__(self, parent: QObject | None = None) -> None:
        super().__init__(parent)
        self.undo_stack = QUndoStack(self)
        self.trajectories: MarkerTrajectories | None = None
        self.path: Path | None = None

    def _set(self, trajectories: MarkerTrajectories) -> None:
        self.trajectories = trajectories
        self.changed.emit()

    def load(self, path: str | Path) -> None:
        """Read ``path`` (InputError for a bad file); clears the undo history."""
        trajectories = read_trajectories(path)
        self.path = Path(path)
        self.undo_stack.clear()
        self._set(trajectories)

    def save(self, path: str | Path) -> None:
        if self.trajectories is None:
            raise InputError("no trajectories loaded", path)
        write_trajectories(self.trajectories, path)
        self.undo_stack.setClean()

    def apply(
        self, step: Callable[[MarkerTrajectories], tuple[MarkerTrajectories, ChangeReport]]
    ) -> ChangeReport:
        """Run ``step`` on the trajectories and push it on the undo stack (a step that
        changed nothing is reported but not pushed)."""
        if self.trajectories is None:
            raise InputError("open a trajectory file first (Edit → Open trajectories…)")
        before = self.trajectories
        after, report = step(before)
        if report.n_changed:
            self.undo_stack.push(_EditCommand(self, before, after, report))
        self.reported.emit(report.summary())
        return report

    def fill_gaps(self, max_gap: int) -> ChangeReport:
        return self.apply(lambda t: fill_gaps_spline(t, max_gap))

    def rigid_fill(self, max_gap: int | None = None) -> ChangeReport:
        return self.apply(lambda t: fill_gaps_rigid(t, max_gap))

    def remove_spikes(self) -> ChangeReport:
        return self.apply(remove_spikes)

    def lowpass(self, cutoff_hz: float) -> ChangeReport:
        return self.apply(lambda t: lowpass(t, cutoff_hz))


class TrajectoryTable(QTableWidget):
    """One row per marker: name, present samples, gaps, longest gap (frames)."""

    COLUMNS = ("Marker", "Present", "Gaps", "Longest gap")

    def __init__(self, editor: TrajectoryEditor, parent: QWidget | None = None) -> None:
        super().__init__(0, len(self.COLUMNS), parent)
        self.setHorizontalHeaderLabels(self.COLUMNS)
        self.setEditTriggers(QTableWidget.EditTrigger.NoEditTriggers)
        self._editor = editor
        editor.changed.connect(self.refresh)
        self.refresh()

    def refresh(self) -> None:
        traj = self._editor.trajectories
        if traj is None:
            self.setRowCount(0)
            return
        self.setRowCount(traj.n_markers)
        present = np.all(np.isfinite(traj.xyz), axis=2)
        for m, name in enumerate(traj.names):
            gaps = find_gaps(present[:, m])
            longest = max((b - a for a, b in gaps), default=0)
            row = (name, f"{int(present[:, m].sum())} / {traj.n_frames}", len(gaps), longest)
            for c, value in enumerate(row):
                self.setItem(m, c, QTableWidgetItem(str(value)))
        self.resizeColumnsToContents()


class EditMenu(QMenu):
    """Edit menu for a main window (``window.mdi`` when it has one shows the table)."""

    def __init__(self, window: QWidget) -> None:
        super().__init__("&Edit", window)
        self._window = window
        self.editor = TrajectoryEditor(self)
        self.table: TrajectoryTable | None = None
        self.last_report = ""
        stack = self.editor.undo_stack
        self.undo_action = stack.createUndoAction(self, "&Undo")
        self.undo_action.setShortcut(QKeySequence.StandardKey.Undo)
        self.redo_action = stack.createRedoAction(self, "&Redo")
        self.redo_action.setShortcut(QKeySequence.StandardKey.Redo)
        self.addActions([self.undo_action, self.redo_action])
        self.addSeparator()
        self.open_action = self.addAction("&Open trajectories…", self._open_dialog)
        self.save_action = self.addAction("Save trajectories &as…", self._save_dialog)
        self.addSeparator()
        self.fill_action = self.addAction("&Fill gaps…", self._fill_dialog)
        self.rigid_action = self.addAction("R&igid-body fill…", self._rigid_dialog)
        self.spikes_action = self.addAction("Remove &spikes…", self._spikes_dialog)
        self.lowpass_action = self.addAction("&Low-pass…", self._lowpass_dialog)
        self._steps = [self.save_action, self.fill_action, self.rigid_action]
        self._steps += [self.spikes_action, self.lowpass_action]
        self.editor.reported.connect(self._reported)
        self.editor.changed.connect(self._update_enabled)
        self._update_enabled()

    def _update_enabled(self) -> None:
        for action in self._steps:
            action.setEnabled(self.editor.trajectories is not None)

    def _reported(self, text: str) -> None:
        self.last_report = text
        status = getattr(self._window, "statusBar", None)
        if callable(status):
            status().showMessage(text, 10000)

    def _guard(self, call: Callable[[], Any]) -> bool:
        try:
            call()
        except InputError as exc:
            show = getattr(self._window, "show_error", None)
            if callable(show):
                show(str(exc))
            else:
                self._reported(str(exc))
            return False
        return True

    def open_file(self, path: str | Path) -> bool:
        """Load ``path`` and show it in the table (an MDI sub-window when there is one)."""
        if not self._guard(lambda: self.editor.load(path)):
            return False
        if self.table is None:
            self.table = TrajectoryTable(self.editor)
            mdi = getattr(self._window, "mdi", None)
            if mdi is not None:
                mdi.addSubWindow(self.table).show()
        self.table.setWindowTitle(f"Trajectories: {Path(path).name}")
        self.table.show()
        return True

    def _open_dialog(self) -> None:
        path, _ = QFileDialog.getOpenFileName(self._window, "Open trajectories", "", _FILTER)
        if path:
            self.open_file(path)

    def _save_dialog(self) -> None:
        start = str(self.editor.path or "")
        path, _ = QFileDialog.getSaveFileName(self._window, "Save trajectories", start, _FILTER)
        if path:
            self._guard(lambda: self.editor.save(path))

    def _fill_dialog(self) -> None:
        n, ok = QInputDialog.getInt(self._window, "Fill gaps", "Longest gap (frames):", 10, 1)
        if ok:
            self._guard(lambda: self.editor.fill_gaps(n))

    def _rigid_dialog(self) -> None:
        n, ok = QInputDialog.getInt(self._window, "Rigid-body fill", "Longest gap (frames):", 50, 1)
        if ok:
            self._guard(lambda: self.editor.rigid_fill(n))

    def _spikes_dialog(self) -> None:
        self._guard(self.editor.remove_spikes)

    def _lowpass_dialog(self) -> None:
        hz, ok = QInputDialog.getDouble(
            self._window, "Low-pass", "Cut-off (Hz):", 6.0, 0.01, 1000.0, 2
        )
        if ok:
            self._guard(lambda: self.editor.lowpass(hz))

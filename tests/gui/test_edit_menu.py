"""Edit menu: undoable post-processing of a loaded trajectory file in the studio window."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from openmocap_studio.gui.export_dialog import ExportDialog
from openmocap_studio.gui.main_window import MainWindow
from openmocap_studio.io.trc import read_trc, write_trc

pytestmark = pytest.mark.gui


@pytest.fixture
def window(qtbot, fake_core, settings):
    win = MainWindow(core=fake_core, settings=settings)
    qtbot.addWidget(win)
    yield win
    win.close()


def test_edit_steps_undo_redo(window, data_dir: Path, tmp_path: Path) -> None:
    walk = read_trc(data_dir / "opensim_gait2354_subject01_walk1.trc")
    original = walk.xyz.copy()
    walk.xyz[40:45, 3] = np.nan  # 5 frames: filled
    walk.xyz[60:90, 8] = np.nan  # 30 frames: over the limit
    walk.xyz[100, 12] += [0.0, 0.0, 40.0]  # a spike
    write_trc(walk, tmp_path / "cut.trc")
    cut = read_trc(tmp_path / "cut.trc").xyz  # as the file holds it (4 decimals)
    menu = window.edit_menu
    assert not menu.fill_action.isEnabled()
    assert menu.open_file(tmp_path / "cut.trc")
    editor = menu.editor
    assert menu.table is not None and menu.table.rowCount() == walk.n_markers
    assert menu.table.item(8, 3).text() == "30"

    report = editor.remove_spikes()
    assert report.changed[100, 12] and np.isnan(editor.trajectories.xyz[100, 12]).all()
    report = editor.fill_gaps(10)
    assert "spline fill: 6 samples" in report.summary() and menu.last_report == report.summary()
    filled = editor.trajectories.xyz
    assert np.isnan(filled[60:90, 8]).all()  # never across a gap over the limit
    assert np.abs(filled[40:45, 3] - original[40:45, 3]).max() < 5.0
    assert np.abs(filled[100, 12] - original[100, 12]).max() < 5.0
    editor.lowpass(6.0)
    assert editor.undo_stack.count() == 3
    assert menu.undo_action.text().startswith("&Undo low-pass")

    menu.undo_action.trigger()  # low-pass
    np.testing.assert_array_equal(editor.trajectories.xyz, filled)
    menu.undo_action.trigger()  # fill
    menu.undo_action.trigger()  # despike
    np.testing.assert_array_equal(editor.trajectories.xyz, cut)
    assert menu.table.item(3, 2).text() == "1"  # the table follows
    menu.redo_action.trigger()
    menu.redo_action.trigger()
    np.testing.assert_array_equal(editor.trajectories.xyz, filled)

    editor.save(tmp_path / "clean.trc")
    np.testing.assert_allclose(read_trc(tmp_path / "clean.trc").xyz, filled, atol=1e-3)
    assert editor.undo_stack.isClean()


def test_rigid_fill_and_nothing_to_do(window, data_dir: Path, tmp_path: Path) -> None:
    walk = read_trc(data_dir / "opensim_gait2354_subject01_walk1.trc")
    for m in range(walk.n_markers):  # staggered 8-frame gaps, so each has donors
        walk.xyz[10 + 3 * m : 18 + 3 * m, m] = np.nan
    write_trc(walk, tmp_path / "cut.trc")
    menu = window.edit_menu
    menu.open_file(tmp_path / "cut.trc")
    missing = int(np.isnan(menu.editor.trajectories.xyz).sum())
    report = menu.editor.rigid_fill(30)
    print(f"rigid fill in the studio: {report.summary()}")
    assert report.n_changed > 0 and menu.editor.undo_stack.count() == 1
    assert int(np.isnan(menu.editor.trajectories.xyz).sum()) == missing - 3 * report.n_changed
    # Filled markers become donors for the next pass; then nothing is left: a pass
    # that changed nothing is reported but not pushed.
    passes = 1
    while menu.editor.rigid_fill(30).n_changed and passes < 10:
        passes += 1
    assert menu.editor.undo_stack.count() == passes and "0 samples" in menu.last_report
    for _ in range(passes):
        menu.undo_action.trigger()
    assert int(np.isnan(menu.editor.trajectories.xyz).sum()) == missing
    window.error_dialogs = False
    assert not menu.open_file(tmp_path / "missing.trc")


def test_file_export_action_opens_one_dialog(window) -> None:
    window.export_action.trigger()
    window.export_action.trigger()
    dialogs = window.findChildren(ExportDialog)
    assert len(dialogs) == 1 and dialogs[0].isVisible()
    dialogs[0].close()

"""Main window, parameters panel, diagnostics and 3D view on the synchronous fake core."""

from __future__ import annotations

import numpy as np
import pytest
from PySide6.QtCore import QRect
from PySide6.QtWidgets import QSlider, QSpinBox

from openmocap_studio.gui.diagnostics import DiagnosticsView, stacked_series
from openmocap_studio.gui.main_window import MainWindow, next_free_path
from openmocap_studio.gui.parameters_panel import ParametersPanel
from openmocap_studio.io.trc import read_trc

pytestmark = pytest.mark.gui


@pytest.fixture
def window(qtbot, fake_core, settings):
    win = MainWindow(core=fake_core, settings=settings)
    win.error_dialogs = False
    qtbot.addWidget(win)
    win.show()
    qtbot.waitExposed(win)
    yield win
    win.close()


def test_window_has_a_pane_per_camera_and_menus(qtbot, window, fake_core):
    assert list(window.camera_views) == fake_core.camera_ids
    titles = [a.text() for a in window.menuBar().actions()]
    menus = ["&File", "&Edit", "&Labelling", "&Capture", "&Algorithms", "&Windows", "&Help"]
    assert titles == menus
    assert window.record_action.shortcut().toString() == "Ctrl+R"
    assert window.stop_record_action.shortcut().toString() == "Ctrl+Shift+R"
    for stage in ("detector", "tracker", "reconstructor"):
        actions = window.stage_actions[stage]
        assert set(actions) == set(fake_core.available(stage))
        assert actions[fake_core.current_stage(stage)].isChecked()
    window.poll()
    for view in window.camera_views.values():
        assert view.snapshot is not None


def test_algorithm_menu_switches_the_stage(window, fake_core):
    window.stage_actions["tracker"]["kalman"].trigger()
    assert fake_core.current_stage("tracker") == "kalman"
    assert window.stage_actions["tracker"]["kalman"].isChecked()
    # The parameters dock now shows the Kalman filter's fields.
    assert "q" in window.parameters.forms["tracker"].editors


def test_recording_writes_trc_and_never_overwrites(qtbot, window, fake_core, tmp_path):
    window.recording_file = tmp_path / "take.trc"
    window.record_action.trigger()
    assert fake_core.state.value == "recording"
    fake_core.step(12)
    window.stop_record_action.trigger()
    traj = read_trc(tmp_path / "take.trc")
    assert traj.xyz.shape[0] == 12
    assert list(traj.names) == fake_core.names
    window.record_action.trigger()  # same chosen file: the next free name
    fake_core.step(3)
    window.stop_record_action.trigger()
    assert read_trc(tmp_path / "take_2.trc").xyz.shape[0] == 3
    assert read_trc(tmp_path / "take.trc").xyz.shape[0] == 12


def test_next_free_path(tmp_path):
    p = tmp_path / "a.trc"
    assert next_free_path(p) == p
    p.write_text("x")
    assert next_free_path(p) == tmp_path / "a_2.trc"


def test_geometry_is_restored(qtbot, fake_core, settings):
    win = MainWindow(core=fake_core, settings=settings)
    qtbot.addWidget(win)
    win.resize(900, 700)
    win.show()
    qtbot.waitExposed(win)
    qtbot.waitUntil(lambda: win._arranged)
    win.diagnostics_window.setGeometry(10, 20, 300, 200)
    win.close()
    again = MainWindow(core=fake_core, settings=settings)
    qtbot.addWidget(again)
    assert (again.width(), again.height()) == (900, 700)
    again.show()
    qtbot.waitUntil(lambda: again._arranged)
    assert again.diagnostics_window.geometry() == QRect(10, 20, 300, 200)
    again.close()


def test_threshold_edit_changes_the_detector(qtbot, fake_core):
    panel = ParametersPanel(core=fake_core)
    qtbot.addWidget(panel)
    spin = panel.editor("detector", "threshold")
    assert isinstance(spin, QSpinBox) and spin.value() == -1 and spin.text() == "auto"
    assert "belongs to a blob" in spin.toolTip()  # from the params' docstring
    assert "percent of the image diagonal" in panel.editor("tracker", "search_radius").toolTip()
    slider = panel.forms["detector"].findChild(QSlider, "threshold_slider")
    slider.setValue(100)
    assert fake_core.stage_params("detector").threshold == 100
    assert spin.value() == 100
    slider.setValue(-1)  # the slider's far left is "auto" again
    assert fake_core.stage_params("detector").threshold == "auto" and spin.text() == "auto"
    # A value the stage rejects is reported and undone.
    panel.editor("detector", "max_area").setValue(10.0)
    panel.editor("detector", "min_area").setValue(50.0)  # > max_area
    assert fake_core.stage_params("detector").min_area == "auto"
    assert "min_area" in panel.forms["detector"].error_label.text()
    assert panel.editor("detector", "min_area").text() == "auto"


def test_tracker_and_reconstruction_fields(qtbot, fake_core):
    panel = ParametersPanel(core=fake_core)
    qtbot.addWidget(panel)
    panel.editor("tracker", "alpha").setValue(0.7)
    panel.editor("tracker", "beta").setValue(0.3)
    panel.editor("tracker", "search_radius").setValue(3.0)
    panel.editor("reconstructor", "tolerance_px").setValue(4.5)
    p = fake_core.stage_params("tracker")
    assert (p.alpha, p.beta, p.search_radius) == pytest.approx((0.7, 0.3, 3.0))
    assert fake_core.stage_params("reconstructor").tolerance_px == pytest.approx(4.5)
    combo = panel.editor("detector", "area_unit")
    assert [combo.itemText(i) for i in range(combo.count())] == ["percent", "px"]


def test_diagnostics_stack(qtbot, fake_core):
    fake_core.step(30)
    t, keys, cum = stacked_series(fake_core.stage_history())
    assert keys == ["detect", "track", "reconstruct", "write"]
    assert np.all(np.diff(cum, axis=0) >= 0) and t[-1] == 0.0
    view = DiagnosticsView(core=fake_core)
    qtbot.addWidget(view)
    view.refresh()
    assert view.table.rowCount() == 4
    assert view.table.item(0, 0).text() == "cam0"
    assert "latency" in view.summary.text()


def test_errors_show_one_dialog_at_a_time(qtbot, window):
    from PySide6.QtWidgets import QMessageBox

    window.error_dialogs = True
    window.show_error("cam0: lost")
    window.show_error("cam1: lost")
    boxes = [b for b in window.findChildren(QMessageBox) if b.isVisible()]
    assert len(boxes) == 1 and boxes[0].text() == "cam1: lost"
    assert "cam1: lost" in window.statusBar().currentMessage()
    boxes[0].close()


def test_bad_file_is_reported_not_raised(window, tmp_path):
    empty = tmp_path / "names.txt"
    empty.write_text("\n")
    assert not window.load_names(empty)
    assert "no names" in window.last_error


def test_synthetic_rig_dialog_and_new_rig(qtbot, window, fake_core):
    from openmocap_studio.gui.dialogs import SyntheticRigDialog

    dialog = SyntheticRigDialog(window, cameras=3, scene="pendulum", fps=50.0)
    qtbot.addWidget(dialog)
    assert dialog.values() == (3, "pendulum", 50.0)
    assert window.use_synthetic_rig(2, "walking", 60.0)
    assert list(window.camera_views) == ["cam0", "cam1"] == fake_core.camera_ids
    assert set(window.window_actions) >= {"Camera cam0 (640x480)", "3D visualization"}


def test_capture_menu_opens_the_calibration_dialog(qtbot, window):
    window.calibrate_action.trigger()
    dialog = window.open_calibration()  # the same one, raised
    assert dialog.isVisible() and dialog is window._calibration_dialog
    dialog.close()

"""Capture → Record take… in the studio, and a lost camera shown as lost, then back."""

from __future__ import annotations

import time

import pytest

from openmocap_studio.cameras.fault_injection import Fault, FaultInjectingCamera
from openmocap_studio.cameras.rig import SyntheticRig
from openmocap_studio.cameras.scenes import WalkingScene
from openmocap_studio.gui.main_window import MainWindow
from openmocap_studio.io.take import read_take
from openmocap_studio.runtime.core import MocapCore

pytestmark = pytest.mark.gui
TIMEOUT_MS = 20000


def test_record_take_action_writes_a_take(qtbot, settings, tmp_path) -> None:
    MocapCore.reset_instance()
    core = MocapCore.instance()
    core.use_synthetic_rig(2, "walking", 100.0, realtime=False, width=320, height=240)
    core.start(playing=False)
    window = MainWindow(core=core, settings=settings)
    window.error_dialogs = False
    qtbot.addWidget(window)
    try:
        assert window.record_take_action.text() == "Record &take…"
        assert window.toggle_take_recording(tmp_path / "take")
        assert core.is_recording_take and "Stop" in window.record_take_action.text()
        core.step(12)
        qtbot.waitUntil(lambda: core.position >= 12, timeout=TIMEOUT_MS)
        assert not window.toggle_take_recording()
        assert window.record_take_action.text() == "Record &take…"
        take = read_take(tmp_path / "take")
        assert take.complete and take.frame_count >= 11  # from the next frame on
        assert all(take.frame_path(c, 5) is not None for c in take.ids)
    finally:
        window.close()
        MocapCore.reset_instance()


def test_a_lost_camera_is_shown_lost_then_back(qtbot, settings, monkeypatch) -> None:
    import openmocap_studio.runtime.core.session as core_module

    monkeypatch.setattr(core_module, "MIN_BUDGET_S", 0.6)
    MocapCore.reset_instance()
    core = MocapCore.instance()
    rig = SyntheticRig.around(WalkingScene(rate_hz=50.0), 2, width=320, height=240)
    inner = rig.cameras(realtime=False, fps=50.0)
    cams = [
        FaultInjectingCamera(inner[0]),
        FaultInjectingCamera(inner[1], [Fault("unplug", at=15, frames=40)]),
    ]
    core.use_cameras(cams, rig.calibration)
    core.start()
    window = MainWindow(core=core, settings=settings)
    window.error_dialogs = False
    qtbot.addWidget(window)
    try:
        qtbot.waitUntil(
            lambda: getattr(core.latest_camera("cam1"), "status", "") == "lost", timeout=TIMEOUT_MS
        )
        window.update_status()
        assert "cam1 320x240" in window.cameras_label.text()
        assert "lost" in window.cameras_label.text()
        window.diagnostics.refresh()
        assert window.diagnostics.table.item(1, 6).text() == "lost"
        deadline = time.monotonic() + 10
        while core.latest_camera("cam1").status != "ok" and time.monotonic() < deadline:
            qtbot.wait(20)
        window.update_status()
        assert "lost" not in window.cameras_label.text()  # reopened
        window.diagnostics.refresh()
        assert window.diagnostics.table.item(1, 6).text() == "ok"
        assert core.latest_camera("cam0").dropped == 0
    finally:
        window.close()
        MocapCore.reset_instance()

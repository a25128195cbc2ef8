"""The status bar says "overloaded" with the measured share of dropped frames when
the capture does not keep up, and nothing of the kind when it does."""

from __future__ import annotations

import pytest

from openmocap_studio.gui.main_window import MainWindow
from openmocap_studio.runtime.core import MocapCore

pytestmark = pytest.mark.gui


def test_status_bar_says_overloaded_with_the_share(qtbot, settings, monkeypatch) -> None:
    MocapCore.reset_instance()
    core = MocapCore.instance()
    core.use_synthetic_rig(2, "walking", 50.0, realtime=False, width=160, height=120)
    core.start(playing=False)
    window = MainWindow(core=core, settings=settings)
    window.error_dialogs = False
    qtbot.addWidget(window)
    try:
        qtbot.waitUntil(lambda: all(core.latest_camera(c) for c in core.camera_ids))
        window.update_status()
        assert "OVERLOADED" not in window.dropped_label.text()
        monkeypatch.setattr(MocapCore, "overloaded", property(lambda self: True))
        monkeypatch.setattr(MocapCore, "dropped_share", property(lambda self: 0.125))
        window.update_status()
        assert window.dropped_label.text().endswith("OVERLOADED (12.5%)")
        monkeypatch.undo()
        window.update_status()
        assert "OVERLOADED" not in window.dropped_label.text()
    finally:
        window.close()
        MocapCore.reset_instance()

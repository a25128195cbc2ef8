"""The status bar says "overloaded" with the measured share of dropped frames when
the capture does not keep up, and nothing of the kind when it does."""

from __future__ import annotations

import time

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


def test_an_overloaded_capture_gets_the_time_of_the_panes(qtbot, settings, monkeypatch) -> None:
    """While overloaded, a new frame is drawn at most OVERLOADED_DISPLAY_HZ times a
    second (the rest of the ticks leave the panes alone); otherwise at once."""
    from openmocap_studio.gui import main_window

    MocapCore.reset_instance()
    core = MocapCore.instance()
    core.use_synthetic_rig(2, "walking", 50.0, realtime=False, width=160, height=120)
    core.start(playing=False)
    window = MainWindow(core=core, settings=settings)
    window.error_dialogs = False
    qtbot.addWidget(window)
    window.show()
    qtbot.waitExposed(window)

    def next_frame() -> None:
        before = core.position
        core.step(1)
        qtbot.waitUntil(lambda: core.position == before + 1)
        qtbot.waitUntil(
            lambda: all(core.latest_camera(c).index == before + 1 for c in core.camera_ids)
        )

    try:
        qtbot.waitUntil(lambda: all(core.latest_camera(c) for c in core.camera_ids))
        # The window's own display timer draws; count what it drew.
        start = window.frames_drawn
        for _ in range(3):
            before = window.frames_drawn
            next_frame()
            qtbot.waitUntil(lambda before=before: window.frames_drawn > before)
        assert window.frames_drawn - start >= 3  # every new frame drawn
        monkeypatch.setattr(MocapCore, "overloaded", property(lambda self: True))
        monkeypatch.setattr(main_window, "OVERLOADED_DISPLAY_HZ", 0.5)  # a draw per 2 s
        qtbot.wait(100)
        start = window.frames_drawn
        t0 = time.perf_counter()
        for _ in range(3):
            next_frame()
            qtbot.wait(60)  # several display ticks
        assert time.perf_counter() - t0 < 2.0, "too slow to test the 2 s window"
        assert window.frames_drawn - start <= 1  # the capture got the time instead
    finally:
        window.close()
        MocapCore.reset_instance()

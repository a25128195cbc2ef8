"""The display costs nothing when nothing changes: ticks of the window's timer with
no new snapshot paint no widget (no camera pane, no 3D frame, no plot, no status
bar), and a new frame set is drawn exactly once. Counted, not timed."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
from PySide6.QtCore import QEvent, QObject
from PySide6.QtWidgets import QApplication

from openmocap_studio.gui.diagnostics import DiagnosticsView, binned_max
from openmocap_studio.gui.main_window import (
    DEFAULT_DISPLAY_HZ,
    MAX_DISPLAY_HZ,
    MainWindow,
)

pytestmark = pytest.mark.gui


class PaintCounter(QObject):
    """Counts the paint events of every widget of the application (by class name)."""

    def __init__(self) -> None:
        super().__init__()
        self.counts: Counter[str] = Counter()
        self.on = False

    def eventFilter(self, obj: QObject, event: QEvent) -> bool:
        if self.on and event.type() == QEvent.Type.Paint:
            self.counts[type(obj).__name__] += 1
        return False


@pytest.fixture
def paints(qapp):
    counter = PaintCounter()
    qapp.installEventFilter(counter)
    yield counter
    qapp.removeEventFilter(counter)


@pytest.fixture
def window(qtbot, gl_available, fake_core, settings):
    win = MainWindow(core=fake_core, settings=settings, display_hz=MAX_DISPLAY_HZ)
    win.error_dialogs = False
    qtbot.addWidget(win)
    win.show()
    qtbot.waitExposed(win)
    qtbot.waitUntil(lambda: win.frames_drawn >= 1)  # the first frame (already stepped)
    _settle(qtbot, win)
    yield win
    win.close()


def _settle(qtbot, win: MainWindow, ticks: int = 5) -> None:
    """Let the timer run ``ticks`` times (layout, first paints, status bar)."""
    start = win.ticks
    qtbot.waitUntil(lambda: win.ticks >= start + ticks)
    QApplication.processEvents()


def _counts(win: MainWindow) -> dict[str, int]:
    return {
        **{f"{cid} paints": v.paints for cid, v in win.camera_views.items()},
        **{f"{cid} redraws": v.redraws for cid, v in win.camera_views.items()},
        "3D paints": win.gl_view.paints,
        "3D redraws": win.gl_view.redraws,
        "plot redraws": win.diagnostics.redraws,
    }


def test_idle_ticks_paint_nothing(qtbot, window, paints):
    # Once the last frame drawn is a second old the status bar says "display 0 fps";
    # from then on nothing changes.
    qtbot.waitUntil(lambda: window.display_fps == 0.0)
    _settle(qtbot, window, ticks=30)
    assert window.display_label.text() == "display 0 fps"
    before = _counts(window)
    drawn = window.frames_drawn
    paints.on = True
    start = window.ticks
    qtbot.waitUntil(lambda: window.ticks >= start + 40)  # the real QTimer, > 0.5 s of ticks
    QApplication.processEvents()
    paints.on = False
    assert _counts(window) == before
    assert window.frames_drawn == drawn
    assert sum(paints.counts.values()) == 0, dict(paints.counts)


def test_a_new_frame_is_drawn_once(qtbot, window, fake_core, paints):
    before = _counts(window)
    drawn = window.frames_drawn
    fake_core.step()
    start = window.ticks
    qtbot.waitUntil(lambda: window.ticks >= start + 10)
    QApplication.processEvents()
    after = _counts(window)
    for key, value in after.items():
        if key == "plot redraws":
            assert value - before[key] <= 1, key
        else:
            assert value - before[key] == 1, key
    assert window.frames_drawn == drawn + 1


def test_poll_reports_what_it_drew(qtbot, window, fake_core):
    assert not window.poll()  # nothing new since the last tick
    fake_core.step()
    assert window.poll()
    assert not window.poll()
    assert not window.poll()


def test_live_position_box_grows_its_maximum_by_whole_decades(qtbot, window, fake_core):
    # A new maximum re-lays out the spin box and repaints the toolbar: live, where
    # the position grows every frame, the maximum changes once per new digit.
    assert fake_core.frame_count is None  # the live synthetic rig
    window._timer.stop()  # the test ticks by hand
    maxima = set()
    while fake_core.position < 105:
        fake_core.step()
        window.poll()
        assert window.frame_spin.value() == fake_core.position
        maxima.add(window.frame_spin.maximum())
    assert maxima <= {9, 99, 999}
    assert window.frame_spin.maximum() == 999
    window._timer.start()


def test_display_fps_counts_frames_drawn(qtbot, window, fake_core):
    window._timer.stop()  # the test ticks by hand
    window._drawn_times.clear()
    for _ in range(7):
        fake_core.step()
        assert window.poll()
        window.poll()  # nothing new: not a frame
    assert window.display_fps == pytest.approx(7.0)
    window._timer.start()


def test_display_rate_default_clamp_and_kept(qtbot, fake_core, settings):
    win = MainWindow(core=fake_core, settings=settings)
    qtbot.addWidget(win)
    assert win.display_hz == DEFAULT_DISPLAY_HZ == 30.0
    # The timer ticks at the top rate; the budget draws at the display rate.
    assert win._timer.interval() == 16
    assert win._budget.hz == 30.0
    win.set_display_rate(500.0)
    assert win.display_hz == MAX_DISPLAY_HZ == win._budget.hz
    win.display_rate_actions[15.0].trigger()
    assert win.display_hz == 15.0 == win._budget.hz
    assert win.display_rate_actions[15.0].isChecked()
    win.close()
    again = MainWindow(core=fake_core, settings=settings)
    qtbot.addWidget(again)
    assert again.display_hz == 15.0
    again.close()


def test_diagnostics_plot_redraws_only_new_frame_sets(qtbot, fake_core):
    view = DiagnosticsView(core=fake_core)
    qtbot.addWidget(view)
    assert view.refresh()
    assert not view.refresh()
    assert not view.refresh()
    fake_core.step()
    assert view.refresh()
    assert view.redraws == 2


def test_plot_is_binned_to_few_points_keeping_spikes():
    t = np.arange(1003, dtype=np.float64) - 1002.0
    cum = np.cumsum(np.ones((3, 1003)), axis=0)
    cum[:, 500] += 40.0  # one slow frame set
    tb, cb = binned_max(t, cum, 250)
    assert len(tb) <= 250 and cb.shape == (3, len(tb))
    assert tb[-1] == 0.0  # the newest frame set ends the last bin
    assert cb.max() == cum.max()  # the spike survives
    assert np.all(np.diff(cb, axis=0) >= 0)  # still a stack
    same_t, same_cum = binned_max(t[:100], cum[:, :100], 250)
    assert same_t is not None and same_cum.shape == (3, 100)

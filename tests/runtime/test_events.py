"""The engine's signals: plain Python with no Qt application; with one, a slot
connected on the GUI thread runs on the GUI thread (queued from a worker)."""

from __future__ import annotations

import subprocess
import sys
import threading

import pytest

from openmocap_studio.runtime.events import Signal


class Emitter:
    changed = Signal(str)


def test_connect_emit_disconnect() -> None:
    a, b = Emitter(), Emitter()
    got: list[str] = []
    a.changed.connect(got.append)
    a.changed.emit("x")
    b.changed.emit("not a's")
    assert got == ["x"]
    a.changed.disconnect(got.append)
    a.changed.emit("y")
    assert got == ["x"]
    with pytest.raises(RuntimeError, match="not connected"):
        a.changed.disconnect(got.append)


def test_a_failing_slot_reaches_excepthook_not_the_emitter(monkeypatch) -> None:
    seen: list[type] = []
    monkeypatch.setattr(sys, "excepthook", lambda t, v, tb: seen.append(t))
    e = Emitter()
    e.changed.connect(lambda s: 1 / 0)
    e.changed.emit("x")  # does not raise
    assert seen == [ZeroDivisionError]


def test_a_worker_emit_runs_a_gui_slot_on_the_gui_thread(qtbot) -> None:
    e = Emitter()
    threads: list[threading.Thread] = []
    e.changed.connect(lambda s: threads.append(threading.current_thread()))
    worker = threading.Thread(target=e.changed.emit, args=("from a worker",))
    worker.start()
    worker.join()
    assert threads == []  # queued: waits for the GUI thread's event loop
    qtbot.waitUntil(lambda: len(threads) == 1)
    assert threads == [threading.main_thread()]
    e.changed.emit("on the GUI thread")  # direct
    assert len(threads) == 2


def test_headless_capture_imports_no_qt(tmp_path) -> None:
    """The engine, a synthetic capture and its recording, with no Qt module loaded."""
    code = f"""
import sys, time
from openmocap_studio.runtime.core import MocapCore
core = MocapCore.instance()
core.use_synthetic_rig(2, "walking", 50.0, realtime=False, width=160, height=120)
core.start_recording({str(tmp_path / "x.trc")!r}, max_frames=5)
core.start()
deadline = time.monotonic() + 60
while core.recording_path is not None and time.monotonic() < deadline:
    time.sleep(0.01)
MocapCore.reset_instance()
qt = [m for m in sys.modules if m.startswith(("PySide6", "shiboken6", "pyqtgraph", "OpenGL"))]
print("QT", qt)
"""
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True
    ).stdout
    assert "QT []" in out, out
    assert (tmp_path / "x.trc").is_file()

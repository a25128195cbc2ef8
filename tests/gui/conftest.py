"""GUI test fixtures: leak checks (napari style), a GL-context probe, cores and windows."""

from __future__ import annotations

import os
import threading
import weakref
from collections.abc import Iterator
from pathlib import Path

import pytest
from PySide6.QtCore import QSettings, QThread, QTimer
from tests.gui.fakes import FakeCore

from openmocap_studio.gui.common import prepare_qt


@pytest.hookimpl(trylast=True)
def pytest_configure(config: pytest.Config) -> None:
    # pytest-xvfb sets DISPLAY in its own pytest_configure, which may run after
    # tests/conftest.py's chose the Qt platform: choose again once it has.
    if os.environ.get("DISPLAY"):
        os.environ["QT_QPA_PLATFORM"] = "xcb"
    prepare_qt()


#: Time a test's threads get to finish after its teardown (s).
THREAD_GRACE_S = 5.0


def _alive(obj: object, check: str) -> bool:
    try:
        return bool(getattr(obj, check)())
    except RuntimeError:  # the C++ object is gone: it is not running
        return False


@pytest.fixture(autouse=True)
def no_threads_or_timers_left(monkeypatch: pytest.MonkeyPatch, qapp) -> Iterator[None]:
    """Fail a test that leaves a QThread, a QTimer or a Python thread running.

    Every ``QThread.start`` / ``QTimer.start`` called during the test is recorded
    (weakly); after the test's own fixtures are torn down, none may still run.
    """
    timers: list[weakref.ref] = []
    qthreads: list[weakref.ref] = []
    original_timer_start = QTimer.start
    original_thread_start = QThread.start

    def timer_start(self, *args, **kwargs):
        timers.append(weakref.ref(self))
        return original_timer_start(self, *args, **kwargs)

    def thread_start(self, *args, **kwargs):
        qthreads.append(weakref.ref(self))
        return original_thread_start(self, *args, **kwargs)

    monkeypatch.setattr(QTimer, "start", timer_start)
    monkeypatch.setattr(QThread, "start", thread_start)
    before = set(threading.enumerate())
    yield
    qapp.processEvents()
    deadline = threading.Event()
    for _ in range(int(THREAD_GRACE_S / 0.05)):
        running = [t for ref in qthreads if (t := ref()) is not None and _alive(t, "isRunning")]
        extra = [t for t in threading.enumerate() if t not in before and t.is_alive()]
        if not running and not extra:
            break
        deadline.wait(0.05)
        qapp.processEvents()
    active = [t for ref in timers if (t := ref()) is not None and _alive(t, "isActive")]
    assert not running, f"QThreads still running after the test: {running}"
    assert not extra, f"threads still running after the test: {[t.name for t in extra]}"
    assert not active, f"QTimers still active after the test: {[t.objectName() for t in active]}"


def _gl_context_ok() -> bool:
    from PySide6.QtGui import QGuiApplication, QOffscreenSurface, QOpenGLContext

    if QGuiApplication.platformName() != "xcb":
        return False  # pyqtgraph GL crashes under "offscreen" (docs/architecture §5)
    context = QOpenGLContext()
    if not context.create():
        return False
    surface = QOffscreenSurface()
    surface.setFormat(context.format())
    surface.create()
    ok = surface.isValid() and context.makeCurrent(surface)
    if ok:
        context.doneCurrent()
    surface.destroy()
    return bool(ok)


@pytest.fixture
def gl_available(qapp) -> None:
    """Skip unless an OpenGL context can be made current (Xvfb + xcb + Mesa)."""
    if not _gl_context_ok():
        pytest.skip("no OpenGL context can be made current here")


@pytest.fixture
def settings(tmp_path: Path) -> QSettings:
    """QSettings in a temporary ini file (tests never touch the user's settings)."""
    return QSettings(str(tmp_path / "studio.ini"), QSettings.Format.IniFormat)


@pytest.fixture
def fake_core(qapp) -> Iterator[FakeCore]:
    """A synchronous fake core on a 4-camera synthetic walking rig, paused at frame 0."""
    core = FakeCore()
    core.use_synthetic_rig(4, "walking", 100.0, realtime=False)
    core.start()
    core.step()
    yield core
    core.stop()
    core.deleteLater()

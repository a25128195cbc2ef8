"""``openmocap-studio`` without ``--headless``: the studio window.

The core starts on the synthetic rig of the settings (4 cameras filming a walking
person by default) or on ``--take DIR``; algorithm choices and parameters come
from the studio settings file and go back to it on exit; the window's geometry
is kept in QSettings.

With ``--duration S -o OUT`` (or ``--take DIR -o OUT``: the whole take once) the
window records that much, closes and exits by itself, printing what the headless
capture prints (runtime/scripted_capture.py ``ScriptedCapture``, spec §6). With ``-o``
alone, OUT is where the Record action writes.
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from PySide6.QtCore import QTimer
from PySide6.QtWidgets import QApplication

from openmocap_studio.errors import InputError
from openmocap_studio.gui.common import icon, prepare_qt, use_studio_core
from openmocap_studio.gui.main_window import SETTINGS_APP, SETTINGS_ORG, MainWindow
from openmocap_studio.runtime.scripted_capture import CaptureSummary, ScriptedCapture, is_scripted

# How often the GUI thread collects garbage (ms): see main().
GC_INTERVAL_MS = 2000


def main(args: argparse.Namespace, configure: Callable[[Any], Path]) -> int:
    """Run the studio until its window closes; the core is stopped (threads joined).
    ``configure(core)`` applies the command line's settings and source to the core
    (commands/capture.py ``configure_studio_core``) and returns the settings file
    to save to on exit."""
    from openmocap_studio.runtime.core import MocapCore
    from openmocap_studio.runtime.settings import save_settings

    prepare_qt()
    app = QApplication.instance() or QApplication(sys.argv[:1])
    app.setOrganizationName(SETTINGS_ORG)
    app.setApplicationName(SETTINGS_APP)
    app.setApplicationDisplayName("OpenMoCap Studio")
    app.setWindowIcon(icon("studio"))
    remote = getattr(args, "engine", "process") == "process"
    core: Any
    if remote:
        # The capture engine in a process of its own (runtime/remote_core.py): the
        # window's drawing never shares an interpreter lock with the capture.
        from openmocap_studio.runtime.remote_core import EngineGone, RemoteCore, yield_cpu_to_engine

        try:
            core = RemoteCore()
        except EngineGone as exc:
            # Still a studio: the engine runs in this process's threads instead.
            print(f"openmocap-studio: {exc}; running it in the window's process", file=sys.stderr)
            remote = False
        else:
            yield_cpu_to_engine()
            use_studio_core(core)
    if not remote:
        core = MocapCore.instance()
    script: _Script | None = None
    settings_path: Path | None = None
    try:
        settings_path = configure(core)
        capture: Any = None
        if is_scripted(args):
            capture = (
                core.scripted_capture(_script_args(args))
                if remote
                else ScriptedCapture.from_args(core, args)
            )
        if capture is not None:
            capture.start()  # before the core: recorded from the first frame
        core.start()
        window = MainWindow(core=core)
        output = getattr(args, "output", None)
        if output:
            window.recording_file = Path(output)
        if capture is not None:
            script = _Script(window, capture)
        window.show()
        # Garbage is collected on this (the GUI) thread only: Python's collector,
        # run by whichever thread allocates, would otherwise destroy Qt objects left
        # in reference cycles on a camera thread, which deadlocks Qt.
        gc.disable()
        # The window lives as long as the studio: out of every later collection too
        # (the core froze what existed when it started), so each one stays short.
        gc.collect()
        gc.freeze()
        collector = QTimer()
        collector.timeout.connect(gc.collect)
        collector.start(GC_INTERVAL_MS)
        if script is not None:
            script.start()  # watches the capture; closes the window at its end
        code = int(app.exec())
        collector.stop()
        if script is not None:
            code = script.result(code)
    finally:
        gc.enable()
        if script is not None:
            script.stop()
        try:
            core.stop()
            # A scripted capture (--duration / -o) is a one-off: its options
            # (--cameras, --fps...) must not become the next studio's defaults.
            if script is None and settings_path is not None:
                try:
                    save_settings(core.settings(), settings_path)
                except InputError as exc:
                    print(f"openmocap-studio: settings not saved: {exc}", file=sys.stderr)
        finally:
            if remote:
                use_studio_core(None)
                core.close()
    if script is not None and script.summary is not None:
        script.summary.print()  # after the settings note: the summary line is last
    return code


def _script_args(args: argparse.Namespace) -> argparse.Namespace:
    """The options a scripted capture reads (sent to the engine process)."""
    keys = ("output", "record_take", "take_format", "duration")
    return argparse.Namespace(**{k: getattr(args, k, None) for k in keys})


# How often a scripted capture looks whether it has finished (ms).
SCRIPT_POLL_MS = 50


class _Script:
    """A scripted capture in the window: record, then close the window (which ends
    ``app.exec()``); the summary is printed once the core has stopped."""

    def __init__(self, window: MainWindow, capture: ScriptedCapture) -> None:
        self.window = window
        self.capture = capture
        self.summary: CaptureSummary | None = None
        self.failure: BaseException | None = None
        # Unattended: errors go to stderr (and the status bar), never to a dialog.
        window.error_dialogs = False
        window.core.error.connect(self._print_error)
        self.timer = QTimer()
        self.timer.setObjectName("scriptedCapture")
        self.timer.timeout.connect(self._poll)

    def start(self) -> None:
        self.timer.start(SCRIPT_POLL_MS)

    def _poll(self) -> None:
        try:
            if not self.capture.poll():
                return
            self.summary = self.capture.finish()  # counted while the core still runs
        except Exception as exc:  # an InputError, a capture that is stuck…
            self.failure = exc
        self.timer.stop()
        # The last window: app.exec() returns. (Not QApplication.quit(), which closes
        # every window and leaves later windows of the process unable to activate.)
        self.window.close()

    def _print_error(self, message: str) -> None:
        print(f"openmocap-studio: {message}", file=sys.stderr, flush=True)

    def result(self, code: int) -> int:
        """The exit code: raises what failed; a window closed before the end still
        reports what was written."""
        if self.failure is not None:
            raise self.failure
        if self.summary is None:
            self.summary = self.capture.finish()
        return code

    def stop(self) -> None:
        self.timer.stop()
        with contextlib.suppress(RuntimeError, TypeError):  # the core's QObject may be gone
            self.window.core.error.disconnect(self._print_error)

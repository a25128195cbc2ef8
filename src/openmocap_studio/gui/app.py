"""``openmocap-studio`` without ``--headless``: the studio window.

The core starts on the synthetic rig of the settings (4 cameras filming a walking
person by default) or on ``--take DIR``; algorithm choices and parameters come
from the studio settings file and go back to it on exit; the window's geometry
is kept in QSettings.
"""

from __future__ import annotations

import argparse
import gc
import sys
from pathlib import Path

from PySide6.QtCore import QTimer
from PySide6.QtWidgets import QApplication

from openmocap_studio.errors import InputError
from openmocap_studio.gui.common import icon, prepare_qt
from openmocap_studio.gui.main_window import SETTINGS_APP, SETTINGS_ORG, MainWindow


def _settings_path(args: argparse.Namespace) -> tuple[Path, bool]:
    """The settings file to use and whether it must exist (given on the command line)."""
    from openmocap_studio.runtime.settings import default_settings_path

    given = getattr(args, "settings", None)
    return (Path(given), True) if given else (default_settings_path(), False)


def configure_core(core: object, args: argparse.Namespace) -> Path:
    """Apply the settings file and open the source named by ``args`` (not started).
    Returns the settings path to save to on exit."""
    from openmocap_studio.runtime.settings import load_settings

    path, required = _settings_path(args)
    if required or path.is_file():
        try:
            core.apply_settings(load_settings(path))
        except InputError:
            if required:
                raise
            print(f"openmocap-studio: ignoring unreadable settings {path}", file=sys.stderr)
    take = getattr(args, "take", None)
    if take:
        core.open_take(take)
    else:
        rig = core.settings().synthetic
        core.use_synthetic_rig(
            getattr(args, "cameras", None) or rig.cameras,
            getattr(args, "scene", None) or rig.scene,
            getattr(args, "fps", None) or rig.fps,
        )
    return path


# How often the GUI thread collects garbage (ms): see main().
GC_INTERVAL_MS = 2000


def main(args: argparse.Namespace) -> int:
    """Run the studio until its window closes; the core is stopped (threads joined)."""
    from openmocap_studio.runtime.core import MocapCore
    from openmocap_studio.runtime.settings import save_settings

    prepare_qt()
    app = QApplication.instance() or QApplication(sys.argv[:1])
    app.setOrganizationName(SETTINGS_ORG)
    app.setApplicationName(SETTINGS_APP)
    app.setApplicationDisplayName("OpenMoCap Studio")
    app.setWindowIcon(icon("studio"))
    core = MocapCore.instance()
    settings_path = configure_core(core, args)
    try:
        core.start()
        window = MainWindow(core=core)
        output = getattr(args, "output", None)
        if output:
            window.recording_file = Path(output)
            duration = getattr(args, "duration", None)
            if duration:
                # -o with --duration: record at once for that long, window stays open.
                window.start_recording(Path(output))
                QTimer.singleShot(int(duration * 1000), window.stop_recording)
        window.show()
        # Garbage is collected on this (the GUI) thread only: Python's collector,
        # run by whichever thread allocates, would otherwise destroy Qt objects left
        # in reference cycles on a camera thread, which deadlocks Qt.
        gc.disable()
        collector = QTimer()
        collector.timeout.connect(gc.collect)
        collector.start(GC_INTERVAL_MS)
        code = int(app.exec())
        collector.stop()
    finally:
        gc.enable()
        core.stop()
        try:
            save_settings(core.settings(), settings_path)
        except InputError as exc:
            print(f"openmocap-studio: settings not saved: {exc}", file=sys.stderr)
    return code

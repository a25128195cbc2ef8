"""Screenshot of the studio for the docs: ``python -m openmocap_studio.gui.screenshot OUT.png``.

Opens the main window on the default synthetic rig (or ``--take DIR``), lets it
run, grabs the window. Run it under a display (``xvfb-run -s "-screen 0
1600x1000x24" python -m openmocap_studio.gui.screenshot docs/images/studio.png``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from PySide6.QtCore import QEventLoop, QSettings, QTimer
from PySide6.QtWidgets import QApplication

from openmocap_studio.gui.common import prepare_qt


def _wait(app: QApplication, seconds: float) -> None:
    loop = QEventLoop()
    QTimer.singleShot(int(seconds * 1000), loop.quit)
    loop.exec()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("output", type=Path)
    parser.add_argument("--take", metavar="DIR")
    parser.add_argument("--seconds", type=float, default=2.0, help="run this long first")
    parser.add_argument("--size", default="1600x1000", help="window size WxH")
    parser.add_argument("--skeleton", action="store_true", help="load the default skeleton")
    parser.add_argument(
        "--lockstep",
        action="store_true",
        help="rig in lockstep (no frame dropped on a busy machine)",
    )
    args = parser.parse_args(argv)

    from openmocap_studio.gui.main_window import MainWindow
    from openmocap_studio.runtime.core import MocapCore
    from openmocap_studio.runtime.semantics import default_skeleton_path

    prepare_qt()
    app = QApplication.instance() or QApplication(sys.argv[:1])
    core = MocapCore.instance()
    if args.take:
        core.open_take(args.take)
    else:
        core.use_synthetic_rig(4, "walking", 100.0, realtime=not args.lockstep)
    if args.skeleton:
        core.load_skeleton(default_skeleton_path())
    core.start()
    width, height = (int(v) for v in args.size.split("x"))
    settings = QSettings(str(args.output.with_suffix(".ini")), QSettings.Format.IniFormat)
    window = MainWindow(core=core, settings=settings)
    window.error_dialogs = False
    window.resize(width, height)
    window.show()
    _wait(app, 0.3)
    window.arrange_default()
    _wait(app, args.seconds)
    ok = window.grab().save(str(args.output))
    print(f"display {window.display_fps:.1f} fps; saved {args.output}: {ok}")
    window.close()
    core.stop()
    settings_file = args.output.with_suffix(".ini")
    settings_file.unlink(missing_ok=True)
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())

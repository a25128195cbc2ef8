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
    parser.add_argument(
        "--chooser",
        type=Path,
        metavar="PNG",
        help="also save camera 0's pane with the name chooser open on an unlabelled marker",
    )
    args = parser.parse_args(argv)

    from openmocap_studio.gui.main_window import MainWindow
    from openmocap_studio.runtime.remote_core import RemoteCore, yield_cpu_to_engine
    from openmocap_studio.runtime.semantics import default_skeleton_path

    prepare_qt()
    app = QApplication.instance() or QApplication(sys.argv[:1])
    core = RemoteCore()  # the engine in its own process, as the studio runs it
    yield_cpu_to_engine()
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
    if args.chooser is not None:
        ok = _chooser_shot(app, window, core, args.chooser) and ok
    window.close()
    core.close()
    settings_file = args.output.with_suffix(".ini")
    settings_file.unlink(missing_ok=True)
    return 0 if ok else 1


def _chooser_shot(app: QApplication, window: object, core: object, path: Path) -> bool:
    """Clear camera 0's labels, pause, open the chooser on its POI nearest the image
    centre, and grab the screen round the pane and the menu."""
    from PySide6.QtCore import QRect

    core.pause()
    core.clear_labels("cam0")
    _wait(app, 0.5)
    view = window.camera_views["cam0"]
    view.refresh(force=True)
    snap = view.snapshot
    if snap is None or not len(snap.pois):
        return False
    i, _ = snap.pois.nearest(snap.image.shape[1] / 2, snap.image.shape[0] / 2)
    x, y = snap.pois.xy[i]
    view.zoom_by(3.0, view.image_to_widget(x, y))  # zoom in on the walker first
    view.pan_by(view.width() / 2 - view.image_to_widget(x, y).x(), 0.0)
    _wait(app, 0.2)
    pos = view.widget_pixel(x, y)
    view.click_at(pos)
    _wait(app, 0.5)
    pane = QRect(view.mapToGlobal(view.rect().topLeft()), view.size())
    area = pane.united(view.chooser.geometry()) if view.chooser is not None else pane
    shot = app.primaryScreen().grabWindow(0, area.x(), area.y(), area.width(), area.height())
    view.close_chooser()
    return shot.save(str(path))


if __name__ == "__main__":
    raise SystemExit(main())

"""Headless capture: ``openmocap-studio --headless (--synthetic | --take DIR) -o OUT``.

Runs the studio's runtime (MocapCore and its threads) with no widgets and no
Qt event loop (the runtime's threads are plain Python threads; its QObject
needs no QCoreApplication), so it works on a machine without a display.

:class:`~openmocap_studio.runtime.scripted_capture.ScriptedCapture` ("record N
frame sets, then summarise") is shared with the studio window
(:func:`configure_studio_core` sets the window's core up from the same options).

This module is imported to build the command line: it imports nothing heavy.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from openmocap_studio.commands.params_options import add_detector_options, detector_from_args
from openmocap_studio.errors import InputError
from openmocap_studio.runtime.scripted_capture import (
    DEFAULT_DURATION_S,
    TIMEOUT_MARGIN_S,
    CaptureSummary,
    ScriptedCapture,
    is_scripted,
)

__all__ = [
    "DEFAULT_DURATION_S",
    "TIMEOUT_MARGIN_S",
    "CaptureSummary",
    "ScriptedCapture",
    "add_top_level_options",
    "configure_studio_core",
    "is_scripted",
    "run",
]


def add_top_level_options(parser: argparse.ArgumentParser) -> None:
    """The options of the top-level command (the studio, or its headless capture)."""
    g = parser.add_argument_group("studio / headless capture")
    g.add_argument("--headless", action="store_true", help="capture without a window")
    g.add_argument("--synthetic", action="store_true", help="use the synthetic camera rig")
    g.add_argument("--take", metavar="DIR", help="replay a take folder")
    g.add_argument(
        "--hub",
        metavar="ADDR",
        help="be the hub of camera nodes listening at ADDR (tcp://127.0.0.1:5600; docs/nodes.md)",
    )
    g.add_argument("--calibration", metavar="CAL.json", help="the rig's calibration (--hub)")
    g.add_argument("--labels", metavar="LABELS.json", help="initial labels (--hub)")
    g.add_argument(
        "--markerset",
        metavar="MARKERSET.json",
        help="label with no clicks from this marker set (spec §7; --hub, --take)",
    )
    g.add_argument("--keys", metavar="DIR", help="CURVE keys of `openmocap-studio keys` (--hub)")
    g.add_argument("--duration", type=float, metavar="S", help="seconds to capture (synthetic)")
    g.add_argument("-o", "--output", metavar="OUT", help="recording: .trc or .csv")
    g.add_argument("--cameras", type=int, metavar="N", help="synthetic cameras (4)")
    g.add_argument("--fps", type=float, metavar="F", help="synthetic frame rate (100)")
    g.add_argument("--scene", metavar="NAME", help="synthetic scene (walking)")
    g.add_argument("--settings", metavar="FILE", help="studio settings JSON")
    g.add_argument(
        "--record-take", metavar="DIR", help="also record the raw camera frames into a take folder"
    )
    g.add_argument(
        "--take-format", choices=("png", "pgm"), default="png", help="raw frame files (png)"
    )
    g.add_argument(
        "--engine",
        choices=("process", "thread"),
        default="process",
        help="the window's capture engine: a process of its own, so drawing never "
        "delays the capture (default), or threads of the window's process",
    )
    add_detector_options(parser.add_argument_group("detector options (spec §6)"))


def _settings_path(args: argparse.Namespace) -> tuple[Path, bool]:
    """The settings file to use and whether it must exist (given on the command line)."""
    from openmocap_studio.runtime.settings import default_settings_path

    given = getattr(args, "settings", None)
    return (Path(given), True) if given else (default_settings_path(), False)


def configure_studio_core(core: Any, args: argparse.Namespace) -> Path:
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
    apply_detector_options(core, args)
    take = getattr(args, "take", None)
    if getattr(args, "hub", None):
        use_hub_from_args(core, args)
    elif take:
        core.open_take(take)
        load_marker_set_from_args(core, args)
    else:
        rig = core.settings().synthetic
        core.use_synthetic_rig(
            getattr(args, "cameras", None) or rig.cameras,
            getattr(args, "scene", None) or rig.scene,
            getattr(args, "fps", None) or rig.fps,
        )
    return path


def use_hub_from_args(core: Any, args: argparse.Namespace) -> None:
    """``--hub ADDR --calibration CAL.json [--labels L.json] [--keys DIR]``: the core
    becomes the hub of camera nodes (spec §6)."""
    from openmocap_studio.io.calibration_file import read_calibration
    from openmocap_studio.io.labels_file import read_labels

    if not getattr(args, "calibration", None):
        raise InputError("the hub needs the rig's --calibration CAL.json", "--hub")
    calibration = read_calibration(args.calibration)
    labels = read_labels(args.labels) if getattr(args, "labels", None) else None
    if labels is not None:
        unknown = sorted(set(labels.cameras) - set(calibration.ids))
        if unknown:
            raise InputError(f"names camera(s) {', '.join(unknown)} not in the calibration",
                             args.labels)  # fmt: skip
    fps = getattr(args, "fps", None) or 100.0
    core.use_hub(args.hub, calibration, labels=labels, keys_dir=getattr(args, "keys", None),
                 fps=fps)  # fmt: skip
    load_marker_set_from_args(core, args)


def load_marker_set_from_args(core: Any, args: argparse.Namespace) -> None:
    """``--markerset M.json``: the labeller fits it (after the source is chosen: a new
    source forgets the marker set of the last one)."""
    if getattr(args, "markerset", None):
        core.load_marker_set(args.markerset)


def apply_detector_options(core: Any, args: argparse.Namespace) -> None:
    """The DETECTOR OPTIONS given on the command line, over the settings file's
    (for this run: a window run saves what the panel shows on exit)."""
    name, given = detector_from_args(args)
    if name is not None and name != core.current_stage("detector"):
        core.set_stage("detector", name)
    if given:
        core.update_params("detector", **given)


def run(args: argparse.Namespace) -> int:
    from openmocap_studio.runtime.core import MocapCore
    from openmocap_studio.runtime.settings import load_settings

    if not args.output and not getattr(args, "record_take", None):
        raise InputError("a headless capture needs -o OUT (.trc or .csv) or --record-take", "-o")
    if sum(map(bool, (args.synthetic, args.take, getattr(args, "hub", None)))) != 1:
        raise InputError("give exactly one of --synthetic, --take DIR or --hub ADDR", "--headless")
    core = MocapCore.instance()
    settings = load_settings(args.settings) if args.settings else core.settings()
    core.apply_settings(settings)
    apply_detector_options(core, args)
    try:
        if args.synthetic:
            cameras = args.cameras if args.cameras is not None else settings.synthetic.cameras
            fps = args.fps if args.fps is not None else settings.synthetic.fps
            scene = args.scene or settings.synthetic.scene
            if cameras < 1:
                raise InputError(f"{cameras} cameras: need at least 1", "--cameras")
            if not fps > 0:
                raise InputError(f"{fps}: must be positive", "--fps")
            core.use_synthetic_rig(cameras, scene, fps, realtime=True)
        elif getattr(args, "hub", None):
            use_hub_from_args(core, args)
        else:
            core.open_take(args.take, realtime=False)
            if core.calibration is None:
                raise InputError("has no calibration.json (calibrate the take first)", args.take)
            load_marker_set_from_args(core, args)
        capture = ScriptedCapture.from_args(core, args)
        capture.start()  # before the core: recorded from the first frame
        core.start()
        capture.wait()
        summary = capture.finish()
    finally:
        MocapCore.reset_instance()
    summary.print()
    return 0

"""Headless capture: ``openmocap-studio --headless (--synthetic | --take DIR) -o OUT``.

Runs the studio's runtime (MocapCore and its threads) with no widgets and no
Qt event loop (the runtime's threads are plain Python threads; its QObject
needs no QCoreApplication), so it works on a machine without a display. The
output path goes to stdout with a one-line summary; progress goes to stderr.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from openmocap_studio.errors import InputError


def add_top_level_options(parser: argparse.ArgumentParser) -> None:
    """The options of the top-level command (the studio, or its headless capture)."""
    g = parser.add_argument_group("studio / headless capture")
    g.add_argument("--headless", action="store_true", help="capture without a window")
    g.add_argument("--synthetic", action="store_true", help="use the synthetic camera rig")
    g.add_argument("--take", metavar="DIR", help="replay a take folder")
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


def run(args: argparse.Namespace) -> int:
    from openmocap_studio.runtime.core import MocapCore
    from openmocap_studio.runtime.settings import load_settings

    record_take = getattr(args, "record_take", None)
    if not args.output and not record_take:
        raise InputError("a headless capture needs -o OUT (.trc or .csv) or --record-take", "-o")
    if bool(args.synthetic) == bool(args.take):
        raise InputError("give exactly one of --synthetic or --take DIR", "--headless")
    core = MocapCore.instance()
    settings = load_settings(args.settings) if args.settings else core.settings()
    core.apply_settings(settings)
    out = Path(args.output) if args.output else None
    take_stats = None
    try:
        if args.synthetic:
            duration = 10.0 if args.duration is None else args.duration
            if not duration > 0:
                raise InputError(f"{duration} s: must be positive", "--duration")
            cameras = args.cameras if args.cameras is not None else settings.synthetic.cameras
            fps = args.fps if args.fps is not None else settings.synthetic.fps
            scene = args.scene or settings.synthetic.scene
            if cameras < 1:
                raise InputError(f"{cameras} cameras: need at least 1", "--cameras")
            if not fps > 0:
                raise InputError(f"{fps}: must be positive", "--fps")
            core.use_synthetic_rig(cameras, scene, fps, realtime=True)
            frames = max(1, round(duration * fps))
            if record_take:
                core.start_take_recording(
                    record_take, image_format=args.take_format, max_frames=frames
                )
            if out is not None:
                core.start_recording(
                    out, [out.suffix.lstrip(".").lower() or "trc"], max_frames=frames
                )
            core.start()
            _wait(core, frames, timeout_s=duration * 3 + 30)
        else:
            core.open_take(args.take, realtime=False)
            if core.calibration is None:
                raise InputError("has no calibration.json (calibrate the take first)", args.take)
            total = core.frame_count or 0
            core.start(playing=False)
            if record_take:
                core.start_take_recording(
                    record_take, image_format=args.take_format, max_frames=max(total, 1)
                )
            if out is not None:
                core.start_recording(out, [out.suffix.lstrip(".").lower() or "trc"])
            core.play()
            _wait(core, total, timeout_s=None)
        path = core.recording_path or (str(out) if out is not None else None)
        core.stop_recording()
        take_stats = core.stop_take_recording()
        if take_stats is None and core.take_recorder is not None:
            take_stats = core.take_recorder.close()  # finished by itself: wait for it
        frames_written = core.recorded_frames
        elapsed = core.capture_time_s
        dropped = sum(
            s.dropped for s in (core.latest_camera(c) for c in core.camera_ids) if s is not None
        )
    finally:
        MocapCore.reset_instance()
    fps_measured = (frames_written - 1) / elapsed if elapsed > 0 and frames_written > 1 else 0.0
    if path is not None:
        print(path)
        print(f"{frames_written} frames, {dropped} dropped, {fps_measured:.1f} fps")
    if take_stats is not None:
        print(take_stats.path)
        print(
            f"take: {take_stats.frame_count} frames, {take_stats.total_frames} files, "
            f"{take_stats.total_dropped} dropped by the writer"
        )
    return 0


def _wait(core: object, frames: int, *, timeout_s: float | None) -> None:
    """Until the recording has finished (``frames`` written or the take ended)."""
    start = time.monotonic()
    last = 0.0
    while core.recording_path is not None or core.is_recording_take:  # type: ignore[attr-defined]
        now = time.monotonic()
        if timeout_s is not None and now - start > timeout_s:
            raise RuntimeError(f"capture did not finish within {timeout_s:.0f} s")
        if now - last >= 1.0:
            last = now
            done = core.recorded_frames  # type: ignore[attr-defined]
            recorder = core.take_recorder  # type: ignore[attr-defined]
            if core.recording_path is None and recorder is not None:  # type: ignore[attr-defined]
                done = recorder.frames_seen()
            print(f"capture: {done}/{frames} frames", file=sys.stderr, flush=True)
        time.sleep(0.02)

"""Headless capture: ``openmocap-studio --headless (--synthetic | --take DIR) -o OUT``.

Runs the studio's runtime (MocapCore and its threads) with no widgets and no
Qt event loop (the runtime's threads are plain Python threads; its QObject
needs no QCoreApplication), so it works on a machine without a display.

:class:`ScriptedCapture` is "record N frame sets, then summarise", shared by this
headless capture and the studio window run with ``--duration S -o OUT`` or
``--take DIR -o OUT`` (gui/app.py), so both stop by themselves and print the same
lines (spec §6): the recording's path, the raw take's path and counts when
``--record-take`` is given, and the summary line ``"<N> frames, <D> dropped, <F>
fps"`` last. Progress goes to stderr.

This module is imported to build the command line: it imports nothing heavy.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path
from typing import Any, TextIO

from openmocap_studio.commands.params_options import add_detector_options, detector_from_args
from openmocap_studio.errors import InputError

#: A synthetic capture of S seconds that has not finished after 3 S + this is stuck, s.
TIMEOUT_MARGIN_S = 30.0
#: Default duration of a headless synthetic capture, s.
DEFAULT_DURATION_S = 10.0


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
    add_detector_options(parser.add_argument_group("detector options (spec §6)"))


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


def apply_detector_options(core: Any, args: argparse.Namespace) -> None:
    """The DETECTOR OPTIONS given on the command line, over the settings file's
    (for this run: a window run saves what the panel shows on exit)."""
    name, given = detector_from_args(args)
    if name is not None and name != core.current_stage("detector"):
        core.set_stage("detector", name)
    if given:
        core.update_params("detector", **given)


def is_scripted(args: argparse.Namespace) -> bool:
    """The command line asks for a capture that ends by itself (spec §6): something to
    record (``-o`` or ``--record-take``) and ``--duration``, a take to replay once or
    camera nodes (``--hub``)."""
    records = bool(getattr(args, "output", None) or getattr(args, "record_take", None))
    once = getattr(args, "duration", None) is not None or bool(getattr(args, "take", None))
    once = once or bool(getattr(args, "hub", None))  # until every node sent its last frame
    return records and once


@dataclasses.dataclass
class CaptureSummary:
    """What a :class:`ScriptedCapture` wrote.

    Attributes:
        path: the recording's (first) file, or None when only a raw take was recorded.
        frames: frame sets written to it.
        dropped: camera frames dropped (by the cameras and by the frame-set assembly).
        fps: frame sets per second, measured from the first to the last one written.
        take: the raw take's RecorderStats (``--record-take``), or None.
    """

    path: str | None
    frames: int
    dropped: int
    fps: float
    take: Any = None
    #: Share of camera frames dropped because the machine did not keep up, or None.
    overloaded_share: float | None = None

    @property
    def line(self) -> str:
        """The summary line of spec §6."""
        return f"{self.frames} frames, {self.dropped} dropped, {self.fps:.1f} fps"

    def lines(self) -> list[str]:
        """Everything for stdout, the summary line last (it is only there when a
        recording was asked for: a raw take alone ends with its own counts)."""
        out = [self.path] if self.path is not None else []
        take = self.take
        if take is not None:
            out += [
                str(take.path),
                f"take: {take.frame_count} frames, {take.total_frames} files, "
                f"{take.total_dropped} dropped by the writer",
            ]
        if self.overloaded_share is not None:
            out.append(
                f"overloaded: {100 * self.overloaded_share:.1f} % of camera frames dropped "
                "(the machine did not keep up)"
            )
        if self.path is not None:
            out.append(self.line)
        return out

    def print(self, stream: TextIO | None = None) -> None:
        stream = stream or sys.stdout
        for line in self.lines():
            print(line, file=stream)
        stream.flush()


class ScriptedCapture:
    """Record N frame sets from the core's source (and / or its raw frames into a take
    folder), then summarise: ``start``, ``poll`` until it returns True, ``finish``.

    N is ``--duration`` seconds at the source's rate (default 10 s on a synthetic
    rig); a take is replayed once from its first frame (or for ``--duration`` s of
    it). The recordings finish by themselves after N frame sets (the runtime's
    ``max_frames``), or at the end of the take.

    Args:
        core: a MocapCore with its source opened (started or not).
        output: the recording (.trc or .csv), or None.
        record_take: a take folder for the raw frames, or None.
        take_format: "png" or "pgm".
        duration_s: seconds to record, or None (a take: all of it).
    """

    def __init__(
        self,
        core: Any,
        *,
        output: str | Path | None,
        record_take: str | Path | None = None,
        take_format: str = "png",
        duration_s: float | None = None,
    ) -> None:
        if output is None and record_take is None:
            raise InputError("nothing to record: give -o OUT (.trc or .csv) or --record-take", "-o")
        if duration_s is not None and not duration_s > 0:
            raise InputError(f"{duration_s} s: must be positive", "--duration")
        self.core = core
        self.output = Path(output) if output is not None else None
        self.record_take = record_take
        self.take_format = take_format
        fps = float(core.fps or 0.0)
        count = core.frame_count  # None: a live (synthetic) source
        # Camera nodes with no --duration: until every node sent its last frame.
        self.until_ended = bool(getattr(core, "is_hub", False)) and duration_s is None
        self.frames: int | None
        if self.until_ended:
            self.frames = None
            self.timeout_s = None
        elif count is None:
            duration_s = DEFAULT_DURATION_S if duration_s is None else duration_s
            self.frames = max(1, round(duration_s * fps))
            self.timeout_s: float | None = duration_s * 3 + TIMEOUT_MARGIN_S
        else:
            self.frames = max(int(count), 1)
            if duration_s is not None:
                self.frames = max(1, min(self.frames, round(duration_s * fps)))
            self.timeout_s = None  # a take replays at its own pace, as long as it takes
        self._replay = count is not None
        self._started: float | None = None
        self._last_progress = 0.0

    @classmethod
    def from_args(cls, core: Any, args: argparse.Namespace) -> ScriptedCapture:
        return cls(
            core,
            output=getattr(args, "output", None),
            record_take=getattr(args, "record_take", None),
            take_format=getattr(args, "take_format", None) or "png",
            duration_s=getattr(args, "duration", None),
        )

    def start(self) -> None:
        """Arm the recordings and, for a take, playback: call it before ``core.start()``,
        so that they begin with the source's first frame (a take shows frame 0 as soon
        as it starts)."""
        core = self.core
        if core.calibration is None:  # the core would not start: leave no files behind
            raise InputError("the source has no calibration (calibrate it first)")
        if self.record_take is not None:
            core.start_take_recording(
                self.record_take, image_format=self.take_format, max_frames=self.frames
            )
        if self.output is not None:
            fmt = self.output.suffix.lstrip(".").lower() or "trc"
            core.start_recording(self.output, [fmt], max_frames=self.frames)
        if self._replay:
            core.play()
        self._started = time.monotonic()

    @property
    def frames_done(self) -> int:
        """Frame sets recorded so far."""
        core = self.core
        recorder = core.take_recorder
        if core.recording_path is None and core.is_recording_take and recorder is not None:
            return recorder.frames_seen()
        return core.recorded_frames

    @property
    def finished(self) -> bool:
        """Every recording has finished (N frame sets written, or the take ended;
        camera nodes: every node ended and the last frame set was written)."""
        core = self.core
        if self.until_ended and core.cameras_ended:
            core.stop_recording()
            core.stop_take_recording()
        return core.recording_path is None and not core.is_recording_take

    def poll(self, progress: TextIO | None = None) -> bool:
        """True once finished; prints the progress (stderr) about once a second.
        RuntimeError when a live capture takes far longer than it should."""
        if self.finished:
            return True
        now = time.monotonic()
        started = self._started if self._started is not None else now
        if self.timeout_s is not None and now - started > self.timeout_s:
            raise RuntimeError(f"capture did not finish within {self.timeout_s:.0f} s")
        if now - self._last_progress >= 1.0:
            self._last_progress = now
            stream = progress or sys.stderr
            total = "?" if self.frames is None else self.frames
            print(f"capture: {self.frames_done}/{total} frames", file=stream, flush=True)
        return False

    def wait(self, interval_s: float = 0.02) -> None:
        """Poll until finished (a script's loop; the window polls on a QTimer)."""
        while not self.poll():
            time.sleep(interval_s)

    def finish(self) -> CaptureSummary:
        """Stop what still records, wait for the raw take's writers, and count. Call it
        while the core still runs: a stopped core no longer counts the frames its
        capture thread left out."""
        core = self.core
        path = core.recording_path or (str(self.output) if self.output is not None else None)
        core.stop_recording()
        take_stats = core.stop_take_recording()
        if take_stats is None and self.record_take is not None and core.take_recorder is not None:
            take_stats = core.take_recorder.close()  # finished by itself: wait for it
        frames = core.recorded_frames
        elapsed = core.capture_time_s
        dropped = sum(
            s.dropped for s in (core.latest_camera(c) for c in core.camera_ids) if s is not None
        )
        fps = (frames - 1) / elapsed if elapsed > 0 and frames > 1 else 0.0
        overloaded = core.dropped_share if getattr(core, "was_overloaded", False) else None
        return CaptureSummary(path, frames, dropped, fps, take_stats, overloaded)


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
        capture = ScriptedCapture.from_args(core, args)
        capture.start()  # before the core: recorded from the first frame
        core.start()
        capture.wait()
        summary = capture.finish()
    finally:
        MocapCore.reset_instance()
    summary.print()
    return 0

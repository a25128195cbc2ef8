"""A capture that ends by itself: record N frame sets (or a take, or until every
camera node ended), then summarise (spec §6).

:class:`ScriptedCapture` is shared by the headless capture (commands/capture.py)
and the studio window run with ``--duration S -o OUT``, ``--take DIR -o OUT`` or
``--hub ADDR -o OUT`` (gui/app.py), so both stop by themselves and print the same
lines: the recording's path, the raw take's path and counts when
``--record-take`` is given, and the summary line ``"<N> frames, <D> dropped, <F>
fps"`` last. Progress goes to stderr. Light: standard library only.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path
from typing import Any, TextIO

from openmocap_studio.errors import InputError

#: A synthetic capture of S seconds that has not finished after 3 S + this is stuck, s.
TIMEOUT_MARGIN_S = 30.0
#: Default duration of a headless synthetic capture, s.
DEFAULT_DURATION_S = 10.0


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
        self._ended_once = False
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
        if self.until_ended:
            # Twice in a row, a poll apart: the capture thread may hold the last
            # reports between its inbox and its frame sets for an instant.
            ended = core.cameras_ended
            if ended and self._ended_once:
                core.stop_recording()
                core.stop_take_recording()
            self._ended_once = ended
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

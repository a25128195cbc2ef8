"""Outputs: recordings (TRC / CSV / C3D), the OSC stream, raw take recordings.

One part of :class:`~openmocap_studio.runtime.core.MocapCore` (a mixin: the
façade combines them; they share its state, documented in ``MocapCore.__init__``).
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Sequence
from concurrent.futures import TimeoutError as FutureTimeout
from os import PathLike
from pathlib import Path
from typing import Any

from openmocap_studio.errors import InputError
from openmocap_studio.model.labels import InitialLabels
from openmocap_studio.runtime.capture_controller import (
    Recording,
    recording_paths,
)
from openmocap_studio.runtime.core.session import (
    CoreState,
)


class OutputsMixin:
    """Recordings, the OSC stream and raw take recordings."""

    def _on_recording_finished(self, path: str, frames: int) -> None:
        if self._capture is not None:
            self._set_state(CoreState.LIVE)
        self.recordingFinished.emit(path, frames)

    def _on_take_done(self, recorder: Any) -> None:
        """The raw recording reached its frame count (capture thread): finish it on
        a helper thread, so the capture thread does not wait for the pool."""
        closer = threading.Thread(
            target=self._finish_take, args=(recorder,), name="TakeRecorder-close", daemon=True
        )
        self._take_closers.append(closer)
        closer.start()

    def _finish_take(self, recorder: Any, labels: InitialLabels | None = None) -> Any:
        with self._take_lock:  # the capture thread's closer and stop may race
            mine = recorder is self._take_recorder and self._take_active
            if mine:
                self._take_active = False
        if not mine:
            return recorder.close()  # idempotent: waits for the other closer
        self._write_detector_settings(recorder)
        if labels is None and recorder.labels is None and self._capture is not None:
            # Named by the labeller, not clicks: the labels the trackers hold now (a
            # labels file may name any frame of the take: spec §3).
            current = self.current_labels()
            if any(current.cameras.values()):
                labels = current
        self._write_marker_set(recorder)
        stats = recorder.close(labels, self._session_names())
        if stats.error:
            self.error.emit(stats.error)
        self.takeRecordingFinished.emit(str(stats.path), stats.total_frames)
        return stats

    def start_recording(
        self,
        path: str | PathLike[str],
        formats: Sequence[str] = ("trc",),
        *,
        max_frames: int | None = None,
    ) -> None:
        """Write every frame set from now on to one file per format (``take.trc`` with
        ("trc", "csv") → take.trc, take.csv), with the session's names (the labelled
        ones; the chooser's when nothing is labelled yet). A paused take starts with
        the frame shown. ``max_frames``: finish by itself after that many frames.
        InputError for a bad path or format."""
        from openmocap_studio.io.output_writer import WRITERS
        from openmocap_studio.io.writers import _load_writers, writer_for_path

        src = self._source
        if src is None:
            raise InputError("no source to record")
        if not formats:
            raise InputError("no output format given", "formats")
        _load_writers()
        known = [WRITERS.get(n).extension.lstrip(".") for n in WRITERS]
        paths = recording_paths(path, [str(f).lower().lstrip(".") for f in formats], known)
        writers = [writer_for_path(p) for p in paths]
        names = self._session_names() or list(self._names)
        units = src.calibration.units if src.calibration else "mm"
        opened = []
        try:
            for writer, p in zip(writers, paths, strict=True):
                writer.open(p, names, src.fps, units)
                opened.append(writer)
        except BaseException:
            for w in opened:
                w.close()
            raise
        self.stop_recording()
        rec = Recording(str(paths[0]), writers, max_frames)
        self._last_recording = rec
        if self._capture is not None:
            self._call(lambda c: c.start_recording(rec, include_latest=src.lockstep))
            self._set_state(CoreState.RECORDING)
        else:
            self._pending_recording = rec

    def start_stream(self, target: str = "127.0.0.1:9000") -> None:
        """Send every frame set over OSC to ``HOST:PORT`` (docs/streaming.md) until
        :meth:`stop_stream`; the names are the session's at the start. InputError for
        a bad address."""
        from openmocap_studio.io.osc_stream import OscStreamWriter

        src = self._source
        if src is None:
            raise InputError("no source to stream")
        stream = OscStreamWriter()
        stream.open(target, self._session_names() or list(self._names), src.fps)
        self.stop_stream()
        self._stream = stream
        self._stream_target = target
        if self._capture is not None:
            self._call(lambda c: c.set_stream(stream))

    def stop_stream(self) -> None:
        """Stop the OSC stream (idempotent)."""
        stream = getattr(self, "_stream", None)
        self._stream = None
        self._stream_target = None
        if stream is None:
            return
        if self._capture is not None:
            self._call(lambda c: c.set_stream(None))
        stream.close()

    @property
    def stream_target(self) -> str | None:
        """``HOST:PORT`` being streamed to, or None."""
        return getattr(self, "_stream_target", None)

    def stop_recording(self) -> str | None:
        """Finalise the recording; returns its path (None when not recording)."""
        if self._pending_recording is not None:
            rec, self._pending_recording = self._pending_recording, None
            for w in rec.writers:
                w.close()
            self.recordingFinished.emit(rec.path, rec.frames)
            return rec.path
        if self._capture is None:
            return None
        done = self._call(lambda c: c.finish_recording())
        if self._capture is not None:
            self._set_state(CoreState.LIVE)
        return done[0] if done else None

    def start_take_recording(
        self,
        path: str | PathLike[str],
        *,
        image_format: str = "png",
        max_frames: int | None = None,
        overwrite: bool = False,
        workers: int = 2,
    ) -> None:
        """Record the raw camera frames (and their POIs, timestamps, the calibration
        and the labels) into the take folder ``path`` from the next frame on
        (:mod:`~openmocap_studio.runtime.take_recorder`). ``max_frames``: finish
        by itself after that many frames. InputError for a bad folder."""
        from openmocap_studio.runtime.take_recorder import TakeRecorder

        src = self._source
        if src is None:
            raise InputError("no source to record")
        self.stop_take_recording()
        recorder = TakeRecorder(
            path,
            src.fps,
            [(c.camera_id, *c.resolution) for c in src.cameras],
            image_format=image_format,
            workers=workers,
            max_frames=max_frames,
            calibration=src.calibration,
            labels=self._initial_labels,
            overwrite=overwrite,
            on_error=self.error.emit,
        )
        self._take_recorder, self._take_active = recorder, True
        self._write_detector_settings(recorder)
        if self._capture is not None:
            self._call(lambda c: c.set_take_recorder(recorder))

    def _write_detector_settings(self, recorder: Any) -> None:
        """The take's detector.json: what the cameras detect with (written when the
        recording starts, and again when it ends: live automatic settings may have
        settled meanwhile)."""
        from openmocap_studio.io.detector_settings_file import write_detector_settings

        try:
            write_detector_settings(recorder.path, self.recorded_detector())
        except OSError as exc:
            self.error.emit(f"{recorder.path}: could not write the detector settings: {exc}")

    def _write_marker_set(self, recorder: Any) -> None:
        """The marker set in use travels with the take (``markerset.json``), for
        ``process --markerset``."""
        marker_set = getattr(self, "_marker_set", None)
        if marker_set is None:
            return
        from openmocap_studio.io.markerset_file import write_marker_set

        try:
            write_marker_set(marker_set, Path(recorder.path) / "markerset.json")
        except (InputError, OSError) as exc:
            self.error.emit(f"{recorder.path}: could not write the marker set: {exc}")

    def stop_take_recording(self) -> Any:
        """Finish the raw recording (waits for the writer pool); its
        :class:`~openmocap_studio.runtime.take_recorder.RecorderStats`, or None
        when none was running."""
        recorder = self._take_recorder
        if recorder is None or not self._take_active:
            return None
        if self._capture is not None:
            with contextlib.suppress(FutureTimeout, RuntimeError):
                self._call(lambda c: c.set_take_recorder(None))
        labels = self._initial_labels
        origin = recorder.origin
        if self._capture is not None and (labels is None or (origin or 0) > labels.frame):
            labels = self.current_labels() if self.names else labels
        return self._finish_take(recorder, labels)

    @property
    def take_recorder(self) -> Any:
        """The raw TakeRecorder of the current (or last) take recording, or None."""
        return self._take_recorder

    def take_stats(self) -> Any:
        """The counts of the current (or last) raw take recording
        (:class:`~openmocap_studio.runtime.take_recorder.RecorderStats`), or None."""
        recorder = self._take_recorder
        return recorder.stats() if recorder is not None else None

    @property
    def is_recording_take(self) -> bool:
        return self._take_active

    @property
    def recording_path(self) -> str | None:
        if self._pending_recording is not None:
            return self._pending_recording.path
        rec = self._capture.recording if self._capture is not None else None
        return rec.path if rec is not None else None

    @property
    def recorded_frames(self) -> int:
        """Frames written by the current (or last) recording."""
        return self._last_recording.frames if self._last_recording else 0

    @property
    def capture_time_s(self) -> float:
        """Wall time from the first to the last frame recorded (current or last), s."""
        return self._last_recording.capture_time_s if self._last_recording else 0.0

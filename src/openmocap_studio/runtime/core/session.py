"""Session: the threads of a run (start / stop / rewind), playback, and what the workers publish.

One part of :class:`~openmocap_studio.runtime.core.MocapCore` (a mixin: the
façade combines them; they share its state, documented in ``MocapCore.__init__``).
"""

from __future__ import annotations

import contextlib
import dataclasses
import enum
import gc
import sys
import threading
import time
from concurrent.futures import TimeoutError as FutureTimeout
from typing import Any

from openmocap_studio.errors import InputError
from openmocap_studio.pipeline.runner import (
    CaptureStage,
    warm_up,
)
from openmocap_studio.runtime.capture_controller import (
    CaptureController,
    LockstepSource,
)
from openmocap_studio.runtime.snapshots import CameraSnapshot, FrameSetSnapshot
from openmocap_studio.runtime.video_controller import VideoController

#: How long a call into a worker thread may take before it is given up, s.
CALL_TIMEOUT_S = 3.0
#: Lockstep: how long a frame set waits for a camera that does not answer, s.
LOCKSTEP_BUDGET_S = 1.0
#: How long a seek waits for its frame to be shown (a camera that does not answer
#: is waited for LOCKSTEP_BUDGET_S), s.
SEEK_TIMEOUT_S = CALL_TIMEOUT_S + LOCKSTEP_BUDGET_S
#: Free-running: the latency budget is this many frame periods, at least MIN s.
#: It only delays frame sets when a camera goes silent (once: it is then not
#: waited for until it reports again); a healthy frame set leaves when complete.
#: Generous, because a first-time numba compile holds the GIL for ~100 ms.
BUDGET_PERIODS = 10.0
MIN_BUDGET_S = 0.25
#: Free-running: a camera waits before its next read while the capture thread has
#: more than this many reports per camera queued.
MAX_QUEUED_PER_CAMERA = 4
#: GIL switch interval while the studio runs, s (Python's default is 5 ms).
SWITCH_INTERVAL_S = 0.001
#: playbackChanged is emitted at most this often while playing, Hz.
PLAYBACK_SIGNAL_HZ = 10.0


class CoreState(enum.Enum):
    IDLE = "idle"
    LIVE = "live"
    RECORDING = "recording"


class SessionMixin:
    """The run: a VideoController thread per camera and the CaptureController thread."""

    @property
    def cameras_ended(self) -> bool:
        """Every camera of a running source has ended (a replayed take's last frame,
        every node's ``end``) and the capture thread has nothing left to do."""
        if self._capture is None or not self._vcs:
            return False
        if any(vc.status != "ended" for vc in self._vcs.values()):
            return False
        return self._capture.drained

    @property
    def state(self) -> CoreState:
        return self._state

    @property
    def is_running(self) -> bool:
        return self._capture is not None

    def _set_state(self, state: CoreState) -> None:
        with self._state_lock:
            changed = state is not self._state
            self._state = state
        if changed:
            self.stateChanged.emit(state.value)

    def start(self, *, playing: bool | None = None) -> None:
        """Start the camera threads and the capture thread (state LIVE). ``playing``:
        None = the source's default (live rigs play, takes open paused on their
        first frame)."""
        if self.is_running:
            return
        src = self._source
        if src is None:
            raise InputError("no source: use a synthetic rig or open a take first")
        if src.calibration is None:
            raise InputError("the source has no calibration (calibrate it, or load one)")
        ps = self._pipeline_settings()
        # Compiled kernels loaded (or compiled, the first time on a machine) now, not
        # on the capture thread while the cameras run.
        warm_up(src.calibration, ps)
        play = self._playing_default if playing is None else bool(playing)
        clicks = self._clicks()

        def rewind() -> CaptureStage:
            fresh = self._pipeline_settings()
            # On the capture thread, which runs the trackers; the lock keeps a click
            # from the GUI off the stage being replaced.
            for cam in src.cameras:
                vc = self._vcs.get(cam.camera_id)
                if vc is not None:
                    stage = self._camera_stage(cam, fresh)
                    with vc.tracker_lock:
                        vc.stage = stage
            return self._capture_stage(fresh)

        lockstep = None
        if src.lockstep:
            lockstep = LockstepSource(
                frame_count=src.frame_count,
                fps=src.fps,
                time_of=src.time_of,
                realtime=src.realtime,
                initial_clicks=clicks,
                rewind=rewind,
            )
        period = 1.0 / src.fps
        paced = all(getattr(c, "paced", True) for c in src.cameras)
        budget = max(BUDGET_PERIODS * period, MIN_BUDGET_S)
        if src.lockstep or not paced:
            # A source that delivers when asked is never late, only slow to read.
            budget = LOCKSTEP_BUDGET_S

        def labeller() -> Any:
            return ps.make_labeller(
                src.calibration, self._session_names(), getattr(self, "_marker_set", None)
            )

        capture = CaptureController(
            self._capture_stage(ps),
            [cam.camera_id for cam in src.cameras],
            budget_s=budget,
            lockstep=lockstep,
            sync=src.sync,
            period_s=period,
            on_frame_set=self._on_frame_set,
            on_recording_finished=self._on_recording_finished,
            on_status=self._on_camera_status,
            on_error=self.error.emit,
            on_playback=self.playbackChanged.emit,
            on_take_done=self._on_take_done,
            playing=play,
            position=self._start_position,
            labeller=labeller,
        )
        capture.loop = self._loop
        capture.leave_out_when_behind = paced
        if clicks is not None and not src.lockstep:
            capture.schedule_clicks(*clicks)
        backlog = MAX_QUEUED_PER_CAMERA * len(src.cameras)

        def busy() -> bool:
            return capture.backlog() > backlog

        barrier = None if src.lockstep else threading.Barrier(len(src.cameras))
        vcs = {
            cam.camera_id: VideoController(
                cam,
                self._camera_stage(cam, ps),
                report=capture.report,
                # Cameras that can wait are read no faster than the capture processes
                # them; live ones cannot: the capture leaves out whole frame sets.
                busy=None if src.lockstep or paced else busy,
                on_status=capture.camera_status,
                lockstep=src.lockstep,
                playing=play,
                start_barrier=barrier,
                catch_up=src.catch_up and not src.lockstep,
            )
            for cam in src.cameras
        }
        capture.attach(vcs)
        self._vcs, self._capture = vcs, capture
        if getattr(self, "_stream", None) is not None:
            capture.set_stream(self._stream)
        if self._pending_recording is not None:
            # Before the thread starts: its first frame set is recorded.
            pending, self._pending_recording = self._pending_recording, None
            capture.start_recording(pending, include_latest=False)
        if self._take_active:
            capture.set_take_recorder(self._take_recorder)
        # Everything allocated so far (modules, the rig, the window) lives as long as
        # the studio: keep it out of every later garbage collection. A full
        # collection of that heap holds the interpreter for ~40-60 ms, which stalls
        # every camera several frame periods; what the capture allocates from now on
        # is young and cheap to scan.
        gc.collect()
        gc.freeze()
        if sys.getswitchinterval() > SWITCH_INTERVAL_S:
            # The default 5 ms GIL slice would hold a camera's frame behind another
            # thread's work for several frame periods.
            sys.setswitchinterval(SWITCH_INTERVAL_S)
        for vc in vcs.values():
            vc.start()
        capture.start()
        self._set_state(CoreState.RECORDING if capture.recording else CoreState.LIVE)
        self.playbackChanged.emit()

    def stop(self) -> None:
        """Stop and join every thread (state IDLE); finishes a recording. Idempotent."""
        capture, vcs = self._capture, list(self._vcs.values())
        if capture is not None:
            capture.request_stop()
        for vc in vcs:
            vc.request_stop()
        stuck = []
        if capture is not None and not capture.join():
            stuck.append("capture")
        for vc in vcs:
            if not vc.join():
                stuck.append(vc.camera_id)
        if capture is not None:
            self._start_position = max(capture.position, 0)
        self._capture = None
        pending, self._pending_recording = self._pending_recording, None
        if pending is not None:
            for w in pending.writers:
                w.close()
            self.recordingFinished.emit(pending.path, 0)
        self.stop_take_recording()
        for closer in self._take_closers:
            closer.join()
        self._take_closers = []
        if stuck:
            self.error.emit(f"thread(s) did not stop: {', '.join(stuck)}")
        self._set_state(CoreState.IDLE)

    def _on_frame_set(self, snap: FrameSetSnapshot) -> None:
        now = time.perf_counter()
        if now - self._last_playback_emit >= 1.0 / PLAYBACK_SIGNAL_HZ:
            self._last_playback_emit = now
            self.playbackChanged.emit()

    def _on_camera_status(self, camera_id: str, status: str, message: str) -> None:
        if status in ("lost", "bad-frame"):
            self.error.emit(message)

    def _call(self, fn: Any, timeout: float = CALL_TIMEOUT_S) -> Any:
        """Run ``fn(capture)`` on the capture thread and wait for it."""
        assert self._capture is not None
        return self._capture.call(fn).result(timeout)

    def play(self) -> None:
        self._playing_default = True
        if self._capture is not None:
            self._call(lambda c: c.set_playing(True))
        self.playbackChanged.emit()

    def pause(self) -> None:
        self._playing_default = False
        if self._capture is not None:
            self._call(lambda c: c.set_playing(False))
        self.playbackChanged.emit()

    def step(self, frames: int = 1) -> None:
        self._playing_default = False
        if self._capture is not None:
            self._call(lambda c: c.step(frames))
        self.playbackChanged.emit()

    def seek(self, index: int) -> None:
        """Show frame ``index``. A take seeks at once (paused or not) and returns once
        the frame is shown: :attr:`position` is ``index`` and every camera's
        snapshot is of that frame, so a :meth:`step` asked next counts from there (a
        caller that read the position before the frame set was done used to count
        from the frame before the seek). Seeking to or before the frame of its
        labels restarts tracking there with them."""
        count = self.frame_count
        index = int(index)
        if index < 0 or (count is not None and index >= count):
            raise InputError(f"frame {index} is outside 0..{(count or 1) - 1}", "seek")
        if self._capture is not None:
            shown = self._call(lambda c: c.seek(index))
            if shown is not None:  # lockstep: one frame set, at most a camera's budget
                with contextlib.suppress(FutureTimeout):  # it still shows, later
                    shown.result(SEEK_TIMEOUT_S)
        else:
            self._start_position = index
        self.playbackChanged.emit()

    def set_loop(self, loop: bool) -> None:
        self._loop = bool(loop)
        if self._capture is not None:
            self._capture.loop = self._loop

    @property
    def loop(self) -> bool:
        return self._loop

    @property
    def position(self) -> int:
        """The index of the frame set shown (the last processed)."""
        if self._capture is not None and self._capture.position >= 0:
            return self._capture.position
        return self._start_position

    @property
    def frame_count(self) -> int | None:
        return self._source.frame_count if self._source else None

    @property
    def is_playing(self) -> bool:
        if self._capture is not None:
            return bool(self._capture.playing)
        return self._playing_default

    def latest_camera(self, camera_id: str) -> CameraSnapshot | None:
        vc = self._vcs.get(camera_id)
        snap = vc.snapshot() if vc is not None else None
        if snap is None:
            return None
        capture = self._capture
        skipped = capture.skipped(camera_id) if capture is not None else 0
        if skipped:
            snap = dataclasses.replace(snap, dropped=snap.dropped + skipped)
        return snap

    def latest_frame_set(self) -> FrameSetSnapshot | None:
        capture = self._capture
        return capture.latest() if capture is not None else None

    def stage_history(self, seconds: float = 5.0) -> list[FrameSetSnapshot]:
        capture = self._capture
        return capture.history(seconds) if capture is not None else []

    def frame_sets_after(self, count: int) -> tuple[int, list[FrameSetSnapshot]]:
        """``(frame sets published by this run so far, those after the first
        count)``, oldest first: for a reader that follows every frame set (the
        window's engine process). A new run counts from 0 again."""
        capture = self._capture
        return capture.history_after(count) if capture is not None else (0, [])

    @property
    def overloaded(self) -> bool:
        """The capture did not keep up with the cameras in the last seconds (they
        waited for it, dropping frames): the status bar and the summary say so."""
        capture = self._capture
        if capture is None:
            return False
        return capture.overloaded or any(vc.overloaded() for vc in self._vcs.values())

    @property
    def was_overloaded(self) -> bool:
        """At some point of this run the capture did not keep up (frame sets left
        out, or cameras that had to wait for it)."""
        capture = self._capture
        if capture is not None and capture.left_out > 0:
            return True
        return any(vc.waited_at > -float("inf") for vc in self._vcs.values())

    @property
    def dropped_share(self) -> float:
        """Camera frames lost over camera frames due so far (0..1), all cameras."""
        dropped = self.dropped_frames
        delivered = sum(vc.frames for vc in self._vcs.values())
        total = dropped + delivered
        return dropped / total if total else 0.0

    @property
    def dropped_frames(self) -> int:
        """Camera frames lost so far, all cameras (gaps in their frame numbers and
        frames that came too late for their frame set)."""
        return sum(vc.gaps + vc.skipped for vc in self._vcs.values())

    @property
    def frame_sets_processed(self) -> int:
        capture = self._capture
        return capture.frame_sets if capture is not None else 0

"""The capture thread: frame sets → tracking → 3D → feedback → recording → latest.

A plain :class:`threading.Thread` (see video_controller.py for why not QThread).
It runs the :class:`FrameSetEngine` (every camera's tracker with the hints of
the frame set's own index, the :class:`CaptureStage`, the repairs) — the same
code the offline ``process`` command runs — and the recording writers;
everything else reaches it as a command on its inbox, the same queue the
VideoControllers put their detected :class:`CameraReport` s on.

- Free-running: reports are grouped by :class:`FrameSetAssembler` (by index,
  or by timestamp), a frame set goes out when complete or after the latency
  budget. An engine slower than the cameras never lets a queue grow: paced
  (live) cameras go on, and when the backlog of ready frame sets has not shrunk
  for a while (runtime/backlog.py: a moment's slowness is worked off, not cut) the
  oldest are left out down to MAX_BACKLOG, *whole* (every camera's frame of that index,
  counted as dropped; the status says "overloaded") — a frame set with all its
  views costs labels far less than several with views missing; a source that can
  wait (a replayed take read free-running) is read no faster than it is
  processed instead. The 3D prediction is by frame index, so labels carry across.
- Lockstep: this thread is the clock. For frame i it sends ``process(i)`` to
  every live camera, waits for their POIs (a camera that does not answer within
  the budget is left out) and runs the engine: the order of
  ``MocapPipeline.process``, so the result equals the offline ``process``
  command byte for byte. Playback (play, pause, step, seek, loop, pacing at the
  take's rate) lives here.
"""

from __future__ import annotations

import collections
import dataclasses
import itertools
import logging
import queue
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Future
from pathlib import Path
from typing import Any

import numpy as np

from openmocap_studio.pipeline.capture import CaptureStage, FrameSetEngine
from openmocap_studio.runtime.backlog import MAX_BACKLOG, LagWatch, lag_limit_s
from openmocap_studio.runtime.frame_sets import CameraReport, FrameSet, FrameSetAssembler
from openmocap_studio.runtime.snapshots import FrameSetSnapshot
from openmocap_studio.runtime.video_controller import POLL_S, VideoController
from openmocap_studio.runtime.writer_queue import QueuedWriter

_log = logging.getLogger(__name__)

#: Frame sets kept for the diagnostics plot.
HISTORY_LENGTH = 6000


@dataclasses.dataclass
class Recording:
    """Writers of one recording and what was written."""

    path: str
    writers: list[Any]
    max_frames: int | None = None
    frames: int = 0
    first_index: int = 0
    first_wall: float | None = None
    last_wall: float | None = None

    @property
    def capture_time_s(self) -> float:
        if self.first_wall is None or self.last_wall is None:
            return 0.0
        return self.last_wall - self.first_wall


@dataclasses.dataclass
class _Status:
    camera_id: str
    status: str
    message: str


@dataclasses.dataclass
class _Call:
    fn: Callable[[CaptureController], Any]
    future: Future


_STOP = object()

#: "Overloaded" is shown for this long after frames were lost to it, s.
OVERLOAD_HOLD_S = 2.0
#: The start of a run counts as catching up for this long at most, s.
START_GRACE_S = 0.2
#: After frame sets went out late (a camera stalled), nothing is left out until the
#: backlog is worked off, or for this long at most, s.
CATCH_UP_S = 1.0


@dataclasses.dataclass
class LockstepSource:
    """What the capture thread needs to drive a seekable source.

    Attributes:
        frame_count: frames of the take (None: endless, a synthetic rig).
        fps: nominal rate (pacing and frame times).
        time_of: frame index → frame-set time, s.
        realtime: pace playback at ``fps`` (else as fast as it goes).
        initial_clicks: ``(frame, {camera: [(name, x, y)]})`` applied at that frame;
            seeking to or before it restarts tracking and applies them again.
        rewind: called on the capture thread before a restart: returns a fresh
            CaptureStage and queues fresh CameraStages to the cameras.
    """

    frame_count: int | None
    fps: float
    time_of: Callable[[int], float]
    realtime: bool = False
    initial_clicks: tuple[int, Mapping[str, Sequence[tuple[str, float, float]]]] | None = None
    rewind: Callable[[], CaptureStage] | None = None


class CaptureController:
    """The capture thread (see the module docstring).

    Args:
        stage: the CaptureStage.
        camera_ids: the rig's cameras (their VideoControllers come with
            :meth:`attach`, so they can be built with this controller as their sink).
        budget_s: latency budget of a frame set, s.
        lockstep: a :class:`LockstepSource`, or None for free-running cameras.
        sync: "index" or "timestamp" (free-running).
        period_s: frame period (timestamp sync).
        on_frame_set, on_recording_finished, on_status: callbacks, called on this
            thread (the core turns them into signals).
        playing, position: initial playback state (lockstep).
    """

    def __init__(
        self,
        stage: CaptureStage,
        camera_ids: Sequence[str],
        *,
        budget_s: float,
        lockstep: LockstepSource | None = None,
        sync: str = "index",
        period_s: float | None = None,
        on_frame_set: Callable[[FrameSetSnapshot], None] | None = None,
        on_recording_finished: Callable[[str, int], None] | None = None,
        on_status: Callable[[str, str, str], None] | None = None,
        on_error: Callable[[str], None] | None = None,
        on_playback: Callable[[], None] | None = None,
        on_take_done: Callable[[Any], None] | None = None,
        playing: bool = True,
        position: int = 0,
        labeller: Callable[[], Any] | None = None,
    ) -> None:
        # A fresh labeller with every fresh engine (a rewind starts over).
        self._make_labeller = labeller
        self.engine = FrameSetEngine(stage, labeller() if labeller is not None else None)
        self._pose_solver = _pose_solver(self.engine, stage)
        if lockstep is not None and lockstep.initial_clicks is not None:
            self.engine.schedule_clicks(*lockstep.initial_clicks)
        self.cameras: dict[str, VideoController] = {}
        self.budget_s = float(budget_s)
        self.source = lockstep
        self.assembler = FrameSetAssembler(
            list(camera_ids), budget_s=budget_s, sync=sync, period_s=period_s
        )
        self.inbox: queue.Queue[Any] = queue.Queue()
        self._on_frame_set = on_frame_set
        self._on_recording_finished = on_recording_finished
        self._on_status = on_status
        self._on_error = on_error
        self._on_playback = on_playback
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._latest: FrameSetSnapshot | None = None
        self._history: collections.deque[FrameSetSnapshot] = collections.deque(
            maxlen=HISTORY_LENGTH
        )
        self._recording: Recording | None = None
        self._stream: Any = None  # a live stream sink (OSC), fed every frame set
        self._take: Any = None  # the raw TakeRecorder
        self._on_take_done = on_take_done
        self._gone: set[str] = set()
        #: Frame sets popped from the assembler and not yet processed (free-running).
        self._outstanding = 0
        self.frame_sets = 0
        #: Free-running: leave out the oldest frame sets when behind (paced cameras);
        #: else the cameras wait (see VideoController ``busy``).
        self.leave_out_when_behind = True
        #: Frame sets left out because the capture fell behind, and when it last was.
        self.left_out = 0
        self._left_out_at = -float("inf")
        self._catch_up_until = -float("inf")
        # A frame set this late (its first frame's age when it is ready) may mean behind.
        self._lag_limit_s = lag_limit_s(period_s)
        # Lockstep playback (this thread's state; the core asks through commands).
        self.playing = playing
        self.loop = False
        self.position = -1  # the last frame set processed
        self._steps = 0
        self._seek_to: int | None = position if lockstep is not None else None
        # Futures of the seeks asked for (resolved once their frame set is shown):
        # those not started yet, and the frame being shown for the last one started.
        self._seek_waiters: list[Future] = []
        self._seek_showing: tuple[int, list[Future]] | None = None
        self._pace_origin: tuple[float, int] | None = None
        self._thread = threading.Thread(target=self._run, name="CaptureController", daemon=True)

    # ------------------------------------------------------------ any thread
    def attach(self, cameras: Mapping[str, VideoController]) -> None:
        """The VideoControllers of ``camera_ids`` (before :meth:`start`): this thread
        sends them jobs and tracks their frames; it does not start or stop them."""
        if self._thread.ident is not None:
            raise RuntimeError("attach the cameras before the capture thread starts")
        self.cameras = dict(cameras)

    def backlog(self) -> int:
        """Reports and commands waiting on this thread's inbox (any thread)."""
        return self.inbox.qsize()

    def start(self) -> None:
        self._thread.start()

    def is_alive(self) -> bool:
        return self._thread.is_alive()

    def request_stop(self) -> None:
        self._stop.set()
        self.inbox.put(_STOP)

    def join(self, timeout: float = 5.0) -> bool:
        self._thread.join(timeout)
        return not self._thread.is_alive()

    def report(self, report: CameraReport) -> None:
        """A VideoController's result (called on the camera's thread)."""
        self.inbox.put(report)

    def camera_status(self, camera_id: str, status: str, message: str) -> None:
        """A camera was lost or ended (called on the camera's thread)."""
        self.inbox.put(_Status(camera_id, status, message))

    def call(self, fn: Callable[[CaptureController], Any]) -> Future:
        """Run ``fn(self)`` on the capture thread; the Future gets the result."""
        future: Future = Future()
        if not self._thread.is_alive() and self._thread.ident is not None:
            future.set_exception(RuntimeError("the capture thread has ended"))
            return future
        self.inbox.put(_Call(fn, future))
        return future

    def latest(self) -> FrameSetSnapshot | None:
        with self._lock:
            return self._latest

    def history(self, seconds: float) -> list[FrameSetSnapshot]:
        with self._lock:
            items = list(self._history)
        if not items:
            return []
        end = items[-1].time_s
        return [s for s in items if 0.0 <= end - s.time_s <= seconds]

    def history_after(self, count: int) -> tuple[int, list[FrameSetSnapshot]]:
        """``(frame sets so far, the ones published after the first count)``: what a
        reader that had ``count`` of them has not seen (the history's last part;
        cheaper than :meth:`history` for one that reads often)."""
        with self._lock:
            total = self.frame_sets
            new = min(max(total - count, 0), len(self._history))
            items = list(itertools.islice(reversed(self._history), new))
        items.reverse()
        return total, items

    @property
    def stage(self) -> CaptureStage:
        """The capture stage (reconstruction and its rules) of the engine."""
        return self.engine.capture

    def schedule_clicks(self, frame: int, clicks: Mapping[str, Sequence[tuple[str, float, float]]]):
        """Name POIs at each camera's first frame ``>= frame`` (capture thread)."""
        self.engine.schedule_clicks(frame, clicks)

    def skipped(self, camera_id: str) -> int:
        return self.assembler.skipped.get(camera_id, 0)

    @property
    def recording(self) -> Recording | None:
        return self._recording

    # --------------------------------------------------- capture-thread API
    # (called through ``call``; the core wraps them)
    def start_recording(self, recording: Recording, include_latest: bool) -> None:
        self.finish_recording()
        path = recording.path

        def behind(queued: int) -> None:
            self._error(f"{path}: the disk is slow, {queued} frame sets wait to be written")

        recording.writers = [QueuedWriter(w, on_behind=behind) for w in recording.writers]
        self._recording = recording
        latest = self._latest
        if include_latest and latest is not None:
            self._write(latest.reconstruction)

    def finish_recording(self) -> tuple[str, int] | None:
        rec = self._recording
        if rec is None:
            return None
        for writer in rec.writers:
            try:
                writer.close()  # writes what is queued first
            except Exception as exc:
                self._error(f"{rec.path}: recording stopped: {exc}")
        # Only now: "no recording" means the files are complete.
        self._recording = None
        if self._on_recording_finished is not None:
            self._on_recording_finished(rec.path, rec.frames)
        return rec.path, rec.frames

    def set_take_recorder(self, recorder: Any) -> None:
        """Feed every camera frame from now on to ``recorder`` (a
        :class:`~openmocap_studio.runtime.take_recorder.TakeRecorder`; None stops)."""
        self._take = recorder

    def _record_raw(self, report: CameraReport, slot: int) -> None:
        take = self._take
        if take is None or report.image is None:
            return
        take.add(report.camera_id, slot, report.image, report.time_s, report.pois)
        if take.done:
            self._take = None
            if self._on_take_done is not None:
                self._on_take_done(take)

    def set_playing(self, playing: bool) -> None:
        if self.source is None:
            for vc in self.cameras.values():
                vc.set_playing(playing)
        self.playing = playing
        self._steps = 0
        self._pace_origin = None

    def step(self, frames: int) -> None:
        self.playing = False
        if self.source is None:
            for vc in self.cameras.values():
                vc.set_playing(False)
                vc.step(frames)
        else:
            self._steps += max(0, int(frames))

    def seek(self, index: int) -> Future | None:
        """Show frame ``index`` next (steps not taken yet are dropped). Lockstep: returns
        a Future resolved once frame set ``index`` is shown (``position == index``, every
        camera's snapshot of that frame published), so a caller that waits for it
        sees the seek done before it asks for anything else (a step counts from it)."""
        if self.source is None:
            for vc in self.cameras.values():
                vc.submit(lambda v, i=index: v.camera.seek(i))
            self.assembler.reset()
            return None
        self._seek_to = int(index)
        self._steps = 0
        self._pace_origin = None
        shown: Future = Future()
        self._seek_waiters.append(shown)
        return shown

    def set_names(self, names: Sequence[str]) -> None:
        """The session's names (a name clicked live joins them; the labeller's stay)."""
        self.engine.set_names(names)

    def set_marker_set(self, marker_set: Any) -> bool:
        """On the capture thread (through :meth:`call`): the labeller fits this marker
        set and the poses of its rigid bodies are solved, from the next frame set on.
        False when the engine has no labeller."""
        applied = self.engine.set_marker_set(marker_set)
        self._pose_solver = _pose_solver(self.engine, self.engine.capture)
        return applied

    # ------------------------------------------------------- capture thread
    def _error(self, message: str) -> None:
        if self._on_error is not None:
            self._on_error(message)

    def _run(self) -> None:
        try:
            if self.source is not None:
                self._run_lockstep()
            else:
                self._run_free()
        except Exception as exc:
            _log.exception("capture thread failed")
            self._error(f"capture stopped: {exc!r}")
        finally:
            self.finish_recording()
            self._resolve_seeks(None)  # nobody must wait for a seek that will not be shown
            while True:  # nobody must wait for a call that will not run
                try:
                    item = self.inbox.get_nowait()
                except queue.Empty:
                    break
                if isinstance(item, _Call) and not item.future.done():
                    item.future.set_exception(RuntimeError("the capture thread has ended"))

    def _handle(self, item: Any, *, collecting: bool = False) -> CameraReport | None:
        """Apply one inbox item; returns a report to the caller when ``collecting``."""
        if item is _STOP:
            self._stop.set()
        elif isinstance(item, _Call):
            try:
                result = item.fn(self)
            except BaseException as exc:
                item.future.set_exception(exc)
            else:
                item.future.set_result(result)
        elif isinstance(item, _Status):
            if item.status == "ok":  # a lost camera was reopened
                self._gone.discard(item.camera_id)
                self.assembler.mark_back(item.camera_id)
            elif item.status in ("lost", "ended"):
                self._gone.add(item.camera_id)
                self.assembler.mark_gone(item.camera_id)
            if self._on_status is not None:
                self._on_status(item.camera_id, item.status, item.message)
        elif isinstance(item, CameraReport):
            if collecting:
                return item
            self._record_raw(item, self.assembler.slot(item))
            self.assembler.add(item)
        return None

    # ----------------------------------------------------------- free-running
    def _run_free(self) -> None:
        ready: collections.deque[FrameSet] = collections.deque()
        # The oldest ready frame set's age at the decisions with a backlog.
        lags = LagWatch(self._lag_limit_s)
        # The first frame sets of a run are slow (every thread starts at once): nothing
        # is left out for START_GRACE_S.
        grace_until = time.perf_counter() + START_GRACE_S
        while not self._stop.is_set():
            deadline = self.assembler.next_deadline()
            timeout = POLL_S
            if ready:
                timeout = 0.0  # frame sets to process: only take what has arrived
            elif deadline is not None:
                timeout = min(POLL_S, max(0.0, deadline - time.perf_counter()))
            try:
                item = self.inbox.get(timeout=timeout) if timeout > 0 else self.inbox.get_nowait()
            except queue.Empty:
                item = None
            if item is not None:
                self._outstanding = len(ready) + 1  # in hand: not drained
            while item is not None:  # everything that arrived, before deciding
                self._handle(item)
                try:
                    item = self.inbox.get_nowait()
                except queue.Empty:
                    item = None
            now = time.perf_counter()
            new = self.assembler.pop_ready(now)
            if any(fs.timed_out for fs in new):
                # These waited for a late camera: catching up is not falling behind
                # (until the backlog is worked off, for CATCH_UP_S at most).
                self._catch_up_until = now + CATCH_UP_S
            ready.extend(new)
            if len(ready) <= MAX_BACKLOG:
                self._catch_up_until = min(self._catch_up_until, now)
                lags.reset()
            elif lags.behind(now, now - ready[0].first_arrival) and (
                self.leave_out_when_behind and now >= max(self._catch_up_until, grace_until)
            ):
                # Behind: keep the newest few. Decided before every frame set, so a
                # gap stays short (a short gap costs far fewer labels than a long one).
                # A frame set with clicks due is never left out: they are where the
                # markers are at that frame.
                while len(ready) > MAX_BACKLOG:
                    fs = ready.popleft()
                    if self.engine.clicks_due(fs.index):
                        ready.appendleft(fs)
                        break
                    self._leave_out(fs)
            self._outstanding = len(ready)
            if not ready:
                continue
            fs = ready.popleft()
            self._outstanding = len(ready) + 1
            self._finish(fs, fs.time_s)
            self._outstanding = len(ready)

    @property
    def drained(self) -> bool:
        """Nothing left to do (any thread): no report or command queued, no frame
        set waiting for a camera, none ready or being processed."""
        return self.inbox.qsize() == 0 and not self.assembler.pending and not self._outstanding

    def _leave_out(self, fs: FrameSet) -> None:
        """The capture is behind: frame set ``fs`` is dropped whole (counted per camera)."""
        self.left_out += 1
        self._left_out_at = time.perf_counter()
        for cam in fs.reports:
            vc = self.cameras.get(cam)
            if vc is not None:
                vc.skipped += 1

    @property
    def overloaded(self) -> bool:
        """Frame sets were left out lately because the capture fell behind."""
        return time.perf_counter() - self._left_out_at < OVERLOAD_HOLD_S

    # --------------------------------------------------------------- lockstep
    def _next_index(self) -> int | None:
        src = self.source
        assert src is not None
        if self._seek_to is not None:
            index, self._seek_to = self._seek_to, None
            waiters, self._seek_waiters = self._seek_waiters, []
            if self._seek_showing is not None:  # superseded before it was shown
                waiters = self._seek_showing[1] + waiters
            self._seek_showing = (index, waiters)
            if self._recording is not None and index <= self.position:
                self.finish_recording()  # a file's frames only go forward
            if (
                src.initial_clicks is not None
                and src.rewind is not None
                and index <= src.initial_clicks[0]
            ):
                self.engine = FrameSetEngine(
                    src.rewind(), self._make_labeller() if self._make_labeller else None
                )
                self._pose_solver = _pose_solver(self.engine, self.engine.capture)
                self.engine.schedule_clicks(*src.initial_clicks)
            return index
        if not (self.playing or self._steps > 0):
            return None
        index = self.position + 1
        if src.frame_count is not None and index >= src.frame_count:
            looping = self.loop and src.frame_count > 0
            if not looping:
                # Stopped before the recording says it is finished (one state at a time).
                self.playing = False
                self._steps = 0
            if self._recording is not None:
                self.finish_recording()  # the take is over
            if looping:
                self._seek_to = 0
                self._pace_origin = None
                return self._next_index()
            if self._on_playback is not None:
                self._on_playback()
            return None
        if self._steps > 0:
            self._steps -= 1
        return index

    def _pace(self, index: int) -> bool:
        """Wait until frame ``index`` is due (realtime playback); False when a command
        changed the playback meanwhile (the caller re-decides)."""
        src = self.source
        assert src is not None
        if not (src.realtime and self.playing):
            return True
        now = time.perf_counter()
        if self._pace_origin is None:
            self._pace_origin = (now, index)
        due = self._pace_origin[0] + (index - self._pace_origin[1]) / src.fps
        while not self._stop.is_set():
            wait = due - time.perf_counter()
            if wait <= 0:
                return True
            try:
                item = self.inbox.get(timeout=min(wait, POLL_S))
            except queue.Empty:
                continue
            before = (self.playing, self._seek_to, self._steps)
            self._handle(item)
            if (self.playing, self._seek_to, self._steps) != before:
                return False
        return False

    def _run_lockstep(self) -> None:
        while not self._stop.is_set():
            # Apply every command queued so far before deciding what to do.
            while True:
                try:
                    item = self.inbox.get_nowait()
                except queue.Empty:
                    break
                self._handle(item)
            if self._stop.is_set():
                return
            index = self._next_index()
            if index is None:
                try:
                    item = self.inbox.get(timeout=POLL_S)
                except queue.Empty:
                    continue
                self._handle(item)
                continue
            if not self._pace(index):
                continue  # playback changed while waiting: decide again
            self._lockstep_frame(index)

    def _lockstep_frame(self, index: int) -> None:
        src = self.source
        assert src is not None
        live = [c for c, vc in self.cameras.items() if c not in self._gone and vc.is_alive()]
        for cam in live:
            self.cameras[cam].process(index)
        fs = FrameSet(index)
        waiting = set(live)
        deadline = time.perf_counter() + self.budget_s
        while waiting and not self._stop.is_set():
            timeout = deadline - time.perf_counter()
            if timeout <= 0:
                break
            try:
                item = self.inbox.get(timeout=min(timeout, POLL_S))
            except queue.Empty:
                continue
            report = self._handle(item, collecting=True)
            waiting -= self._gone
            if report is None:
                continue
            if report.index != index or report.camera_id not in waiting:
                self.assembler.skipped[report.camera_id] = (
                    self.assembler.skipped.get(report.camera_id, 0) + 1
                )
                continue
            waiting.discard(report.camera_id)
            self._record_raw(report, index)
            fs.reports[report.camera_id] = report
            fs.first_arrival = min(fs.first_arrival, report.arrival)
        for cam in waiting:  # late: this frame goes on without it
            self.assembler.skipped[cam] = self.assembler.skipped.get(cam, 0) + 1
        if self._stop.is_set():
            return
        self._finish(fs, src.time_of(index), lockstep=True)
        self.position = index  # after: the cameras' snapshots show it already
        self._resolve_seeks(index)

    def _resolve_seeks(self, index: int | None) -> None:
        """Frame set ``index`` is shown: the seek to it is done (None: the thread ends,
        every seek still waited for fails)."""
        showing = self._seek_showing
        if index is not None and (showing is None or showing[0] != index):
            return
        waiters = showing[1] if showing is not None else []
        self._seek_showing = None
        if index is None:
            waiters, self._seek_waiters = waiters + self._seek_waiters, []
        for shown in waiters:
            if shown.done():
                continue
            if index is None:
                shown.set_exception(RuntimeError("the capture thread has ended"))
            else:
                shown.set_result(index)

    # ------------------------------------------------------------ both modes
    def _finish(self, fs: FrameSet, time_s: float, *, lockstep: bool = False) -> None:
        reports = fs.reports
        detected = {c: r.pois for c, r in reports.items() if r.pois is not None}
        stages = {c: vc.stage for c, vc in self.cameras.items()}
        recon_before = self.stage.timings.total_s.get("reconstruct", 0.0)
        t0 = time.perf_counter()
        if self.engine.labeller is not None:
            # Free-running, its checks come at a bounded cadence; in lockstep every
            # frame set is checked, as offline (the same TRC as `process`).
            self.engine.labeller.realtime = not lockstep
            # Behind the cameras: the labeller's optional searches wait (they cost
            # milliseconds now and then), and a gap is not taken for a stall.
            self.engine.labeller.behind = not lockstep and (
                self.overloaded  # it left frame sets out lately: their gaps are its own
                or self._outstanding > 1
                or self.backlog() > len(self.cameras)
            )
        results, rec, _ = self.engine.process(detected, fs.index, time_s, stages, self._guard)
        for cam, result in results.items():
            vc = self.cameras[cam]
            with vc.tracker_lock:
                vc.publish_tracked(result, reports[cam])
        t1 = time.perf_counter()
        recon_s = self.stage.timings.total_s.get("reconstruct", 0.0) - recon_before
        poses = tuple(self._pose_solver.solve(rec)) if self._pose_solver is not None else ()
        self._write(rec, poses)
        t2 = time.perf_counter()
        labelling = self.engine.last_labelling
        if not lockstep:
            self.position = fs.index
        snap = FrameSetSnapshot(
            index=fs.index,
            time_s=time_s,
            reconstruction=rec,
            latency_ms=1e3 * (t2 - fs.first_arrival) if reports else 0.0,
            stage_ms={
                "detect": 1e3 * max((r.detect_s for r in reports.values()), default=0.0),
                # The trackers of every camera run one after the other in the engine.
                "track": 1e3 * max(0.0, (t1 - t0) - recon_s),
                "reconstruct": 1e3 * recon_s,
                "write": 1e3 * (t2 - t1),
            },
            cameras=tuple(c for c in self.cameras if c in results),
            skew_ms=_skew_ms([r.time_s for r in reports.values() if r.pois is not None]),
            unlabelled=labelling.unlabelled if labelling is not None else np.zeros((0, 3)),
            confidence=(labelling.confidence if labelling is not None else rec.valid.astype(float)),
            poses=poses,
        )
        with self._lock:
            self._latest = snap
            self._history.append(snap)
            self.frame_sets += 1
        if self._on_frame_set is not None:
            self._on_frame_set(snap)

    def _guard(self, camera_id: str) -> threading.RLock:
        return self.cameras[camera_id].tracker_lock

    def set_stream(self, stream: Any) -> Any:
        """Feed ``stream`` (``write_frame(rec)``) every frame set from now on (None
        stops); returns the previous one, which the caller closes."""
        previous, self._stream = self._stream, stream
        return previous

    def _write(self, rec: Any, poses: tuple[Any, ...] = ()) -> None:
        stream = self._stream
        if stream is not None:
            try:
                if poses and getattr(stream, "takes_poses", False):
                    stream.write_frame(rec, poses)  # /mocap/rigid/<name> in the bundle
                else:
                    stream.write_frame(rec)
            except OSError as exc:  # the stream never stops the capture
                self._error(f"stream stopped: {exc}")
                self._stream = None
        recording = self._recording
        if recording is None:
            return
        if any(getattr(w, "error", None) is not None for w in recording.writers):
            self.finish_recording()  # reports the writer's error
            return
        for writer in recording.writers:
            writer.write_frame(rec)  # queued: the writer's own thread writes it
        now = time.perf_counter()
        if recording.first_wall is None:
            recording.first_wall = now
            recording.first_index = rec.index
        recording.last_wall = now
        # A file has a row for every frame index from the first (frames lost are
        # empty rows), so the frames recorded are the span of indices.
        recording.frames = max(recording.frames, rec.index - recording.first_index + 1)
        if recording.max_frames is not None and recording.frames >= recording.max_frames:
            self.finish_recording()


def _skew_ms(times: Sequence[float]) -> float:
    """Latest - earliest frame time of one frame set, ms (0 for fewer than two)."""
    return 1e3 * (max(times) - min(times)) if len(times) > 1 else 0.0


def recording_paths(
    path: str | Path, formats: Sequence[str], known: Sequence[str] = ()
) -> list[Path]:
    """One file per format: ``take.trc`` with ("trc", "csv") → take.trc, take.csv
    (a suffix that is one of ``formats`` or ``known`` is replaced)."""
    path = Path(path)
    suffix = path.suffix.lower().lstrip(".")
    stem = path.with_suffix("") if suffix and (suffix in formats or suffix in known) else path
    return [stem.with_name(stem.name + "." + fmt.lower().lstrip(".")) for fmt in formats]


def _pose_solver(engine: FrameSetEngine, stage: CaptureStage) -> Any:
    """The rigid-body solver of the labeller's marker set (None without bodies)."""
    marker_set = getattr(engine.labeller, "marker_set", None)
    if marker_set is None or not marker_set.rigid_bodies:
        return None
    from openmocap_studio.pipeline.labelling.rigid_body import RigidBodySolver

    return RigidBodySolver(marker_set, units=stage.calibration.units)

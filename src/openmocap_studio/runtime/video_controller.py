"""One worker thread per camera: read → detect → report (tracking: the frame-set engine).

Threads are plain :class:`threading.Thread` s, not QThreads: the runtime then
runs with no Qt event loop at all (the headless capture, the tests, scripts),
commands travel through :class:`queue.Queue` s, and results reach the GUI
through lock-protected latest-value slots it polls on a QTimer (plus a few
small signals that Qt queues to the GUI thread). Every thread is joined by
``MocapCore.stop()``.

A :class:`VideoController` owns its camera and its :class:`CameraStage`. The
thread reads and detects (the detector is compiled ``nogil``, so cameras detect
in parallel); the camera's *tracker* is advanced by the capture thread's
frame-set engine (pipeline/runner.py ``FrameSetEngine``), with the hints of the
frame set's own index and the repairs of the previous one: the order of the
offline ``process``, and one thread of per-marker Python instead of one per
camera competing for the interpreter lock. Changes to the camera or the stage
(label clicks, clears, stage switches, parameter updates, seeks) are *commands*
queued to this thread and run between frames, under :attr:`tracker_lock`, which
the engine also holds while it tracks this camera (trackers are not
thread-safe).

Two modes:

- **free-running** (live cameras: synthetic realtime, real devices): the thread
  reads its camera as fast as frames come; pause / step are credits it waits for.
- **lockstep** (takes, non-realtime synthetic rigs): the capture thread sends
  ``process(index)`` jobs; the thread reads that frame, detects and reports.
"""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import queue
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from typing import Any

import numpy as np

from openmocap_studio.cameras.base import AbstractCamera, CameraError
from openmocap_studio.model.frame import Frame
from openmocap_studio.pipeline.runner import CameraResult, CameraStage
from openmocap_studio.runtime.frame_sets import CameraReport
from openmocap_studio.runtime.snapshots import CameraSnapshot

#: How often an idle thread looks at its stop flag, s.
POLL_S = 0.05
#: A lost live camera is tried again this often, s.
RECONNECT_S = 0.5
#: A camera waiting for the capture thread to catch up looks again this often, s.
BUSY_WAIT_S = 0.001
#: A paced camera this many frames behind its clock still delivers every frame, late;
#: further behind, it drops the frames it missed. A camera's driver queues a few
#: frames for a reader that is late (OpenCV's V4L2 capture queues 4 buffers).
DRIVER_QUEUE_FRAMES = 4


@dataclasses.dataclass
class _Job:
    """Lockstep: read and detect frame ``index``."""

    index: int


@dataclasses.dataclass
class _Command:
    fn: Callable[[VideoController], Any]
    future: Future


_STOP = object()


def read_at(camera: AbstractCamera, index: int) -> Frame | None:
    """Frame ``index`` of a seekable camera (None when it has no such frame)."""
    read_index = getattr(camera, "read_index", None)
    if read_index is not None:
        return read_index(index)
    camera.seek(index)
    frame = camera.read()
    if frame is not None and frame.index != index:
        return None
    return frame


class VideoController:
    """The thread of one camera (see the module docstring).

    Args:
        camera: the source (opened and closed on this thread).
        stage: detector + tracker of this camera.
        report: called on this thread with every :class:`CameraReport`.
        on_status: called with ``(camera_id, status, message)`` when the camera is
            lost ("lost", CameraError), back after a loss ("ok": a free-running
            camera is reopened at once, then every RECONNECT_S), ends ("ended"), or first
            delivers a frame of the wrong size ("bad-frame": such frames are
            dropped and counted).
        lockstep: see the module docstring.
        busy: free-running: True while the capture thread has more reports queued
            than it should (then this camera waits before its next read, so a
            source that is not paced, or an engine that fell behind, never grows
            the queue without bound; a paced camera that waited drops frames,
            counted, as a real camera's driver does).
    """

    def __init__(
        self,
        camera: AbstractCamera,
        stage: CameraStage,
        *,
        report: Callable[[CameraReport], None],
        busy: Callable[[], bool] | None = None,
        on_status: Callable[[str, str, str], None] | None = None,
        lockstep: bool = False,
        playing: bool = True,
        start_barrier: threading.Barrier | None = None,
        catch_up: bool = False,
    ) -> None:
        self.camera = camera
        self.camera_id = stage.camera_id
        self.stage = stage
        self.lockstep = lockstep
        self._report = report
        self._busy = busy
        self._on_status = on_status
        self._queue: queue.Queue[Any] = queue.Queue()
        self._stop = threading.Event()
        self._playing = playing
        self._credits = 0
        self._clock = None
        self._barrier = start_barrier
        self._catch_up = catch_up
        self._clock: tuple[float, int] | None = None
        self._lock = threading.Lock()
        #: Held by whoever uses the stage's tracker: this thread's commands and the
        #: capture thread's frame-set engine.
        self.tracker_lock = threading.RLock()
        self._snapshot: CameraSnapshot | None = None
        self._arrivals: collections.deque[float] = collections.deque(maxlen=1000)
        self.status = "ok"
        self.gaps = 0
        self.bad_frames = 0
        self._first_frame: Frame | None = None  # read by a reconnect before the loop
        self.frames = 0
        self.last_index = -1
        #: Frames of this camera the capture left out (late for their frame set).
        self.skipped = 0
        #: perf_counter time this camera last waited for the capture to catch up.
        self.waited_at = -float("inf")
        self._fps_now = 0.0
        # The last tracked frame (what the pane shows): index, image, time.
        self._shown: tuple[int, np.ndarray, float] | None = None
        self._latency_ms = 0.0
        self._thread = threading.Thread(
            target=self._run, name=f"VideoController-{self.camera_id}", daemon=True
        )

    # ------------------------------------------------------------ any thread
    def start(self) -> None:
        self._thread.start()

    def is_alive(self) -> bool:
        return self._thread.is_alive()

    def request_stop(self) -> None:
        self._stop.set()
        self._queue.put(_STOP)

    def join(self, timeout: float = 2.0) -> bool:
        """Wait for the thread; a camera stuck in ``read`` is closed to interrupt it.
        True when the thread ended."""
        self._thread.join(timeout)
        if self._thread.is_alive():
            with contextlib.suppress(Exception):
                self.camera.close()
            self._thread.join(timeout)
        return not self._thread.is_alive()

    def submit(self, fn: Callable[[VideoController], Any]) -> Future:
        """Run ``fn(self)`` on this camera's thread between frames; the Future gets
        its result (or exception)."""
        future: Future = Future()
        if not self._thread.is_alive() and self._thread.ident is not None:
            future.set_exception(RuntimeError(f"{self.camera_id}: the camera thread has ended"))
            return future
        self._queue.put(_Command(fn, future))
        return future

    def process(self, index: int) -> None:
        """Lockstep: queue frame ``index`` (its report comes through ``report``)."""
        self._queue.put(_Job(index))

    def set_playing(self, playing: bool) -> None:
        """Free-running: read frames (True) or wait (False)."""
        self._queue.put(_Command(lambda vc: vc._set_playing(playing), Future()))

    def step(self, frames: int) -> None:
        """Free-running, paused: read ``frames`` more frames."""
        self._queue.put(_Command(lambda vc: vc._add_credits(frames), Future()))

    def overloaded(self, within_s: float = 2.0) -> bool:
        """This camera waited for the capture thread within the last ``within_s`` s
        (the machine does not keep up: a paced camera drops frames meanwhile)."""
        return time.perf_counter() - self.waited_at < within_s

    def snapshot(self) -> CameraSnapshot | None:
        with self._lock:
            return self._snapshot

    # --------------------------------------------------------- camera thread
    def _set_playing(self, playing: bool) -> None:
        if playing and not self._playing and self.last_index >= 0:
            # Restart the camera's pacing clock where it stopped (a live camera
            # would have dropped the paused frames; a synthetic one waits).
            with contextlib.suppress(NotImplementedError, ValueError, IndexError):
                self.camera.seek(self.last_index + 1)
        self._playing = playing
        self._credits = 0
        self._clock = None

    def _add_credits(self, frames: int) -> None:
        self._credits += max(0, int(frames))

    def _run(self) -> None:
        try:
            self._warm_up()
        except Exception as exc:
            self._lost(exc)
        if self._barrier is not None:
            # Free-running rigs start together, so their frame clocks agree.
            with contextlib.suppress(threading.BrokenBarrierError):
                self._barrier.wait(timeout=10.0)
        warmed = self.status == "ok"
        try:
            if not warmed:
                raise CameraError(f"{self.camera_id}: could not start")
            self.camera.open()
        except Exception as exc:
            if self.status == "ok":
                self._lost(exc)
            # A live camera not there at the start (unplugged) is waited for.
            first = None if self.lockstep or not warmed else self._reconnect()
            if first is None:
                with contextlib.suppress(Exception):
                    self.camera.close()
                self._drain_after_end()
                return
            self._first_frame = first
            if self.status != "ok":
                self._set_status("ok", f"{self.camera_id}: camera back")
        try:
            if self.lockstep:
                self._run_lockstep()
            else:
                self._run_free()
        finally:
            with contextlib.suppress(Exception):
                self.camera.close()
            self._drain_after_end()

    def _warm_up(self) -> None:
        """Compile / allocate the detector before the first frame counts."""
        self.stage.detector.warm_up(self.stage.width, self.stage.height)

    def _drain_after_end(self) -> None:
        """Fail the commands still queued so nobody waits for them."""
        while True:
            try:
                item = self._queue.get_nowait()
            except queue.Empty:
                return
            if isinstance(item, _Command) and not item.future.done():
                item.future.set_exception(RuntimeError(f"{self.camera_id}: camera thread ended"))

    def _run_command(self, cmd: _Command) -> None:
        try:
            with self.tracker_lock:
                result = cmd.fn(self)
        except BaseException as exc:
            if not cmd.future.done():
                cmd.future.set_exception(exc)
            return
        if not cmd.future.done():
            cmd.future.set_result(result)

    def _handle(self, item: Any) -> bool:
        """Run a queued item; False on the stop sentinel."""
        if item is _STOP:
            return False
        if isinstance(item, _Command):
            self._run_command(item)
        elif isinstance(item, _Job):
            self._process_job(item)
        return True

    def _run_lockstep(self) -> None:
        while not self._stop.is_set():
            try:
                item = self._queue.get(timeout=POLL_S)
            except queue.Empty:
                continue
            if not self._handle(item):
                return
            if self.status != "ok":
                return

    def _process_job(self, job: _Job) -> None:
        try:
            frame = read_at(self.camera, job.index)
        except CameraError as exc:
            self._lost(exc)
            return
        arrival = time.perf_counter()
        if frame is not None and not self._right_size(frame):
            frame = None
        if frame is None:  # this camera dropped that frame
            self.gaps += 1
            self._report(CameraReport(self.camera_id, job.index, 0.0, arrival, None))
            return
        self._process_frame(frame, arrival)

    def _run_free(self) -> None:
        while not self._stop.is_set():
            # Commands first: they are cheap and the GUI may wait for a click.
            while True:
                try:
                    item = self._queue.get_nowait()
                except queue.Empty:
                    break
                if not self._handle(item):
                    return
            if not (self._playing or self._credits > 0):
                try:
                    item = self._queue.get(timeout=POLL_S)
                except queue.Empty:
                    continue
                if not self._handle(item):
                    return
                continue
            if self._busy is not None and self._busy():
                self.waited_at = time.perf_counter()
                try:
                    item = self._queue.get(timeout=BUSY_WAIT_S)
                except queue.Empty:
                    continue
                if not self._handle(item):
                    return
                continue
            try:
                frame, self._first_frame = self._first_frame or self.camera.read(), None
            except CameraError as exc:
                if self._stop.is_set():
                    return  # closed to interrupt the read at stop
                self._lost(exc)
                frame = self._reconnect()
                if frame is None:
                    return
                self._clock = None
                if self.status != "ok":
                    self._set_status("ok", f"{self.camera_id}: camera back")
            if frame is None:
                self._set_status("ended", f"{self.camera_id}: end of the source")
                return
            if not self._right_size(frame):
                continue
            if self._credits > 0:
                self._credits -= 1
            arrival = time.perf_counter()
            if self._catch_up and self._playing:
                self._skip_ahead(frame.index, arrival)
            if self.last_index >= 0 and frame.index > self.last_index + 1:
                self.gaps += frame.index - self.last_index - 1
            self._process_frame(frame, arrival)

    def _right_size(self, frame: Frame) -> bool:
        """False (the frame is dropped and counted) for a frame of the wrong size:
        a driver that switched mode under us must not crash the tracker."""
        if frame.image.shape == (self.stage.height, self.stage.width):
            return True
        self.bad_frames += 1
        if self.bad_frames == 1 and self._on_status is not None:
            h, w = frame.image.shape[:2]
            self._on_status(
                self.camera_id,
                "bad-frame",
                f"{self.camera_id}: frame {frame.index} is {w}x{h} px, expected "
                f"{self.stage.width}x{self.stage.height} (dropped)",
            )
        return False

    def _reconnect(self) -> Frame | None:
        """A lost live camera: close it and reopen it at once (a driver's read
        timeout is over by the time it is reported: waiting would only lose more
        frames), then every RECONNECT_S (queued commands still run) until it
        delivers a frame again; that frame, or None when the controller is
        stopped."""
        first = True
        while not self._stop.is_set():
            with contextlib.suppress(Exception):
                self.camera.close()
            deadline = time.perf_counter() + (0.0 if first else RECONNECT_S)
            first = False
            while (left := deadline - time.perf_counter()) > 0:
                try:
                    item = self._queue.get(timeout=min(left, POLL_S))
                except queue.Empty:
                    continue
                if not self._handle(item):
                    return None
            if self._stop.is_set():
                return None
            try:
                self.camera.open()
                if self.camera.ready_when_open and self.status != "ok":
                    # Back now (a camera node that says hello): frame sets wait for
                    # it from its very first frame on.
                    self._set_status("ok", f"{self.camera_id}: camera back")
                frame = self.camera.read()
            except Exception:  # still unplugged (CameraError) or a driver's own error
                if self.status == "ok" and self.camera.ready_when_open:
                    self._lost(CameraError(f"{self.camera_id}: no frame after it came back"))
                continue
            if frame is not None:
                return frame
        return None

    def _skip_ahead(self, index: int, now: float) -> None:
        """A paced camera that fell more than DRIVER_QUEUE_FRAMES behind real time
        (the CPU was busy) drops the frames it missed, as a real camera's driver
        would once its queue is full: the next read is the frame due now. The gap is
        counted as dropped."""
        if self._clock is None:
            self._clock = (now, index)
            return
        due = self._clock[1] + int((now - self._clock[0]) * self.camera.fps)
        if due > index + DRIVER_QUEUE_FRAMES:
            try:
                self.camera.seek(due)
            except (NotImplementedError, ValueError, IndexError):
                self._catch_up = False

    def _process_frame(self, frame: Frame, arrival: float) -> None:
        """Detect one frame and hand it to the capture thread."""
        t0 = time.perf_counter()
        # A camera node detected where the camera is: its POIs come with the frame.
        pois = frame.pois if frame.pois is not None else self.stage.detect(frame.image, frame.index)
        detect_s = time.perf_counter() - t0
        self.frames += 1
        self.last_index = frame.index
        self._arrivals.append(arrival)
        self._fps_now = self._fps()
        self._report(
            CameraReport(
                self.camera_id,
                frame.index,
                frame.time_s,
                arrival,
                pois,
                detect_s,
                image=frame.image,
            )
        )

    def publish_tracked(self, result: CameraResult, report: CameraReport) -> None:
        """The frame-set engine tracked ``report``'s frame: publish it for the pane
        (capture thread, under :attr:`tracker_lock`)."""
        self._shown = (report.index, report.image, report.time_s)
        self._latency_ms = 1e3 * (time.perf_counter() - report.arrival)
        self._publish(result)

    def publish_current(self) -> None:
        """Republish the latest tracked frame with the tracker's labels as they stand
        now (after a click or a clear); under :attr:`tracker_lock`."""
        if self._shown is not None:
            self._publish(self.stage.current(self._shown[0]))

    def _fps(self) -> float:
        """Frames per second over the last second of arrivals (older ones are let go
        here: a walk over the whole window cost a camera thread ~10 µs a frame)."""
        arrivals = self._arrivals
        if len(arrivals) < 2:
            return 0.0
        last = arrivals[-1]
        while last - arrivals[0] > 1.0:
            arrivals.popleft()
        n, first = len(arrivals), arrivals[0]
        return (n - 1) / (last - first) if n > 1 and last > first else 0.0

    def _publish(self, result: Any) -> None:
        shown = self._shown
        if shown is None:
            return
        index, image, time_s = shown
        snap = CameraSnapshot(
            camera_id=self.camera_id,
            index=index,
            time_s=time_s,
            image=image,
            pois=result.pois,
            tracked=result.tracked,
            fps=self._fps_now,
            dropped=self.gaps + self.skipped,
            latency_ms=self._latency_ms,
            status=self.status,
        )
        with self._lock:
            self._snapshot = snap

    def _set_status(self, status: str, message: str) -> None:
        self.status = status
        with self._lock:
            if self._snapshot is not None:
                self._snapshot = dataclasses.replace(self._snapshot, status=status)
        if self._on_status is not None:
            self._on_status(self.camera_id, status, message)

    def _lost(self, exc: BaseException) -> None:
        self._set_status("lost", f"{self.camera_id}: camera lost: {exc}")

"""The capture engine in a process of its own: the child side.

The studio window runs its :class:`~openmocap_studio.runtime.core.MocapCore` (the
cameras' :class:`VideoController` threads, the :class:`CaptureController`, the
writers) in a child process, so that the window's drawing never shares an
interpreter lock, or a garbage collection, with the capture. The window's
process holds a :class:`~openmocap_studio.runtime.remote_core.RemoteCore`, the
same API as a façade. This module is what the child runs (:func:`serve`); it
imports no Qt.

The window starts the engine as ``python -c "...engine_host import main; main()"``
(a fresh interpreter: no fork of a process that has Qt, and unlike
multiprocessing's spawn it never re-runs the caller's ``__main__``) and listens on
a local socket (Unix socket / named pipe) the engine connects to, authenticated
by a random key given on the engine's stdin. Over that connection:

* requests (window → engine): ``(call_id, op, name, args, kwargs)`` with ``op``
  ``"call"`` (a core method), ``"get"`` (a core property), ``"host"`` (a scripted
  capture run here: :class:`HostOps`) or ``"close"``;
* messages (engine → window, framed by :mod:`~openmocap_studio.runtime.wire`:
  images out of band, not copied into a pickle): ``("reply", call_id, ok, value)``,
  ``("event", signal_name, args)`` (every core signal, as emitted) and
  ``("bundle", Bundle)``: what the window draws, published :data:`PUBLISH_HZ`
  times a second and once more before every reply (so a reply never overtakes
  the state it changed: after ``seek`` the window already has the frame).

A bundle carries only what changed since the last one: each camera's latest
snapshot when it is new (so an image crosses at most PUBLISH_HZ times a second
per camera, not once per captured frame), every frame set published since (for
the diagnostics history, small) and the core's status properties; when nothing
changed, nothing is sent.

When the window's process dies, the connection closes: the engine
stops the core (finishing every recording: nothing captured is lost) and exits.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import queue
import sys
import threading
import time
import traceback
from typing import Any

import numpy as np

from openmocap_studio.runtime.events import BoundSignal, Signal
from openmocap_studio.runtime.shared_frames import FrameRef, FrameRing
from openmocap_studio.runtime.wire import send_message

#: How often the engine publishes a bundle to the window, Hz (the display draws
#: at most 60 fps, 30 by default).
PUBLISH_HZ = 60.0
#: With nothing to send for this long (s), the publisher looks only IDLE_PUBLISH_HZ
#: times a second: an idle studio costs next to no CPU. A request from the window,
#: or a bundle sent, brings it back to PUBLISH_HZ at once.
IDLE_AFTER_S = 0.5
IDLE_PUBLISH_HZ = 5.0

#: Properties of the core the window reads from the latest bundle (no round trip:
#: widgets read them every display tick).
STATUS_PROPERTIES = (
    "state",
    "is_running",
    "is_playing",
    "position",
    "frame_count",
    "loop",
    "camera_ids",
    "source_kind",
    "fps",
    "names",
    "bones",
    "is_hub",
    "is_recording_take",
    "recording_path",
    "recorded_frames",
    "capture_time_s",
    "stream_target",
    "overloaded",
    "was_overloaded",
    "dropped_share",
    "dropped_frames",
    "frame_sets_processed",
    "cameras_ended",
)


def signal_names(cls: type) -> list[str]:
    """The names of the :class:`Signal` attributes declared on ``cls``."""
    return [n for n in dir(cls) if isinstance(getattr(cls, n, None), Signal)]


@dataclasses.dataclass(frozen=True)
class Bundle:
    """What changed in the engine since the previous bundle.

    Attributes:
        status: every :data:`STATUS_PROPERTIES` value.
        resolutions: camera id → (width, height) pixels of the source's cameras.
        cameras: camera id → its latest CameraSnapshot (or None: none yet), only
            for cameras whose snapshot changed.
        frame_set: the latest FrameSetSnapshot (or None), when it changed;
            ``frame_set_changed`` says whether it did.
        frame_sets: every frame set published since the previous bundle, oldest
            first (``history_reset``: the history starts again with these).
        images: camera id → where the image of its snapshot in ``cameras`` is in
            shared memory (runtime/shared_frames.py); that snapshot's own image is
            then empty. Cameras not here carry their image in the snapshot.
    """

    status: dict[str, Any]
    resolutions: dict[str, tuple[int, int]]
    cameras: dict[str, Any]
    frame_set: Any
    frame_set_changed: bool
    frame_sets: list[Any]
    history_reset: bool
    images: dict[str, FrameRef] = dataclasses.field(default_factory=dict)


@dataclasses.dataclass(frozen=True)
class RemoteError:
    """An exception raised in the engine, carried to the window (exceptions with
    their own constructors do not all survive pickling).

    Attributes:
        kind: "input" (InputError: problem, source), "timeout" or "other".
        message: ``str(exc)``; problem, source: an InputError's parts.
        type_name: the exception's class name.
    """

    kind: str
    message: str
    type_name: str
    problem: str = ""
    source: str | None = None

    @classmethod
    def of(cls, exc: BaseException) -> RemoteError:
        from concurrent.futures import TimeoutError as FutureTimeout

        from openmocap_studio.errors import InputError

        name = type(exc).__name__
        if isinstance(exc, InputError):
            return cls("input", str(exc), name, exc.problem, exc.source)
        if isinstance(exc, FutureTimeout | TimeoutError):
            return cls("timeout", str(exc), name)
        return cls("other", str(exc), name)

    def exception(self) -> BaseException:
        """The exception to raise in the window's process."""
        from concurrent.futures import TimeoutError as FutureTimeout

        from openmocap_studio.errors import InputError

        if self.kind == "input":
            return InputError(self.problem, self.source)
        if self.kind == "timeout":
            return FutureTimeout(self.message)
        return RuntimeError(f"capture engine: {self.type_name}: {self.message}")


class Outbox:
    """Every message to the window goes through one queue and one sender thread, in
    order: a thread of the engine that sends (a camera's or the capture thread's
    signal, the publisher, a reply) only enqueues, and never waits for a window
    that reads slowly (a socket write of a 1.2 MB bundle blocks until the window's
    receiver has read it; the capture thread emitting ``playbackChanged`` used to
    wait behind it). :attr:`bundles_pending` lets the publisher skip a cycle
    while the window is behind instead of queueing bundles without bound."""

    def __init__(self, connection: Any) -> None:
        self.connection = connection
        self._queue: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self._lock = threading.Lock()
        self.bundles_pending = 0
        self.broken = False
        self._thread = threading.Thread(target=self._run, name="EngineOutbox", daemon=True)
        self._thread.start()

    def send(self, message: Any) -> None:
        if message[0] == "bundle":
            with self._lock:
                self.bundles_pending += 1
        self._queue.put(message)

    def _run(self) -> None:
        while True:
            message = self._queue.get()
            if message is None:
                return
            try:
                if not self.broken:
                    send_message(self.connection, message)
            except (BrokenPipeError, EOFError, OSError):
                self.broken = True  # the window is gone: serve() sees it too
            except Exception as exc:  # a value that cannot be pickled
                if message[0] == "reply":
                    self._queue.put(("reply", message[1], False, RemoteError.of(exc)))
                else:
                    print(f"openmocap-studio engine: message lost: {exc}", file=sys.stderr)
            if message[0] == "bundle":
                with self._lock:
                    self.bundles_pending -= 1

    def close(self) -> None:
        """Send what is queued, then stop the sender thread."""
        self._queue.put(None)
        self._thread.join(10.0)


class Publisher:
    """Builds and sends bundles (its thread at :data:`PUBLISH_HZ`, and on demand)."""

    def __init__(self, core: Any, outbox: Outbox, hz: float = PUBLISH_HZ) -> None:
        self.core = core
        self.outbox = outbox
        self.period_s = 1.0 / hz
        self._lock = threading.Lock()
        self._sent_cameras: dict[str, Any] = {}
        self._sent_frame_set: Any = None
        self._history_count = 0
        self._sent_status: dict[str, Any] | None = None
        self._sent_resolutions: dict[str, tuple[int, int]] | None = None
        self._sent_any = False
        #: camera id → its images' ring in shared memory (None: in band, when this
        #: machine offers no shared memory)
        self._rings: dict[str, FrameRing] | None = {}
        self._closed = False
        self._stop = threading.Event()
        self._wake_up = threading.Event()
        self._active_at = time.monotonic()  # the last bundle sent or request served
        self._thread = threading.Thread(target=self._run, name="EnginePublisher", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        """Stop the thread and remove the shared images (nothing is published after)."""
        self._stop.set()
        self._wake_up.set()
        if self._thread.is_alive():
            self._thread.join()
        with self._lock:
            self._closed = True
            for ring in (self._rings or {}).values():
                ring.close()
            self._rings = None

    def wake(self) -> None:
        """Something may change soon (the window asked for something): look at
        PUBLISH_HZ again, from now on."""
        self._active_at = time.monotonic()
        self._wake_up.set()

    def current_period_s(self) -> float:
        """Seconds between looks now: 1 / PUBLISH_HZ, or 1 / IDLE_PUBLISH_HZ after
        IDLE_AFTER_S with nothing sent and no request that changed anything."""
        if time.monotonic() - self._active_at < IDLE_AFTER_S:
            return self.period_s
        return max(self.period_s, 1.0 / IDLE_PUBLISH_HZ)

    def _run(self) -> None:
        while True:
            self._wake_up.wait(self.current_period_s())
            self._wake_up.clear()
            if self._stop.is_set():
                return
            if self.outbox.bundles_pending:
                continue  # the window is behind: the next bundle carries it all
            try:
                self.publish()
            except (BrokenPipeError, EOFError, OSError):
                return  # the window is gone: serve() sees it too

    def publish(self) -> bool:
        """Send what changed since the last bundle (nothing when nothing did: an
        idle studio costs no traffic; the window's first bundle is always sent).
        True when a bundle was sent."""
        with self._lock:
            if self._closed:
                return False
            bundle = self._bundle()
            idle = (
                not bundle.cameras
                and not bundle.frame_set_changed
                and not bundle.frame_sets
                and bundle.status == self._sent_status
                and bundle.resolutions == self._sent_resolutions
            )
            if idle and self._sent_any:
                return False
            self._sent_status, self._sent_resolutions = bundle.status, bundle.resolutions
            self._sent_any = True
            self._active_at = time.monotonic()
            self.outbox.send(("bundle", bundle))
            return True

    def _bundle(self) -> Bundle:
        core = self.core
        status = {name: getattr(core, name) for name in STATUS_PROPERTIES}
        ids = status["camera_ids"]
        resolutions = {cid: tuple(core.camera_resolution(cid)) for cid in ids}
        cameras = {}
        images: dict[str, FrameRef] = {}
        for cid in ids:
            snap = core.latest_camera(cid)
            key = _snapshot_key(snap)
            if self._sent_cameras.get(cid, _NEVER) != key:
                ref = self._share_image(cid, snap)
                if ref is not None:
                    images[cid] = ref
                    snap = dataclasses.replace(snap, image=_NO_IMAGE)
                cameras[cid] = snap
                self._sent_cameras[cid] = key
        for cid in list(self._sent_cameras):
            if cid not in ids:
                del self._sent_cameras[cid]
                if self._rings and cid in self._rings:
                    self._rings.pop(cid).close()
        latest = core.latest_frame_set()
        changed = latest is not self._sent_frame_set
        self._sent_frame_set = latest
        count, new = core.frame_sets_after(self._history_count)
        reset = count < self._history_count  # a new run counts from 0
        if reset:
            count, new = core.frame_sets_after(0)
        self._history_count = count
        return Bundle(status, resolutions, cameras, latest, changed, new, reset, images)

    def _share_image(self, cid: str, snap: Any) -> FrameRef | None:
        """Copy ``snap``'s image into camera ``cid``'s shared ring (made, or made
        again for a new resolution, here); None: send it in band instead."""
        image = getattr(snap, "image", None)
        if self._rings is None or not isinstance(image, np.ndarray) or image.size == 0:
            return None
        ring = self._rings.get(cid)
        if ring is None or not ring.fits(image):
            if ring is not None:
                ring.close()
            try:
                ring = self._rings[cid] = FrameRing(image.shape, image.dtype)
            except OSError as exc:
                print(
                    f"openmocap-studio engine: no shared memory ({exc}); images go by socket",
                    file=sys.stderr,
                )
                for other in self._rings.values():
                    other.close()
                self._rings = None
                return None
        return ring.write(image)


_NEVER = object()
#: The image of a snapshot whose image is in shared memory.
_NO_IMAGE = np.zeros((0, 0), np.uint8)


def _snapshot_key(snap: Any) -> Any:
    """What makes a camera snapshot new to the window (the core hands out a fresh
    object with the capture's skipped frames added, so identity is not it)."""
    if snap is None:
        return None
    return (snap.index, snap.dropped, snap.status, id(snap.image), id(snap.tracked))


class HostOps:
    """What the window asks the engine beyond the core's own API: a scripted
    capture (``--duration S -o OUT``) run next to the core, so that it counts
    what the core counts without a round trip per poll."""

    def __init__(self, core: Any) -> None:
        self.core = core
        self.capture: Any = None

    def script_start(self, args: Any) -> None:
        from openmocap_studio.runtime.scripted_capture import ScriptedCapture

        self.capture = ScriptedCapture.from_args(self.core, args)
        self.capture.start()

    def script_poll(self) -> bool:
        return bool(self.capture.poll())

    def script_finish(self) -> Any:
        return self.capture.finish()

    def script_frames(self) -> int | None:
        return None if self.capture is None else self.capture.frames

    def take_stats(self) -> Any:
        return self.core.take_stats()

    def pid(self) -> int:
        import os

        return os.getpid()


def main() -> None:
    """The engine process's entry: ``argv`` = [address, publish Hz], the key on stdin."""
    from multiprocessing.connection import Client

    address, hz = sys.argv[1], float(sys.argv[2])
    authkey = bytes.fromhex(sys.stdin.readline().strip())
    connection = Client(address, authkey=authkey)
    serve(connection, connection, hz)


def serve(requests: Any, messages: Any, publish_hz: float = PUBLISH_HZ) -> None:
    """A MocapCore served over ``requests`` / ``messages`` (connections; the same
    duplex one in the engine process) until the window closes it or goes away
    (see the module docstring)."""
    from openmocap_studio.runtime.core import MocapCore

    core = MocapCore.instance()
    outbox = Outbox(messages)
    send = outbox.send

    def forward(name: str, *args: Any) -> None:
        send(("event", name, args))  # enqueued: the emitting thread never waits

    for name in signal_names(MocapCore):
        signal: BoundSignal = getattr(core, name)
        signal.connect(functools.partial(forward, name))
    publisher = Publisher(core, outbox, publish_hz)
    host = HostOps(core)
    publisher.start()
    try:
        _serve_requests(core, host, requests, send, publisher)
    finally:
        publisher.stop()
        MocapCore.reset_instance()  # stops the threads, finishes every recording
        send(("closed", None))
        outbox.close()
        with contextlib.suppress(OSError):
            messages.close()


def _serve_requests(core: Any, host: HostOps, requests: Any, send: Any, publisher: Any) -> None:
    while True:
        try:
            call_id, op, name, args, kwargs = requests.recv()
        except (EOFError, OSError):
            return  # the window's process is gone
        if op == "close":
            core.stop()
            send(("reply", call_id, True, None))
            return
        try:
            if op == "get":
                value = getattr(core, name)
            elif op == "host":
                value = getattr(host, name)(*args, **kwargs)
            else:
                value = getattr(core, name)(*args, **kwargs)
            ok = True
        except Exception as exc:  # carried to the caller, like a local call's
            from openmocap_studio.errors import InputError

            if not isinstance(exc, InputError):
                traceback.print_exc(file=sys.stderr)
            ok, value = False, RemoteError.of(exc)
        # Before the reply: the window has the state it changed; and what changed it
        # (play, seek, a new source) may go on changing it.
        if publisher.publish():
            publisher.wake()
        send(("reply", call_id, ok, value))

"""RemoteCore: the studio window's façade over a capture engine in its own process.

The window's process draws; a child process (:mod:`runtime.engine_host`) owns the
:class:`~openmocap_studio.runtime.core.MocapCore` and all its threads (cameras,
detection, tracking, reconstruction, writers). The two share no interpreter lock
and no garbage collector, so a slow repaint, a busy slot or software OpenGL can
cost the display frames but never the capture one.

:class:`RemoteCore` has MocapCore's API: its methods are calls into the engine
(synchronous, raising what the engine raised: an InputError stays an
InputError), its signals are the engine's, re-emitted here (on the GUI thread for
slots connected there, as MocapCore's), and what widgets read every display tick
(:meth:`latest_camera`, :meth:`latest_frame_set`, :meth:`stage_history`, the status
properties, the cameras' resolutions) comes from the latest bundle the engine
published, with no round trip. Values cross by pickling; a camera object
(:meth:`camera`) and a function (:meth:`camera_call`) cannot: use
:meth:`set_camera_control` for camera controls.
"""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import itertools
import os
import subprocess
import sys
import threading
import time
from multiprocessing.connection import Listener
from typing import Any

from openmocap_studio.runtime.core import CoreState, MocapCore
from openmocap_studio.runtime.engine_host import (
    PUBLISH_HZ,
    STATUS_PROPERTIES,
    Bundle,
    RemoteError,
    signal_names,
)
from openmocap_studio.runtime.events import Signal
from openmocap_studio.runtime.shared_frames import FrameReader
from openmocap_studio.runtime.snapshots import CameraSnapshot, FrameSetSnapshot
from openmocap_studio.runtime.wire import recv_message

#: How long the engine process may take to start (imports, numba's cache), s.
START_TIMEOUT_S = 120.0
#: Frame sets kept for :meth:`RemoteCore.stage_history` (the engine's own length).
HISTORY_LENGTH = 6000
#: How much lower the window's scheduling priority is than its engine's (nice
#: levels): when the machine is short of CPU the capture gets it first.
WINDOW_NICENESS = 5
#: How long closing waits for the engine to stop its threads and finish the
#: recordings before it is terminated, s.
CLOSE_TIMEOUT_S = 30.0


class EngineGone(RuntimeError):
    """The engine process ended (crashed or closed) while the window used it."""


class _Pending:
    __slots__ = ("done", "ok", "value")

    def __init__(self) -> None:
        self.done = threading.Event()
        self.ok = False
        self.value: Any = None


class RemoteCore:
    """MocapCore's API over an engine process (see the module docstring).

    Args:
        publish_hz: how often the engine sends the window what changed, Hz.
    """

    def __init__(self, publish_hz: float = PUBLISH_HZ) -> None:
        self._process, connection = _start_engine(publish_hz)
        self._requests = self._messages = connection
        self._ids = itertools.count(1)
        self._send_lock = threading.Lock()
        self._pending: dict[int, _Pending] = {}
        self._status: dict[str, Any] = {}
        self._resolutions: dict[str, tuple[int, int]] = {}
        self._cameras: dict[str, CameraSnapshot | None] = {}
        self._frame_set: FrameSetSnapshot | None = None
        self._history: collections.deque[FrameSetSnapshot] = collections.deque(
            maxlen=HISTORY_LENGTH
        )
        self._data_lock = threading.Lock()
        self._frames = FrameReader()
        self._first_bundle = threading.Event()
        self._gone: str | None = None
        self._closing = False
        self._receiver = threading.Thread(target=self._receive, name="EngineReceiver", daemon=True)
        self._receiver.start()
        if not self._first_bundle.wait(START_TIMEOUT_S) or self._gone:
            reason = self._gone or f"no answer within {START_TIMEOUT_S:.0f} s"
            self._terminate()
            raise EngineGone(f"the capture engine did not start: {reason}")

    # ------------------------------------------------------------- plumbing
    @property
    def engine_pid(self) -> int:
        """The engine process's id (for CPU accounting)."""
        return self._process.pid

    def _exit_code(self, wait_s: float) -> int | None:
        try:
            return self._process.wait(wait_s)
        except subprocess.TimeoutExpired:
            return None

    def _receive(self) -> None:
        while True:
            try:
                message = recv_message(self._messages)
            except (EOFError, OSError):
                break
            except Exception as exc:  # a message that cannot be unpickled here
                print(f"openmocap-studio: engine message lost: {exc}", file=sys.stderr)
                continue
            kind = message[0]
            if kind == "bundle":
                self._apply(message[1])
                self._first_bundle.set()
            elif kind == "event":
                getattr(self, message[1]).emit(*message[2])
            elif kind == "reply":
                _, call_id, ok, value = message
                pending = self._pending.pop(call_id, None)
                if pending is not None:
                    pending.ok, pending.value = ok, value
                    pending.done.set()
            elif kind == "closed":
                break
        code = self._exit_code(1.0)
        self._gone = "closed" if self._closing else f"the engine process ended (exit code {code})"
        for pending in list(self._pending.values()):
            pending.ok, pending.value = False, None
            pending.done.set()
        self._pending.clear()
        self._first_bundle.set()
        if not self._closing:
            self.error.emit(f"the capture engine stopped unexpectedly (exit code {code})")
            self.stateChanged.emit(CoreState.IDLE.value)

    def _apply(self, bundle: Bundle) -> None:
        with self._data_lock:
            self._status = bundle.status
            self._resolutions = bundle.resolutions
            ids = set(bundle.status["camera_ids"])
            for cid in list(self._cameras):
                if cid not in ids:
                    del self._cameras[cid]
            self._cameras.update(self._with_images(bundle))
            if bundle.frame_set_changed:
                self._frame_set = bundle.frame_set
            if bundle.history_reset:
                self._history.clear()
            self._history.extend(bundle.frame_sets)

    def _with_images(self, bundle: Bundle) -> dict[str, CameraSnapshot | None]:
        """The bundle's camera snapshots with their images copied out of shared
        memory. A snapshot whose image the engine has overwritten already (this
        window read it too late) is left out: the camera's snapshot before it
        stays, image and POIs together, until the next bundle."""
        if not bundle.images:
            return bundle.cameras
        cameras = dict(bundle.cameras)
        for cid, ref in bundle.images.items():
            image = self._frames.read(ref, cid)
            if image is None:
                del cameras[cid]
            else:
                cameras[cid] = dataclasses.replace(cameras[cid], image=image)
        return cameras

    def _request(self, op: str, name: str, args: tuple = (), kwargs: dict | None = None) -> Any:
        if self._gone:
            raise EngineGone(f"the capture engine is not running ({self._gone})")
        pending = _Pending()
        with self._send_lock:
            call_id = next(self._ids)
            self._pending[call_id] = pending
            try:
                self._requests.send((call_id, op, name, args, kwargs or {}))
            except (BrokenPipeError, OSError) as exc:
                self._pending.pop(call_id, None)
                raise EngineGone(f"the capture engine is not running ({exc})") from None
        pending.done.wait()
        if pending.ok:
            return pending.value
        if isinstance(pending.value, RemoteError):
            raise pending.value.exception()
        raise EngineGone(f"the capture engine is not running ({self._gone})")

    def _terminate(self) -> None:
        if self._process.poll() is None:
            self._process.terminate()
            if self._exit_code(5.0) is None:
                self._process.kill()
                self._process.wait()
        self._requests.close()
        with self._data_lock:
            self._frames.close()

    def close(self) -> None:
        """Stop the engine (its threads joined, every recording finished) and end
        its process. Idempotent."""
        if self._gone:
            return
        self._closing = True
        with contextlib.suppress(EngineGone):
            self._request("close", "")
        self._exit_code(CLOSE_TIMEOUT_S)
        self._receiver.join(5.0)
        self._terminate()
        self._gone = "closed"

    def stop(self) -> None:
        """Stop and join every engine thread (state IDLE); a no-op once the engine
        process has ended (it stopped its threads as it ended)."""
        if self._gone:
            return
        self._request("call", "stop")

    # ------------------------------------------------- read from the bundle
    def latest_camera(self, camera_id: str) -> CameraSnapshot | None:
        with self._data_lock:
            return self._cameras.get(camera_id)

    def latest_frame_set(self) -> FrameSetSnapshot | None:
        with self._data_lock:
            return self._frame_set

    def stage_history(self, seconds: float = 5.0) -> list[FrameSetSnapshot]:
        with self._data_lock:
            items = list(self._history)
        if not items:
            return []
        end = items[-1].time_s
        return [s for s in items if 0.0 <= end - s.time_s <= seconds]

    def camera_resolution(self, camera_id: str) -> tuple[int, int]:
        with self._data_lock:
            size = self._resolutions.get(camera_id)
        if size is not None:
            return size
        return tuple(self._request("call", "camera_resolution", (camera_id,)))  # raises

    # ------------------------------------------- what cannot cross processes
    @property
    def take_recorder(self) -> Any:
        """Not available in the window's process: :meth:`take_stats` has its counts."""
        return None

    def camera(self, camera_id: str) -> Any:
        raise RuntimeError(
            f"camera {camera_id!r} lives in the capture engine's process: "
            "use set_camera_control for its controls"
        )

    def camera_call(self, camera_id: str, fn: Any, timeout: float = 3.0) -> Any:
        raise RuntimeError(
            "a function cannot be sent to the capture engine's process: use set_camera_control"
        )

    # ----------------------------------------------------- scripted capture
    def scripted_capture(self, args: Any) -> RemoteScriptedCapture:
        """The ``--duration S -o OUT`` capture of ``args``, run in the engine."""
        return RemoteScriptedCapture(self, args)

    def _host(self, name: str, *args: Any) -> Any:
        return self._request("host", name, args)


def yield_cpu_to_engine(niceness: int = WINDOW_NICENESS) -> bool:
    """Lower the calling thread's scheduling priority (and that of every thread it
    starts from now on: Linux keeps a nice value per thread) below the engine
    process's, so that a busy window, its software OpenGL or a slow slot lose CPU
    before the capture does. Call it on the GUI thread after the engine started
    (the engine must not inherit it). True when done; False where the platform
    has no nice levels."""
    nice = getattr(os, "nice", None)
    if nice is None:
        return False
    try:
        nice(niceness)
    except OSError:
        return False
    return True


def _start_engine(publish_hz: float) -> tuple[subprocess.Popen, Any]:
    """Start the engine process and accept its connection (EngineGone when it does
    not connect: it failed to start)."""
    authkey = os.urandom(32)
    listener = Listener(authkey=authkey)  # a Unix socket (a named pipe on Windows)
    code = "from openmocap_studio.runtime.engine_host import main; main()"
    process = subprocess.Popen(
        [sys.executable, "-c", code, str(listener.address), repr(float(publish_hz))],
        stdin=subprocess.PIPE,
    )
    assert process.stdin is not None
    process.stdin.write(authkey.hex().encode() + b"\n")
    process.stdin.close()
    accepted: list[Any] = []

    def accept() -> None:
        try:
            accepted.append(listener.accept())
        except (OSError, EOFError) as exc:  # closed below, or a bad key
            accepted.append(exc)

    acceptor = threading.Thread(target=accept, name="EngineAccept", daemon=True)
    acceptor.start()
    deadline = time.monotonic() + START_TIMEOUT_S
    while acceptor.is_alive() and process.poll() is None and time.monotonic() < deadline:
        acceptor.join(0.05)
    if not accepted or not hasattr(accepted[0], "recv"):
        listener.close()
        if process.poll() is None:
            process.kill()
        code_ = process.wait()
        why = accepted[0] if accepted else f"exit code {code_}"
        raise EngineGone(f"the capture engine did not start: {why}")
    listener.close()
    return process, accepted[0]


class RemoteScriptedCapture:
    """ScriptedCapture's ``start`` / ``poll`` / ``finish``, run next to the core in
    the engine process (runtime/scripted_capture.py)."""

    def __init__(self, core: RemoteCore, args: Any) -> None:
        self.core = core
        self.args = args

    def start(self) -> None:
        self.core._host("script_start", self.args)

    def poll(self) -> bool:
        return bool(self.core._host("script_poll"))

    def finish(self) -> Any:
        return self.core._host("script_finish")


# MocapCore's signals, methods and properties, generated from the class so the
# façade cannot drift from it.
def _remote_method(name: str) -> Any:
    def method(self: RemoteCore, *args: Any, **kwargs: Any) -> Any:
        return self._request("call", name, args, kwargs)

    method.__name__ = name
    method.__doc__ = getattr(MocapCore, name).__doc__
    return method


def _status_property(name: str) -> property:
    def get(self: RemoteCore) -> Any:
        with self._data_lock:
            if name in self._status:
                return self._status[name]
        return self._request("get", name)

    return property(get, doc=getattr(MocapCore, name).__doc__)


def _remote_property(name: str) -> property:
    def get(self: RemoteCore) -> Any:
        return self._request("get", name)

    return property(get, doc=getattr(MocapCore, name).__doc__)


def _build() -> None:
    local = set(vars(RemoteCore))
    for name in signal_names(MocapCore):
        signal = Signal(*getattr(MocapCore, name).types)
        signal.__set_name__(RemoteCore, name)
        setattr(RemoteCore, name, signal)
    members: dict[str, Any] = {}
    for klass in reversed(MocapCore.__mro__[:-1]):  # the façade's parts, then itself
        members.update(vars(klass))
    for name, member in members.items():
        if name.startswith("_") or name in local or name in ("instance", "reset_instance"):
            continue
        if isinstance(member, property):
            make = _status_property if name in STATUS_PROPERTIES else _remote_property
            setattr(RemoteCore, name, make(name))
        elif callable(member):
            setattr(RemoteCore, name, _remote_method(name))


_build()

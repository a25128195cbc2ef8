"""Signals without Qt: what the engine tells its listeners (state, names, errors…).

The engine runs with no Qt at all (headless capture, scripts, camera nodes), so
its notifications are plain Python: ``core.error.connect(fn)``, ``emit(...)``.
In a process that has a Qt application, a slot connected from the thread that
made the emitter (the GUI thread) is called the way Qt's automatic connection
would call it: directly when the signal is emitted on that thread, queued to
that thread's event loop when emitted on another (a camera or the capture
thread) — so widgets are only ever touched on the GUI thread. Qt is imported
only when the process already has it.
"""

from __future__ import annotations

import sys
import threading
from collections.abc import Callable
from typing import Any

Slot = Callable[..., Any]


class Signal:
    """Declared on a class like Qt's ``Signal(str)``; each instance gets its own
    :class:`BoundSignal` (the argument types are documentation)."""

    def __init__(self, *types: type) -> None:
        self.types = types
        self.name = ""

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    def __get__(self, obj: Any, owner: type | None = None) -> Any:
        if obj is None:
            return self
        bound = obj.__dict__.get(self.name)
        if bound is None:
            bound = obj.__dict__.setdefault(self.name, BoundSignal(self.name))
        return bound


class BoundSignal:
    """One emitter's signal: ``connect`` / ``disconnect`` / ``emit`` (thread-safe)."""

    def __init__(self, name: str = "") -> None:
        self.name = name
        self._slots: list[tuple[Slot, threading.Thread]] = []
        self._lock = threading.Lock()

    def connect(self, slot: Slot) -> None:
        """Call ``slot(*args)`` on every emit; a slot connected on the GUI thread runs
        there (see the module docstring)."""
        if not callable(slot):
            raise TypeError(f"{self.name}: {slot!r} is not callable")
        home = threading.current_thread()
        if home is threading.main_thread():
            _relay()  # created on this thread, so queued calls land here
        with self._lock:
            self._slots.append((slot, home))

    def disconnect(self, slot: Slot | None = None) -> None:
        """Remove ``slot`` (every slot without an argument); RuntimeError when it
        was not connected."""
        with self._lock:
            if slot is None:
                self._slots.clear()
                return
            for i, (s, _) in enumerate(self._slots):
                if s == slot:
                    del self._slots[i]
                    return
        raise RuntimeError(f"{self.name}: {slot!r} is not connected")

    def emit(self, *args: Any) -> None:
        with self._lock:
            slots = list(self._slots)
        here = threading.current_thread()
        for slot, home in slots:
            relay = _relay() if home is threading.main_thread() and here is not home else None
            if relay is not None:
                relay.post(slot, args)
            else:
                _call(slot, args)


def _call(slot: Slot, args: tuple[Any, ...]) -> None:
    """Run a slot; its exception goes to ``sys.excepthook`` (as Qt does with a
    failing slot), never back into the engine thread that emitted."""
    try:
        slot(*args)
    except Exception:
        sys.excepthook(*sys.exc_info())


_RELAY: Any = None
_RELAY_LOCK = threading.Lock()


def _relay() -> Any:
    """The Qt relay of the main thread when this process has a Qt application (made
    on the main thread the first time it is asked there), else None."""
    global _RELAY
    if _RELAY is not None:
        return _RELAY
    qtcore = sys.modules.get("PySide6.QtCore")
    if qtcore is None or qtcore.QCoreApplication.instance() is None:
        return None
    if threading.current_thread() is not threading.main_thread():
        return None
    with _RELAY_LOCK:
        if _RELAY is None:
            _RELAY = _make_relay(qtcore)
    return _RELAY


def _make_relay(qtcore: Any) -> Any:
    class QtRelay(qtcore.QObject):
        """Lives on the main thread: a call posted from any thread runs there."""

        posted = qtcore.Signal(object)

        def __init__(self) -> None:
            super().__init__()
            self.posted.connect(self._run, qtcore.Qt.ConnectionType.QueuedConnection)

        def post(self, slot: Slot, args: tuple[Any, ...]) -> None:
            self.posted.emit((slot, args))

        def _run(self, item: tuple[Slot, tuple[Any, ...]]) -> None:
            _call(*item)

    return QtRelay()

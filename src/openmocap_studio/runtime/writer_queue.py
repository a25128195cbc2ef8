"""Recording writers on their own thread, behind a bounded queue.

The capture thread hands each frame set's :class:`Reconstruction` to a
:class:`QueuedWriter` and goes on: a disk that stalls (a network drive, a busy
laptop flushing its cache) delays the file, never the cameras. The queue is
bounded; past its high-water mark the owner is told once (the writer is
falling behind), and only a full queue makes the capture wait — recorded data
is never dropped.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable
from typing import Any

#: Frame sets a writer may have queued (≈ 20 s at 100 Hz).
QUEUE_FRAMES = 2000
#: Share of the queue past which ``on_behind`` is called (once per crossing).
HIGH_WATER = 0.5

_CLOSE = object()


class QueuedWriter:
    """Wraps an output writer (``write_frame(rec)`` / ``close()``, already open):
    :meth:`write_frame` queues, a thread writes.

    Attributes:
        frames: frame sets accepted so far.
        error: the exception that stopped the writer thread, or None. Frames queued
            after it are not written; the owner finishes the recording.
    """

    def __init__(
        self,
        writer: Any,
        *,
        max_frames: int = QUEUE_FRAMES,
        on_behind: Callable[[int], None] | None = None,
    ) -> None:
        self.writer = writer
        self.frames = 0
        self.error: BaseException | None = None
        self._queue: queue.Queue[Any] = queue.Queue(maxsize=max(1, int(max_frames)))
        self._high = max(1, int(HIGH_WATER * max_frames))
        self._on_behind = on_behind
        self._warned = False
        self._closed = False
        name = f"Writer-{type(writer).__name__}"
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    @property
    def queued(self) -> int:
        """Frame sets waiting to be written."""
        return self._queue.qsize()

    def write_frame(self, reconstruction: Any) -> None:
        """Queue one frame set (waits only when the queue is full)."""
        if self._closed:
            raise ValueError("write_frame after close")
        self._queue.put(reconstruction)
        self.frames += 1
        queued = self._queue.qsize()
        if queued >= self._high and not self._warned:
            self._warned = True
            if self._on_behind is not None:
                self._on_behind(queued)
        elif queued < self._high // 2:
            self._warned = False

    def close(self) -> None:
        """Write everything queued, close the writer, join the thread (idempotent).
        Raises the writer's error, if it had one."""
        if not self._closed:
            self._closed = True
            self._queue.put(_CLOSE)
            self._thread.join()
        if self.error is not None:
            raise self.error

    def __getattr__(self, name: str) -> Any:
        # Everything else (path, rows_written, names...) is the wrapped writer's.
        return getattr(self.writer, name)

    def _run(self) -> None:
        try:
            while True:
                item = self._queue.get()
                if item is _CLOSE:
                    return
                if self.error is None:
                    try:
                        self.writer.write_frame(item)
                    except Exception as exc:
                        self.error = exc
        finally:
            try:
                self.writer.close()
            except Exception as exc:
                if self.error is None:
                    self.error = exc

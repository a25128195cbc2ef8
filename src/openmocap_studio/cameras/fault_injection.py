"""A live camera that misbehaves on purpose: the faults of real rigs, for tests and demos.

:class:`FaultInjectingCamera` turns a seekable camera (a non-realtime
:class:`~openmocap_studio.cameras.synthetic.SyntheticCamera`, a replayed take)
into a free-running one paced by the wall clock: frame ``i`` is due at
``t0 + i / fps`` and carries index ``i`` and ``time_s = i / fps``, whatever
happened before, so frames lost to a fault leave gaps (never shifted indices),
as with a real camera whose frames are numbered by its clock.

Faults (:class:`Fault`), each over the frames ``[at, at + frames)``:

- ``"unplug"``: ``read`` raises CameraError and so does ``open`` until the
  window's time has passed (a cable pulled, then plugged back);
- ``"stop"``: ``read`` blocks, delivering nothing, until the window's time has
  passed (or ``close``), then raises CameraError (a driver's read timeout);
- ``"late"``: each frame is delivered ``delay_s`` after it was due;
- ``"wrong_size"``: the frames come at another size (a driver that switched
  mode): ``size`` px, the inner image resized.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass

import cv2

from openmocap_studio.cameras.base import AbstractCamera, CameraError
from openmocap_studio.errors import InputError
from openmocap_studio.model.frame import Frame

FAULT_KINDS = ("unplug", "stop", "late", "wrong_size")


@dataclass(frozen=True)
class Fault:
    """One fault over frames ``[at, at + frames)`` (see the module docstring)."""

    kind: str
    at: int
    frames: int = 1
    delay_s: float = 0.0
    size: tuple[int, int] = (0, 0)

    def __post_init__(self) -> None:
        if self.kind not in FAULT_KINDS:
            raise InputError(f"unknown fault {self.kind!r} (faults: {', '.join(FAULT_KINDS)})")
        if self.at < 0 or self.frames < 1:
            raise InputError(f"fault {self.kind!r}: needs at >= 0 and frames >= 1")

    def covers(self, index: int) -> bool:
        return self.at <= index < self.at + self.frames


class FaultInjectingCamera(AbstractCamera):
    """Wraps ``inner`` (seekable) as a paced live camera with ``faults``.

    ``index_base`` and ``offset_s`` make a free-running camera: its frame ``i`` is
    numbered ``index_base + i`` and stamped (and delivered) ``offset_s + i / fps``.

    Attributes:
        delivered: the inner frame numbers ``i`` handed out by ``read`` (any size).
        delivered_ok: those of the right size.
    """

    def __init__(
        self,
        inner: AbstractCamera,
        faults: Sequence[Fault] = (),
        *,
        fps: float | None = None,
        index_base: int = 0,
        offset_s: float = 0.0,
    ) -> None:
        self.inner = inner
        # A free-running camera's own numbering and clock phase: its frame i is
        # numbered index_base + i and exposed offset_s after the rig's frame i.
        self.index_base = int(index_base)
        self.offset_s = float(offset_s)
        self.faults = tuple(faults)
        self.camera_id = inner.camera_id
        self._fps = float(fps if fps is not None else inner.fps)
        self._closed = threading.Event()
        self._t0: float | None = None
        self._next = 0
        self.delivered: list[int] = []
        self.delivered_ok: list[int] = []
        self.opens = 0

    @property
    def resolution(self) -> tuple[int, int]:
        return self.inner.resolution

    @property
    def paced(self) -> bool:
        return self.inner.paced

    @property
    def fps(self) -> float:
        return self._fps

    def _fault(self, kind: str, index: int) -> Fault | None:
        return next((f for f in self.faults if f.kind == kind and f.covers(index)), None)

    def _now_index(self) -> int:
        """The frame the camera's clock is on."""
        if self._t0 is None:
            return 0
        return int((time.perf_counter() - self._t0) * self._fps)

    def _due(self, index: int) -> float:
        assert self._t0 is not None
        return self._t0 + self.offset_s + index / self._fps

    def open(self) -> None:
        if self._t0 is None:
            self._t0 = time.perf_counter()  # the camera's clock runs from the first try
        index = self._now_index()
        if self._fault("unplug", index) is not None:
            raise CameraError(f"{self.camera_id}: no such device (unplugged)")
        self.inner.open()
        self._closed.clear()
        self.opens += 1
        # Frames that went by while it was closed are lost: resume on the clock.
        self._next = max(self._next, index)

    def close(self) -> None:
        self._closed.set()
        self.inner.close()

    def read(self) -> Frame | None:
        if self._closed.is_set():
            raise CameraError(f"{self.camera_id}: closed")
        if self._t0 is None:
            self._t0 = time.perf_counter()
        index = self._next
        wait = self._due(index) - time.perf_counter()
        if wait > 0 and self._closed.wait(wait):
            raise CameraError(f"{self.camera_id}: closed")
        if self._fault("unplug", index) is not None:
            raise CameraError(f"{self.camera_id}: unplugged")
        stop = self._fault("stop", index)
        if stop is not None:
            # Nothing comes until the stall is over; then the driver gives up.
            end = self._due(stop.at + stop.frames)
            self._closed.wait(max(0.0, end - time.perf_counter()))
            self._next = stop.at + stop.frames
            raise CameraError(f"{self.camera_id}: no frame (stopped delivering)")
        late = self._fault("late", index)
        if late is not None and late.delay_s > 0:
            self._closed.wait(late.delay_s)
        self.inner.seek(index)
        frame = self.inner.read()
        if frame is None:
            return None
        self._next = index + 1
        image = frame.image
        wrong = self._fault("wrong_size", index)
        if wrong is not None:
            w, h = (
                wrong.size if wrong.size != (0, 0) else (image.shape[1] // 2, image.shape[0] // 2)
            )
            image = cv2.resize(image, (int(w), int(h)), interpolation=cv2.INTER_AREA)
        else:
            self.delivered_ok.append(index)
        self.delivered.append(index)
        return Frame(
            image, self.index_base + index, self.offset_s + index / self._fps, self.camera_id
        )

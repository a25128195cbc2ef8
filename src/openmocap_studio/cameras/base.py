"""The camera stage."""

from __future__ import annotations

from abc import ABC, abstractmethod
from types import TracebackType

from openmocap_studio.model.frame import Frame


class CameraError(RuntimeError):
    """The camera failed (unplugged, driver error); the message says which and why."""


class AbstractCamera(ABC):
    """A source of frames: ``open`` → ``read`` … → ``close``.

    ``read`` returns the next :class:`Frame` (blocking up to one frame period for
    live cameras), or None at the end of a finite source. A replayed camera whose
    frame file is missing skips that index (a dropped frame): the next Frame
    carries the next index that exists. Raises CameraError on a device fault.
    """

    camera_id: str = ""

    @abstractmethod
    def open(self) -> None: ...

    @abstractmethod
    def read(self) -> Frame | None: ...

    @abstractmethod
    def close(self) -> None: ...

    @property
    @abstractmethod
    def resolution(self) -> tuple[int, int]:
        """``(width, height)`` px."""

    @property
    @abstractmethod
    def fps(self) -> float:
        """Nominal frames per second."""

    @property
    def paced(self) -> bool:
        """Frames come at the device's own rate and cannot wait for the studio (a
        live camera: one it does not read in time is lost). False for a source that
        delivers when asked (a replayed take, an unpaced synthetic camera): the
        studio then reads it no faster than it processes."""
        return True

    @property
    def frame_count(self) -> int | None:
        """Frames in a finite source (a take), None for a live camera."""
        return None

    @property
    def ready_when_open(self) -> bool:
        """True when a successful ``open`` means frames are coming (a camera node
        that is connected): a lost camera is then shown back at once, and frame
        sets wait for it from its first frame. False (most cameras): back when a
        frame has come."""
        return False

    def tuning_frames(self) -> list:
        """Frames spread over a recorded source, ``(H, W)`` uint8 each, from which a
        detector's automatic settings are chosen before it runs (the frames
        ``process`` would choose from); ``[]`` for a live camera, whose detector
        chooses from its first frames as they come."""
        return []

    def seek(self, index: int) -> None:
        """Next ``read`` returns frame ``index`` (finite sources only)."""
        raise NotImplementedError(f"{type(self).__name__} cannot seek")

    def __enter__(self) -> AbstractCamera:
        self.open()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

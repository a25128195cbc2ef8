"""A camera that replays one camera of a recorded or rendered take folder."""

from __future__ import annotations

import threading
from collections.abc import Callable
from os import PathLike
from pathlib import Path

from openmocap_studio.cameras.base import AbstractCamera, CameraError
from openmocap_studio.errors import DamagedFrameError, InputError
from openmocap_studio.io.take import TakeInfo, read_frame, read_take, warn_damaged
from openmocap_studio.model.frame import Frame


class ReplayCamera(AbstractCamera):
    """Frames of camera ``camera_id`` of a take, in index order, as fast as they are read.

    A missing frame file is a dropped frame: :meth:`read` skips it, so the next
    Frame carries the next index that exists (the studio counts the gap as
    dropped), and :meth:`read_index` returns None for it. So is a frame file that
    cannot be decoded (truncated, corrupt; file-formats.md §1): ``on_damaged``
    gets its DamagedFrameError the first time it is read (default: a warning on
    stderr) and :attr:`damaged_paths` lists it. At the end :meth:`read` returns
    None, or starts again at frame 0 when ``loop`` (indices and times then
    repeat). ``time_s`` comes from the camera's ``timestamps.csv`` when the take
    has one, else ``index / fps``.

    Raises InputError (naming take.json) for an unknown camera id, and lets the
    take's InputError through for a bad take or a frame of the wrong size or bit
    depth.
    """

    def __init__(
        self,
        take: TakeInfo | str | PathLike[str],
        camera_id: str,
        *,
        loop: bool = False,
        on_damaged: Callable[[DamagedFrameError], object] | None = None,
    ) -> None:
        self.take = take if isinstance(take, TakeInfo) else read_take(take)
        if camera_id not in self.take:
            raise InputError(
                f"no camera {camera_id!r} in this take (cameras: {', '.join(self.take.ids)})",
                self.take.json_path,
            )
        self.camera_id = camera_id
        self.loop = loop
        self._camera = self.take.camera(camera_id)
        self._times = self.take.timestamps(camera_id)
        self._next = 0
        self._closed = False
        self._lock = threading.Lock()
        self._on_damaged = on_damaged or warn_damaged
        # index -> file of the frames that could not be decoded (reported once each).
        self._damaged: dict[int, Path] = {}
        self._damaged_lock = threading.Lock()

    # ------------------------------------------------------------ AbstractCamera
    @property
    def paced(self) -> bool:
        return False

    def tuning_frames(self) -> list:
        from openmocap_studio.pipeline.detection.take_settings import sample_frames

        return sample_frames(self.take, self.camera_id)

    def open(self) -> None:
        with self._lock:
            self._closed = False

    def close(self) -> None:
        with self._lock:
            self._closed = True

    @property
    def resolution(self) -> tuple[int, int]:
        return (self._camera.width, self._camera.height)

    @property
    def fps(self) -> float:
        return self.take.fps

    @property
    def frame_count(self) -> int:
        return self.take.frame_count

    @property
    def damaged_paths(self) -> list[Path]:
        """The frame files of this camera found so far that cannot be decoded (read
        as dropped frames), in the order they were met."""
        with self._damaged_lock:
            return list(self._damaged.values())

    @property
    def position(self) -> int:
        """The index the next :meth:`read` starts looking at."""
        return self._next

    def seek(self, index: int) -> None:
        """Next :meth:`read` returns frame ``index`` (or the next one that exists);
        ``index == frame_count`` seeks to the end. IndexError outside that range."""
        if not 0 <= index <= self.frame_count:
            raise IndexError(f"{self.camera_id}: frame {index} is outside 0..{self.frame_count}")
        with self._lock:
            self._next = int(index)

    def read(self) -> Frame | None:
        """The next Frame that has a file, or None at the end (never None when
        looping over a take that has at least one frame of this camera)."""
        with self._lock:
            if self._closed:
                raise CameraError(f"replay camera {self.camera_id!r} is closed")
            wrapped = False
            while True:
                while self._next < self.frame_count:
                    index = self._next
                    self._next += 1
                    frame = self._load(index)
                    if frame is not None:
                        return frame
                if not self.loop or wrapped or self.frame_count == 0:
                    return None
                # One wrap per call: a camera with no frame at all ends instead of spinning.
                self._next = 0
                wrapped = True

    def read_index(self, index: int) -> Frame | None:
        """Frame ``index`` without moving the read position; None when this camera
        dropped it. IndexError outside ``0 .. frame_count - 1``."""
        if not 0 <= index < self.frame_count:
            raise IndexError(
                f"{self.camera_id}: frame {index} is outside 0..{self.frame_count - 1}"
            )
        return self._load(int(index))

    # ---------------------------------------------------------------- helpers
    def _load(self, index: int) -> Frame | None:
        if index in self._damaged:
            return None  # known damaged (a loop or a seek came back): not decoded again
        image = read_frame(self.take, self.camera_id, index, on_damaged=self._damaged_frame)
        if image is None:
            return None
        time_s = self._times.get(index, index / self.take.fps)
        return Frame(image=image, index=index, time_s=time_s, camera_id=self.camera_id)

    def _damaged_frame(self, error: DamagedFrameError) -> None:
        index = error.index if error.index is not None else -1
        with self._damaged_lock:
            first = index not in self._damaged
            self._damaged[index] = error.path
        if first:
            self._on_damaged(error)

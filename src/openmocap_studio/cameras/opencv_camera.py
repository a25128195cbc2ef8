"""A camera read through OpenCV's ``VideoCapture``: a webcam (UVC/V4L2) or a video file.

Devices are opened by index (``0``) or device path (``"/dev/video2"``), with the
V4L2 backend on Linux and OpenCV's default backend elsewhere. The settings asked
for (resolution, frame rate, exposure, gain, auto-exposure off) are applied where
the driver allows and read back: :attr:`OpenCVCamera.actual` says what the
driver really gave. Frames are converted to 8-bit gray and stamped on arrival.

A video file opened through the same class is a camera too (the original's AVI
camera): frames are numbered from 0, timed by the file's own clock, it can
seek, and :meth:`OpenCVCamera.read` returns None at its end (or loops).
"""

from __future__ import annotations

import math
import os
import re
import sys
import threading
import time
from dataclasses import dataclass
from os import PathLike
from pathlib import Path

import cv2
import numpy as np

from openmocap_studio.cameras.base import AbstractCamera, CameraError
from openmocap_studio.errors import InputError
from openmocap_studio.model.frame import Frame

#: The clock every live camera stamps its frames with (seconds since this module
#: was imported), so that cameras of one rig can be grouped by timestamp.
CLOCK_EPOCH = time.monotonic()

_DEVICE_PATH = re.compile(r"^/dev/video(\d+)$")

# V4L2's auto-exposure menu through OpenCV: 1 = manual, 3 = aperture priority
# (auto). DirectShow / MSMF take 0.25 (manual) and 0.75 (auto).
_AUTO_EXPOSURE_OFF = 1.0 if sys.platform.startswith("linux") else 0.25
_AUTO_EXPOSURE_ON = 3.0 if sys.platform.startswith("linux") else 0.75


def camera_clock() -> float:
    """Seconds on the shared live-camera clock (:data:`CLOCK_EPOCH`)."""
    return time.monotonic() - CLOCK_EPOCH


@dataclass(frozen=True)
class CameraSettings:
    """What a driver reports back after the settings were applied.

    Attributes:
        width, height: frame size px.
        fps: frame rate the driver claims (0 when it does not say).
        exposure, gain: the driver's own units (NaN when it has no such control).
        auto_exposure: the driver's auto-exposure value (NaN when unknown).
        backend: OpenCV backend name ("V4L2", "FFMPEG", ...).
    """

    width: int
    height: int
    fps: float
    exposure: float
    gain: float
    auto_exposure: float
    backend: str


def to_gray(image: np.ndarray) -> np.ndarray:
    """``(H, W)`` uint8 gray from what a VideoCapture returned: gray, BGR or BGRA
    (8 bit), or 16-bit gray (scaled down by 256)."""
    if image.dtype == np.uint16:
        image = (image >> 8).astype(np.uint8)
    if image.dtype != np.uint8:
        raise CameraError(f"frames are {image.dtype}, expected 8-bit")
    if image.ndim == 2:
        return image
    if image.ndim == 3 and image.shape[2] == 1:
        return np.ascontiguousarray(image[:, :, 0])
    if image.ndim == 3 and image.shape[2] == 3:
        return cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    if image.ndim == 3 and image.shape[2] == 4:
        return cv2.cvtColor(image, cv2.COLOR_BGRA2GRAY)
    raise CameraError(f"frames have shape {image.shape}, expected gray or BGR")


def _device_index(source: int | str | PathLike[str]) -> int | None:
    """The device number of ``0``, ``"0"`` or ``"/dev/video0"``; None for a file."""
    if isinstance(source, bool):
        raise InputError(f"camera source {source!r} is neither a device nor a file", "camera")
    if isinstance(source, int):
        if source < 0:
            raise InputError(f"device index must be >= 0, got {source}", "camera")
        return source
    text = os.fspath(source)
    if text.isdigit():
        return int(text)
    match = _DEVICE_PATH.match(text)
    return int(match[1]) if match else None


class OpenCVCamera(AbstractCamera):
    """A webcam or a video file through ``cv2.VideoCapture`` (see the module docstring).

    Args:
        source: device index, device path (``/dev/videoN``) or video file path.
        camera_id: None = ``"cam<N>"`` for device N, the file's stem for a file.
        width, height, fps: asked of a device (None = the driver's default).
        exposure, gain: asked of a device, in the driver's units (None = leave).
        auto_exposure: False turns auto-exposure off (markers need a fixed
            exposure); True turns it on; None leaves it.
        backend: an OpenCV ``CAP_*`` constant; None = V4L2 for devices on Linux,
            the default backend otherwise.
        realtime: a file is paced at its frame rate (as a live camera would be).
        loop: a file starts again after its last frame (indices keep counting).
        read_timeout_s: a device that delivers nothing for this long raises
            CameraError (where the backend supports a read timeout).

    Raises InputError for a video file that does not exist. Device problems
    surface as CameraError from :meth:`open` / :meth:`read` (the runtime marks the
    camera lost and retries).
    """

    def __init__(
        self,
        source: int | str | PathLike[str],
        *,
        camera_id: str | None = None,
        width: int | None = None,
        height: int | None = None,
        fps: float | None = None,
        exposure: float | None = None,
        gain: float | None = None,
        auto_exposure: bool | None = False,
        backend: int | None = None,
        realtime: bool = False,
        loop: bool = False,
        read_timeout_s: float = 2.0,
    ) -> None:
        self.device = _device_index(source)
        self.path = None if self.device is not None else Path(source)
        if self.path is not None and not self.path.is_file():
            raise InputError("video file not found", self.path)
        for name, value in (("width", width), ("height", height)):
            if value is not None and (isinstance(value, bool) or int(value) <= 0):
                raise InputError(f"{name} must be a positive integer, got {value!r}", "camera")
        if fps is not None and not (math.isfinite(fps) and fps > 0):
            raise InputError(f"fps must be positive, got {fps!r}", "camera")
        self.camera_id = camera_id or (
            f"cam{self.device}" if self.device is not None else self.path.stem  # type: ignore[union-attr]
        )
        self.requested = {
            "width": width,
            "height": height,
            "fps": fps,
            "exposure": exposure,
            "gain": gain,
            "auto_exposure": auto_exposure,
        }
        if backend is None:
            linux = sys.platform.startswith("linux")
            backend = cv2.CAP_V4L2 if self.device is not None and linux else cv2.CAP_ANY
        self.backend = int(backend)
        self.realtime = bool(realtime)
        self.loop = bool(loop)
        self.read_timeout_s = float(read_timeout_s)
        self.actual: CameraSettings | None = None
        self._cap: cv2.VideoCapture | None = None
        self._lock = threading.Lock()  # guards _cap against close() during read()
        self._reading = False
        self._closing = False
        self._index = 0  # next frame's index
        self._base = 0  # index of the file's frame 0 (after loops)
        self._first_time: float | None = None
        self._pace: tuple[float, int] | None = None
        self._file_frames: int | None = None
        self._resync = False

    # ----------------------------------------------------------- description
    @property
    def is_file(self) -> bool:
        return self.path is not None

    @property
    def source_name(self) -> str:
        return str(self.path) if self.path is not None else f"/dev/video{self.device}"

    def __repr__(self) -> str:
        return f"OpenCVCamera({self.source_name!r}, camera_id={self.camera_id!r})"

    @property
    def resolution(self) -> tuple[int, int]:
        if self.actual is None:
            self._probe()
        assert self.actual is not None
        return self.actual.width, self.actual.height

    @property
    def paced(self) -> bool:
        """A device always; a video file only when paced at its frame rate."""
        return not self.is_file or self.realtime

    @property
    def fps(self) -> float:
        if self.actual is None:
            self._probe()
        assert self.actual is not None
        if self.actual.fps > 0:
            return self.actual.fps
        return float(self.requested["fps"] or 30.0)

    @property
    def frame_count(self) -> int | None:
        if not self.is_file or self.loop:
            return None
        if self.actual is None:
            self._probe()
        return self._file_frames

    # -------------------------------------------------------------- control
    def _probe(self) -> None:
        """Open once to learn the size and rate (the runtime needs them before the
        camera thread opens it); the capture stays open for the first ``open``."""
        self.open()

    def _create(self) -> cv2.VideoCapture:
        if self.path is not None:
            return cv2.VideoCapture(str(self.path), self.backend)
        if sys.platform.startswith("linux") and not Path(f"/dev/video{self.device}").exists():
            raise CameraError(
                f"camera {self.camera_id!r}: no device /dev/video{self.device} "
                "(not plugged in? `v4l2-ctl --list-devices` lists the cameras)"
            )
        cap = cv2.VideoCapture(int(self.device), self.backend)  # type: ignore[arg-type]
        return cap

    def open(self) -> None:
        with self._lock:
            self._closing = False
            if self._cap is not None:
                return
            cap = self._create()
            if not cap.isOpened():
                cap.release()
                if self.path is not None:
                    raise CameraError(f"camera {self.camera_id!r}: cannot decode {self.path}")
                raise CameraError(
                    f"camera {self.camera_id!r}: cannot open {self.source_name} "
                    "(in use by another program, or no permission: add the user to the "
                    "'video' group)"
                )
            if self.path is None:
                self._apply_settings(cap)
            self.actual = self._read_back(cap)
            if self.path is not None:
                count = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
                self._file_frames = count if count > 0 else None
                self._index, self._base = 0, 0
            self._cap = cap
            self._pace = None
            # A device reopened after a fault: frames it missed meanwhile are gone,
            # so its numbering picks up where the clock says it is (not shifted).
            self._resync = self.path is None and self._first_time is not None

    def _apply_settings(self, cap: cv2.VideoCapture) -> None:
        r = self.requested
        if self.read_timeout_s > 0 and hasattr(cv2, "CAP_PROP_READ_TIMEOUT_MSEC"):
            cap.set(cv2.CAP_PROP_READ_TIMEOUT_MSEC, 1e3 * self.read_timeout_s)
        # Ask for MJPG first: most UVC webcams reach their full rate only with it.
        cap.set(cv2.CAP_PROP_FOURCC, cv2.VideoWriter_fourcc(*"MJPG"))
        if r["width"] is not None:
            cap.set(cv2.CAP_PROP_FRAME_WIDTH, float(r["width"]))
        if r["height"] is not None:
            cap.set(cv2.CAP_PROP_FRAME_HEIGHT, float(r["height"]))
        if r["fps"] is not None:
            cap.set(cv2.CAP_PROP_FPS, float(r["fps"]))
        if r["auto_exposure"] is not None:
            value = _AUTO_EXPOSURE_ON if r["auto_exposure"] else _AUTO_EXPOSURE_OFF
            cap.set(cv2.CAP_PROP_AUTO_EXPOSURE, value)
        if r["exposure"] is not None:
            cap.set(cv2.CAP_PROP_EXPOSURE, float(r["exposure"]))
        if r["gain"] is not None:
            cap.set(cv2.CAP_PROP_GAIN, float(r["gain"]))
        cap.set(cv2.CAP_PROP_BUFFERSIZE, 1)  # the newest frame, not a stale queue

    def _read_back(self, cap: cv2.VideoCapture) -> CameraSettings:
        def get(prop: int) -> float:
            value = float(cap.get(prop))
            return value if math.isfinite(value) else math.nan

        width, height = int(get(cv2.CAP_PROP_FRAME_WIDTH)), int(get(cv2.CAP_PROP_FRAME_HEIGHT))
        if width <= 0 or height <= 0:
            raise CameraError(f"camera {self.camera_id!r}: the driver reports no frame size")
        try:
            backend = cap.getBackendName()
        except cv2.error:
            backend = "?"
        fps = get(cv2.CAP_PROP_FPS)
        return CameraSettings(
            width=width,
            height=height,
            fps=fps if fps > 0 else 0.0,
            exposure=get(cv2.CAP_PROP_EXPOSURE),
            gain=get(cv2.CAP_PROP_GAIN),
            auto_exposure=get(cv2.CAP_PROP_AUTO_EXPOSURE),
            backend=backend,
        )

    def set_control(self, name: str, value: float) -> float:
        """Change one control live ("exposure", "gain", "fps", "auto_exposure") and
        return what the driver reads back (NaN when it has no such control)."""
        props = {
            "exposure": cv2.CAP_PROP_EXPOSURE,
            "gain": cv2.CAP_PROP_GAIN,
            "fps": cv2.CAP_PROP_FPS,
            "auto_exposure": cv2.CAP_PROP_AUTO_EXPOSURE,
        }
        if name not in props:
            raise InputError(f"unknown control {name!r} (controls: {', '.join(props)})", "camera")
        with self._lock:
            if self._cap is None:
                raise CameraError(f"camera {self.camera_id!r} is not open")
            if name == "auto_exposure":
                value = _AUTO_EXPOSURE_ON if value else _AUTO_EXPOSURE_OFF
            self._cap.set(props[name], float(value))
            self.actual = self._read_back(self._cap)
            return float(self._cap.get(props[name]))

    def close(self) -> None:
        """Release the device; safe from another thread while ``read`` blocks (the
        reader releases it when its read returns)."""
        with self._lock:
            self._closing = True
            if self._reading or self._cap is None:
                return
            cap, self._cap = self._cap, None
        cap.release()

    def seek(self, index: int) -> None:
        if not self.is_file:
            raise NotImplementedError("a live camera cannot seek")
        index = int(index)
        count = self.frame_count
        if index < 0 or (count is not None and index >= count):
            raise IndexError(f"{self.camera_id}: frame {index} is outside 0..{count}")
        with self._lock:
            if self._cap is None:
                raise CameraError(f"camera {self.camera_id!r} is not open")
            local = index
            if self.loop and self._file_frames:
                self._base = index - index % self._file_frames
                local = index % self._file_frames
            self._cap.set(cv2.CAP_PROP_POS_FRAMES, float(local))
            self._index = index
            self._pace = None

    # ---------------------------------------------------------------- reading
    def read(self) -> Frame | None:
        with self._lock:
            if self._cap is None or self._closing:
                raise CameraError(f"camera {self.camera_id!r} is not open")
            self._reading = True
            cap = self._cap
        try:
            if self.realtime and self.is_file:
                self._wait_for_turn()
            ok, image = cap.read()
            arrival = camera_clock()
            if not ok and self.is_file and self.loop and self._index > self._base:
                cap.set(cv2.CAP_PROP_POS_FRAMES, 0.0)
                self._base = self._index
                ok, image = cap.read()
        finally:
            with self._lock:
                self._reading = False
                closing = self._closing
                if closing and self._cap is not None:
                    self._cap.release()
                    self._cap = None
        if closing:
            raise CameraError(f"camera {self.camera_id!r} was closed")
        if not ok or image is None:
            if self.is_file:
                return None
            raise CameraError(f"camera {self.camera_id!r}: {self.source_name} delivered no frame")
        gray = to_gray(image)
        if self.is_file:
            index = self._index
            time_s = index / self.fps
        else:
            if self._first_time is None:
                self._first_time = arrival
            if self._resync:
                self._resync = False
                by_clock = round((arrival - self._first_time) * self.fps)
                self._index = max(self._index, by_clock)
            index = self._index
            time_s = arrival
        self._index = index + 1
        return Frame(gray, index, time_s, self.camera_id)

    def _wait_for_turn(self) -> None:
        now = time.perf_counter()
        if self._pace is None:
            self._pace = (now, self._index)
        due = self._pace[0] + (self._index - self._pace[1]) / self.fps
        if due > now:
            time.sleep(due - now)

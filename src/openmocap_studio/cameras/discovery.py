"""What cameras are plugged in: V4L2 / OpenCV devices and PS3 Eyes, with names.

:func:`discover_cameras` lists them as :class:`CameraInfo` (kind, a source to
open, a name for a dialog); :func:`open_camera` turns one into an
:class:`~openmocap_studio.cameras.base.AbstractCamera`.

On Linux the V4L2 devices come from ``/sys/class/video4linux`` (their names
from the driver, no device opened); a PS3 Eye bound by the kernel's
``gspca_ov534`` driver shows up there too, and can be used either way. Elsewhere
OpenCV indices 0..``max_index`` are probed by opening them.
"""

from __future__ import annotations

import contextlib
import math
import re
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2

from openmocap_studio.cameras.base import AbstractCamera
from openmocap_studio.errors import InputError

SYSFS_V4L = Path("/sys/class/video4linux")


@dataclass(frozen=True)
class CameraInfo:
    """One camera found: ``kind`` "opencv" or "ps3eye"; ``source`` the device index;
    ``name`` what to show; ``path`` the device file where there is one."""

    kind: str
    source: int
    name: str
    path: str | None = None

    @property
    def label(self) -> str:
        where = self.path or f"#{self.source}"
        return f"{self.name} ({where})"


def _v4l2_capture_devices(root: Path) -> list[CameraInfo]:
    """V4L2 devices from sysfs; only a device's first node (index 0) captures video:
    the others of one camera are metadata nodes."""
    out = []
    for node in sorted(root.glob("video*"), key=lambda p: int(re.sub(r"\D", "", p.name) or 0)):
        match = re.fullmatch(r"video(\d+)", node.name)
        if not match:
            continue
        index_file = node / "index"
        with contextlib.suppress(OSError, ValueError):
            if index_file.is_file() and int(index_file.read_text().strip()) != 0:
                continue
        try:
            name = (node / "name").read_text(encoding="utf-8", errors="replace").strip()
        except OSError:
            name = node.name
        out.append(CameraInfo("opencv", int(match[1]), name or node.name, f"/dev/{node.name}"))
    return out


def _probe_opencv(max_index: int) -> list[CameraInfo]:
    out = []
    for index in range(max_index + 1):
        cap = cv2.VideoCapture(index)
        try:
            if cap.isOpened():
                out.append(CameraInfo("opencv", index, f"Camera {index} ({cap.getBackendName()})"))
        finally:
            cap.release()
    return out


def discover_cameras(
    *, max_index: int = 4, sysfs: Path = SYSFS_V4L, usb_backend: Any = None
) -> list[CameraInfo]:
    """Every camera found: OpenCV/V4L2 devices first, then PS3 Eyes over pyusb (none
    when pyusb or libusb is missing)."""
    if sys.platform.startswith("linux") and sysfs.is_dir():
        found = _v4l2_capture_devices(sysfs)
    elif sys.platform.startswith("linux"):
        found = []
    else:
        found = _probe_opencv(max_index)
    from openmocap_studio.cameras.ps3eye.driver import list_ps3eyes

    found += [CameraInfo("ps3eye", eye.index, eye.name) for eye in list_ps3eyes(usb_backend)]
    return found


def open_camera(info: CameraInfo, **settings: Any) -> AbstractCamera:
    """The camera of ``info`` (not opened yet), with ``settings`` passed to its class
    (width, fps, exposure, gain, ... see OpenCVCamera and PS3EyeCamera)."""
    if info.kind == "opencv":
        from openmocap_studio.cameras.opencv_camera import OpenCVCamera

        return OpenCVCamera(info.path or info.source, **settings)
    if info.kind == "ps3eye":
        from openmocap_studio.cameras.ps3eye.driver import PS3EyeCamera

        return PS3EyeCamera(info.source, **settings)
    raise InputError(f"unknown camera kind {info.kind!r}", "camera")


def _number(value: Any) -> str:
    try:
        value = float(value)
    except (TypeError, ValueError):
        return "–"
    return "–" if math.isnan(value) else f"{value:g}"


def describe_camera(camera: Any) -> dict[str, str]:
    """What an open camera reports about itself, as short texts: "Size", "fps",
    "Exposure", "Gain", "Source" and "Link" (a camera node's connection and rates;
    "" for a local camera). Read in the process that owns the camera."""
    w, h = camera.resolution
    actual = getattr(camera, "actual", None)
    exposure = getattr(actual, "exposure", getattr(camera, "exposure", math.nan))
    gain = getattr(actual, "gain", getattr(camera, "gain", math.nan))
    source = getattr(camera, "source_name", None) or type(camera).__name__
    link = ""
    node = getattr(camera, "stats", None)
    if node is not None and hasattr(node, "bytes_per_s"):  # a camera node
        state = "connected" if node.connected else "not connected"
        clock = "" if node.clock_error_ms == math.inf else f", clock ±{node.clock_error_ms:.1f} ms"
        link = (
            f"node {state}, {node.messages_per_s:.0f} msg/s, "
            f"{node.bytes_per_s / 1e3:.1f} kB/s, dropped {node.node_dropped}"
            f"+{node.hub_dropped}{clock}"
        )
    return {
        "Size": f"{w}x{h}",
        "fps": _number(camera.fps),
        "Exposure": _number(exposure),
        "Gain": _number(gain),
        "Source": str(source),
        "Link": link,
    }

"""Camera discovery: V4L2 devices from a fake sysfs tree, PS3 Eyes from a fake USB bus."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from tests.cameras.ps3eye.fake_usb import FakeBackend, FakePS3Eye

from openmocap_studio.cameras.discovery import CameraInfo, discover_cameras, open_camera
from openmocap_studio.cameras.opencv_camera import OpenCVCamera
from openmocap_studio.cameras.ps3eye import PS3EyeCamera
from openmocap_studio.errors import InputError


def _node(root: Path, name: str, label: str, index: int) -> None:
    (root / name).mkdir(parents=True)
    (root / name / "name").write_text(label + "\n")
    (root / name / "index").write_text(f"{index}\n")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="sysfs is Linux's")
def test_discovery_lists_v4l2_and_ps3eye(tmp_path: Path) -> None:
    _node(tmp_path, "video0", "HD Webcam C270", 0)
    _node(tmp_path, "video1", "HD Webcam C270", 1)  # its metadata node
    _node(tmp_path, "video10", "USB Camera-B4.09.24.1", 0)  # a PS3 Eye under gspca
    found = discover_cameras(sysfs=tmp_path, usb_backend=FakeBackend(FakePS3Eye()))
    assert [(c.kind, c.source, c.path) for c in found] == [
        ("opencv", 0, "/dev/video0"),
        ("opencv", 10, "/dev/video10"),
        ("ps3eye", 0, None),
    ]
    assert found[0].label == "HD Webcam C270 (/dev/video0)"
    assert found[2].name.startswith("PS3 Eye #0")
    assert discover_cameras(sysfs=tmp_path / "none", usb_backend=FakeBackend()) == []


def test_open_camera_picks_the_class() -> None:
    cam = open_camera(CameraInfo("opencv", 3, "x", "/dev/video3"), width=640)
    assert isinstance(cam, OpenCVCamera) and cam.device == 3 and cam.requested["width"] == 640
    eye = open_camera(CameraInfo("ps3eye", 1, "PS3 Eye #1"), width=320, fps=150)
    assert isinstance(eye, PS3EyeCamera) and eye.index == 1 and eye.fps == 150.0
    with pytest.raises(InputError):
        open_camera(CameraInfo("gopro", 0, "?"))

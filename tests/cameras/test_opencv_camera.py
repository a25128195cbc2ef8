"""OpenCVCamera on video files written by cv2.VideoWriter, and a missing device."""

from __future__ import annotations

import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from openmocap_studio.cameras.base import CameraError
from openmocap_studio.cameras.opencv_camera import OpenCVCamera, to_gray
from openmocap_studio.cameras.synthetic import render_markers
from openmocap_studio.errors import InputError

W, H, N, FPS = 160, 120, 12, 25.0


def _frames() -> list[np.ndarray]:
    rng = np.random.default_rng(3)
    out = []
    for i in range(N):
        centers = np.array([[20.0 + 8 * i, 30.0], [80.0, 40.0 + 5 * i]])
        out.append(render_markers(centers, np.array([5.0, 4.0]), W, H, noise_sigma=0.0, rng=rng))
    return out


def _write(path: Path, fourcc: str, frames: list[np.ndarray], color: bool) -> Path:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), FPS, (W, H), color)
    if not writer.isOpened():
        pytest.skip(f"this OpenCV build cannot write {fourcc}")
    for f in frames:
        writer.write(cv2.cvtColor(f, cv2.COLOR_GRAY2BGR) if color else f)
    writer.release()
    return path


@pytest.mark.parametrize(
    ("fourcc", "ext", "color", "tolerance"),
    [
        ("MJPG", "avi", True, 24),  # lossy: JPEG ringing at the disk edges
        ("FFV1", "mkv", False, 0),  # lossless gray
        ("GREY", "avi", False, 0),  # raw 8-bit gray (Y800)
    ],
)
def test_video_file_is_a_camera(tmp_path, fourcc, ext, color, tolerance) -> None:
    frames = _frames()
    path = _write(tmp_path / f"clip.{ext}", fourcc, frames, color)
    cam = OpenCVCamera(path)
    assert cam.camera_id == "clip"
    assert cam.resolution == (W, H)
    assert cam.fps == pytest.approx(FPS)
    assert cam.frame_count == N
    with cam:
        got = []
        while (frame := cam.read()) is not None:
            got.append(frame)
    assert [f.index for f in got] == list(range(N))
    assert [f.time_s for f in got] == pytest.approx([i / FPS for i in range(N)])
    for f, truth in zip(got, frames, strict=True):
        assert f.image.dtype == np.uint8 and f.image.shape == (H, W)
        error = np.abs(f.image.astype(int) - truth)
        assert int(error.max()) <= tolerance
        assert float(error.mean()) <= tolerance / 8
    if tolerance:
        # The marker centroid survives the codec to well under a pixel.
        patch = got[5].image[20:41, 50:71].astype(float) - 12.0
        ys, xs = np.mgrid[20:41, 50:71]
        cx, cy = (patch * xs).sum() / patch.sum(), (patch * ys).sum() / patch.sum()
        assert np.hypot(cx - 60.0, cy - 30.0) < 0.3


def test_video_file_seek_loop_and_pacing(tmp_path) -> None:
    path = _write(tmp_path / "clip.mkv", "FFV1", _frames(), False)
    frames = _frames()
    with OpenCVCamera(path) as cam:
        cam.seek(7)
        f = cam.read()
        assert f is not None and f.index == 7
        assert np.array_equal(f.image, frames[7])
        with pytest.raises(IndexError):
            cam.seek(N)
    looped = OpenCVCamera(path, loop=True, realtime=True)
    assert looped.frame_count is None
    with looped:
        t0 = time.perf_counter()
        got = [looped.read() for _ in range(N + 3)]
        elapsed = time.perf_counter() - t0
    assert [f.index for f in got] == list(range(N + 3))  # indices keep counting
    assert np.array_equal(got[N + 1].image, frames[1])
    assert elapsed >= (N + 2) / FPS * 0.95  # paced at the file's rate


def test_missing_device_and_file_are_clear_errors(tmp_path) -> None:
    cam = OpenCVCamera(97)
    with pytest.raises(CameraError, match="97"):
        cam.open()
    with pytest.raises(CameraError, match="not open"):
        cam.read()
    with pytest.raises(InputError, match="not found"):
        OpenCVCamera(tmp_path / "nothing.avi")
    with pytest.raises(InputError):
        OpenCVCamera(-1)
    assert OpenCVCamera("/dev/video3").device == 3


def test_close_during_read_is_safe(tmp_path) -> None:
    path = _write(tmp_path / "clip.mkv", "FFV1", _frames(), False)
    cam = OpenCVCamera(path)
    cam.open()
    cam.close()
    with pytest.raises(CameraError):
        cam.read()
    cam.open()  # reopen after close works
    assert cam.read() is not None
    cam.close()


def test_to_gray() -> None:
    bgr = np.zeros((4, 5, 3), np.uint8)
    bgr[..., 1] = 200
    assert to_gray(bgr).shape == (4, 5)
    assert to_gray(bgr)[0, 0] == pytest.approx(0.587 * 200, abs=1)
    assert to_gray(np.full((2, 2), 0x1234, np.uint16))[0, 0] == 0x12
    with pytest.raises(CameraError):
        to_gray(np.zeros((2, 2), np.float32))

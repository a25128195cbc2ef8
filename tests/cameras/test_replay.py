"""ReplayCamera over a take folder with a dropped frame."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from openmocap_studio.cameras.base import CameraError
from openmocap_studio.cameras.replay import ReplayCamera
from openmocap_studio.errors import DamagedFrameError, InputError
from openmocap_studio.io.image_file import write_gray_image
from openmocap_studio.io.take import TakeWriter, read_take

W, H = 12, 8
FPS = 50.0


def _image(index: int) -> np.ndarray:
    return np.full((H, W), 10 + index, np.uint8)


@pytest.fixture
def take_dir(tmp_path: Path) -> Path:
    """6 frames; cam0 has a clock and dropped frame 2; cam1 has every frame, no clock."""
    path = tmp_path / "take"
    with TakeWriter(path, FPS, [("cam0", W, H), ("cam1", W, H)]) as writer:
        for i in range(6):
            if i != 2:
                writer.write("cam0", i, _image(i), time_s=1.0 + i * 0.021)
            writer.write("cam1", i, _image(i))
    return path


def test_read_skips_the_dropped_frame(take_dir: Path) -> None:
    with ReplayCamera(take_dir, "cam0") as camera:
        assert camera.resolution == (W, H) and camera.fps == FPS and camera.frame_count == 6
        frames = []
        while (frame := camera.read()) is not None:
            frames.append(frame)
        assert camera.read() is None  # stays at the end
    assert [f.index for f in frames] == [0, 1, 3, 4, 5]
    assert [f.camera_id for f in frames] == ["cam0"] * 5
    assert [f.time_s for f in frames] == pytest.approx([1.0 + i * 0.021 for i in (0, 1, 3, 4, 5)])
    for frame in frames:
        np.testing.assert_array_equal(frame.image, _image(frame.index))
        assert frame.image.dtype == np.uint8 and frame.image.shape == (H, W)


def test_times_fall_back_to_index_over_fps(take_dir: Path) -> None:
    camera = ReplayCamera(read_take(take_dir), "cam1")
    camera.open()
    times = [camera.read().time_s for _ in range(6)]
    assert times == pytest.approx([i / FPS for i in range(6)])


def test_seek_and_read_index(take_dir: Path) -> None:
    camera = ReplayCamera(take_dir, "cam0")
    camera.seek(2)  # dropped: the next read carries index 3
    assert camera.read().index == 3
    assert camera.read_index(2) is None
    assert camera.read_index(4).index == 4
    assert camera.read().index == 4  # read_index did not move the position
    camera.seek(6)
    assert camera.read() is None
    with pytest.raises(IndexError):
        camera.seek(7)
    with pytest.raises(IndexError):
        camera.read_index(6)


def test_loop_wraps_to_the_start(take_dir: Path) -> None:
    camera = ReplayCamera(take_dir, "cam0", loop=True)
    indices = [camera.read().index for _ in range(12)]
    assert indices == [0, 1, 3, 4, 5, 0, 1, 3, 4, 5, 0, 1]


def test_loop_over_a_camera_without_frames_ends(tmp_path: Path) -> None:
    with TakeWriter(tmp_path / "t", FPS, [("cam0", W, H), ("empty", W, H)]) as writer:
        writer.write("cam0", 0, _image(0))
    camera = ReplayCamera(tmp_path / "t", "empty", loop=True)
    assert camera.read() is None


def test_unknown_camera_and_closed_camera(take_dir: Path) -> None:
    with pytest.raises(InputError, match=r"take.json: no camera 'cam7' in this take"):
        ReplayCamera(take_dir, "cam7")
    camera = ReplayCamera(take_dir, "cam1")
    camera.close()
    with pytest.raises(CameraError, match="closed"):
        camera.read()
    camera.open()
    assert camera.read().index == 0


def test_damaged_frame_file_is_a_dropped_frame(take_dir: Path) -> None:
    broken = take_dir / "cam1" / "000001.png"
    broken.write_bytes(b"broken")
    cut = take_dir / "cam1" / "000003.png"
    cut.write_bytes(cut.read_bytes()[: cut.stat().st_size // 2])
    told: list[DamagedFrameError] = []
    camera = ReplayCamera(take_dir, "cam1", loop=True, on_damaged=told.append)
    # read() skips them like missing files: the next frame has the next index.
    assert [camera.read().index for _ in range(8)] == [0, 2, 4, 5, 0, 2, 4, 5]
    assert camera.read_index(1) is None and camera.read_index(3) is None  # dropped
    assert camera.read_index(2).index == 2
    # Reported once per file, however often it is met (the loop, read_index).
    assert [(e.path, e.camera_id, e.index) for e in told] == [(broken, "cam1", 1), (cut, "cam1", 3)]
    assert camera.damaged_paths == [broken, cut]


def test_damaged_frame_warns_on_stderr_by_default(
    take_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    broken = take_dir / "cam1" / "000001.png"
    broken.write_bytes(b"")
    camera = ReplayCamera(take_dir, "cam1")
    assert camera.read_index(1) is None and camera.read_index(1) is None
    err = capsys.readouterr().err.splitlines()
    assert err == [f"warning: {broken}: cannot be decoded (empty file), treated as a dropped frame"]


def test_wrong_size_frame_file_is_still_an_error(take_dir: Path) -> None:
    write_gray_image(take_dir / "cam1" / "000001.png", np.zeros((H + 1, W), np.uint8))
    camera = ReplayCamera(take_dir, "cam1")
    assert camera.read().index == 0
    with pytest.raises(InputError, match=r"cam1/000001.png: image is 12x9 px, expected 12x8"):
        camera.read()


def test_damaged_frame_is_counted_as_dropped_by_the_camera_thread(take_dir: Path) -> None:
    """The studio's lockstep replay (runtime/video_controller.py) counts it with the
    dropped frames of that camera, as it does a missing file."""
    from openmocap_studio.pipeline.detection.threshold_cc import ThresholdCCDetector
    from openmocap_studio.pipeline.runner import CameraStage
    from openmocap_studio.pipeline.tracking.alpha_beta import AlphaBetaTracker
    from openmocap_studio.runtime.video_controller import VideoController

    (take_dir / "cam1" / "000003.png").write_bytes(b"garbage")
    camera = ReplayCamera(take_dir, "cam1", on_damaged=lambda error: None)
    stage = CameraStage("cam1", W, H, ThresholdCCDetector(), AlphaBetaTracker())
    reports = []
    vc = VideoController(camera, stage, report=reports.append, lockstep=True)
    vc.start()
    for i in range(6):
        vc.process(i)
    # Until every frame is reported (or the thread died); generous: on a fresh
    # clone the detector's kernel compiles on the camera thread's first frame.
    for _ in range(6000):
        if len(reports) == 6 or not vc.is_alive():
            break
        time.sleep(0.01)
    vc.request_stop()
    assert vc.join()
    assert [r.index for r in reports] == list(range(6))
    assert [r.pois is None for r in reports] == [False, False, False, True, False, False]
    assert vc.gaps == 1 and vc.frames == 5 and vc.status == "ok"

"""A VideoController's pacing of a live camera that fell behind its clock."""

from __future__ import annotations

import pytest

from openmocap_studio.pipeline.detection.threshold_cc import ThresholdCCDetector
from openmocap_studio.pipeline.runner import CameraStage
from openmocap_studio.pipeline.tracking.alpha_beta import AlphaBetaTracker
from openmocap_studio.runtime.video_controller import DRIVER_QUEUE_FRAMES, VideoController

FPS = 100.0


class _PacedCamera:
    """What _skip_ahead asks of a camera: its rate, and a seek it records."""

    fps = FPS

    def __init__(self) -> None:
        self.seeks: list[int] = []

    def seek(self, index: int) -> None:
        self.seeks.append(index)


def _controller(camera: _PacedCamera) -> VideoController:
    stage = CameraStage("cam1", 64, 48, ThresholdCCDetector(), AlphaBetaTracker())
    return VideoController(camera, stage, report=lambda r: None, catch_up=True)  # type: ignore[arg-type]


@pytest.mark.parametrize("late_frames", [1, 2, DRIVER_QUEUE_FRAMES])
def test_a_camera_a_few_frames_late_delivers_every_frame(late_frames: int) -> None:
    camera = _PacedCamera()
    vc = _controller(camera)
    vc._skip_ahead(0, now=10.0)  # the clock: frame 0 at 10 s
    # Frame 5 read when frame 5 + late_frames is due (half a period in).
    vc._skip_ahead(5, now=10.0 + (5 + late_frames + 0.5) / FPS)
    assert camera.seeks == []


def test_a_camera_further_behind_drops_to_the_frame_due_now() -> None:
    camera = _PacedCamera()
    vc = _controller(camera)
    vc._skip_ahead(0, now=10.0)
    late = DRIVER_QUEUE_FRAMES + 1
    vc._skip_ahead(5, now=10.0 + (5 + late + 0.5) / FPS)
    assert camera.seeks == [5 + late]

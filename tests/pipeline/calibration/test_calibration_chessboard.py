"""Chessboard intrinsics on the real VX-7000 webcam photos and on a rendered board."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from openmocap_studio.pipeline.calibration.base import CALIBRATORS, CalibrationError
from openmocap_studio.pipeline.calibration.chessboard import parse_inner


def test_vx7000_photos(shared_data: Path) -> None:
    files = sorted((shared_data / "openmocap" / "vx7000").glob("*.jpg"))
    assert len(files) == 13
    images = [cv2.imread(str(f), cv2.IMREAD_GRAYSCALE) for f in files]
    result = CALIBRATORS.create("chessboard", inner=(7, 7), square_mm=22.0).calibrate(images)
    q = result.quality
    assert all(q.extra["found"])
    assert q.rms_px < 0.5
    cam = result.calibration.cameras[0]
    assert 500.0 < cam.K[0, 0] < 650.0  # the README measured about 568 px
    assert np.allclose(cam.R, np.eye(3)) and np.allclose(cam.t, 0.0)


def test_board_not_found() -> None:
    blank = [np.full((120, 160), 128, np.uint8)] * 4
    with pytest.raises(CalibrationError, match="found in 0 of 4"):
        CALIBRATORS.create("chessboard").calibrate(blank)


def test_parse_inner() -> None:
    assert parse_inner("7x6") == (7, 6)
    with pytest.raises(CalibrationError, match="--inner"):
        parse_inner("seven")

"""detect_take: a frame file that cannot be decoded is a dropped frame (or, strict, an error)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from openmocap_studio.errors import DamagedFrameError
from openmocap_studio.io.take import TakeWriter, read_take
from openmocap_studio.pipeline.calibration.take_samples import detect_take

W, H = 40, 30


def _take(path: Path) -> Path:
    with TakeWriter(path, 50.0, [("cam0", W, H), ("cam1", W, H)]) as writer:
        for i in range(4):
            image = np.full((H, W), 10, np.uint8)
            image[10:14, 5 + 5 * i : 9 + 5 * i] = 250  # one blob moving right
            writer.write("cam0", i, image)
            writer.write("cam1", i, image)
    (path / "cam1" / "000002.png").write_bytes(b"not a png at all")
    return path


def test_damaged_frame_is_dropped_and_reported_once(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    take = read_take(_take(tmp_path / "t"))
    params = {"threshold": 128, "min_area": 1, "max_area": 100}
    pois = detect_take(take, params=params)  # the default report: stderr
    assert [xy is None for xy in pois[1]] == [False, False, True, False]
    assert all(len(xy) == 1 for xy in pois[0])
    damaged = tmp_path / "t" / "cam1" / "000002.png"
    assert capsys.readouterr().err.splitlines() == [
        f"warning: {damaged}: cannot be decoded (corrupt image data), treated as a dropped frame"
    ]
    told: list[DamagedFrameError] = []
    detect_take(take, params=params, on_damaged=told.append)
    assert [(e.camera_id, e.index, e.path) for e in told] == [("cam1", 2, damaged)]
    with pytest.raises(DamagedFrameError, match=r"cam1/000002.png: cannot be decoded"):
        detect_take(take, params=params, strict=True)

"""Free-running cameras grouped by timestamp: frame sets, the take's indices, the skew."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from openmocap_studio.cameras.fault_injection import FaultInjectingCamera
from openmocap_studio.cameras.rig import SyntheticRig
from openmocap_studio.cameras.scenes import WalkingScene
from openmocap_studio.cameras.synth_take import initial_labels
from openmocap_studio.gui.diagnostics import sync_skew_text
from openmocap_studio.io.take import read_frame, read_take
from openmocap_studio.runtime.core import MocapCore

FPS = 50.0
OFFSETS_S = (0.0, 0.003, 0.007)  # all within half a period (10 ms)
BASES = (0, 100, 5000)  # no shared frame numbers


def test_timestamp_sync_groups_records_and_measures_skew(
    core: MocapCore, tmp_path: Path, monkeypatch
) -> None:
    import openmocap_studio.runtime.core.session as core_module

    monkeypatch.setattr(core_module, "MIN_BUDGET_S", 0.6)
    rig = SyntheticRig.around(WalkingScene(rate_hz=FPS), 3, width=320, height=240)
    inner = rig.cameras(realtime=False, fps=FPS, loop=True)
    cams = [
        FaultInjectingCamera(c, fps=FPS, index_base=b, offset_s=o)
        for c, b, o in zip(inner, BASES, OFFSETS_S, strict=True)
    ]
    core.use_cameras(cams, rig.calibration, labels=initial_labels(inner, 0), sync="timestamp")
    core.start_take_recording(tmp_path / "take", image_format="pgm", max_frames=60)
    core.start()
    deadline = time.monotonic() + 15.0
    while core.is_recording_take and time.monotonic() < deadline:
        time.sleep(0.01)
    history = core.stage_history(60.0)
    core.stop()

    full = [h for h in history if len(h.cameras) == 3]
    assert len(full) >= 55  # every frame set had every camera
    skew = np.array([h.skew_ms for h in full])
    assert np.allclose(skew, 7.0, atol=1e-6)  # the stamps' spread, exactly
    assert "sync skew median 7.00 ms" in sync_skew_text(history)
    assert np.median([h.reconstruction.valid.sum() for h in full]) >= 12

    take = read_take(tmp_path / "take")
    assert take.frame_count == 60
    first = take.timestamps("cam0")
    for k, cam in enumerate(inner):
        # Take frame i of every camera is that camera's i-th frame (its own index
        # base is gone); the timestamps keep each camera's phase.
        assert np.array_equal(read_frame(take, cam.camera_id, 30), cam.render(30))
        stamps = take.timestamps(cam.camera_id)
        assert abs(stamps[30] - first[30] - OFFSETS_S[k]) < 1e-9
        assert abs(stamps[31] - stamps[30] - 1 / FPS) < 1e-9
        assert abs(stamps[0]) < 0.5 / FPS  # the take's clock starts at its first frame set

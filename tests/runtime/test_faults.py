"""A camera that stops delivering, or raises CameraError, never stalls the others."""

from __future__ import annotations

import threading
import time

import pytest

from openmocap_studio.cameras.base import AbstractCamera, CameraError
from openmocap_studio.cameras.rig import SyntheticRig
from openmocap_studio.cameras.scenes import WalkingScene
from openmocap_studio.model.frame import Frame
from openmocap_studio.runtime.core import MocapCore

FPS = 50.0


class FaultyCamera(AbstractCamera):
    """Wraps a camera, paced at FPS; after ``fail_after`` frames it either blocks
    in ``read`` until closed ("stall") or raises CameraError ("raise")."""

    def __init__(self, inner: AbstractCamera, mode: str | None, fail_after: int = 10) -> None:
        self.inner, self.mode, self.fail_after = inner, mode, fail_after
        self.camera_id = inner.camera_id
        self.closed = threading.Event()
        self.delivered = 0
        self._t0: float | None = None

    def open(self) -> None:
        self.inner.open()
        self.closed.clear()

    def close(self) -> None:
        self.closed.set()
        self.inner.close()

    @property
    def resolution(self) -> tuple[int, int]:
        return self.inner.resolution

    @property
    def fps(self) -> float:
        return FPS

    def read(self) -> Frame | None:
        if self.mode and self.delivered >= self.fail_after:
            if self.mode == "raise":
                raise CameraError(f"{self.camera_id}: unplugged")
            self.closed.wait()  # a camera that stops delivering, until it is closed
            raise CameraError(f"{self.camera_id}: closed")
        now = time.perf_counter()
        if self._t0 is None:
            self._t0 = now
        due = self._t0 + self.delivered / FPS
        if due > now:
            time.sleep(due - now)
        frame = self.inner.read()
        self.delivered += 1
        return frame


@pytest.mark.parametrize("mode", ["stall", "raise"])
def test_a_dead_camera_costs_the_others_no_frame(mode: str, qtbot, monkeypatch) -> None:
    import openmocap_studio.runtime.core.session as core_module

    # A long budget, so a machine busy with other work does not starve a healthy
    # camera past it (which would count as a drop); the dead one costs it once.
    monkeypatch.setattr(core_module, "MIN_BUDGET_S", 0.6)
    scene = WalkingScene(rate_hz=FPS)
    rig = SyntheticRig.around(scene, 4)
    inner = rig.cameras(realtime=False, fps=FPS)
    cams = [FaultyCamera(c, mode if c.camera_id == "cam2" else None) for c in inner]
    from openmocap_studio.cameras.synth_take import initial_labels

    core = MocapCore.instance()
    errors: list[str] = []
    core.error.connect(errors.append)
    core.use_cameras(cams, rig.calibration, labels=initial_labels(inner, 0))
    sets: list[int] = []
    core.start()
    seen = -1
    deadline = time.monotonic() + 3.0
    while time.monotonic() < deadline:  # ~150 frames at 50 Hz
        fs = core.latest_frame_set()
        if fs is not None and fs.index != seen:
            seen = fs.index
            sets.append(fs.index)
        time.sleep(0.002)
    good = [c for c in core.camera_ids if c != "cam2"]
    # Frames delivered up to now, then the frame sets reconstructed a moment later:
    # counted the other way round, frames delivered while a busy machine gets to
    # the stop would look lost.
    produced = min(cams[int(c[-1])].delivered for c in good)
    time.sleep(0.2)
    snaps = {c: core.latest_camera(c) for c in core.camera_ids}
    history = core.stage_history(60.0)
    core.stop()
    assert produced >= 90
    assert all(snaps[c].dropped == 0 for c in good), {c: snaps[c].dropped for c in good}
    assert all(snaps[c].status == "ok" for c in good)
    # Every frame set the good cameras produced was reconstructed with all of them.
    indices = [fs.index for fs in history]
    assert indices == list(range(indices[0], indices[-1] + 1)) and indices[0] == 0
    assert len(history) >= produced - 3  # the last ones may be in flight at stop
    after = [fs for fs in history if fs.index > 12]
    assert all(set(good) <= set(fs.cameras) for fs in after)
    assert all("cam2" not in fs.cameras for fs in after)
    # The dead camera cost one latency budget (0.6 s) once, not every frame.
    late = [fs.latency_ms for fs in history if fs.index > 60]
    assert sorted(late)[len(late) // 2] < 40.0
    assert all(fs.reconstruction.valid.sum() >= 12 for fs in after)
    if mode == "raise":
        assert snaps["cam2"].status == "lost"
        qtbot.waitUntil(lambda: any("unplugged" in e for e in errors), timeout=2000)

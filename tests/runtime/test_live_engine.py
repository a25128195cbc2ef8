"""The live engine runs the offline frame-set engine: free-running cameras give the
TRC ``process`` gives on the same frames, and an overloaded engine leaves frame sets
out (counted) instead of falling further behind."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from openmocap_studio.cameras.replay import ReplayCamera
from openmocap_studio.cameras.rig import SyntheticRig
from openmocap_studio.cameras.scenes import WalkingScene
from openmocap_studio.cameras.synth_take import render_take
from openmocap_studio.io.calibration_file import read_calibration
from openmocap_studio.io.labels_file import read_labels
from openmocap_studio.io.take import read_take
from openmocap_studio.runtime import capture_controller
from openmocap_studio.runtime.core import MocapCore

FRAMES = 80


@pytest.fixture(scope="module")
def take_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    scene = WalkingScene()
    rig = SyntheticRig.around(scene, 4, seed=5)
    out = tmp_path_factory.mktemp("take") / "walk"
    render_take(scene, rig, out, frames=FRAMES, seed=5, workers=2)
    return out


def _record_live(take_dir: Path, out: Path, wait_until) -> MocapCore:
    """Free-running replay cameras (as fast as they read) recorded to ``out``."""
    take = read_take(take_dir)
    core = MocapCore.instance()
    cams = [ReplayCamera(take, cid) for cid in take.ids]
    core.use_cameras(
        cams,
        read_calibration(take_dir / "calibration.json"),
        labels=read_labels(take_dir / "labels.json"),
    )
    core.start_recording(out)
    core.start()
    wait_until(
        lambda: all(
            (s := core.latest_camera(c)) is not None and s.status == "ended"
            for c in core.camera_ids
        ),
        what="every camera's last frame",
    )
    wait_until(lambda: core.frame_sets_processed >= FRAMES, what="every frame set")
    assert core.frame_sets_processed == FRAMES
    return core


def test_free_running_cameras_record_what_process_writes(
    take_dir: Path, tmp_path: Path, wait_until, process_bytes
) -> None:
    expected = process_bytes(take_dir, tmp_path / "process.trc")
    core = _record_live(take_dir, tmp_path / "live.trc", wait_until)
    dropped = [core.latest_camera(c).dropped for c in core.camera_ids]
    core.stop()
    assert dropped == [0, 0, 0, 0]
    got = (tmp_path / "live.trc").read_bytes()
    assert got.replace(b"live.trc", b"process.trc") == expected


@pytest.mark.xfail(
    strict=False,
    reason="known, intermittent, depends on the machine's speed: under a 2.5x overload "
    "from the first frame the labels fell to 52-76 % placed in some runs on a slow "
    "machine (2026-12-17), passed in others (issue 9)",
)
def test_an_overloaded_engine_costs_camera_frames_not_labels(monkeypatch, wait_until) -> None:
    """The engine made slower than the cameras (every frame set costs 25 ms at
    100 Hz): the paced cameras wait for it and drop frames, counted; the core says
    "overloaded"; the queue does not grow; the labels survive the gaps."""
    real_finish = capture_controller.CaptureController._finish

    def slow_finish(self, fs, time_s, *, lockstep=False):
        real_finish(self, fs, time_s, lockstep=lockstep)
        time.sleep(0.025)

    monkeypatch.setattr(capture_controller.CaptureController, "_finish", slow_finish)
    core = MocapCore.instance()
    core.use_synthetic_rig(4, "walking", 100.0, realtime=True, width=320, height=240)
    core.start()
    wait_until(lambda: core.frame_sets_processed >= 60, what="60 frame sets")
    overloaded = core.overloaded
    queued = core._capture.inbox.qsize() if core._capture is not None else 0
    dropped = core.dropped_frames
    # Over the last frame sets, not one: a single set can land in a gap's wake.
    recent = core.stage_history(10.0)[-30:]
    core.stop()
    assert overloaded and dropped > 0
    # Paced cameras never wait: the queue holds what came in while the engine was
    # busy with its last (at most MAX_BACKLOG) frame sets, not a growing backlog.
    assert queued <= 4 * 12
    placed = float(np.mean([s.reconstruction.valid.mean() for s in recent]))
    assert placed > 0.8, f"only {placed:.0%} of the markers placed after the gaps"

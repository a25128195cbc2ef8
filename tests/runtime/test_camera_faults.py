"""Faults while recording a take: unplugged, stopped, late and wrong-size cameras.

The healthy cameras lose no frame, the take holds exactly the frames each camera
delivered (right size), the faulty ones are shown lost and come back, and the
take replays with their lost frames missing, not shifted.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from openmocap_studio.cameras.fault_injection import Fault, FaultInjectingCamera
from openmocap_studio.cameras.replay import ReplayCamera
from openmocap_studio.cameras.rig import SyntheticRig
from openmocap_studio.cameras.scenes import WalkingScene
from openmocap_studio.cameras.synth_take import initial_labels
from openmocap_studio.errors import InputError
from openmocap_studio.io.take import read_take
from openmocap_studio.runtime.core import MocapCore

FPS = 50.0
FRAMES = 150


def test_faults_during_a_take_recording(
    core: MocapCore, tmp_path: Path, monkeypatch, qtbot
) -> None:
    import openmocap_studio.runtime.core.session as core_module

    # A long latency budget, so a machine busy with other work does not push a
    # healthy camera past it; the late frame (0.8 s) is later still.
    monkeypatch.setattr(core_module, "MIN_BUDGET_S", 0.6)
    scene = WalkingScene(rate_hz=FPS)
    rig = SyntheticRig.around(scene, 4, width=320, height=240)
    inner = rig.cameras(realtime=False, fps=FPS, loop=True)
    faults = {
        "cam1": [
            Fault("unplug", at=20, frames=30),
            Fault("late", at=90, delay_s=0.8),
            Fault("wrong_size", at=110, frames=3),
        ],
        "cam3": [Fault("stop", at=40, frames=20)],
    }
    cams = [FaultInjectingCamera(c, faults.get(c.camera_id, ())) for c in inner]
    errors: list[str] = []
    core.error.connect(errors.append)
    core.use_cameras(cams, rig.calibration, labels=initial_labels(inner, 0))
    take_dir = tmp_path / "take"
    core.start_take_recording(take_dir, image_format="pgm", max_frames=FRAMES)
    core.start()
    statuses: dict[str, set[str]] = {c: set() for c in core.camera_ids}
    deadline = time.monotonic() + 20.0
    while core.is_recording_take and time.monotonic() < deadline:
        for cid in core.camera_ids:
            snap = core.latest_camera(cid)
            if snap is not None:
                statuses[cid].add(snap.status)
        time.sleep(0.005)
    assert not core.is_recording_take, "the recording did not reach its frame count"
    snaps = {c: core.latest_camera(c) for c in core.camera_ids}
    core.stop()
    stats = core.take_recorder.stats()

    good = ["cam0", "cam2"]
    assert all(snaps[c].dropped == 0 and snaps[c].status == "ok" for c in good)
    # (cam3's read timed out: it is reopened at once, "lost" too briefly to be polled.)
    assert statuses["cam1"] >= {"ok", "lost"} and "ok" in statuses["cam3"]
    assert snaps["cam1"].status == "ok" and snaps["cam3"].status == "ok"  # reopened
    assert cams[1].opens >= 2 and cams[3].opens >= 2
    # The errors signal crosses threads: queued until the event loop runs.
    qtbot.waitUntil(lambda: any("unplugged" in e for e in errors), timeout=2000)
    qtbot.waitUntil(lambda: any("stopped delivering" in e for e in errors), timeout=2000)
    qtbot.waitUntil(lambda: any("160x120" in e for e in errors), timeout=2000)
    assert sum("160x120" in e for e in errors) == 1  # the wrong size, said once

    take = read_take(take_dir)
    assert take.complete and take.frame_count == FRAMES
    for k, cid in enumerate(c.camera_id for c in cams):
        expected = [i for i in cams[k].delivered_ok if i < FRAMES]
        present = [i for i in range(FRAMES) if take.frame_path(cid, i) is not None]
        assert present == expected, cid
        assert stats.frames[cid] == len(expected), cid
    assert stats.total_dropped == 0 and stats.errors == 0
    assert len(cams[0].delivered_ok) >= FRAMES and cams[0].delivered_ok[:FRAMES] == list(
        range(FRAMES)
    )
    lost1 = set(range(FRAMES)) - set(cams[1].delivered_ok)
    assert set(range(20, 50)) <= lost1 and {110, 111, 112} <= lost1
    assert 90 in cams[1].delivered_ok  # late, but recorded
    assert set(range(40, 60)) <= set(range(FRAMES)) - set(cams[3].delivered_ok)

    # Replay: the faulty camera's frames are missing, the others are where they were.
    replay = ReplayCamera(take, "cam1")
    replay.open()
    got = []
    while (frame := replay.read()) is not None:
        got.append(frame.index)
        if frame.index in (19, 90, 113):
            assert np.array_equal(frame.image, inner[1].render(frame.index))
            assert frame.time_s == pytest.approx(frame.index / FPS)
    assert got == [i for i in cams[1].delivered_ok if i < FRAMES]


def test_fault_validation() -> None:
    with pytest.raises(InputError):
        Fault("explode", at=1)
    with pytest.raises(InputError):
        Fault("late", at=-1)


def test_a_camera_missing_at_the_start_is_waited_for(core: MocapCore, monkeypatch) -> None:
    import openmocap_studio.runtime.core.session as core_module

    monkeypatch.setattr(core_module, "MIN_BUDGET_S", 0.6)
    rig = SyntheticRig.around(WalkingScene(rate_hz=FPS), 3, width=320, height=240)
    inner = rig.cameras(realtime=False, fps=FPS, loop=True)
    faults = {"cam2": [Fault("unplug", at=0, frames=30)]}
    cams = [FaultInjectingCamera(c, faults.get(c.camera_id, ())) for c in inner]
    core.use_cameras(cams, rig.calibration, labels=initial_labels(inner, 0))
    core.start()
    deadline = time.monotonic() + 10.0
    seen_lost = False
    while time.monotonic() < deadline:
        snap = core.latest_camera("cam2")
        seen_lost |= snap is None or snap.status == "lost"
        if snap is not None and snap.status == "ok" and snap.index > 60:
            break
        time.sleep(0.01)
    snaps = {c: core.latest_camera(c) for c in core.camera_ids}
    core.stop()
    assert seen_lost and snaps["cam2"].status == "ok"
    assert cams[2].delivered_ok[0] >= 30  # it came back on its clock, frames 0..29 are gone
    assert snaps["cam0"].dropped == 0 and snaps["cam1"].dropped == 0


def test_a_camera_whose_read_timed_out_is_reopened_at_once(core: MocapCore, monkeypatch) -> None:
    """A driver's read timeout (a USB hiccup: "stop" for 20 frames, then an error) is
    over when it is reported: the camera is reopened straight away, not after the
    wait between attempts at an unplugged one (made 5 s here: a controller that
    waited would lose 250 more frames)."""
    import openmocap_studio.runtime.core.session as core_module
    import openmocap_studio.runtime.video_controller as vc_module

    monkeypatch.setattr(core_module, "MIN_BUDGET_S", 0.6)
    monkeypatch.setattr(vc_module, "RECONNECT_S", 5.0)
    rig = SyntheticRig.around(WalkingScene(rate_hz=FPS), 3, width=320, height=240)
    inner = rig.cameras(realtime=False, fps=FPS, loop=True)
    cams = [
        FaultInjectingCamera(c, [Fault("stop", at=30, frames=20)] if c.camera_id == "cam1" else [])
        for c in inner
    ]
    core.use_cameras(cams, rig.calibration, labels=initial_labels(inner, 0))
    core.start()
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline and not any(i >= 80 for i in cams[1].delivered_ok):
        time.sleep(0.01)
    core.stop()
    after = [i for i in cams[1].delivered_ok if i >= 30]
    assert after, "cam1 never came back"
    # Back within a few frames of the stall's end (50), on a busy machine too.
    assert after[0] <= 60, after[:5]
    assert cams[1].opens == 2

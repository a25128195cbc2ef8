"""MocapCore on synthetic rigs: threads, clicks, live switches, recording."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from openmocap_studio.cameras.synth_take import initial_labels
from openmocap_studio.errors import InputError
from openmocap_studio.io.trc import read_trc
from openmocap_studio.runtime.core import CoreState, MocapCore, SourceKind


def wait_until(predicate, timeout: float = 20.0, what: str = "condition") -> None:
    """Poll (the runtime's threads are plain threads: no Qt event loop needed)."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.005)


def runtime_threads() -> list[str]:
    return [
        t.name
        for t in threading.enumerate()
        if t.name.startswith(("VideoController", "CaptureController"))
    ]


def step_to(core: MocapCore, frames: int) -> None:
    target = core.position + frames
    core.step(frames)
    wait_until(lambda: core.position >= target, what=f"frame {target}")


def test_singleton_and_reset() -> None:
    a = MocapCore.instance()
    assert MocapCore.instance() is a
    MocapCore.reset_instance()
    b = MocapCore.instance()
    assert b is not a and b.state is CoreState.IDLE


@pytest.mark.parametrize("realtime", [False, True])
def test_start_stop_joins_every_thread(core: MocapCore, realtime: bool) -> None:
    core.use_synthetic_rig(3, realtime=realtime)
    assert core.source_kind is SourceKind.SYNTHETIC and core.camera_ids == ["cam0", "cam1", "cam2"]
    states: list[str] = []
    core.stateChanged.connect(states.append)
    core.start()
    assert core.state is CoreState.LIVE
    assert len(runtime_threads()) == 4
    wait_until(lambda: core.latest_frame_set() is not None and core.position >= 10)
    core.stop()
    assert runtime_threads() == []
    assert core.state is CoreState.IDLE
    core.stop()  # idempotent
    assert states == ["live", "idle"]


def test_clicked_names_follow_their_markers_for_100_frames(core: MocapCore) -> None:
    core.use_synthetic_rig(4, "walking", 100.0, realtime=False, labelled=False)
    core.start(playing=False)
    wait_until(lambda: all(core.latest_camera(c) for c in core.camera_ids))
    assert core.position == 0
    cams = [core.camera(c) for c in core.camera_ids]
    truth = initial_labels(cams, 0)  # true projections, markers clear of others
    changed: list[str] = []
    core.labelsChanged.connect(changed.append)
    clicks = 0
    for cid, labels in truth.cameras.items():
        for click in labels:
            assert core.set_label(cid, click.name, click.x + 0.7, click.y - 0.5)
            clicks += 1
    assert clicks >= 40 and len(changed) == clicks
    assert not core.set_label("cam0", "Hips", -500.0, -500.0)  # nowhere near a POI
    snap = core.latest_camera("cam0")
    assert set(snap.tracked.names) == {c.name for c in truth.cameras["cam0"]}
    errors, followed, total = [], 0, 0
    for _ in range(100):
        step_to(core, 1)
        i = core.position
        for cam in cams:
            snap = core.latest_camera(cam.camera_id)
            assert snap.index == i
            centers, _, visible = cam.project(i)
            names = cam.scene.names
            for name, xy, poi in zip(
                snap.tracked.names, snap.tracked.xy, snap.tracked.poi_index, strict=True
            ):
                m = names.index(name)
                if poi < 0 or not visible[m]:
                    continue
                total += 1
                dist = np.hypot(*(centers - xy).T)
                errors.append(float(dist[m]))
                # On its own marker: the nearest true projection is the named one.
                followed += int(np.nanargmin(dist)) == m
    assert core.position == 100
    assert total > 100 * 40
    assert followed / total > 0.99, (followed, total)
    assert np.median(errors) < 0.3
    rec = core.latest_frame_set().reconstruction
    assert rec.valid.sum() >= 16


def test_threshold_change_applies_on_the_next_frame(lockstep_rig: MocapCore) -> None:
    core = lockstep_rig
    core.start(playing=False)
    step_to(core, 5)

    def poi_total() -> int:
        return sum(len(core.latest_camera(c).pois) for c in core.camera_ids)

    def area_total() -> float:
        return sum(float(core.latest_camera(c).pois.area.sum()) for c in core.camera_ids)

    before, area_before = poi_total(), area_total()
    seen: list[str] = []
    core.paramsChanged.connect(seen.append)
    # A larger smallest blob than the automatic one: fewer POIs on the next frame.
    core.update_params("detector", min_area=60.0)
    assert core.stage_params("detector").min_area == 60.0 and seen == ["detector"]
    step_to(core, 1)
    after = poi_total()
    assert after < before - 5, (before, after)
    core.update_params("detector", min_area="auto", threshold=120)
    step_to(core, 1)
    # A lower threshold than the automatic one (231 on these saturated markers):
    # about the same markers, larger blobs (their soft edge counts).
    assert poi_total() >= before - 3 and area_total() > 1.1 * area_before
    with pytest.raises(InputError):
        core.update_params("detector", threshold=300)
    with pytest.raises(InputError):
        core.update_params("detector", no_such_parameter=1)


def test_tracker_switch_live_keeps_the_labels(lockstep_rig: MocapCore) -> None:
    core = lockstep_rig
    core.start(playing=False)
    step_to(core, 20)
    held = {c: set(core.latest_camera(c).tracked.names) for c in core.camera_ids}
    assert "kalman" in core.available("tracker")
    changes: list[tuple[str, str]] = []
    core.stageChanged.connect(lambda s, n: changes.append((s, n)))
    core.set_stage("tracker", "kalman")
    assert core.current_stage("tracker") == "kalman" and changes == [("tracker", "kalman")]
    assert type(core.stage_params("tracker")).__name__ == "KalmanParams"
    step_to(core, 30)
    cams = [core.camera(c) for c in core.camera_ids]
    errors, right = [], 0
    for cam in cams:
        snap = core.latest_camera(cam.camera_id)
        assert len(set(snap.tracked.names) & held[cam.camera_id]) >= 0.8 * len(held[cam.camera_id])
        centers, _, visible = cam.project(snap.index)
        for name, xy, poi in zip(
            snap.tracked.names, snap.tracked.xy, snap.tracked.poi_index, strict=True
        ):
            m = cam.scene.names.index(name)
            if poi >= 0 and visible[m]:
                dist = np.hypot(*(centers - xy).T)
                errors.append(float(dist[m]))
                right += int(np.nanargmin(dist)) == m
    # Every name on its own marker (one may sit on a blob two markers merged into).
    assert len(errors) >= 50 and right >= len(errors) - 2
    assert np.median(errors) < 0.3
    assert core.latest_frame_set().reconstruction.valid.sum() >= 16
    core.set_stage("reconstructor", core.available("reconstructor")[0])
    step_to(core, 2)
    with pytest.raises(InputError):
        core.set_stage("tracker", "no-such-tracker")


def test_recording_writes_every_frame_set_with_the_names(lockstep_rig, tmp_path, qtbot) -> None:
    core = lockstep_rig
    core.start(playing=False)
    wait_until(lambda: core.latest_frame_set() is not None)
    finished: list[tuple[str, int]] = []
    core.recordingFinished.connect(lambda p, n: finished.append((p, n)))
    core.start_recording(tmp_path / "take.trc", ("trc", "csv"))
    assert core.state is CoreState.RECORDING
    assert core.recording_path == str(tmp_path / "take.trc")
    step_to(core, 49)
    path = core.stop_recording()
    assert path == str(tmp_path / "take.trc") and core.state is CoreState.LIVE
    assert core.recorded_frames == 50
    # Emitted on the capture thread: Qt queues it to this (the GUI) thread.
    qtbot.waitUntil(lambda: finished == [(path, 50)], timeout=2000)
    assert core.capture_time_s > 0
    trc = read_trc(path)
    assert trc.xyz.shape[0] == 50
    assert list(trc.names) == list(core.camera(core.camera_ids[0]).scene.names)
    assert np.isfinite(trc.xyz).all(axis=2).mean() > 0.95
    csv_lines = (tmp_path / "take.csv").read_text().splitlines()
    assert len(csv_lines) >= 50
    with pytest.raises(InputError):
        core.start_recording(tmp_path / "no" / "such" / "take.trc")
    with pytest.raises(InputError):
        core.start_recording(tmp_path / "take.xyz", ("xyz",))


def test_stop_mid_recording_leaves_a_valid_file(lockstep_rig, tmp_path) -> None:
    core = lockstep_rig
    core.start_recording(tmp_path / "cut.trc")
    core.start()  # a synthetic rig plays at once
    wait_until(lambda: core.recorded_frames >= 20)
    core.stop()
    trc = read_trc(tmp_path / "cut.trc")
    assert trc.xyz.shape[0] == core.recorded_frames >= 20
    assert core.recording_path is None


def test_labels_save_and_load_round_trip(lockstep_rig, tmp_path) -> None:
    core = lockstep_rig
    core.start(playing=False)
    step_to(core, 3)
    core.save_labels(tmp_path / "labels.json")
    from openmocap_studio.io.labels_file import read_labels

    saved = read_labels(tmp_path / "labels.json")
    assert saved.frame == 3 and sum(len(v) for v in saved.cameras.values()) >= 40
    core.clear_labels()
    assert all(not core.latest_camera(c).tracked.names for c in core.camera_ids)
    core.load_labels(tmp_path / "labels.json")
    wait_until(
        lambda: (
            core.position == 3 and all(core.latest_camera(c).tracked.names for c in core.camera_ids)
        )
    )
    again = {c: set(core.latest_camera(c).tracked.names) for c in core.camera_ids}
    assert again == {c: {k.name for k in v} for c, v in saved.cameras.items()}

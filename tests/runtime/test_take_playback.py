"""Replayed takes: lockstep equality with ``process``, play / pause / step / seek."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from openmocap_studio.cameras.rig import SyntheticRig
from openmocap_studio.cameras.scenes import WalkingScene
from openmocap_studio.cameras.synth_take import render_take
from openmocap_studio.runtime.core import MocapCore, SourceKind

FRAMES = 60


def wait_until(predicate, timeout: float = 30.0, what: str = "condition") -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.005)


@pytest.fixture(scope="module")
def take_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    scene = WalkingScene()
    rig = SyntheticRig.around(scene, 4, seed=3)
    out = tmp_path_factory.mktemp("take") / "walk"
    render_take(scene, rig, out, frames=FRAMES, seed=3, workers=2)
    return out


def test_recording_a_replayed_take_equals_process(
    take_dir: Path, tmp_path: Path, process_bytes
) -> None:
    expected = process_bytes(take_dir, tmp_path / "process.trc")
    core = MocapCore.instance()
    core.open_take(take_dir, realtime=False)
    assert core.source_kind is SourceKind.TAKE and core.frame_count == FRAMES
    core.start()  # a take opens paused on its first frame
    wait_until(lambda: core.latest_frame_set() is not None)
    assert not core.is_playing and core.position == 0
    core.start_recording(tmp_path / "live.trc")
    core.play()
    wait_until(lambda: core.recording_path is None, what="the end of the take")
    assert core.recorded_frames == FRAMES and not core.is_playing
    assert core.position == FRAMES - 1
    got = (tmp_path / "live.trc").read_bytes()
    assert got.replace(b"live.trc", b"process.trc") == expected


def test_rewind_then_record_equals_process_again(
    take_dir: Path, tmp_path: Path, process_bytes
) -> None:
    expected = process_bytes(take_dir, tmp_path / "process.trc")
    core = MocapCore.instance()
    core.open_take(take_dir, realtime=False)
    core.start()
    core.step(25)
    wait_until(lambda: core.position == 25)
    core.seek(0)  # back to the labels' frame: tracking starts over with them
    wait_until(lambda: core.position == 0 and core.latest_frame_set().index == 0)
    core.start_recording(tmp_path / "again.trc")
    core.play()
    wait_until(lambda: core.recording_path is None)
    got = (tmp_path / "again.trc").read_bytes()
    assert got.replace(b"again.trc", b"process.trc") == expected


def test_play_pause_step_seek(take_dir: Path, qtbot) -> None:
    core = MocapCore.instance()
    core.open_take(take_dir, realtime=True)  # paced at the take's 100 Hz
    changes: list[int] = []
    core.playbackChanged.connect(lambda: changes.append(1))
    core.start()
    wait_until(lambda: core.latest_frame_set() is not None)
    assert core.position == 0 and not core.is_playing
    core.step()
    wait_until(lambda: core.position == 1)
    core.step(4)
    wait_until(lambda: core.position == 5)
    assert not core.is_playing
    core.seek(40)
    wait_until(lambda: core.position == 40)
    assert core.latest_camera("cam0").index == 40
    start = time.monotonic()
    core.play()
    assert core.is_playing
    wait_until(lambda: core.position >= 50)
    core.pause()
    time.sleep(0.05)  # a frame set in flight when pausing still finishes
    stopped_at = core.position
    time.sleep(0.1)
    assert core.position == stopped_at and not core.is_playing
    # 10 frames at 100 Hz take about 0.1 s when paced.
    assert time.monotonic() - start >= 0.08
    core.play()
    wait_until(lambda: not core.is_playing, what="the end")
    assert core.position == FRAMES - 1
    core.set_loop(True)
    core.seek(FRAMES - 3)
    core.play()
    wait_until(lambda: core.position < FRAMES - 3, what="a loop back to the start")
    assert core.is_playing
    core.pause()
    qtbot.waitUntil(lambda: len(changes) >= 5, timeout=2000)
    with pytest.raises(Exception, match="outside"):
        core.seek(FRAMES)

"""The capture engine in its own process (runtime/remote_core.py, engine_host.py):
the façade behaves as MocapCore does, and no recording is lost when either
process dies."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from openmocap_studio.cameras.rig import SyntheticRig
from openmocap_studio.cameras.scenes import WalkingScene
from openmocap_studio.cameras.synth_take import render_take
from openmocap_studio.errors import InputError
from openmocap_studio.io.take import read_frame, read_take
from openmocap_studio.io.trc import read_trc
from openmocap_studio.runtime.core import CoreState, MocapCore, SourceKind
from openmocap_studio.runtime.remote_core import EngineGone, RemoteCore

FRAMES = 40


@pytest.fixture(scope="module")
def take_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    scene = WalkingScene()
    rig = SyntheticRig.around(scene, 3, width=320, height=240, seed=5)
    out = tmp_path_factory.mktemp("take") / "walk"
    render_take(scene, rig, out, frames=FRAMES, seed=5, workers=2)
    return out


@pytest.fixture
def remote():
    core = RemoteCore()
    yield core
    core.close()


def test_calls_properties_errors_and_signals_cross(remote: RemoteCore, take_dir: Path) -> None:
    changes: list[str] = []
    remote.sourceChanged.connect(lambda: changes.append("source"))
    remote.open_take(take_dir, realtime=False)
    assert remote.source_kind is SourceKind.TAKE
    assert remote.camera_ids == ["cam0", "cam1", "cam2"]
    assert remote.camera_resolution("cam1") == (320, 240)
    # Cameras live in the engine: what they report comes over (the Cameras dialog).
    assert remote.camera_settings("cam1")["Size"] == "320x240"
    assert remote.frame_count == FRAMES
    assert remote.state is CoreState.IDLE
    # The engine's signal came through (its receiver thread; no Qt here).
    deadline = time.monotonic() + 5
    while not changes and time.monotonic() < deadline:
        _process_qt_events()  # with a Qt app, main-thread slots run on its loop
        time.sleep(0.01)
    assert changes == ["source"]
    # An InputError raised in the engine is an InputError here, same message.
    with pytest.raises(InputError) as err:
        remote.seek(FRAMES + 5)
    local = MocapCore()
    local.open_take(take_dir, realtime=False)
    with pytest.raises(InputError) as expected:
        local.seek(FRAMES + 5)
    assert str(err.value) == str(expected.value)
    assert remote.stage_params("tracker") == local.stage_params("tracker")
    with pytest.raises(RuntimeError, match="set_camera_control"):
        remote.camera_call("cam0", lambda c: None)


def test_seek_returns_with_the_frame_already_here(remote: RemoteCore, take_dir: Path) -> None:
    remote.open_take(take_dir, realtime=False)
    remote.start()
    take = read_take(take_dir)
    for index in (7, 30, 2):
        remote.seek(index)
        # No waiting: the engine published the frame before it answered.
        assert remote.position == index
        assert all(remote.latest_camera(c).index == index for c in remote.camera_ids)
        assert remote.latest_frame_set().index == index
        # The images came through shared memory: the take's own frames.
        for c in remote.camera_ids:
            np.testing.assert_array_equal(remote.latest_camera(c).image, read_frame(take, c, index))
    remote.step(3)  # as MocapCore.step: asked, then shown
    deadline = time.monotonic() + 10
    # The engine moves the position once every camera's snapshot shows the frame
    # (not the other way round: a camera may show frame 5 while the position is 4).
    while remote.position != 5 and time.monotonic() < deadline:
        time.sleep(0.01)
    assert remote.position == 5 and remote.latest_camera("cam2").index == 5
    remote.stop()
    assert remote.state is CoreState.IDLE


def test_a_recording_through_the_engine_equals_process(
    remote: RemoteCore, take_dir: Path, tmp_path: Path, process_bytes
) -> None:
    expected = process_bytes(take_dir, tmp_path / "process.trc")
    remote.open_take(take_dir, realtime=False)
    remote.start()
    remote.start_recording(tmp_path / "live.trc")
    remote.play()
    deadline = time.monotonic() + 60
    while remote.recording_path is not None and time.monotonic() < deadline:
        time.sleep(0.02)
    assert remote.recorded_frames == FRAMES
    history = remote.stage_history(3600.0)
    assert [s.index for s in history] == list(range(FRAMES))  # every frame set came
    got = (tmp_path / "live.trc").read_bytes()
    assert got.replace(b"live.trc", b"process.trc") == expected


def test_the_scripted_capture_runs_in_the_engine(
    remote: RemoteCore, take_dir: Path, tmp_path: Path, process_bytes
) -> None:
    import argparse

    expected = process_bytes(take_dir, tmp_path / "process.trc")
    remote.open_take(take_dir, realtime=False)
    args = argparse.Namespace(
        output=str(tmp_path / "x.trc"), record_take=None, take_format=None, duration=None
    )
    capture = remote.scripted_capture(args)
    capture.start()
    remote.start()
    deadline = time.monotonic() + 60
    while not capture.poll() and time.monotonic() < deadline:
        time.sleep(0.02)
    summary = capture.finish()
    assert summary.frames == FRAMES and summary.dropped == 0
    got = (tmp_path / "x.trc").read_bytes()
    assert got.replace(b"x.trc", b"process.trc") == expected


def test_an_engine_that_dies_is_reported_and_then_refused(tmp_path: Path) -> None:
    core = RemoteCore()
    errors: list[str] = []
    core.error.connect(errors.append)
    core.use_synthetic_rig(2, "walking", 50.0, realtime=True, width=160, height=120)
    os.kill(core.engine_pid, signal.SIGKILL)
    deadline = time.monotonic() + 10
    while not errors and time.monotonic() < deadline:
        _process_qt_events()
        time.sleep(0.02)
    assert errors and "stopped unexpectedly" in errors[0]
    with pytest.raises(EngineGone, match="not running"):
        core.start()
    core.stop()  # a no-op now, as closing is
    core.close()


_WINDOW_THAT_DIES = textwrap.dedent(
    """
    import sys, time
    from openmocap_studio.runtime.remote_core import RemoteCore
    core = RemoteCore()
    core.use_synthetic_rig(2, "walking", 50.0, realtime=True, width=160, height=120)
    core.start_recording(sys.argv[1])
    core.start()
    while core.recorded_frames < 25:
        time.sleep(0.02)
    print(core.engine_pid, flush=True)
    time.sleep(60)  # killed here
    """
)


def test_the_window_process_dying_keeps_the_recording(tmp_path: Path) -> None:
    out = tmp_path / "take.trc"
    window = subprocess.Popen(
        [sys.executable, "-c", _WINDOW_THAT_DIES, str(out)], stdout=subprocess.PIPE, text=True
    )
    assert window.stdout is not None
    engine_pid = int(window.stdout.readline())
    window.kill()  # the window's process is gone without a word
    window.wait()
    # The engine sees its connection close, stops its threads, finishes the TRC
    # and exits by itself.
    deadline = time.monotonic() + 30
    while _alive(engine_pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not _alive(engine_pid)
    trc = read_trc(out)
    assert len(trc.xyz) >= 25  # every frame recorded until then, with a true header


def _process_qt_events() -> None:
    """Run the Qt event loop once when this process has a Qt application (another
    test made one): the signals' main-thread slots are queued to it then."""
    qtcore = sys.modules.get("PySide6.QtCore")
    if qtcore is not None and qtcore.QCoreApplication.instance() is not None:
        qtcore.QCoreApplication.processEvents()


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            state = f.read().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"

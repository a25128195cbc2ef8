"""The real studio: MainWindow on the real MocapCore (threads), driven like a user.

The synthetic rig runs in lockstep (``realtime=False``), paused, and the tests
step it, so every frame is known and the results are deterministic.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator

import numpy as np
import pytest
from PySide6.QtCore import Qt, QTimer
from PySide6.QtWidgets import QApplication, QPushButton, QSlider

from openmocap_studio.cameras.rig import SyntheticRig
from openmocap_studio.cameras.scenes import WalkingScene
from openmocap_studio.cameras.synth_take import render_take
from openmocap_studio.commands.capture import configure_studio_core
from openmocap_studio.gui.app import main as studio_main
from openmocap_studio.gui.main_window import MainWindow
from openmocap_studio.io.trc import read_trc
from openmocap_studio.pipeline.detection.threshold_cc import ThresholdCCDetector
from openmocap_studio.runtime.core import MocapCore

pytestmark = pytest.mark.gui
TIMEOUT_MS = 20000


def _open(qtbot, settings, *, labelled: bool) -> tuple[MainWindow, MocapCore]:
    MocapCore.reset_instance()
    core = MocapCore.instance()
    core.use_synthetic_rig(4, "walking", 100.0, realtime=False, labelled=labelled)
    core.start(playing=False)
    window = MainWindow(core=core, settings=settings)
    window.error_dialogs = False
    qtbot.addWidget(window)
    window.show()
    qtbot.waitExposed(window)
    _activate(qtbot, window)
    qtbot.waitUntil(lambda: all(core.latest_camera(c) for c in core.camera_ids), timeout=TIMEOUT_MS)
    window.poll()
    return window, core


def _activate(qtbot, window: MainWindow) -> None:
    """Make the window the active one (shortcuts and popups need it). Xvfb has no
    window manager: activation is asked for again until it is given, since a
    request right after another test's studio quit (``app.exec()`` ended by
    ``QApplication.quit()``) is sometimes lost."""

    def active() -> bool:
        if not window.isActiveWindow():
            window.windowHandle().requestActivate()
        return window.isActiveWindow()

    qtbot.waitUntil(active, timeout=TIMEOUT_MS)


@pytest.fixture
def studio(qtbot, settings) -> Iterator[tuple[MainWindow, MocapCore]]:
    """The studio on an unlabelled 4-camera lockstep walking rig, paused at frame 0."""
    window, core = _open(qtbot, settings, labelled=False)
    yield window, core
    window.close()  # stops the core (joins its threads)
    MocapCore.reset_instance()


@pytest.fixture
def labelled_studio(qtbot, settings) -> Iterator[tuple[MainWindow, MocapCore]]:
    window, core = _open(qtbot, settings, labelled=True)
    yield window, core
    window.close()
    MocapCore.reset_instance()


def step(qtbot, window: MainWindow, core: MocapCore, frames: int = 1) -> int:
    """Step through the window's action and wait until every pane has the new frame.
    (A seek returns once its frame is shown, so the position read here is the frame
    a step counts from, even right after a seek.)"""
    target = core.position + frames
    if frames == 1:
        window.step_action.trigger()
    else:
        window.step(frames)
    qtbot.waitUntil(
        lambda: (
            core.position == target
            and all(core.latest_camera(c).index == target for c in core.camera_ids)
        ),
        timeout=TIMEOUT_MS,
    )
    window.poll()
    return target


def _lonely_marker(core: MocapCore, cid: str, index: int) -> tuple[int, np.ndarray]:
    """A marker visible in camera ``cid`` at ``index`` whose projection is ≥ 25 px from
    every other one and on a detected POI: (marker, (x, y) of that POI)."""
    camera = core.camera(cid)
    centers, _, visible = camera.project(index)
    pois = core.latest_camera(cid).pois
    for m in np.flatnonzero(visible):
        others = np.delete(centers[visible], list(np.flatnonzero(visible)).index(m), axis=0)
        if len(others) and np.min(np.hypot(*(others - centers[m]).T)) < 25:
            continue
        i, d = pois.nearest(*centers[m])
        if d < 1.0:
            return int(m), pois.xy[i]
    raise AssertionError("no lonely marker in view")


def test_click_a_marker_name_it_and_it_follows_for_100_frames(qtbot, studio):
    window, core = studio
    view = window.camera_views["cam0"]
    m, (x, y) = _lonely_marker(core, "cam0", core.position)
    name = core.camera("cam0").scene.names[m]
    qtbot.mouseClick(view, Qt.MouseButton.LeftButton, pos=view.widget_pixel(x, y))
    menu = view.chooser
    assert menu is not None and menu.isVisible()
    assert [a.data() for a in menu.actions() if a.data()] == core.names
    changed: list[str] = []
    core.labelsChanged.connect(changed.append)  # the engine's signals are not Qt's
    view.chooser_action(name).trigger()
    qtbot.waitUntil(lambda: "cam0" in changed, timeout=TIMEOUT_MS)
    core.labelsChanged.disconnect(changed.append)
    qtbot.waitUntil(lambda: name in core.latest_camera("cam0").tracked.names)
    camera = core.camera("cam0")
    on_marker = 0
    for _ in range(100):
        i = step(qtbot, window, core)
        snap = view.snapshot  # what the pane draws
        assert snap.index == i
        k = snap.tracked.names.index(name)
        assert snap.tracked.names.count(name) == 1
        centers, _, visible = camera.project(i)
        if snap.tracked.poi_index[k] < 0 or not visible[m]:
            continue
        d = np.hypot(*(centers - snap.tracked.xy[k]).T)
        assert int(np.nanargmin(d)) == m, f"frame {i}: {name} left its marker"
        on_marker += d[m] < 1.0
    assert on_marker >= 90


def test_cancel_leaves_the_marker_unlabelled(qtbot, studio):
    window, core = studio
    view = window.camera_views["cam1"]
    _, (x, y) = _lonely_marker(core, "cam1", core.position)
    qtbot.mouseClick(view, Qt.MouseButton.LeftButton, pos=view.widget_pixel(x, y))
    with qtbot.waitSignal(view.labelCancelled):
        qtbot.keyClick(view.chooser, Qt.Key.Key_Escape)
    step(qtbot, window, core, 3)
    assert core.latest_camera("cam1").tracked.names == ()


def test_record_start_stop_gives_a_trc(qtbot, labelled_studio, tmp_path):
    window, core = labelled_studio
    step(qtbot, window, core)
    window.recording_file = tmp_path / "walk.trc"
    _activate(qtbot, window)  # shortcuts need an active window
    qtbot.keyClick(window, Qt.Key.Key_R, Qt.KeyboardModifier.ControlModifier)
    assert core.state.value == "recording", getattr(window, "last_error", None)
    first = core.position
    step(qtbot, window, core, 40)
    last = core.position
    qtbot.keyClick(
        window,
        Qt.Key.Key_R,
        Qt.KeyboardModifier.ControlModifier | Qt.KeyboardModifier.ShiftModifier,
    )
    assert core.state.value == "live"
    traj = read_trc(tmp_path / "walk.trc")
    # The frame shown when recording started is the first row (a paused lockstep source).
    assert traj.xyz.shape[0] == core.recorded_frames == last - first + 1
    assert set(traj.names) <= set(core.names) and len(traj.names) >= 16
    truth = WalkingScene(rate_hz=100.0)
    errors = []
    for row, index in enumerate(range(first, last + 1)):
        true = truth.positions(index)
        for j, n in enumerate(traj.names):
            errors.append(np.linalg.norm(traj.xyz[row, j] - true[truth.names.index(n)]))
    assert np.nanmedian(errors) < 5.0  # mm
    window.update_status()
    assert window.recording_label.text() == "live"
    assert window.capture_time_label.text().strip() != "00:00.000"


def test_open_take_seek_step(qtbot, studio, tmp_path):
    window, core = studio
    scene = WalkingScene(rate_hz=100.0)
    rig = SyntheticRig.around(scene, 3)
    render_take(scene, rig, tmp_path / "take", frames=30, workers=2)
    assert window.open_take(tmp_path / "take")
    assert list(window.camera_views) == ["cam0", "cam1", "cam2"]
    qtbot.waitUntil(lambda: all(core.latest_camera(c) for c in core.camera_ids), timeout=TIMEOUT_MS)
    window.poll()
    assert window.frame_slider.isEnabled() and window.frame_slider.maximum() == 29
    assert not core.is_playing and core.position == 0
    window.frame_slider.setValue(20)  # the user drags the slider
    # The seek is done when every camera shows frame 20 (not only the first one).
    qtbot.waitUntil(
        lambda: (
            core.position == 20 and all(core.latest_camera(c).index == 20 for c in core.camera_ids)
        ),
        timeout=TIMEOUT_MS,
    )
    step(qtbot, window, core)
    assert core.position == 21 and window.frame_spin.value() == 21
    assert window.camera_views["cam2"].snapshot.index == 21
    window.frame_spin.setValue(5)
    qtbot.waitUntil(lambda: core.latest_camera("cam1").index == 5, timeout=TIMEOUT_MS)
    # Back to the frame of the take's labels.json: tracking restarts with its names.
    window.frame_spin.setValue(0)
    qtbot.waitUntil(lambda: core.latest_camera("cam1").index == 0, timeout=TIMEOUT_MS)
    assert core.position == 0  # the seek returned with its frame shown: a step counts from it
    step(qtbot, window, core)
    assert core.position == 1
    assert core.latest_frame_set().reconstruction.valid.sum() >= 12


def test_threshold_in_the_panel_changes_the_poi_count(qtbot, studio):
    window, core = studio
    slider = window.parameters.forms["detector"].findChild(QSlider, "threshold_slider")
    counts = {}
    bounds = {"min_area": 2.0, "max_area": 5000.0}
    core.update_params("detector", **bounds)
    for threshold in (20, 230):
        slider.setValue(threshold)
        assert core.stage_params("detector").threshold == threshold
        step(qtbot, window, core)
        snap = window.camera_views["cam0"].snapshot
        expected = ThresholdCCDetector(threshold=threshold, **bounds).detect(snap.image)
        assert len(snap.pois) == len(expected)
        counts[threshold] = len(snap.pois)
    assert counts[20] != counts[230]  # low threshold merges neighbouring markers


def test_the_panel_shows_what_the_automatic_detector_chose(qtbot, studio):
    window, core = studio
    step(qtbot, window, core)
    form = window.parameters.forms["detector"]
    form.refresh_auto()
    text = form.auto_label.text()
    # The synthetic rig's saturated markers: a high threshold, in every camera.
    for cam in core.camera_ids:
        assert f"{cam}: threshold" in text, text
    assert form.editors["threshold"].text() == "auto"
    qtbot.mouseClick(form.findChild(QPushButton, "retuneButton"), Qt.MouseButton.LeftButton)
    step(qtbot, window, core)
    assert set(core.detector_summaries()) == set(core.camera_ids)
    core.update_params("detector", threshold=200, min_area=2.0, max_area=900.0)
    form.refresh_auto()
    assert "nothing is chosen automatically" in form.auto_label.text()


def test_algorithm_menu_switches_live(qtbot, studio):
    window, core = studio
    window.stage_actions["tracker"]["kalman"].trigger()
    assert core.current_stage("tracker") == "kalman"
    assert window.parameters.forms["tracker"].title().endswith("kalman")
    step(qtbot, window, core, 2)


def test_gl_view_draws_the_reconstruction(qtbot, gl_available, labelled_studio):
    window, core = labelled_studio
    step(qtbot, window, core, 2)
    window.gl_view.refresh()
    rec = core.latest_frame_set().reconstruction
    assert window.gl_view.drawn_point_count() == int(rec.valid.sum()) >= 16
    blobs = window.gl_view.marker_blobs_on_screen()
    assert 1 <= blobs <= rec.valid.sum()


def test_display_fps_is_measured(qtbot, labelled_studio):
    window, core = labelled_studio
    for _ in range(6):
        step(qtbot, window, core)
        qtbot.wait(30)
    assert window.display_fps > 0


def test_app_main_runs_and_stops_cleanly(qtbot, tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "config"))
    MocapCore.reset_instance()
    seen = {}

    def close_studio() -> None:
        for w in QApplication.topLevelWidgets():
            if isinstance(w, MainWindow) and w.isVisible():
                seen["cameras"] = list(w.camera_views)
                seen["state"] = w.core.state.value
                w.close()

    QTimer.singleShot(1500, close_studio)
    args = argparse.Namespace(
        take=None,
        synthetic=True,
        cameras=2,
        fps=50.0,
        scene="walking",
        duration=None,
        output=None,
        settings=None,
    )
    assert studio_main(args, lambda core: configure_studio_core(core, args)) == 0
    assert seen == {"cameras": ["cam0", "cam1"], "state": "live"}
    assert MocapCore.instance().state.value == "idle"
    assert (tmp_path / "config" / "openmocap-studio" / "settings.json").is_file()
    MocapCore.reset_instance()


def test_a_name_moves_to_the_poi_clicked_last(qtbot, studio):
    window, core = studio
    view = window.camera_views["cam2"]
    pois = core.latest_camera("cam2").pois
    assert len(pois) >= 2
    (xa, ya), (xb, yb) = pois.xy[0], pois.xy[-1]
    for x, y in ((xa, ya), (xb, yb)):
        qtbot.mouseClick(view, Qt.MouseButton.LeftButton, pos=view.widget_pixel(x, y))
        with qtbot.waitSignal(core.labelsChanged, timeout=TIMEOUT_MS):
            view.chooser_action("Head").trigger()
        qtbot.waitUntil(lambda: "Head" in core.latest_camera("cam2").tracked.names)
    window.poll()
    tracked = view.snapshot.tracked
    assert tracked.names.count("Head") == 1
    k = tracked.names.index("Head")
    assert tracked.xy[k] == pytest.approx((xb, yb), abs=1e-6)


def test_stream_action_sends_frames_over_osc(qtbot, labelled_studio):
    """Capture → Stream OSC (toolbar too): every stepped frame set arrives on loopback."""
    import socket
    import threading

    from pythonosc.dispatcher import Dispatcher
    from pythonosc.osc_server import ThreadingOSCUDPServer

    window, core = labelled_studio
    frames: list[int] = []
    dispatcher = Dispatcher()
    dispatcher.map("/mocap/frame", lambda _a, index, *_rest: frames.append(int(index)))
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    server = ThreadingOSCUDPServer(("127.0.0.1", port), dispatcher)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        window.toggle_stream(f"127.0.0.1:{port}")
        assert window.stream_action.isChecked() and core.stream_target is not None
        step(qtbot, window, core, 10)
        qtbot.waitUntil(lambda: len(frames) >= 10, timeout=10000)
        assert frames == sorted(frames)
        window.toggle_stream()
        assert not window.stream_action.isChecked() and core.stream_target is None
    finally:
        server.shutdown()
        server.server_close()
        thread.join(5)

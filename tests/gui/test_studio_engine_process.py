"""The studio window on its capture engine in another process (as ``openmocap-studio``
runs it): frames, clicks, steps and the 3D view go through RemoteCore."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest
from PySide6.QtCore import Qt

from openmocap_studio.cameras.rig import SyntheticRig
from openmocap_studio.cameras.scenes import scene_from_name_or_file
from openmocap_studio.gui.main_window import MainWindow
from openmocap_studio.runtime.remote_core import RemoteCore

pytestmark = pytest.mark.gui
TIMEOUT_MS = 30000
FPS = 100.0


@pytest.fixture
def remote_studio(qtbot, settings) -> Iterator[tuple[MainWindow, RemoteCore, list]]:
    """The window on an engine process running the unlabelled 4-camera lockstep
    walker, paused at frame 0; and a local copy of the same rig's cameras (the
    ground truth: the engine's cameras live in its own process)."""
    core = RemoteCore()
    core.use_synthetic_rig(4, "walking", FPS, realtime=False, labelled=False)
    core.start(playing=False)
    window = MainWindow(core=core, settings=settings)
    window.error_dialogs = False
    qtbot.addWidget(window)
    window.show()
    qtbot.waitExposed(window)
    qtbot.waitUntil(lambda: all(core.latest_camera(c) for c in core.camera_ids), timeout=TIMEOUT_MS)
    window.poll()
    scene = scene_from_name_or_file("walking", rate_hz=FPS, seed=0)
    rig = SyntheticRig.around(scene, 4, width=640, height=480, seed=0)
    truth = rig.cameras(realtime=False, fps=FPS, loop=True)
    yield window, core, truth
    window.close()
    core.close()


def _step(qtbot, window: MainWindow, core: RemoteCore) -> int:
    # From the frame shown (a bundle's position may be read an instant before the
    # engine moved it to the frame its cameras already show).
    target = max(core.latest_camera(c).index for c in core.camera_ids) + 1
    window.step_action.trigger()
    qtbot.waitUntil(
        lambda: all(core.latest_camera(c).index == target for c in core.camera_ids),
        timeout=TIMEOUT_MS,
    )
    window.poll()
    return target


def test_click_a_marker_in_a_pane_and_the_engine_tracks_it(qtbot, remote_studio) -> None:
    window, core, truth = remote_studio
    view = window.camera_views["cam0"]
    camera = truth[0]
    centers, _, visible = camera.project(0)
    pois = core.latest_camera("cam0").pois
    # A marker alone in its neighbourhood, on a detected POI.
    for m in np.flatnonzero(visible):
        d = np.hypot(*(centers[visible] - centers[m]).T)
        if np.sort(d)[1] < 25:
            continue
        i, dist = pois.nearest(*centers[m])
        if dist < 1.0:
            break
    else:
        raise AssertionError("no lonely marker")
    x, y = pois.xy[i]
    name = camera.scene.names[m]
    qtbot.mouseClick(view, Qt.MouseButton.LeftButton, pos=view.widget_pixel(x, y))
    assert view.chooser is not None and view.chooser.isVisible()
    assert name in [a.data() for a in view.chooser.actions()]  # the engine's names
    view.chooser_action(name).trigger()
    # The click went to the engine; its labelsChanged came back as a signal.
    qtbot.waitUntil(lambda: name in core.latest_camera("cam0").tracked.names, timeout=TIMEOUT_MS)
    on_marker = 0
    for _ in range(20):
        index = _step(qtbot, window, core)
        snap = view.snapshot  # what the pane draws
        assert snap.index == index
        k = snap.tracked.names.index(name)
        centers, _, visible = camera.project(index)
        if snap.tracked.poi_index[k] >= 0 and visible[m]:
            on_marker += np.hypot(*(centers[m] - snap.tracked.xy[k])) < 1.0
    assert on_marker >= 18


def test_playing_draws_the_engine_s_frames_and_status(qtbot, remote_studio) -> None:
    window, core, _ = remote_studio
    drawn = window.frames_drawn
    core.play()
    qtbot.waitUntil(lambda: window.frames_drawn > drawn + 5, timeout=TIMEOUT_MS)
    window.update_status()
    assert "cam3 640x480" in window.cameras_label.text()
    assert window.recording_label.text() == "live"
    assert window.camera_views["cam2"].snapshot.index > 0

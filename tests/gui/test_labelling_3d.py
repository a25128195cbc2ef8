"""Labelling in the 3D view: unlabelled markers (grey), rigid bodies' axes, click to name."""

from __future__ import annotations

import numpy as np
import pytest
from PySide6.QtCore import QPoint, Qt
from PySide6.QtGui import QColor

from openmocap_studio.gui.gl_view import (
    BODY_AXIS_MM,
    MARKER_RGB8,
    UNLABELLED_RGBA,
    UNLABELLED_SIZE_PX,
    VisualizationView,
)
from openmocap_studio.model.reconstruction import Reconstruction
from openmocap_studio.pipeline.labelling.rigid_body import BodyPose

pytestmark = [pytest.mark.gui, pytest.mark.gl]

NAMED = np.array([[-600.0, 0.0, 1000.0], [600.0, 0.0, 1000.0]])
GREY = np.array([[0.0, -500.0, 900.0], [0.0, 500.0, 1200.0], [np.nan, np.nan, np.nan]])


@pytest.fixture
def gl_view(qtbot, gl_available, fake_core):
    view = VisualizationView(core=fake_core)
    qtbot.addWidget(view)
    view.resize(640, 480)
    view.show()
    qtbot.waitExposed(view)
    return view


def _publish(core, poses=()) -> None:
    rec = Reconstruction(1, 0.01, ("Head", "Hips", "LeftFoot"), [*NAMED, [np.nan] * 3], [0.0] * 3)
    core.publish_labelling(reconstruction=rec, unlabelled=GREY, poses=poses)


def _pose(body: str, position: list[float], quaternion: list[float]) -> BodyPose:
    return BodyPose(body, 1, 0.01, np.array(position), np.array(quaternion), 4, 0.1)


def test_unlabelled_markers_are_grey_and_smaller(qtbot, gl_view, fake_core):
    _publish(fake_core)
    assert gl_view.refresh()
    item = gl_view.unlabelled_item
    assert item.visible()
    np.testing.assert_array_equal(item.pos, GREY[:2])  # the NaN row is not drawn
    assert item.color == UNLABELLED_RGBA and item.size == UNLABELLED_SIZE_PX
    assert gl_view.drawn_point_count() == 2  # the named ones, orange as before
    assert gl_view.unlabelled_blobs_on_screen() == 2
    assert gl_view.marker_blobs_on_screen() == 2
    fake_core.publish_labelling()  # a frame set with none: hidden
    gl_view.refresh()
    assert not item.visible()


def test_rigid_bodies_are_rgb_axes_at_their_poses(qtbot, gl_view, fake_core):
    s = np.sqrt(0.5)
    poses = (
        _pose("drone1", [100.0, 200.0, 300.0], [1.0, 0.0, 0.0, 0.0]),
        None,  # a body not found this frame: nothing drawn
        _pose("drone2", [-400.0, 0.0, 500.0], [s, 0.0, 0.0, s]),  # 90 deg about z
    )
    _publish(fake_core, poses)
    gl_view.refresh()
    item = gl_view.body_axes_item
    assert item.visible() and item.mode == "lines"
    L = BODY_AXIS_MM
    expected = [
        [100, 200, 300], [100 + L, 200, 300],
        [100, 200, 300], [100, 200 + L, 300],
        [100, 200, 300], [100, 200, 300 + L],
        [-400, 0, 500], [-400, L, 500],  # its x is the world's y
        [-400, 0, 500], [-400 - L, 0, 500],  # its y the world's -x
        [-400, 0, 500], [-400, 0, 500 + L],
    ]  # fmt: skip
    np.testing.assert_allclose(item.pos, expected, atol=1e-4)
    rgb = np.repeat(np.eye(3), 2, axis=0)
    np.testing.assert_array_equal(item.color[:, :3], np.vstack([rgb, rgb]))
    assert [name for name, _ in gl_view._body_labels] == ["drone1", "drone2"]
    fake_core.publish_labelling()
    gl_view.refresh()
    assert not item.visible() and gl_view._body_labels == []


def test_no_new_frame_set_no_redraw(qtbot, gl_view, fake_core):
    _publish(fake_core, (_pose("drone1", [0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]),))
    assert gl_view.refresh()
    redraws = gl_view.redraws
    assert not gl_view.refresh()
    assert gl_view.redraws == redraws


def _widget_point(view, xyz) -> QPoint:
    x, y = view.project(np.asarray(xyz, float)[None])[0]
    return QPoint(round(x), round(y))


def test_projection_used_for_picking_lands_on_the_drawn_marker(qtbot, gl_view, fake_core):
    _publish(fake_core)
    gl_view.refresh()
    image = gl_view.readQImage()
    dpr = image.devicePixelRatio()
    for xyz in NAMED:
        p = _widget_point(gl_view, xyz)
        c = QColor(image.pixel(round(p.x() * dpr), round(p.y() * dpr)))
        assert np.abs(np.array(c.getRgb()[:3]) - MARKER_RGB8).max() <= 40


@pytest.mark.parametrize("which", ["grey", "named"])
def test_click_a_marker_names_it_through_set_label_3d(
    qtbot, gl_view, fake_core, monkeypatch, which
):
    calls = []

    def set_label_3d(name, xyz):
        calls.append((name, tuple(xyz)))
        return True

    monkeypatch.setattr(fake_core, "set_label_3d", set_label_3d)
    _publish(fake_core)
    gl_view.refresh()
    target = GREY[1] if which == "grey" else NAMED[1]
    qtbot.mouseClick(gl_view, Qt.MouseButton.LeftButton, pos=_widget_point(gl_view, target))
    menu = gl_view.chooser
    assert menu is not None and menu.isVisible()
    assert [a.data() for a in menu.actions() if a.data()] == fake_core.names
    hips = menu.action_for("Hips")
    assert hips.isChecked()  # placed in this frame set
    assert ("this marker" in hips.text()) == (which == "named")
    with qtbot.waitSignal(gl_view.message) as blocker:
        menu.action_for("Head").trigger()
    assert calls == [("Head", pytest.approx(tuple(target)))]
    assert "Head" in blocker.args[0]
    menu.close()


def test_a_refused_name_says_so_in_the_status_bar(qtbot, fake_core, gl_available, settings):
    from openmocap_studio.gui.main_window import MainWindow

    win = MainWindow(core=fake_core, settings=settings)
    win.error_dialogs = False
    qtbot.addWidget(win)
    win.show()
    qtbot.waitExposed(win)
    view = win.gl_view
    _publish(fake_core)
    view.refresh()
    qtbot.mouseClick(view, Qt.MouseButton.LeftButton, pos=_widget_point(view, GREY[0]))
    assert view.chooser is not None
    view.chooser.action_for("Neck").trigger()  # the stand-in's set_label_3d: False
    assert "no camera has a marker" in win.statusBar().currentMessage()
    assert "Neck" in win.statusBar().currentMessage()
    view.close_chooser()
    win.close()


def test_a_click_off_the_markers_or_a_drag_opens_nothing(qtbot, gl_view, fake_core):
    _publish(fake_core)
    gl_view.refresh()
    qtbot.mouseClick(gl_view, Qt.MouseButton.LeftButton, pos=QPoint(5, 5))
    assert gl_view.chooser is None
    start = _widget_point(gl_view, NAMED[0])
    qtbot.mousePress(gl_view, Qt.MouseButton.LeftButton, pos=start)
    for k in range(1, 5):
        qtbot.mouseMove(gl_view, start + QPoint(6 * k, 0))
    qtbot.mouseRelease(gl_view, Qt.MouseButton.LeftButton, pos=start + QPoint(24, 0))
    assert gl_view.chooser is None  # that orbited the view


def test_choosing_pauses_playback_and_resumes_it(qtbot, gl_view, fake_core, monkeypatch):
    monkeypatch.setattr(fake_core, "set_label_3d", lambda name, xyz: True)
    _publish(fake_core)
    gl_view.refresh()
    fake_core.play()
    gl_view.click_at(_widget_point(gl_view, GREY[0]))
    assert not fake_core.is_playing
    gl_view.chooser.action_for("Head").trigger()
    assert fake_core.is_playing
    fake_core.pause()
    gl_view.close_chooser()


def test_on_the_real_core_a_grey_marker_clicked_and_named_is_placed(qtbot, gl_available, settings):
    """The engine (threads, lockstep synthetic walker with no names on its markers):
    the 3D points no name fits are drawn grey; naming one in the 3D view places it
    under that name from the next frame set on."""
    from openmocap_studio.gui.main_window import MainWindow
    from openmocap_studio.runtime.core import MocapCore

    MocapCore.reset_instance()
    core = MocapCore.instance()
    core.use_synthetic_rig(4, "walking", 100.0, realtime=False, labelled=False)
    core.start(playing=False)
    win = MainWindow(core=core, settings=settings)
    win.error_dialogs = False
    qtbot.addWidget(win)
    win.show()
    qtbot.waitExposed(win)
    view = win.gl_view
    try:

        def step() -> None:
            target = core.position + 1  # a step is asked for, not done, on return
            core.step(1)
            qtbot.waitUntil(
                lambda: core.position == target and core.latest_frame_set().index == target,
                timeout=20000,
            )

        step()
        while not len(core.latest_frame_set().unlabelled) and core.position < 12:
            step()  # the labeller searches for unnamed points only every few frame sets
        view.refresh()
        snap = core.latest_frame_set()
        assert not snap.reconstruction.valid.any() and len(snap.unlabelled) >= 10
        np.testing.assert_allclose(view.unlabelled_item.pos, snap.unlabelled, atol=1e-3)  # float32
        point = snap.unlabelled[0]
        qtbot.mouseClick(view, Qt.MouseButton.LeftButton, pos=_widget_point(view, point))
        assert view.chooser is not None
        view.chooser.action_for("Head").trigger()
        assert "3D: Head at" in win.statusBar().currentMessage()
        step()
        rec = core.latest_frame_set().reconstruction
        head = rec.names.index("Head")
        assert [n for n, ok in zip(rec.names, rec.valid, strict=True) if ok] == ["Head"]
        assert np.linalg.norm(rec.xyz[head] - point) < 30.0  # the walker moved 10 ms
        view.refresh()
        assert gl_view_named(view) == ["Head"]
    finally:
        view.close_chooser()
        win.close()  # stops the core
        MocapCore.reset_instance()


def gl_view_named(view: VisualizationView) -> list[str]:
    """The names a click can pick in the view (its named markers drawn)."""
    return [n for n in view._pick_names if n is not None]

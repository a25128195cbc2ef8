"""CameraView on the fake core: coordinate mapping, click → chooser → label, cancel, zoom/pan."""

from __future__ import annotations

import numpy as np
import pytest
from PySide6.QtCore import QPoint, QPointF, Qt

from openmocap_studio.gui.camera_view import CameraView

pytestmark = pytest.mark.gui


@pytest.fixture
def view(qtbot, fake_core):
    v = CameraView("cam0", core=fake_core)
    qtbot.addWidget(v)
    v.resize(640, 480)
    v.show()
    qtbot.waitExposed(v)
    assert v.refresh()
    return v


def test_mapping_is_exact_at_scale_one(view):
    assert view.scale == pytest.approx(1.0)
    assert view.widget_to_image(QPoint(0, 0)) == pytest.approx((0.0, 0.0))
    assert view.widget_to_image(QPoint(321, 17)) == pytest.approx((321.0, 17.0))
    assert view.widget_pixel(321.3, 17.7) == QPoint(321, 18)


def test_mapping_round_trips_when_zoomed_and_panned(view):
    view.zoom_by(2.5, QPointF(100, 80))
    view.pan_by(-37, 12)
    for x, y in [(0.0, 0.0), (100.25, 200.75), (639.0, 479.0)]:
        p = view.image_to_widget(x, y)
        back = view.widget_to_image(QPointF(p.x() - 0.5, p.y() - 0.5))
        assert back == pytest.approx((x, y), abs=1e-9)
    # The anchor of a zoom stays put.
    before = view.widget_to_image(QPointF(200, 150))
    view.zoom_by(1.7, QPointF(200.5, 150.5))
    assert view.widget_to_image(QPointF(200, 150)) == pytest.approx(before, abs=1e-9)


def test_wheel_zooms_and_drag_pans(qtbot, view):
    p0 = view.image_to_widget(300, 200)
    qtbot.mousePress(view, Qt.MouseButton.LeftButton, pos=QPoint(50, 50))
    for k in range(1, 6):
        qtbot.mouseMove(view, QPoint(50 + 5 * k, 50 + 3 * k))
    qtbot.mouseRelease(view, Qt.MouseButton.LeftButton, pos=QPoint(75, 65))
    p1 = view.image_to_widget(300, 200)
    assert (p1.x() - p0.x(), p1.y() - p0.y()) == pytest.approx((25.0, 15.0), abs=5.1)
    assert view.chooser is None  # a drag is not a click
    view.zoom_by(2.0)
    assert view.zoom == pytest.approx(2.0)
    view.reset_view()
    assert view.zoom == pytest.approx(1.0)


def _unlabelled_poi(view) -> tuple[int, float, float]:
    snap = view.snapshot
    i = int(snap.tracked.unlabelled[0])
    x, y = snap.pois.xy[i]
    return i, float(x), float(y)


def test_click_poi_choose_name_labels_it(qtbot, view, fake_core):
    i, x, y = _unlabelled_poi(view)
    view.zoom_by(1.8, QPointF(300, 200))  # exercise the mapping, not just scale 1
    qtbot.mouseClick(view, Qt.MouseButton.LeftButton, pos=view.widget_pixel(x, y))
    assert view.chooser is not None and view.chooser.isVisible()
    names = [a.data() for a in view.chooser.actions() if a.data()]
    assert names == fake_core.names
    with qtbot.waitSignal(view.labelChosen) as blocker:
        view.chooser_action("Head").trigger()
    name, cx, cy = blocker.args
    assert name == "Head" and (cx, cy) == pytest.approx((x, y))
    tracked = fake_core.latest_camera("cam0").tracked
    k = tracked.names.index("Head")
    assert tracked.poi_index[k] == i
    assert view.snapshot.tracked is tracked  # the view shows it at once


def test_cancel_leaves_poi_unlabelled(qtbot, view, fake_core):
    _, x, y = _unlabelled_poi(view)
    qtbot.mouseClick(view, Qt.MouseButton.LeftButton, pos=view.widget_pixel(x, y))
    menu = view.chooser
    assert menu is not None
    with qtbot.waitSignal(view.labelCancelled):
        qtbot.keyClick(menu, Qt.Key.Key_Escape)
    assert fake_core.latest_camera("cam0").tracked.names == ()


def test_click_off_any_poi_opens_nothing(qtbot, view):
    snap = view.snapshot
    # A point far from every POI.
    grid = np.stack(np.meshgrid(np.arange(10, 630, 20), np.arange(10, 470, 20)), -1).reshape(-1, 2)
    d = np.min(np.linalg.norm(grid[:, None] - snap.pois.xy[None], axis=2), axis=1)
    x, y = grid[int(np.argmax(d))]
    with qtbot.waitSignal(view.message) as blocker:
        qtbot.mouseClick(view, Qt.MouseButton.LeftButton, pos=view.widget_pixel(x, y))
    assert "no marker" in blocker.args[0]
    assert view.chooser is None


def test_chooser_marks_names_in_use_and_one_name_one_poi(qtbot, view, fake_core):
    snap = view.snapshot
    a, b = (int(k) for k in snap.tracked.unlabelled[:2])
    (xa, ya), (xb, yb) = snap.pois.xy[a], snap.pois.xy[b]
    assert fake_core.set_label("cam0", "Hips", xa, ya)
    view.refresh(force=True)
    qtbot.mouseClick(view, Qt.MouseButton.LeftButton, pos=view.widget_pixel(xb, yb))
    action = view.chooser_action("Hips")
    assert action.isChecked() and "another marker" in action.text()
    action.trigger()
    tracked = fake_core.latest_camera("cam0").tracked
    assert tracked.names.count("Hips") == 1
    assert tracked.poi_index[tracked.names.index("Hips")] == b


def test_a_chooser_opened_over_another_one_keeps_its_own_click(qtbot, view, fake_core):
    """The first menu closes as the second opens; its close, which comes later (the
    menu reports it after hiding), must not cancel the second one's click."""
    snap = view.snapshot
    a, b = (int(k) for k in snap.tracked.unlabelled[:2])
    (xa, ya), (xb, yb) = snap.pois.xy[a], snap.pois.xy[b]
    cancelled: list[tuple[float, float]] = []
    view.labelCancelled.connect(lambda x, y: cancelled.append((x, y)))
    first = view.open_chooser(a, float(xa), float(ya), view.mapToGlobal(QPoint(10, 10)))
    second = view.open_chooser(b, float(xb), float(yb), view.mapToGlobal(QPoint(20, 20)))
    assert view.chooser is second and first is not second
    qtbot.waitUntil(lambda: not first.isVisible())
    qtbot.wait(50)  # the first menu's deferred close has run
    assert view.chooser is second
    with qtbot.waitSignal(view.labelChosen) as blocker:
        view.chooser_action("Head").trigger()
    assert blocker.args[0] == "Head" and tuple(blocker.args[1:]) == pytest.approx((xb, yb))
    tracked = fake_core.latest_camera("cam0").tracked
    assert tracked.poi_index[tracked.names.index("Head")] == b
    assert cancelled == [pytest.approx((xa, ya))]  # the first click was cancelled, once


def test_save_frame_png(tmp_path, view):
    import cv2

    path = tmp_path / "frame.png"
    assert view.save_frame(str(path))
    saved = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    assert np.array_equal(saved, view.snapshot.image)


def test_context_menu_clear_labels(qtbot, view, fake_core):
    _, x, y = _unlabelled_poi(view)
    fake_core.set_label("cam0", "Head", x, y)
    menu = view.open_context_menu(view.mapToGlobal(QPoint(10, 10)))
    clear = next(a for a in menu.actions() if a.text() == "Clear labels")
    clear.trigger()
    menu.close()
    assert fake_core.latest_camera("cam0").tracked.names == ()

"""The studio's labelling UI off the 3D view: Create rigid body…, marker-set files,
the label-confidence list of the diagnostics, the name chooser's typed name."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PySide6.QtCore import Qt
from PySide6.QtWidgets import QDialogButtonBox, QFileDialog, QInputDialog

from openmocap_studio.errors import InputError
from openmocap_studio.gui.camera_view import CameraView
from openmocap_studio.gui.diagnostics import CONFIDENCE_ROLE, DiagnosticsView, confidence_rows
from openmocap_studio.gui.main_window import MainWindow
from openmocap_studio.gui.rigid_body_dialog import RigidBodyDialog
from openmocap_studio.io.markerset_file import read_marker_set, write_marker_set
from openmocap_studio.model.marker_set import Segment, marker_set_from_positions
from openmocap_studio.model.reconstruction import Reconstruction

pytestmark = pytest.mark.gui

NAMES = ("Hips", "Chest", "Neck", "Head", "LeftHand")
XYZ = np.array(
    [[0, 0, 1000], [0, 0, 1300], [0, 0, 1500], [0, 50, 1650], [np.nan, np.nan, np.nan]], float
)


def _publish(core, confidence=(0.9, 0.35, 0.6, 0.35, 0.0)) -> None:
    rec = Reconstruction(1, 0.01, NAMES, XYZ, np.zeros(len(NAMES)))
    core.publish_labelling(reconstruction=rec, confidence=np.array(confidence))


@pytest.fixture
def window(qtbot, fake_core, settings):
    win = MainWindow(core=fake_core, settings=settings, gl_view=False)
    win.error_dialogs = False
    qtbot.addWidget(win)
    yield win
    win.close()


# ------------------------------------------------------------ rigid bodies
def _spy_create(monkeypatch, core, error: str | None = None) -> list:
    calls = []

    def create_rigid_body(name, markers):
        calls.append((name, list(markers)))
        if error is not None:
            raise InputError(error, "rigid body")

    monkeypatch.setattr(core, "create_rigid_body", create_rigid_body)
    return calls


def test_dialog_lists_placed_names_and_creates_the_checked_ones(qtbot, fake_core, monkeypatch):
    calls = _spy_create(monkeypatch, fake_core)
    _publish(fake_core)
    dialog = RigidBodyDialog(core=fake_core)
    qtbot.addWidget(dialog)
    assert dialog.names() == ["Hips", "Chest", "Neck", "Head"]  # LeftHand is not placed
    assert dialog.checked_names() == []
    dialog.name_edit.setText("  torso ")
    for row in (0, 2, 3):  # as a user ticks them
        dialog.markers.item(row).setCheckState(Qt.CheckState.Checked)
    dialog.show()
    qtbot.mouseClick(
        dialog.buttons.button(QDialogButtonBox.StandardButton.Ok), Qt.MouseButton.LeftButton
    )
    assert calls == [("torso", ["Hips", "Neck", "Head"])]
    assert not dialog.isVisible() and dialog.last_error == ""


def test_dialog_shows_the_cores_refusal_and_stays_open(qtbot, fake_core, monkeypatch):
    text = "rigid body 'torso' needs 3 or more placed markers, got 2 (Hips, Neck)"
    calls = _spy_create(monkeypatch, fake_core, error=text)
    _publish(fake_core)
    dialog = RigidBodyDialog(core=fake_core)
    qtbot.addWidget(dialog)
    dialog.show()
    dialog.name_edit.setText("torso")
    dialog.set_checked(["Hips", "Neck"])
    assert not dialog.create()
    assert calls == [("torso", ["Hips", "Neck"])]
    box = dialog.error_box
    assert box is not None and box.isVisible()
    assert box.text() == dialog.last_error == f"rigid body: {text}"
    assert dialog.isVisible()
    box.close()


def test_the_stand_ins_own_refusal_reaches_the_box(qtbot, fake_core):
    _publish(fake_core)
    dialog = RigidBodyDialog(core=fake_core)
    qtbot.addWidget(dialog)
    dialog.name_edit.setText("torso")
    dialog.set_checked(["Hips", "Chest", "Neck"])
    assert not dialog.create()
    assert "makes no rigid bodies" in dialog.error_box.text()
    dialog.error_box.close()


def test_labelling_menu_opens_one_dialog_listing_the_latest_frame_set(
    qtbot, window, fake_core, monkeypatch
):
    calls = _spy_create(monkeypatch, fake_core)
    titles = [a.text() for a in window.menuBar().actions()]
    assert titles[:4] == ["&File", "&Edit", "&Labelling", "&Capture"]
    assert window.create_rigid_body_action in window.labelling_menu.actions()
    _publish(fake_core)
    window.create_rigid_body_action.trigger()
    dialog = window.findChild(RigidBodyDialog)
    assert dialog is not None and dialog.isVisible()
    assert dialog.names() == ["Hips", "Chest", "Neck", "Head"]
    dialog.set_checked(["Chest", "Neck", "Head"])
    dialog.name_edit.setText("upper")
    assert dialog.create()
    assert calls == [("upper", ["Chest", "Neck", "Head"])]
    assert "rigid body upper" in window.statusBar().currentMessage()
    window.create_rigid_body_action.trigger()  # the same dialog again
    assert window.findChildren(RigidBodyDialog) == [dialog] and dialog.isVisible()
    dialog.close()


def test_3d_views_context_menu_has_create_rigid_body(qtbot, fake_core, settings, gl_available):
    win = MainWindow(core=fake_core, settings=settings)
    qtbot.addWidget(win)
    texts = [a.text() for a in win.gl_view.actions()]
    assert texts[0] == "Reset view" and texts[-1] == "Create &rigid body…"
    assert win.gl_view.actions()[-1] is win.create_rigid_body_action
    win.close()


# ------------------------------------------------------------- marker sets
def _choose_file(monkeypatch, path: Path, seen: list) -> None:
    """Answer the next file dialogs with ``path``, recording what they asked."""

    def ask(parent, title, start, filters):
        seen.append((title, filters))
        return str(path), filters

    monkeypatch.setattr(QFileDialog, "getOpenFileName", ask)
    monkeypatch.setattr(QFileDialog, "getSaveFileName", ask)


def _marker_set_file(path: Path) -> Path:
    positions = [[0, 0, 0], [120, 0, 0], [0, 80, 0], [30, 40, 60]]
    names = ("d1_a", "d1_b", "d1_c", "d1_d")
    ms = marker_set_from_positions(names, np.array(positions), [Segment("drone1", names, True)])
    write_marker_set(ms, path)
    return path


def test_file_menu_has_the_marker_set_actions_beside_the_labels(window):
    file_menu = window.menuBar().actions()[0].menu()
    actions = file_menu.actions()
    k = actions.index(window.save_labels_action)
    assert actions[k + 1 : k + 3] == [window.load_marker_set_action, window.save_marker_set_action]


def test_load_and_save_marker_set_call_the_core_with_the_chosen_path(
    window, fake_core, tmp_path, monkeypatch
):
    source = _marker_set_file(tmp_path / "drones.json")
    seen: list = []
    _choose_file(monkeypatch, source, seen)
    loaded = []
    original = fake_core.load_marker_set
    monkeypatch.setattr(fake_core, "load_marker_set", lambda p: (loaded.append(p), original(p)))
    window.load_marker_set_action.trigger()
    assert loaded == [str(source)]
    assert fake_core.marker_set.names == ("d1_a", "d1_b", "d1_c", "d1_d")
    assert "d1_a" in fake_core.names
    out = tmp_path / "out.json"
    _choose_file(monkeypatch, out, seen)
    saved = []
    original_save = fake_core.save_marker_set
    monkeypatch.setattr(fake_core, "save_marker_set", lambda p: (saved.append(p), original_save(p)))
    window.save_marker_set_action.trigger()
    assert saved == [str(out)]
    assert [s.name for s in read_marker_set(out).rigid_bodies] == ["drone1"]
    assert [title for title, _ in seen] == ["Load marker set", "Save marker set"]
    assert all("*.json" in filters for _, filters in seen)


def test_marker_set_errors_are_reported_like_the_other_loads(
    window, fake_core, tmp_path, monkeypatch
):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    _choose_file(monkeypatch, bad, [])
    window.load_marker_set_action.trigger()
    assert "bad.json" in window.last_error
    assert fake_core.marker_set is None
    _choose_file(monkeypatch, tmp_path / "none.json", [])
    window.save_marker_set_action.trigger()  # nothing to save: the core says so
    assert "learns no marker sets" in window.last_error
    assert window.last_error in window.statusBar().currentMessage()
    assert not (tmp_path / "none.json").exists()


def test_a_cancelled_file_dialog_calls_nothing(window, fake_core, monkeypatch):
    monkeypatch.setattr(QFileDialog, "getOpenFileName", lambda *a: ("", ""))
    monkeypatch.setattr(fake_core, "load_marker_set", lambda p: pytest.fail("called"))
    window.load_marker_set_action.trigger()


# ------------------------------------------------------- label confidence
def test_confidence_rows_lowest_first_then_not_placed(fake_core):
    _publish(fake_core)
    rows = confidence_rows(fake_core.latest_frame_set())
    placed = [("Chest", 0.35), ("Head", 0.35), ("Neck", 0.6), ("Hips", 0.9)]
    assert rows == [*placed, ("LeftHand", None)]  # ties by name


def test_diagnostics_list_names_by_confidence_and_follow_new_frame_sets(qtbot, fake_core):
    _publish(fake_core)
    view = DiagnosticsView(core=fake_core)
    qtbot.addWidget(view)
    view.refresh()
    assert view.confidence_listed() == [
        ("Chest", "0.35"),
        ("Head", "0.35"),
        ("Neck", "0.60"),
        ("Hips", "0.90"),
        ("LeftHand", "not placed"),
    ]
    assert view.confidence_table.item(0, 1).data(CONFIDENCE_ROLE) == pytest.approx(0.35)
    assert view.confidence_table.item(4, 1).data(CONFIDENCE_ROLE) is None
    _publish(fake_core, confidence=(0.2, 0.95, 0.6, 0.5, 0.0))  # the next frame set
    view.refresh()
    assert [n for n, _ in view.confidence_listed()] == ["Hips", "Head", "Neck", "Chest", "LeftHand"]
    assert view.confidence_listed()[0] == ("Hips", "0.20")


def test_diagnostics_confidence_in_the_window_at_its_rate(qtbot, window, fake_core):
    window.show()
    qtbot.waitExposed(window)
    _publish(fake_core)
    window._last_refresh["diagnostics"] = -1e9  # due now
    window.poll()
    assert window.diagnostics.confidence_listed()[0] == ("Chest", "0.35")


# -------------------------------------------------------------- the chooser
def test_other_name_survives_its_dialogs_event_loop(qtbot, fake_core, monkeypatch):
    """A real click hides the menu before *Other name…* fires, and the dialog's own
    event loop then runs the menu's deferred close: that must not cancel."""
    view = CameraView("cam0", core=fake_core)
    qtbot.addWidget(view)
    view.resize(640, 480)
    view.show()
    qtbot.waitExposed(view)
    view.refresh()
    snap = view.snapshot
    i = int(snap.tracked.unlabelled[0])
    x, y = (float(v) for v in snap.pois.xy[i])
    menu = view.open_chooser(i, x, y, view.mapToGlobal(view.widget_pixel(x, y)))

    def get_text(*args, **kwargs):
        qtbot.wait(20)  # the modal dialog's event loop
        return "Sternum", True

    monkeypatch.setattr(QInputDialog, "getText", get_text)
    cancelled = []
    view.labelCancelled.connect(lambda *a: cancelled.append(a))
    with qtbot.waitSignal(view.labelChosen) as blocker:
        menu.hide()  # as QMenu does before it triggers the action
        menu.findChild(type(menu.actions()[0]), "otherName").trigger()
    assert blocker.args[0] == "Sternum" and cancelled == []
    tracked = fake_core.latest_camera("cam0").tracked
    assert tracked.poi_index[tracked.names.index("Sternum")] == i
    qtbot.waitUntil(lambda: view.chooser is None)


# ------------------------------------------------------------ the real core
def test_on_the_real_core_save_learned_then_a_rigid_body_made_in_the_dialog(
    qtbot, settings, tmp_path, monkeypatch
):
    """The engine (threads, lockstep synthetic walker named by its true clicks, no
    marker set): Save marker set… writes one learned from the frame sets; a body
    made in the dialog goes into the set in use, and saving again writes it."""
    from openmocap_studio.runtime.core import MocapCore

    MocapCore.reset_instance()
    core = MocapCore.instance()
    core.use_synthetic_rig(4, "walking", 100.0, realtime=False, labelled=True, clicks=True)
    assert core.marker_set is None
    core.start(playing=False)
    win = MainWindow(core=core, settings=settings, gl_view=False)
    win.error_dialogs = False
    qtbot.addWidget(win)
    try:
        _choose_file(monkeypatch, tmp_path / "early.json", [])
        win.save_marker_set_action.trigger()  # one frame set: nothing to learn yet
        assert "no labelled frame sets" in win.last_error
        assert not (tmp_path / "early.json").exists()
        for _ in range(12):
            target = core.position + 1
            core.step(1)
            qtbot.waitUntil(
                lambda t=target: core.position == t and core.latest_frame_set().index == t,
                timeout=20000,
            )
        _choose_file(monkeypatch, tmp_path / "learned.json", [])
        win.save_marker_set_action.trigger()
        learned = read_marker_set(tmp_path / "learned.json")
        assert set(learned.names) >= {"Head", "LeftHand", "RightFoot"}
        assert core.marker_set is None  # saved, not loaded
        dialog = win.open_rigid_body_dialog()
        assert {"Head", "LeftHand", "RightFoot"} <= set(dialog.names())
        dialog.name_edit.setText("triangle")
        dialog.set_checked(["Head", "LeftHand"])
        assert not dialog.create()  # the engine's own refusal
        assert "needs 3 or more placed markers" in dialog.error_box.text()
        dialog.error_box.close()
        dialog.set_checked(["Head", "LeftHand", "RightFoot"])
        assert dialog.create(), dialog.last_error
        assert [b.name for b in core.marker_set.rigid_bodies] == ["triangle"]
        _choose_file(monkeypatch, tmp_path / "with_body.json", [])
        win.save_marker_set_action.trigger()
        body = read_marker_set(tmp_path / "with_body.json").rigid_bodies
        assert [(b.name, b.markers) for b in body] == [
            ("triangle", ("Head", "LeftHand", "RightFoot"))
        ]
    finally:
        win.close()  # stops the core
        MocapCore.reset_instance()

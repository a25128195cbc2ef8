"""Calibration dialog on the fake core: collect (take folder and live), calibrate in a
worker, cancel, apply, save."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from openmocap_studio.cameras.rig import SyntheticRig
from openmocap_studio.cameras.scenes import LFrameScene, WandScene
from openmocap_studio.cameras.synth_take import render_take
from openmocap_studio.gui.calibration_dialog import CalibrationDialog
from openmocap_studio.io.calibration_file import read_calibration
from openmocap_studio.io.take import read_take
from openmocap_studio.pipeline.calibration.params import (
    ChessboardParams,
    DEParams,
    WandFloorParams,
    WandParams,
)
from openmocap_studio.pipeline.calibration.take_samples import detect_take, wand_samples

pytestmark = pytest.mark.gui

SPACING = np.array([0.0, 150.0, 500.0])


@pytest.fixture(scope="module")
def wand_takes(tmp_path_factory: pytest.TempPathFactory):
    """A fast wand wave (300 frames) and an L-frame take through the fake core's rig
    (4 cameras framed around the default WandScene)."""
    root = tmp_path_factory.mktemp("wand")
    rig = SyntheticRig.around(WandScene(seed=0), 4)
    render_take(WandScene(seed=1, speed=6.0), rig, root / "wand", frames=300, noise_sigma=2.0)
    render_take(LFrameScene(), rig, root / "floor", frames=3, noise_sigma=2.0)
    return rig, root / "wand", root / "floor"


@pytest.fixture
def wand_core(fake_core):
    fake_core.use_synthetic_rig(4, "wand", 100.0, realtime=False)
    fake_core.start()
    return fake_core


@pytest.fixture
def dialog(qtbot, wand_core):
    dlg = CalibrationDialog(core=wand_core)
    qtbot.addWidget(dlg)
    dlg.show()
    yield dlg
    dlg.close()


def _collect(qtbot, dlg, path, **kw) -> None:
    with qtbot.waitSignal(dlg.jobFinished, timeout=60000) as blocker:
        dlg.collect_from_take(path, **kw)
    assert blocker.args == ["done"], dlg.results_text.toPlainText()


def test_defaults_are_the_originals(dialog) -> None:
    """The tabs' fields are built from the calibrators' Params: their defaults, which
    are the original's."""
    de = dialog.de_fields.editors
    assert dialog.method == "wand"
    assert de["individuals"].value() == 30
    assert de["generations"].value() == 1000
    assert de["differential_variation"].value() == pytest.approx(0.84)
    assert de["recombination"].value() == pytest.approx(0.9)
    assert de["max_rotation_deg"].value() == pytest.approx(90.0)
    assert (de["focal_min_px"].value(), de["focal_max_px"].value()) == (500.0, 1500.0)
    assert dialog.de_fields.params() == DEParams()
    assert dialog.wand_fields.params() == WandParams()
    assert dialog.floor_fields.params() == WandFloorParams()
    assert dialog.board_fields.params() == ChessboardParams()
    assert dialog.floor_fields.editors["wand_mm"].text() == "0,150,500"
    assert dialog.board_fields.editors["inner"].text() == "7x7"
    assert "camera_id" not in dialog.board_fields.editors  # the chosen camera's
    assert [dialog.tabs.tabText(i) for i in range(3)] == [
        "Differential evolution",
        "Chessboard",
        "Wand",
    ]


def test_a_bad_field_is_named_and_nothing_runs(dialog) -> None:
    dialog.floor_fields.editors["wand_mm"].setText("0,abc")
    dialog.start_calibration()
    assert not dialog.is_busy()
    assert "Wand markers (mm): must be numbers" in dialog.results_text.toPlainText()
    dialog.set_method("differential-evolution")
    de = dialog.de_fields.editors
    de["focal_min_px"].setValue(900.0)
    de["focal_max_px"].setValue(800.0)
    dialog.start_calibration()
    assert not dialog.is_busy()
    assert "Min focal length: focal bounds" in dialog.results_text.toPlainText()


def test_take_samples_calibrate_apply_save(qtbot, dialog, wand_core, wand_takes, tmp_path):
    rig, wand_dir, floor_dir = wand_takes
    _collect(qtbot, dialog, wand_dir)
    # The same counts as the pure pipeline's on the same take.
    take = read_take(wand_dir)
    seen = np.all(np.isfinite(wand_samples(take, detect_take(take), SPACING).points), axis=(2, 3))
    count, per_camera = dialog.wand_counts()
    assert count == int(np.sum(seen.sum(axis=0) >= 2)) and count > 250
    assert per_camera == [int(v) for v in seen.sum(axis=1)]
    assert str(count) in dialog.count_label.text()
    assert len(dialog.store.frames) == 300
    assert all(not pic.pixmap().isNull() for pic in dialog.coverage_labels)
    _collect(qtbot, dialog, floor_dir, lframe=True)
    assert "seen by 4 of 4" in dialog.lframe_label.text()

    with qtbot.waitSignal(dialog.jobFinished, timeout=120000) as blocker:
        dialog.calibrate_button.click()
        assert dialog.is_busy() and dialog.cancel_button.isEnabled()
    assert blocker.args == ["done"], dialog.results_text.toPlainText()
    q = dialog.result.quality
    assert q.rms_px <= 0.3
    assert q.wand_length_error_std_mm <= 0.5
    assert dialog.progress.value() == 1000
    assert len(dialog.costs) >= 3  # the live cost plot got the LM iterations
    assert "reprojection RMS" in dialog.results_text.toPlainText()
    assert "L-frame misfit" in dialog.results_text.toPlainText()
    for est, true in zip(dialog.calibration.cameras, rig.models, strict=True):
        assert np.linalg.norm(est.center - true.center) <= 5.0  # floor-aligned: true frame
        assert est.K[0, 0] == pytest.approx(true.K[0, 0], rel=0.005)

    with qtbot.waitSignal(dialog.calibrationApplied) as applied:
        assert dialog.apply()
    assert wand_core.calibration is applied.args[0] is dialog.calibration
    out = tmp_path / "cal.json"
    assert dialog.save(out)
    saved = read_calibration(out)
    assert saved.units == "mm" and saved.rms_reprojection_px == pytest.approx(q.rms_px)


def test_cancel_a_run(qtbot, dialog, wand_takes) -> None:
    _collect(qtbot, dialog, wand_takes[1])
    first = []

    def cancel_on_first(fraction: float, cost: float) -> None:
        if not first:
            first.append(fraction)
            dialog.cancel()

    with qtbot.waitSignal(dialog.jobFinished, timeout=60000) as blocker:
        dialog.start_calibration()
        dialog._job.progressed.connect(cancel_on_first)
    assert blocker.args == ["cancelled"]
    assert first and dialog.result is None and dialog.calibration is None
    assert dialog.status == "cancelled" and not dialog.is_busy()
    assert dialog.calibrate_button.isEnabled() and not dialog.cancel_button.isEnabled()
    assert "cancelled" in dialog.results_text.toPlainText()
    assert not dialog.apply()  # nothing to apply


def test_live_collecting(qtbot, dialog, wand_core) -> None:
    dialog.begin_collecting()
    assert dialog.timer.isActive() and dialog.collect_button.text() == "Stop collecting"
    for _ in range(12):
        wand_core.step()
        dialog.poll()
    dialog.poll()  # nothing new: nothing added twice
    dialog.collect_button.click()  # Stop
    assert not dialog.timer.isActive()
    assert len(dialog.store.frames) == 12
    views = [wand_core.latest_camera(cid).pois.xy for cid in wand_core.camera_ids]
    last = dialog.store.frames[max(dialog.store.frames)]
    assert all(np.array_equal(last[c], v) for c, v in enumerate(views))
    count, per_camera = dialog.wand_counts()
    assert 0 < count <= 12 and max(per_camera) <= 12
    assert f"{count} frames with the wand" in dialog.count_label.text()
    dialog.grab_lframe_live()  # the wand has 3 markers, like the L-frame
    assert "live view" in dialog.lframe_label.text()


def test_de_from_single_marker_frames(qtbot, dialog, wand_core) -> None:
    """DE tab: frames where each camera sees one blob are correspondences; too few
    give the calibrator's message, not a result."""
    dialog.set_method("differential-evolution")
    for f in range(5):
        for c in range(4):
            dialog.store.add(("x", f), c, np.array([[100.0 + 10 * f + c, 200.0]]))
    dialog.refresh()
    assert dialog.sample_count() == 5
    assert "5 correspondences" in dialog.count_label.text()
    with qtbot.waitSignal(dialog.jobFinished, timeout=30000) as blocker:
        dialog.start_calibration()
    assert blocker.args == ["failed"]
    assert dialog.result is None
    assert "correspondences" in dialog.results_text.toPlainText()


def test_board_images(qtbot, dialog, shared_data: Path) -> None:
    dialog.set_method("chessboard")
    images = sorted((shared_data / "openmocap" / "vx7000").glob("*.jpg"))
    assert dialog.add_board_images(images) == len(images)
    assert dialog.sample_count() == len(images)
    with qtbot.waitSignal(dialog.jobFinished, timeout=60000) as blocker:
        dialog.start_calibration()
    assert blocker.args == ["done"], dialog.results_text.toPlainText()
    assert dialog.result.quality.rms_px < 0.5

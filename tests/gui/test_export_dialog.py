"""Export dialog: a recorded TRC to C3D and to a skeleton-solved BVH in the worker."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from openmocap_studio.gui.export_dialog import ExportDialog
from openmocap_studio.io.bvh import BvhFile, BvhJoint, read_bvh, write_bvh
from openmocap_studio.io.c3d import read_c3d
from openmocap_studio.io.trc import read_trc, write_trc
from openmocap_studio.model.trajectory import MarkerTrajectories

pytestmark = pytest.mark.gui


def _arm(tmp_path: Path) -> tuple[Path, Path, np.ndarray]:
    """A 3-joint arm swinging (shoulder fixed, elbow and wrist moving), as a TRC and its BVH."""
    skeleton = BvhFile(
        [
            BvhJoint(
                "Shoulder",
                -1,
                np.zeros(3),
                ["Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation"],
            ),
            BvhJoint("Elbow", 0, np.array([300.0, 0, 0]), ["Zrotation", "Xrotation", "Yrotation"]),
            BvhJoint(
                "Wrist",
                1,
                np.array([250.0, 0, 0]),
                ["Zrotation", "Xrotation", "Yrotation"],
                np.array([80.0, 0, 0]),
            ),
        ]
    )
    t = np.linspace(0, 2, 120)
    motion = np.zeros((len(t), 12))
    motion[:, 0:3] = [100.0, 200.0, 1400.0]
    motion[:, 3] = 40 * np.sin(2 * t)  # shoulder Z
    motion[:, 4] = 20 * np.cos(3 * t)  # shoulder X
    motion[:, 6] = 60 + 30 * np.sin(4 * t)  # elbow Z
    truth = BvhFile(skeleton.joints, motion, 0.01).forward_kinematics()[0]
    write_trc(MarkerTrajectories(skeleton.names, truth, 60.0), tmp_path / "arm.trc")
    write_bvh(skeleton, tmp_path / "arm_skeleton.bvh")
    return tmp_path / "arm.trc", tmp_path / "arm_skeleton.bvh", truth


def test_export_to_c3d_and_bvh(qtbot, fake_core, tmp_path: Path) -> None:
    trc, skel, truth = _arm(tmp_path)
    dialog = ExportDialog(core=fake_core)
    qtbot.addWidget(dialog)
    dialog.set_source(trc)
    dialog.set_format("c3d")
    assert dialog.output_edit.text().endswith("arm_export.c3d")
    finished: list[str] = []
    dialog.exportFinished.connect(finished.append)
    assert dialog.start_export()
    qtbot.waitUntil(lambda: not dialog.is_running() and bool(finished), timeout=10000)
    assert "120 frames" in finished[0]
    np.testing.assert_allclose(
        read_c3d(tmp_path / "arm_export.c3d").xyz, read_trc(trc).xyz, atol=1e-3
    )

    dialog.set_format("bvh")
    dialog.set_skeleton(skel)
    assert dialog.start_export()
    qtbot.waitUntil(lambda: not dialog.is_running() and len(finished) == 2, timeout=10000)
    assert "FK RMS" in finished[1] and dialog.progress.value() == 1000
    assert dialog.result is not None and dialog.result.solve.rms_mm < 0.01
    pos = read_bvh(tmp_path / "arm_export.bvh").forward_kinematics()[0]
    assert np.sqrt(np.mean(np.sum((pos - truth) ** 2, axis=2))) < 0.01


def test_studio_bones_and_bad_inputs(qtbot, fake_core, tmp_path: Path) -> None:
    trc, skel, _ = _arm(tmp_path)
    dialog = ExportDialog(core=fake_core)
    qtbot.addWidget(dialog)
    assert not dialog.start_export()  # no file yet
    assert not dialog.use_current_recording()  # the fake core is not recording
    dialog.set_source(trc)
    dialog.set_format("bvh")
    fake_core.load_skeleton(skel)  # the studio's names and bones
    finished: list[str] = []
    dialog.exportFinished.connect(finished.append)
    assert dialog.start_export()
    qtbot.waitUntil(lambda: not dialog.is_running() and bool(finished), timeout=10000)
    assert read_bvh(tmp_path / "arm_export.bvh").names == ["Shoulder", "Elbow", "Wrist"]
    failed: list[str] = []
    dialog.exportFailed.connect(failed.append)
    dialog.set_source(tmp_path / "missing.trc")
    assert dialog.start_export()
    qtbot.waitUntil(lambda: not dialog.is_running() and bool(failed), timeout=10000)
    assert "missing.trc" in failed[0] and "failed" in dialog.status_label.text()

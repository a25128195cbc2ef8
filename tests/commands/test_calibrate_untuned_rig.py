"""``calibrate wand`` on a rig nobody tuned: markers 3-5 px across, a lamp reflection
and hot pixels in every camera, no detector option (issue 10, "Must show")."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from openmocap_studio.cameras.rig import SyntheticRig
from openmocap_studio.cameras.scenes import LFrameScene, WandScene
from openmocap_studio.cameras.synth_take import render_take
from openmocap_studio.cli import main
from openmocap_studio.io.calibration_file import read_calibration


def small_marker_rig(n_cameras: int, diameter_px: float) -> tuple[SyntheticRig, WandScene]:
    """A rig round the wand's volume whose markers are about ``diameter_px`` across."""
    wand = WandScene(seed=1, speed=6.0, volume_mm=np.array([3000.0, 3000.0, 1800.0]))
    rig = SyntheticRig.around(wand, n_cameras, marker_radius_mm=wand.marker_radius_mm)
    lo, hi = rig.disk_radius_range(wand, range(0, 600, 20))
    radius = wand.marker_radius_mm * (diameter_px / 2.0) / (0.5 * (lo + hi))
    return SyntheticRig.around(wand, n_cameras, marker_radius_mm=radius), wand


@pytest.mark.slow
def test_wand_calibration_with_small_markers_and_no_detector_options(
    tmp_path: Path, capsys
) -> None:
    rig, wand = small_marker_rig(4, 4.0)
    lo, hi = rig.disk_radius_range(wand, range(0, 600, 20))
    assert lo >= 1.2 and hi <= 3.0, (lo, hi)  # 2.4-6 px across, most 3-5
    artefacts = {"reflections": 1, "hot_pixels": 20}
    render_take(wand, rig, tmp_path / "wand", frames=600, noise_sigma=2.0, **artefacts)
    render_take(LFrameScene(), rig, tmp_path / "floor", frames=5, noise_sigma=2.0, **artefacts)
    out = tmp_path / "cal.json"
    code = main(
        ["calibrate", "wand", str(tmp_path / "wand"), "--floor", str(tmp_path / "floor"),
         "-o", str(out)]
    )  # fmt: skip
    err = capsys.readouterr().err
    assert code == 0, err
    assert "detector cam0: threshold" in err  # what was chosen is said
    cal = read_calibration(out)
    for true in rig.calibration.cameras:
        est = cal.camera(true.id)
        assert np.linalg.norm(est.center - true.center) <= 5.0, true.id
        assert est.K[0, 0] == pytest.approx(true.K[0, 0], rel=0.005), true.id

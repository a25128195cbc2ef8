"""``openmocap-studio calibrate``: end to end on rendered takes, real photos, bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from openmocap_studio.cameras.rig import SyntheticRig
from openmocap_studio.cameras.scenes import LFrameScene, WandScene
from openmocap_studio.cameras.synth_take import render_take
from openmocap_studio.cli import main
from openmocap_studio.io.calibration_file import read_calibration


def test_wand_take_with_floor(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # A fast wave (speed 3) so 600 frames cover the views; noise σ 2 grey levels.
    scene = WandScene(seed=1, speed=3.0)
    rig = SyntheticRig.around(scene, 4)
    render_take(scene, rig, tmp_path / "wand", frames=600, noise_sigma=2.0)
    render_take(LFrameScene(), rig, tmp_path / "floor", frames=5, noise_sigma=2.0)
    out = tmp_path / "cal.json"
    rc = main(
        [
            "calibrate",
            "wand",
            str(tmp_path / "wand"),
            "--floor",
            str(tmp_path / "floor"),
            "-o",
            str(out),
        ]
    )
    assert rc == 0
    stdout = capsys.readouterr().out
    assert "reprojection RMS" in stdout and "wand length error" in stdout
    cal = read_calibration(out)
    assert cal.units == "mm"
    for est, true in zip(cal.cameras, rig.models, strict=True):
        assert np.linalg.norm(est.center - true.center) <= 5.0
        assert est.K[0, 0] == pytest.approx(true.K[0, 0], rel=0.005)
    assert cal.rms_reprojection_px <= 0.3


def test_chessboard_photos(
    shared_data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    images = sorted(str(p) for p in (shared_data / "openmocap" / "vx7000").glob("*.jpg"))
    out = tmp_path / "intrinsics.json"
    rc = main(
        ["calibrate", "chessboard", *images, "--inner", "7x7", "--square-mm", "22", "-o", str(out)]
    )
    assert rc == 0
    doc = json.loads(out.read_text())
    assert doc["format"] == "openmocap-calibration" and doc["rms_reprojection_px"] < 0.5
    assert "board not found" not in capsys.readouterr().out


def test_wand_take_without_wand(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    scene = LFrameScene()  # three markers, but not a wand: never collinear
    rig = SyntheticRig.around(scene, 2)
    render_take(scene, rig, tmp_path / "take", frames=3)
    rc = main(["calibrate", "wand", str(tmp_path / "take"), "-o", str(tmp_path / "cal.json")])
    assert rc == 2
    err = capsys.readouterr().err
    assert "not found in any frame" in err
    assert not (tmp_path / "cal.json").exists()


def test_bad_options(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["calibrate", "chessboard", str(tmp_path / "none.png"), "-o", "x.json"]) == 2
    assert "no such image" in capsys.readouterr().err
    assert main(["calibrate", "wand", str(tmp_path), "--wand", "0,abc", "-o", "x.json"]) == 2
    assert "--wand" in capsys.readouterr().err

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


@pytest.fixture
def lframe_take(tmp_path: Path) -> Path:
    """A take with no wand in it (detection runs over every frame, then calibration
    fails with its own message: the cheapest run through ``calibrate wand``)."""
    scene = LFrameScene()
    rig = SyntheticRig.around(scene, 2)
    render_take(scene, rig, tmp_path / "take", frames=4)
    return tmp_path / "take"


def _calibrate_wand(take: Path, *extra: str) -> int:
    return main(["calibrate", "wand", str(take), "-o", str(take.parent / "cal.json"), *extra])


def test_wand_damaged_frame_is_a_dropped_frame(
    lframe_take: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    frame = lframe_take / "cam1" / "000002.png"
    frame.write_bytes(frame.read_bytes()[: frame.stat().st_size // 2])
    assert _calibrate_wand(lframe_take) == 2
    err = capsys.readouterr().err
    naming = [line for line in err.splitlines() if "000002.png" in line]
    assert len(naming) == 1 and naming[0].startswith(f"warning: {frame}: cannot be decoded (")
    assert naming[0].endswith("), treated as a dropped frame")
    assert "1 damaged frame treated as dropped (cam1 1)" in err
    assert "not found in any frame" in err  # detection went on to the end
    # --strict: the damaged file is the error.
    assert _calibrate_wand(lframe_take, "--strict") == 2
    err = capsys.readouterr().err
    assert f"{frame}: cannot be decoded (truncated" in err
    assert "treated as a dropped frame" not in err and "not found in any frame" not in err
    assert not (lframe_take.parent / "cal.json").exists()


def test_wand_wrong_size_frame_is_bad_input(
    lframe_take: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from openmocap_studio.io.image_file import write_gray_image

    write_gray_image(lframe_take / "cam0" / "000001.png", np.zeros((30, 40), np.uint8))
    assert _calibrate_wand(lframe_take) == 2
    err = capsys.readouterr().err
    assert "000001.png: image is 40x30 px" in err and "cannot be decoded" not in err


def test_bad_options(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["calibrate", "chessboard", str(tmp_path / "none.png"), "-o", "x.json"]) == 2
    assert "no such image" in capsys.readouterr().err
    assert main(["calibrate", "wand", str(tmp_path), "--wand", "0,abc", "-o", "x.json"]) == 2
    assert "--wand" in capsys.readouterr().err

"""``openmocap-studio process``: the command line contract (spec §6) and bad input."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from openmocap_studio.cameras.rig import SyntheticRig
from openmocap_studio.cameras.scenes import PendulumScene
from openmocap_studio.cameras.synth_take import SynthTakeResult, render_take
from openmocap_studio.cli import main
from openmocap_studio.io.trc import read_trc


@pytest.fixture(scope="module")
def small_take(tmp_path_factory: pytest.TempPathFactory) -> SynthTakeResult:
    scene = PendulumScene(3)
    rig = SyntheticRig.around(scene, 3, seed=1)
    return render_take(scene, rig, tmp_path_factory.mktemp("pend") / "take", frames=12)


@pytest.fixture
def take(small_take: SynthTakeResult, tmp_path: Path) -> Path:
    """A private copy each test may break."""
    dst = tmp_path / "take"
    shutil.copytree(small_take.take_dir, dst)
    return dst


def run(take: Path, out: Path, *extra: str, cal: Path | None = None, labels: Path | None = None):
    return main(
        [
            "process",
            str(take),
            "--calibration",
            str(cal or take / "calibration.json"),
            "--labels",
            str(labels or take / "labels.json"),
            "-o",
            str(out),
            "-q",
            *extra,
        ]
    )


def test_trc_and_csv(take: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert run(take, tmp_path / "out.trc") == 0
    assert capsys.readouterr().out.strip() == str(tmp_path / "out.trc")  # results only
    trc = read_trc(tmp_path / "out.trc")
    truth = read_trc(take / "ground_truth.trc")
    assert trc.n_frames == 12 and trc.names == truth.names
    assert np.nanmax(np.abs(trc.xyz - truth.xyz)) < 1.0  # mm
    assert run(take, tmp_path / "out.csv") == 0
    header = (tmp_path / "out.csv").read_text().splitlines()[0]
    assert header.startswith("frame,time_s,")


def test_stage_flags(take: Path, tmp_path: Path) -> None:
    out = tmp_path / "k.trc"
    assert run(take, out, "--tracker", "kalman", "--threshold", "200", "--min-area", "10") == 0
    assert read_trc(out).n_frames == 12


def bad(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err
    assert len(err.splitlines()) == 1, err
    return err


def test_missing_and_garbled_take_json(take: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "o.trc"
    (take / "take.json").write_text("{not json")
    assert run(take, out, cal=take / "calibration.json") == 2
    assert "take.json" in bad(capsys) and not out.exists()
    (take / "take.json").unlink()
    assert run(take, out) == 2
    assert "take.json" in bad(capsys) and not out.exists()


def test_wrong_version(take: Path, tmp_path: Path, capsys) -> None:
    doc = json.loads((take / "take.json").read_text())
    doc["version"] = 2
    (take / "take.json").write_text(json.dumps(doc))
    assert run(take, tmp_path / "o.trc") == 2
    assert "version 2" in bad(capsys)


@pytest.mark.parametrize(
    "image", [np.zeros((50, 60), np.uint8), np.zeros((480, 640), np.uint16)], ids=["size", "16bit"]
)
def test_bad_frame(take: Path, tmp_path: Path, capsys, image: np.ndarray) -> None:
    doc = json.loads((take / "take.json").read_text())
    w, h = doc["cameras"][1]["width"], doc["cameras"][1]["height"]
    frame = take / "cam1" / "000004.png"
    cv2.imwrite(str(frame), np.zeros((h, w), np.uint16) if image.dtype == np.uint16 else image)
    out = tmp_path / "o.trc"
    assert run(take, out) == 2
    err = bad(capsys)
    assert "000004.png" in err and "cannot be decoded" not in err  # not a dropped frame
    assert not out.exists()  # nothing that looks complete...
    kept = tmp_path / "o.incomplete.trc"
    assert read_trc(kept).n_frames == 4  # ...but no captured frame is lost


def _damage(frame: Path, how: str) -> None:
    """Cut a frame file to half its bytes, or fill it with garbage of the same length."""
    data = frame.read_bytes()
    if how == "truncated":
        frame.write_bytes(data[: len(data) // 2])
    else:
        frame.write_bytes(np.random.default_rng(5).integers(0, 256, len(data), np.uint8).tobytes())


@pytest.mark.parametrize("how", ["truncated", "garbage"])
def test_damaged_frame_is_a_dropped_frame(take: Path, tmp_path: Path, capsys, how: str) -> None:
    frame = take / "cam1" / "000005.png"
    _damage(frame, how)
    out = tmp_path / "o.trc"
    assert run(take, out) == 0
    captured = capsys.readouterr()
    assert captured.out.strip() == str(out)
    err = captured.err.splitlines()
    naming = [line for line in err if "000005.png" in line]
    assert naming == [f"warning: {frame}: cannot be decoded ({naming[0].split('(', 1)[1]}"]
    assert naming[0].endswith("), treated as a dropped frame")
    assert "warning: 1 damaged frame treated as dropped (cam1 1)" in err
    assert "Traceback" not in captured.err
    # Every frame is there; frame 5 reconstructed from the two other cameras: the
    # same output as when cam1 simply dropped that frame (no file).
    trc = read_trc(out)
    truth = read_trc(take / "ground_truth.trc")
    assert trc.n_frames == 12
    assert np.all(np.isfinite(trc.xyz[5])) and np.nanmax(np.abs(trc.xyz[5] - truth.xyz[5])) < 1.0
    frame.unlink()
    assert run(take, tmp_path / "missing.trc") == 0
    body = (tmp_path / "missing.trc").read_text().splitlines()[1:]  # line 1 names the file
    assert body == out.read_text().splitlines()[1:]
    assert "damaged" not in capsys.readouterr().err


def test_damaged_frame_with_strict_is_an_error(take: Path, tmp_path: Path, capsys) -> None:
    frame = take / "cam1" / "000005.png"
    _damage(frame, "truncated")
    out = tmp_path / "o.trc"
    assert run(take, out, "--strict") == 2
    err = bad(capsys)
    assert f"{frame}: cannot be decoded (truncated" in err
    assert not out.exists()
    assert read_trc(tmp_path / "o.incomplete.trc").n_frames == 5  # frames 0-4 kept


def test_labels_name_an_unknown_camera(take: Path, tmp_path: Path, capsys) -> None:
    doc = json.loads((take / "labels.json").read_text())
    doc["cameras"]["cam9"] = doc["cameras"]["cam0"]
    (take / "l.json").write_text(json.dumps(doc))
    assert run(take, tmp_path / "o.trc", labels=take / "l.json") == 2
    err = bad(capsys)
    assert "l.json" in err and "cam9" in err


def test_calibration_missing_a_camera_or_singular(take: Path, tmp_path: Path, capsys) -> None:
    doc = json.loads((take / "calibration.json").read_text())
    short = dict(doc, cameras=doc["cameras"][:2])
    (take / "c2.json").write_text(json.dumps(short))
    assert run(take, tmp_path / "o.trc", cal=take / "c2.json") == 2
    assert "c2.json" in (err := bad(capsys)) and "cam2" in err
    doc["cameras"][0]["K"] = [[0, 0, 0], [0, 0, 0], [0, 0, 1]]
    (take / "ck.json").write_text(json.dumps(doc))
    assert run(take, tmp_path / "o.trc", cal=take / "ck.json") == 2
    assert "ck.json" in (err := bad(capsys)) and "singular" in err


def test_output_folder_missing_or_unknown_type(take: Path, tmp_path: Path, capsys) -> None:
    assert run(take, tmp_path / "nope" / "o.trc") == 2
    assert "does not exist" in bad(capsys)
    assert run(take, tmp_path / "o.xyz") == 2
    assert ".xyz" in bad(capsys)


def test_bad_options(take: Path, tmp_path: Path, capsys) -> None:
    assert run(take, tmp_path / "o.trc", "--tracker", "nope") == 2
    assert "--tracker" in bad(capsys)
    assert run(take, tmp_path / "o.trc", "--threshold", "300") == 2
    assert "--threshold" in bad(capsys)
    assert not (tmp_path / "o.trc").exists()
    with pytest.raises(SystemExit) as exc:
        main(["process", str(take)])
    assert exc.value.code == 2

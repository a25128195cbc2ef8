"""``openmocap-studio synth``: a synthetic take with ground truth from a trajectory file."""

from __future__ import annotations

from pathlib import Path

import pytest

from openmocap_studio.cli import main
from openmocap_studio.io.calibration_file import read_calibration
from openmocap_studio.io.labels_file import read_labels
from openmocap_studio.io.take import read_take
from openmocap_studio.io.trc import read_trc


def test_synth_then_process(data_dir: Path, tmp_path: Path) -> None:
    take = tmp_path / "walk"
    trc = data_dir / "opensim_gait2354_subject01_walk1.trc"
    assert main(["synth", str(trc), str(take), "--cameras", "3", "--frames", "8", "-q"]) == 0
    info = read_take(take)
    assert info.ids == ["cam0", "cam1", "cam2"] and info.frame_count == 8 and info.fps == 60
    assert len(read_calibration(take / "calibration.json")) == 3
    assert read_labels(take / "labels.json").frame == 0
    truth = read_trc(take / "ground_truth.trc")
    assert truth.n_frames == 8 and truth.n_markers == 41
    out = tmp_path / "walk.trc"
    args = ["process", str(take), "--calibration", str(take / "calibration.json")]
    assert main([*args, "--labels", str(take / "labels.json"), "-o", str(out), "-q"]) == 0
    assert read_trc(out).n_frames == 8


def test_synth_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["synth", str(tmp_path / "none.trc"), str(tmp_path / "t"), "-q"]) == 2
    assert "none.trc" in capsys.readouterr().err
    assert main(["synth", "walking", str(tmp_path / "t"), "--cameras", "0", "-q"]) == 2
    assert "--cameras" in capsys.readouterr().err

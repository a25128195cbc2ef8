"""``openmocap-studio clean``: files in and out, reports on stderr, bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from openmocap_studio.cli import main
from openmocap_studio.io.c3d import read_c3d
from openmocap_studio.io.trc import read_trc, write_trc


def test_clean_trc_to_c3d(data_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    walk = read_trc(data_dir / "opensim_gait2354_subject01_walk1.trc")
    cut = walk.xyz.copy()
    cut[40:45, 3] = np.nan  # 5 frames: filled
    cut[60:90, 8] = np.nan  # 30 frames: over the limit
    cut[100, 12] += [0.0, 0.0, 40.0]  # a spike
    walk.xyz = cut
    write_trc(walk, tmp_path / "in.trc")
    out = tmp_path / "out.c3d"
    args = ["clean", str(tmp_path / "in.trc"), str(out), "--despike", "--fill-gaps", "10"]
    assert main([*args, "--lowpass", "6"]) == 0
    captured = capsys.readouterr()
    assert captured.out.strip() == str(out)
    assert "despike: 1 samples" in captured.err and "spline fill: 6 samples" in captured.err
    assert "missing samples: 35 -> 30" in captured.err
    got = read_c3d(out)
    assert np.all(np.isnan(got.xyz[60:90, 8])) and np.all(np.isfinite(got.xyz[40:45, 3]))


def test_clean_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert main(["clean", str(tmp_path / "no.trc"), str(tmp_path / "o.trc"), "--despike"]) == 2
    assert "no.trc: file not found" in capsys.readouterr().err
    assert main(["clean", str(tmp_path / "a.trc"), str(tmp_path / "o.trc")]) == 2
    assert "nothing to do" in capsys.readouterr().err
    assert main(["clean", str(tmp_path / "a.trc"), str(tmp_path / "o.xyz"), "--despike"]) == 2
    assert "unknown output type" in capsys.readouterr().err

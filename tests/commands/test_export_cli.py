"""``openmocap-studio export``: TRC/C3D conversion and the skeleton-solved BVH."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from openmocap_studio.cli import main
from openmocap_studio.io.bvh import read_bvh
from openmocap_studio.io.bvh_hierarchy import read_bvh_hierarchy
from openmocap_studio.io.c3d import read_c3d
from openmocap_studio.io.trc import read_trc, write_trc
from openmocap_studio.model.trajectory import MarkerTrajectories
from openmocap_studio.pipeline.export import export_take

CMU = "trajectories/cmu_131_01.bvh"


def _cmu_trc(shared_data: Path, path: Path, names: list[str] | None = None) -> np.ndarray:
    """The CMU joints' FK positions (200 frames, mm) written as a TRC; returns them."""
    cmu = read_bvh(shared_data / CMU)
    cmu.motion = cmu.motion[:200]
    pos = cmu.forward_kinematics()[0] * 56.444
    write_trc(MarkerTrajectories(names or cmu.names, pos, 120.0), path)
    return pos


def test_export_bvh_reports_fk_rms(
    shared_data: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    truth = _cmu_trc(shared_data, tmp_path / "in.trc")
    out = tmp_path / "out.bvh"
    assert (
        main(
            [
                "export",
                str(tmp_path / "in.trc"),
                "--skeleton",
                str(shared_data / CMU),
                "-o",
                str(out),
            ]
        )
        == 0
    )
    captured = capsys.readouterr()
    assert captured.out.strip() == str(out)
    assert "skeleton solve FK RMS 0.00 mm" in captured.err  # TRC rounding only
    pos = read_bvh(out).forward_kinematics()[0]
    assert np.sqrt(np.mean(np.sum((pos - truth) ** 2, axis=2))) < 0.01


def test_export_bvh_with_mapping_file(shared_data: Path, tmp_path: Path) -> None:
    names = [f"m{k}" for k in range(31)]
    _cmu_trc(shared_data, tmp_path / "in.trc", names)
    joints = read_bvh(shared_data / CMU).names
    (tmp_path / "map.json").write_text(json.dumps(dict(zip(joints, names, strict=True))))
    args = ["export", str(tmp_path / "in.trc"), "--skeleton", str(shared_data / CMU)]
    assert main([*args, "--map", str(tmp_path / "map.json"), "-o", str(tmp_path / "o.bvh")]) == 0
    assert read_bvh(tmp_path / "o.bvh").names == joints


def test_export_from_bones_without_bvh(shared_data: Path, tmp_path: Path) -> None:
    truth = _cmu_trc(shared_data, tmp_path / "in.trc")
    bones = read_bvh_hierarchy(shared_data / CMU).bones
    seen: list[float] = []
    result = export_take(tmp_path / "in.trc", tmp_path / "b.bvh", bones=bones, progress=seen.append)
    assert seen[-1] == 1.0 and seen == sorted(seen)
    assert result.solve is not None and result.solve.rms_mm < 0.01
    pos = read_bvh(tmp_path / "b.bvh").forward_kinematics()[0]
    order = [read_bvh(shared_data / CMU).names.index(n) for n in read_bvh(tmp_path / "b.bvh").names]
    assert np.sqrt(np.mean(np.sum((pos - truth[:, order]) ** 2, axis=2))) < 0.01


def test_export_trc_to_c3d_keeps_gaps(data_dir: Path, tmp_path: Path) -> None:
    walk = read_trc(data_dir / "opensim_gait2354_subject01_walk1.trc")
    walk.xyz[10:20, 2] = np.nan
    write_trc(walk, tmp_path / "in.trc")
    assert main(["export", str(tmp_path / "in.trc"), "-o", str(tmp_path / "o.c3d")]) == 0
    got = read_c3d(tmp_path / "o.c3d")
    assert got.names == walk.names
    np.testing.assert_allclose(got.xyz, walk.xyz, atol=1e-3)  # NaN where NaN


def test_export_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert main(["export", str(tmp_path / "a.trc"), "-o", str(tmp_path / "o.bvh")]) == 2
    assert "needs --skeleton" in capsys.readouterr().err
    assert main(["export", str(tmp_path / "a.trc"), "-o", str(tmp_path / "o.xyz")]) == 2
    assert "unknown output type" in capsys.readouterr().err
    assert main(["export", "a.trc", "-o", "o.bvh", "--skeleton", "s.bvh", "--map", "Hips="]) == 2
    assert "not JOINT=MARKER" in capsys.readouterr().err

"""``openmocap-studio markerset``: learn a marker set from a rendered take (spec §6, §7)."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from openmocap_studio.cameras.rig import SyntheticRig
from openmocap_studio.cameras.scenes import TrajectoryScene
from openmocap_studio.cameras.synth_take import render_take
from openmocap_studio.cli import main
from openmocap_studio.commands import markerset as command
from openmocap_studio.io.markerset_file import read_marker_set
from openmocap_studio.model.trajectory import MarkerTrajectories
from openmocap_studio.pipeline.labelling import learn

FRAMES = 40
# Two rigid clusters, mm, markers >= 150 mm apart so no two blobs merge.
ARM = np.array([[0.0, 0.0, 0.0], [220.0, 0.0, 0.0], [0.0, 160.0, 0.0], [90.0, 80.0, 170.0]])
HEAD = np.array([[0.0, 0.0, 0.0], [0.0, 200.0, 0.0], [180.0, 40.0, 120.0]])
NAMES = ["arm_a", "arm_b", "arm_c", "arm_d", "head_a", "head_b", "head_c"]


def _scene() -> TrajectoryScene:
    """ARM turns about Z and slides; HEAD tilts about X, far from it."""
    t = np.arange(FRAMES) / 50.0
    xyz = np.empty((FRAMES, 7, 3))
    for f, s in enumerate(t):
        xyz[f, :4] = ARM @ Rotation.from_rotvec([0, 0, 1.2 * s]).as_matrix().T + [
            -500.0 + 150.0 * s,
            0.0,
            900.0,
        ]
        xyz[f, 4:] = HEAD @ Rotation.from_rotvec([0.8 * s, 0, 0.4]).as_matrix().T + [
            500.0,
            100.0 * s,
            1300.0,
        ]
    return TrajectoryScene(MarkerTrajectories(NAMES, xyz, rate_hz=50.0), up_axis="z")


@pytest.fixture(scope="module")
def rendered(tmp_path_factory: pytest.TempPathFactory) -> Path:
    scene = _scene()
    rig = SyntheticRig.around(scene, 3, seed=2)
    return render_take(scene, rig, tmp_path_factory.mktemp("two") / "take", frames=FRAMES).take_dir


@pytest.fixture
def take(rendered: Path, tmp_path: Path) -> Path:
    """A private copy each test may break."""
    dst = tmp_path / "take"
    shutil.copytree(rendered, dst)
    return dst


def run(take: Path, out: Path, *extra: str, labels: Path | None = None) -> int:
    return main(
        [
            "markerset",
            str(take),
            "--calibration",
            str(take / "calibration.json"),
            "--labels",
            str(labels or take / "labels.json"),
            "-o",
            str(out),
            "-q",
            *extra,
        ]
    )


def test_learns_the_two_clusters(
    take: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "subject.json"
    assert run(take, out) == 0
    captured = capsys.readouterr()
    line = captured.out.strip()
    assert line == f"{out}: 7 markers, 2 segments, {FRAMES} of {FRAMES} frames used", line
    ms = read_marker_set(out)
    assert ms.names == tuple(NAMES) and ms.units == "mm"
    assert [s.markers for s in ms.segments] == [tuple(NAMES[:4]), tuple(NAMES[4:])]
    assert not any(s.rigid for s in ms.segments)
    stats = {(s.a, s.b): s for s in ms.distances}
    assert len(stats) == 21
    assert stats[("arm_a", "arm_b")].mean == pytest.approx(220.0, abs=1.0)
    assert stats[("arm_a", "arm_b")].std < 0.5
    assert stats[("head_a", "head_b")].mean == pytest.approx(200.0, abs=1.0)
    arm = ms.positions[:4]
    np.testing.assert_allclose(
        np.linalg.norm(arm[:, None] - arm[None], axis=-1),
        np.linalg.norm(ARM[:, None] - ARM[None], axis=-1),
        atol=1.0,
    )


def test_learning_options(take: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "tight.json"
    # Under the reconstruction noise every pair splits; too many frames asked: no pairs.
    assert run(take, out, "--segment-std-mm", "0.0001", "--threshold", "auto") == 0
    assert read_marker_set(out).segments == ()
    assert run(take, out, "--min-frames", str(FRAMES + 1)) == 0
    assert read_marker_set(out).distances == ()
    capsys.readouterr()
    assert run(take, out, "--segment-std-mm", "0") == 2
    assert "--segment-std-mm: must be a positive number" in bad(capsys)
    assert run(take, out, "--min-frames", "0") == 2
    assert "--min-frames: must be at least 1" in bad(capsys)


def bad(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err
    assert len(err.splitlines()) == 1, err
    return err


def test_missing_labels_file(
    take: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "s.json"
    missing = tmp_path / "nowhere.json"
    assert run(take, out, labels=missing) == 2
    err = bad(capsys)
    assert err == f"openmocap-studio markerset: {missing}: file not found"
    assert not out.exists()


def test_bad_inputs(take: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert run(take, tmp_path / "no" / "s.json") == 2
    assert "does not exist" in bad(capsys)
    assert run(take, tmp_path / "s.json", "--detector", "nope") == 2
    assert "nope" in bad(capsys)
    garbled = tmp_path / "labels.json"
    garbled.write_text("{not json")
    assert run(take, tmp_path / "s.json", labels=garbled) == 2
    assert f"{garbled}: not valid JSON" in bad(capsys)
    # Labels clicked far from every marker: nothing is reconstructed.
    far = tmp_path / "far.json"
    far.write_text(
        '{"format": "openmocap-labels", "version": 1, "frame": 0, '
        '"cameras": {"cam0": [{"name": "x", "x": -500, "y": -500}]}}'
    )
    code = run(take, tmp_path / "s.json", labels=far)
    err = capsys.readouterr().err
    assert code == 2 and "nothing to learn a marker set from" in err
    assert not (tmp_path / "s.json").exists()


def test_help_defaults_match_the_learner() -> None:
    assert command.DEFAULT_SEGMENT_STD_MM == learn.DEFAULT_SEGMENT_STD_MM
    assert command.DEFAULT_MIN_FRAMES == learn.DEFAULT_MIN_FRAMES

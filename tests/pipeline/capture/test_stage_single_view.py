"""A marker named in one camera only (merged with a neighbour in the others at the
click) is placed once other cameras see it alone, even after its one view lost its
trust for a POI that came near it (CaptureStage._propagate). Rendered from the real
OpenSim walk through a rig where that happens (4 cameras, rig seed 5, clicks at
frame 50: R.Toe.Med is clicked in cam3 only)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from openmocap_studio.cameras.rig import SyntheticRig
from openmocap_studio.cameras.scenes import TrajectoryScene
from openmocap_studio.cameras.synth_take import initial_labels, render_take
from openmocap_studio.io.calibration_file import read_calibration
from openmocap_studio.io.trc import read_trc
from openmocap_studio.pipeline.evaluation import evaluate_take, visible_counts

WALK = Path(__file__).resolve().parents[2] / "data" / "opensim_gait2354_subject01_walk1.trc"
MARKER = "R.Toe.Med"

pytestmark = pytest.mark.slow


def test_a_marker_clicked_in_one_camera_is_placed_when_two_others_see_it_alone(
    tmp_path: Path,
) -> None:
    scene = TrajectoryScene.from_file(WALK)
    rig = SyntheticRig.around(scene, 4, seed=5)
    take_dir = render_take(scene, rig, tmp_path / "take", frames=100, noise_sigma=2.0).take_dir
    labels = initial_labels(rig.cameras(scene, noise_sigma=2.0, seed=0, loop=False), 50)
    clicked_in = [
        cid for cid, clicks in labels.cameras.items() if MARKER in [c.name for c in clicks]
    ]
    assert clicked_in == ["cam3"]  # the case under test: one view at the click

    evaluation = evaluate_take(take_dir, tmp_path / "out.trc", labels)
    result, truth = evaluation.trc, read_trc(take_dir / "ground_truth.trc")
    k, j = result.names.index(MARKER), truth.names.index(MARKER)
    placed = np.isfinite(result.xyz[:, k, 0])
    error = np.linalg.norm(result.xyz[placed, k] - truth.xyz[placed, j], axis=1)
    cal = read_calibration(take_dir / "calibration.json")
    seen_twice = visible_counts(cal, truth)[:, j] >= 2
    # Before: never placed in the 100 frames (its view in cam3 untrusted from frame
    # ~61, no second view until cam0 sees it alone from frame 84 on).
    assert placed.sum() >= 50, np.flatnonzero(placed)
    assert placed[84:].all() and placed[:40].all()
    assert error.max() < 10.0
    assert (placed & seen_twice).sum() >= 0.5 * seen_twice.sum()
    assert evaluation.report.gross == 0, evaluation.report.summary()

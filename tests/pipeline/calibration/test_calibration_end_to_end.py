"""End to end on rendered images (noise σ 2): calibrate from a wand take and an
L-frame take, then reconstruct a walking take with that calibration and compare
with its ground truth (issue 4, "Must show")."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from openmocap_studio.cameras.rig import SyntheticRig
from openmocap_studio.cameras.scenes import LFrameScene, TrajectoryScene, WandScene
from openmocap_studio.cameras.synth_take import SynthTakeResult, render_take
from openmocap_studio.io.labels_file import read_labels
from openmocap_studio.io.take import read_take
from openmocap_studio.io.trc import TrcWriter, read_trc
from openmocap_studio.model.calibration import Calibration
from openmocap_studio.pipeline.calibration.take_samples import (
    calibrate_wand_take,
    detect_take,
    wand_samples,
)
from openmocap_studio.pipeline.evaluation import AccuracyReport, compare
from openmocap_studio.pipeline.runner import run_take, session_names

WALK = Path(__file__).resolve().parents[2] / "data" / "opensim_gait2354_subject01_walk1.trc"
SPACING = np.array([0.0, 150.0, 500.0])


def union_bounds(*bounds: np.ndarray) -> np.ndarray:
    b = np.stack(bounds)
    return np.stack([b[:, 0].min(axis=0), b[:, 1].max(axis=0)])


def calibrate_and_walk(tmp: Path, n_cameras: int, wand_frames: int):
    """Render wand, L-frame and walking takes through one rig framed around all of
    them, calibrate from the first two, reconstruct the third; returns the rig,
    the calibration outcome and the walk's accuracy report."""
    walk = TrajectoryScene.from_file(WALK)
    default_wand = WandScene(seed=1)
    volume = union_bounds(walk.bounds(), default_wand.bounds())
    # The wand waved fast through the capture volume and round it, as far as the
    # views reach (2.5 x its width, 1.3 x its height from the floor up), so the
    # samples cover the images (≈ 60 % of the coverage grid in 6 s at 100 Hz).
    size = (volume[1] - volume[0]) * np.array([2.5, 2.5, 1.3])
    centre = 0.5 * (volume[0] + volume[1])
    centre[2] = volume[0][2] + 0.5 * size[2]
    wand = WandScene(seed=1, speed=6.0, volume_mm=size, centre_mm=centre)
    rig = SyntheticRig.around(volume, n_cameras, marker_radius_mm=wand.marker_radius_mm)
    render_take(wand, rig, tmp / "wand", frames=wand_frames, noise_sigma=2.0)
    render_take(LFrameScene(), rig, tmp / "floor", frames=5, noise_sigma=2.0)
    walk_take = render_take(walk, rig, tmp / "walk", noise_sigma=2.0)
    wand_take, floor_take = read_take(tmp / "wand"), read_take(tmp / "floor")
    done = calibrate_wand_take(
        wand_samples(wand_take, detect_take(wand_take), SPACING),
        (floor_take, detect_take(floor_take)),
    )
    accuracy = reconstruct(walk_take, done.calibration, tmp / "walk.trc")
    return rig, done, accuracy, walk_take


def reconstruct(take: SynthTakeResult, calibration: Calibration, out: Path) -> AccuracyReport:
    """Process a rendered take with ``calibration``; its accuracy against the truth."""
    info = read_take(take.take_dir)
    labels = read_labels(take.labels_path)
    writer = TrcWriter()
    writer.open(out, session_names(labels), info.fps, calibration.units)
    try:
        run_take(info, calibration, labels, [writer])
    finally:
        writer.close()
    return compare(read_trc(out), read_trc(take.ground_truth_path), calibration)


@pytest.mark.slow
def test_walk_reconstructed_with_wand_calibration(tmp_path: Path) -> None:
    rig, done, accuracy, walk = calibrate_and_walk(tmp_path, 4, 600)
    # Measured: RMS 1.39 mm with the wand calibration, 1.38 mm with the true one
    # (this rig frames the wand volume too, so the walker's markers are smaller than
    # in the walk-only rig, where the truth gives 0.46 mm); 3 gross marker-frames
    # with either calibration (merged blobs, the pipeline's, not the calibration's).
    reference = reconstruct(walk, rig.calibration, tmp_path / "truth.trc")
    q = done.result.quality
    for est, true in zip(done.calibration.cameras, rig.models, strict=True):
        assert np.linalg.norm(est.center - true.center) <= 5.0, est.id
        assert est.K[0, 0] == pytest.approx(true.K[0, 0], rel=0.005), est.id
    assert q.rms_px <= 0.3
    assert q.wand_length_error_std_mm <= 0.5
    assert done.lframe_misfit_mm < 2.0
    # First the pipeline itself: with the TRUE calibration (a failure here is not
    # the calibration's).
    assert reference.rms_mm <= 2.0, f"pipeline with the true calibration: {reference.summary()}"
    assert accuracy.rms_mm <= 2.0, accuracy.summary()
    assert accuracy.rms_mm <= reference.rms_mm + 0.1, (accuracy.summary(), reference.summary())
    assert accuracy.gross <= reference.gross, (accuracy.summary(), reference.summary())
    assert accuracy.coverage >= reference.coverage - 0.005

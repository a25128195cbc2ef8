"""Differential-evolution self-calibration on two synthetic cameras with known truth."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from calib_synth import project_noisy, ring_cameras

from openmocap_studio.pipeline.calibration.base import (
    CALIBRATORS,
    CalibrationCancelled,
    CalibrationError,
)
from openmocap_studio.pipeline.calibration.de import Correspondences, DECalibrator
from openmocap_studio.pipeline.calibration.geometry import triangulate_batched

FOCAL = 800.0
SIGMA = 0.5
CENTRE = np.array([0.0, 0.0, 800.0])


def _observations(angle: float, seed: int = 1, n: int = 150):
    rng = np.random.default_rng(seed)
    cams = ring_cameras([0.0, angle], focal_px=FOCAL)
    points = rng.uniform(-400.0, 400.0, (n, 3)) + CENTRE
    obs = Correspondences(
        project_noisy(cams, points, SIGMA, rng), ("cam0", "cam1"), ((640, 480),) * 2
    )
    return cams, obs, rng


def _table6_dispersion(cal, cams, rng) -> float:
    """The paper's Table 6 measure: ratios of all pairwise distances of a 7-marker
    structure, reconstructed vs true; max deviation from their median. The static
    structure is observed over 50 frames (one second of capture) and averaged."""
    corners = np.array(list(itertools.product([-200.0, 200.0], repeat=3)))[:7]
    structure = corners + rng.normal(0.0, 30.0, (7, 3)) + CENTRE
    px = np.mean([project_noisy(cams, structure, SIGMA, rng) for _ in range(50)], axis=0)
    norm = np.stack([c.normalize(p) for c, p in zip(cal.cameras, px, strict=True)])
    poses = np.stack([np.hstack([c.R, c.t[:, None]]) for c in cal.cameras])
    rec = triangulate_batched(norm, poses)
    pairs = list(itertools.combinations(range(7), 2))
    ratio = np.array(
        [
            np.linalg.norm(rec[i] - rec[j]) / np.linalg.norm(structure[i] - structure[j])
            for i, j in pairs
        ]
    )
    return float(np.max(np.abs(ratio / np.median(ratio) - 1.0)))


@pytest.mark.parametrize("angle", [30.0, 60.0, 90.0])
def test_known_focal_recovers_geometry(angle: float) -> None:
    # 400 correspondences: four seconds of a waved marker at 100 Hz.
    cams, obs, rng = _observations(angle, n=400)
    calibrator = CALIBRATORS.create(
        "differential-evolution",
        generations=200,
        focal_min_px=0.99 * FOCAL,
        focal_max_px=1.01 * FOCAL,
        max_rotation_deg=max(90.0, angle + 30.0),
    )
    result = calibrator.calibrate(obs)
    assert result.calibration.units == "unitless"
    assert result.quality.rms_px <= 0.5
    assert result.quality.focal_status == "given by the bounds"
    assert _table6_dispersion(result.calibration, cams, rng) <= 0.01
    # Relative rotation matches the truth within a degree.
    R_true = cams[1].R @ cams[0].R.T
    R = result.calibration.cameras[1].R
    assert np.degrees(np.arccos(np.clip((np.trace(R.T @ R_true) - 1) / 2, -1, 1))) < 1.0


def test_free_focal_is_reported_not_determined() -> None:
    _, obs, _ = _observations(60.0)
    result = DECalibrator(generations=200).calibrate(obs)
    q = result.quality
    assert q.rms_px <= 0.5  # fits the data...
    assert q.focal_determined is False  # ...but says the focal is not to be trusted
    assert q.focal_status == "not determined"
    assert any("focal length is not determined" in w for w in q.warnings)
    assert "not determined" in q.summary()


def test_reference_distance_gives_mm() -> None:
    cams, obs, _ = _observations(45.0, n=120)
    rng = np.random.default_rng(5)
    points = rng.uniform(-400.0, 400.0, (120, 3)) + CENTRE
    obs = Correspondences(project_noisy(cams, points, SIGMA, rng), obs.camera_ids, obs.sizes)
    d = float(np.linalg.norm(points[3] - points[7]))
    result = DECalibrator(
        generations=200, focal_min_px=792.0, focal_max_px=808.0, reference=(3, 7, d)
    ).calibrate(obs)
    assert result.calibration.units == "mm"
    baseline_true = np.linalg.norm(cams[1].center - cams[0].center)
    c = result.calibration.cameras
    assert np.linalg.norm(c[1].center - c[0].center) == pytest.approx(baseline_true, rel=0.03)


def test_progress_reports_and_cancels() -> None:
    _, obs, _ = _observations(30.0, n=60)
    seen: list[tuple[float, float]] = []

    def progress(fraction: float, cost: float) -> bool:
        seen.append((fraction, cost))
        return len(seen) < 5

    with pytest.raises(CalibrationCancelled):
        DECalibrator(generations=100).calibrate(obs, progress)
    assert len(seen) == 5
    assert all(0.0 <= f <= 1.0 and c > 0 for f, c in seen)


def test_too_few_correspondences() -> None:
    _, obs, _ = _observations(30.0, n=8)
    with pytest.raises(CalibrationError, match="correspondences"):
        DECalibrator(generations=10).calibrate(obs)


def test_camera_without_overlap() -> None:
    _, obs, _ = _observations(30.0, n=40)
    pts = obs.points.copy()
    pts[1, :] = np.nan
    pts = np.concatenate([pts, np.stack([pts[0], pts[0]])[:, :0]], axis=1)
    obs3 = Correspondences(
        np.concatenate([obs.points, np.full((1, 40, 2), np.nan)]),
        ("cam0", "cam1", "cam2"),
        ((640, 480),) * 3,
    )
    with pytest.raises(CalibrationError, match="cam2"):
        DECalibrator(generations=10).calibrate(obs3)


def test_bad_parameters() -> None:
    with pytest.raises(CalibrationError, match="focal bounds"):
        DECalibrator(focal_min_px=900.0, focal_max_px=800.0)

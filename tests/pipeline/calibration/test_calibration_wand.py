"""Wand calibration of synthetic rigs (projected points + noise) with known truth."""

from __future__ import annotations

import numpy as np
import pytest
from calib_synth import (
    random_wand_poses,
    synthetic_lframe_views,
    synthetic_wand_rig,
    wand_observations,
)

from openmocap_studio.cameras.rig import SyntheticRig
from openmocap_studio.cameras.scenes import WandScene
from openmocap_studio.pipeline.calibration.base import CALIBRATORS, CalibrationError
from openmocap_studio.pipeline.calibration.ground_plane import LFRAME_MM, align_to_lframe
from openmocap_studio.pipeline.calibration.two_marker import order_pair, order_two_marker_views
from openmocap_studio.pipeline.calibration.wand import WandSamples
from openmocap_studio.pipeline.calibration.wand_detection import collect_wand_points, find_wand

SPACING = np.array([0.0, 150.0, 500.0])


def _check_rig(n_cameras: int, n_frames: int) -> None:
    rig, samples, rng = synthetic_wand_rig(n_cameras, n_frames, sigma=0.1)
    result = CALIBRATORS.create("wand").calibrate(samples)
    cal, q = result.calibration, result.quality
    assert cal.units == "mm"
    aligned, misfit = align_to_lframe(cal, synthetic_lframe_views(rig, rng, 0.1), LFRAME_MM)
    assert misfit < 2.0
    for est, true in zip(aligned.cameras, rig.models, strict=True):
        assert np.linalg.norm(est.center - true.center) <= 5.0, est.id
        assert est.K[0, 0] == pytest.approx(true.K[0, 0], rel=0.005)
        assert est.dist[0] == pytest.approx(true.dist[0], abs=0.02)
    assert q.rms_px <= 0.3
    assert abs(q.wand_length_error_mean_mm) <= 0.2
    assert q.wand_length_error_std_mm <= 0.5
    assert all(c.coverage > 0.5 for c in q.cameras)
    assert "wand length error" in q.summary()


def test_four_cameras_metric_after_floor() -> None:
    _check_rig(4, 800)


def test_eight_cameras_metric_after_floor() -> None:
    _check_rig(8, 800)


def test_find_wand_orders_and_rejects() -> None:
    pts = np.array([[100.0, 100.0], [130.0, 115.0], [200.0, 150.0]])  # 0, 150, 500 along a line
    got = find_wand(pts[[2, 0, 1]], SPACING)
    assert got is not None and np.allclose(got, pts)
    assert np.allclose(find_wand(pts[::-1], SPACING), pts)
    assert find_wand(pts[:2], SPACING) is None  # missing blob
    assert find_wand(np.vstack([pts, [[10.0, 10.0]]]), SPACING) is None  # extra blob
    bent = pts.copy()
    bent[1] += [10.0, -20.0]
    assert find_wand(bent, SPACING) is None  # not collinear
    even = np.array([[100.0, 100.0], [150.0, 125.0], [200.0, 150.0]])
    assert find_wand(even, SPACING) is None  # spacing ratio does not match 150/500
    two = find_wand(pts[[0, 2]], np.array([0.0, 500.0]))
    assert two is not None and len(two) == 2
    out = collect_wand_points([[pts, None, pts[:2]]], SPACING)
    assert out.shape == (1, 3, 3, 2)
    assert np.isfinite(out[0, 0]).all() and np.isnan(out[0, 1:]).all()


def test_no_wand_found() -> None:
    _, samples, _ = synthetic_wand_rig(2, 50, 0.1)
    empty = WandSamples(
        np.full_like(samples.points, np.nan), samples.camera_ids, samples.sizes, SPACING
    )
    with pytest.raises(CalibrationError, match="not found in any frame"):
        CALIBRATORS.create("wand").calibrate(empty)


def test_too_few_samples() -> None:
    _, samples, _ = synthetic_wand_rig(3, 20, 0.1)
    with pytest.raises(CalibrationError, match="wave the wand longer"):
        CALIBRATORS.create("wand").calibrate(samples)


def test_samples_in_one_corner() -> None:
    _, samples, _ = synthetic_wand_rig(3, 400, 0.1)
    pts = samples.points.copy()
    w, h = samples.sizes[1]
    outside = np.any((pts[1, ..., 0] > 0.3 * w) | (pts[1, ..., 1] > 0.3 * h), axis=1)
    pts[1, outside] = np.nan
    pts[1, :40] = samples.points[1, :40] * 0.0 + [[20.0, 20.0], [40.0, 30.0], [86.0, 53.0]]
    bad = WandSamples(pts, samples.camera_ids, samples.sizes, SPACING)
    with pytest.raises(CalibrationError, match="cam1: wand samples cover only"):
        CALIBRATORS.create("wand").calibrate(bad)


def test_samples_in_one_plane() -> None:
    scene = WandScene(seed=1)
    rig = SyntheticRig.around(scene, 3)
    rng = np.random.default_rng(2)
    b = scene.bounds()
    half = 0.5 * (b[1] - b[0])
    markers = random_wand_poses(500, rng, SPACING, b.mean(axis=0), half)
    markers[..., 2] = b.mean(axis=0)[2]  # waved flat, all at one height
    pts = wand_observations(rig.models, markers, 0.1, rng)
    samples = WandSamples(pts, [m.id for m in rig.models], [(640, 480)] * 3, SPACING)
    with pytest.raises(CalibrationError, match="one plane"):
        CALIBRATORS.create("wand").calibrate(samples)


def test_cameras_without_overlap() -> None:
    _, samples, _ = synthetic_wand_rig(4, 400, 0.1)
    pts = samples.points.copy()
    # cam2 and cam3 see the wand only in frames cam0 and cam1 do not.
    pts[2:, :200] = np.nan
    pts[:2, 200:] = np.nan
    bad = WandSamples(pts, samples.camera_ids, samples.sizes, SPACING)
    with pytest.raises(CalibrationError, match="share fewer than"):
        CALIBRATORS.create("wand", min_coverage=0.0).calibrate(bad)


def test_two_marker_wand_ends_matched_across_views() -> None:
    """A 2-marker wand (0, 500 mm): each view's ends in a random order; the calibrator
    matches them by epipolar consistency and the result is as metric as with 3."""
    spacing = np.array([0.0, 500.0])
    scene = WandScene(spacing, seed=1)
    rig = SyntheticRig.around(scene, 4)
    rng = np.random.default_rng(3)
    b = scene.bounds()
    markers = random_wand_poses(600, rng, spacing, b.mean(axis=0), 0.5 * (b[1] - b[0]))
    pts = wand_observations(rig.models, markers, 0.1, rng)
    swap = rng.random(pts.shape[:2]) < 0.5
    pts[swap] = pts[swap][:, ::-1]
    ids = [m.id for m in rig.models]
    ordered, pairs = order_two_marker_views(pts)
    assert len(pairs) == 6
    # Every kept view of a frame names the same physical end first (up to one flip per frame).
    truth = wand_observations(rig.models, markers, 0.0, rng)
    kept = np.isfinite(ordered[..., 0, 0])
    d_same = np.linalg.norm(ordered - truth, axis=-1).max(axis=-1)
    flipped = np.linalg.norm(ordered[:, :, ::-1] - truth, axis=-1).max(axis=-1) < d_same
    for f in range(ordered.shape[1]):
        assert len(set(flipped[kept[:, f], f].tolist())) <= 1, f
    assert kept.sum() >= 0.98 * np.isfinite(pts[..., 0, 0]).sum()
    result = CALIBRATORS.create("wand").calibrate(
        WandSamples(pts, ids, [(m.width, m.height) for m in rig.models], spacing)
    )
    aligned, _ = align_to_lframe(
        result.calibration, synthetic_lframe_views(rig, rng, 0.1), LFRAME_MM
    )
    for est, true in zip(aligned.cameras, rig.models, strict=True):
        assert np.linalg.norm(est.center - true.center) <= 5.0, est.id
        assert est.K[0, 0] == pytest.approx(true.K[0, 0], rel=0.005)
    assert result.quality.rms_px <= 0.3
    assert result.quality.wand_length_error_std_mm <= 0.6


def test_two_marker_pair_without_geometry() -> None:
    """Random blobs with no common epipolar geometry: no ordering, not a guess."""
    rng = np.random.default_rng(0)
    a = rng.uniform(0.0, 640.0, (200, 2, 2))
    b = rng.uniform(0.0, 640.0, (200, 2, 2))
    assert order_pair(a, b, rng) is None

"""The capture stage's compiled loops give the numpy expressions' results exactly."""

from __future__ import annotations

import numpy as np
import pytest

from openmocap_studio.pipeline.merged_blobs import (
    MERGE_MARGIN_PX,
    blob_radius,
    coincident_markers,
    merged_views,
)


def _merged_views_numpy(
    points: np.ndarray, area: np.ndarray, area_ref: np.ndarray, predicted: np.ndarray, ratio: float
) -> np.ndarray:
    """The vectorised numpy form the kernel replaced."""
    with np.errstate(invalid="ignore"):
        out = area > ratio * area_ref
    have = np.all(np.isfinite(points), axis=2)
    pred_ok = np.all(np.isfinite(predicted), axis=2)
    cams = np.flatnonzero(np.any(have, axis=1) & np.any(pred_ok, axis=1))
    if not len(cams):
        return out
    pts, pred = points[cams], predicted[cams]
    d = np.linalg.norm(pts[:, :, None, :] - pred[:, None, :, :], axis=3)
    own = np.linalg.norm(pts - pred, axis=2)
    m = d.shape[1]
    d[:, np.arange(m), np.arange(m)] = np.inf
    radius = blob_radius(area[cams])
    hv, po = have[cams], pred_ok[cams]
    with np.errstate(invalid="ignore"):
        inside = d < (radius + MERGE_MARGIN_PX)[:, :, None]
        elsewhere = hv[:, None, :] & (own[:, None, :] <= d)
    inside &= po[:, None, :] & ~elsewhere
    out[cams] |= hv & np.any(inside, axis=2)
    return out


def _coincident_numpy(projected: np.ndarray, valid: np.ndarray, tol: float) -> list:
    idx = np.flatnonzero(valid)
    if len(idx) < 2:
        return []
    p = projected[:, idx]
    d = np.linalg.norm(p[:, :, None, :] - p[:, None, :, :], axis=3)
    seen = np.isfinite(d)
    with np.errstate(invalid="ignore"):
        close = np.where(seen, d < tol, True).all(axis=0) & (seen.sum(axis=0) >= 2)
    i, j = np.nonzero(np.triu(close, 1))
    return [(int(idx[a]), int(idx[b])) for a, b in zip(i, j, strict=True)]


@pytest.mark.parametrize("seed", range(20))
def test_merged_views_is_the_numpy_rule(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n_cams, n = int(rng.integers(1, 6)), int(rng.integers(0, 30))
    # Crowded: markers a few px apart, so blobs hold other markers' predictions.
    predicted = rng.uniform(0, 40, (n_cams, n, 2))
    points = predicted + rng.normal(0, 2, predicted.shape)
    area = rng.uniform(5, 60, (n_cams, n))
    area_ref = rng.uniform(5, 40, (n_cams, n))
    points[rng.random((n_cams, n)) < 0.2] = np.nan
    predicted[rng.random((n_cams, n)) < 0.2] = np.nan
    area[rng.random((n_cams, n)) < 0.1] = np.nan
    area_ref[rng.random((n_cams, n)) < 0.3] = np.nan
    got = merged_views(points, area, area_ref, predicted, 1.3)
    np.testing.assert_array_equal(got, _merged_views_numpy(points, area, area_ref, predicted, 1.3))


@pytest.mark.parametrize("seed", range(20))
def test_coincident_markers_is_the_numpy_rule(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n_cams, n = int(rng.integers(1, 6)), int(rng.integers(0, 30))
    projected = rng.uniform(0, 12, (n_cams, n, 2))
    projected[rng.random((n_cams, n)) < 0.3] = np.nan
    valid = rng.random(n) < 0.8
    got = coincident_markers(projected, valid, 2.0)
    assert got == _coincident_numpy(projected, valid, 2.0)
    assert all(isinstance(a, int) and isinstance(b, int) for a, b in got)

"""The capture stage's compiled loops give the numpy expressions' results exactly."""

from __future__ import annotations

import numpy as np
import pytest

from openmocap_studio.pipeline.merged_blobs import (
    MERGE_MARGIN_PX,
    blob_radius,
    coincident_markers,
    merged_views,
    split_merged_blobs,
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


def _split_numpy(
    poi_xy: list, poi_area: list, predicted: np.ndarray, area_ref: np.ndarray, wanted: np.ndarray
) -> np.ndarray:
    n_cams, n_markers = wanted.shape
    out = np.full((n_cams, n_markers, 2), np.nan)
    pred_ok = np.all(np.isfinite(predicted), axis=2)
    for c in np.flatnonzero(np.any(wanted & pred_ok, axis=1)):
        if len(poi_xy[c]) == 0:
            continue
        pred = predicted[c]
        ok = pred_ok[c]
        d = np.linalg.norm(pred[ok][:, None, :] - poi_xy[c][None, :, :], axis=2)
        inside = d < (blob_radius(poi_area[c]) + MERGE_MARGIN_PX)[None, :]
        d[~inside] = np.inf
        nearest = np.argmin(d, axis=1)
        held = np.isfinite(d[np.arange(len(nearest)), nearest])
        blob_of = np.full(n_markers, -1)
        blob_of[np.flatnonzero(ok)[held]] = nearest[held]
        weights = np.nan_to_num(area_ref[c], nan=1.0)
        for m in np.flatnonzero(wanted[c] & (blob_of >= 0)):
            members = np.flatnonzero(blob_of == blob_of[m])
            w = weights[members]
            known = np.all(np.isfinite(area_ref[c, members]))
            if known and poi_area[c][blob_of[m]] > 1.3 * w.sum():
                continue
            mean_pred = (w[:, None] * pred[members]).sum(0) / w.sum()
            out[c, m] = pred[m] + (poi_xy[c][blob_of[m]] - mean_pred)
    return out


@pytest.mark.parametrize("seed", range(30))
def test_split_merged_blobs_is_the_numpy_rule(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n_cams, n = int(rng.integers(1, 6)), int(rng.integers(0, 30))
    # Blobs big enough to hold up to a dozen predictions (the pairwise sum of numpy).
    predicted = rng.uniform(0, 30, (n_cams, n, 2))
    predicted[rng.random((n_cams, n)) < 0.2] = np.nan
    area_ref = rng.uniform(1, 40, (n_cams, n)) * 10.0 ** rng.integers(-3, 4, (n_cams, n))
    area_ref[rng.random((n_cams, n)) < 0.3] = np.nan
    poi_xy = [rng.uniform(0, 30, (int(rng.integers(0, 8)), 2)) for _ in range(n_cams)]
    poi_area = [rng.uniform(1, 400, len(xy)) for xy in poi_xy]
    wanted = rng.random((n_cams, n)) < 0.7
    got = split_merged_blobs(poi_xy, poi_area, predicted, area_ref, wanted, 1.3)
    want = _split_numpy(poi_xy, poi_area, predicted, area_ref, wanted)
    assert np.array_equal(got, want, equal_nan=True)
    assert np.isfinite(got).any() or not np.isfinite(want).any()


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


@pytest.mark.parametrize("members", [2, 7, 8, 13, 40])
def test_split_of_a_crowded_blob_sums_as_numpy(members: int) -> None:
    """One blob holding many predictions: the weights' sum in numpy's (pairwise) order."""
    rng = np.random.default_rng(members)
    predicted = rng.uniform(95, 105, (1, members, 2))
    area_ref = rng.uniform(1, 9, (1, members)) * 10.0 ** rng.integers(-8, 9, (1, members))
    area_ref[0, 1] = np.nan  # a member of unknown size: the blob may be split
    poi_xy, poi_area = [np.array([[100.0, 100.0]])], [np.array([1e12])]
    wanted = np.ones((1, members), bool)
    got = split_merged_blobs(poi_xy, poi_area, predicted, area_ref, wanted, 1.3)
    want = _split_numpy(poi_xy, poi_area, predicted, area_ref, wanted)
    assert np.isfinite(want).all()
    assert np.array_equal(got, want)


@pytest.mark.parametrize("seed", range(10))
def test_gather_labels_is_the_numpy_gather(seed: int) -> None:
    from openmocap_studio.pipeline.capture import _kernels

    rng = np.random.default_rng(seed)
    n_markers, n_labels, n_pois = 12, int(rng.integers(0, 10)), int(rng.integers(0, 15))
    slots = rng.permutation(np.arange(-3, n_markers))[:n_labels].astype(np.int64)
    poi_index = np.full(n_labels, -1, np.int64)
    on = rng.random(n_labels) < 0.7
    poi_index[on] = rng.permutation(max(n_pois, n_labels))[:n_labels][on]
    poi_index[poi_index >= n_pois] = -1
    xy, poi_area = rng.uniform(0, 640, (n_labels, 2)), rng.uniform(1, 50, n_pois)
    points, area, held = (
        np.full((n_markers, 2), np.nan),
        np.full(n_markers, np.nan),
        np.zeros(n_markers, bool),
    )
    free = _kernels.gather_labels(slots, poi_index, xy, poi_area, points, area, held)
    mine = slots >= 0
    on_poi = mine & (poi_index >= 0)
    want_points, want_area = np.full((n_markers, 2), np.nan), np.full(n_markers, np.nan)
    want_points[slots[on_poi]] = xy[on_poi]
    want_area[slots[on_poi]] = poi_area[poi_index[on_poi]]
    used = np.zeros(n_pois, bool)
    used[poi_index[poi_index >= 0]] = True
    assert np.array_equal(points, want_points, equal_nan=True)
    assert np.array_equal(area, want_area, equal_nan=True)
    np.testing.assert_array_equal(held, np.isin(np.arange(n_markers), slots[mine]))
    np.testing.assert_array_equal(free, np.flatnonzero(~used))

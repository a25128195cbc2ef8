"""Blobs that hold two markers: telling them apart and still using them.

When two markers overlap in a view they become one POI whose centroid lies
between them, a few px off each marker's centre. Such a view must not be
trusted like a clean one (it would pull the 3D point by several mm), but it is
not worthless: with the 3D prediction of every marker in the blob, the blob's
centroid can be split back into the markers' centres.
"""

from __future__ import annotations

from types import ModuleType

import numpy as np

# Gap between a blob's edge and another marker's predicted centre below which the
# blob may hold both markers (px).
MERGE_MARGIN_PX = 1.5
# A blob this many times its marker's usual area holds more than one marker.
MERGE_AREA_RATIO = 1.3


def _kernels() -> ModuleType:
    """The compiled capture kernels (numba imported on first use, not at import)."""
    from openmocap_studio.pipeline.capture import _kernels as kernels

    return kernels


def blob_radius(area: np.ndarray) -> np.ndarray:
    """Radius px of disks of ``area`` px (NaN → 0.5 px)."""
    return np.sqrt(np.nan_to_num(np.asarray(area, np.float64), nan=1.0) / np.pi)


def merged_views(
    points: np.ndarray,
    area: np.ndarray,
    area_ref: np.ndarray,
    predicted: np.ndarray,
    area_ratio: float = MERGE_AREA_RATIO,
) -> np.ndarray:
    """``(C, M)`` bool: camera c's point for marker m lies on a blob that probably
    holds another marker too, so its centroid is off the marker's centre.

    Args:
        points: ``(C, M, 2)`` px of the labelled POIs, NaN where none.
        area: ``(C, M)`` px, the area of each labelled POI.
        area_ref: ``(C, M)`` px, each marker's usual area in that camera (NaN unknown).
        predicted: ``(C, M, 2)`` px where the 3D prediction puts every marker.

    A blob is merged when it is ``area_ratio`` times the marker's usual blob or more (this
    also catches markers nobody named), or when another marker m' is predicted
    inside it (within its radius plus a margin) and m' is not measured on a POI
    nearer to its prediction.
    """
    # One compiled pass over every (camera, marker, other marker): no (C, M, M)
    # temporaries.
    # (C-contiguous float64 arrays: the types warm_up compiled for.)
    return _kernels().merged_views(
        np.ascontiguousarray(points, np.float64),
        np.ascontiguousarray(area, np.float64),
        np.ascontiguousarray(area_ref, np.float64),
        np.ascontiguousarray(predicted, np.float64),
        float(area_ratio),
        MERGE_MARGIN_PX,
    )


def split_merged_blobs(
    poi_xy: list[np.ndarray],
    poi_area: list[np.ndarray],
    predicted: np.ndarray,
    area_ref: np.ndarray,
    wanted: np.ndarray,
    area_ratio: float = MERGE_AREA_RATIO,
) -> np.ndarray:
    """Where each wanted marker is, from the blob that holds it (merged or not).

    Args:
        poi_xy, poi_area: per camera, every POI's centroid ``(N_c, 2)`` px and area px.
        predicted: ``(C, M, 2)`` px, the 3D prediction of every marker (NaN unknown).
        area_ref: ``(C, M)`` px, each marker's usual blob area (weights of the split).
        wanted: ``(C, M)`` bool, the views to estimate.
    Returns ``(C, M, 2)`` px, NaN where no blob holds the marker's prediction.

    The markers predicted inside one blob are assumed to have moved together since
    the prediction (one common shift ``δ``): the blob's area-weighted centroid is
    ``Σ A_i (p_i + δ) / Σ A_i``, so ``δ = centroid - Σ A_i p_i / Σ A_i`` and each
    marker is at ``p_i + δ``. A marker alone in its blob gets the centroid. A blob
    much larger than its known members together also holds an unnamed marker: no
    estimate from it.
    """
    n_cams, n_markers = wanted.shape
    out = np.full((n_cams, n_markers, 2), np.nan)
    pred_ok = np.all(np.isfinite(predicted), axis=2)  # (C, M)
    # Only a marker predicted in a view can be found in one of its blobs.
    for c in np.flatnonzero(np.any(wanted & pred_ok, axis=1)):
        if len(poi_xy[c]) == 0:
            continue
        pred = predicted[c]
        ok = pred_ok[c]
        # Which blob holds each predicted marker (nearest blob whose disk contains it).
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
            if known and poi_area[c][blob_of[m]] > area_ratio * w.sum():
                continue  # the blob holds a marker nobody named: it cannot be split
            mean_pred = (w[:, None] * pred[members]).sum(0) / w.sum()
            out[c, m] = pred[m] + (poi_xy[c][blob_of[m]] - mean_pred)
    return out


def coincident_markers(
    projected: np.ndarray, valid: np.ndarray, tolerance_px: float
) -> list[tuple[int, int]]:
    """Pairs of reconstructed markers that are the same point: ``projected``
    ``(C, M, 2)`` px of each marker's 3D point, ``valid`` ``(M,)``; two markers
    coincide when they reproject within ``tolerance_px`` of each other in every
    camera that sees both (and at least two do). Two labels on one point mean one
    of them is on the wrong marker."""
    pairs = _kernels().coincident_markers(
        np.ascontiguousarray(projected, np.float64),
        np.ascontiguousarray(valid, np.bool_),
        float(tolerance_px),
    )
    return [(int(a), int(b)) for a, b in pairs]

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
    if not len(poi_xy):
        return np.full((*np.shape(wanted), 2), np.nan)
    # One compiled pass (pipeline/capture/_kernels.py) over every camera's POIs,
    # stacked: rows start[c]:start[c + 1] are camera c's.
    start = np.zeros(len(poi_xy) + 1, np.int64)
    np.cumsum([len(xy) for xy in poi_xy], out=start[1:])
    all_xy = np.concatenate([np.asarray(xy, np.float64).reshape(-1, 2) for xy in poi_xy])
    all_area = np.concatenate([np.asarray(a, np.float64).reshape(-1) for a in poi_area])
    return _kernels().split_merged_blobs(
        np.ascontiguousarray(all_xy),
        np.ascontiguousarray(all_area),
        start,
        np.ascontiguousarray(predicted, np.float64),
        np.ascontiguousarray(area_ref, np.float64),
        np.ascontiguousarray(wanted, np.bool_),
        float(area_ratio),
        MERGE_MARGIN_PX,
    )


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

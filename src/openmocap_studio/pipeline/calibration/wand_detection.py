"""Finding the calibration wand among the POIs of one view.

A K-marker wand (K ≥ 3) is accepted only when exactly K blobs are present, they
are collinear, and their spacing along the line matches the wand's (unequal
spacing tells the ends apart). A 2-marker wand is exactly 2 blobs (the ends
cannot be told apart in one view; the calibrator orders them across views).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from openmocap_studio.pipeline.calibration.params import check_wand_mm


def check_spacing(spacing: Sequence[float] | np.ndarray, source: str = "--wand") -> np.ndarray:
    """``(K,)`` float64 mm wand positions, checked (CalibrationError naming ``source``)."""
    return np.array(check_wand_mm(np.asarray(spacing, np.float64).reshape(-1), source))


def find_wand(
    xy: np.ndarray,
    spacing: np.ndarray,
    *,
    line_tolerance: float = 0.04,
    ratio_tolerance: float = 0.12,
) -> np.ndarray | None:
    """The wand's markers in one view, or None.

    Args:
        xy: ``(N, 2)`` px POI centroids of one image.
        spacing: ``(K,)`` mm marker positions along the wand.
        line_tolerance: largest distance of a blob from the fitted line, as a
            fraction of the wand's image length.
        ratio_tolerance: largest difference between a blob's relative position
            along the wand and the spacing's (perspective shifts it a little).

    Returns:
        ``(K, 2)`` px ordered as ``spacing`` (for K = 2 in image order, unordered),
        or None when the blobs are not exactly one wand.
    """
    p = np.asarray(xy, np.float64).reshape(-1, 2)
    p = p[np.all(np.isfinite(p), axis=1)]
    K = len(spacing)
    if len(p) != K:
        return None
    centred = p - p.mean(axis=0)
    _, _, vt = np.linalg.svd(centred)
    along, across = centred @ vt[0], centred @ vt[1]
    order = np.argsort(along)
    length = along[order[-1]] - along[order[0]]
    if length < 4.0:  # blobs on top of each other: no usable sample
        return None
    if K == 2:
        return p[order]
    if np.max(np.abs(across)) > line_tolerance * length:
        return None
    u = (along[order] - along[order[0]]) / length
    e = (spacing - spacing[0]) / (spacing[-1] - spacing[0])
    dev_fwd = np.max(np.abs(u - e))
    dev_rev = np.max(np.abs(u - (1.0 - e[::-1])))
    if min(dev_fwd, dev_rev) > ratio_tolerance:
        return None
    if abs(dev_fwd - dev_rev) < ratio_tolerance:  # nearly symmetric: ends ambiguous
        return None
    ordered = p[order]
    return ordered if dev_fwd < dev_rev else ordered[::-1]


def collect_wand_points(
    pois: Sequence[Sequence[np.ndarray | None]], spacing: np.ndarray, **tolerances: float
) -> np.ndarray:
    """The wand in every view of every frame.

    Args:
        pois: per camera, per frame, the ``(N, 2)`` px centroids (None: frame dropped).
        spacing: ``(K,)`` mm.

    Returns:
        ``(C, F, K, 2)`` float64 px, NaN where the wand was not found.
    """
    C = len(pois)
    F = max((len(frames) for frames in pois), default=0)
    out = np.full((C, F, len(spacing), 2), np.nan)
    for c, frames in enumerate(pois):
        for f, xy in enumerate(frames):
            if xy is None:
                continue
            wand = find_wand(xy, spacing, **tolerances)
            if wand is not None:
                out[c, f] = wand
    return out

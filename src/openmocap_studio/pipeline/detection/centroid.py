"""Sub-pixel blob centroids with OpenCV labels and numpy (the always-available backend).

The rule, shared with the compiled backend (:mod:`_numba_kernels`), for a blob's
bounding box padded by ``pad`` px:

- weights are ``max(I - background, 0)``, over the blob's own pixels and the free
  ones (below the threshold, not masked): the marker's soft edge below the
  threshold carries most of the sub-pixel information (≈0.01 px RMS at noise σ 3
  against ≈0.11 px for the pixels above the threshold alone);
- pixels of other components are left out, and so are free pixels nearer (L∞,
  within ``pad``) to another component than to this one: a neighbour's soft edge;
- the background is the median of the free pixels on the padded box's outer ring,
  so the noise floor does not pull the centroid to the box centre.
"""

from __future__ import annotations

import cv2
import numpy as np


def _chessboard_distance(targets: np.ndarray) -> np.ndarray:
    """``(h, w)`` bool → int32 L∞ distance of each pixel to the nearest True pixel."""
    src = np.where(targets, 0, 1).astype(np.uint8)
    return cv2.distanceTransform(src, cv2.DIST_C, 3).astype(np.int32)


def weighted_centroids(
    image: np.ndarray,
    labels: np.ndarray,
    stats: np.ndarray,
    keep: np.ndarray,
    mask: np.ndarray | None,
    pad: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Intensity-weighted centroids and peaks of the components ``keep``.

    Args:
        image: ``(H, W)`` uint8.
        labels: ``(H, W)`` int32 component labels, 0 for background (as from
            ``cv2.connectedComponentsWithStats``).
        stats: ``(n_labels, 5)`` int32 ``x, y, w, h, area`` per label.
        keep: ``(K,)`` int labels to measure.
        mask: ``(H, W)`` bool, True where pixels are ignored, or None.
        pad: box padding, px.

    Returns:
        ``(K, 2)`` float64 ``(x, y)`` px (pixel centres at integers) and ``(K,)``
        float64 the brightest pixel of each blob.
    """
    h, w = image.shape
    out = np.empty((len(keep), 2), np.float64)
    peak = np.empty(len(keep), np.float64)
    for i, k in enumerate(keep):
        bx, by, bw, bh = (int(v) for v in stats[k, :4])
        x0, y0 = max(bx - pad, 0), max(by - pad, 0)
        x1, y1 = min(bx + bw - 1 + pad, w - 1), min(by + bh - 1 + pad, h - 1)
        ex0, ey0 = max(x0 - pad, 0), max(y0 - pad, 0)
        ex1, ey1 = min(x1 + pad, w - 1), min(y1 + pad, h - 1)
        lab = labels[ey0 : ey1 + 1, ex0 : ex1 + 1]
        own = lab == k
        free = lab == 0
        if mask is not None:
            free &= ~mask[ey0 : ey1 + 1, ex0 : ex1 + 1]
        other = (lab != 0) & ~own
        if other.any():
            d_own = _chessboard_distance(own)
            d_oth = _chessboard_distance(other)
            free &= ~((d_oth <= pad) & (d_oth < d_own))
        # Crop the patch to the padded box.
        sl = (slice(y0 - ey0, y1 - ey0 + 1), slice(x0 - ex0, x1 - ex0 + 1))
        own, free = own[sl], free[sl]
        values = image[y0 : y1 + 1, x0 : x1 + 1].astype(np.float64)
        peak[i] = values[own].max()
        ring = np.ones(values.shape, bool)
        ring[1:-1, 1:-1] = False
        ring_values = values[ring & free]
        background = float(np.median(ring_values)) if ring_values.size else 0.0
        weight = np.where(own | free, values - background, 0.0)
        np.maximum(weight, 0.0, out=weight)
        total = weight.sum()
        if total <= 0.0:  # flat box: the plain mean of the blob's pixels
            weight = own.astype(np.float64)
            total = weight.sum()
        out[i, 0] = x0 + float(weight.sum(axis=0) @ np.arange(x1 - x0 + 1)) / total
        out[i, 1] = y0 + float(weight.sum(axis=1) @ np.arange(y1 - y0 + 1)) / total
    return out, peak

"""Quality figures shared by the calibrators: coverage, reprojection RMS, spread checks."""

from __future__ import annotations

import numpy as np

#: Default grid for image coverage: 8 x 6 cells (about 80 px square at 640x480).
COVERAGE_GRID = (8, 6)


def coverage_map(
    points: np.ndarray, width: int, height: int, grid: tuple[int, int] = COVERAGE_GRID
) -> np.ndarray:
    """Sample counts per image cell.

    Args:
        points: ``(N, 2)`` px, NaN rows ignored.
        width, height: image size px.
        grid: cells across and down.

    Returns:
        ``(grid[1], grid[0])`` int counts (rows = image y), for the dialog's
        coverage picture.
    """
    p = np.asarray(points, np.float64).reshape(-1, 2)
    p = p[np.all(np.isfinite(p), axis=1)]
    gx, gy = grid
    ix = np.clip(((p[:, 0] + 0.5) * gx / width).astype(int), 0, gx - 1)
    iy = np.clip(((p[:, 1] + 0.5) * gy / height).astype(int), 0, gy - 1)
    counts = np.zeros((gy, gx), np.int64)
    np.add.at(counts, (iy, ix), 1)
    return counts


def image_coverage(
    points: np.ndarray, width: int, height: int, grid: tuple[int, int] = COVERAGE_GRID
) -> float:
    """Fraction (0..1) of the grid's cells holding at least one of ``points`` ``(N, 2)`` px."""
    counts = coverage_map(points, width, height, grid)
    return float(np.count_nonzero(counts) / counts.size)


def empty_region(points: np.ndarray, width: int, height: int) -> str:
    """Where in the image samples are missing, in words ("left", "top-right", ...),
    from the 3x3 cells with no sample; "" when every third of the image has some."""
    counts = coverage_map(points, width, height, (3, 3))
    names = [
        ["top-left", "top", "top-right"],
        ["left", "centre", "right"],
        ["bottom-left", "bottom", "bottom-right"],
    ]
    empty = [names[r][c] for r in range(3) for c in range(3) if counts[r, c] == 0]
    return ", ".join(empty)


def rms(errors: np.ndarray) -> float:
    """RMS of Euclidean errors ``(N,)`` (or of residual vectors ``(N, 2)``), NaN ignored."""
    e = np.asarray(errors, np.float64)
    if e.ndim > 1:
        e = np.linalg.norm(e, axis=-1)
    e = e[np.isfinite(e)]
    return float(np.sqrt(np.mean(e * e))) if len(e) else float("nan")


def planarity(points: np.ndarray) -> float:
    """Thickness of a 3D point cloud ``(N, 3)``: smallest over largest principal
    standard deviation (0 for points on one plane, about 1 for a ball)."""
    p = np.asarray(points, np.float64).reshape(-1, 3)
    p = p[np.all(np.isfinite(p), axis=1)]
    if len(p) < 4:
        return 0.0
    s = np.linalg.svd(p - p.mean(axis=0), compute_uv=False)
    return float(s[-1] / s[0]) if s[0] > 0 else 0.0

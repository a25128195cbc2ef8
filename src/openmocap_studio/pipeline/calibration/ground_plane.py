"""Ground plane from an L-frame take: origin at the corner on the floor, Z up (spec §5).

The L-frame's markers (default (0,0,0), (400,0,0), (0,200,0) mm, centres
``floor_offset_mm`` above the floor) are found in every camera of a static take,
matched across cameras by triangulation, matched to the layout by their
distances, and a rigid transform (Kabsch, no scale) moves the calibration's
world onto the L-frame's.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from openmocap_studio.model.calibration import Calibration
from openmocap_studio.model.camera_model import CameraModel
from openmocap_studio.pipeline.calibration.base import CalibrationError
from openmocap_studio.pipeline.calibration.geometry import kabsch
from openmocap_studio.pipeline.calibration.params import DEFAULT_LFRAME_MM
from openmocap_studio.pipeline.reconstruction.triangulation import (
    normalize_points,
    poses_of,
    triangulate_dlt,
)

#: Spec §5 default layout, mm: ``(3, 3)``.
LFRAME_MM = np.array(DEFAULT_LFRAME_MM)


def static_points(frames: Sequence[np.ndarray | None], n_markers: int) -> np.ndarray | None:
    """One camera's view of a static object: the median position of each blob over
    the frames that show exactly ``n_markers`` blobs, matched to the first such
    frame by nearest neighbour. ``frames``: per frame ``(N, 2)`` px. → ``(M, 2)`` or None."""
    ref, stack = None, []
    for xy in frames:
        if xy is None or len(xy) != n_markers:
            continue
        xy = np.asarray(xy, np.float64)
        if ref is None:
            ref = xy
        order = np.argmin(np.linalg.norm(ref[:, None] - xy[None], axis=2), axis=1)
        if len(set(order.tolist())) == n_markers:
            stack.append(xy[order])
    return None if not stack else np.median(np.stack(stack), axis=0)


def _match_views(calibration: Calibration, views: list[np.ndarray | None]) -> np.ndarray:
    """Unordered blobs per camera → ``(C, M, 2)`` px in one marker order (NaN: not
    seen), by the permutation of each camera that triangulates best with the
    reference camera (the first that sees them)."""
    cams = list(calibration.cameras)
    have = [c for c, v in enumerate(views) if v is not None]
    if len(have) < 2:
        raise CalibrationError(
            "the L-frame was seen by fewer than 2 cameras: show the whole L-frame, "
            "alone on the floor, to at least two cameras"
        )
    M = len(views[have[0]])  # type: ignore[arg-type]
    out = np.full((len(cams), M, 2), np.nan)
    ref = have[0]
    out[ref] = views[ref]
    for c in have[1:]:
        best, best_err = None, np.inf
        for perm in itertools.permutations(range(M)):
            pair = np.stack([out[ref], np.asarray(views[c])[list(perm)]])
            sub = [cams[ref], cams[c]]
            X = triangulate_dlt(normalize_points(sub, pair), poses_of(sub))
            err = np.nanmean(
                [
                    np.linalg.norm(cam.project(X) - p, axis=1)
                    for cam, p in zip(sub, pair, strict=True)
                ]
            )
            if err < best_err:
                best, best_err = perm, err
        out[c] = np.asarray(views[c])[list(best)]  # type: ignore[arg-type]
    return out


def align_to_lframe(
    calibration: Calibration,
    views: list[np.ndarray | None],
    layout_mm: np.ndarray = LFRAME_MM,
    floor_offset_mm: float = 0.0,
    tolerance_mm: float = 15.0,
) -> tuple[Calibration, float]:
    """Move the calibration's world onto the L-frame's.

    Args:
        calibration: cameras in any common metric frame (mm).
        views: per camera the L-frame blobs ``(M, 2)`` px in any order, or None.
        layout_mm: ``(M, 3)`` marker positions in the L-frame's axes (on the floor).
        floor_offset_mm: marker centres' height above the floor.
        tolerance_mm: largest RMS misfit of the layout before it is an error.

    Returns:
        The aligned calibration (Z up, origin at the corner on the floor) and the
        RMS layout misfit mm.
    """
    layout = np.asarray(layout_mm, np.float64) + np.array([0.0, 0.0, float(floor_offset_mm)])
    if any(v is not None and len(v) != len(layout) for v in views):
        raise CalibrationError(f"every L-frame view needs exactly {len(layout)} markers")
    px = _match_views(calibration, views)
    X = triangulate_dlt(normalize_points(calibration.cameras, px), poses_of(calibration.cameras))
    if not np.all(np.isfinite(X)):
        raise CalibrationError("could not triangulate the L-frame: show it to two cameras")
    best = None
    for perm in itertools.permutations(range(len(layout))):
        A, b = kabsch(X[list(perm)], layout)
        misfit = float(np.sqrt(np.mean(np.sum((X[list(perm)] @ A.T + b - layout) ** 2, axis=1))))
        if best is None or misfit < best[0]:
            best = (misfit, A, b)
    misfit, A, b = best  # type: ignore[misc]
    if misfit > tolerance_mm:
        raise CalibrationError(
            f"the L-frame markers do not match the layout (misfit {misfit:.1f} mm): check "
            "--lframe and that only the L-frame is visible"
        )
    cams = []
    for cam in calibration.cameras:
        # X_new = A X_old + b  →  x_cam = R A^T (X_new - b) + t
        R = cam.R @ A.T
        cams.append(CameraModel(cam.id, cam.width, cam.height, cam.K, cam.dist, R, cam.t - R @ b))
    extra = dict(calibration.extra)
    extra["lframe_misfit_mm"] = misfit
    return replace(calibration, cameras=tuple(cams), extra=extra), misfit

"""Spread a name seen in one camera to the others, through epipolar geometry.

A marker the user named in one view only (it was hidden or merged with another
blob in the others at the click), or that only one tracker still holds, has no
3D position, so the 3D → 2D hints cannot name it in the other cameras. Here its
single 2D point is paired with every *unlabelled* POI of each other camera: a
pair whose triangulation reprojects within tolerance in both views is a
candidate, and a candidate counts the other cameras where an unlabelled POI sits
at its reprojection. The candidate seen by the most views wins when it is unique
and confirmed by a third view (two views agree with any point of an epipolar
line, so a two-camera rig never spreads names: click them in both). Anything
ambiguous is left alone: a label that is not spread costs a few frames, a wrong
one costs a swap.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from openmocap_studio.model.calibration import Calibration
from openmocap_studio.pipeline.reconstruction.triangulation import CameraArrays


@dataclass(frozen=True)
class PropagatedLabel:
    """A marker placed from one view: its 3D point, the POI it was given in each
    camera (``{camera index: (x, y) px}``, the source view included) and that POI's
    index in the camera's free POIs (``poi_index``, -1 for the source view)."""

    marker: int
    xyz: np.ndarray
    views: dict[int, tuple[float, float]]
    poi_index: dict[int, int]


def propagate_single_view_labels(
    calibration: Calibration,
    arrays: CameraArrays,
    points_px: np.ndarray,
    free_px: Sequence[np.ndarray],
    markers: Sequence[int],
    tolerance_px: float,
) -> list[PropagatedLabel]:
    """Place ``markers`` that have a 2D point in exactly one camera.

    Args:
        points_px: ``(C, M, 2)`` distorted px, NaN where camera c has no point for m.
        free_px: per camera, ``(K_c, 2)`` px of the POIs no label holds.
        markers: indices m to try (each must have exactly one finite view).
        tolerance_px: reprojection residual allowed in every view.
    Returns the markers that could be placed without ambiguity; a POI is given to
    at most one marker.
    """
    n_cams = len(calibration)
    taken: list[set[int]] = [set() for _ in range(n_cams)]
    placed: list[PropagatedLabel] = []
    for m in markers:
        seen = np.flatnonzero(np.all(np.isfinite(points_px[:, m]), axis=1))
        if len(seen) != 1:
            continue
        source = int(seen[0])
        best = find_point_through(
            arrays, points_px[source, m], source, free_px, taken, tolerance_px
        )
        if best is None:
            continue
        xyz, views = best
        if len(views) < 3:
            continue  # two views agree along a whole epipolar line: not evidence
        for c, k in views.items():
            if c != source:
                taken[c].add(k)
        placed.append(
            PropagatedLabel(
                m,
                xyz,
                {
                    c: (float(free_px[c][k, 0]), float(free_px[c][k, 1]))
                    if c != source
                    else (float(points_px[source, m, 0]), float(points_px[source, m, 1]))
                    for c, k in views.items()
                },
                dict(views),
            )
        )
    return placed


def find_point_through(
    arrays: CameraArrays,
    source_px: np.ndarray,
    source: int,
    free_px: Sequence[np.ndarray],
    taken: Sequence[set[int]],
    tolerance_px: float,
) -> tuple[np.ndarray, dict[int, int]] | None:
    """The unique best-supported 3D point through ``source_px`` (2,) of camera
    ``source``, made of free POIs (``free_px[c]`` ``(N_c, 2)``, minus the indices in
    ``taken[c]``) of the other cameras: ``(xyz (3,), {camera: POI index})`` with -1
    for the source view, or None when there is none or two points tie."""
    n_cams = len(arrays)
    candidates: list[tuple[np.ndarray, dict[int, int]]] = []
    for c2 in range(n_cams):
        if c2 == source or len(free_px[c2]) == 0:
            continue
        free = free_px[c2]
        k_count = len(free)
        points = np.full((n_cams, k_count, 2), np.nan)
        points[source] = source_px
        points[c2] = free
        xyz = arrays.triangulate(arrays.normalize(points))  # (K, 3), NaN with < 2 views
        projected = arrays.project(xyz)  # (C, K, 2)
        err_source = np.linalg.norm(projected[source] - source_px, axis=1)
        err_c2 = np.linalg.norm(projected[c2] - free, axis=1)
        with np.errstate(invalid="ignore"):
            ok = (err_source < tolerance_px) & (err_c2 < tolerance_px)
        for k in np.flatnonzero(ok):
            if k in taken[c2]:
                continue
            views = {source: -1, c2: int(k)}
            for c3 in range(n_cams):
                if c3 in views or len(free_px[c3]) == 0:
                    continue
                d = np.linalg.norm(free_px[c3] - projected[c3, k], axis=1)
                j = int(np.argmin(d))
                if d[j] < tolerance_px and j not in taken[c3]:
                    views[c3] = j
            candidates.append((xyz[k], views))
    if not candidates:
        return None
    # The same marker found through different second cameras is one candidate.
    most = max(len(v) for _, v in candidates)
    top = [(x, v) for x, v in candidates if len(v) == most]
    xyz, views = top[0]
    # With two views only, every other epipolar match must be the same point too.
    rivals = top if most > 2 else candidates
    if any(not _same_point(arrays, xyz, x, tolerance_px) for x, _ in rivals):
        return None  # two different points explain the view equally well
    # Re-triangulate from every view that agrees.
    points = np.full((n_cams, 1, 2), np.nan)
    for c, k in views.items():
        points[c, 0] = source_px if k < 0 else free_px[c][k]
    refined = arrays.triangulate(arrays.normalize(points))[0]
    if np.all(np.isfinite(refined)):
        xyz = refined
    return xyz, views


def _same_point(arrays: CameraArrays, a: np.ndarray, b: np.ndarray, tolerance_px: float) -> bool:
    """Two 3D points are one marker when they reproject within tolerance in every
    camera that sees both (unit-free: works for "unitless" calibrations)."""
    d = np.linalg.norm(arrays.project(a[None])[:, 0] - arrays.project(b[None])[:, 0], axis=1)
    d = d[np.isfinite(d)]
    return bool(len(d) and np.all(d < tolerance_px))

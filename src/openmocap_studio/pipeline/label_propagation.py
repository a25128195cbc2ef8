"""Spread a name seen in one camera to the others, through epipolar geometry.

A marker the user named in one view only (it was hidden or merged with another
blob in the others at the click), or that only one tracker still holds, has no
3D position, so the 3D → 2D hints cannot name it in the other cameras. Here its
single 2D point is paired with every *unlabelled* POI of each other camera: a
pair whose triangulation reprojects within tolerance in both views is a
candidate, and a candidate counts the other cameras where an unlabelled POI sits
at its reprojection. The candidate seen by the most views wins when it is unique
and confirmed by a third view. Two views agree with any point of an epipolar
line, so a pair alone is not evidence; it is taken only when it is the one
point the source ray meets in every other camera, and every further camera that
should see it shows a blob there (a merged or labelled one: a marker inside a
cluster is a lone blob in two views only, and a wrong pairing, a "ghost",
lands on empty background elsewhere) and at least one does. Three rays or more
can meet at a ghost too where markers cluster (a toe's ray and its neighbours'
lone blobs in two other views): such a point is refused when most of the
cameras left show nothing where it lands. So a two-camera rig never spreads
names: click them in both. Anything ambiguous is left alone: a
label that is not spread costs a few frames, a wrong one costs a swap.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from openmocap_studio.model.calibration import Calibration
from openmocap_studio.pipeline.reconstruction.triangulation import CameraArrays, pixel_distances
from openmocap_studio.pipeline.reconstruction.view_evidence import (
    Blobs,
    borne_out,
    evidence,
    refuted,
)

#: ``lone(c, k, xyz)``: ``(K,)`` bool, free POIs ``k`` ``(K,)`` of camera ``c`` are each
#: one marker's blob for a marker at ``xyz`` ``(K, 3)`` (not two merged): only such
#: a POI may stand for a view of the spread point.
LoneBlobs = Callable[[int, np.ndarray, np.ndarray], np.ndarray]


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
    lone: LoneBlobs | None = None,
    blobs: Sequence[Blobs] | None = None,
) -> list[PropagatedLabel]:
    """Place ``markers`` that have a 2D point in exactly one camera.

    Args:
        points_px: ``(C, M, 2)`` distorted px, NaN where camera c has no point for m.
        free_px: per camera, ``(K_c, 2)`` px of the POIs no label holds.
        markers: indices m to try (each must have exactly one finite view).
        tolerance_px: reprojection residual allowed in every view.
        lone: :data:`LoneBlobs`; None: every free POI may be a view.
        blobs: per camera, every POI (labelled ones too): with it, a point of two
            views is placed when the other cameras bear it out
            (:func:`borne_out`); None: three views are needed.
    Returns the markers that could be placed without ambiguity; a POI is given to
    at most one marker.
    """
    n_cams = len(calibration)
    taken: list[set[int]] = [set() for _ in range(n_cams)]
    placed: list[PropagatedLabel] = []
    # Every marker pairs with the same free POIs: undistort them once.
    free_norm = normalize_free(arrays, free_px)
    for m in markers:
        seen = np.flatnonzero(np.isfinite(points_px[:, m]).all(axis=1))
        if len(seen) != 1:
            continue
        source = int(seen[0])
        best = find_point_through(
            arrays,
            points_px[source, m],
            source,
            free_px,
            taken,
            tolerance_px,
            free_norm,
            lone,
            blobs,
        )
        if best is None:
            continue
        xyz, views = best
        if len(views) < 2:
            continue
        if len(views) == 2 and (
            blobs is None or not borne_out(arrays, xyz, views, blobs, tolerance_px)
        ):
            continue  # two views agree along a whole epipolar line: not evidence alone
        if (
            len(views) > 2
            and blobs is not None
            and refuted(arrays, xyz, views, blobs, tolerance_px)
        ):
            continue  # three rays through a toe cluster can meet at a ghost too
        for c, k in views.items():
            if c != source:
                taken[c].add(k)
        placed.append(_placed(m, xyz, views, points_px, free_px))
    return placed


def confirm_two_view_labels(
    arrays: CameraArrays,
    points_px: np.ndarray,
    free_px: Sequence[np.ndarray],
    markers: Sequence[int],
    tolerance_px: float,
    lone: LoneBlobs | None = None,
) -> list[PropagatedLabel]:
    """Give ``markers`` held in exactly two cameras a third view, or more.

    A marker that was lost comes back only where three views agree; one that two
    trackers found again, with no third camera naming it, would stay lost
    forever. Its two views are triangulated; where they agree (within
    ``tolerance_px`` in both), each other camera's free POIs (``free_px[c]``
    ``(K_c, 2)`` px) are searched at its reprojection: a camera with exactly one
    free lone POI there (:data:`LoneBlobs`) gives it that view, a camera with two
    is left out (ambiguous). ``points_px``: ``(C, M, 2)`` distorted px, NaN where
    camera c has no point for m. Returns the markers given at least one new view
    (their ``views`` hold the two held ones with ``poi_index`` -1); a POI is
    given to at most one marker.
    """
    n_cams = len(arrays)
    taken: list[set[int]] = [set() for _ in range(n_cams)]
    placed: list[PropagatedLabel] = []
    for m in markers:
        held = np.flatnonzero(np.isfinite(points_px[:, m]).all(axis=1))
        if len(held) != 2:
            continue
        probe = np.full((n_cams, 1, 2), np.nan)
        probe[held, 0] = points_px[held, m]
        xyz = arrays.triangulate(arrays.normalize(probe))[0]
        projected = arrays.project(xyz[None])[:, 0]  # (C, 2)
        if not np.all(pixel_distances(projected[held], points_px[held, m]) < tolerance_px):
            continue  # the two views are not one marker
        views: dict[int, int] = {int(c): -1 for c in held}
        for c in range(n_cams):
            if c in views or not len(free_px[c]) or not np.isfinite(projected[c]).all():
                continue
            near = np.flatnonzero(pixel_distances(free_px[c], projected[c]) < tolerance_px)
            if lone is not None and len(near):
                near = near[lone(c, near, np.repeat(xyz[None], len(near), axis=0))]
            near = np.array([k for k in near.tolist() if k not in taken[c]], np.int64)
            if len(near) == 1:
                views[c] = int(near[0])
        if len(views) < 3:
            continue
        norm = np.full((n_cams, 1, 2), np.nan)
        for c, k in views.items():
            norm[c, 0] = points_px[c, m] if k < 0 else free_px[c][k]
        refined = arrays.triangulate(arrays.normalize(norm))[0]
        if np.isfinite(refined).all():
            xyz = refined
        for c, k in views.items():
            if k >= 0:
                taken[c].add(k)
        placed.append(_placed(m, xyz, views, points_px, free_px))
    return placed


def _placed(
    m: int,
    xyz: np.ndarray,
    views: dict[int, int],
    points_px: np.ndarray,
    free_px: Sequence[np.ndarray],
) -> PropagatedLabel:
    """Marker ``m`` placed at ``xyz`` from ``views`` ``{camera: free POI index}``,
    -1 for a camera's own point of ``m`` in ``points_px`` ``(C, M, 2)``."""
    px = {
        c: points_px[c, m] if k < 0 else free_px[c][k]  # (2,) px
        for c, k in views.items()
    }
    return PropagatedLabel(
        m, xyz, {c: (float(xy[0]), float(xy[1])) for c, xy in px.items()}, dict(views)
    )


def normalize_free(arrays: CameraArrays, free_px: Sequence[np.ndarray]) -> list[np.ndarray]:
    """Each camera's free POIs ``(N_c, 2)`` px undistorted to normalized coordinates
    (:meth:`CameraArrays.normalize`, one call for every camera: a point's numbers do
    not depend on the others undistorted with it)."""
    counts = [len(f) for f in free_px]
    padded = np.full((len(arrays), max(counts, default=0), 2), np.nan)
    for c, f in enumerate(free_px):
        padded[c, : counts[c]] = f
    norm = arrays.normalize(padded)
    return [norm[c, :n] for c, n in enumerate(counts)]


def find_point_through(
    arrays: CameraArrays,
    source_px: np.ndarray,
    source: int,
    free_px: Sequence[np.ndarray],
    taken: Sequence[set[int]],
    tolerance_px: float,
    free_norm: Sequence[np.ndarray] | None = None,
    lone: LoneBlobs | None = None,
    blobs: Sequence[Blobs] | None = None,
) -> tuple[np.ndarray, dict[int, int]] | None:
    """The unique best-supported 3D point through ``source_px`` (2,) of camera
    ``source``, made of free POIs (``free_px[c]`` ``(N_c, 2)``, minus the indices in
    ``taken[c]``) of the other cameras: ``(xyz (3,), {camera: POI index})`` with -1
    for the source view, or None when there is none or two points tie.
    ``free_norm``: :func:`normalize_free` of ``free_px``, when the caller has it;
    ``lone``: :data:`LoneBlobs` (a merged blob sits near the rays of both its
    markers, so it would confirm either; None: every free POI may be a view);
    ``blobs``: every camera's POIs: two-view points that tie are settled when the
    other cameras bear out one and refute every other (:func:`evidence`)."""
    n_cams = len(arrays)
    if free_norm is None:
        free_norm = normalize_free(arrays, free_px)
    probe = np.full((n_cams, 1, 2), np.nan)
    probe[source, 0] = source_px
    source_norm = arrays.normalize(probe)[source, 0]
    candidates: list[tuple[np.ndarray, dict[int, int]]] = []
    for c2 in range(n_cams):
        if c2 == source or len(free_px[c2]) == 0:
            continue
        free = free_px[c2]
        k_count = len(free)
        norm = np.full((n_cams, k_count, 2), np.nan)
        norm[source] = source_norm
        norm[c2] = free_norm[c2]
        xyz = arrays.triangulate(norm)  # (K, 3), NaN with < 2 views
        projected = arrays.project(xyz)  # (C, K, 2)
        err_source = pixel_distances(projected[source], source_px)
        err_c2 = pixel_distances(projected[c2], free)
        with np.errstate(invalid="ignore"):
            ok = np.flatnonzero((err_source < tolerance_px) & (err_c2 < tolerance_px))
        if lone is not None and len(ok):
            ok = ok[lone(c2, ok, xyz[ok])]
        if not len(ok):
            continue
        # Each candidate's nearest free POI in every other camera, all at once.
        nearest: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        for c3 in range(n_cams):
            if c3 in (source, c2) or len(free_px[c3]) == 0:
                continue
            d = pixel_distances(free_px[c3][None, :, :], projected[c3, ok][:, None, :])
            j = np.argmin(d, axis=1)  # (K,)
            dj = d[np.arange(len(ok)), j]
            if lone is not None:
                dj = np.where(lone(c3, j, xyz[ok]), dj, np.inf)
            nearest[c3] = (j, dj)
        for i, k in enumerate(ok.tolist()):
            if k in taken[c2]:
                continue
            views = {source: -1, c2: k}
            for c3, (js, ds) in nearest.items():
                j = int(js[i])
                if ds[i] < tolerance_px and j not in taken[c3]:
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
        settled = _settled(arrays, rivals, blobs, tolerance_px) if most == 2 else None
        if settled is None:
            return None  # two different points explain the view equally well
        xyz, views = settled
    # Re-triangulate from every view that agrees.
    norm = np.full((n_cams, 1, 2), np.nan)
    for c, k in views.items():
        norm[c, 0] = source_norm if k < 0 else free_norm[c][k]
    refined = arrays.triangulate(norm)[0]
    if np.isfinite(refined).all():
        xyz = refined
    return xyz, views


def _settled(
    arrays: CameraArrays,
    rivals: Sequence[tuple[np.ndarray, dict[int, int]]],
    blobs: Sequence[Blobs] | None,
    tolerance_px: float,
) -> tuple[np.ndarray, dict[int, int]] | None:
    """The one of two-view ``rivals`` (``(xyz, views)``) that the other cameras bear
    out (a blob where it lands in one at least, none without) while each other
    point lands on background somewhere; None when ``blobs`` is None or there is
    not exactly one such. A toe's ray in one camera meets a lone blob in a second
    and, at another depth, the merged blob of a third: from the others, the wrong
    depth lands where nothing is."""
    if blobs is None:
        return None
    verdicts = [evidence(arrays, x, v, blobs, tolerance_px) for x, v in rivals]
    upheld = [i for i, (support, against) in enumerate(verdicts) if support and not against]
    if not upheld:
        return None
    first = rivals[upheld[0]][0]
    if any(not _same_point(arrays, first, rivals[i][0], tolerance_px) for i in upheld):
        return None
    for (x, _), (_, against) in zip(rivals, verdicts, strict=True):
        if not _same_point(arrays, first, x, tolerance_px) and against == 0:
            return None  # a rival nothing refutes
    return rivals[upheld[0]]


def _same_point(arrays: CameraArrays, a: np.ndarray, b: np.ndarray, tolerance_px: float) -> bool:
    """Two 3D points are one marker when they reproject within tolerance in every
    camera that sees both (unit-free: works for "unitless" calibrations)."""
    d = pixel_distances(arrays.project(a[None])[:, 0], arrays.project(b[None])[:, 0])
    d = d[np.isfinite(d)]
    return bool(len(d) and np.all(d < tolerance_px))

"""Linear-eigen reconstruction from all the cameras that see a marker, with a
consensus search that drops the views that disagree (a swapped or wrong 2D label).

Per frame: undistort every 2D point to normalized coordinates, triangulate each
marker from all its views in one batched linear-eigen solve, reproject into every
camera. Markers whose views all agree within ``tolerance_px`` are done (the common
case: no Python loop over markers). The others get a vectorised consensus search:
a two-view solution from every camera pair, the pair whose point the most cameras
agree with (ties: lowest total residual) gives the inliers, and the marker is
re-triangulated from its inliers until the inlier set is stable. The views left
out are ``rejected`` so the pipeline can repair that camera's 2D label from the
reprojection. Without a majority (two views that disagree, or two groups of
views as large as each other that see different points) the marker is NaN:
never a wrong point.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from openmocap_studio.errors import InputError
from openmocap_studio.model.calibration import Calibration
from openmocap_studio.model.reconstruction import Reconstruction
from openmocap_studio.pipeline.reconstruction.base import RECONSTRUCTORS, AbstractReconstructor
from openmocap_studio.pipeline.reconstruction.triangulation import CameraArrays, pixel_distances

_SOURCE = "linear-eigen"
# Re-triangulate-from-inliers rounds of the consensus search; it is stable after
# 1-2 in practice, the cap only stops an inlier set that oscillates.
_MAX_REFINE = 10
# Calibrations whose stacked camera arrays are kept (live capture uses one).
_CACHE_SIZE = 4


@dataclasses.dataclass(frozen=True)
class LinearEigenParams:
    """Parameters of :class:`LinearEigenReconstructor`.

    Attributes:
        tolerance_px: a view whose reprojection error exceeds this (distorted px) is
            an outlier for that marker.
        min_cameras: fewest agreeing views for a marker to be reconstructed (>= 2).
    """

    tolerance_px: float = 2.0
    min_cameras: int = 2

    def __post_init__(self) -> None:
        tol = self.tolerance_px
        if isinstance(tol, bool) or not isinstance(tol, (int, float)) or not math.isfinite(tol):
            raise InputError(f"tolerance_px must be a finite number, got {tol!r}", _SOURCE)
        if tol <= 0:
            raise InputError(f"tolerance_px must be > 0 px, got {tol!r}", _SOURCE)
        n = self.min_cameras
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 2:
            raise InputError(f"min_cameras must be an integer >= 2, got {n!r}", _SOURCE)
        object.__setattr__(self, "tolerance_px", float(tol))
        object.__setattr__(self, "min_cameras", int(n))


@RECONSTRUCTORS.register("linear-eigen")
class LinearEigenReconstructor(AbstractReconstructor):
    """All-camera linear-eigen triangulation with a per-marker consensus over
    camera pairs to reject disagreeing views (see the module docstring)."""

    Params = LinearEigenParams
    params: LinearEigenParams

    def __init__(self, params: Any = None, **overrides: Any) -> None:
        super().__init__(params, **overrides)
        # id(calibration) -> (calibration, arrays): the calibration is immutable;
        # holding it keeps its id from being reused while cached.
        self._cache: dict[int, tuple[Calibration, CameraArrays, np.ndarray | None]] = {}

    def _rig(self, calibration: Calibration) -> tuple[CameraArrays, np.ndarray | None]:
        """Stacked camera arrays and per-view weights ``(C, 1)`` of a calibration (None
        when all the cameras have the same focal length: equal weights)."""
        entry = self._cache.get(id(calibration))
        if entry is None or entry[0] is not calibration:
            arrays = CameraArrays(calibration.cameras)
            # Normalized-coordinate errors are px / f: a longer lens is more precise.
            f = arrays.focal_px
            equal = len(f) == 0 or np.allclose(f, f[0], rtol=1e-9)
            weights = None if equal else (f / f.mean())[:, None]
            if len(self._cache) >= _CACHE_SIZE:
                self._cache.pop(next(iter(self._cache)))
            entry = (calibration, arrays, weights)
            self._cache[id(calibration)] = entry
        return entry[1], entry[2]

    def reconstruct(
        self,
        points_2d: np.ndarray,
        calibration: Calibration,
        names: Sequence[str],
        index: int = 0,
        time_s: float = 0.0,
    ) -> Reconstruction:
        """``points_2d`` ``(C, M, 2)`` float64 distorted px, NaN-missing, cameras in
        ``calibration.cameras`` order, markers in ``names`` order → Reconstruction
        (``xyz`` ``(M, 3)`` calibration units, ``residual_px`` ``(M,)`` RMS over the
        views used, ``used`` / ``rejected`` ``(M, C)``).

        A marker the consensus leaves NaN (its views disagree with no majority, or
        fewer than ``min_cameras`` of them agree) has every view that saw it
        ``rejected``; one seen by fewer than ``min_cameras`` views has none.
        """
        names = tuple(names)
        cams = calibration.cameras
        try:
            pts = np.asarray(points_2d, np.float64)
        except (TypeError, ValueError):
            raise InputError("points_2d is not numeric", _SOURCE) from None
        if pts.shape != (len(cams), len(names), 2):
            raise InputError(
                f"points_2d has shape {pts.shape}, expected (cameras, markers, 2) = "
                f"({len(cams)}, {len(names)}, 2)",
                _SOURCE,
            )
        if np.isinf(pts).any():
            raise InputError("points_2d has infinite values (use NaN for missing)", _SOURCE)
        arrays, weights = self._rig(calibration)
        tol = self.params.tolerance_px
        need = self.params.min_cameras

        norm = arrays.normalize(pts)
        seen = ~np.isnan(norm[:, :, 0])  # (C, M)
        xyz = arrays.triangulate(norm, weights)
        res = pixel_distances(pts, arrays.project(xyz))  # (C, M), NaN where unseen
        n_seen = seen.sum(axis=0)
        # A seen view off by more than the tolerance (or a point behind it, NaN).
        disagree = seen & ~(res <= tol)
        bad = (n_seen >= need) & (np.isnan(xyz[:, 0]) | disagree.any(axis=0))
        used = seen & ~np.isnan(xyz[:, 0])
        rejected = np.zeros_like(seen)
        if bad.any():
            b = np.flatnonzero(bad)
            xyz[b], res[:, b], used[:, b] = self._consensus(
                arrays, weights, pts[:, b], norm[:, b], seen[:, b]
            )
            rejected[:, b] = seen[:, b] & ~used[:, b]

        n_used = used.sum(axis=0)
        keep = n_used >= need
        xyz[~keep] = np.nan
        used[:, ~keep] = False
        sq = np.where(used, res, 0.0)
        residual = np.full(len(names), np.nan)
        residual[keep] = np.sqrt(np.einsum("cm,cm->m", sq, sq)[keep] / n_used[keep])
        return Reconstruction(
            index=int(index),
            time_s=float(time_s),
            names=names,
            xyz=xyz,
            residual_px=residual,
            camera_ids=tuple(c.id for c in cams),
            used=used.T,
            rejected=rejected.T,
        )

    def _consensus(
        self,
        arrays: CameraArrays,
        weights: np.ndarray | None,
        pts: np.ndarray,
        norm: np.ndarray,
        seen: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Largest-consensus solution of K markers: ``pts`` ``(C, K, 2)`` px, ``norm``
        the same normalized, ``seen`` ``(C, K)`` → xyz ``(K, 3)`` (NaN without a
        consensus of ``min_cameras``), residuals ``(C, K)`` px, inliers ``(C, K)``."""
        tol = self.params.tolerance_px
        need = self.params.min_cameras
        n_cams, k = seen.shape
        # Every pair's two-view point, scored by how many views agree with it.
        # (Approximate points for pairs that disagree: they are only scored, and the
        # marker is re-triangulated exactly from the inliers.)
        cand = arrays.triangulate_pairs(norm, weights=weights, exact=False)  # (P, K, 3)
        n_pairs = len(cand)
        proj = arrays.project(cand.reshape(-1, 3)).reshape(n_cams, n_pairs, k, 2)
        res = pixel_distances(pts[:, None], proj)  # (C, P, K)
        inl = seen[:, None] & (res <= tol)
        count = inl.sum(axis=0)  # (P, K)
        cost = np.where(inl, res, 0.0).sum(axis=0)
        best = count.max(axis=0)
        top = count == best
        pick = np.argmin(np.where(top, cost, np.inf), axis=0)  # (K,)
        mask = inl[:, pick, np.arange(k)]  # (C, K)
        # No majority: another hypothesis as large shares fewer than 2 views with the
        # chosen one, i.e. it is a different point (two views against two). Picking
        # by residual would be a coin flip between two points: give none.
        shared = np.einsum("cpk,ck->pk", inl.astype(np.intp), mask.astype(np.intp))
        ambiguous = (top & (shared < 2)).any(axis=0)
        mask[:, (best < need) | ambiguous] = False

        for i in range(_MAX_REFINE):
            xyz = arrays.triangulate(norm, mask if weights is None else weights * mask)
            r = pixel_distances(pts, arrays.project(xyz))
            agree = seen & (r <= tol)
            if i == _MAX_REFINE - 1 or np.array_equal(agree, mask):
                break  # xyz and r belong to mask
            mask = agree
        # Kept only when every view used agrees with the final point (the refinement
        # converged, or at least did not leave a disagreeing view in).
        ok = (mask.sum(axis=0) >= need) & ~(mask & ~(r <= tol)).any(axis=0)
        xyz[~ok] = np.nan
        mask[:, ~ok] = False
        return xyz, r, mask

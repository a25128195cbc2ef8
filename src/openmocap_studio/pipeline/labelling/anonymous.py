"""Anonymous 3D reconstruction: every marker the cameras see, named or not.

The POIs of all views are matched across cameras with no labels: each pair of
cameras proposes correspondences on their epipolar lines, each proposal is
triangulated and scored by how many other views have a POI where it projects
(consensus), and the best-supported points are taken greedily, each POI used
once. Points predicted by 3D tracks (``seeds``) are matched first, through their
projections, so that a marker followed over time keeps its views. A point seen
in two views only is a likely ghost (two rays of different markers that happen
to cross): it is kept only when its views have no other epipolar partner, or it
continues a seed, or (given every camera's blobs) the other cameras bear it out
and bear out none of its rivals (reconstruction/view_evidence.py): two markers
side by side, seen apart by two cameras only, pair up both ways, and only the
true pairs land on blobs elsewhere.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from openmocap_studio.pipeline.reconstruction.triangulation import CameraArrays, pixel_distances
from openmocap_studio.pipeline.reconstruction.view_evidence import Blobs, evidence


@dataclass(frozen=True)
class AnonymousPoints:
    """The 3D points of one frame set, with no names.

    Attributes:
        xyz: ``(P, 3)`` float64 in calibration units (mm).
        residual_px: ``(P,)`` RMS reprojection error over the views used.
        views: ``(P, C)`` int64: the POI index used in each camera, -1 none.
        seed: ``(P,)`` int64: the seed the point continues, -1 for a new point.
    """

    xyz: np.ndarray
    residual_px: np.ndarray
    views: np.ndarray
    seed: np.ndarray

    @property
    def n_views(self) -> np.ndarray:
        """``(P,)`` int: cameras used per point."""
        return (self.views >= 0).sum(axis=1)

    def __len__(self) -> int:
        return len(self.xyz)


def empty_points(n_cameras: int) -> AnonymousPoints:
    return AnonymousPoints(
        np.zeros((0, 3)), np.zeros(0), np.zeros((0, n_cameras), np.int64), np.zeros(0, np.int64)
    )


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def essential_matrices(arrays: CameraArrays) -> dict[tuple[int, int], np.ndarray]:
    """``{(a, b): E}`` with ``x_b^T E x_a = 0`` for normalized points of cameras a < b."""
    out: dict[tuple[int, int], np.ndarray] = {}
    poses = arrays.poses
    for a, b in arrays.pairs:
        Ra, ta = poses[a, :, :3], poses[a, :, 3]
        Rb, tb = poses[b, :, :3], poses[b, :, 3]
        R = Rb @ Ra.T
        t = tb - R @ ta
        out[(int(a), int(b))] = _skew(t) @ R
    return out


def epipolar_distance_px(
    E: np.ndarray, xa: np.ndarray, xb: np.ndarray, focal_a: float, focal_b: float
) -> np.ndarray:
    """``(Na, Nb)`` px: the larger of the two point-to-epipolar-line distances of
    every pair of normalized points ``xa (Na, 2)`` and ``xb (Nb, 2)``."""
    ha = np.column_stack([xa, np.ones(len(xa))])
    hb = np.column_stack([xb, np.ones(len(xb))])
    lb = ha @ E.T  # (Na, 3): the line in b of each point of a
    la = hb @ E  # (Nb, 3): the line in a of each point of b
    num = np.abs(ha @ E.T @ hb.T)  # (Na, Nb) |x_b^T E x_a|
    with np.errstate(invalid="ignore", divide="ignore"):
        db = num / np.hypot(lb[:, 0], lb[:, 1])[:, None] * focal_b
        da = num / np.hypot(la[:, 0], la[:, 1])[None, :] * focal_a
    return np.fmax(da, db)


class AnonymousReconstructor:
    """Matches every camera's POIs into 3D points (module docstring), for one rig.

    ``tolerance_px``: a view agrees with a point within this reprojection error;
    ``seed_gate_px``: how far from a seed's projection a POI may be to continue it.
    """

    def __init__(
        self, arrays: CameraArrays, *, tolerance_px: float = 2.0, seed_gate_px: float = 8.0
    ) -> None:
        self.arrays = arrays
        self.tolerance_px = float(tolerance_px)
        self.seed_gate_px = float(seed_gate_px)
        self._essential = essential_matrices(arrays)

    def reconstruct(
        self,
        pois_px: Sequence[np.ndarray],
        seeds: np.ndarray | None = None,
        *,
        min_views: int = 2,
        blobs: Sequence[Blobs] | None = None,
        merged: Sequence[np.ndarray] | None = None,
    ) -> AnonymousPoints:
        """The 3D points made of ``pois_px[c]`` ``(N_c, 2)`` px (distorted) of every
        camera; ``seeds`` ``(S, 3)``: predicted positions of tracked points (NaN rows
        ignored), matched first; ``blobs``: every POI of every camera (those of named
        markers too), what settles a two-view match that has rivals; ``merged[c]``
        ``(N_c,)`` px: the radius of each POI that is a blob of two markers or more
        (NaN for one marker's): its centroid lies between them, so it is left out of
        a point that has two other views, as long as the point then still lands
        inside that blob (two views alone can slide far along their rays)."""
        arrays = self.arrays
        n_cams = len(arrays)
        counts = [len(p) for p in pois_px]
        if sum(1 for n in counts if n) < min_views:
            return empty_points(n_cams)
        padded = np.full((n_cams, max(counts), 2), np.nan)
        for c, p in enumerate(pois_px):
            padded[c, : counts[c]] = p
        norm = arrays.normalize(padded)
        taken = [np.zeros(n, bool) for n in counts]
        xyz: list[np.ndarray] = []
        residual: list[float] = []
        views: list[np.ndarray] = []
        seed_of: list[int] = []

        def accept(v: np.ndarray, seed: int) -> bool:
            point, res, kept = None, np.nan, v
            if merged is not None:
                clean = _without_merged(v, merged)
                if not np.array_equal(clean, v):
                    point, res, kept = self._refine(norm, padded, clean)
                    if point is not None and not self._inside(point, padded, v, kept, merged):
                        point = None
            if point is None:
                point, res, kept = self._refine(norm, padded, v)
            v = kept
            if point is None or int((v >= 0).sum()) < min_views:
                return False
            for c in np.flatnonzero(v >= 0):
                taken[c][v[c]] = True
            xyz.append(point)
            residual.append(res)
            views.append(v)
            seed_of.append(seed)
            return True

        if seeds is not None and len(seeds):
            for s, v in self._seeded_views(padded, taken, np.asarray(seeds, np.float64)):
                accept(v, s)
        candidates = self._pair_candidates(padded, norm, taken)
        settled = self._settled_by_evidence(norm, candidates, blobs) if blobs else set()
        for i, (v, unique) in enumerate(candidates):
            if any(taken[c][v[c]] for c in np.flatnonzero(v >= 0)):
                continue
            if int((v >= 0).sum()) < 3 and not unique and i not in settled:
                continue  # a two-view match with a rival: maybe a ghost
            accept(v, -1)
        if not xyz:
            return empty_points(n_cams)
        return AnonymousPoints(
            np.array(xyz), np.array(residual), np.array(views, np.int64), np.array(seed_of)
        )

    # ------------------------------------------------------------------ steps
    def _seeded_views(
        self, padded: np.ndarray, taken: list[np.ndarray], seeds: np.ndarray
    ) -> list[tuple[int, np.ndarray]]:
        """Each seed's nearest free POI in every camera (within the gate), seeds
        closest to their POIs first; a POI goes to one seed."""
        projected = self.arrays.project(seeds)  # (C, S, 2)
        n_cams, n_seeds = projected.shape[:2]
        d = pixel_distances(padded[:, None, :, :], projected[:, :, None, :])  # (C, S, N)
        d = np.where(np.isfinite(d), d, np.inf)
        order_cost = np.full(n_seeds, np.inf)
        best = np.full((n_cams, n_seeds), -1, np.int64)
        if d.shape[2]:
            j = np.argmin(d, axis=2)  # (C, S)
            dj = np.take_along_axis(d, j[:, :, None], axis=2)[:, :, 0]
            near = dj < self.seed_gate_px
            best = np.where(near, j, -1)
            with np.errstate(invalid="ignore"):
                order_cost = np.where(near, dj, np.nan).sum(axis=0) / np.maximum(
                    near.sum(axis=0), 1
                )
            order_cost[near.sum(axis=0) < 2] = np.inf
        out: list[tuple[int, np.ndarray]] = []
        used = [set() for _ in range(n_cams)]
        for s in np.argsort(order_cost):
            if not np.isfinite(order_cost[s]):
                break
            v = best[:, s].copy()
            for c in range(n_cams):
                if v[c] >= 0 and (v[c] in used[c] or taken[c][v[c]]):
                    v[c] = -1
            if (v >= 0).sum() < 2:
                continue
            for c in np.flatnonzero(v >= 0):
                used[c].add(int(v[c]))
            out.append((int(s), v))
        return out

    def _settled_by_evidence(
        self,
        norm: np.ndarray,
        candidates: list[tuple[np.ndarray, bool]],
        blobs: Sequence[Blobs],
    ) -> set[int]:
        """The two-view candidates with rivals (``candidates`` as
        :meth:`_pair_candidates` gives them) that the other cameras' ``blobs``
        settle: a blob lands under the candidate in some camera, while every rival
        (a candidate sharing one of its views) lands on no blob anywhere and on
        background in some camera. (The candidate itself may miss a blob in a camera
        that lost it: a merged blob too large to be a marker is not detected.)"""
        doubtful = [
            i for i, (v, unique) in enumerate(candidates) if not unique and (v >= 0).sum() == 2
        ]
        if not doubtful:
            return set()
        probe = np.full((len(self.arrays), len(doubtful), 2), np.nan)
        for k, i in enumerate(doubtful):
            v = candidates[i][0]
            for c in np.flatnonzero(v >= 0):
                probe[c, k] = norm[c, v[c]]
        xyz = self.arrays.triangulate(probe)  # (D, 3)
        said: dict[int, tuple[int, int]] = {}
        for k, i in enumerate(doubtful):
            views = set(np.flatnonzero(candidates[i][0] >= 0).tolist())
            said[i] = (
                evidence(self.arrays, xyz[k], views, blobs, self.tolerance_px)
                if np.isfinite(xyz[k]).all()
                else (0, 0)
            )
        settled: set[int] = set()
        for i in doubtful:
            if said[i][0] == 0:
                continue
            v = candidates[i][0]
            rivals = [j for j in doubtful if j != i and np.any((candidates[j][0] == v) & (v >= 0))]
            if all(said[j][0] == 0 and said[j][1] > 0 for j in rivals):
                settled.add(i)
        return settled

    def _pair_candidates(
        self, padded: np.ndarray, norm: np.ndarray, taken: list[np.ndarray]
    ) -> list[tuple[np.ndarray, bool]]:
        """Every epipolar match of free POIs over every camera pair, grown with the
        other views that agree: ``(views (C,), unique)``, most views and least
        residual first. ``unique``: neither POI of the pair had another partner."""
        arrays = self.arrays
        n_cams = len(arrays)
        tol = self.tolerance_px
        pairs: list[tuple[int, int, np.ndarray, np.ndarray, np.ndarray]] = []
        for (a, b), E in self._essential.items():
            ia = np.flatnonzero(np.isfinite(norm[a, :, 0]) & ~_pad(taken[a], norm.shape[1]))
            ib = np.flatnonzero(np.isfinite(norm[b, :, 0]) & ~_pad(taken[b], norm.shape[1]))
            if not len(ia) or not len(ib):
                continue
            d = epipolar_distance_px(
                E, norm[a, ia], norm[b, ib], arrays.focal_px[a], arrays.focal_px[b]
            )
            ok = d < tol
            ka, kb = np.nonzero(ok)
            if not len(ka):
                continue
            unique = (ok.sum(axis=1)[ka] == 1) & (ok.sum(axis=0)[kb] == 1)
            pairs.append((a, b, ia[ka], ib[kb], unique))
        if not pairs:
            return []
        total = sum(len(p[2]) for p in pairs)
        probe = np.full((n_cams, total, 2), np.nan)
        cam_a = np.empty(total, np.int64)
        cam_b = np.empty(total, np.int64)
        poi_a = np.empty(total, np.int64)
        poi_b = np.empty(total, np.int64)
        unique_all = np.empty(total, bool)
        k = 0
        for a, b, pa, pb, unique in pairs:
            n = len(pa)
            sl = slice(k, k + n)
            probe[a, sl] = norm[a, pa]
            probe[b, sl] = norm[b, pb]
            cam_a[sl], cam_b[sl], poi_a[sl], poi_b[sl] = a, b, pa, pb
            unique_all[sl] = unique
            k += n
        xyz = arrays.triangulate(probe)  # (K, 3)
        projected = arrays.project(xyz)  # (C, K, 2)
        # The nearest POI of every camera to every candidate's projection.
        d = pixel_distances(padded[:, None, :, :], projected[:, :, None, :])  # (C, K, N)
        d = np.where(np.isfinite(d), d, np.inf)
        j = np.argmin(d, axis=2)
        dj = np.take_along_axis(d, j[:, :, None], axis=2)[:, :, 0]  # (C, K)
        agree = dj < tol
        views = np.where(agree, j, -1)
        rows = np.arange(total)
        # The pair itself must agree with its own triangulation (in front, close).
        own = agree[cam_a, rows] & agree[cam_b, rows]
        views[cam_a, rows] = np.where(own, poi_a, -1)
        views[cam_b, rows] = np.where(own, poi_b, -1)
        n_views = (views >= 0).sum(axis=0)
        sq = np.where(views >= 0, dj, 0.0) ** 2
        res = np.sqrt(sq.sum(axis=0) / np.maximum(n_views, 1))
        keep = own & (n_views >= 2)
        order = np.lexsort((res, -n_views))
        return [(views[:, i].copy(), bool(unique_all[i])) for i in order if keep[i]]

    def _inside(
        self,
        point: np.ndarray,
        padded: np.ndarray,
        offered: np.ndarray,
        kept: np.ndarray,
        merged: Sequence[np.ndarray],
    ) -> bool:
        """Whether ``point`` (3,) lands inside every merged blob it was made
        without (views in ``offered`` ``(C,)`` but not in ``kept``): within the
        blob's radius plus the tolerance of its centroid."""
        projected = self.arrays.project(point[None])[:, 0]  # (C, 2)
        for c in np.flatnonzero((offered >= 0) & (kept < 0)):
            k = offered[c]  # a merged blob: its radius is finite (_without_merged)
            if not pixel_distances(padded[c, k], projected[c]) <= merged[c][k] + self.tolerance_px:
                return False
        return True

    def _refine(
        self, norm: np.ndarray, padded: np.ndarray, v: np.ndarray
    ) -> tuple[np.ndarray | None, float, np.ndarray]:
        """Triangulate from the views ``v``, drop the worst view while it disagrees
        (more than the tolerance) → (xyz or None, residual px, views kept)."""
        arrays = self.arrays
        n_cams = len(arrays)
        v = v.copy()
        while int((v >= 0).sum()) >= 2:
            probe = np.full((n_cams, 1, 2), np.nan)
            obs = np.full((n_cams, 1, 2), np.nan)
            for c in np.flatnonzero(v >= 0):
                probe[c, 0] = norm[c, v[c]]
                obs[c, 0] = padded[c, v[c]]
            point = arrays.triangulate(probe)[0]
            if not np.isfinite(point).all():
                return None, np.nan, v
            err = pixel_distances(obs, arrays.project(point[None]))[:, 0]  # (C,)
            err = np.where(v >= 0, err, np.nan)
            bad = (v >= 0) & ~np.isfinite(err)
            if np.any(bad):
                v[bad] = -1  # behind a camera that "sees" it: that view is wrong
                continue
            worst = int(np.nanargmax(err))
            if err[worst] <= self.tolerance_px:
                return point, float(np.sqrt(np.nanmean(err**2))), v
            v[worst] = -1
        return None, np.nan, v


def _without_merged(v: np.ndarray, merged: Sequence[np.ndarray]) -> np.ndarray:
    """The views ``v`` ``(C,)`` (POI index per camera, -1 none) less those on a
    merged blob (``merged[c]`` ``(N_c,)`` radius px, NaN one marker's), when two
    clean views remain."""
    bad = np.array([k >= 0 and bool(np.isfinite(merged[c][k])) for c, k in enumerate(v)])
    if not bad.any() or int(((v >= 0) & ~bad).sum()) < 2:
        return v
    return np.where(bad, -1, v)


def _pad(mask: np.ndarray, n: int) -> np.ndarray:
    out = np.zeros(n, bool)
    out[: len(mask)] = mask
    return out

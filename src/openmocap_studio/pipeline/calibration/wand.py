"""Metric wand calibration of N ≥ 2 cameras (what OptiTrack and Vicon do).

1. Samples: the wand found in each view (:mod:`.wand_detection`).
2. Checks: enough samples per camera, coverage of each image, cameras linked
   by shared samples, samples not all in one plane.
3. Initialisation: for each camera pair sharing samples, the essential matrix
   (``cv2.findEssentialMat`` + ``recoverPose`` on normalized points) at the focal
   that makes the triangulated wand most rigid (a focal search), scaled by the
   wand length; poses chained over the maximum spanning tree of the camera
   graph (edge weight = shared samples) from camera 0.
4. Sparse bundle adjustment (:mod:`.bundle_adjustment`) over f, principal
   point, k1, k2, poses and the wand poses (lengths exact), robust loss, then a
   second pass without the outliers.
5. Quality: per-camera RMS px, image coverage, and the wand length error of the
   freely triangulated wand (not through the wand model).

The world is camera 0's frame in mm; :mod:`.ground_plane` then moves it to the
L-frame (origin on the floor, Z up).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import cv2
import numpy as np

from openmocap_studio.model.calibration import Calibration
from openmocap_studio.model.camera_model import CameraModel
from openmocap_studio.pipeline.calibration.base import (
    CALIBRATORS,
    AbstractCalibrator,
    CalibrationError,
    CalibrationResult,
    CameraQuality,
    ProgressCallback,
    QualityReport,
    report,
)
from openmocap_studio.pipeline.calibration.bundle_adjustment import WandBundle, adjust
from openmocap_studio.pipeline.calibration.geometry import (
    matrix_to_rotvec,
    rotvec_to_matrix,
    triangulate_batched,
)
from openmocap_studio.pipeline.calibration.params import WandParams
from openmocap_studio.pipeline.calibration.quality import (
    empty_region,
    image_coverage,
    planarity,
    rms,
)
from openmocap_studio.pipeline.calibration.two_marker import order_two_marker_views
from openmocap_studio.pipeline.calibration.wand_detection import check_spacing
from openmocap_studio.pipeline.reconstruction.triangulation import (
    normalize_points,
    poses_of,
    triangulate_dlt,
)


def outlier_limit(err: np.ndarray, outlier_px: float) -> float:
    """The residual length (px) beyond which an observation is an outlier after the
    first pass: ``outlier_px``, or 5 sigma of the residuals' robust scale when that
    is larger (the median of a 2D Gaussian error's length is 1.177 sigma). Not 5x
    their RMS: inflated by the outliers themselves (3.9 px against 0.15 px), it let
    5-20 px outliers through, and 2 % of them moved the cameras by 10-32 mm.

    ``err``: residual lengths px, any shape, NaN where unobserved."""
    sigma = float(np.nanmedian(err)) / 1.1774 if np.isfinite(err).any() else 0.0
    return max(float(outlier_px), 5.0 * sigma)


@dataclass(frozen=True)
class WandSamples:
    """The wand seen by C cameras over F frames.

    Attributes:
        points: ``(C, F, K, 2)`` float64 px, markers ordered as ``spacing``; NaN
            where the wand was not found in that view. A 2-marker wand's ends may be
            in any order per view: the calibrator matches them across views.
        camera_ids: C ids (camera 0 is the world frame before floor alignment).
        sizes: ``(width, height)`` px per camera.
        spacing: ``(K,)`` mm marker positions along the wand (0, 150, 500).
    """

    points: np.ndarray
    camera_ids: tuple[str, ...]
    sizes: tuple[tuple[int, int], ...]
    spacing: np.ndarray

    def __post_init__(self) -> None:
        pts = np.asarray(self.points, np.float64)
        spacing = check_spacing(self.spacing)
        if pts.ndim != 4 or pts.shape[2:] != (len(spacing), 2):
            raise CalibrationError(
                f"wand points must have shape (C, F, {len(spacing)}, 2), got {pts.shape}"
            )
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "spacing", spacing)
        object.__setattr__(self, "camera_ids", tuple(self.camera_ids))
        object.__setattr__(self, "sizes", tuple((int(w), int(h)) for w, h in self.sizes))
        if len(self.camera_ids) != pts.shape[0] or len(self.sizes) != pts.shape[0]:
            raise CalibrationError("wand samples: one id and one size per camera needed")


def _normalize(px: np.ndarray, f: float, c: np.ndarray) -> np.ndarray:
    return (px - c) / f


def _relative_pose(
    a: np.ndarray, b: np.ndarray, fa: float, fb: float, ca: np.ndarray, cb: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Essential matrix between two views of the same points ``(n, 2)`` px.

    Returns R, unit t (``x_b = R x_a + t``) and the triangulated points in a's
    frame ``(n, 3)`` (baseline 1), or None when it fails."""
    na, nb = _normalize(a, fa, ca), _normalize(b, fb, cb)
    thr = 2.0 / np.sqrt(fa * fb)
    E, mask = cv2.findEssentialMat(na, nb, np.eye(3), method=cv2.RANSAC, prob=0.999, threshold=thr)
    if E is None or E.shape[0] < 3:
        return None
    _, R, t, _ = cv2.recoverPose(E[:3], na, nb, np.eye(3), mask=mask)
    t = t.reshape(3) / max(float(np.linalg.norm(t)), 1e-12)
    P = np.stack([np.hstack([np.eye(3), np.zeros((3, 1))]), np.hstack([R, t[:, None]])])
    X = triangulate_batched(np.stack([na, nb]), P)
    return R, t, X


def _wand_rigidity(X: np.ndarray, spacing: np.ndarray) -> tuple[float, float]:
    """Coefficient of variation of all marker-pair distances of wands ``(F, K, 3)``
    relative to the spacing (0 for a perfectly rigid reconstruction), and the
    scale (mm per unit) that makes the end-to-end length right."""
    K = len(spacing)
    length = spacing[-1] - spacing[0]
    ends = np.linalg.norm(X[:, -1] - X[:, 0], axis=1)
    scale = length / float(np.median(ends))
    errs = []
    for i in range(K):
        for j in range(i + 1, K):
            d = np.linalg.norm(X[:, j] - X[:, i], axis=1) * scale
            errs.append(d / (spacing[j] - spacing[i]) - 1.0)
    e = np.concatenate(errs)
    e = e[np.isfinite(e)]
    behind = float(np.mean(X[..., 2] <= 0)) if X.size else 1.0
    return float(np.sqrt(np.mean(e * e)) + behind), scale


def _search_pair(
    a: np.ndarray,
    b: np.ndarray,
    ca: np.ndarray,
    cb: np.ndarray,
    spacing: np.ndarray,
    width: float,
    fa: float | None,
    fb: float | None,
) -> tuple[float, float, np.ndarray, np.ndarray, float, float] | None:
    """Pair initialisation: ``a``, ``b`` ``(F, K, 2)`` px → (fa, fb, R, t mm, rigidity,
    scale). Unknown focals share one value found by a coarse-to-fine search."""
    K = a.shape[1]
    fa_, fb_ = a.reshape(-1, 2), b.reshape(-1, 2)

    def trial(f1: float, f2: float) -> tuple[float, tuple] | None:
        rel = _relative_pose(fa_, fb_, f1, f2, ca, cb)
        if rel is None:
            return None
        R, t, X = rel
        cv, scale = _wand_rigidity(X.reshape(-1, K, 3), spacing)
        return cv, (f1, f2, R, t * scale, cv, scale)

    if fa is not None and fb is not None:
        out = trial(fa, fb)
        return None if out is None else out[1]
    best: tuple[float, tuple] | None = None
    grid = np.geomspace(0.4 * width, 3.0 * width, 17)
    for _round in range(3):
        for f in grid:
            out = trial(fa or f, fb or f)
            if out is not None and (best is None or out[0] < best[0]):
                best = out
        if best is None:
            return None
        f_best = best[1][0] if fa is None else best[1][1]
        step = grid[1] / grid[0]
        grid = f_best * np.geomspace(1.0 / step, step, 7)
    return None if best is None else best[1]


class WandCalibrator(AbstractCalibrator):
    """``calibrate(WandSamples, progress) -> CalibrationResult`` (units mm, world = camera 0)."""

    Params = WandParams

    # ------------------------------------------------------------------ checks
    def _check(self, s: WandSamples) -> np.ndarray:
        """Validate the samples; returns ``(C, F)`` bool, wand seen."""
        p: WandParams = self.params
        C = s.points.shape[0]
        if C < 2:
            raise CalibrationError("wand calibration needs at least 2 cameras")
        seen = np.all(np.isfinite(s.points), axis=(2, 3))
        if not seen.any():
            raise CalibrationError(
                f"the wand was not found in any frame: check that exactly {len(s.spacing)} "
                f"wand markers are visible, the wand spacing (--wand "
                f"{','.join(f'{v:g}' for v in s.spacing)}) and the detector threshold"
            )
        for c, cid in enumerate(s.camera_ids):
            n = int(seen[c].sum())
            if n < p.min_samples_per_camera:
                raise CalibrationError(
                    f"{cid}: the wand was found in only {n} frames (need ≥ "
                    f"{p.min_samples_per_camera}): wave the wand longer where {cid} sees it"
                )
            w, h = s.sizes[c]
            xy = s.points[c][seen[c]].reshape(-1, 2)
            cover = image_coverage(xy, w, h)
            if cover < p.min_coverage:
                where = empty_region(xy, w, h)
                raise CalibrationError(
                    f"{cid}: wand samples cover only {100 * cover:.0f} % of the image "
                    f"(nothing at the {where}): wave the wand across the whole view of {cid}"
                )
        return seen

    def _tree(self, s: WandSamples, seen: np.ndarray) -> list[tuple[int, int]]:
        """Edges (parent, child) of the maximum spanning tree from camera 0, BFS order."""
        p: WandParams = self.params
        C = len(s.camera_ids)
        shared = (seen[:, None, :] & seen[None, :, :]).sum(axis=2)
        in_tree, edges = {0}, []
        while len(in_tree) < C:
            best, pair = -1, None
            for i in in_tree:
                for j in range(C):
                    if j not in in_tree and shared[i, j] > best:
                        best, pair = shared[i, j], (i, j)
            if pair is None or best < p.min_shared_samples:
                lost = [s.camera_ids[j] for j in range(C) if j not in in_tree]
                raise CalibrationError(
                    f"cameras {', '.join(lost)} share fewer than {p.min_shared_samples} wand "
                    f"samples with {', '.join(s.camera_ids[i] for i in sorted(in_tree))}: "
                    "wave the wand where these cameras and the others see it at the same time"
                )
            in_tree.add(pair[1])
            edges.append(pair)
        return edges

    def _order_ends(self, s: WandSamples) -> tuple[WandSamples, np.ndarray]:
        """A 2-marker wand: its ends matched across views (:mod:`.two_marker`)."""
        p: WandParams = self.params
        ordered, _ = order_two_marker_views(s.points, p.min_shared_samples)
        s = WandSamples(ordered, s.camera_ids, s.sizes, s.spacing)
        seen = np.all(np.isfinite(s.points), axis=(2, 3))
        for c, cid in enumerate(s.camera_ids):
            n = int(seen[c].sum())
            if n < p.min_samples_per_camera:
                raise CalibrationError(
                    f"{cid}: the ends of the 2-marker wand could be matched with another "
                    f"camera in only {n} frames (need ≥ {p.min_samples_per_camera}): wave it "
                    f"where {cid} and other cameras see it at once, across their views, or "
                    "use a 3-marker wand"
                )
        return s, seen

    # ------------------------------------------------------------ initialise
    def _initialise(self, s: WandSamples, seen: np.ndarray, frames: np.ndarray) -> WandBundle:
        p: WandParams = self.params
        C = len(s.camera_ids)
        centres = np.array([[(w - 1) / 2.0, (h - 1) / 2.0] for w, h in s.sizes])
        focal: list[float | None] = [p.initial_focal_px] * C
        dist = np.zeros((C, 2))
        if p.intrinsics is not None:
            for c, cid in enumerate(s.camera_ids):
                if cid in p.intrinsics:
                    cam = p.intrinsics.camera(cid)
                    focal[c] = float(np.sqrt(cam.K[0, 0] * cam.K[1, 1]))
                    centres[c] = cam.K[:2, 2]
                    dist[c] = cam.dist[:2]
        edges = self._tree(s, seen)
        R = [np.eye(3) for _ in range(C)]
        t = [np.zeros(3) for _ in range(C)]
        order = deque(edges)
        while order:
            i, j = order.popleft()
            both = frames[seen[i, frames] & seen[j, frames]]
            both = both[np.linspace(0, len(both) - 1, min(len(both), 300)).astype(int)]
            a, b = s.points[i, both], s.points[j, both]
            self._check_not_planar(
                a.reshape(-1, 2), b.reshape(-1, 2), s.camera_ids[i], s.camera_ids[j]
            )
            width = float(np.mean([s.sizes[i][0], s.sizes[j][0]]))
            got = _search_pair(a, b, centres[i], centres[j], s.spacing, width, focal[i], focal[j])
            if got is None:
                raise CalibrationError(
                    f"no relative pose between {s.camera_ids[i]} and {s.camera_ids[j]}: "
                    "wave the wand through more of the volume both see"
                )
            fi, fj, R_ij, t_ij, _, _ = got
            focal[i] = focal[i] or fi
            focal[j] = focal[j] or fj
            R[j] = R_ij @ R[i]
            t[j] = R_ij @ t[i] + t_ij
        cams = np.zeros((C, 11))
        for c in range(C):
            cams[c] = [focal[c], *centres[c], *dist[c], *matrix_to_rotvec(R[c]), *t[c]]
        # Wand frames: triangulate the markers, then fit centre and direction.
        pts = s.points[:, frames]  # (C, Fb, K, 2)
        Fb, K = pts.shape[1], pts.shape[2]
        xn = (pts.reshape(C, -1, 2) - cams[:, None, 1:3]) / cams[:, None, 0:1]
        poses = np.concatenate([rotvec_to_matrix(cams[:, 5:8]), cams[:, 8:11, None]], axis=-1)
        X = triangulate_batched(xn, poses).reshape(Fb, K, 3)
        sp = s.spacing - s.spacing.mean()
        d = X[:, -1] - X[:, 0]
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        centre = np.mean(X - sp[None, :, None] * d[:, None, :], axis=1)
        bad = ~np.all(np.isfinite(centre), axis=1) | ~np.all(np.isfinite(d), axis=1)
        centre[bad], d[bad] = 0.0, [1.0, 0.0, 0.0]
        thick = planarity(X[~bad].reshape(-1, 3))
        if thick < p.min_thickness:
            raise CalibrationError(
                f"all wand samples lie nearly in one plane (thickness {thick:.2f}): wave the "
                "wand through the whole volume, up and down and towards and away from the cameras"
            )
        return WandBundle(cams, centre, d, s.spacing)

    @staticmethod
    def _check_not_planar(a: np.ndarray, b: np.ndarray, ida: str, idb: str) -> None:
        """A homography explaining nearly all points means planar samples (or a
        pure rotation): the relative pose is not determined."""
        if len(a) < 8:
            return
        H, mask = cv2.findHomography(a, b, cv2.RANSAC, 1.0)
        if H is not None and mask is not None and float(np.mean(mask)) > 0.9:
            raise CalibrationError(
                f"the wand samples shared by {ida} and {idb} lie in one plane (a homography "
                "explains them): wave the wand through the whole volume, not in one plane"
            )

    # -------------------------------------------------------------- calibrate
    def calibrate(
        self, observations: WandSamples, progress: ProgressCallback | None = None
    ) -> CalibrationResult:
        p: WandParams = self.params
        s = observations
        seen = self._check(s)
        if len(s.spacing) == 2:
            s, seen = self._order_ends(s)
        usable = np.nonzero(np.sum(seen, axis=0) >= 2)[0]
        if len(usable) < p.min_shared_samples:
            raise CalibrationError(
                f"only {len(usable)} frames show the wand in two cameras at once: wave the "
                "wand where several cameras see it"
            )
        frames = usable[np.linspace(0, len(usable) - 1, min(len(usable), p.max_frames)).astype(int)]
        frames = np.unique(frames)
        report(progress, 0.0, float("nan"))
        bundle = self._initialise(s, seen, frames)
        report(progress, 0.2, float("nan"))
        fix = None
        if p.intrinsics is not None and p.fix_intrinsics:
            fix = np.array([cid in p.intrinsics for cid in s.camera_ids])
        obs = s.points[:, frames].copy()
        fix_k2 = np.array(
            [
                image_coverage(s.points[c][seen[c]].reshape(-1, 2), *s.sizes[c]) < p.k2_min_coverage
                for c in range(len(s.camera_ids))
            ]
        )

        def step(start: float, span: float):
            # LM iterations → progress with the current RMS (the dialog's live cost plot).
            return lambda i, cost: report(progress, start + span * min(i + 1, 50) / 50, cost)

        bundle, res = adjust(
            bundle, obs, fix_intrinsics=fix, fix_k2=fix_k2, max_nfev=50, on_iteration=step(0.2, 0.4)
        )
        report(progress, 0.6, rms(res.reshape(-1, 2)))
        err = np.linalg.norm(res, axis=-1)
        obs[err > outlier_limit(err, p.outlier_px)] = np.nan
        bundle, res = adjust(
            bundle,
            obs,
            fix_intrinsics=fix,
            fix_k2=fix_k2,
            loss="linear",
            max_nfev=50,
            on_iteration=step(0.6, 0.3),
        )
        report(progress, 0.9, rms(res.reshape(-1, 2)))
        calibration, quality = self._result(s, seen, bundle, res, len(frames))
        report(progress, 1.0, quality.rms_px)
        if not quality.rms_px <= p.max_rms_px:
            raise CalibrationError(
                f"the calibration did not converge (RMS {quality.rms_px:.2f} px): check that "
                "only the wand is visible and wave it through the whole volume"
            )
        return CalibrationResult(calibration, quality)

    def _result(
        self,
        s: WandSamples,
        seen: np.ndarray,
        bundle: WandBundle,
        res: np.ndarray,
        n_frames: int,
    ) -> tuple[Calibration, QualityReport]:
        cams = []
        for c, cid in enumerate(s.camera_ids):
            f, cx, cy, k1, k2 = bundle.cameras[c, :5]
            K = np.array([[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]])
            R = rotvec_to_matrix(bundle.cameras[c, 5:8])
            w, h = s.sizes[c]
            cams.append(
                CameraModel(cid, w, h, K, np.array([k1, k2, 0, 0, 0]), R, bundle.cameras[c, 8:11])
            )
        calib = Calibration(tuple(cams), "mm", method=self.name)
        # Wand length from free triangulation over every frame two cameras saw.
        frames = np.nonzero(np.sum(seen, axis=0) >= 2)[0]
        pts = s.points[:, frames]
        C, Fq, K, _ = pts.shape
        xn = normalize_points(cams, pts.reshape(C, -1, 2))
        X = triangulate_dlt(xn, poses_of(cams)).reshape(Fq, K, 3)
        length = np.linalg.norm(X[:, -1] - X[:, 0], axis=1) - (s.spacing[-1] - s.spacing[0])
        length = length[np.isfinite(length)]
        quals, warnings = [], []
        for c, cam in enumerate(cams):
            e = res[c].reshape(-1, 2)
            xy = s.points[c][seen[c]].reshape(-1, 2)
            cover = image_coverage(xy, cam.width, cam.height)
            quals.append(
                CameraQuality(
                    cam.id, rms(e), int(np.sum(np.isfinite(e[:, 0]))), cover, float(cam.K[0, 0])
                )
            )
            if cover < 0.5:
                warnings.append(
                    f"{cam.id}: wand samples cover {100 * cover:.0f} % of the image: wave more "
                    f"at the {empty_region(xy, cam.width, cam.height) or 'edges'} of its view"
                )
        total = rms(res.reshape(-1, 2))
        calib = Calibration(tuple(cams), "mm", rms_reprojection_px=total, method=self.name)
        quality = QualityReport(
            method=self.name,
            cameras=tuple(quals),
            rms_px=total,
            n_samples=n_frames,
            wand_length_error_mean_mm=float(np.mean(length)) if len(length) else float("nan"),
            wand_length_error_std_mm=float(np.std(length)) if len(length) else float("nan"),
            warnings=tuple(warnings),
            extra={"frames_with_wand": len(frames)},
        )
        return calib, quality


CALIBRATORS.register("wand")(WandCalibrator)

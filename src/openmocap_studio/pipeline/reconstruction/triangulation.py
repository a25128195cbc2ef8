"""Multi-view triangulation and reprojection: pure, vectorised functions.

Shared by the reconstructors and the calibration (bundle initialisation, checks).
Conventions: ``x_cam = R X + t``; normalized coordinates are undistorted
``(x/z, y/z)`` in the camera frame (:meth:`CameraModel.normalize`); pixels are
distorted image px; world points are in calibration units (mm).

The linear-eigen (DLT) system is built in normalized coordinates (K removed) and
in a world frame centred on the cameras and scaled by their spread, so every
column of the system is O(1). Each row is divided by the norm of its rotation
part, which makes ``row · [X; 1]`` the distance (in world units) from X to the
plane through the camera centre and the image line ``x = const`` (or
``y = const``): the linear-eigen solution (the unit vector ``v`` minimising
``|A v|``) minimises a sum of squared metric distances instead of an algebraic
error that grows with the image coordinate. Optional per-view weights scale the
rows (e.g. focal length, so the distances count in px).

:func:`reprojection_px` projects through the same lens model as
:meth:`CameraModel.project`, for all cameras in one vectorised pass (the tests pin
the two to 1e-9 px).
"""

from __future__ import annotations

from collections.abc import Iterable
from types import ModuleType

import numpy as np

from openmocap_studio.model.camera_model import UNDISTORT_CRITERIA, CameraModel

# |w| of the homogeneous solution below this (in the normalised world frame,
# where the cameras are ~1 unit apart) means rays (nearly) parallel: a point at
# infinity, not a 3D position.
_MIN_W = 1e-12


def _kernels() -> ModuleType:
    """The compiled reprojection kernel (numba imported on first use, not at import)."""
    from openmocap_studio.pipeline.reconstruction import _kernels as kernels

    return kernels


# Inverse iteration for the smallest eigenvector (see _triangulate): a fixed number of
# steps; a (unit) iterate that still moved more than _EIGEN_TOL in the last one is
# recomputed by SVD. Each step multiplies the error by r = λ4/λ3, and the last move
# is ~r² (error r³): the threshold passes only r < 3e-5, i.e. errors < 1e-13.
_EIGEN_TOL = 1e-9
_INVERSE_ITERATIONS = 3
_START = np.array([0.1, 0.2, 0.3, 1.0])


def poses_of(cameras: Iterable[CameraModel]) -> np.ndarray:
    """``[R | t]`` of each camera: ``(C, 3, 4)`` float64 (a Calibration is iterable)."""
    cams = tuple(cameras)
    if not cams:
        return np.zeros((0, 3, 4))
    return np.stack([np.hstack([c.R, c.t[:, None]]) for c in cams])


def normalize_points(cameras: Iterable[CameraModel], points_px: np.ndarray) -> np.ndarray:
    """Distorted pixels ``(C, M, 2)`` → undistorted normalized coordinates ``(C, M, 2)``
    (NaN stays NaN), camera c through ``cameras[c].normalize``."""
    cams = tuple(cameras)
    points_px = np.asarray(points_px, np.float64)
    out = np.full(points_px.shape, np.nan)
    for c, cam in enumerate(cams):
        out[c] = cam.normalize(points_px[c])
    return out


def _world_normalisation(poses: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """``[R | t]`` ``(C, 3, 4)`` of the world ``X' = (X - center) / scale``, with the
    centre ``(3,)`` and spread (scale) of the camera centres, for conditioning."""
    R = poses[:, :, :3]
    centers = -np.einsum("cji,cj->ci", R, poses[:, :, 3])  # -R^T t
    center = centers.mean(axis=0)
    scale = float(np.sqrt(np.mean(np.sum((centers - center) ** 2, axis=1))))
    if not np.isfinite(scale) or scale <= 0.0:
        scale = 1.0
    t = (np.einsum("cij,j->ci", R, center) + poses[:, :, 3]) / scale
    return np.concatenate([R, t[:, :, None]], axis=2), center, scale


def _check_points_poses(points_norm: np.ndarray, poses: np.ndarray) -> None:
    if points_norm.ndim != 3 or points_norm.shape[2] != 2:
        raise ValueError(f"points_norm must be (C, M, 2), got {points_norm.shape}")
    if poses.shape != (points_norm.shape[0], 3, 4):
        raise ValueError(f"poses must be ({points_norm.shape[0]}, 3, 4), got {poses.shape}")


def _view_weights(weights: np.ndarray | None, n_cams: int, n_points: int) -> np.ndarray:
    """``(C, M)`` float64 weights from None (all 1), a ``(C, M)`` or a broadcastable
    array (e.g. ``(C, 1)``; bool: False leaves the view out)."""
    if weights is None:
        return np.ones((n_cams, n_points))
    w = np.broadcast_to(np.asarray(weights, np.float64), (n_cams, n_points))
    return np.ascontiguousarray(w)


def _triangulate(
    points_norm: np.ndarray,
    P: np.ndarray,
    center: np.ndarray,
    scale: float,
    weights: np.ndarray | None,
) -> np.ndarray:
    """Every point from all its views, in world units (see :func:`triangulate_dlt`).

    The solution is the right singular vector of the point's DLT rows for the
    smallest singular value, i.e. the eigenvector of the smallest eigenvalue of
    ``N = AᵀA`` (4x4). The compiled kernel reaches it by inverse iteration from near
    e4 (the cameras' centroid), three LU solves of N, which is exact to machine
    precision when the views agree (each step shrinks the error by λ4/λ3, the
    squared ratio of 3D misfit to view geometry, ~1e-6 for px noise); a point whose
    iterate still moves (views that disagree, near-parallel rays) takes the SVD of
    its own rows. A relative ridge (1e-14 of the trace) keeps an exactly consistent
    system regular without moving the eigenvector.
    """
    n_cams, n_points = points_norm.shape[:2]
    if n_cams == 0 or n_points == 0:
        return np.full((n_points, 3), np.nan)
    w = _view_weights(weights, n_cams, n_points)
    xyz = _kernels().triangulate_points(
        np.ascontiguousarray(points_norm), P, w, _START, _INVERSE_ITERATIONS, _EIGEN_TOL, _MIN_W
    )
    return xyz * scale + center


def _triangulate_pairs(
    points_norm: np.ndarray,
    P: np.ndarray,
    center: np.ndarray,
    scale: float,
    pairs: np.ndarray,
    weights: np.ndarray | None,
    exact: bool = True,
) -> np.ndarray:
    """Every point from each camera pair: ``(P, M, 3)`` world units (as :func:`_triangulate`;
    ``exact=False`` skips the SVD for pairs whose rays miss each other)."""
    n_cams, n_points = points_norm.shape[:2]
    if len(pairs) == 0 or n_points == 0:
        return np.full((len(pairs), n_points, 3), np.nan)
    w = _view_weights(weights, n_cams, n_points)
    xyz = _kernels().triangulate_point_pairs(
        np.ascontiguousarray(points_norm),
        P,
        w,
        np.ascontiguousarray(pairs, np.intp),
        _START,
        _INVERSE_ITERATIONS,
        _EIGEN_TOL,
        _MIN_W,
        exact,
    )
    return xyz * scale + center


def triangulate_dlt(
    points_norm: np.ndarray, poses: np.ndarray, weights: np.ndarray | None = None
) -> np.ndarray:
    """Linear-eigen (DLT) triangulation of M points from C views, batched over points.

    Args:
        points_norm: ``(C, M, 2)`` float64 undistorted normalized coordinates, NaN
            where camera c does not see point m.
        poses: ``(C, 3, 4)`` float64 ``[R | t]`` (world → camera).
        weights: optional ``(C, M)`` (or broadcastable, e.g. ``(C, 1)``) float or
            bool: a view's rows are multiplied by it; 0 / False leaves the view out.

    Returns:
        ``(M, 3)`` float64 world points (units of t); NaN for points with fewer than
        2 contributing views or (nearly) parallel rays.
    """
    points_norm = np.asarray(points_norm, np.float64)
    poses = np.asarray(poses, np.float64)
    _check_points_poses(points_norm, poses)
    if len(poses) == 0:
        return np.full((points_norm.shape[1], 3), np.nan)
    return _triangulate(points_norm, *_world_normalisation(poses), weights)


def camera_pairs(n_cameras: int) -> np.ndarray:
    """Every unordered pair of ``n_cameras`` cameras: ``(C(C-1)/2, 2)`` int, i < j."""
    i, j = np.triu_indices(int(n_cameras), k=1)
    return np.stack([i, j], axis=1).astype(np.intp)


def _check_pairs(pairs: np.ndarray | None, n_cams: int) -> np.ndarray:
    pairs = camera_pairs(n_cams) if pairs is None else np.asarray(pairs, np.intp).reshape(-1, 2)
    if len(pairs) and (pairs.min() < 0 or pairs.max() >= n_cams):
        raise ValueError(f"pairs index cameras outside 0..{n_cams - 1}")
    return pairs


def triangulate_pairs(
    points_norm: np.ndarray,
    poses: np.ndarray,
    pairs: np.ndarray | None = None,
    weights: np.ndarray | None = None,
) -> np.ndarray:
    """Two-view linear-eigen triangulation of every point from each camera pair, batched.

    Args:
        points_norm: ``(C, M, 2)`` undistorted normalized coordinates, NaN-missing.
        poses: ``(C, 3, 4)`` ``[R | t]``.
        pairs: ``(P, 2)`` int camera indices; default every pair (:func:`camera_pairs`).
        weights: optional ``(C, M)`` as in :func:`triangulate_dlt`.

    Returns:
        ``(P, M, 3)`` world points; NaN where either camera misses the point.
    """
    points_norm = np.asarray(points_norm, np.float64)
    poses = np.asarray(poses, np.float64)
    _check_points_poses(points_norm, poses)
    pairs = _check_pairs(pairs, len(poses))
    if len(pairs) == 0:
        return np.full((0, points_norm.shape[1], 3), np.nan)
    return _triangulate_pairs(points_norm, *_world_normalisation(poses), pairs, weights)


class CameraArrays:
    """The C cameras of a rig stacked into arrays, for per-frame work in one
    vectorised pass (instead of C calls, each with its own Python overhead).

    Attributes: ``cameras`` (tuple), ``poses`` ``(C, 3, 4)`` ``[R | t]``, ``K``
    ``(C, 3, 3)``, ``dist`` ``(C, 5)``, ``focal_px`` ``(C,)`` mean of fx, fy,
    ``width_px``, ``height_px`` ``(C, 1)`` image sizes. Build once per calibration
    (cameras are immutable) and reuse.
    """

    def __init__(self, cameras: Iterable[CameraModel]) -> None:
        self.cameras: tuple[CameraModel, ...] = tuple(cameras)
        C = len(self.cameras)
        self.poses = poses_of(self.cameras)
        self.K = np.stack([c.K for c in self.cameras]) if C else np.zeros((0, 3, 3))
        self.dist = np.stack([c.dist for c in self.cameras]) if C else np.zeros((0, 5))
        self.focal_px = 0.5 * (self.K[:, 0, 0] + self.K[:, 1, 1])
        # Image sizes px as (C, 1) columns (what an in-image test compares with).
        self.width_px = np.array([c.width for c in self.cameras], np.float64)[:, None]
        self.height_px = np.array([c.height for c in self.cameras], np.float64)[:, None]
        self.pairs = camera_pairs(C)
        self._distorted = np.array([c.has_distortion for c in self.cameras], bool)
        self._has_distortion = bool(self._distorted.any())
        # Per-frame constants of project(): the rotation as matmul takes it, the
        # translation, [fx, skew, cx, fy, cy] per camera (C, 5).
        self._R_T = self.poses[:, :, :3].transpose(0, 2, 1)
        self._t = self.poses[:, None, :, 3]
        self._intrinsics = np.ascontiguousarray(
            np.stack([self.K[:, i, j] for i, j in ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2))], 1)
        ).reshape(C, 5)
        if C:
            self._norm_poses, self._center, self._scale = _world_normalisation(self.poses)

    def __len__(self) -> int:
        return len(self.cameras)

    def _check(self, points: np.ndarray, what: str) -> np.ndarray:
        points = np.asarray(points, np.float64)
        if points.ndim != 3 or points.shape[0] != len(self) or points.shape[2] != 2:
            raise ValueError(f"{what} must be ({len(self)}, M, 2), got {points.shape}")
        return points

    def normalize(self, points_px: np.ndarray) -> np.ndarray:
        """Distorted pixels ``(C, M, 2)`` → undistorted normalized ``(C, M, 2)`` (NaN rows
        stay NaN): :meth:`CameraModel.normalize` of each camera (the same iterative
        undistortion as its ``cv2.undistortPoints``, in one compiled pass)."""
        points_px = self._check(points_px, "points_px")
        count, eps = UNDISTORT_CRITERIA[1], UNDISTORT_CRITERIA[2]
        return _kernels().normalize_px(
            np.ascontiguousarray(points_px), self.K, self.dist, self._distorted, count, eps
        )

    def triangulate(self, points_norm: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
        """:func:`triangulate_dlt` with these cameras' poses: ``(C, M, 2)`` → ``(M, 3)``."""
        points_norm = self._check(points_norm, "points_norm")
        if len(self) == 0:
            return np.full((points_norm.shape[1], 3), np.nan)
        return _triangulate(points_norm, self._norm_poses, self._center, self._scale, weights)

    def triangulate_pairs(
        self,
        points_norm: np.ndarray,
        pairs: np.ndarray | None = None,
        weights: np.ndarray | None = None,
        *,
        exact: bool = True,
    ) -> np.ndarray:
        """:func:`triangulate_pairs` with these cameras: ``(C, M, 2)`` → ``(P, M, 3)``.

        ``exact=False`` leaves the points of pairs whose rays badly miss each other
        at the fast solver's approximation (three inverse-iteration steps, not the
        SVD polish): cheaper, and enough to score them as consensus hypotheses."""
        points_norm = self._check(points_norm, "points_norm")
        pairs = self.pairs if pairs is None else _check_pairs(pairs, len(self))
        if len(pairs) == 0:
            return np.full((0, points_norm.shape[1], 3), np.nan)
        return _triangulate_pairs(
            points_norm, self._norm_poses, self._center, self._scale, pairs, weights, exact
        )

    def project(self, xyz: np.ndarray) -> np.ndarray:
        """World points ``(M, 3)`` → distorted pixels ``(C, M, 2)`` in every camera; NaN
        for NaN points and points at or behind a camera. Same model and numbers as
        :meth:`CameraModel.project` (pinned by the tests)."""
        xyz = np.asarray(xyz, np.float64).reshape(-1, 3)
        pc = np.matmul(xyz, self._R_T)
        pc += self._t  # (C, M, 3)
        # The lens model and K: one compiled pass (same operations, same order).
        return _kernels().camera_to_px(pc, self.dist, self._intrinsics, self._has_distortion)


def reprojection_px(cameras: Iterable[CameraModel] | CameraArrays, xyz: np.ndarray) -> np.ndarray:
    """World points ``(M, 3)`` → distorted pixels in every camera ``(C, M, 2)``; NaN for
    NaN points and points at or behind a camera. ``cameras``: a Calibration, a
    sequence of CameraModel, or a prebuilt :class:`CameraArrays` (fastest)."""
    arrays = cameras if isinstance(cameras, CameraArrays) else CameraArrays(cameras)
    return arrays.project(xyz)


def pixel_distances(points_px: np.ndarray, projected_px: np.ndarray) -> np.ndarray:
    """Euclidean distance ``(...)`` px between two ``(..., 2)`` pixel arrays; NaN where
    either is missing."""
    d = np.asarray(points_px, np.float64) - np.asarray(projected_px, np.float64)
    return np.sqrt(d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1])


def reprojection_residuals(
    cameras: Iterable[CameraModel] | CameraArrays, xyz: np.ndarray, points_px: np.ndarray
) -> np.ndarray:
    """Reprojection error ``(C, M)`` px of world points ``(M, 3)`` against the observed
    distorted pixels ``(C, M, 2)``; NaN where the observation or the point is missing
    (or the point is behind that camera)."""
    return pixel_distances(points_px, reprojection_px(cameras, xyz))

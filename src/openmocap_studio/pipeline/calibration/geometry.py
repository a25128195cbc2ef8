"""Vectorised geometry the calibrators share (batched over candidates and points).

``triangulate_batched`` is the linear (DLT) triangulation with any leading batch
dimensions, so the DE cost can triangulate every correspondence for every
individual of the population in one call.
"""

from __future__ import annotations

import numpy as np


def rotvec_to_matrix(rvec: np.ndarray) -> np.ndarray:
    """Rodrigues: rotation vectors ``(..., 3)`` rad → rotation matrices ``(..., 3, 3)``."""
    rvec = np.asarray(rvec, np.float64)
    theta2 = np.sum(rvec * rvec, axis=-1)[..., None, None]
    theta = np.sqrt(theta2)
    small = theta2 < 1e-12
    safe = np.where(small, 1.0, theta)
    # sin(t)/t and (1 - cos t)/t^2, with their series near zero.
    a = np.where(small, 1.0 - theta2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - theta2 / 24.0, (1.0 - np.cos(safe)) / (safe * safe))
    x, y, z = rvec[..., 0], rvec[..., 1], rvec[..., 2]
    zero = np.zeros_like(x)
    k = np.stack([zero, -z, y, z, zero, -x, -y, x, zero], axis=-1).reshape(*rvec.shape[:-1], 3, 3)
    eye = np.broadcast_to(np.eye(3), k.shape)
    return eye + a * k + b * (k @ k)


def matrix_to_rotvec(R: np.ndarray) -> np.ndarray:
    """Rotation matrix ``(3, 3)`` → rotation vector ``(3,)`` rad."""
    import cv2

    rvec, _ = cv2.Rodrigues(np.asarray(R, np.float64))
    return rvec.reshape(3)


def triangulate_batched(points_norm: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """Linear (DLT) triangulation with leading batch dimensions.

    Args:
        points_norm: ``(..., C, M, 2)`` undistorted normalized image coordinates
            (or ideal pixels with ``poses`` = K [R|t]); NaN where camera c has no
            point m.
        poses: ``(..., C, 3, 4)`` projection matrices ``[R | t]`` (broadcast
            against ``points_norm``'s batch dimensions).

    Returns:
        ``(..., M, 3)`` points; NaN where fewer than two cameras see the point.
    """
    pts = np.asarray(points_norm, np.float64)
    P = np.asarray(poses, np.float64)
    seen = np.all(np.isfinite(pts), axis=-1)  # (..., C, M)
    xy = np.where(seen[..., None], pts, 0.0)
    # Rows x P3 - P1 and y P3 - P2 for every camera and point: (..., C, M, 2, 4).
    p1, p2, p3 = P[..., 0, :], P[..., 1, :], P[..., 2, :]  # (..., C, 4)
    rx = xy[..., 0:1] * p3[..., None, :] - p1[..., None, :]
    ry = xy[..., 1:2] * p3[..., None, :] - p2[..., None, :]
    rows = np.stack([rx, ry], axis=-2) * seen[..., None, None]
    # Rows scaled to a unit spatial part: the algebraic error of a view is then its
    # ray distance, whatever the camera's distance from the world origin.
    norm = np.linalg.norm(rows[..., :3], axis=-1, keepdims=True)
    rows = rows / np.where(norm > 0, norm, 1.0)
    rows = np.moveaxis(rows, -4, -3)  # (..., M, C, 2, 4)
    A = rows.reshape(*rows.shape[:-3], -1, 4)
    # Inhomogeneous least squares (W = 1): the 3x3 normal equations solved by
    # Cramer's rule, fully vectorised (much faster than a batched SVD/eigh, which
    # matters for the DE cost over a whole population).
    M = np.swapaxes(A, -1, -2) @ A  # (..., M, 4, 4)
    N3 = M[..., :3, :3]
    rhs = -M[..., :3, 3]
    det = _det3(N3)
    out = np.empty(rhs.shape)
    for i in range(3):
        Ni = N3.copy()
        Ni[..., :, i] = rhs
        out[..., i] = _det3(Ni)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = out / det[..., None]
    n_seen = np.sum(seen, axis=-2)  # (..., M)
    out[n_seen < 2] = np.nan
    return out


def _det3(m: np.ndarray) -> np.ndarray:
    """Determinants of ``(..., 3, 3)`` matrices, elementwise (no LAPACK loop)."""
    return (
        m[..., 0, 0] * (m[..., 1, 1] * m[..., 2, 2] - m[..., 1, 2] * m[..., 2, 1])
        - m[..., 0, 1] * (m[..., 1, 0] * m[..., 2, 2] - m[..., 1, 2] * m[..., 2, 0])
        + m[..., 0, 2] * (m[..., 1, 0] * m[..., 2, 1] - m[..., 1, 1] * m[..., 2, 0])
    )


def project_points(
    points: np.ndarray,
    R: np.ndarray,
    t: np.ndarray,
    f: np.ndarray,
    c: np.ndarray,
    k: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Project points through cameras with one focal and radial k1, k2 (no tangential).

    Args:
        points: ``(..., N, 3)`` world points.
        R: ``(..., 3, 3)``; t: ``(..., 3)``; f: ``(...)`` px; c: ``(..., 2)`` px;
        k: ``(..., 2)`` ``[k1, k2]`` or None for none.

    Returns:
        pixels ``(..., N, 2)`` and depths ``(..., N)`` (camera z).
    """
    pc = np.einsum("...ij,...nj->...ni", R, points) + t[..., None, :]
    z = pc[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        xn = pc[..., :2] / z[..., None]
    if k is not None:
        r2 = np.sum(xn * xn, axis=-1)
        radial = 1.0 + r2 * (k[..., 0:1] + r2 * k[..., 1:2])
        xn = xn * radial[..., None]
    return f[..., None, None] * xn + c[..., None, :], z


def kabsch(source: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rigid transform (no scale) with ``target ≈ source @ A.T + b``, least squares.

    Args:
        source, target: ``(N, 3)`` corresponding points, N ≥ 3 not collinear.

    Returns:
        ``A`` (3, 3) proper rotation, ``b`` (3,).
    """
    mu_s, mu_t = source.mean(axis=0), target.mean(axis=0)
    H = (source - mu_s).T @ (target - mu_t)
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(Vt.T @ U.T)) or 1.0
    A = Vt.T @ np.diag([1.0, 1.0, d]) @ U.T
    return A, mu_t - A @ mu_s

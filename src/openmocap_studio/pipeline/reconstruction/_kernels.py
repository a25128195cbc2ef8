"""Compiled inner loops of :mod:`.triangulation`: the undistortion of a rig's
pixels (:meth:`CameraArrays.normalize`), the reprojection
(:meth:`CameraArrays.project`: the lens model and the intrinsics, per camera-frame
point, in one pass instead of some 30 numpy operations on ``(C, M)`` temporaries)
and the linear-eigen triangulation (the DLT rows, their 4x4 normal matrix and its
inverse iteration, per point, instead of some 25 batched numpy operations and a
batched 4x4 inverse).

Imported lazily (importing numba costs about half a second). ``cache=True``
(compiled once per machine), not ``nogil`` (they keep the interpreter lock: they
take microseconds on the capture thread, and releasing the lock around each let a
camera thread take it for up to a switch interval (1 ms) per call); :func:`warm_up`
runs it with the argument types of the hot path (pipeline/tracking/warm_up.py calls
it).

The reprojection computes every float with the same IEEE operations in the same
order as the numpy expressions it replaces (no fastmath, so no fused multiply-add):
the pixels are the same bit for bit; the rotation (a matmul) stays in numpy. The
triangulation solves each 4x4 system by LU instead of numpy's batched inverse: the
same eigenvector to machine precision (the tests pin the points to 1e-9 mm), not
the same bits."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, error_model="numpy")
def camera_to_px(
    pc: np.ndarray, dist: np.ndarray, intrinsics: np.ndarray, distort: bool
) -> np.ndarray:
    """Camera-frame points ``pc`` ``(C, M, 3)`` → distorted px ``(C, M, 2)``; NaN for
    points at or behind the camera (depth <= 1e-9) and NaN points.

    ``dist`` ``(C, 5)``: OpenCV ``[k1, k2, p1, p2, k3]``; ``intrinsics`` ``(C, 5)``:
    ``[fx, skew, cx, fy, cy]``; ``distort``: apply the lens model (to every camera,
    as the numpy form does when any camera has distortion)."""
    n_cams, n_points = pc.shape[0], pc.shape[1]
    out = np.empty((n_cams, n_points, 2))
    for c in range(n_cams):
        k1, k2, p1, p2, k3 = dist[c, 0], dist[c, 1], dist[c, 2], dist[c, 3], dist[c, 4]
        p1x2 = 2.0 * p1
        p2x2 = 2.0 * p2
        fx, s, cx = intrinsics[c, 0], intrinsics[c, 1], intrinsics[c, 2]
        fy, cy = intrinsics[c, 3], intrinsics[c, 4]
        for m in range(n_points):
            z = pc[c, m, 2]
            if not z > 1e-9:
                z = np.nan
            x = pc[c, m, 0] / z
            y = pc[c, m, 1] / z
            if distort:
                r2 = x * x + y * y
                radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
                xd = x * radial + p1x2 * x * y + p2 * (r2 + 2.0 * x * x)
                yd = y * radial + p1 * (r2 + 2.0 * y * y) + p2x2 * x * y
                x, y = xd, yd
            out[c, m, 0] = fx * x + s * y + cx
            out[c, m, 1] = fy * y + cy
    return out


@njit(cache=True, error_model="numpy")
def _add_view(
    rows: np.ndarray,
    n_rows: int,
    xy: np.ndarray,
    P: np.ndarray,
    weights: np.ndarray,
    c: int,
    m: int,
) -> int:
    """Append camera ``c``'s two DLT rows for point ``m`` to ``rows`` (``(R, 4)``),
    each divided by the norm of its rotation part and multiplied by the view's
    weight; returns the new row count (unchanged for a missing or zero-weight view)."""
    x = xy[c, m, 0]
    y = xy[c, m, 1]
    w = weights[c, m]
    if x != x or y != y or not w > 0.0:
        return n_rows
    for k in range(2):
        coord = x if k == 0 else y
        r0 = coord * P[c, 2, 0] - P[c, k, 0]
        r1 = coord * P[c, 2, 1] - P[c, k, 1]
        r2 = coord * P[c, 2, 2] - P[c, k, 2]
        r3 = coord * P[c, 2, 3] - P[c, k, 3]
        g = w / np.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
        rows[n_rows, 0] = r0 * g
        rows[n_rows, 1] = r1 * g
        rows[n_rows, 2] = r2 * g
        rows[n_rows, 3] = r3 * g
        n_rows += 1
    return n_rows


@njit(cache=True, error_model="numpy")
def _lu_solve(lu: np.ndarray, piv: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``x`` with ``N x = b`` from the 4x4 LU factors of :func:`_lu_factor`."""
    x = b.copy()
    for i in range(4):
        p = piv[i]
        x[i], x[p] = x[p], x[i]
    for i in range(4):
        for j in range(i):
            x[i] -= lu[i, j] * x[j]
    for i in range(3, -1, -1):
        for j in range(i + 1, 4):
            x[i] -= lu[i, j] * x[j]
        x[i] /= lu[i, i]
    return x


@njit(cache=True, error_model="numpy")
def _lu_factor(N: np.ndarray, piv: np.ndarray) -> None:
    """In place: ``N`` (4x4) → its LU factors with partial pivoting (row swaps in
    ``piv``, applied in order)."""
    for k in range(4):
        p = k
        for i in range(k + 1, 4):
            if abs(N[i, k]) > abs(N[p, k]):
                p = i
        piv[k] = p
        if p != k:
            for j in range(4):
                N[k, j], N[p, j] = N[p, j], N[k, j]
        for i in range(k + 1, 4):
            N[i, k] /= N[k, k]
            for j in range(k + 1, 4):
                N[i, j] -= N[i, k] * N[k, j]


@njit(cache=True, error_model="numpy")
def _eigen_point(
    rows: np.ndarray,
    n_rows: int,
    start: np.ndarray,
    iterations: int,
    tol: float,
    min_w: float,
    exact: bool,
    out: np.ndarray,
) -> None:
    """The linear-eigen solution of ``rows[:n_rows]`` (normalised world) into ``out``
    ``(3,)``, NaN for fewer than 2 views (4 rows) or a point at infinity: inverse
    iteration on ``N = AᵀA``; the SVD when it is still moving (``exact``)."""
    if n_rows < 4:
        out[:] = np.nan
        return
    N = np.zeros((4, 4))
    for r in range(n_rows):
        for i in range(4):
            for j in range(4):
                N[i, j] += rows[r, i] * rows[r, j]
    # The relative ridge and floor of triangulation._solve.
    ridge = 1e-14 * (N[0, 0] + N[1, 1] + N[2, 2] + N[3, 3]) + 1e-30
    for i in range(4):
        N[i, i] += ridge
    piv = np.empty(4, np.int64)
    _lu_factor(N, piv)
    v = _lu_solve(N, piv, start)
    y = v
    for _ in range(iterations - 1):
        y = v
        v = _lu_solve(N, piv, v)
    ny = np.sqrt(np.sum(y * y))
    nv = np.sqrt(np.sum(v * v))
    y = y / ny
    v = v / nv
    if np.sum(v * y) < 0.0:
        v = -v
    moved = np.max(np.abs(v - y))
    if v[3] < 0.0:
        v = -v
    if exact and moved > tol:
        vh = np.linalg.svd(rows[:n_rows].copy())[2]
        v = vh[3].copy()
        if v[3] < 0.0:
            v = -v
    w = v[3]
    if not w > min_w:
        out[:] = np.nan
        return
    for i in range(3):
        out[i] = v[i] / w


@njit(cache=True, error_model="numpy")
def triangulate_points(
    xy: np.ndarray,
    P: np.ndarray,
    weights: np.ndarray,
    start: np.ndarray,
    iterations: int,
    tol: float,
    min_w: float,
) -> np.ndarray:
    """Every point from all its views: ``xy`` ``(C, M, 2)`` normalised coordinates
    (NaN missing), ``P`` ``(C, 3, 4)`` normalised-world poses, ``weights`` ``(C, M)``
    → ``(M, 3)`` in the normalised world (NaN: fewer than 2 views, or at infinity)."""
    n_cams, n_points = xy.shape[0], xy.shape[1]
    out = np.empty((n_points, 3))
    rows = np.empty((max(2 * n_cams, 4), 4))
    for m in range(n_points):
        n_rows = 0
        for c in range(n_cams):
            n_rows = _add_view(rows, n_rows, xy, P, weights, c, m)
        _eigen_point(rows, n_rows, start, iterations, tol, min_w, True, out[m])
    return out


@njit(cache=True, error_model="numpy")
def triangulate_point_pairs(
    xy: np.ndarray,
    P: np.ndarray,
    weights: np.ndarray,
    pairs: np.ndarray,
    start: np.ndarray,
    iterations: int,
    tol: float,
    min_w: float,
    exact: bool,
) -> np.ndarray:
    """Every point from each camera pair ``pairs`` ``(Q, 2)``: as
    :func:`triangulate_points`, → ``(Q, M, 3)`` (NaN where either view is missing)."""
    n_points = xy.shape[1]
    out = np.empty((len(pairs), n_points, 3))
    rows = np.empty((4, 4))
    for q in range(len(pairs)):
        a, b = pairs[q, 0], pairs[q, 1]
        for m in range(n_points):
            n_rows = _add_view(rows, 0, xy, P, weights, a, m)
            n_rows = _add_view(rows, n_rows, xy, P, weights, b, m)
            _eigen_point(rows, n_rows, start, iterations, tol, min_w, exact, out[q, m])
    return out


@njit(cache=True, error_model="numpy")
def normalize_px(
    px: np.ndarray,
    K: np.ndarray,
    dist: np.ndarray,
    distorted: np.ndarray,
    max_count: int,
    eps: float,
) -> np.ndarray:
    """Distorted pixels ``px`` ``(C, M, 2)`` → undistorted normalised coordinates
    ``(C, M, 2)`` of each camera (``K`` ``(C, 3, 3)``, ``dist`` ``(C, 5)`` OpenCV
    ``[k1, k2, p1, p2, k3]``); NaN stays NaN.

    A camera with distortion (``distorted[c]``) goes through OpenCV's iterative
    undistortion (``cv2.undistortPoints`` with the criteria ``max_count`` / ``eps``,
    its damped fixed-point iteration and its stopping tests, operation for
    operation: the same bits as OpenCV 5.1); one without, through the inverse of K
    (skew included) as :meth:`CameraModel.normalize`. One call for the whole rig
    instead of a cv2 call and a few numpy ones per camera."""
    n_cams, n_points = px.shape[0], px.shape[1]
    out = np.empty((n_cams, n_points, 2))
    big = np.finfo(np.float64).max
    for c in range(n_cams):
        fx, fy, cx, cy = K[c, 0, 0], K[c, 1, 1], K[c, 0, 2], K[c, 1, 2]
        skew = K[c, 0, 1]
        ifx = 1.0 / fx
        ify = 1.0 / fy
        k0, k1, k2, k3, k4 = dist[c, 0], dist[c, 1], dist[c, 2], dist[c, 3], dist[c, 4]
        for m in range(n_points):
            u = px[c, m, 0]
            v = px[c, m, 1]
            if not (np.isfinite(u) and np.isfinite(v)):
                out[c, m, 0] = np.nan
                out[c, m, 1] = np.nan
                continue
            if not distorted[c]:
                y = (v - cy) / fy
                out[c, m, 0] = (u - cx - skew * y) / fx
                out[c, m, 1] = y
                continue
            x = (u - cx) * ifx
            y = (v - cy) * ify
            x0 = x
            y0 = y
            error = big
            prev_error = big
            alpha = 1.0
            j = 0
            while j < max_count and not error < eps:
                r2 = x * x + y * y
                # OpenCV's rational model with k4..k6 = 0: numerator 1.
                icdist = 1.0 / (1.0 + ((k4 * r2 + k1) * r2 + k0) * r2)
                if icdist < 0:
                    x = (u - cx) * ifx
                    y = (v - cy) * ify
                    break
                delta_x = 2 * k2 * x * y + k3 * (r2 + 2 * x * x)
                delta_y = k2 * (r2 + 2 * y * y) + 2 * k3 * x * y
                new_x = (1.0 - alpha) * x + alpha * (x0 - delta_x) * icdist
                new_y = (1.0 - alpha) * y + alpha * (y0 - delta_y) * icdist
                # The error: the candidate distorted again, in px.
                r2 = new_x * new_x + new_y * new_y
                r4 = r2 * r2
                r6 = r4 * r2
                a1 = 2 * new_x * new_y
                a2 = r2 + 2 * new_x * new_x
                a3 = r2 + 2 * new_y * new_y
                cdist = 1 + k0 * r2 + k1 * r4 + k4 * r6
                xd = new_x * cdist + k2 * a1 + k3 * a2
                yd = new_y * cdist + k2 * a3 + k3 * a1
                ex = xd * fx + cx - u
                ey = yd * fy + cy - v
                error = np.sqrt(ex * ex + ey * ey)
                if error > prev_error:
                    alpha *= 0.5
                else:
                    x = new_x
                    y = new_y
                prev_error = error
                j += 1
            out[c, m, 0] = x
            out[c, m, 1] = y
    return out


def warm_up() -> None:
    """Run the kernels once with the argument types of :mod:`.triangulation`."""
    pc = np.array([[[0.1, 0.2, 2.0], [0.0, 0.0, -1.0]]])
    intrinsics = np.array([[500.0, 0.0, 320.0, 500.0, 240.0]])
    dist = np.zeros((1, 5))
    camera_to_px(pc, dist, intrinsics, True)
    camera_to_px(pc, dist, intrinsics, False)
    P = np.zeros((2, 3, 4))
    P[:, 0, 0] = P[:, 1, 1] = P[:, 2, 2] = 1.0
    P[1, 0, 3] = -1.0
    xy = np.array([[[0.1, 0.2]], [[-0.4, 0.2]]])
    w = np.ones((2, 1))
    start = np.array([0.1, 0.2, 0.3, 1.0])
    triangulate_points(xy, P, w, start, 3, 1e-9, 1e-12)
    pairs = np.array([[0, 1]], np.intp)
    triangulate_point_pairs(xy, P, w, pairs, start, 3, 1e-9, 1e-12, True)
    K = np.array([[[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]]] * 2)
    dist = np.array([[-0.1, 0.0, 0.0, 0.0, 0.0], [0.0] * 5])
    normalize_px(np.full((2, 1, 2), 100.0), K, dist, np.array([True, False]), 40, 1e-12)

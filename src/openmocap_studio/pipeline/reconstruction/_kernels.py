"""Compiled inner loop of the reprojection (:meth:`CameraArrays.project`): the lens
model and the intrinsics, per camera-frame point, in one pass instead of some 30
numpy operations on ``(C, M)`` temporaries.

Imported lazily (importing numba costs about half a second). ``cache=True``
(compiled once per machine), not ``nogil`` (they keep the interpreter lock: they
take microseconds on the capture thread, and releasing the lock around each let a
camera thread take it for up to a switch interval (1 ms) per call); :func:`warm_up`
runs it with the argument types of the hot path (pipeline/tracking/warm_up.py calls
it).

Every float is computed with the same IEEE operations in the same order as the
numpy expressions this loop replaces (no fastmath, so no fused multiply-add): the
pixels are the same bit for bit. The rotation (a matmul) stays in numpy."""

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


def warm_up() -> None:
    """Run the kernel once with the argument types of :meth:`CameraArrays.project`."""
    pc = np.array([[[0.1, 0.2, 2.0], [0.0, 0.0, -1.0]]])
    intrinsics = np.array([[500.0, 0.0, 320.0, 500.0, 240.0]])
    dist = np.zeros((1, 5))
    camera_to_px(pc, dist, intrinsics, True)
    camera_to_px(pc, dist, intrinsics, False)

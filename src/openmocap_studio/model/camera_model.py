"""A calibrated pinhole camera with OpenCV lens distortion.

Conventions (docs/architecture.md): world right-handed, Z up, millimetres (or
the calibration's units); ``x_cam = R @ X_world + t``; camera looks along its
+z axis, image x right and y down, pixel centres at integer coordinates.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

#: Stop criteria of the iterative undistortion (``cv2.undistortPoints``): shared by
#: :meth:`CameraModel.normalize` and the batched normalisation of a rig, which must
#: give the same numbers.
UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40, 1e-12)


def _as_matrix(value: object, shape: tuple[int, ...], name: str) -> np.ndarray:
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} is not numeric") from exc
    if array.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} has non-finite values")
    return array


@dataclass(frozen=True)
class CameraModel:
    """Intrinsics ``K`` (3, 3) px, distortion ``dist`` (5,) OpenCV ``[k1, k2, p1, p2, k3]``,
    pose ``R`` (3, 3) and ``t`` (3,) in world units, image size in px.

    Raises ValueError (naming the field) for a singular K, a non-rotation R or
    wrong shapes, so a calibration reader can report the file and camera.
    """

    id: str
    width: int
    height: int
    K: np.ndarray
    dist: np.ndarray = field(default_factory=lambda: np.zeros(5))
    R: np.ndarray = field(default_factory=lambda: np.eye(3))
    t: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        if int(self.width) <= 0 or int(self.height) <= 0:
            raise ValueError(f"image size must be positive, got {self.width}x{self.height}")
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))
        K = _as_matrix(self.K, (3, 3), "K")
        if K[0, 0] <= 0 or K[1, 1] <= 0 or abs(np.linalg.det(K)) < 1e-9:
            raise ValueError("K is singular (focal lengths must be positive)")
        if not np.allclose(K[2], [0.0, 0.0, 1.0]) or abs(K[1, 0]) > 1e-9:
            raise ValueError("K must be upper triangular with last row [0, 0, 1]")
        dist = np.asarray(self.dist, dtype=np.float64).reshape(-1)
        if len(dist) > 5 or not np.all(np.isfinite(dist)):
            raise ValueError("dist must be up to 5 finite numbers [k1, k2, p1, p2, k3]")
        dist = np.concatenate([dist, np.zeros(5 - len(dist))])
        R = _as_matrix(self.R, (3, 3), "R")
        if not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
            raise ValueError("R is not a rotation matrix (orthonormal, det +1)")
        t = _as_matrix(np.asarray(self.t, dtype=np.float64).reshape(-1), (3,), "t")
        for name, value in (("K", K), ("dist", dist), ("R", R), ("t", t)):
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    # ------------------------------------------------------------------ builders
    @classmethod
    def look_at(
        cls,
        id: str,
        eye: np.ndarray,
        target: np.ndarray,
        *,
        focal_px: float,
        width: int,
        height: int,
        up: np.ndarray | None = None,
        dist: np.ndarray | None = None,
    ) -> CameraModel:
        """A camera at ``eye`` (3,) looking at ``target`` (3,), image y pointing
        towards ``-up`` (default world +Z up), principal point at the image centre."""
        eye = np.asarray(eye, np.float64)
        forward = np.asarray(target, np.float64) - eye
        forward /= np.linalg.norm(forward)
        up = np.array([0.0, 0.0, 1.0]) if up is None else np.asarray(up, np.float64)
        right = np.cross(forward, up)
        if np.linalg.norm(right) < 1e-9:  # looking straight along up: pick any right
            right = np.cross(forward, [0.0, 1.0, 0.0])
        right /= np.linalg.norm(right)
        down = np.cross(forward, right)
        R = np.stack([right, down, forward])
        K = np.array(
            [[focal_px, 0.0, (width - 1) / 2.0], [0.0, focal_px, (height - 1) / 2.0], [0, 0, 1]]
        )
        return cls(id, width, height, K, np.zeros(5) if dist is None else dist, R, -R @ eye)

    # ---------------------------------------------------------------- geometry
    @property
    def center(self) -> np.ndarray:
        """Camera centre in world coordinates, (3,)."""
        return -self.R.T @ self.t

    @property
    def projection_matrix(self) -> np.ndarray:
        """``P = K [R | t]``, (3, 4), for undistorted pixel coordinates."""
        return self.K @ np.hstack([self.R, self.t[:, None]])

    @property
    def has_distortion(self) -> bool:
        return bool(np.any(self.dist != 0.0))

    def to_camera(self, points: np.ndarray) -> np.ndarray:
        """World points ``(N, 3)`` → camera-frame points ``(N, 3)`` (z = depth)."""
        points = np.asarray(points, np.float64).reshape(-1, 3)
        return points @ self.R.T + self.t

    def distort_normalized(self, xn: np.ndarray) -> np.ndarray:
        """Apply the lens model to normalized coordinates ``(N, 2)`` → distorted normalized."""
        k1, k2, p1, p2, k3 = self.dist
        x, y = xn[:, 0], xn[:, 1]
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
        yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
        return np.stack([xd, yd], axis=1)

    def project(self, points: np.ndarray) -> np.ndarray:
        """World points ``(N, 3)`` → distorted pixels ``(N, 2)``; NaN for points
        at or behind the camera plane."""
        pc = self.to_camera(points)
        z = pc[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            xn = pc[:, :2] / z[:, None]
        xd = self.distort_normalized(xn) if self.has_distortion else xn
        K = self.K
        px = np.stack(
            [K[0, 0] * xd[:, 0] + K[0, 1] * xd[:, 1] + K[0, 2], K[1, 1] * xd[:, 1] + K[1, 2]],
            axis=1,
        )
        px[z <= 1e-9] = np.nan
        return px

    def normalize(self, pixels: np.ndarray) -> np.ndarray:
        """Distorted pixels ``(N, 2)`` → undistorted normalized coordinates ``(N, 2)``
        (x/z, y/z in the camera frame). NaN rows stay NaN."""
        pixels = np.asarray(pixels, np.float64).reshape(-1, 2)
        out = np.full_like(pixels, np.nan)
        ok = np.all(np.isfinite(pixels), axis=1)
        if not np.any(ok):
            return out
        if self.has_distortion:
            und = cv2.undistortPoints(
                pixels[ok].reshape(-1, 1, 2),
                self.K,
                self.dist,
                criteria=UNDISTORT_CRITERIA,
            )
            out[ok] = und.reshape(-1, 2)
        else:
            K = self.K
            y = (pixels[ok, 1] - K[1, 2]) / K[1, 1]
            x = (pixels[ok, 0] - K[0, 2] - K[0, 1] * y) / K[0, 0]
            out[ok] = np.stack([x, y], axis=1)
        return out

    def undistort(self, pixels: np.ndarray) -> np.ndarray:
        """Distorted pixels ``(N, 2)`` → ideal (undistorted) pixels ``(N, 2)``,
        consistent with :attr:`projection_matrix`."""
        xn = self.normalize(pixels)
        K = self.K
        return np.stack(
            [K[0, 0] * xn[:, 0] + K[0, 1] * xn[:, 1] + K[0, 2], K[1, 1] * xn[:, 1] + K[1, 2]],
            axis=1,
        )

    def rays(self, pixels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rays through distorted pixels ``(N, 2)``: origin (3,) (the centre) and unit
        directions ``(N, 3)`` in world coordinates."""
        xn = self.normalize(pixels)
        d_cam = np.hstack([xn, np.ones((len(xn), 1))])
        d = d_cam @ self.R  # R.T @ d for each row
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        return self.center, d

    def in_image(self, pixels: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """``(N,)`` bool: pixel inside the image (with a margin in px), finite."""
        p = np.asarray(pixels, np.float64).reshape(-1, 2)
        with np.errstate(invalid="ignore"):
            return (
                (p[:, 0] >= -0.5 + margin)
                & (p[:, 0] <= self.width - 0.5 - margin)
                & (p[:, 1] >= -0.5 + margin)
                & (p[:, 1] <= self.height - 0.5 - margin)
            )

    @property
    def diagonal_px(self) -> float:
        return float(np.hypot(self.width, self.height))

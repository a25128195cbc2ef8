"""The compiled reprojection gives the numpy expressions' pixels exactly."""

from __future__ import annotations

import numpy as np
import pytest

from openmocap_studio.model.camera_model import CameraModel
from openmocap_studio.pipeline.reconstruction.triangulation import CameraArrays


def _project_numpy(arrays: CameraArrays, xyz: np.ndarray) -> np.ndarray:
    """The vectorised numpy form the kernel replaced."""
    R, t = arrays.poses[:, :, :3], arrays.poses[:, :, 3]
    pc = np.matmul(xyz, R.transpose(0, 2, 1)) + t[:, None, :]
    z = pc[:, :, 2]
    z = np.where(z > 1e-9, z, np.nan)
    x = pc[:, :, 0] / z
    y = pc[:, :, 1] / z
    if np.any(arrays.dist != 0.0):
        k1, k2, p1, p2, k3 = (arrays.dist[:, i : i + 1] for i in range(5))
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        x, y = (
            x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
            y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y,
        )
    K = arrays.K
    out = np.empty((*pc.shape[:2], 2))
    out[:, :, 0] = K[:, 0, 0, None] * x + K[:, 0, 1, None] * y + K[:, 0, 2, None]
    out[:, :, 1] = K[:, 1, 1, None] * y + K[:, 1, 2, None]
    return out


def _rig(rng: np.random.Generator, distorted: bool) -> list[CameraModel]:
    cams = []
    for i in range(int(rng.integers(1, 6))):
        eye = rng.normal(0, 3000, 3)
        K = np.array([[rng.uniform(300, 900), rng.uniform(-1, 1), 320.0], [0, 500.0, 240.0]])
        K = np.vstack([K, [0, 0, 1.0]])
        dist = rng.normal(0, [0.1, 0.05, 0.002, 0.002, 0.01]) if distorted and i % 2 else None
        cams.append(
            CameraModel.look_at(f"c{i}", eye, np.zeros(3), focal_px=600, width=640, height=480)
        )
        cams[-1] = CameraModel(
            f"c{i}", 640, 480, K, dist if dist is not None else np.zeros(5), cams[-1].R, cams[-1].t
        )
    return cams


@pytest.mark.parametrize("seed", range(12))
def test_project_is_the_numpy_lens_model(seed: int) -> None:
    rng = np.random.default_rng(seed)
    arrays = CameraArrays(_rig(rng, distorted=seed % 3 != 0))
    xyz = rng.normal(0, 2500, (int(rng.integers(0, 60)), 3))  # some behind cameras
    xyz[rng.random(len(xyz)) < 0.1] = np.nan
    assert np.array_equal(arrays.project(xyz), _project_numpy(arrays, xyz), equal_nan=True)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_normalize_is_opencvs_iterative_undistortion(seed: int) -> None:
    """The compiled undistortion against cv2.undistortPoints (the criteria of
    CameraModel.normalize): strong and weak lenses, tangential terms, the image's
    corners (where OpenCV's damping steps in), a camera with no distortion and skew,
    NaN points. The same bits with OpenCV 5.1; 1e-12 allows another version."""
    import cv2

    from openmocap_studio.model.camera_model import UNDISTORT_CRITERIA

    rng = np.random.default_rng(seed)
    cams = []
    for c in range(5):
        dist = np.array(
            [
                rng.uniform(-0.4, 0.2),
                rng.uniform(-0.2, 0.2),
                *rng.uniform(-0.01, 0.01, 2),
                rng.uniform(-0.1, 0.1),
            ]
        )
        cam = CameraModel.look_at(
            f"cam{c}", np.array([3000.0 * np.cos(c), 3000.0 * np.sin(c), 2000.0]), np.zeros(3),
            focal_px=rng.uniform(400.0, 1200.0), width=1280, height=1024,
            dist=np.zeros(5) if c == 4 else dist,
        )  # fmt: skip
        cams.append(cam)
    arrays = CameraArrays(cams)
    px = rng.uniform([-50.0, -50.0], [1330.0, 1074.0], (5, 300, 2))
    px[rng.random((5, 300)) < 0.05] = np.nan
    got = arrays.normalize(px)
    for c, cam in enumerate(cams):
        ok = np.isfinite(px[c, :, 0])
        assert np.all(np.isnan(got[c, ~ok]))
        if cam.has_distortion:
            want = cv2.undistortPoints(
                px[c, ok].reshape(-1, 1, 2), cam.K, cam.dist, criteria=UNDISTORT_CRITERIA
            ).reshape(-1, 2)
        else:
            want = cam.normalize(px[c, ok])
        np.testing.assert_allclose(got[c, ok], want, rtol=0, atol=1e-12)

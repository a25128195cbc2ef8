"""Synthetic camera rigs and markers with known ground truth for the reconstruction tests."""

from __future__ import annotations

import numpy as np

from openmocap_studio.model.calibration import Calibration
from openmocap_studio.model.camera_model import CameraModel

TARGET = np.array([0.0, 0.0, 1000.0])
K1 = np.array([-0.1, 0.0, 0.0, 0.0, 0.0])


def ring_rig(
    n_cameras: int,
    *,
    radius: float = 3000.0,
    height: float = 2000.0,
    focal_px: float = 600.0,
    dist: np.ndarray = K1,
    width: int = 1280,
    height_px: int = 1024,
) -> Calibration:
    """``n_cameras`` on a circle (mm) around the volume, all looking at TARGET, with
    lens distortion (k1 = -0.1 by default); ids cam0, cam1, ..."""
    cams = []
    for c in range(n_cameras):
        a = 2.0 * np.pi * c / n_cameras + 0.3
        # Alternate heights a little so no two cameras are mirror images.
        eye = np.array([radius * np.cos(a), radius * np.sin(a), height + 150.0 * (c % 2)])
        cams.append(
            CameraModel.look_at(
                f"cam{c}", eye, TARGET, focal_px=focal_px, width=width, height=height_px, dist=dist
            )
        )
    return Calibration(tuple(cams))


def markers(n: int, seed: int = 0, half: float = 800.0) -> np.ndarray:
    """``(n, 3)`` mm points uniform in a cube of half-size ``half`` around TARGET."""
    rng = np.random.default_rng(seed)
    return TARGET + rng.uniform(-half, half, (n, 3))


def project(calibration: Calibration, xyz: np.ndarray) -> np.ndarray:
    """Ground-truth distorted px ``(C, M, 2)``, through CameraModel.project."""
    return np.stack([cam.project(xyz) for cam in calibration.cameras])


def rms_3d(a: np.ndarray, b: np.ndarray) -> float:
    """RMS Euclidean distance (mm) between two ``(M, 3)`` point sets."""
    return float(np.sqrt(np.mean(np.sum((a - b) ** 2, axis=1))))

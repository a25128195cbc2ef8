"""POIs straight from ground truth: what a perfect detector would report for known
3D markers (tests and benchmarks of tracking and labelling without rendering).

Each marker inside a camera's image is one POI at its projection plus Gaussian
noise, with the blob area a disk of ``marker_radius_mm`` would have at its depth
(the capture stage tells merged blobs by area); POIs come in a shuffled order,
as a detector does not know names.
"""

from __future__ import annotations

import numpy as np

from openmocap_studio.model.calibration import Calibration
from openmocap_studio.model.pois import POIs
from openmocap_studio.pipeline.reconstruction.triangulation import CameraArrays


def pois_from_truth(
    calibration: Calibration,
    xyz: np.ndarray,
    rng: np.random.Generator,
    *,
    noise_px: float = 0.15,
    marker_radius_mm: float = 12.0,
    arrays: CameraArrays | None = None,
) -> tuple[dict[str, POIs], np.ndarray]:
    """``xyz`` ``(M, 3)`` mm (NaN rows: not there) → ``({camera id: POIs}, visible)``
    with ``visible`` ``(C, M)`` bool: the marker is in front of and inside camera c."""
    arrays = arrays or CameraArrays(calibration.cameras)
    projected = arrays.project(np.asarray(xyz, np.float64))  # (C, M, 2)
    out: dict[str, POIs] = {}
    visible = np.zeros(projected.shape[:2], bool)
    for c, cam in enumerate(calibration.cameras):
        px = projected[c]
        ok = np.isfinite(px).all(axis=1)
        ok[ok] = cam.in_image(px[ok])
        visible[c] = ok
        idx = np.flatnonzero(ok)
        idx = idx[rng.permutation(len(idx))]
        xy = px[idx] + rng.normal(0.0, noise_px, (len(idx), 2))
        depth = cam.to_camera(xyz[idx])[:, 2]
        area = np.pi * (marker_radius_mm * 0.5 * (cam.K[0, 0] + cam.K[1, 1]) / depth) ** 2
        out[cam.id] = POIs(xy, area, np.full(len(idx), 255.0))
    return out, visible

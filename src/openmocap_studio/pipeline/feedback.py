"""3D → 2D feedback: what the reconstruction tells each camera's tracker.

Two things flow back from the 3D result to the per-camera trackers (this is what
makes N cameras better than two; see docs/architecture.md):

- *hints* for the next frame: each marker's constant-velocity 3D prediction
  reprojected into every camera, so a tracker follows a marker through a crossing
  in its own view and picks up a marker that came into view;
- *repairs* for this frame: where a camera's 2D point for a marker was rejected
  by the robust reconstruction (a label swapped in that view), the reprojection
  of the 3D point says where the label belongs.
"""

from __future__ import annotations

import numpy as np

from openmocap_studio.model.calibration import Calibration
from openmocap_studio.model.reconstruction import Reconstruction
from openmocap_studio.pipeline.reconstruction.triangulation import CameraArrays

Points2D = dict[str, tuple[float, float]]


def project_markers(cameras: Calibration | CameraArrays, xyz: np.ndarray) -> np.ndarray:
    """``(M, 3)`` world points → ``(C, M, 2)`` distorted px in camera order; NaN where a
    point is missing, behind the camera or outside the image. Pass prebuilt
    :class:`CameraArrays` on hot paths."""
    arrays = cameras if isinstance(cameras, CameraArrays) else CameraArrays(cameras)
    out = arrays.project(xyz)
    w = np.array([c.width for c in arrays.cameras], np.float64)[:, None]
    h = np.array([c.height for c in arrays.cameras], np.float64)[:, None]
    with np.errstate(invalid="ignore"):
        inside = (
            (out[:, :, 0] >= -0.5)
            & (out[:, :, 0] <= w - 0.5)
            & (out[:, :, 1] >= -0.5)
            & (out[:, :, 1] <= h - 0.5)
        )
    out[~inside] = np.nan
    return out


class MarkerPredictor:
    """Constant-velocity 3D prediction of every marker from its last two positions.

    A marker lost for more than ``max_gap`` frames gets no prediction (its last
    position is too old to guide a tracker).
    """

    def __init__(self, n_markers: int, max_gap: int = 10) -> None:
        self.max_gap = max_gap
        self._last = np.full((n_markers, 3), np.nan)
        self._velocity = np.zeros((n_markers, 3))
        self._moving = np.zeros(n_markers, bool)  # velocity measured (two frames in a row)
        self._age = np.full(n_markers, np.iinfo(np.int32).max // 2, np.int64)

    def adopt(self, other: MarkerPredictor, source: np.ndarray) -> None:
        """Take the history of ``other``'s marker ``source[m]`` for each marker m
        (``source[m] < 0``: none), when the marker list changes."""
        have = source >= 0
        self._last[have] = other._last[source[have]]
        self._velocity[have] = other._velocity[source[have]]
        self._moving[have] = other._moving[source[have]]
        self._age[have] = other._age[source[have]]

    def observe(self, xyz: np.ndarray) -> None:
        """Feed one frame's ``(M, 3)`` result (NaN = not reconstructed)."""
        valid = np.all(np.isfinite(xyz), axis=1)
        fresh = valid & (self._age == 0)  # seen last frame too: velocity is one frame's motion
        self._velocity[fresh] = xyz[fresh] - self._last[fresh]
        self._velocity[valid & ~fresh] = 0.0
        self._moving[valid] = fresh[valid]
        self._last[valid] = xyz[valid]
        self._age[valid] = 0
        self._age[~valid] += 1

    def predict(self) -> np.ndarray:
        """``(M, 3)`` expected positions at the next frame, NaN where unknown."""
        out = self._last + self._velocity * (self._age[:, None] + 1)
        out[self._age > self.max_gap] = np.nan
        return out

    @property
    def velocity_known(self) -> np.ndarray:
        """``(M,)`` bool: the velocity was measured (seen two frames in a row since the
        marker was last lost)."""
        return self._moving.copy()


def hints_by_camera(
    calibration: Calibration, names: tuple[str, ...], projected: np.ndarray
) -> dict[str, Points2D]:
    """``(C, M, 2)`` projected predictions (:func:`project_markers`) as
    ``{camera_id: {name: (x, y)}}``."""
    out: dict[str, Points2D] = {}
    for c, cam in enumerate(calibration.cameras):
        ok = np.all(np.isfinite(projected[c]), axis=1)
        out[cam.id] = {
            names[m]: (float(projected[c, m, 0]), float(projected[c, m, 1]))
            for m in np.flatnonzero(ok)
        }
    return out


def repairs_by_camera(
    calibration: Calibration, reconstruction: Reconstruction, arrays: CameraArrays | None = None
) -> dict[str, Points2D]:
    """Where a camera's point was rejected, the reprojection of the 3D marker:
    ``{camera_id: {name: (x, y)}}`` (only cameras with something to repair)."""
    out: dict[str, Points2D] = {}
    rejected = reconstruction.rejected & reconstruction.valid[:, None]
    if not np.any(rejected):
        return out
    projected = project_markers(arrays or calibration, reconstruction.xyz)
    for c, cam in enumerate(calibration.cameras):
        ms = np.flatnonzero(rejected[:, c] & np.all(np.isfinite(projected[c]), axis=1))
        if len(ms):
            out[cam.id] = {
                reconstruction.names[m]: (float(projected[c, m, 0]), float(projected[c, m, 1]))
                for m in ms
            }
    return out

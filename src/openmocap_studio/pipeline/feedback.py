"""3D → 2D feedback: what the reconstruction tells each camera's tracker.

Two things flow back from the 3D result to the per-camera trackers (this is what
makes N cameras better than two; see docs/architecture.md):

- *hints* for a frame: each marker's constant-velocity 3D prediction
  reprojected into every camera, so a tracker follows a marker through a crossing
  in its own view and picks up a marker that came into view;
- *repairs* for this frame: where a camera's 2D point for a marker was rejected
  by the robust reconstruction (a label swapped in that view), the reprojection
  of the 3D point says where the label belongs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from openmocap_studio.model.calibration import Calibration
from openmocap_studio.model.reconstruction import Reconstruction
from openmocap_studio.pipeline.reconstruction.triangulation import CameraArrays

# {name: (x, y)} px (a hint may carry a third value: its gate radius px).
Points2D = dict[str, tuple[float, ...]]


def project_markers(cameras: Calibration | CameraArrays, xyz: np.ndarray) -> np.ndarray:
    """``(M, 3)`` world points → ``(C, M, 2)`` distorted px in camera order; NaN where a
    point is missing, behind the camera or outside the image. Pass prebuilt
    :class:`CameraArrays` on hot paths."""
    arrays = cameras if isinstance(cameras, CameraArrays) else CameraArrays(cameras)
    out = arrays.project(xyz)
    w, h = arrays.width_px, arrays.height_px  # (C, 1) each
    with np.errstate(invalid="ignore"):
        inside = (
            (out[:, :, 0] >= -0.5)
            & (out[:, :, 0] <= w - 0.5)
            & (out[:, :, 1] >= -0.5)
            & (out[:, :, 1] <= h - 0.5)
        )
    out[~inside] = np.nan
    return out


_NEVER = np.iinfo(np.int64).min // 4


@dataclass(frozen=True)
class Prediction:
    """An immutable copy of a predictor's state (what a camera thread may read while
    the capture thread goes on): last positions ``(M, 3)``, velocities ``(M, 3)`` per
    frame, the frame index each marker was last seen at ``(M,)``, velocity known."""

    last: np.ndarray
    velocity: np.ndarray
    last_index: np.ndarray
    moving: np.ndarray
    current: int
    max_gap: int

    def at(self, index: int | None = None) -> np.ndarray:
        """``(M, 3)`` expected positions at frame ``index`` (default: the frame after
        the last one seen), NaN where unknown."""
        index = self.current + 1 if index is None else int(index)
        steps = (index - self.last_index).astype(np.float64)
        out = self.last + self.velocity * steps[:, None]
        # Lost for more than max_gap frames before ``index``: too old to guide anyone.
        out[np.abs(steps) - 1 > self.max_gap] = np.nan
        return out


class MarkerPredictor:
    """Constant-velocity 3D prediction of every marker from its last two positions,
    by frame index (a frame set that skipped indices, as free-running cameras that
    drop frames do, still gives per-frame velocities).

    A marker lost for more than ``max_gap`` frames gets no prediction (its last
    position is too old to guide a tracker).
    """

    def __init__(self, n_markers: int, max_gap: int = 10) -> None:
        self.max_gap = max_gap
        self._last = np.full((n_markers, 3), np.nan)
        self._velocity = np.zeros((n_markers, 3))
        self._moving = np.zeros(n_markers, bool)  # velocity measured
        self._last_index = np.full(n_markers, _NEVER, np.int64)
        self._current = -1

    def adopt(self, other: MarkerPredictor, source: np.ndarray) -> None:
        """Take the history of ``other``'s marker ``source[m]`` for each marker m
        (``source[m] < 0``: none), when the marker list changes."""
        have = source >= 0
        self._last[have] = other._last[source[have]]
        self._velocity[have] = other._velocity[source[have]]
        self._moving[have] = other._moving[source[have]]
        self._last_index[have] = other._last_index[source[have]]
        self._current = other._current

    def observe(self, xyz: np.ndarray, index: int | None = None) -> None:
        """Feed frame ``index``'s ``(M, 3)`` result (NaN = not reconstructed); without
        an index, the frame after the last one."""
        index = self._current + 1 if index is None else int(index)
        valid = np.isfinite(xyz).all(axis=1)
        dt = index - self._last_index
        # Seen in the previous frame set: the velocity is the motion per frame since
        # (more than one frame when whole frame sets were dropped in between).
        fresh = valid & (self._last_index == self._current) & (dt >= 1)
        self._velocity[fresh] = (xyz[fresh] - self._last[fresh]) / dt[fresh, None]
        self._velocity[valid & ~fresh] = 0.0
        self._moving[valid] = fresh[valid]
        self._last[valid] = xyz[valid]
        self._last_index[valid] = index
        self._current = max(self._current, index)

    def amend(self, xyz: np.ndarray, index: int, changed: np.ndarray) -> None:
        """Frame ``index``'s result was changed after :meth:`observe` for the markers
        ``changed`` ``(M,)`` bool (a labeller named or unnamed them): those now NaN are
        forgotten (no prediction), the others start again from ``xyz`` with their
        velocity unknown."""
        valid = np.isfinite(xyz).all(axis=1)
        gone = changed & ~valid
        self._last[gone] = np.nan
        self._last_index[gone] = _NEVER
        placed = changed & valid
        self._last[placed] = xyz[placed]
        self._last_index[placed] = int(index)
        self._velocity[changed] = 0.0
        self._moving[changed] = False

    def snapshot(self) -> Prediction:
        return Prediction(
            self._last.copy(),
            self._velocity.copy(),
            self._last_index.copy(),
            self._moving.copy(),
            self._current,
            self.max_gap,
        )

    def predict(self, index: int | None = None) -> np.ndarray:
        """``(M, 3)`` expected positions at frame ``index`` (default: the next one),
        NaN where unknown."""
        # The state itself, not a snapshot's copies: ``at`` only reads it.
        return Prediction(
            self._last, self._velocity, self._last_index, self._moving, self._current, self.max_gap
        ).at(index)

    def frames_ahead(self, index: int) -> np.ndarray:
        """``(M,)`` int: how many frames a prediction for frame ``index`` reaches past
        each marker's last sighting (1 = the next frame; at least 1)."""
        return np.maximum(int(index) - self._last_index, 1)

    @property
    def velocity_known(self) -> np.ndarray:
        """``(M,)`` bool: the velocity was measured (seen in two frame sets in a row
        since the marker was last lost)."""
        return self._moving.copy()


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

"""The 3D result of one frame set."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Reconstruction:
    """Labelled 3D markers of one frame set.

    Attributes:
        index: frame index; time_s: seconds from the take start.
        names: the M marker names (every label known to the session, in a fixed order).
        xyz: ``(M, 3)`` float64 in calibration units (mm), NaN where not reconstructed.
        residual_px: ``(M,)`` RMS reprojection error over the cameras used, NaN if none.
        camera_ids: the C cameras of the calibration, in order.
        used: ``(M, C)`` bool, the camera's 2D point went into the marker.
        rejected: ``(M, C)`` bool, the camera had a 2D point for the marker but it
            disagreed with the others (over the tolerance) and was dropped.
    """

    index: int
    time_s: float
    names: tuple[str, ...]
    xyz: np.ndarray
    residual_px: np.ndarray
    camera_ids: tuple[str, ...] = ()
    used: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), bool))
    rejected: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), bool))

    def __post_init__(self) -> None:
        m, c = len(self.names), len(self.camera_ids)
        object.__setattr__(self, "names", tuple(self.names))
        object.__setattr__(self, "camera_ids", tuple(self.camera_ids))
        object.__setattr__(self, "xyz", np.asarray(self.xyz, np.float64).reshape(m, 3))
        object.__setattr__(self, "residual_px", np.asarray(self.residual_px, np.float64).reshape(m))
        for name in ("used", "rejected"):
            value = np.asarray(getattr(self, name), bool)
            if value.size == 0:
                value = np.zeros((m, c), bool)
            object.__setattr__(self, name, value.reshape(m, c))

    @property
    def valid(self) -> np.ndarray:
        """``(M,)`` bool: the marker has a 3D position."""
        return np.isfinite(self.xyz).all(axis=1)

    @property
    def n_cameras(self) -> np.ndarray:
        """``(M,)`` int: cameras used per marker."""
        return self.used.sum(axis=1)

    def as_dict(self) -> dict[str, tuple[float, float, float]]:
        """``{name: (x, y, z)}`` of the reconstructed markers."""
        return {
            n: (float(p[0]), float(p[1]), float(p[2]))
            for n, p, ok in zip(self.names, self.xyz, self.valid, strict=True)
            if ok
        }

"""Marker trajectories over a whole take (a TRC/C3D file in memory)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class MarkerTrajectories:
    """Labelled 3D marker positions over time.

    Attributes:
        names: the M marker names.
        xyz: ``(F, M, 3)`` float64 in ``units``; NaN where a marker is missing.
        rate_hz: frames per second.
        units: ``"mm"``, ``"m"`` or ``"unitless"``.
        first_frame: the frame number of row 0 as written in the file (TRC counts from 1).
        time_s: ``(F,)`` seconds of each row (``(first_frame - 1 + i) / rate`` if the
            file had none).
    """

    names: list[str]
    xyz: np.ndarray
    rate_hz: float
    units: str = "mm"
    first_frame: int = 1
    time_s: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.names = [str(n) for n in self.names]
        self.xyz = np.asarray(self.xyz, np.float64)
        if self.xyz.ndim != 3 or self.xyz.shape[1:] != (len(self.names), 3):
            raise ValueError(f"xyz must be (frames, {len(self.names)}, 3), got {self.xyz.shape}")
        if not self.rate_hz > 0:
            raise ValueError(f"rate must be positive, got {self.rate_hz}")
        if self.time_s is None:
            self.time_s = (self.first_frame - 1 + np.arange(len(self.xyz))) / self.rate_hz
        self.time_s = np.asarray(self.time_s, np.float64).reshape(len(self.xyz))

    @property
    def n_frames(self) -> int:
        return int(self.xyz.shape[0])

    @property
    def n_markers(self) -> int:
        return len(self.names)

    def marker(self, name: str) -> np.ndarray:
        """``(F, 3)`` positions of one marker."""
        return self.xyz[:, self.names.index(name)]

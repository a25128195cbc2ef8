"""Points of interest (marker blobs) found in one image."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


def _empty2() -> np.ndarray:
    return np.zeros((0, 2), np.float64)


def _empty1() -> np.ndarray:
    return np.zeros(0, np.float64)


@dataclass(frozen=True)
class POIs:
    """The blobs of one image.

    Attributes:
        xy: ``(N, 2)`` float64 sub-pixel centroids, pixels, ``(x, y)`` with the
            centre of the top-left pixel at ``(0, 0)``.
        area: ``(N,)`` float64 blob areas in pixels above the threshold.
        peak: ``(N,)`` float64 brightest pixel value of each blob (0–255).
    """

    xy: np.ndarray = field(default_factory=_empty2)
    area: np.ndarray = field(default_factory=_empty1)
    peak: np.ndarray = field(default_factory=_empty1)

    def __post_init__(self) -> None:
        xy = np.asarray(self.xy, np.float64).reshape(-1, 2)
        object.__setattr__(self, "xy", xy)
        n = len(xy)
        for name in ("area", "peak"):
            value = np.asarray(getattr(self, name), np.float64).reshape(-1)
            if len(value) == 0 and n:
                value = np.full(n, np.nan)
            if len(value) != n:
                raise ValueError(f"POIs.{name} has {len(value)} entries for {n} centroids")
            object.__setattr__(self, name, value)

    def __len__(self) -> int:
        return len(self.xy)

    def nearest(self, x: float, y: float) -> tuple[int, float]:
        """Index of the POI nearest to ``(x, y)`` and its distance in px (``(-1, inf)`` if none)."""
        if not len(self.xy):
            return -1, float("inf")
        d = np.hypot(self.xy[:, 0] - x, self.xy[:, 1] - y)
        i = int(np.argmin(d))
        return i, float(d[i])

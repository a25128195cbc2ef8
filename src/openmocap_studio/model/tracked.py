"""Labelled 2D points of one camera at one frame (the tracker's output)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from openmocap_studio.model.pois import POIs


@dataclass(frozen=True)
class TrackedPoints:
    """What a tracker knows about its camera's labels after one frame.

    Attributes:
        names: the M labels the tracker holds (measured or coasting).
        xy: ``(M, 2)`` float64 px (distorted image coordinates): the matched POI's
            centroid, or the predicted position while coasting.
        poi_index: ``(M,)`` int index into ``pois`` of the POI feeding each label,
            -1 while the label coasts (no POI this frame). A POI feeds at most one label.
        pois: every POI detected in the frame.
    """

    names: tuple[str, ...] = ()
    xy: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    poi_index: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    pois: POIs = field(default_factory=POIs)

    def __post_init__(self) -> None:
        object.__setattr__(self, "names", tuple(self.names))
        object.__setattr__(self, "xy", np.asarray(self.xy, np.float64).reshape(-1, 2))
        object.__setattr__(self, "poi_index", np.asarray(self.poi_index, np.int64).reshape(-1))
        if not (len(self.names) == len(self.xy) == len(self.poi_index)):
            raise ValueError("TrackedPoints names, xy and poi_index differ in length")

    @property
    def measured(self) -> np.ndarray:
        """``(M,)`` bool: the label has a POI this frame."""
        return self.poi_index >= 0

    def measured_points(self) -> dict[str, tuple[float, float]]:
        """``{name: (x, y)}`` of the labels that have a POI this frame."""
        return {
            n: (float(p[0]), float(p[1]))
            for n, p, i in zip(self.names, self.xy, self.poi_index, strict=True)
            if i >= 0
        }

    @property
    def unlabelled(self) -> np.ndarray:
        """Indices of the POIs no label uses, ``(K,)`` int."""
        used = np.zeros(len(self.pois), bool)
        used[self.poi_index[self.poi_index >= 0]] = True
        return np.flatnonzero(~used)

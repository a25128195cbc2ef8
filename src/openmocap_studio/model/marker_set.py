"""Marker sets (file-formats.md §7): the markers of one subject or object, with a
reference pose and the segments whose markers move together, used to label
3D markers with no clicks (what Vicon calls a labelling skeleton, Motive a
marker set or rigid-body asset)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

#: Default slack of a rigid body's distances over its positions: mm + fraction.
RIGID_TOLERANCE_MM = 3.0
RIGID_TOLERANCE_FRACTION = 0.01
#: Default slack of a non-rigid segment's distances over its reference pose
#: (skin moves over bone): a fraction of the distance.
SKIN_TOLERANCE_FRACTION = 0.15


@dataclass(frozen=True)
class Segment:
    """Markers that move together. ``rigid``: a rigid body, whose pose (world from
    the frame of the markers' ``position``) is solved every frame."""

    name: str
    markers: tuple[str, ...]
    rigid: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "markers", tuple(self.markers))


@dataclass(frozen=True)
class DistanceStats:
    """A marker pair's distance over a learning take, mm: its range and spread."""

    a: str
    b: str
    mean: float
    std: float
    min: float
    max: float


@dataclass(frozen=True)
class MarkerSet:
    """A subject's or an object's markers.

    Attributes:
        names: the M marker names (unique).
        positions: ``(M, 3)`` float64 in ``units``: each marker in the reference pose
            (the marker set's own frame); NaN rows where not given.
        segments: groups of markers that move together (each name at most once per
            segment; a marker may belong to several segments).
        units: the positions' and distances' units (``"mm"``).
        distances: learned distance statistics of marker pairs (``markerset``);
            empty for a hand-written set.
        extra: the document's keys this reader does not know, kept on rewrite.
    """

    names: tuple[str, ...]
    positions: np.ndarray
    segments: tuple[Segment, ...] = ()
    units: str = "mm"
    distances: tuple[DistanceStats, ...] = ()
    extra: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "names", tuple(self.names))
        object.__setattr__(self, "segments", tuple(self.segments))
        object.__setattr__(self, "distances", tuple(self.distances))
        pos = np.asarray(self.positions, np.float64).reshape(len(self.names), 3)
        object.__setattr__(self, "positions", pos)
        if len(set(self.names)) != len(self.names):
            raise ValueError("marker names must be unique")
        known = set(self.names)
        for seg in self.segments:
            missing = [m for m in seg.markers if m not in known]
            if missing:
                raise ValueError(f"segment {seg.name!r} names unknown markers {missing}")

    def __len__(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        return self.names.index(name)

    @property
    def rigid_bodies(self) -> tuple[Segment, ...]:
        return tuple(s for s in self.segments if s.rigid)

    def body_positions(self, body: Segment) -> np.ndarray:
        """``(K, 3)`` the body's markers in its own frame (its ``position``s)."""
        return self.positions[[self.index(m) for m in body.markers]]

    def distance_bounds(
        self,
        *,
        rigid_mm: float = RIGID_TOLERANCE_MM,
        rigid_fraction: float = RIGID_TOLERANCE_FRACTION,
        skin_fraction: float = SKIN_TOLERANCE_FRACTION,
        learned_sigmas: float = 4.0,
        learned_margin_mm: float = 5.0,
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(lo, hi)``, each ``(M, M)`` float64 mm: the range each marker pair's
        distance may take; NaN where nothing is known about the pair.

        From, first found wins: rigid bodies' positions (± ``rigid_mm`` +
        ``rigid_fraction``), learned statistics (their measured range widened by
        ``learned_margin_mm`` and ``learned_sigmas`` std: what the markers really
        did), non-rigid segments' reference pose (± ``skin_fraction``)."""
        m = len(self.names)
        lo = np.full((m, m), np.nan)
        hi = np.full((m, m), np.nan)
        slot = {n: i for i, n in enumerate(self.names)}

        def offer(i: int, j: int, low: float, high: float) -> None:
            # Keep the tightest range offered for the pair.
            if np.isnan(lo[i, j]) or high - low < hi[i, j] - lo[i, j]:
                lo[i, j] = lo[j, i] = max(low, 0.0)
                hi[i, j] = hi[j, i] = high

        def pairs(seg: Segment) -> list[tuple[int, int, float]]:
            idx = [slot[n] for n in seg.markers]
            out = []
            for u, i in enumerate(idx):
                for j in idx[u + 1 :]:
                    d = float(np.linalg.norm(self.positions[i] - self.positions[j]))
                    if np.isfinite(d):
                        out.append((i, j, d))
            return out

        for seg in self.rigid_bodies:
            for i, j, d in pairs(seg):
                slack = rigid_mm + rigid_fraction * d
                offer(i, j, d - slack, d + slack)
        for s in self.distances:
            if s.a not in slot or s.b not in slot:
                continue
            i, j = slot[s.a], slot[s.b]
            slack = learned_margin_mm + learned_sigmas * s.std
            if np.isnan(lo[i, j]):  # a rigid body's own positions stay the tightest
                lo[i, j] = lo[j, i] = max(s.min - slack, 0.0)
                hi[i, j] = hi[j, i] = s.max + slack
        # A skin segment's reference pose only where nothing was measured.
        for seg in self.segments:
            if seg.rigid:
                continue
            for i, j, d in pairs(seg):
                if np.isnan(lo[i, j]):
                    slack = skin_fraction * d
                    offer(i, j, d - slack, d + slack)
        np.fill_diagonal(lo, 0.0)
        np.fill_diagonal(hi, 0.0)
        return lo, hi


def marker_set_from_positions(
    names: Sequence[str],
    positions: np.ndarray,
    segments: Sequence[Segment] = (),
    units: str = "mm",
) -> MarkerSet:
    """A hand-made marker set (no learned statistics)."""
    return MarkerSet(tuple(names), np.asarray(positions, np.float64), tuple(segments), units)

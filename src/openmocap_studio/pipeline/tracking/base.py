"""The tracker stage."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Iterator, Mapping

import numpy as np

from openmocap_studio.model.pois import POIs
from openmocap_studio.model.tracked import TrackedPoints
from openmocap_studio.pipeline.stage import Stage
from openmocap_studio.registry import Registry

# {label: (x, y)} px, or (x, y, radius_px) for a hint less sure than usual.
Hints = Mapping[str, tuple[float, ...]]


class HintArray(Mapping[str, tuple[float, ...]]):
    """One camera's hints as arrays (what the capture stage makes on the hot path):
    a read-only :data:`Hints` mapping, so any tracker can take it, whose arrays a
    tracker may use directly instead of one Python tuple per label.

    Attributes:
        names: ``(H,)`` the labels, distinct.
        xy: ``(H, 2)`` float64 distorted px, finite.
        radius: ``(H,)`` float64 px gate of an unsure hint, NaN for a sure hint
            (the tracker's own ``hint_radius_px``).
    """

    __slots__ = ("_index", "names", "radius", "xy")

    def __init__(self, names: tuple[str, ...], xy: np.ndarray, radius: np.ndarray) -> None:
        self.names = tuple(names)
        self.xy = np.asarray(xy, np.float64).reshape(-1, 2)
        self.radius = np.asarray(radius, np.float64).reshape(-1)
        if not (len(self.names) == len(self.xy) == len(self.radius)):
            raise ValueError("HintArray names, xy and radius differ in length")
        self._index: dict[str, int] | None = None

    @property
    def sure(self) -> np.ndarray:
        """``(H,)`` bool: the hint is sure (no radius of its own)."""
        return np.isnan(self.radius)

    def __getitem__(self, name: str) -> tuple[float, ...]:
        if self._index is None:
            self._index = {n: i for i, n in enumerate(self.names)}
        i = self._index[name]
        x, y = float(self.xy[i, 0]), float(self.xy[i, 1])
        r = float(self.radius[i])
        return (x, y) if r != r else (x, y, r)

    def __iter__(self) -> Iterator[str]:
        return iter(self.names)

    def __len__(self) -> int:
        return len(self.names)

    def __repr__(self) -> str:
        return f"HintArray({dict(self.items())!r})"


class AbstractTracker(Stage, ABC):
    """Keeps labels on the POIs of one camera over time.

    One instance per camera. ``update`` is called once per frame with that
    frame's POIs and, optionally, ``hints``: where each label should be this
    frame according to the 3D reconstruction of the previous frames (the
    reprojected 3D prediction), in distorted px. A hint replaces the tracker's
    own prediction for that label and lets it pick up a label it has lost or
    never had (a marker that came into view) when an unclaimed POI lies near
    the hint. One POI feeds at most one label.

    ``update`` may be given the frame's ``index``: frames left out between two
    updates (an overloaded capture skips whole frame sets) are then predicted
    over, so the motion model, coast counts and ``max_coast_frames`` count
    frames, not updates. Without an index, every update is the next frame.
    """

    def reset(self, width: int, height: int) -> None:
        """Forget every label; the image is ``width`` x ``height`` px."""
        self.width, self.height = int(width), int(height)
        self.clear_labels()

    @abstractmethod
    def update(
        self, pois: POIs, hints: Hints | None = None, *, index: int | None = None
    ) -> TrackedPoints:
        """Advance to frame ``index`` (default: the next frame) and associate labels
        with its ``pois``."""

    def current(self) -> TrackedPoints:
        """The labels as they stand now (after ``set_label`` / ``correct``) on the last
        frame's POIs, without advancing a frame."""
        raise NotImplementedError(f"{type(self).__name__} does not report its current labels")

    @abstractmethod
    def set_label(self, name: str, x: float, y: float) -> bool:
        """Name the POI of the last frame nearest to ``(x, y)`` px (the user's click).

        The name leaves any POI that had it; a POI that had another name loses it.
        Returns False (and changes nothing) when there is no POI near enough.
        """

    @abstractmethod
    def correct(self, name: str, x: float, y: float) -> None:
        """The 3D reconstruction says ``name`` is at ``(x, y)`` px this frame: rebind the
        label to the POI nearest to that point (or coast from it when there is none),
        resetting its velocity. Used to undo a swap made in this view."""

    @abstractmethod
    def remove_label(self, name: str) -> None:
        """Drop one label."""

    @abstractmethod
    def clear_labels(self) -> None:
        """Drop every label."""

    @property
    @abstractmethod
    def labels(self) -> list[str]:
        """Names currently held (measured or coasting)."""


TRACKERS: Registry[AbstractTracker] = Registry("tracker")

"""The POI detector stage."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import Any

import numpy as np

from openmocap_studio.model.pois import POIs
from openmocap_studio.pipeline.stage import Stage
from openmocap_studio.registry import Registry


class AbstractPOIDetector(Stage, ABC):
    """Finds marker blobs in one grayscale image.

    ``detect`` takes a ``(H, W)`` uint8 image and returns :class:`POIs` with
    sub-pixel centroids in px. Implementations must be safe to call from one
    worker thread per camera (one detector instance per camera).
    """

    @abstractmethod
    def detect(self, image: np.ndarray) -> POIs:
        """``(H, W)`` uint8 → POIs (centroids ``(N, 2)`` px, area px, peak 0–255)."""

    def set_mask(self, mask: np.ndarray | None) -> None:
        """``(H, W)`` bool, True where blobs are ignored (static reflections); None clears."""
        self.mask = None if mask is None else np.asarray(mask, bool)

    def warm_up(self, width: int, height: int) -> None:
        """Compile / allocate what the first frame would (a black frame), without
        counting it as a frame of the camera."""
        self.detect(np.zeros((height, width), np.uint8))

    def tune(self, images: Sequence[np.ndarray]) -> Any:
        """Choose automatic settings from these frames of this camera (frames spread
        over a take), if the detector has any; returns what was chosen or None."""
        return None

    def retune(self) -> None:
        """Choose automatic settings again from the next frames (no-op without any)."""

    @property
    def tuning_summary(self) -> str | None:
        """One line on the automatic settings in effect; None when there are none."""
        return None


DETECTORS: Registry[AbstractPOIDetector] = Registry("detector")

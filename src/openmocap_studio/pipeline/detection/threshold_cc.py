"""Threshold + connected components POI detector with intensity-weighted centroids."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import cv2
import numpy as np

from openmocap_studio.errors import InputError
from openmocap_studio.model.pois import POIs
from openmocap_studio.pipeline.detection.auto_settings import (
    AutoChoice,
    AutoTuner,
    choose,
    measure,
)
from openmocap_studio.pipeline.detection.base import DETECTORS, AbstractPOIDetector
from openmocap_studio.pipeline.detection.centroid import weighted_centroids
from openmocap_studio.pipeline.detection.params import ThresholdCCParams
from openmocap_studio.pipeline.param_fields import AUTO

#: Stands in for a choice while warming up (detect then does not tune).
_NO_CHOICE = AutoChoice(230, 2.0, 1e9, 0.0, 0.0, None, None, 0)

__all__ = ["ThresholdCCDetector", "ThresholdCCParams", "numba_available", "warm_up"]


def _numba_kernels() -> Any | None:
    """The compiled kernels module, or None when numba does not import."""
    try:
        from openmocap_studio.pipeline.detection import _numba_kernels
    except ImportError:
        return None
    return _numba_kernels


def numba_available() -> bool:
    """True when the compiled backend can be used."""
    return _numba_kernels() is not None


def warm_up() -> None:
    """Load the compiled kernels now (a no-op without numba), so that the first
    frame of a capture does not pay for it: the runtime calls this at start."""
    kernels = _numba_kernels()
    if kernels is not None:
        kernels.warm_up()


@DETECTORS.register("threshold-cc")
class ThresholdCCDetector(AbstractPOIDetector):
    """Blobs of pixels ``>= threshold`` (8-connected), kept when their area is in
    ``[min_area, max_area]``, located by their intensity-weighted centroid over a
    padded box (background removed, neighbours left out), sub-pixel.

    One instance per camera thread; the compiled backend releases the GIL.
    """

    Params = ThresholdCCParams
    params: ThresholdCCParams

    def __init__(self, params: ThresholdCCParams | None = None, **overrides: Any) -> None:
        super().__init__(params, **overrides)
        self.mask: np.ndarray | None = None
        self.auto_choice: AutoChoice | None = None
        self._tuner: AutoTuner | None = None  # live: pools frames until the choice settles
        self._effective_mask: np.ndarray | None = None
        self.on_params_changed()

    def on_params_changed(self) -> None:
        backend = self.params.backend
        kernels = None if backend == "opencv" else _numba_kernels()
        if backend == "numba" and kernels is None:
            raise InputError("the numba backend needs numba, which does not import", "backend")
        self._kernels = kernels
        self._combine_masks()

    @property
    def active_backend(self) -> str:
        """``"numba"`` or ``"opencv"``: what ``detect`` runs."""
        return "numba" if self._kernels is not None else "opencv"

    def set_mask(self, mask: np.ndarray | None) -> None:
        """``(H, W)`` bool, True where pixels are ignored (static reflections); None clears.
        Combined with the automatic settings' mask of static artefacts, if any."""
        if mask is None:
            self.mask = None
        else:
            mask = np.asarray(mask)
            if mask.ndim != 2:
                raise InputError(f"mask must be 2D (H, W), got shape {mask.shape}", "mask")
            self.mask = np.ascontiguousarray(mask, dtype=bool)
        self._combine_masks()

    def warm_up(self, width: int, height: int) -> None:
        """The compiled pass on a black frame; the automatic settings do not see it."""
        tuner, choice = self._tuner, self.auto_choice
        self._tuner, self.auto_choice = None, choice or _NO_CHOICE
        try:
            self.detect(np.zeros((height, width), np.uint8))
        finally:
            self._tuner, self.auto_choice = tuner, choice

    # ----------------------------------------------------------- automatic settings
    def tune(self, images: Sequence[np.ndarray]) -> AutoChoice | None:
        """Choose the automatic settings from these ``(H, W)`` uint8 frames of this
        camera (frames spread over a take) and keep them; None when nothing is
        automatic or no frame is given."""
        if not self.params.automatic or not len(images):
            return None
        self._tuner = None
        self._set_choice(choose([measure(np.asarray(im)) for im in images]))
        return self.auto_choice

    def retune(self) -> None:
        """Choose the automatic settings again from the next frames (the user asked,
        or the scene changed)."""
        self.auto_choice = None
        self._tuner = None
        self._combine_masks()

    @property
    def tuning_summary(self) -> str | None:
        if not self.params.automatic:
            return None
        if self.auto_choice is None:
            return "automatic: no frame seen yet"
        return self.auto_choice.summary()

    def settings_in_effect(self, width: int, height: int) -> tuple[int, float, float]:
        """``(threshold, min_area_px, max_area_px)`` detect runs with on a ``width``
        x ``height`` image: the explicit parameters, the automatic choice for the
        others (the original's defaults before any frame was seen)."""
        p, c = self.params, self.auto_choice
        if p.threshold != AUTO:
            threshold = int(p.threshold)
        else:
            threshold = c.threshold if c is not None else 230
        lo = p.area_px(p.min_area, width, height) if p.min_area != AUTO else None
        hi = p.area_px(p.max_area, width, height) if p.max_area != AUTO else None
        if lo is None:
            lo = c.min_area_px if c is not None else 2.0
            if hi is not None:
                lo = min(lo, hi)
        if hi is None:
            hi = c.max_area_px if c is not None else 0.004 * width * height
            hi = max(hi, lo)
        return threshold, float(lo), float(hi)

    def _set_choice(self, choice: AutoChoice) -> None:
        self.auto_choice = choice
        self._combine_masks()

    def _combine_masks(self) -> None:
        auto = self.auto_choice.mask if self.auto_choice is not None else None
        if auto is None or not self.params.automatic:
            self._effective_mask = self.mask
        elif self.mask is None or self.mask.shape != auto.shape:
            self._effective_mask = auto
        else:
            self._effective_mask = self.mask | auto

    def detect(self, image: np.ndarray) -> POIs:
        """``(H, W)`` uint8 → POIs sorted by y then x (centroids ``(N, 2)`` px,
        area ``(N,)`` px ``>= threshold``, peak ``(N,)`` 0–255)."""
        image = np.asarray(image)
        if image.ndim != 2:
            raise ValueError(f"detect needs a 2D (H, W) grayscale image, got shape {image.shape}")
        if image.dtype != np.uint8:
            raise ValueError(f"detect needs a uint8 image, got dtype {image.dtype}")
        h, w = image.shape
        if self.params.automatic and (self.auto_choice is None or self._tuner is not None):
            # Live: pool this camera's first frames (tune() was not called).
            if self._tuner is None:
                self._tuner = AutoTuner()
            choice = self._tuner.offer(image)
            if choice is not None:
                self._set_choice(choice)
        mask = self._effective_mask
        if mask is not None and mask.shape != image.shape:
            raise InputError(
                f"mask is {mask.shape[1]}x{mask.shape[0]} px, image is {w}x{h} px", "mask"
            )
        p = self.params
        threshold, min_px, max_px = self.settings_in_effect(w, h)
        if h == 0 or w == 0:
            return POIs()
        image = np.ascontiguousarray(image)
        if self._kernels is not None:
            use_mask = mask is not None
            m = mask.view(np.uint8) if use_mask else self._kernels._NO_MASK
            xy, area, peak = self._kernels.detect_numba(
                image, m, use_mask, threshold, min_px, max_px, p.pad_px
            )
        else:
            xy, area, peak = _detect_opencv(image, mask, threshold, min_px, max_px, p.pad_px)
        order = np.lexsort((xy[:, 0], xy[:, 1]))
        return POIs(xy=xy[order], area=area[order], peak=peak[order])


def _detect_opencv(
    image: np.ndarray,
    mask: np.ndarray | None,
    threshold: int,
    min_px: float,
    max_px: float,
    pad: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The OpenCV backend: ``(N, 2)`` centroids px, ``(N,)`` area, ``(N,)`` peak, unsorted."""
    if threshold == 0:
        binary = np.ones(image.shape, np.uint8)
    else:
        _, binary = cv2.threshold(image, threshold - 1, 1, cv2.THRESH_BINARY)
    if mask is not None:
        binary[mask] = 0
    _, labels, stats, _ = cv2.connectedComponentsWithStatsWithAlgorithm(
        binary, 8, cv2.CV_32S, cv2.CCL_BBDT
    )
    areas = stats[1:, cv2.CC_STAT_AREA].astype(np.float64)
    keep = np.flatnonzero((areas >= min_px) & (areas <= max_px)) + 1
    if not len(keep):
        return np.zeros((0, 2)), np.zeros(0), np.zeros(0)
    xy, peak = weighted_centroids(image, labels, stats, keep, mask, pad)
    return xy, areas[keep - 1], peak

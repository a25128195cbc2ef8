"""Threshold + connected components POI detector with intensity-weighted centroids."""

from __future__ import annotations

import dataclasses
from typing import Any, Literal

import cv2
import numpy as np

from openmocap_studio.errors import InputError
from openmocap_studio.model.pois import POIs
from openmocap_studio.pipeline.detection.base import DETECTORS, AbstractPOIDetector
from openmocap_studio.pipeline.detection.centroid import weighted_centroids

AreaUnit = Literal["percent", "px"]
Backend = Literal["auto", "numba", "opencv"]
_MAX_PAD = 32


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


@dataclasses.dataclass(frozen=True)
class ThresholdCCParams:
    """Parameters of :class:`ThresholdCCDetector`.

    Attributes:
        threshold: a pixel belongs to a blob when its value is ``>=`` this (0–255).
        min_area: smallest blob kept, counting pixels ``>= threshold``.
        max_area: largest blob kept (a giant blob is a lamp or a reflection).
        area_unit: ``"percent"`` of the image area (the original OpenMoCap's
            0.005 %–0.4 %) or ``"px"``.
        backend: ``"numba"`` (one compiled pass), ``"opencv"`` (cv2 labelling +
            numpy centroids) or ``"auto"`` (numba when it imports). Same results.
        pad_px: the centroid's box is the blob's bounding box grown by this many
            px, to weigh in the marker's soft edge below the threshold.
    """

    threshold: int = 230
    min_area: float = 0.005
    max_area: float = 0.4
    area_unit: AreaUnit = "percent"
    backend: Backend = "auto"
    pad_px: int = 2

    def __post_init__(self) -> None:
        t = self.threshold
        if isinstance(t, bool) or not isinstance(t, (int, np.integer)) or not 0 <= t <= 255:
            raise InputError(f"threshold must be an integer in 0–255, got {t!r}", "threshold")
        object.__setattr__(self, "threshold", int(t))
        for name in ("min_area", "max_area"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
                raise InputError(f"{name} must be a number, got {v!r}", name)
            if not np.isfinite(v) or v < 0:
                raise InputError(f"{name} must be finite and >= 0, got {v!r}", name)
            object.__setattr__(self, name, float(v))
        if self.area_unit not in ("percent", "px"):
            raise InputError(
                f"area_unit must be 'percent' or 'px', got {self.area_unit!r}", "area_unit"
            )
        if self.area_unit == "percent" and self.max_area > 100:
            raise InputError(f"max_area is a percentage, got {self.max_area!r} > 100", "max_area")
        if self.min_area > self.max_area:
            raise InputError(
                f"min_area {self.min_area:g} is larger than max_area {self.max_area:g}", "min_area"
            )
        if self.backend not in ("auto", "numba", "opencv"):
            raise InputError(
                f"backend must be 'auto', 'numba' or 'opencv', got {self.backend!r}", "backend"
            )
        p = self.pad_px
        if isinstance(p, bool) or not isinstance(p, (int, np.integer)) or not 0 <= p <= _MAX_PAD:
            raise InputError(f"pad_px must be an integer in 0–{_MAX_PAD}, got {p!r}", "pad_px")
        object.__setattr__(self, "pad_px", int(p))

    def area_bounds_px(self, width: int, height: int) -> tuple[float, float]:
        """``(min, max)`` blob area in px for a ``width`` x ``height`` image."""
        if self.area_unit == "px":
            return self.min_area, self.max_area
        scale = width * height / 100.0
        return self.min_area * scale, self.max_area * scale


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
        self.on_params_changed()

    def on_params_changed(self) -> None:
        backend = self.params.backend
        kernels = None if backend == "opencv" else _numba_kernels()
        if backend == "numba" and kernels is None:
            raise InputError("the numba backend needs numba, which does not import", "backend")
        self._kernels = kernels

    @property
    def active_backend(self) -> str:
        """``"numba"`` or ``"opencv"``: what ``detect`` runs."""
        return "numba" if self._kernels is not None else "opencv"

    def set_mask(self, mask: np.ndarray | None) -> None:
        """``(H, W)`` bool, True where pixels are ignored (static reflections); None clears."""
        if mask is None:
            self.mask = None
            return
        mask = np.asarray(mask)
        if mask.ndim != 2:
            raise InputError(f"mask must be 2D (H, W), got shape {mask.shape}", "mask")
        self.mask = np.ascontiguousarray(mask, dtype=bool)

    def detect(self, image: np.ndarray) -> POIs:
        """``(H, W)`` uint8 → POIs sorted by y then x (centroids ``(N, 2)`` px,
        area ``(N,)`` px ``>= threshold``, peak ``(N,)`` 0–255)."""
        image = np.asarray(image)
        if image.ndim != 2:
            raise ValueError(f"detect needs a 2D (H, W) grayscale image, got shape {image.shape}")
        if image.dtype != np.uint8:
            raise ValueError(f"detect needs a uint8 image, got dtype {image.dtype}")
        h, w = image.shape
        mask = self.mask
        if mask is not None and mask.shape != image.shape:
            raise InputError(
                f"mask is {mask.shape[1]}x{mask.shape[0]} px, image is {w}x{h} px", "mask"
            )
        p = self.params
        min_px, max_px = p.area_bounds_px(w, h)
        if h == 0 or w == 0:
            return POIs()
        image = np.ascontiguousarray(image)
        if self._kernels is not None:
            use_mask = mask is not None
            m = mask.view(np.uint8) if use_mask else self._kernels._NO_MASK
            xy, area, peak = self._kernels.detect_numba(
                image, m, use_mask, p.threshold, min_px, max_px, p.pad_px
            )
        else:
            xy, area, peak = _detect_opencv(image, mask, p.threshold, min_px, max_px, p.pad_px)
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

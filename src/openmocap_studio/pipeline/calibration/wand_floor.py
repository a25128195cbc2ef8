"""The wand + floor flow: a metric wand calibration, then (with the L-frame's views)
the floor: origin at the L-frame's corner, Z up (spec §5).

One flow for every front end: ``openmocap-studio calibrate wand`` (through
``take_samples.calibrate_wand_take``, from recorded takes) and the calibration
dialog (samples collected live or from takes: ``sample_store.SampleStore``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from openmocap_studio.model.calibration import Calibration
from openmocap_studio.pipeline.calibration.base import (
    CALIBRATORS,
    CalibrationResult,
    ProgressCallback,
)
from openmocap_studio.pipeline.calibration.ground_plane import align_to_lframe
from openmocap_studio.pipeline.calibration.params import WandFloorParams
from openmocap_studio.pipeline.calibration.wand import WandSamples


@dataclass(frozen=True)
class WandFloorCalibration:
    """The outcome of :func:`calibrate_wand_floor`.

    Attributes:
        result: the wand calibration and its quality (world = camera 0).
        calibration: the calibration to use: floor-aligned when the L-frame's
            views were given, else ``result.calibration``.
        lframe_misfit_mm: RMS misfit of the L-frame layout, mm (NaN without one).
    """

    result: CalibrationResult
    calibration: Calibration
    lframe_misfit_mm: float


def calibrate_wand_floor(
    wand: WandSamples,
    lframe_views: Sequence[np.ndarray | None] | None = None,
    *,
    floor: WandFloorParams | None = None,
    params: Mapping[str, Any] | None = None,
    progress: ProgressCallback | None = None,
) -> WandFloorCalibration:
    """Wand calibration, then the ground plane from the L-frame.

    Args:
        wand: the wand in every view (``WandSamples``; its spacing is the wand's).
        lframe_views: per camera (the wand's order) the L-frame's blobs ``(M, 2)``
            px, None where not seen; None for no floor (world = camera 0).
        floor: the L-frame layout and marker height (defaults: spec §5).
        params: overrides of the wand calibrator's parameters (``WandParams``).
        progress: ``progress(fraction, cost) -> keep going`` of the calibration.

    Raises CalibrationError / InputError saying what to do.
    """
    floor = floor or WandFloorParams()
    result = CALIBRATORS.create("wand", **dict(params or {})).calibrate(wand, progress)
    calibration, misfit = result.calibration, float("nan")
    if lframe_views is not None:
        layout = np.asarray(floor.lframe_mm, np.float64)
        calibration, misfit = align_to_lframe(
            calibration, list(lframe_views), layout, floor.floor_offset_mm
        )
    return WandFloorCalibration(result, calibration, misfit)

"""The calibrator stage: shared result types, errors, progress and the registry.

A calibrator turns observations (2D points of C cameras) into a
:class:`~openmocap_studio.model.calibration.Calibration` plus a
:class:`QualityReport`. Long runs report progress through a callback
``progress(fraction, cost) -> bool`` (return ``False`` to cancel), so the GUI
can run them in a worker with a live cost plot and a Cancel button.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from openmocap_studio.model.calibration import Calibration
from openmocap_studio.pipeline.calibration.errors import CalibrationCancelled, CalibrationError
from openmocap_studio.pipeline.stage import Stage
from openmocap_studio.registry import Registry

__all__ = [
    "CALIBRATORS",
    "AbstractCalibrator",
    "CalibrationCancelled",
    "CalibrationError",
    "CalibrationResult",
    "CameraQuality",
    "ProgressCallback",
    "QualityReport",
    "report",
]

#: ``progress(fraction 0..1, current cost) -> keep going``; ``False`` cancels the run.
ProgressCallback = Callable[[float, float], bool]


@dataclass(frozen=True)
class CameraQuality:
    """Quality figures of one camera.

    Attributes:
        id: camera id.
        rms_px: RMS reprojection error over the camera's observations, px.
        n_observations: 2D points used.
        coverage: fraction (0..1) of a grid of image cells holding at least one sample.
        focal_px: calibrated focal length, px.
        focal_std_px: 1-sigma uncertainty of the focal from the Jacobian, px (NaN if unknown).
    """

    id: str
    rms_px: float
    n_observations: int
    coverage: float
    focal_px: float
    focal_std_px: float = float("nan")


@dataclass(frozen=True)
class QualityReport:
    """What the calibration is worth, for the CLI summary and the dialog's results box.

    Attributes:
        method: calibrator name.
        cameras: per-camera figures, calibration order.
        rms_px: RMS reprojection error over all observations, px.
        n_samples: samples used (wand frames, correspondences or board views).
        wand_length_error_mean_mm / wand_length_error_std_mm: error of the end-to-end
            wand length triangulated freely (not through the wand model) over the
            samples, mm (NaN when not a wand calibration).
        focal_determined: False when the data do not fix the focal length (the
            result must not be trusted for metric work), True when they do, None
            when not assessed.
        focal_status: ``"determined"``, ``"given by the bounds"`` or ``"not determined"``.
        warnings: one line each, what to do about it.
        extra: method-specific figures (e.g. DE generations, the cost history).
    """

    method: str
    cameras: tuple[CameraQuality, ...]
    rms_px: float
    n_samples: int
    wand_length_error_mean_mm: float = float("nan")
    wand_length_error_std_mm: float = float("nan")
    focal_determined: bool | None = None
    focal_status: str = ""
    warnings: tuple[str, ...] = ()
    extra: dict[str, Any] = field(default_factory=dict)

    def summary(self) -> str:
        """A few lines of text: the figures a user checks before trusting the result."""
        lines = [f"method: {self.method}", f"samples: {self.n_samples}"]
        lines.append(f"reprojection RMS: {self.rms_px:.3f} px")
        for cam in self.cameras:
            std = "" if cam.focal_std_px != cam.focal_std_px else f" ± {cam.focal_std_px:.1f}"
            lines.append(
                f"  {cam.id}: RMS {cam.rms_px:.3f} px over {cam.n_observations} points, "
                f"coverage {100 * cam.coverage:.0f} %, focal {cam.focal_px:.1f}{std} px"
            )
        if self.wand_length_error_mean_mm == self.wand_length_error_mean_mm:
            lines.append(
                f"wand length error: mean {self.wand_length_error_mean_mm:+.3f} mm, "
                f"std {self.wand_length_error_std_mm:.3f} mm"
            )
        if self.focal_status:
            lines.append(f"focal: {self.focal_status}")
        lines.extend(f"warning: {w}" for w in self.warnings)
        return "\n".join(lines)


@dataclass(frozen=True)
class CalibrationResult:
    """A calibration and its quality report."""

    calibration: Calibration
    quality: QualityReport


class AbstractCalibrator(Stage, ABC):
    """Estimates camera parameters from observations.

    ``calibrate(observations, progress)`` takes the calibrator's own observation
    type (documented by each implementation: correspondences for DE, wand
    samples for the wand, board images for the chessboard) and returns a
    :class:`CalibrationResult`. It raises :class:`CalibrationError` when the data
    cannot give a trustworthy result and :class:`CalibrationCancelled` when
    ``progress`` returns False.
    """

    @abstractmethod
    def calibrate(self, observations: Any, progress: ProgressCallback | None = None) -> Any:
        """Observations → :class:`CalibrationResult` (or the implementation's result type)."""


def report(progress: ProgressCallback | None, fraction: float, cost: float) -> None:
    """Call ``progress`` and raise :class:`CalibrationCancelled` when it asks to stop."""
    if progress is not None and progress(float(min(max(fraction, 0.0), 1.0)), float(cost)) is False:
        raise CalibrationCancelled("calibration cancelled")


def _register_all() -> None:
    # The implementations import OpenCV and SciPy: loaded on the first lookup.
    from openmocap_studio.pipeline.calibration import chessboard, de, wand  # noqa: F401


CALIBRATORS: Registry[AbstractCalibrator] = Registry("calibrator", load=_register_all)

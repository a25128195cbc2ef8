"""Camera calibration: differential evolution, chessboard intrinsics, wand + ground plane.

Importing the package registers every calibrator in :data:`CALIBRATORS`.
"""

from openmocap_studio.pipeline.calibration.base import (
    CALIBRATORS,
    AbstractCalibrator,
    CalibrationCancelled,
    CalibrationError,
    CalibrationResult,
    QualityReport,
)
from openmocap_studio.pipeline.calibration.chessboard import ChessboardCalibrator
from openmocap_studio.pipeline.calibration.de import DECalibrator
from openmocap_studio.pipeline.calibration.wand import WandCalibrator

__all__ = [
    "CALIBRATORS",
    "AbstractCalibrator",
    "CalibrationCancelled",
    "CalibrationError",
    "CalibrationResult",
    "ChessboardCalibrator",
    "DECalibrator",
    "QualityReport",
    "WandCalibrator",
]

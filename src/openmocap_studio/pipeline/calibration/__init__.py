"""Camera calibration: differential evolution, chessboard intrinsics, wand + ground plane.

The package itself imports nothing heavy, so that the command line can read the
calibrators' parameters (``params``) before numpy is loaded; the names below load
on first use, and :data:`CALIBRATORS` imports every calibrator on its first lookup.
"""

from __future__ import annotations

import importlib
from typing import Any

#: Public name -> the submodule that defines it.
_HOME = {
    "CALIBRATORS": "base",
    "AbstractCalibrator": "base",
    "CalibrationCancelled": "errors",
    "CalibrationError": "errors",
    "CalibrationResult": "base",
    "QualityReport": "base",
    "ChessboardCalibrator": "chessboard",
    "DECalibrator": "de",
    "WandCalibrator": "wand",
}

__all__ = sorted(_HOME)


def __getattr__(name: str) -> Any:
    if name in _HOME:
        return getattr(importlib.import_module(f"{__name__}.{_HOME[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

"""The reconstructor stage."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence

import numpy as np

from openmocap_studio.model.calibration import Calibration
from openmocap_studio.model.reconstruction import Reconstruction
from openmocap_studio.pipeline.stage import Stage
from openmocap_studio.registry import Registry


class AbstractReconstructor(Stage, ABC):
    """Turns labelled 2D points of C cameras into 3D markers."""

    @abstractmethod
    def reconstruct(
        self,
        points_2d: np.ndarray,
        calibration: Calibration,
        names: Sequence[str],
        index: int = 0,
        time_s: float = 0.0,
    ) -> Reconstruction:
        """``points_2d`` ``(C, M, 2)`` float64 distorted px, NaN where camera c has no
        point for marker m; cameras in ``calibration.cameras`` order → Reconstruction
        (xyz ``(M, 3)`` in calibration units, residual px, cameras used / rejected)."""


RECONSTRUCTORS: Registry[AbstractReconstructor] = Registry("reconstructor")

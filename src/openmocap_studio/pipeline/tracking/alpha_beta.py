"""Alpha-beta tracker: the original OpenMoCap's filter, with optimal association."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from openmocap_studio.errors import InputError
from openmocap_studio.pipeline.tracking.base import TRACKERS
from openmocap_studio.pipeline.tracking.label_book import LabelledTracker, TrackerParams


@dataclass(frozen=True)
class AlphaBetaParams(TrackerParams):
    """Alpha-beta gains (the original OpenMoCap's defaults) plus the shared parameters.

    Attributes:
        alpha: position gain: the new position is ``prediction + alpha * residual``
            (1.0: the POI's centroid).
        beta: velocity gain: ``v += beta * residual`` per frame.
    """

    alpha: float = 1.0
    beta: float = 0.8

    def __post_init__(self) -> None:
        super().__post_init__()
        # The filter is stable for 0 < alpha < 2 and 0 < beta < 4 - 2 alpha.
        if not (0 < self.alpha < 2):
            raise InputError(f"alpha must be in (0, 2), got {self.alpha!r}", "tracker")
        if not (0 <= self.beta < 4 - 2 * self.alpha):
            raise InputError(
                f"beta must be in [0, 4 - 2 alpha) = [0, {4 - 2 * self.alpha:g}), "
                f"got {self.beta!r}",
                "tracker",
            )


@TRACKERS.register("alpha-beta")
class AlphaBetaTracker(LabelledTracker):
    """Per label: position and velocity (px/frame); predicts ``x + v`` and corrects
    with fixed gains. A miss coasts on ``x += v``.

    Over ``steps`` frames (frames left out): predicts ``x + v * steps`` and the
    velocity takes ``beta * residual / steps`` (the residual built up over that
    many frames), so it stays px per frame."""

    Params: ClassVar[type] = AlphaBetaParams
    params: AlphaBetaParams

    def _predict(
        self, pos: np.ndarray, vel: np.ndarray, extra: np.ndarray, steps: int = 1
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if steps == 1:
            return pos + vel, vel.copy(), extra.copy()
        return pos + vel * float(steps), vel.copy(), extra.copy()

    def _measure(
        self,
        pos: np.ndarray,
        vel: np.ndarray,
        extra: np.ndarray,
        z: np.ndarray,
        steps: int = 1,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        residual = z - pos
        gain = self.params.beta if steps == 1 else self.params.beta / steps
        return pos + self.params.alpha * residual, vel + gain * residual, extra

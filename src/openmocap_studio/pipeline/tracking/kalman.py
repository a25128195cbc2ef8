"""Constant-velocity Kalman tracker with Mahalanobis gating."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from openmocap_studio.pipeline.tracking.base import TRACKERS
from openmocap_studio.pipeline.tracking.label_book import (
    LabelledTracker,
    TrackerParams,
    _check_positive,
    _kernels,
)


@dataclass(frozen=True)
class KalmanParams(TrackerParams):
    """Noise model of the constant-velocity Kalman filter plus the shared parameters.

    Attributes:
        q: process noise, standard deviation of the acceleration, px/frame².
        r: measurement noise, standard deviation of a POI centroid, px.
        gate_sigma: a POI is allowed to a label within this many standard
            deviations of the innovation (Mahalanobis distance), and never
            beyond ``search_radius``.
        initial_velocity_std: velocity uncertainty of a label just started on a
            POI, px/frame.
    """

    q: float = 3.0
    r: float = 0.5
    gate_sigma: float = 5.0
    initial_velocity_std: float = 10.0

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("q", "r", "gate_sigma", "initial_velocity_std"):
            _check_positive(name, getattr(self, name))


@TRACKERS.register("kalman")
class KalmanTracker(LabelledTracker):
    """Per label: state ``(x, y, vx, vy)`` with ``F = [[I, I], [0, I]]`` (one frame),
    ``H = [I, 0]``, white-noise acceleration ``Q = q² [[I/4, I/2], [I/2, I]]`` and
    ``R = r² I``. Over ``T`` frames (frames left out): ``F = [[I, T I], [0, I]]`` and
    ``Q = q² [[(T³/3 - T/12) I, T²/2 I], [T²/2 I, T I]]``, the one-frame model ``T``
    times over.

    The x and y axes have the same model and start with the same covariance, so
    they keep the same covariance: it is stored once per label as
    ``extra = (P_pp, P_pv, P_vv)`` px², px²/frame, px²/frame². The innovation
    covariance is then isotropic, ``S = (P_pp + r²) I``, and the Mahalanobis gate
    is a circle of radius ``gate_sigma * sqrt(P_pp + r²)`` px.
    """

    Params: ClassVar[type] = KalmanParams
    params: KalmanParams
    extra_width: ClassVar[int] = 3

    def _predict(
        self, pos: np.ndarray, vel: np.ndarray, extra: np.ndarray, steps: int = 1
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        # P' = F P F^T + Q per axis: (a + 2b + c + q²/4, b + c + q²/2, c + q²) for one
        # frame, the same model over ``steps`` frames otherwise, in one compiled pass
        # (a handful of numpy calls cost more than the arithmetic).
        return _kernels().kalman_predict(pos, vel, extra, float(self.params.q**2), int(steps))

    def _measure(
        self,
        pos: np.ndarray,
        vel: np.ndarray,
        extra: np.ndarray,
        z: np.ndarray,
        steps: int = 1,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        # The gain comes from the covariance predicted over the steps: the velocity
        # stays px per frame without dividing by them.
        # Gain (a, b) / s with s = a + r²; P ← (a r²/s, b r²/s, c - b²/s).
        return _kernels().kalman_measure(pos, vel, extra, z, float(self.params.r**2))

    def _gate(
        self, pos: np.ndarray, vel: np.ndarray, extra: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        sigma = np.sqrt(extra[:, 0] + self.params.r**2)
        return np.minimum(self.params.gate_sigma * sigma, self.search_radius_px), sigma

    def _fresh(self, n: int) -> np.ndarray:
        cov = [self.params.r**2, 0.0, self.params.initial_velocity_std**2]
        return np.tile(np.array(cov, np.float64), (n, 1))


__all__ = ["KalmanParams", "KalmanTracker"]

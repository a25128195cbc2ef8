"""2D tracking: keeps each POI's name from frame to frame in one camera.

Importing this package registers the implementations in ``TRACKERS``.
"""

from openmocap_studio.pipeline.tracking.alpha_beta import AlphaBetaTracker
from openmocap_studio.pipeline.tracking.base import TRACKERS, AbstractTracker
from openmocap_studio.pipeline.tracking.kalman import KalmanTracker
from openmocap_studio.pipeline.tracking.warm_up import warm_up_kernels

__all__ = ["TRACKERS", "AbstractTracker", "AlphaBetaTracker", "KalmanTracker", "warm_up_kernels"]

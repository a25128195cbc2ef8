"""2D tracking: keeps each POI's name from frame to frame in one camera."""

from openmocap_studio.pipeline.tracking.base import TRACKERS, AbstractTracker

__all__ = ["TRACKERS", "AbstractTracker"]

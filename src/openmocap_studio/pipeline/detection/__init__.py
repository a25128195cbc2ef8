"""POI (marker blob) detection."""

from openmocap_studio.pipeline.detection.base import DETECTORS, AbstractPOIDetector

__all__ = ["DETECTORS", "AbstractPOIDetector"]

"""Small value types shared by every layer (no Qt, no file I/O)."""

from openmocap_studio.model.calibration import Calibration
from openmocap_studio.model.camera_model import CameraModel
from openmocap_studio.model.frame import Frame
from openmocap_studio.model.labels import InitialLabels, LabelClick
from openmocap_studio.model.pois import POIs
from openmocap_studio.model.reconstruction import Reconstruction
from openmocap_studio.model.tracked import TrackedPoints
from openmocap_studio.model.trajectory import MarkerTrajectories

__all__ = [
    "Calibration",
    "CameraModel",
    "Frame",
    "InitialLabels",
    "LabelClick",
    "MarkerTrajectories",
    "POIs",
    "Reconstruction",
    "TrackedPoints",
]

"""3D reconstruction of labelled 2D points from calibrated cameras."""

from openmocap_studio.pipeline.reconstruction.base import RECONSTRUCTORS, AbstractReconstructor

__all__ = ["RECONSTRUCTORS", "AbstractReconstructor"]

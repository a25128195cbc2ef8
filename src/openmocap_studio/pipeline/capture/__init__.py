"""The capture stage and the frame-set engine (pure: numpy/cv2, no Qt).

- :mod:`.frame_set`: :class:`FrameSetEngine`, the per-frame-set orchestration;
- :mod:`.stage`: :class:`CaptureStage` (reconstruction + 3D → 2D feedback), the
  swappable stage registered in :data:`CAPTURE_STAGES`;
- :mod:`.rules`: each rule of the stage as a function on arrays;
- :mod:`.params`: :class:`CaptureParams`, its tuning constants;
- :mod:`.hints`: the 3D prediction reprojected into every camera.
"""

from openmocap_studio.pipeline.capture.frame_set import FrameSetEngine, apply_repairs
from openmocap_studio.pipeline.capture.hints import hints_from
from openmocap_studio.pipeline.capture.params import CaptureParams
from openmocap_studio.pipeline.capture.stage import CAPTURE_STAGES, CaptureStage, Repairs

__all__ = [
    "CAPTURE_STAGES",
    "CaptureParams",
    "CaptureStage",
    "FrameSetEngine",
    "Repairs",
    "apply_repairs",
    "hints_from",
]

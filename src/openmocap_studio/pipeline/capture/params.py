"""The capture stage's tuning constants, as a Params dataclass like every stage's
(settings save them, the parameters panel edits them live)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from openmocap_studio.errors import InputError

_SOURCE = "capture stage"


@dataclass(frozen=True)
class CaptureParams:
    """How far the 3D result is trusted to steer the 2D labels (docs/architecture.md).

    Attributes:
        trust_frames: a 2D label is trusted (may name a marker alone, or bring a
            lost one back with fewer than three views) for this many frame sets
            after the 3D result last used it.
        trust_new_frames: a label of a marker never placed yet (a fresh click) is
            trusted this long, while it has not coasted (and after that for as
            long as its blob stays alone and normal-sized: it cannot have swapped).
        jump_gate_px: a label this far (px) from its marker's predicted position has
            left the marker (its view is not used).
        unsure_hint_radius_px: the gate (px) round the prediction of a marker whose
            velocity is not known yet (seen in one frame set): hints and jumps.
        max_leaning_frames: frame sets in a row a marker seen by fewer than three
            views may be placed with views split out of merged blobs.
        merge_area_ratio: a blob this many times a lone marker's area holds more
            than one marker.
        area_learning_rate: how fast the markers' common size follows new frames.
        max_gap_frames: a marker lost for more than this many frames gets no 3D
            prediction (and so no hints).
    """

    trust_frames: int = 3
    trust_new_frames: int = 10
    jump_gate_px: float = 6.0
    unsure_hint_radius_px: float = 12.0
    max_leaning_frames: int = 3
    merge_area_ratio: float = 1.3
    area_learning_rate: float = 0.2
    max_gap_frames: int = 10

    def __post_init__(self) -> None:
        for name in ("trust_frames", "trust_new_frames", "max_leaning_frames", "max_gap_frames"):
            value = getattr(self, name)
            if isinstance(value, bool) or int(value) != value or value < 0:
                raise InputError(f"{name} must be a whole number ≥ 0, got {value!r}", _SOURCE)
        for name in ("jump_gate_px", "unsure_hint_radius_px"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise InputError(f"{name} must be a positive number of px, got {value!r}", _SOURCE)
        if not (math.isfinite(self.merge_area_ratio) and self.merge_area_ratio > 1):
            raise InputError(
                f"merge_area_ratio must be > 1, got {self.merge_area_ratio!r}", _SOURCE
            )
        if not (0 < self.area_learning_rate <= 1):
            raise InputError(
                f"area_learning_rate must be in (0, 1], got {self.area_learning_rate!r}", _SOURCE
            )

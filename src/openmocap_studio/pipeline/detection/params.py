"""Parameters of the threshold + connected-components detector (light: no numpy).

The command line builds its detector options from this class before any heavy
library is imported (commands/params_options.py), the settings file stores it
and the parameters panel edits it: one source of names, defaults and help.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Literal

from openmocap_studio.errors import InputError
from openmocap_studio.pipeline.param_fields import AUTO, Auto, is_int, is_number

AreaUnit = Literal["percent", "px"]
Backend = Literal["auto", "numba", "opencv"]
MAX_PAD_PX = 32

#: Marks a field as one of the DETECTOR OPTIONS of every command that detects (spec §6).
CLI = {"cli": True}


@dataclasses.dataclass(frozen=True)
class ThresholdCCParams:
    """Parameters of the ``threshold-cc`` detector.

    Attributes:
        threshold: a pixel belongs to a blob when its grey level is >= this
            (0-255); "auto" chooses it per camera from its frames (spread over a
            take; a live camera's first ones), between the background and the
            markers' peak brightness.
        min_area: smallest blob kept, in pixels >= threshold; "auto" chooses it
            from the markers' sizes (single hot pixels are always refused).
        max_area: largest blob kept (a bigger one is a lamp or a reflection);
            "auto" chooses it from the markers' sizes.
        area_unit: the unit of a min_area / max_area given as a number: "px"
            or "percent" of the image area (the original OpenMoCap's
            0.005 %-0.4 %).
        backend: "numba" (one compiled pass), "opencv" (cv2 labelling + numpy
            centroids) or "auto" (numba when it imports). Same results.
        pad_px: the centroid's box is the blob's bounding box grown by this many
            px, to weigh in the marker's soft edge below the threshold.
    """

    threshold: int | Auto = dataclasses.field(default=AUTO, metadata={**CLI, "metavar": "0-255"})
    min_area: float | Auto = dataclasses.field(default=AUTO, metadata={**CLI, "metavar": "PX"})
    max_area: float | Auto = dataclasses.field(default=AUTO, metadata={**CLI, "metavar": "PX"})
    area_unit: AreaUnit = "px"
    backend: Backend = "auto"
    pad_px: int = 2

    def __post_init__(self) -> None:
        t = self.threshold
        if t != AUTO:
            if not is_int(t) or not 0 <= t <= 255:
                raise InputError(
                    f"threshold must be an integer in 0-255 or 'auto', got {t!r}", "threshold"
                )
            object.__setattr__(self, "threshold", int(t))
        for name in ("min_area", "max_area"):
            v = getattr(self, name)
            if v == AUTO:
                continue
            if not is_number(v):
                raise InputError(f"{name} must be a number or 'auto', got {v!r}", name)
            if not math.isfinite(v) or v < 0:
                raise InputError(f"{name} must be finite and >= 0, got {v!r}", name)
            object.__setattr__(self, name, float(v))
        if self.area_unit not in ("percent", "px"):
            raise InputError(
                f"area_unit must be 'percent' or 'px', got {self.area_unit!r}", "area_unit"
            )
        if self.area_unit == "percent" and self.max_area != AUTO and self.max_area > 100:
            raise InputError(f"max_area is a percentage, got {self.max_area!r} > 100", "max_area")
        if AUTO not in (self.min_area, self.max_area) and self.min_area > self.max_area:
            raise InputError(
                f"min_area {self.min_area:g} is larger than max_area {self.max_area:g}", "min_area"
            )
        if self.backend not in ("auto", "numba", "opencv"):
            raise InputError(
                f"backend must be 'auto', 'numba' or 'opencv', got {self.backend!r}", "backend"
            )
        p = self.pad_px
        if not is_int(p) or not 0 <= p <= MAX_PAD_PX:
            raise InputError(f"pad_px must be an integer in 0-{MAX_PAD_PX}, got {p!r}", "pad_px")
        object.__setattr__(self, "pad_px", int(p))

    @property
    def automatic(self) -> bool:
        """True when any of threshold / min_area / max_area is chosen from the images."""
        return AUTO in (self.threshold, self.min_area, self.max_area)

    def area_px(self, value: float, width: int, height: int) -> float:
        """An explicit area bound in px for a ``width`` x ``height`` image."""
        return value if self.area_unit == "px" else value * width * height / 100.0

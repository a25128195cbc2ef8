"""One camera image with its place in time."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Frame:
    """A camera frame.

    Attributes:
        image: ``(H, W)`` uint8 grayscale pixels.
        index: frame number from the start of the take or stream (0-based);
            frames of different cameras with the same index were exposed together.
        time_s: seconds from the start of the take (arrival time for live cameras).
        camera_id: the id of the camera that took it (``"cam0"``...).
        pois: the blobs already found in it (a camera node detects where the
            camera is and sends only these; ``image`` is then its latest
            preview), or None: the studio detects them.
    """

    image: np.ndarray
    index: int
    time_s: float
    camera_id: str = ""
    pois: Any = None

    @property
    def width(self) -> int:
        return int(self.image.shape[1])

    @property
    def height(self) -> int:
        return int(self.image.shape[0])

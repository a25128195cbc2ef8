"""What the other cameras say of a 3D point: a blob where it lands, or nothing.

Two views agree with any point along an epipolar line, so a point made of two
views is evidence only when the cameras that did not make it bear it out: a
wrong pair of rays (a "ghost") meets where, from a third camera, there is only
background. A camera where the point lands outside the image, or behind it,
says nothing either way.
"""

from __future__ import annotations

from collections.abc import Collection, Sequence
from dataclasses import dataclass

import numpy as np

from openmocap_studio.pipeline.reconstruction.triangulation import CameraArrays, pixel_distances


@dataclass(frozen=True)
class Blobs:
    """One camera's POIs: ``xy`` ``(N, 2)`` px and ``area`` ``(N,)`` px²."""

    xy: np.ndarray
    area: np.ndarray


def borne_out(
    arrays: CameraArrays,
    xyz: np.ndarray,
    views: Collection[int],
    blobs: Sequence[Blobs],
    tolerance_px: float,
) -> bool:
    """Whether the point ``xyz`` (3,) made of the cameras ``views`` is borne out by
    the others: wherever it lands inside an image (in front of the camera), some
    blob of ``blobs[c]`` covers it (within its radius, sqrt(area / pi), plus the
    tolerance: a merged blob's centroid sits between its markers), and that is so
    in at least one camera. A wrong pair of rays meets where, from a third camera,
    there is nothing."""
    projected = arrays.project(xyz[None])[:, 0]  # (C, 2)
    covered = 0
    for c in range(len(arrays)):
        if c in views:
            continue
        x, y = projected[c]
        inside = 0.0 <= x < arrays.width_px[c, 0] and 0.0 <= y < arrays.height_px[c, 0]
        if not (np.isfinite(x) and inside):
            continue  # behind the camera or outside its image: says nothing
        here = blobs[c]
        if not len(here.xy):
            return False
        reach = np.sqrt(np.maximum(here.area, 0.0) / np.pi) + tolerance_px
        if not np.any(pixel_distances(here.xy, projected[c]) < reach):
            return False
        covered += 1
    return covered > 0

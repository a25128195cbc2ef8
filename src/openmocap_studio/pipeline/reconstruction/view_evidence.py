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


def evidence(
    arrays: CameraArrays,
    xyz: np.ndarray,
    views: Collection[int],
    blobs: Sequence[Blobs],
    tolerance_px: float,
) -> tuple[int, int]:
    """``(for, against)``: how many cameras not in ``views`` show a blob where the
    point ``xyz`` (3,) lands (within the blob's radius, sqrt(area / pi), plus the
    tolerance: a merged blob's centroid sits between its markers), and how many
    show none there though it lands inside their image, in front of them. The
    others (outside the image, behind the camera) say nothing."""
    projected = arrays.project(xyz[None])[:, 0]  # (C, 2)
    support = against = 0
    for c in range(len(arrays)):
        if c in views:
            continue
        x, y = projected[c]
        inside = 0.0 <= x < arrays.width_px[c, 0] and 0.0 <= y < arrays.height_px[c, 0]
        if not (np.isfinite(x) and inside):
            continue
        here = blobs[c]
        reach = np.sqrt(np.maximum(here.area, 0.0) / np.pi) + tolerance_px
        if len(here.xy) and np.any(pixel_distances(here.xy, projected[c]) < reach):
            support += 1
        else:
            against += 1
    return support, against


def borne_out(
    arrays: CameraArrays,
    xyz: np.ndarray,
    views: Collection[int],
    blobs: Sequence[Blobs],
    tolerance_px: float,
) -> bool:
    """Whether the point ``xyz`` (3,) made of the cameras ``views`` is borne out by
    the others: at least one shows a blob where it lands and none shows nothing
    there (:func:`evidence`). A wrong pair of rays meets where, from a third
    camera, there is nothing."""
    support, against = evidence(arrays, xyz, views, blobs, tolerance_px)
    return support > 0 and against == 0


def refuted(
    arrays: CameraArrays,
    xyz: np.ndarray,
    views: Collection[int],
    blobs: Sequence[Blobs],
    tolerance_px: float,
) -> bool:
    """Whether more of the cameras not in ``views`` show nothing where the point
    ``xyz`` (3,) lands than show a blob there (:func:`evidence`). Three or more
    rays can still meet at a ghost where markers cluster (a toe's ray in one view,
    lone blobs of its neighbours in two others); from a further camera that point
    is background. A marker hidden from one camera (by the body) is borne out by
    the others that see it, so a real point is refused only when most of the
    cameras left say nothing is there."""
    support, against = evidence(arrays, xyz, views, blobs, tolerance_px)
    return against > support

"""Hints: the 3D prediction reprojected into every camera, as arrays."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from openmocap_studio.pipeline.reconstruction.triangulation import CameraArrays
from openmocap_studio.pipeline.tracking.base import HintArray


def hints_from(
    projected: np.ndarray,
    moving: np.ndarray,
    cameras: CameraArrays,
    names: Sequence[str],
    *,
    unsure_radius_px: float,
) -> dict[str, HintArray]:
    """Hints ``{camera_id: HintArray}`` from the 3D prediction of one frame projected
    into every camera (``projected`` ``(C, M, 2)`` px, NaN outside the image, as
    :func:`~openmocap_studio.pipeline.feedback.project_markers` gives): every marker
    with a prediction in a camera's image, in marker order.

    A marker whose velocity is not known yet (``moving`` ``(M,)`` False: seen in one
    frame) gets an unsure hint (radius ``unsure_radius_px``): it is where the marker
    was, and a fast marker is out of a sure hint's narrow gate."""
    names = tuple(names)
    radius = np.where(moving, np.nan, float(unsure_radius_px))
    inside = np.isfinite(projected[..., 0]) & np.isfinite(projected[..., 1])  # (C, M)
    out: dict[str, HintArray] = {}
    for cam, px, ok in zip(cameras.cameras, projected, inside, strict=True):
        if ok.all():
            out[cam.id] = HintArray(names, px.copy(), radius.copy())
            continue
        idx = np.flatnonzero(ok)
        out[cam.id] = HintArray(tuple([names[m] for m in idx.tolist()]), px[idx], radius[idx])
    return out

"""Hints: the 3D prediction reprojected into every camera, as arrays."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from openmocap_studio.pipeline.feedback import Prediction, project_markers
from openmocap_studio.pipeline.reconstruction.triangulation import CameraArrays
from openmocap_studio.pipeline.tracking.base import HintArray


def hints_from(
    prediction: Prediction,
    cameras: CameraArrays,
    names: Sequence[str],
    index: int | None = None,
    camera: int | None = None,
    *,
    unsure_radius_px: float = 12.0,
) -> dict[str, HintArray]:
    """Hints ``{camera_id: HintArray}`` at frame ``index`` from a :class:`Prediction`
    (all cameras, or camera number ``camera`` only): every marker with a prediction
    that falls inside the image, in marker order.

    A marker whose velocity is not known yet (seen in one frame) gets an unsure hint
    (radius ``unsure_radius_px``): it is where the marker was, and a fast marker
    is out of a sure hint's narrow gate."""
    xyz = prediction.at(index)
    names = tuple(names)
    ids = [c.id for c in cameras.cameras]
    radius = np.where(prediction.moving, np.nan, float(unsure_radius_px))
    out: dict[str, HintArray] = {}
    if camera is None:
        projected = project_markers(cameras, xyz)  # (C, M, 2), NaN outside the image
    else:
        projected = project_markers(cameras, xyz)[camera : camera + 1]
    for k, c in enumerate(range(len(ids)) if camera is None else [camera]):
        px = projected[k]
        ok = np.flatnonzero(np.all(np.isfinite(px), axis=1))
        out[ids[c]] = HintArray(tuple(names[m] for m in ok), px[ok], radius[ok])
    return out

"""Detector settings for a recorded take: what it was captured with, else chosen from it.

One rule for ``process``, ``calibrate`` and the studio's ``--take``:

1. a value the user gave (an option, or an explicit value in the studio's
   settings) wins;
2. else, where the detector's parameter is "auto", the value the camera ran with
   when the take was recorded (``detector.json``, io/detector_settings_file.py);
3. else "auto" is chosen from frames spread over the take (:func:`tune_for_take`),
   the same frames whichever command reads the take.
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Mapping
from typing import Any

import numpy as np

from openmocap_studio.io.detector_settings_file import CAMERA_FIELDS, RecordedDetector
from openmocap_studio.io.take import TakeInfo, read_frame
from openmocap_studio.pipeline.detection.auto_settings import sample_indices
from openmocap_studio.pipeline.detection.base import AbstractPOIDetector
from openmocap_studio.pipeline.param_fields import AUTO


def recorded_camera_params(
    recorded: RecordedDetector | None,
    params: Mapping[str, Any],
    sizes: Mapping[str, tuple[int, int]],
    *,
    keep_auto: Collection[str] = (),
) -> dict[str, dict[str, Any]]:
    """Per camera id, the recorded values of the fields that are "auto" in
    ``params`` (not those in ``keep_auto``: the user asked for "auto" itself).
    Areas are recorded in px and given in ``params``' unit; ``sizes`` maps camera
    id → ``(width, height)`` px."""
    if recorded is None:
        return {}
    percent = params.get("area_unit") == "percent"
    out: dict[str, dict[str, Any]] = {}
    for cam_id, values in recorded.cameras.items():
        entry: dict[str, Any] = {}
        for key in CAMERA_FIELDS:
            if params.get(key, AUTO) != AUTO or key in keep_auto or key not in values:
                continue
            value = values[key]
            if key != "threshold" and percent and cam_id in sizes:
                w, h = sizes[cam_id]
                value = 100.0 * value / (w * h)
            entry[key] = value
        if entry:
            out[cam_id] = entry
    return out


def detector_for_camera(camera: Any, settings: Any) -> AbstractPOIDetector:
    """The detector of ``camera`` (an AbstractCamera) from ``settings``
    (pipeline.runner.PipelineSettings), as the studio, a camera node and ``process``
    make it: a source that can hand frames ahead (a take, a synthetic camera:
    ``tuning_frames``) chooses its automatic settings from them now, a live camera
    from its first frames as they come."""
    detector = settings.make_detector(camera.camera_id)
    if getattr(detector.params, "automatic", False):
        frames = camera.tuning_frames()
        if frames:
            detector.tune(frames)
    return detector


def tune_for_take(
    take: TakeInfo,
    detectors: Mapping[str, AbstractPOIDetector],
    report: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Let each camera's detector choose its automatic settings from frames spread
    over the take (dropped frames skipped); ``report(line)`` gets one line per
    camera that chose. Returns camera id → what it chose."""
    chosen: dict[str, Any] = {}
    for cam_id, detector in detectors.items():
        if getattr(detector.params, "automatic", False) is not True:
            continue
        images = sample_frames(take, cam_id)
        choice = detector.tune(images)
        if choice is not None:
            chosen[cam_id] = choice
            if report is not None:
                report(f"{cam_id}: {detector.tuning_summary}")
    return chosen


def sample_frames(take: TakeInfo, camera_id: str) -> list[np.ndarray]:
    """Frames of one camera spread evenly over the take, ``(H, W)`` uint8 each
    (missing or damaged files left out)."""
    from openmocap_studio.errors import InputError

    images = []
    for index in sample_indices(take.frame_count):
        try:
            image = read_frame(take, camera_id, index)
        except InputError:
            image = None  # a damaged file: the run itself reports it
        if image is not None:
            images.append(image)
    return images

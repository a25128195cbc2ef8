"""Calibration samples from recorded takes: POIs per frame, the wand, the L-frame.

Shared by ``openmocap-studio calibrate``, the calibration dialog's "collect from a
take folder" and the end-to-end tests and benchmark, so a take is read and
detected the same way everywhere.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from os import PathLike
from typing import Any

import numpy as np

from openmocap_studio.errors import DamagedFrameError, InputError
from openmocap_studio.io.take import TakeInfo, read_frame, warn_damaged
from openmocap_studio.model.labels import InitialLabels
from openmocap_studio.pipeline.calibration.base import ProgressCallback
from openmocap_studio.pipeline.calibration.ground_plane import static_points
from openmocap_studio.pipeline.calibration.params import WandFloorParams
from openmocap_studio.pipeline.calibration.wand import WandSamples
from openmocap_studio.pipeline.calibration.wand_detection import collect_wand_points
from openmocap_studio.pipeline.calibration.wand_floor import (
    WandFloorCalibration,
    calibrate_wand_floor,
)
from openmocap_studio.pipeline.detection import threshold_cc  # noqa: F401  (registers it)
from openmocap_studio.pipeline.detection.base import DETECTORS
from openmocap_studio.pipeline.detection.take_settings import tune_for_take

#: ``progress(done, total)`` of a detection pass; returning False stops it.
DetectProgress = Callable[[int, int], object]

#: Per camera, per frame: ``(N, 2)`` px POI centroids, None for a dropped frame.
TakePOIs = list[list[np.ndarray | None]]


class DetectionCancelled(RuntimeError):
    """The progress callback of :func:`detect_take` returned False."""


def detect_take(
    take: TakeInfo,
    detector: str = "threshold-cc",
    params: Mapping[str, Any] | None = None,
    progress: DetectProgress | None = None,
    *,
    camera_params: Mapping[str, Mapping[str, Any]] | None = None,
    report: Callable[[str], None] | None = None,
    strict: bool = False,
    on_damaged: Callable[[DamagedFrameError], object] | None = None,
) -> TakePOIs:
    """Every camera's POI centroids per frame of ``take``.

    Args:
        take: an opened take (``io.take.read_take``).
        detector: registry name of the POI detector.
        params: overrides of the detector's parameters (e.g. ``threshold``).
        progress: ``progress(done, total)`` after each image; ``False`` stops with
            :class:`DetectionCancelled`.
        camera_params: per camera id, further overrides (what a recorded take ran
            with: pipeline/detection/take_settings.py).
        report: gets one line per camera whose automatic settings were chosen
            (from frames spread over the take, before detecting).
        strict: a frame file that cannot be decoded raises DamagedFrameError;
            otherwise it is a dropped frame (None) and ``on_damaged`` gets its
            error once (default: a warning on stderr).

    Returns:
        per camera (take order), per frame, ``(N, 2)`` float64 px or None.
    """
    damaged = None if strict else (on_damaged or warn_damaged)
    out: TakePOIs = []
    total = take.frame_count * len(take.cameras)
    for c, cam in enumerate(take.cameras):
        own = {**dict(params or {}), **dict((camera_params or {}).get(cam.id, {}))}
        det = DETECTORS.create(detector, **own)
        tune_for_take(take, {cam.id: det}, report)
        frames: list[np.ndarray | None] = []
        for i in range(take.frame_count):
            image = read_frame(take, cam.id, i, on_damaged=damaged)
            frames.append(None if image is None else det.detect(image).xy)
            if progress is not None and progress(c * take.frame_count + i + 1, total) is False:
                raise DetectionCancelled("detection cancelled")
        out.append(frames)
    return out


def wand_samples(take: TakeInfo, pois: TakePOIs, spacing: np.ndarray) -> WandSamples:
    """The wand found in every view of a detected take (see ``find_wand``)."""
    points = collect_wand_points(pois, spacing)
    return WandSamples(
        points, [c.id for c in take.cameras], [(c.width, c.height) for c in take.cameras], spacing
    )


def lframe_views(pois: TakePOIs, n_markers: int) -> list[np.ndarray | None]:
    """Per camera the static L-frame's blobs ``(M, 2)`` px (median over the frames
    showing exactly ``n_markers`` blobs), None where never seen so."""
    return [static_points(frames, n_markers) for frames in pois]


def follow_labels(
    take: TakeInfo,
    pois: TakePOIs,
    labels: InitialLabels,
    labels_path: str | PathLike[str] = "labels",
    frames: int | None = None,
) -> tuple[np.ndarray, list[str]]:
    """Correspondences from the labels: each labelled POI is followed from the labels'
    frame by nearest neighbour (within 5 % of the image diagonal, the original
    tracker's radius); a static scene gives one correspondence per label and frame.

    Returns ``(C, N, 2)`` px and the label name of each of the N columns."""
    ids = [c.id for c in take.cameras]
    unknown = [cid for cid in labels.cameras if cid not in ids]
    if unknown:
        raise InputError(f"labels name cameras not in the take: {', '.join(unknown)}", labels_path)
    names = labels.names
    if not names:
        raise InputError("no labels: click at least one marker in two cameras", labels_path)
    start = labels.frame
    stop = take.frame_count if frames is None else min(take.frame_count, start + frames)
    cols = []
    for c, cam in enumerate(take.cameras):
        radius = 0.05 * float(np.hypot(cam.width, cam.height))
        pos = {k.name: np.array([k.x, k.y]) for k in labels.cameras.get(cam.id, ())}
        track = np.full((stop - start, len(names), 2), np.nan)
        for f in range(start, stop):
            xy = pois[c][f]
            if xy is None or not len(xy):
                continue
            used: dict[int, str] = {}
            for n, name in enumerate(names):
                if name not in pos:
                    continue
                dist = np.linalg.norm(xy - pos[name], axis=1)
                i = int(np.argmin(dist))
                if dist[i] <= radius and i not in used:
                    used[i] = name
                    track[f - start, n] = xy[i]
                    pos[name] = xy[i]
        cols.append(track.reshape(-1, 2))
    return np.stack(cols), [n for _ in range(start, stop) for n in names]


def calibrate_wand_take(
    wand: WandSamples,
    floor: tuple[TakeInfo, TakePOIs] | None = None,
    *,
    floor_params: WandFloorParams | None = None,
    params: Mapping[str, Any] | None = None,
    progress: ProgressCallback | None = None,
    floor_source: str = "L-frame take",
) -> WandFloorCalibration:
    """The wand + floor flow (``wand_floor.calibrate_wand_floor``) with the floor
    from a take: ``floor`` is the L-frame take and its POIs, whose views are the
    median of its frames showing exactly the layout's markers. Raises
    CalibrationError / InputError with what to do."""
    floor_params = floor_params or WandFloorParams()
    views = None
    if floor is not None:
        take, pois = floor
        if [c.id for c in take.cameras] != list(wand.camera_ids):  # before the long work
            raise InputError("the L-frame take must have the wand take's cameras", floor_source)
        views = lframe_views(pois, len(floor_params.lframe_mm))
    return calibrate_wand_floor(wand, views, floor=floor_params, params=params, progress=progress)

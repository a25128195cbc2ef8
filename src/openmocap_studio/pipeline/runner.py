"""The capture pipeline, pure (no Qt): detector → tracker → reconstructor → writers.

The same objects run offline over a take (:func:`run_take`, the ``process``
command) and live in the studio's threads: a :class:`CameraStage` per camera
(VideoController thread) and one :class:`CaptureStage` (CaptureController
thread). :class:`MocapPipeline` wires them together sequentially.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from openmocap_studio.errors import DamagedFrameError, InputError
from openmocap_studio.io.take import TakeInfo, read_frame, warn_damaged
from openmocap_studio.model.calibration import Calibration
from openmocap_studio.model.labels import InitialLabels
from openmocap_studio.model.pois import POIs
from openmocap_studio.model.reconstruction import Reconstruction
from openmocap_studio.model.tracked import TrackedPoints
from openmocap_studio.pipeline.capture import (
    CAPTURE_STAGES,
    CaptureStage,
    FrameSetEngine,
)
from openmocap_studio.pipeline.detection import DETECTORS, AbstractPOIDetector
from openmocap_studio.pipeline.feedback import (
    Points2D,
)
from openmocap_studio.pipeline.reconstruction import RECONSTRUCTORS, AbstractReconstructor
from openmocap_studio.pipeline.timings import StageTimings
from openmocap_studio.pipeline.tracking import TRACKERS, AbstractTracker

Progress = Callable[[int, int], None]
#: Gets each frame file of a take that cannot be decoded (it is read as dropped).
OnDamaged = Callable[[DamagedFrameError], object]


def _load_implementations() -> None:
    """Import the concrete stages so their registry entries exist."""
    import openmocap_studio.pipeline.detection.threshold_cc
    import openmocap_studio.pipeline.reconstruction.linear_eigen
    import openmocap_studio.pipeline.tracking.alpha_beta
    import openmocap_studio.pipeline.tracking.kalman  # noqa: F401


@dataclass(frozen=True)
class PipelineSettings:
    """Which implementation runs each stage, by registry name, and its parameters
    (field → value overrides of the stage's ``Params``). ``feedback`` turns the
    3D → 2D hints and label repairs on (see pipeline/feedback.py)."""

    detector: str = "threshold-cc"
    tracker: str = "alpha-beta"
    reconstructor: str = "linear-eigen"
    detector_params: Mapping[str, Any] = field(default_factory=dict)
    tracker_params: Mapping[str, Any] = field(default_factory=dict)
    reconstructor_params: Mapping[str, Any] = field(default_factory=dict)
    capture: str = "3d-feedback"
    capture_params: Mapping[str, Any] = field(default_factory=dict)
    feedback: bool = True
    camera_detector_params: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)

    def make_detector(self, camera_id: str | None = None) -> AbstractPOIDetector:
        """The detector of one camera: ``detector_params``, then that camera's own
        values (``camera_detector_params``: what a recorded take ran with)."""
        _load_implementations()
        params = dict(self.detector_params)
        params.update(self.camera_detector_params.get(camera_id or "", {}))
        return _create(DETECTORS, self.detector, params)

    def make_tracker(self) -> AbstractTracker:
        _load_implementations()
        return _create(TRACKERS, self.tracker, self.tracker_params)

    def make_reconstructor(self) -> AbstractReconstructor:
        _load_implementations()
        return _create(RECONSTRUCTORS, self.reconstructor, self.reconstructor_params)

    def make_capture(self, calibration: Calibration, names: Sequence[str]) -> CaptureStage:
        """The capture stage (with a fresh reconstructor) for this rig and names."""
        cls = CAPTURE_STAGES.get(self.capture)
        try:
            params = cls.Params(**dict(self.capture_params))
        except (TypeError, ValueError) as exc:
            raise InputError(f"bad parameters for capture stage {self.capture!r}: {exc}") from None
        return cls(
            calibration, names, self.make_reconstructor(), feedback=self.feedback, params=params
        )


def _create(registry: Any, name: str, params: Mapping[str, Any]) -> Any:
    cls = registry.get(name)
    try:
        return cls(**dict(params))
    except (TypeError, ValueError) as exc:
        raise InputError(f"bad parameters for {registry.stage} {name!r}: {exc}") from None


@dataclass(frozen=True)
class CameraResult:
    """One camera's output for one frame."""

    camera_id: str
    index: int
    pois: POIs
    tracked: TrackedPoints


class CameraStage:
    """Detector + tracker of one camera (runs on that camera's thread)."""

    def __init__(
        self,
        camera_id: str,
        width: int,
        height: int,
        detector: AbstractPOIDetector,
        tracker: AbstractTracker,
    ) -> None:
        self.camera_id = camera_id
        self.width, self.height = int(width), int(height)
        self.detector = detector
        self.tracker = tracker
        self.tracker.reset(self.width, self.height)
        self.timings = StageTimings()

    def process(self, image: np.ndarray, index: int, hints: Points2D | None = None) -> CameraResult:
        """Detect and track one ``(H, W)`` uint8 frame."""
        return self.track(self.detect(image, index), index, hints)

    def detect(self, image: np.ndarray, index: int) -> POIs:
        """The POIs of one ``(H, W)`` uint8 frame (the camera's thread: the detector
        is compiled ``nogil``, so cameras detect in parallel)."""
        if image.shape != (self.height, self.width):
            raise InputError(
                f"frame {index} is {image.shape[1]}x{image.shape[0]} px, "
                f"expected {self.width}x{self.height}",
                self.camera_id,
            )
        with self.timings.measure("detect"):
            return self.detector.detect(image)

    def track(self, pois: POIs, index: int, hints: Points2D | None = None) -> CameraResult:
        """Advance the tracker to frame ``index`` on its detected ``pois`` (the
        frame-set engine): frames left out since its last frame are predicted over."""
        with self.timings.measure("track"):
            tracked = self.tracker.update(pois, hints or None, index=index)
        return CameraResult(self.camera_id, index, pois, tracked)

    def apply_clicks(self, clicks: Sequence[tuple[str, float, float]]) -> list[str]:
        """Name the POIs nearest each ``(name, x, y)`` of the current frame; returns
        the names that found no POI near enough."""
        missed = [n for n, x, y in clicks if not self.tracker.set_label(n, x, y)]
        return missed

    def current(self, index: int) -> CameraResult:
        tracked = self.tracker.current()
        return CameraResult(self.camera_id, index, tracked.pois, tracked)


@dataclass(frozen=True)
class FrameSetResult:
    index: int
    time_s: float
    cameras: dict[str, CameraResult]
    reconstruction: Reconstruction


class MocapPipeline:
    """Every camera's stage and the frame-set engine, run one frame set at a time
    (detection in the same thread: the offline form)."""

    def __init__(
        self,
        calibration: Calibration,
        names: Sequence[str],
        settings: PipelineSettings | None = None,
    ) -> None:
        self.settings = settings or PipelineSettings()
        self.calibration = calibration
        self.cameras = {
            cam.id: CameraStage(
                cam.id,
                cam.width,
                cam.height,
                self.settings.make_detector(cam.id),
                self.settings.make_tracker(),
            )
            for cam in calibration.cameras
        }
        self.engine = FrameSetEngine(self.settings.make_capture(calibration, names))

    @property
    def capture(self) -> CaptureStage:
        return self.engine.capture

    @property
    def names(self) -> tuple[str, ...]:
        return self.capture.names

    @property
    def unmatched_clicks(self) -> dict[str, list[str]]:
        return self.engine.unmatched_clicks

    def schedule_labels(self, labels: InitialLabels) -> None:
        """Apply these clicks when frame ``labels.frame`` is processed; their names
        join the session's names now."""
        unknown = sorted(set(labels.cameras) - set(self.cameras))
        if unknown:
            raise InputError(f"labels name camera(s) {', '.join(unknown)} not in the calibration")
        self.engine.clear_clicks()
        self.engine.schedule_clicks(
            labels.frame,
            {cam: [(c.name, c.x, c.y) for c in clicks] for cam, clicks in labels.cameras.items()},
        )
        self.capture.set_names([*self.capture.names, *labels.names])

    def process(
        self, images: Mapping[str, np.ndarray | None], index: int, time_s: float
    ) -> FrameSetResult:
        """One frame set: ``images`` maps camera id → ``(H, W)`` uint8 or None (dropped)."""
        detected = {
            cam_id: stage.detect(image, index)
            for cam_id, stage in self.cameras.items()
            if (image := images.get(cam_id)) is not None
        }
        results, rec, _ = self.engine.process(detected, index, time_s, self.cameras)
        return FrameSetResult(index, time_s, results, rec)

    def timings(self) -> StageTimings:
        """Sum of every stage's time over all cameras and frames."""
        total = StageTimings()
        for stage in self.cameras.values():
            total.merge(stage.timings)
        total.merge(self.capture.timings)
        return total


def warm_up(calibration: Calibration, settings: PipelineSettings | None = None) -> Reconstruction:
    """Run the whole engine on a few frame sets of made-up POIs (a few points moving
    in front of the cameras of ``calibration``), so that its compiled kernels are
    compiled (or loaded from numba's cache) before a live capture depends on them:
    a first compile would hold the capture thread for seconds. Returns the last
    frame set's reconstruction (the made-up points, named and placed)."""
    cams = calibration.cameras
    centres = np.array([c.center for c in cams])
    axes = np.array([c.R[2] for c in cams])  # viewing directions (world)
    spread = max(float(np.linalg.norm(centres - centres.mean(axis=0), axis=1).max()), 1.0)
    # Where the optical axes pass closest (a rig looking at one volume), else a
    # point ahead of the first camera.
    lines = np.eye(3)[None] - axes[:, :, None] * axes[:, None, :]  # (C, 3, 3)
    a, b = lines.sum(axis=0), np.einsum("cij,cj->i", lines, centres)
    if np.linalg.cond(a) < 1e6:
        target = np.linalg.solve(a, b)
    else:
        target = centres[0] + axes[0] * spread
    offsets = 0.1 * spread * np.array([[dx, dy, 0.0] for dx in (-1, 0, 1) for dy in (-1, 1)])
    base = target + offsets
    names = [f"warm-up {i}" for i in range(len(base))]
    pipeline = MocapPipeline(calibration, names, settings)
    for index in range(4):
        xyz = base + 0.01 * spread * index
        detected: dict[str, POIs | None] = {}
        for c in cams:
            px = c.project(xyz)
            ok = np.all(np.isfinite(px), axis=1) & c.in_image(px)
            n = int(ok.sum())
            detected[c.id] = POIs(px[ok], np.full(n, 9.0), np.full(n, 255.0))
            if index == 0:
                clicks = [(names[m], float(px[m, 0]), float(px[m, 1])) for m in np.flatnonzero(ok)]
                pipeline.engine.schedule_clicks(0, {c.id: clicks})
        _, rec, _ = pipeline.engine.process(detected, index, index / 100.0, pipeline.cameras)
    # Every compiled kernel, not only those these frames reached: the other tracker's,
    # the competing-group search and the solver's matrix, hints given as tuples, the
    # detector's.
    from openmocap_studio.pipeline.detection import threshold_cc
    from openmocap_studio.pipeline.tracking.warm_up import warm_up_kernels

    threshold_cc.warm_up()
    warm_up_kernels()
    return rec


# ---------------------------------------------------------------------- takes
@dataclass
class RunSummary:
    """What a run over a take did.

    ``dropped_frames`` counts, per camera, the frames it has no image for: missing
    files and damaged ones (files that cannot be decoded), which
    ``damaged_frames`` counts again on their own, per camera, and
    ``damaged_paths`` names in frame order.
    """

    frames: int
    names: tuple[str, ...]
    marker_frames: int
    reconstructed: int
    dropped_frames: dict[str, int]
    timings: StageTimings
    wall_s: float
    unmatched_clicks: dict[str, list[str]]
    damaged_frames: dict[str, int] = field(default_factory=dict)
    damaged_paths: list[Path] = field(default_factory=list)

    @property
    def damaged_total(self) -> int:
        return sum(self.damaged_frames.values())

    @property
    def frame_sets_per_s(self) -> float:
        return self.frames / self.wall_s if self.wall_s > 0 else 0.0


def validate_inputs(
    take: TakeInfo,
    calibration: Calibration,
    labels: InitialLabels | None,
    calibration_source: str | Path = "calibration",
    labels_source: str | Path = "labels",
) -> None:
    """The take, calibration and labels belong together, or InputError naming the file."""
    for cam in take.cameras:
        if cam.id not in calibration:
            raise InputError(
                f"has no camera {cam.id!r} of the take {take.path} "
                f"(it has {', '.join(calibration.ids) or 'none'})",
                calibration_source,
            )
        model = calibration.camera(cam.id)
        if (model.width, model.height) != (cam.width, cam.height):
            raise InputError(
                f"camera {cam.id!r} is {model.width}x{model.height} px but the take's is "
                f"{cam.width}x{cam.height}",
                calibration_source,
            )
    if labels is not None:
        unknown = sorted(set(labels.cameras) - set(take.ids))
        if unknown:
            raise InputError(
                f"names camera(s) {', '.join(unknown)} that are not in the take "
                f"(it has {', '.join(take.ids)})",
                labels_source,
            )
        if labels.frame >= take.frame_count:
            raise InputError(
                f"frame {labels.frame} is past the take's last frame {take.frame_count - 1}",
                labels_source,
            )
        if not labels.names:
            raise InputError("has no labels: click at least one marker", labels_source)


def iter_frame_sets(
    take: TakeInfo,
    camera_ids: Sequence[str],
    timings: StageTimings,
    *,
    workers: int = 2,
    lookahead: int = 8,
    strict: bool = False,
    on_damaged: OnDamaged | None = None,
) -> Iterator[tuple[int, float, dict[str, np.ndarray | None]]]:
    """Decode a take's frames ahead in a thread pool (PNG decoding releases the GIL):
    yields ``(index, time_s, {camera_id: image or None})`` for every index.

    A frame file that cannot be decoded is a dropped frame (None): ``on_damaged``
    gets its DamagedFrameError on the calling thread, in frame order, before that
    frame set is yielded (default: a warning on stderr). ``strict``: the
    DamagedFrameError is raised instead, when its frame set is reached."""
    times = {cid: take.timestamps(cid) for cid in camera_ids}
    report = on_damaged or warn_damaged

    def load(
        index: int,
    ) -> tuple[dict[str, np.ndarray | None], float, list[DamagedFrameError]]:
        start = time.perf_counter()
        damaged: list[DamagedFrameError] = []
        keep = None if strict else damaged.append
        images = {cid: read_frame(take, cid, index, on_damaged=keep) for cid in camera_ids}
        return images, time.perf_counter() - start, damaged

    with ThreadPoolExecutor(max_workers=max(1, workers), thread_name_prefix="decode") as pool:
        pending = [pool.submit(load, i) for i in range(min(lookahead, take.frame_count))]
        for index in range(take.frame_count):
            images, seconds, damaged = pending[index].result()
            pending[index] = None  # type: ignore[call-overload]  # free the images
            nxt = index + lookahead
            if nxt < take.frame_count:
                pending.append(pool.submit(load, nxt))
            timings.add("decode", seconds, len(camera_ids))
            for error in damaged:
                report(error)
            t = next((times[c][index] for c in camera_ids if index in times[c]), index / take.fps)
            yield index, t, images


def run_take(
    take: TakeInfo,
    calibration: Calibration,
    labels: InitialLabels,
    writers: Sequence[Any] = (),
    settings: PipelineSettings | None = None,
    *,
    progress: Progress | None = None,
    on_frame: Callable[[FrameSetResult], None] | None = None,
    report: Callable[[str], None] | None = None,
    strict: bool = False,
    on_damaged: OnDamaged | None = None,
) -> RunSummary:
    """Process every frame of ``take``; each writer gets every frame's Reconstruction
    (writers must be opened by the caller with the pipeline's names: see
    :func:`session_names`). Detectors with automatic settings choose them first from
    frames spread over the take; ``report(line)`` gets what each camera chose.

    A frame file that cannot be decoded is a dropped frame: ``on_damaged`` gets
    its DamagedFrameError once (default: a warning on stderr) and the summary
    counts it. ``strict``: it raises the DamagedFrameError (bad input) instead;
    the writers keep the frames written before it."""
    from openmocap_studio.pipeline.detection.take_settings import tune_for_take

    validate_inputs(take, calibration, labels)
    pipeline = MocapPipeline(calibration.subset(take.ids), labels.names, settings)
    tune_for_take(take, {cid: stage.detector for cid, stage in pipeline.cameras.items()}, report)
    pipeline.schedule_labels(labels)
    io_timings = StageTimings()
    dropped = dict.fromkeys(take.ids, 0)
    damaged = dict.fromkeys(take.ids, 0)
    damaged_paths: list[Path] = []
    tell = on_damaged or warn_damaged

    def count_damaged(error: DamagedFrameError) -> None:
        if error.camera_id in damaged:
            damaged[error.camera_id] += 1
        damaged_paths.append(error.path)
        tell(error)

    marker_frames = reconstructed = 0
    start = time.perf_counter()
    frame_sets = iter_frame_sets(
        take, take.ids, io_timings, strict=strict, on_damaged=count_damaged
    )
    for index, time_s, images in frame_sets:
        for cid, image in images.items():
            dropped[cid] += image is None
        result = pipeline.process(images, index, time_s)
        rec = result.reconstruction
        marker_frames += len(rec.names)
        reconstructed += int(rec.valid.sum())
        with io_timings.measure("write"):
            for writer in writers:
                writer.write_frame(rec)
        if on_frame is not None:
            on_frame(result)
        if progress is not None:
            progress(index + 1, take.frame_count)
    timings = pipeline.timings()
    timings.merge(io_timings)
    return RunSummary(
        frames=take.frame_count,
        names=pipeline.names,
        marker_frames=marker_frames,
        reconstructed=reconstructed,
        dropped_frames=dropped,
        timings=timings,
        wall_s=time.perf_counter() - start,
        unmatched_clicks=pipeline.unmatched_clicks,
        damaged_frames=damaged,
        damaged_paths=damaged_paths,
    )


def session_names(labels: InitialLabels) -> tuple[str, ...]:
    """The marker names a take processed with these labels will have, in order."""
    return tuple(labels.names)

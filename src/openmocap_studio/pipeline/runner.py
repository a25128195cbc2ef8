"""The capture pipeline, pure (no Qt): detector → tracker → reconstructor → writers.

The same objects run offline over a take (:func:`run_take`, the ``process``
command) and live in the studio's threads: a :class:`CameraStage` per camera
(VideoController thread) and one :class:`CaptureStage` (CaptureController
thread). :class:`MocapPipeline` wires them together sequentially.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from openmocap_studio.errors import DamagedFrameError, InputError
from openmocap_studio.io.take import TakeInfo, read_frame, warn_damaged
from openmocap_studio.model.calibration import Calibration
from openmocap_studio.model.labels import InitialLabels
from openmocap_studio.model.marker_set import MarkerSet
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

if TYPE_CHECKING:
    from openmocap_studio.pipeline.labelling.labeller import AbstractLabeller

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
    labeller: str = "marker-set"
    labeller_params: Mapping[str, Any] = field(default_factory=dict)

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

    def make_labeller(
        self, calibration: Calibration, names: Sequence[str], marker_set: MarkerSet | None = None
    ) -> AbstractLabeller:
        """The labeller stage (names markers with no clicks; pipeline/labelling/)."""
        from openmocap_studio.pipeline.labelling.labeller import LABELLERS

        cls = LABELLERS.get(self.labeller)
        try:
            params = cls.Params(**dict(self.labeller_params))
        except (TypeError, ValueError) as exc:
            raise InputError(f"bad parameters for labeller {self.labeller!r}: {exc}") from None
        return cls(calibration, names, marker_set, params)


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
        marker_set: MarkerSet | None = None,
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
        self.engine.set_labeller(self.settings.make_labeller(calibration, names, marker_set))
        if self.engine.labeller is not None:
            self.engine.labeller.watched = False  # offline: no 3D view, no diagnostics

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
    order: Sequence[int] | None = None,
) -> Iterator[tuple[int, float, dict[str, np.ndarray | None]]]:
    """Decode a take's frames ahead in a thread pool (PNG decoding releases the GIL):
    yields ``(index, time_s, {camera_id: image or None})`` for every index of
    ``order`` (default: every frame of the take, ascending), in that order.

    Frames stored uncompressed (PGM, BMP: reading one is a copy; judged by the
    first frame set's files) are read on the calling thread instead: the pool's
    threads would only take the GIL from it
    between its compiled steps (on the 1510-frame PGM take of bench_pipeline,
    3.8-4.3 s read inline against 4.5-5.3 s with two threads, runs taking turns).

    A frame file that cannot be decoded is a dropped frame (None): ``on_damaged``
    gets its DamagedFrameError on the calling thread, in ``order``, before that
    frame set is yielded (default: a warning on stderr). ``strict``: the
    DamagedFrameError is raised instead, when its frame set is reached."""
    indices = range(take.frame_count) if order is None else [int(i) for i in order]
    outside = [i for i in indices if not 0 <= i < take.frame_count]
    if outside:
        raise ValueError(f"frame {outside[0]} is not in the take (0..{take.frame_count - 1})")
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

    def ready(
        index: int, loaded: tuple[dict[str, np.ndarray | None], float, list[DamagedFrameError]]
    ) -> tuple[int, float, dict[str, np.ndarray | None]]:
        images, seconds, damaged = loaded
        timings.add("decode", seconds, len(camera_ids))
        for error in damaged:
            report(error)
        t = next((times[c][index] for c in camera_ids if index in times[c]), index / take.fps)
        return index, t, images

    if indices and _stored_uncompressed(take, camera_ids, indices[0]):
        for index in indices:
            yield ready(index, load(index))
        return
    with ThreadPoolExecutor(max_workers=max(1, workers), thread_name_prefix="decode") as pool:
        # Only the next ``lookahead`` frame sets are held: the images are freed as
        # each is yielded.
        pending = deque(pool.submit(load, i) for i in indices[:lookahead])
        for position, index in enumerate(indices):
            loaded = pending.popleft().result()
            if position + lookahead < len(indices):
                pending.append(pool.submit(load, indices[position + lookahead]))
            yield ready(index, loaded)


FrameSets = Iterator[tuple[int, float, dict[str, np.ndarray | None]]]

#: Frame files whose pixels are stored as they are: reading one needs no decoder.
UNCOMPRESSED_EXTENSIONS = (".pgm", ".bmp")


def _stored_uncompressed(take: TakeInfo, camera_ids: Sequence[str], index: int) -> bool:
    """Every camera's frame ``index`` that exists is a PGM or BMP file (a missing
    one says nothing; none at all: False)."""
    paths = [take.frame_path(cid, index) for cid in camera_ids]
    found = [p for p in paths if p is not None]
    return bool(found) and all(p.suffix.lower() in UNCOMPRESSED_EXTENSIONS for p in found)


@dataclass
class _TakeRun:
    """The state one :func:`run_take` shares between its passes: the sinks, the
    callbacks and the counts of the frames done (each frame of the take once)."""

    take: TakeInfo
    writers: Sequence[Any]
    progress: Progress | None
    on_frame: Callable[[FrameSetResult], None] | None
    strict: bool
    tell: OnDamaged
    io_timings: StageTimings = field(default_factory=StageTimings)
    dropped: dict[str, int] = field(default_factory=dict)
    damaged: dict[str, int] = field(default_factory=dict)
    #: ``(frame index, path)`` of every damaged frame file, as met (sorted at the end).
    damaged_at: list[tuple[int, Path]] = field(default_factory=list)
    marker_frames: int = 0
    reconstructed: int = 0
    done: int = 0

    def __post_init__(self) -> None:
        self.dropped = dict.fromkeys(self.take.ids, 0)
        self.damaged = dict.fromkeys(self.take.ids, 0)

    def frame_sets(self, order: Sequence[int], *, skip_damaged: int | None = None) -> FrameSets:
        """The frame sets of ``order``, decoded ahead; a damaged file at frame
        ``skip_damaged`` is neither reported nor counted (another pass does it)."""

        def count_damaged(error: DamagedFrameError) -> None:
            if error.index is not None and error.index == skip_damaged:
                return
            if error.camera_id in self.damaged:
                self.damaged[error.camera_id] += 1
            self.damaged_at.append((-1 if error.index is None else error.index, error.path))
            self.tell(error)

        return iter_frame_sets(
            self.take,
            self.take.ids,
            self.io_timings,
            strict=self.strict,
            on_damaged=count_damaged,
            order=order,
        )

    def count(self, images: Mapping[str, np.ndarray | None], result: FrameSetResult) -> None:
        """One frame of the take done (its real index and time in ``result``)."""
        for cid, image in images.items():
            self.dropped[cid] += image is None
        rec = result.reconstruction
        self.marker_frames += len(rec.names)
        self.reconstructed += int(rec.valid.sum())
        if self.on_frame is not None:
            self.on_frame(result)
        self.done += 1
        if self.progress is not None:
            self.progress(self.done, self.take.frame_count)

    def write(self, rec: Reconstruction) -> None:
        with self.io_timings.measure("write"):
            for writer in self.writers:
                writer.write_frame(rec)

    def summary(self, pipelines: Sequence[MocapPipeline], wall_s: float) -> RunSummary:
        """The summary of the run; ``pipelines[0]`` is the forward pass's."""
        timings = StageTimings()
        for pipeline in pipelines:
            timings.merge(pipeline.timings())
        timings.merge(self.io_timings)
        return RunSummary(
            frames=self.take.frame_count,
            names=pipelines[0].names,
            marker_frames=self.marker_frames,
            reconstructed=self.reconstructed,
            dropped_frames=self.dropped,
            timings=timings,
            wall_s=wall_s,
            unmatched_clicks=pipelines[0].unmatched_clicks,
            damaged_frames=self.damaged,
            damaged_paths=[path for _, path in sorted(self.damaged_at, key=lambda e: e[0])],
        )


def _forward_pass(pipeline: MocapPipeline, run: _TakeRun, first: int) -> None:
    """Frames ``first`` … F-1 in take order (the clicks at ``first``), each written
    as it is reconstructed."""
    for index, time_s, images in run.frame_sets(range(first, run.take.frame_count)):
        result = pipeline.process(images, index, time_s)
        run.write(result.reconstruction)
        run.count(images, result)


def _backward_pass(pipeline: MocapPipeline, run: _TakeRun, first: int) -> list[Reconstruction]:
    """Frames ``first`` … 0 in descending order (the clicks at ``first``); returns
    the Reconstructions of frames 0 … ``first`` - 1, in take order, with their real
    indices and times. Frame ``first`` itself is tracked (the clicks are there)
    but neither counted nor kept: the forward pass has it.

    The pipeline sees time running forwards (index' = 2·first - index,
    t' = 2·t(first) - t): its trackers and 3D predictor predict over gaps from
    increasing indices."""
    earlier: list[Reconstruction] = []
    t_first = 0.0
    for index, time_s, images in run.frame_sets(range(first, -1, -1), skip_damaged=first):
        if index == first:
            t_first = time_s
        mirrored = pipeline.process(images, 2 * first - index, 2.0 * t_first - time_s)
        if index == first:
            continue
        result = _unmirrored(mirrored, index, time_s)
        earlier.append(result.reconstruction)
        run.count(images, result)
    earlier.reverse()
    return earlier


def _unmirrored(result: FrameSetResult, index: int, time_s: float) -> FrameSetResult:
    """A backward pass's result at its real frame ``index`` and ``time_s`` (s)."""
    return FrameSetResult(
        index,
        time_s,
        {cid: replace(cam, index=index) for cid, cam in result.cameras.items()},
        replace(result.reconstruction, index=index, time_s=time_s),
    )


def _labelled_pipeline(
    calibration: Calibration,
    labels: InitialLabels | None,
    settings: PipelineSettings | None,
    detectors: Mapping[str, AbstractPOIDetector] | None = None,
    marker_set: MarkerSet | None = None,
) -> MocapPipeline:
    """A pipeline with the clicks of ``labels`` scheduled at ``labels.frame`` (none:
    the marker set names every marker); ``detectors`` (camera id → detector
    already tuned for the take) replace its own."""
    pipeline = MocapPipeline(calibration, session_names(labels, marker_set), settings, marker_set)
    for cid, detector in (detectors or {}).items():
        pipeline.cameras[cid].detector = detector
    if labels is not None:
        pipeline.schedule_labels(labels)
    return pipeline


def run_take(
    take: TakeInfo,
    calibration: Calibration,
    labels: InitialLabels | None,
    writers: Sequence[Any] = (),
    settings: PipelineSettings | None = None,
    *,
    marker_set: MarkerSet | None = None,
    progress: Progress | None = None,
    on_frame: Callable[[FrameSetResult], None] | None = None,
    report: Callable[[str], None] | None = None,
    strict: bool = False,
    on_damaged: OnDamaged | None = None,
) -> RunSummary:
    """Process every frame of ``take``; each writer gets every frame's Reconstruction
    in take order (writers must be opened by the caller with the pipeline's names:
    see :func:`session_names`). Detectors with automatic settings choose them first
    from frames spread over the take; ``report(line)`` gets what each camera chose.

    ``labels`` may be None when a ``marker_set`` is given: the labeller then names
    every marker from the first frame on with no clicks (with both, the clicks name
    what they name and the marker set the rest, and finds markers lost and back).

    Labels at a frame L > 0 (file-formats.md §3): the take is tracked backwards
    from L to 0 first (its Reconstructions, small, are kept and written once it is
    done), then forwards from L to the end, each frame written as it comes.
    ``on_frame`` gets every frame once as it is processed (so frames L-1 … 0 in
    descending order first), with the real index and time; ``progress(done, F)``
    counts each frame of the take once.

    A frame file that cannot be decoded is a dropped frame: ``on_damaged`` gets
    its DamagedFrameError once, as it is met (default: a warning on stderr) and
    the summary counts it. ``strict``: it raises the DamagedFrameError (bad input)
    instead; the writers keep the frames written before it (none when it lies
    before L: the backward pass writes nothing until it is done)."""
    from openmocap_studio.pipeline.detection.take_settings import tune_for_take

    if labels is None and marker_set is None:
        raise InputError("give labels, a marker set, or both", "--labels")
    validate_inputs(take, calibration, labels)
    rig = calibration.subset(take.ids)
    forward = _labelled_pipeline(rig, labels, settings, marker_set=marker_set)
    detectors = {cid: stage.detector for cid, stage in forward.cameras.items()}
    tune_for_take(take, detectors, report)
    run = _TakeRun(take, writers, progress, on_frame, strict, on_damaged or warn_damaged)
    pipelines = [forward]
    start = time.perf_counter()
    first = labels.frame if labels is not None else 0
    if first > 0:
        # A fresh pipeline (its own trackers and 3D state) on the same tuned detectors.
        backward = _labelled_pipeline(rig, labels, settings, detectors, marker_set)
        pipelines.append(backward)
        for rec in _backward_pass(backward, run, first):
            run.write(rec)
        if forward.engine.labeller is not None and backward.engine.labeller is not None:
            forward.engine.labeller.continue_from(backward.engine.labeller)
    _forward_pass(forward, run, first)
    return run.summary(pipelines, time.perf_counter() - start)


def session_names(
    labels: InitialLabels | None, marker_set: MarkerSet | None = None
) -> tuple[str, ...]:
    """The marker names a take processed with these labels (and marker set) will
    have, in order: the labels' names, then the marker set's others."""
    names = list(labels.names) if labels is not None else []
    if marker_set is not None:
        names.extend(marker_set.names)
    return tuple(dict.fromkeys(names))

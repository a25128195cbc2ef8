"""Pipeline benchmark: what the speed targets need, in one run, ours beside a plain
OpenCV baseline measured on the same frames.

Run ``python scripts/bench_pipeline.py`` (``--quick`` for a short run: one
repeat instead of 5 in memory and 3 end to end, 2 and 4 cameras). Prints, in one
run on this machine (with its load average, the machine is shared):

1. POI detection µs per 640x480 frame (20 markers): ours, the plain OpenCV way
   (threshold + findContours + moments) and a plain read of the frame (the floor),
   with ratios (from scripts/bench_detection.py);
2. per-stage µs per frame set on 4-camera takes (the 18-marker procedural
   "walking" scene and the 41-marker OpenSim walk; frames already in memory, one
   thread, ``cv2.setNumThreads(1)``): detect (all cameras), track (all cameras),
   3D (ours: the capture stage, i.e. the 3D → 2D hints plus
   ``CaptureStage.reconstruct`` with its feedback rules; baseline: undistort +
   DLT), other (the rest of the loop), total and frame sets/s, for ours
   (``MocapPipeline``; detect/track from ``MocapPipeline.timings()``) and for the
   plain baseline (below), with the ratio;
3. whole-pipeline frame sets/s for 2, 4 and 8 cameras on the 41-marker walk, ours
   and the baseline, with PNG decoding of a frame reported apart;
4. end to end on the 4-camera walk written as PGM frames, start-up included, as
   subprocesses: ``openmocap-studio process`` against this script's
   ``--baseline-process`` mode (the baseline as a standalone script: cv2.imread,
   the project's TRC writer); best wall time of 3 runs each, and the ratio; the
   same on a one-frame copy of the take (start-up + one frame set) and on a long
   take (the walk played forwards then backwards, 10 times: 1510 frame sets, 25 s
   at 60 Hz, the length of a real take, where start-up weighs less);
5. accuracy and label swaps on the walk: ours against the original OpenMoCap's
   greedy nearest-neighbour tracking inside our pipeline (all cameras triangulated
   with no outlier rejection, no 3D feedback), and the plain baseline's TRC.

The plain baseline ("the textbook way", no project code in the loop): per camera
``cv2.threshold`` + ``cv2.findContours`` + ``cv2.moments`` centroids; per camera a
greedy nearest-neighbour tracker (each label in turn takes the centroid nearest
its alpha-beta prediction within 5 % of the image diagonal, alpha 1.0, beta 0.8,
as the original OpenMoCap; labels start from labels.json's clicks); every
labelled marker seen by two or more cameras triangulated from all of them with
``cv2.undistortPoints`` and a DLT solved by ``np.linalg.svd``, one marker at a
time.

Targets: detection ≤ 3x the floor; ≥ 1000 frame sets/s for 4 cameras on one core
(frames in memory); end to end, ours ≥ 3x faster than the baseline.

Only the project's file readers, the model and the TRC writer are imported at the
top: ``--baseline-process`` starts without the pipeline (its start-up is the
baseline's own).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from openmocap_studio.io.calibration_file import read_calibration
from openmocap_studio.io.labels_file import read_labels
from openmocap_studio.io.take import TakeInfo, read_frame, read_take
from openmocap_studio.io.trc import TrcWriter, read_trc
from openmocap_studio.model.calibration import Calibration
from openmocap_studio.model.labels import InitialLabels
from openmocap_studio.model.reconstruction import Reconstruction

HERE = Path(__file__).resolve().parent
WALK = HERE.parent / "tests" / "data" / "opensim_gait2354_subject01_walk1.trc"
#: The detector's default threshold: a pixel >= 230 is a marker pixel.
THRESHOLD = 230
#: Frame sets/s the pipeline must reach for 4 cameras on one core (frames in memory).
TARGET_FRAME_SETS_PER_S = 1000.0
#: End to end (start-up included), ours must be this many times faster.
TARGET_END_TO_END = 3.0
#: Laps of the long end-to-end take (forwards, backwards, ...).
LONG_TAKE_LAPS = 10
#: Frames of the procedural "walking" scene rendered (100 Hz).
WALKING_FRAMES = 151


def load_average() -> str:
    """``load average 1/5/15 min: a, b, c (N cores)``."""
    try:
        one, five, fifteen = os.getloadavg()
    except OSError:  # pragma: no cover - not on this platform
        return f"load average unavailable ({os.cpu_count()} cores)"
    return f"load average 1/5/15 min: {one:.2f}, {five:.2f}, {fifteen:.2f} ({os.cpu_count()} cores)"


# ====================================================================== baseline
# Plain OpenCV + numpy, one function per stage: nothing of the project's pipeline.
def baseline_detect(image: np.ndarray) -> np.ndarray:
    """``(N, 2)`` float64 centroids of the bright blobs: threshold, findContours,
    one ``cv2.moments`` per contour."""
    _, binary = cv2.threshold(image, THRESHOLD - 1, 255, cv2.THRESH_BINARY)
    contours, _ = cv2.findContours(binary, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    out = []
    for contour in contours:
        m = cv2.moments(contour)
        if m["m00"] > 0:
            out.append((m["m10"] / m["m00"], m["m01"] / m["m00"]))
        else:  # a one- or two-pixel blob has no area: its mean point
            out.append(tuple(contour.reshape(-1, 2).mean(axis=0)))
    return np.array(out, np.float64).reshape(-1, 2)


class BaselineTracker:
    """One camera's greedy nearest-neighbour alpha-beta tracker (the original
    OpenMoCap's): each label in turn takes the centroid nearest its prediction
    within 5 % of the image diagonal (one centroid may feed two labels)."""

    def __init__(self, width: int, height: int, alpha: float = 1.0, beta: float = 0.8) -> None:
        self.radius = 0.05 * float(np.hypot(width, height))
        self.alpha, self.beta = alpha, beta
        self.pos: dict[str, np.ndarray] = {}
        self.vel: dict[str, np.ndarray] = {}

    def update(self, centroids: np.ndarray) -> dict[str, np.ndarray]:
        """Advance one frame; returns ``{name: (x, y)}`` of the labels that found a
        centroid (the others coast on their prediction and are not measured)."""
        measured: dict[str, np.ndarray] = {}
        for name, pos in self.pos.items():
            predicted = pos + self.vel[name]
            if len(centroids):
                d = np.hypot(centroids[:, 0] - predicted[0], centroids[:, 1] - predicted[1])
                j = int(np.argmin(d))
                if d[j] <= self.radius:
                    residual = centroids[j] - predicted
                    self.pos[name] = predicted + self.alpha * residual
                    self.vel[name] = self.vel[name] + self.beta * residual
                    measured[name] = self.pos[name]
                    continue
            self.pos[name] = predicted
        return measured

    def click(self, name: str, x: float, y: float, centroids: np.ndarray) -> np.ndarray | None:
        """Start ``name`` at the centroid within 10 px of the click (None: none)."""
        if not len(centroids):
            return None
        d = np.hypot(centroids[:, 0] - x, centroids[:, 1] - y)
        j = int(np.argmin(d))
        if d[j] > 10.0:
            return None
        self.pos[name] = centroids[j].copy()
        self.vel[name] = np.zeros(2)
        return self.pos[name]


def baseline_triangulate(
    views: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray]],
    measured: Sequence[Mapping[str, np.ndarray]],
    names: Sequence[str],
) -> np.ndarray:
    """``(M, 3)`` points (NaN: seen by fewer than 2 cameras) by DLT from every
    camera that measured the marker. ``views`` is ``(K, dist, [R | t])`` per camera;
    each camera's points are undistorted to normalized coordinates with
    ``cv2.undistortPoints``, then one ``np.linalg.svd`` per marker."""
    normalized: list[dict[str, np.ndarray]] = []
    for (K, dist, _), points in zip(views, measured, strict=True):
        if not points:
            normalized.append({})
            continue
        keys = list(points)
        xy = np.array([points[k] for k in keys], np.float64).reshape(-1, 1, 2)
        und = cv2.undistortPoints(xy, K, dist).reshape(-1, 2)
        normalized.append(dict(zip(keys, und, strict=True)))
    xyz = np.full((len(names), 3), np.nan)
    for m, name in enumerate(names):
        rows = []
        for (_, _, P), points in zip(views, normalized, strict=True):
            p = points.get(name)
            if p is not None:
                rows.append(p[0] * P[2] - P[0])
                rows.append(p[1] * P[2] - P[1])
        if len(rows) >= 4:
            _, _, vt = np.linalg.svd(np.array(rows))
            X = vt[-1]
            if abs(X[3]) > 1e-12:
                xyz[m] = X[:3] / X[3]
    return xyz


class BaselinePipeline:
    """The plain pipeline over frame sets: detect, track, triangulate, with the
    seconds spent in each stage summed in ``seconds``."""

    def __init__(self, calibration: Calibration, labels: InitialLabels) -> None:
        self.names = labels.names
        self.labels = labels
        self.camera_ids = [cam.id for cam in calibration.cameras]
        self.views = [
            (cam.K, cam.dist, np.hstack([cam.R, cam.t[:, None]])) for cam in calibration.cameras
        ]
        self.trackers = [BaselineTracker(cam.width, cam.height) for cam in calibration.cameras]
        self.seconds = {"detect": 0.0, "track": 0.0, "triangulate": 0.0}

    def process(self, images: Mapping[str, np.ndarray | None], index: int) -> np.ndarray:
        """``(M, 3)`` labelled points of frame set ``index``."""
        t0 = time.perf_counter()
        centroids = [
            baseline_detect(image) if (image := images.get(cid)) is not None else np.zeros((0, 2))
            for cid in self.camera_ids
        ]
        t1 = time.perf_counter()
        measured = [tr.update(c) for tr, c in zip(self.trackers, centroids, strict=True)]
        if index == self.labels.frame:
            for c, cid in enumerate(self.camera_ids):
                for click in self.labels.cameras.get(cid, ()):
                    p = self.trackers[c].click(click.name, click.x, click.y, centroids[c])
                    if p is not None:
                        measured[c][click.name] = p
        t2 = time.perf_counter()
        xyz = baseline_triangulate(self.views, measured, self.names)
        t3 = time.perf_counter()
        self.seconds["detect"] += t1 - t0
        self.seconds["track"] += t2 - t1
        self.seconds["triangulate"] += t3 - t2
        return xyz


def baseline_process(take_dir: Path, cal_path: Path, labels_path: Path, out: Path) -> int:
    """The baseline as a standalone run over a take: frames read with cv2.imread,
    a TRC written with the project's TrcWriter. Returns the frames written."""
    take = read_take(take_dir)
    calibration = read_calibration(cal_path).subset(take.ids)
    labels = read_labels(labels_path)
    pipeline = BaselinePipeline(calibration, labels)
    residual = np.full(len(pipeline.names), np.nan)
    writer = TrcWriter()
    writer.open(out, pipeline.names, take.fps, calibration.units)
    try:
        for index in range(take.frame_count):
            images = {}
            for cid in take.ids:
                path = take.frame_path(cid, index)
                images[cid] = None if path is None else cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
            xyz = pipeline.process(images, index)
            writer.write_frame(
                Reconstruction(index, index / take.fps, tuple(pipeline.names), xyz, residual)
            )
    finally:
        writer.close()
    return take.frame_count


# ================================================================= ours (lazy)
_NEAREST: Any = None


def nearest_tracker_class() -> Any:
    """The original OpenMoCap's tracker as a tracker of our pipeline, registered as
    ``nearest-baseline`` (made on first use: the pipeline is imported lazily)."""
    global _NEAREST
    if _NEAREST is not None:
        return _NEAREST
    from openmocap_studio.model.pois import POIs
    from openmocap_studio.model.tracked import TrackedPoints
    from openmocap_studio.pipeline.tracking import TRACKERS, AbstractTracker

    class NearestNeighbourTracker(AbstractTracker):
        """Each label in turn takes the POI nearest its alpha-beta prediction within
        5 % of the image diagonal — greedy, so one POI can feed two labels — and
        ignores 3D hints and corrections."""

        def __init__(self, params: object = None) -> None:
            super().__init__(params)
            self._pos: dict[str, np.ndarray] = {}
            self._vel: dict[str, np.ndarray] = {}
            self._last = POIs()
            self._index: int | None = None

        def update(
            self,
            pois: POIs,
            hints: Mapping[str, Any] | None = None,
            *,
            index: int | None = None,
        ) -> TrackedPoints:
            steps = 1
            if index is not None and self._index is not None:
                steps = max(int(index) - self._index, 1)
            if index is not None:
                self._index = int(index)
            radius = 0.05 * float(np.hypot(self.width, self.height))
            names, xy, found = [], [], []
            for name in list(self._pos):
                predicted = self._pos[name] + steps * self._vel[name]
                j, d = pois.nearest(*predicted)
                if j >= 0 and d <= radius:
                    residual = pois.xy[j] - predicted
                    self._pos[name] = predicted + 1.0 * residual
                    self._vel[name] = self._vel[name] + 0.8 * residual
                else:
                    self._pos[name] = predicted
                    j = -1
                names.append(name)
                xy.append(self._pos[name])
                found.append(j)
            self._last = pois
            # poi_index may repeat here: that is the original's flaw this baseline shows.
            return TrackedPoints(names, np.reshape(xy, (-1, 2)), found, pois)

        def current(self) -> TrackedPoints:
            names = list(self._pos)
            xy = np.reshape([self._pos[n] for n in names], (-1, 2))
            found = [self._last.nearest(*p)[0] for p in xy]
            return TrackedPoints(names, xy, found, self._last)

        def set_label(self, name: str, x: float, y: float) -> bool:
            j, d = self._last.nearest(x, y)
            if j < 0 or d > 10.0:
                return False
            self._pos[name] = self._last.xy[j].copy()
            self._vel[name] = np.zeros(2)
            return True

        def correct(self, name: str, x: float, y: float) -> None:
            """The baseline has no 3D feedback."""

        def remove_label(self, name: str) -> None:
            self._pos.pop(name, None)
            self._vel.pop(name, None)

        def clear_labels(self) -> None:
            self._pos, self._vel = {}, {}

        @property
        def labels(self) -> list[str]:
            return list(self._pos)

    if "nearest-baseline" not in TRACKERS:
        TRACKERS.register("nearest-baseline")(NearestNeighbourTracker)
    _NEAREST = NearestNeighbourTracker
    return _NEAREST


def nearest_settings() -> Any:
    """Our pipeline with the original's tracker, every camera, no feedback."""
    from openmocap_studio.pipeline.runner import PipelineSettings

    nearest_tracker_class()
    return PipelineSettings(
        tracker="nearest-baseline",
        reconstructor_params={"tolerance_px": 1e9},  # every camera, no outlier rejection
        feedback=False,
    )


# ===================================================================== takes
def render(
    out: Path,
    n_cameras: int,
    scene: str = "walk",
    *,
    frames: int | None = None,
    image_format: str = "png",
) -> Path:
    """Render a take: ``scene`` "walk" (the 41-marker OpenSim walk of tests/data, 60
    Hz) or "walking" (the procedural scene, 18 markers, 100 Hz)."""
    from openmocap_studio.cameras.rig import SyntheticRig
    from openmocap_studio.cameras.scenes import TrajectoryScene, scene_from_name_or_file
    from openmocap_studio.cameras.synth_take import render_take

    if scene == "walk":
        source = TrajectoryScene.from_file(WALK)
    else:
        source = scene_from_name_or_file(scene, rate_hz=100)
        frames = frames or WALKING_FRAMES
    rig = SyntheticRig.around(source, n_cameras, seed=0)
    name = f"{scene}{n_cameras}{'' if image_format == 'png' else '-' + image_format}"
    if frames is not None:
        name += f"-{frames}f"
    result = render_take(
        source, rig, out / name, frames=frames, noise_sigma=2.0, image_format=image_format
    )
    return result.take_dir


@dataclass
class Loaded:
    take: TakeInfo
    calibration: Calibration
    labels: InitialLabels
    frames: list[dict[str, np.ndarray | None]]
    decode_us: float  # µs to decode one frame file
    scene_markers: int  # markers in the ground truth (some may not be labelled)

    @property
    def markers(self) -> int:
        return len(self.labels.names)


def load(take_dir: Path) -> Loaded:
    take = read_take(take_dir)
    cal = read_calibration(take_dir / "calibration.json").subset(take.ids)
    labels = read_labels(take_dir / "labels.json")
    t0 = time.perf_counter()
    frames = [{c: read_frame(take, c, i) for c in take.ids} for i in range(take.frame_count)]
    decode_us = 1e6 * (time.perf_counter() - t0) / (take.frame_count * len(take.ids))
    scene_markers = len(read_trc(take_dir / "ground_truth.trc").names)
    return Loaded(take, cal, labels, frames, decode_us, scene_markers)


@dataclass(frozen=True)
class StageRow:
    """One timed run over a take's frames in memory: seconds per stage, summed."""

    who: str  # "ours" or "baseline"
    cameras: int
    markers: int
    frames: int
    detect_s: float
    track_s: float
    three_d_s: float  # ours: hints + CaptureStage.reconstruct; baseline: undistort + DLT
    total_s: float
    reconstruct_s: float = float("nan")  # ours: StageTimings "reconstruct" alone

    def us(self, seconds: float) -> float:
        return 1e6 * seconds / self.frames

    @property
    def other_s(self) -> float:
        return self.total_s - self.detect_s - self.track_s - self.three_d_s

    @property
    def frame_sets_per_s(self) -> float:
        return self.frames / self.total_s


def run_ours(data: Loaded) -> StageRow:
    """One run of MocapPipeline over the frames. detect/track/reconstruct from
    ``MocapPipeline.timings()``; the capture stage (hints + reconstruct, which the
    timings' "reconstruct" covers only part of) timed around its two calls."""
    from openmocap_studio.pipeline.detection.take_settings import tune_for_take
    from openmocap_studio.pipeline.runner import MocapPipeline

    pipeline = MocapPipeline(data.calibration, data.labels.names)
    # As `process` (pipeline.runner.run_take): automatic detector settings chosen
    # from frames spread over the take before the loop (untimed here), not sampled
    # from the frames as they come, which a live camera does.
    tune_for_take(data.take, {cid: stage.detector for cid, stage in pipeline.cameras.items()})
    pipeline.schedule_labels(data.labels)
    capture = pipeline.capture
    spent = [0.0]

    def timed(method: Any) -> Any:
        def call(*args: Any, **kwargs: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return method(*args, **kwargs)
            finally:
                spent[0] += time.perf_counter() - t0

        return call

    capture.hints = timed(capture.hints)  # type: ignore[method-assign]
    capture.reconstruct = timed(capture.reconstruct)  # type: ignore[method-assign]
    fps = data.take.fps
    t0 = time.perf_counter()
    for i, images in enumerate(data.frames):
        pipeline.process(images, i, i / fps)
    total = time.perf_counter() - t0
    timings = pipeline.timings()
    return StageRow(
        "ours",
        len(data.take.ids),
        data.markers,
        len(data.frames),
        timings.total_s["detect"],
        timings.total_s["track"],
        spent[0],
        total,
        timings.total_s["reconstruct"],
    )


def run_baseline(data: Loaded) -> StageRow:
    pipeline = BaselinePipeline(data.calibration, data.labels)
    t0 = time.perf_counter()
    for i, images in enumerate(data.frames):
        pipeline.process(images, i)
    total = time.perf_counter() - t0
    s = pipeline.seconds
    return StageRow(
        "baseline",
        len(data.take.ids),
        data.markers,
        len(data.frames),
        s["detect"],
        s["track"],
        s["triangulate"],
        total,
    )


def measure(data: Loaded, repeats: int) -> tuple[StageRow, StageRow]:
    """Best run (shortest total) of each, ours and the baseline taking turns so
    that a change of load hits both."""
    ours: StageRow | None = None
    base: StageRow | None = None
    for _ in range(max(repeats, 1)):
        o, b = run_ours(data), run_baseline(data)
        ours = o if ours is None or o.total_s < ours.total_s else ours
        base = b if base is None or b.total_s < base.total_s else base
    assert ours is not None and base is not None
    return ours, base


def warm_up(data: Loaded) -> None:
    """Compile (or load) the numba kernels before anything is timed."""
    run_ours(data)
    run_baseline(data)


STAGE_HEADER = (
    f"{'take':<27} {'who':<9} {'detect':>8} {'track':>8} {'3D':>8} {'other':>7} "
    f"{'total':>8} {'frame sets/s':>13}"
)


def format_stage_rows(label: str, ours: StageRow, base: StageRow) -> list[str]:
    """Three lines: ours, the baseline (µs per frame set), and the ratio."""
    lines = []
    for row in (ours, base):
        lines.append(
            f"{label:<27} {row.who:<9} {row.us(row.detect_s):>8.0f} {row.us(row.track_s):>8.0f} "
            f"{row.us(row.three_d_s):>8.0f} {row.us(row.other_s):>7.0f} "
            f"{row.us(row.total_s):>8.0f} {row.frame_sets_per_s:>13.0f}"
        )

    def ratio(a: float, b: float) -> str:
        return f"{a / b:.2f}" if b > 0 else "-"

    lines.append(
        f"{label:<27} {'ours/base':<9} {ratio(ours.detect_s, base.detect_s):>8} "
        f"{ratio(ours.track_s, base.track_s):>8} {ratio(ours.three_d_s, base.three_d_s):>8} "
        f"{'':>7} {ratio(ours.total_s, base.total_s):>8} "
        f"{ratio(ours.frame_sets_per_s, base.frame_sets_per_s) + 'x':>13}"
    )
    return lines


def stage_table(rows: Sequence[tuple[str, StageRow, StageRow]]) -> str:
    """The per-stage table of ``(label, ours, baseline)`` rows."""
    lines = [
        "Per stage, µs per frame set (frames in memory, one thread, cv2 threads = "
        f"{cv2.getNumThreads()}; best of the repeats); {load_average()}",
        "  3D: ours = hints + CaptureStage.reconstruct (feedback rules included); "
        "baseline = undistort + DLT",
        "  ratio row: time ours/baseline per stage; frame sets/s ours/baseline",
        "  take: cameras (c), markers labelled at frame 0 / in the scene (m), frames (f)",
        STAGE_HEADER,
    ]
    for label, ours, base in rows:
        lines.extend(format_stage_rows(label, ours, base))
    for label, ours, _ in rows:
        lines.append(
            f"  {label}: of ours' 3D, MocapPipeline.timings() 'reconstruct' = "
            f"{ours.us(ours.reconstruct_s):.0f} µs (the rest: hints, gathering the labels, "
            "updating the prediction)"
        )
    four = [(label, o) for label, o, _ in rows if o.cameras == 4]
    for label, o in four:
        verdict = "met" if o.frame_sets_per_s >= TARGET_FRAME_SETS_PER_S else "NOT met"
        lines.append(
            f"  target ≥ {TARGET_FRAME_SETS_PER_S:.0f} frame sets/s for 4 cameras on one core: "
            f"{label}: {o.frame_sets_per_s:.0f} ({verdict})"
        )
    return "\n".join(lines)


def rate_table(rows: Sequence[tuple[int, StageRow, StageRow, float]]) -> str:
    """Frame sets/s per camera count: ``(cameras, ours, baseline, decode µs)``."""
    lines = [
        "Whole pipeline, frame sets/s (detect + track + 3D, one thread, frames in memory); "
        + load_average(),
        f"{'cameras':>7} {'markers':>7} {'ours':>8} {'baseline':>9} {'ours/base':>10} "
        f"{'PNG decode µs/frame':>20}",
    ]
    for n, ours, base, decode in rows:
        lines.append(
            f"{n:>7} {ours.markers:>7} {ours.frame_sets_per_s:>8.0f} "
            f"{base.frame_sets_per_s:>9.0f} "
            f"{ours.frame_sets_per_s / base.frame_sets_per_s:>9.2f}x {decode:>20.0f}"
        )
    return "\n".join(lines)


# ================================================================ end to end
def studio_command() -> list[str]:
    exe = shutil.which("openmocap-studio")
    if exe is None:
        raise SystemExit("openmocap-studio is not on PATH (pip install -e .)")
    return [exe]


@dataclass(frozen=True)
class EndToEnd:
    ours_s: float
    baseline_s: float
    ours_frames: int
    baseline_frames: int
    take_frames: int
    cameras: int
    markers: int
    runs: int
    #: The same on a one-frame take (start-up + one frame set), when measured.
    ours_startup_s: float | None = None
    baseline_startup_s: float | None = None

    @property
    def ratio(self) -> float:
        """How many times faster ours is (baseline wall / ours wall)."""
        return self.baseline_s / self.ours_s


def _commands(take_dir: Path, out_dir: Path, tag: str) -> dict[str, tuple[list[str], Path]]:
    cal, lab = take_dir / "calibration.json", take_dir / "labels.json"
    ours_out, base_out = out_dir / f"{tag}_ours.trc", out_dir / f"{tag}_baseline.trc"
    ours = [*studio_command(), "process", str(take_dir), "--calibration", str(cal)]
    ours += ["--labels", str(lab), "-o", str(ours_out), "-q"]
    base = [sys.executable, str(Path(__file__).resolve()), "--baseline-process"]
    base += [str(take_dir), str(cal), str(lab), str(base_out)]
    return {"ours": (ours, ours_out), "baseline": (base, base_out)}


def _best_walls(take_dir: Path, out_dir: Path, repeats: int, tag: str) -> dict[str, float]:
    """Best wall time of each command over ``repeats`` runs, taking turns."""
    best = {"ours": float("inf"), "baseline": float("inf")}
    for _ in range(max(repeats, 1)):
        for who, (cmd, _) in _commands(take_dir, out_dir, tag).items():
            t0 = time.perf_counter()
            done = subprocess.run(cmd, capture_output=True, text=True)
            wall = time.perf_counter() - t0
            if done.returncode != 0:
                raise RuntimeError(f"{who} failed ({done.returncode}): {done.stderr.strip()}")
            best[who] = min(best[who], wall)
    return best


def ping_pong_take(take_dir: Path, out: Path, laps: int = LONG_TAKE_LAPS) -> Path:
    """A long take made of ``take_dir``'s frames played forwards, then backwards,
    ``laps`` times (the motion has no jump); its frame files are hard links to the
    originals (copies where links are refused). Same calibration and labels."""
    take = read_take(take_dir)
    doc = json.loads(take.json_path.read_text())
    n = take.frame_count
    order = [i if lap % 2 == 0 else n - 1 - i for lap in range(laps) for i in range(n)]
    out.mkdir(parents=True)
    for cam_id in take.ids:
        dst = out / take.camera(cam_id).folder
        dst.mkdir()
        for k, i in enumerate(order):
            src = take.frame_path(cam_id, i)
            if src is None:
                continue  # a dropped frame stays dropped
            try:
                os.link(src, dst / f"{k:06d}{src.suffix}")
            except OSError:
                shutil.copyfile(src, dst / f"{k:06d}{src.suffix}")
    doc["frame_count"] = len(order)
    (out / "take.json").write_text(json.dumps(doc, indent=2))
    for name in ("calibration.json", "labels.json"):
        shutil.copyfile(take_dir / name, out / name)
    return out


def end_to_end(
    take_dir: Path,
    out_dir: Path,
    repeats: int = 3,
    startup_take: Path | None = None,
    tag: str = "e2e",
) -> EndToEnd:
    """Best wall time of ``repeats`` runs (taking turns) of ``openmocap-studio
    process`` and of this script's ``--baseline-process`` on the take (start-up
    included); each run's TRC is read back to count its frames. With
    ``startup_take`` (a one-frame take), the same on it: what start-up costs."""
    take = read_take(take_dir)
    labels = read_labels(take_dir / "labels.json")
    best = _best_walls(take_dir, out_dir, repeats, tag)
    startup = None
    if startup_take is not None:
        startup = _best_walls(startup_take, out_dir, repeats, f"{tag}_one_frame")
    outs = _commands(take_dir, out_dir, tag)
    return EndToEnd(
        best["ours"],
        best["baseline"],
        read_trc(outs["ours"][1]).n_frames,
        read_trc(outs["baseline"][1]).n_frames,
        take.frame_count,
        len(take.ids),
        len(labels.names),
        max(repeats, 1),
        None if startup is None else startup["ours"],
        None if startup is None else startup["baseline"],
    )


def format_end_to_end(e2e: EndToEnd, kind: str = "") -> str:
    verdict = "met" if e2e.ratio >= TARGET_END_TO_END else "NOT met"
    lines = [
        f"End to end, {kind}PGM take ({e2e.cameras} cameras, {e2e.markers} markers, "
        f"{e2e.take_frames} frames), start-up included, best of {e2e.runs}; " + load_average(),
        f"  ours:     openmocap-studio process -q       {e2e.ours_s:7.2f} s "
        f"({e2e.ours_frames} TRC frames)",
        f"  baseline: bench_pipeline.py --baseline-process {e2e.baseline_s:5.2f} s "
        f"({e2e.baseline_frames} TRC frames)",
        f"  ours is {e2e.ratio:.2f}x as fast as the baseline "
        f"(target ≥ {TARGET_END_TO_END:.0f}x: {verdict})",
    ]
    if e2e.ours_startup_s is not None and e2e.baseline_startup_s is not None:
        rest = e2e.take_frames - 1
        lines.append(
            f"  one-frame take (start-up + 1 frame set): ours {e2e.ours_startup_s:.2f} s, "
            f"baseline {e2e.baseline_startup_s:.2f} s"
        )
        if rest > 0:
            ours_rate = rest / max(e2e.ours_s - e2e.ours_startup_s, 1e-9)
            base_rate = rest / max(e2e.baseline_s - e2e.baseline_startup_s, 1e-9)
            lines.append(
                f"  difference (the other {rest} frame sets, decoding included): "
                f"ours {ours_rate:.0f} frame sets/s, baseline {base_rate:.0f} frame sets/s"
            )
    return "\n".join(lines)


# ================================================================== accuracy
def accuracy(take_dir: Path, settings: Any, out: Path) -> Any:
    from openmocap_studio.pipeline.evaluation import evaluate_take

    return evaluate_take(take_dir, out, settings=settings).report


def plain_accuracy(take_dir: Path, trc: Path) -> Any:
    from openmocap_studio.pipeline.evaluation import compare

    cal = read_calibration(take_dir / "calibration.json")
    return compare(read_trc(trc), read_trc(take_dir / "ground_truth.trc"), cal)


# ====================================================================== main
def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats, 2 and 4 cameras")
    parser.add_argument(
        "--baseline-process",
        nargs=4,
        metavar=("TAKE", "CAL", "LABELS", "OUT"),
        help="run only the plain baseline over TAKE and write OUT (.trc)",
    )
    args = parser.parse_args(argv)
    if args.baseline_process:
        take, cal, labels, out = (Path(p) for p in args.baseline_process)
        baseline_process(take, cal, labels, out)
        return 0

    cv2.setNumThreads(1)
    repeats = 1 if args.quick else 5  # in-memory runs (cheap)
    e2e_repeats = 1 if args.quick else 3  # subprocesses
    counts = (2, 4) if args.quick else (2, 4, 8)
    print(
        f"bench_pipeline.py {'--quick ' if args.quick else ''}at "
        f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; {load_average()}"
    )
    print()
    detection = _load_detection_bench()
    print(detection.format_table(detection.bench_detection(100 if args.quick else 300)))
    print(f"  ({load_average()})")
    print()
    with tempfile.TemporaryDirectory() as tmp:
        tmp_path = Path(tmp)
        walk = {n: render(tmp_path, n) for n in counts}
        walking4 = render(tmp_path, 4, "walking")
        pgm4 = render(tmp_path, 4, image_format="pgm")
        pgm4_one = render(tmp_path, 4, frames=1, image_format="pgm")

        loaded = {n: load(d) for n, d in walk.items()}
        warm_up(loaded[4])
        measured = {n: measure(data, repeats) for n, data in loaded.items()}
        walking = load(walking4)
        walking_rows = measure(walking, repeats)

        def label(data: Loaded, name: str) -> str:
            cams, frames = len(data.take.ids), len(data.frames)
            return f"{name} {cams}c {data.markers}/{data.scene_markers}m {frames}f"

        print(
            stage_table(
                [
                    (label(walking, "walking"), *walking_rows),
                    (label(loaded[4], "OpenSim walk"), *measured[4]),
                ]
            )
        )
        print()
        print(rate_table([(n, *measured[n], loaded[n].decode_us) for n in counts]))
        print()
        del loaded, walking
        e2e = end_to_end(pgm4, tmp_path, e2e_repeats, pgm4_one)
        print(format_end_to_end(e2e))
        print()
        long4 = ping_pong_take(pgm4, tmp_path / "walk4-pgm-long")
        long_e2e = end_to_end(long4, tmp_path, e2e_repeats, tag="e2e_long")
        # The same start-up as the short take's (measured above).
        long_e2e = replace(
            long_e2e, ours_startup_s=e2e.ours_startup_s, baseline_startup_s=e2e.baseline_startup_s
        )
        print(format_end_to_end(long_e2e, "long "))
        print()
        print(
            "Accuracy, OpenSim walk (41 markers, 151 frames, 640x480, noise σ 2), true calibration"
        )
        nearest = nearest_settings()
        for n, take_dir in walk.items():
            ours = accuracy(take_dir, None, tmp_path / f"ours{n}.trc")
            base = accuracy(take_dir, nearest, tmp_path / f"base{n}.trc")
            print(f"  {n} cameras, ours:                  {ours.summary()}")
            print(f"  {n} cameras, nearest in our pipeline: {base.summary()}")
        print(
            f"  4 cameras, plain baseline (e2e TRC): "
            f"{plain_accuracy(pgm4, tmp_path / 'e2e_baseline.trc').summary()}"
        )
    print()
    print(f"done; {load_average()}")
    return 0


def _load_detection_bench() -> Any:
    spec = importlib.util.spec_from_file_location("bench_detection", HERE / "bench_detection.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


if __name__ == "__main__":
    sys.exit(main())

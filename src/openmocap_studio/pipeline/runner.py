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
from contextlib import AbstractContextManager, nullcontext
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from openmocap_studio.errors import InputError
from openmocap_studio.io.take import TakeInfo, read_frame
from openmocap_studio.model.calibration import Calibration
from openmocap_studio.model.labels import InitialLabels
from openmocap_studio.model.pois import POIs
from openmocap_studio.model.reconstruction import Reconstruction
from openmocap_studio.model.tracked import TrackedPoints
from openmocap_studio.pipeline.detection import DETECTORS, AbstractPOIDetector
from openmocap_studio.pipeline.feedback import (
    MarkerPredictor,
    Points2D,
    Prediction,
    project_markers,
    repairs_by_camera,
)
from openmocap_studio.pipeline.label_propagation import propagate_single_view_labels
from openmocap_studio.pipeline.merged_blobs import (
    MERGE_AREA_RATIO,
    coincident_markers,
    merged_views,
    split_merged_blobs,
)
from openmocap_studio.pipeline.reconstruction import RECONSTRUCTORS, AbstractReconstructor
from openmocap_studio.pipeline.reconstruction.triangulation import CameraArrays
from openmocap_studio.pipeline.timings import StageTimings
from openmocap_studio.pipeline.tracking import TRACKERS, AbstractTracker
from openmocap_studio.pipeline.tracking.base import HintArray

Progress = Callable[[int, int], None]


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
    feedback: bool = True

    def make_detector(self) -> AbstractPOIDetector:
        _load_implementations()
        return _create(DETECTORS, self.detector, self.detector_params)

    def make_tracker(self) -> AbstractTracker:
        _load_implementations()
        return _create(TRACKERS, self.tracker, self.tracker_params)

    def make_reconstructor(self) -> AbstractReconstructor:
        _load_implementations()
        return _create(RECONSTRUCTORS, self.reconstructor, self.reconstructor_params)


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


class CaptureStage:
    """Reconstruction of frame sets and the 3D → 2D feedback (the capture thread).

    Per frame set (with ``feedback``; see docs/architecture.md):

    1. gather every camera's measured labels; flag views whose blob holds two
       markers (pipeline/merged_blobs.py) and keep them out when the marker has
       two clean views; a marker with fewer gets the split position of the blob
       that holds its prediction in each view instead;
    2. reconstruct (the swappable reconstructor: robust, drops disagreeing views);
    3. two labels on one 3D point: the one that is not where its prediction says
       loses its 3D point and its 2D labels are moved back (or dropped);
    4. markers with no 3D prediction (new, or lost) named in one trusted view only
       (its label never coasted off the marker) are spread to the other views
       through epipolar geometry (pipeline/label_propagation.py);
    5. repairs for the views whose point was rejected, hints for the next frame.
    """

    def __init__(
        self,
        calibration: Calibration,
        names: Sequence[str],
        reconstructor: AbstractReconstructor,
        *,
        feedback: bool = True,
    ) -> None:
        self.calibration = calibration
        self.reconstructor = reconstructor
        self.feedback = feedback
        self.timings = StageTimings()
        self._arrays = CameraArrays(calibration.cameras)
        self.set_names(names)

    def set_names(self, names: Sequence[str]) -> None:
        """The marker names of the session (new names start with no history)."""
        old = getattr(self, "names", ())
        self.names: tuple[str, ...] = tuple(dict.fromkeys(names))
        self._slot = {n: i for i, n in enumerate(self.names)}
        self._slot_cache: dict[tuple[str, ...], np.ndarray] = {}
        if self.names == old and hasattr(self, "_predictor"):
            return
        n_cams, n_markers = len(self.calibration), len(self.names)
        keep = [old.index(n) if n in old else -1 for n in self.names]
        predictor = MarkerPredictor(n_markers)
        ever = np.zeros(n_markers, bool)
        unconfirmed = np.zeros((n_cams, n_markers), np.int64)
        if old:
            src = np.array(keep)
            have = src >= 0
            predictor.adopt(self._predictor, src)
            ever[have] = self._ever_valid[src[have]]
            unconfirmed[:, have] = self._unconfirmed[:, src[have]]
        self._predictor = predictor
        # sqrt(blob area) * depth / focal: the markers' common size (px at unit
        # depth and focal), learned from clean views; NaN until seen.
        self._marker_size = getattr(self, "_marker_size", np.nan)
        self._ever_valid = ever
        # Per view: frames since the 3D result last used the label (0 when it was just
        # taken up; "never" once it coasted). A view is trusted for TRUST_FRAMES: an
        # untrusted single view spreads no name, a lost marker needs 3 of them.
        self._unconfirmed = unconfirmed
        self._held = np.zeros((n_cams, n_markers), bool)
        self._prediction: tuple[int | None, np.ndarray, np.ndarray] | None = None
        self._frame_index: int | None = None
        self._leaning = np.zeros(n_markers, np.int64)

    def _slots_of(self, labels: tuple[str, ...]) -> np.ndarray:
        """``(L,)`` int64: the marker slot of each label, -1 for a name not in the
        session (a tracker's label tuple is mostly the same frame after frame)."""
        cached = self._slot_cache.get(labels)
        if cached is None:
            if len(self._slot_cache) > 64:
                self._slot_cache.clear()
            cached = np.array([self._slot.get(n, -1) for n in labels], np.int64)
            self._slot_cache[labels] = cached
        return cached

    def hints(self, index: int | None = None) -> dict[str, HintArray]:
        """Where each marker should be at frame ``index`` (default: the next frame),
        per camera (empty without feedback)."""
        if not self.feedback:
            return {}
        return hints_from(self.prediction(), self._arrays, self.names, index)

    def prediction(self) -> Prediction:
        """The 3D prediction's state, immutable: camera threads may turn it into hints
        for the frame they hold (:func:`hints_from`) while this stage goes on."""
        return self._predictor.snapshot()

    def _predicted_px(self, index: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Frame ``index``'s predicted ``(M, 3)`` points and their ``(C, M, 2)`` px
        (default: the frame after the last one), computed once per frame set."""
        if self._prediction is None or self._prediction[0] != index:
            xyz = self._predictor.predict(index)
            self._prediction = (index, xyz, project_markers(self._arrays, xyz))
        return self._prediction[1], self._prediction[2]

    def reconstruct(
        self, results: Mapping[str, CameraResult | None], index: int, time_s: float
    ) -> tuple[Reconstruction, dict[str, Repairs]]:
        """Triangulate the measured labels of every camera → (Reconstruction, repairs).

        ``repairs`` maps a camera id to ``{name: (x, y) or None}``: move the label
        to (or take it up at) that point, or drop it (None). Apply them with
        :func:`apply_repairs` on that camera's tracker before its next frame."""
        cams = self.calibration.cameras
        n_cams, n_markers = len(cams), len(self.names)
        points = np.full((n_cams, n_markers, 2), np.nan)
        area = np.full((n_cams, n_markers), np.nan)
        held = np.zeros((n_cams, n_markers), bool)
        poi_xy: list[np.ndarray] = []
        poi_area: list[np.ndarray] = []
        free: list[np.ndarray] = []
        free_area: list[np.ndarray] = []
        for c, cam in enumerate(cams):
            result = results.get(cam.id)
            if result is None:
                poi_xy.append(np.zeros((0, 2)))
                poi_area.append(np.zeros(0))
                free.append(np.zeros((0, 2)))
                free_area.append(np.zeros(0))
                continue
            tracked = result.tracked
            slots = self._slots_of(tracked.names)  # (L,) marker of each label, -1 none
            mine = slots >= 0
            held[c, slots[mine]] = True
            on_poi = mine & (tracked.poi_index >= 0)
            points[c, slots[on_poi]] = tracked.xy[on_poi]
            area[c, slots[on_poi]] = tracked.pois.area[tracked.poi_index[on_poi]]
            poi_xy.append(tracked.pois.xy)
            poi_area.append(tracked.pois.area)
            free.append(tracked.pois.xy[tracked.unlabelled])
            free_area.append(tracked.pois.area[tracked.unlabelled])
        measured = np.all(np.isfinite(points), axis=2)
        # A label taken up afresh (a click, a hint, a spread) starts trusted; one that
        # coasted is untrusted until the 3D result uses it again.
        self._unconfirmed = np.where(held & ~self._held, 0, self._unconfirmed + 1)
        self._unconfirmed[held & ~measured] = NEVER
        self._held = held
        repairs: dict[str, Repairs] = {}
        with self.timings.measure("reconstruct"):
            observed = points
            if self.feedback:
                prediction, predicted = self._predicted_px(index)
                self._frame_index = index
                area_ref = self._expected_area(prediction)
                observed = self._select_views(points, area, area_ref, predicted, poi_xy, poi_area)
            rec = self.reconstructor.reconstruct(
                observed, self.calibration, self.names, index=index, time_s=time_s
            )
            if self.feedback:
                rec = self._require_views_when_lost(rec, predicted)
                rec = self._resolve_duplicates(rec, predicted, repairs)
                # The markers' size first: it tells a spread through a merged blob.
                self._learn_areas(area, points, observed, rec)
                rec = self._propagate(rec, observed, free, free_area, area, repairs)
        self._predictor.observe(rec.xyz, index)
        self._prediction = None
        self._ever_valid |= rec.valid
        self._unconfirmed[rec.used.T & rec.valid[None, :]] = 0
        if not self.feedback:
            self._learn_areas(area, points, observed, rec)
        if self.feedback:
            for cam_id, fixes in repairs_by_camera(self.calibration, rec, self._arrays).items():
                for name, xy in fixes.items():
                    repairs.setdefault(cam_id, {}).setdefault(name, xy)
        return rec, repairs

    # ---------------------------------------------------------------- the steps
    def _select_views(
        self,
        points: np.ndarray,
        area: np.ndarray,
        area_ref: np.ndarray,
        predicted: np.ndarray,
        poi_xy: list[np.ndarray],
        poi_area: list[np.ndarray],
    ) -> np.ndarray:
        """Step 1: clean views (not merged, near the prediction) where a marker has two;
        otherwise its blobs, split."""
        merged = merged_views(points, area, area_ref, predicted)
        # A label far from where the 3D prediction puts its marker has left the marker
        # (two views can agree on a wrong point along their epipolar line).
        # (Wider for a marker whose velocity is unknown: its prediction is where it was.)
        gate = np.where(self._predictor.velocity_known, JUMP_GATE_PX, UNSURE_HINT_RADIUS_PX)
        with np.errstate(invalid="ignore"):
            jumped = np.linalg.norm(points - predicted, axis=2) > gate[None, :]
        clean = np.all(np.isfinite(points), axis=2) & ~merged & ~jumped
        # A marker with no prediction (lost) comes back only from views whose label
        # never left it, or from three untrusted views that agree: two labels that
        # coasted off the marker can settle on one wrong marker together.
        lost = ~np.any(np.all(np.isfinite(predicted), axis=2), axis=0)
        untrusted = clean & ~self._trusted() & lost[None, :]
        clean &= ~(untrusted & (untrusted.sum(axis=0) < 3)[None, :])
        # A marker lost after it was seen needs three views to come back: two wrong
        # labels can always meet somewhere along their epipolar lines.
        relost = lost & self._ever_valid & (clean.sum(axis=0) < 3)
        clean &= ~relost[None, :]
        observed = np.where(clean[:, :, None], points, np.nan)
        weak = clean.sum(axis=0) < 2
        if np.any(weak):
            wanted = ~clean & weak[None, :]
            split = split_merged_blobs(poi_xy, poi_area, predicted, area_ref, wanted)
            fill = wanted & np.all(np.isfinite(split), axis=2)
            # A split position leans on the prediction: with two views an error along
            # their epipolar line feeds the next prediction and drifts. So a marker
            # seen by fewer than three views (clean or split) may lean on split views
            # for a few frames only.
            few = (clean | fill).sum(axis=0) < 3
            leaning = np.any(fill, axis=0) & few
            self._leaning = np.where(leaning, self._leaning + 1, 0)
            fill &= ~(leaning & (self._leaning > MAX_LEANING_FRAMES))[None, :]
            observed[fill] = split[fill]
        else:
            self._leaning[:] = 0
        return observed

    def _require_views_when_lost(
        self, rec: Reconstruction, predicted: np.ndarray
    ) -> Reconstruction:
        """A marker lost after it was seen comes back only where three views agree
        (the reconstructor may have kept two of the views offered): two wrong labels
        can always meet somewhere along their epipolar lines."""
        lost = ~np.any(np.all(np.isfinite(predicted), axis=2), axis=0)
        weak = rec.valid & lost & self._ever_valid & (rec.used.sum(axis=1) < 3)
        if not np.any(weak):
            return rec
        keep = ~weak
        return replace(
            rec,
            xyz=np.where(keep[:, None], rec.xyz, np.nan),
            residual_px=np.where(keep, rec.residual_px, np.nan),
            used=rec.used & keep[:, None],
        )

    def _resolve_duplicates(
        self, rec: Reconstruction, predicted: np.ndarray, repairs: dict[str, Repairs]
    ) -> Reconstruction:
        """Step 3: two labels on one 3D point — keep the one its prediction supports."""
        projected = self._arrays.project(rec.xyz)
        pairs = coincident_markers(projected, rec.valid, self._tolerance_px())
        if not pairs:
            return rec
        xyz = rec.xyz.copy()
        ids = self.calibration.ids
        for a, b in pairs:
            if not (np.isfinite(xyz[a, 0]) and np.isfinite(xyz[b, 0])):
                continue  # already resolved through another pair
            loser = self._duplicate_loser(a, b, projected, predicted, rec)
            xyz[loser] = np.nan
            for c in np.flatnonzero(rec.used[loser]):
                target = predicted[c, loser]
                repairs.setdefault(ids[c], {})[rec.names[loser]] = (
                    (float(target[0]), float(target[1])) if np.all(np.isfinite(target)) else None
                )
        valid = np.all(np.isfinite(xyz), axis=1)
        return replace(
            rec,
            xyz=xyz,
            residual_px=np.where(valid, rec.residual_px, np.nan),
            used=rec.used & valid[:, None],
        )

    @staticmethod
    def _duplicate_loser(
        a: int, b: int, projected: np.ndarray, predicted: np.ndarray, rec: Reconstruction
    ) -> int:
        """Of two markers on one point, the one whose prediction is farther (px, mean
        over cameras), or without a prediction, or seen by fewer views."""

        def miss(m: int) -> float:
            d = np.linalg.norm(projected[:, m] - predicted[:, m], axis=1)
            d = d[np.isfinite(d)]
            return float(d.mean()) if len(d) else np.inf

        da, db = miss(a), miss(b)
        if da != db:
            return a if da > db else b
        return a if rec.used[a].sum() < rec.used[b].sum() else b

    def _propagate(
        self,
        rec: Reconstruction,
        points: np.ndarray,
        free: list[np.ndarray],
        free_area: list[np.ndarray],
        area: np.ndarray,
        repairs: dict[str, Repairs],
    ) -> Reconstruction:
        """Step 4: place markers named in one (trusted) view only, never through a
        blob that holds two markers (it would place the point off by a few px)."""
        single = ~rec.valid & (np.all(np.isfinite(points), axis=2).sum(axis=0) == 1)
        predicted = self._predicted_px(self._frame_index)[1]
        single &= ~np.any(np.all(np.isfinite(predicted), axis=2), axis=0)
        untrusted = np.all(np.isfinite(points), axis=2) & ~self._trusted()
        single &= ~np.any(untrusted, axis=0)
        candidates = np.flatnonzero(single)
        if not len(candidates) or not any(len(f) for f in free):
            return rec
        placed = propagate_single_view_labels(
            self.calibration, self._arrays, points, free, candidates, self._tolerance_px()
        )
        if not placed:
            return rec
        xyz, residual, used = rec.xyz.copy(), rec.residual_px.copy(), rec.used.copy()
        ids = self.calibration.ids
        tol = self._tolerance_px()
        for p in placed:
            expected = self._expected_area(p.xyz[None])[:, 0]  # (C,) px, NaN if unknown
            blob = [area[c, p.marker] if k < 0 else free_area[c][k] for c, k in p.poi_index.items()]
            with np.errstate(invalid="ignore"):
                if np.any(np.array(blob) > MERGE_AREA_RATIO * expected[list(p.poi_index)]):
                    continue
            projected = self._arrays.project(p.xyz[None])[:, 0]  # (C, 2)
            others = self._arrays.project(xyz)  # the points placed so far
            d = np.linalg.norm(others - projected[:, None, :], axis=2)  # (C, M)
            seen = np.isfinite(d)
            same = np.where(seen, d < tol, True).all(axis=0) & (seen.sum(axis=0) >= 2)
            if np.any(same):
                continue  # that point already has a name: this view's label is wrong
            xyz[p.marker] = p.xyz
            views = np.array(list(p.views.values()))
            residual[p.marker] = float(
                np.sqrt(np.mean(np.sum((projected[list(p.views)] - views) ** 2, axis=1)))
            )
            for c, xy in p.views.items():
                used[p.marker, c] = True
                repairs.setdefault(ids[c], {})[rec.names[p.marker]] = xy
        return replace(rec, xyz=xyz, residual_px=residual, used=used)

    def _depths(self, xyz: np.ndarray) -> np.ndarray:
        """``(C, M)`` depth of each point in each camera (NaN for NaN points)."""
        R, t = self._arrays.poses[:, :, :3], self._arrays.poses[:, :, 3]
        return np.einsum("cj,mj->cm", R[:, 2, :], xyz) + t[:, 2:3]

    def _expected_area(self, xyz: np.ndarray) -> np.ndarray:
        """``(C, M)`` px: the blob area of a lone marker at ``xyz`` in each camera,
        from the markers' common size (all markers of a set are the same size)."""
        if not np.isfinite(self._marker_size):
            return np.full((len(self.calibration), len(xyz)), np.nan)
        with np.errstate(invalid="ignore", divide="ignore"):
            side = self._marker_size * self._arrays.focal_px[:, None] / self._depths(xyz)
        return np.where(side > 0, side * side, np.nan)

    def _learn_areas(
        self, area: np.ndarray, points: np.ndarray, observed: np.ndarray, rec: Reconstruction
    ) -> None:
        """Learn the markers' common size from this frame's clean views (used as
        measured, not rejected): a blob much larger than that holds two markers."""
        clean = np.isfinite(area) & np.all(observed == points, axis=2)
        clean &= rec.used.T & rec.valid[None, :]
        if not np.any(clean):
            return
        with np.errstate(invalid="ignore"):
            sizes = np.sqrt(area) * self._depths(rec.xyz) / self._arrays.focal_px[:, None]
        size = float(np.median(sizes[clean]))  # a median: merged blobs do not move it
        if not np.isfinite(self._marker_size):
            self._marker_size = size
        else:
            self._marker_size += AREA_LEARNING_RATE * (size - self._marker_size)

    def _trusted(self) -> np.ndarray:
        """``(C, M)`` bool: the view's label can be believed without other views: the 3D
        result used it within TRUST_FRAMES, or (a marker never placed yet) it was taken
        up (the click) within TRUST_NEW_FRAMES and has not coasted since."""
        recent = self._unconfirmed <= TRUST_FRAMES
        return recent | (~self._ever_valid[None, :] & (self._unconfirmed <= TRUST_NEW_FRAMES))

    def _tolerance_px(self) -> float:
        return float(getattr(self.reconstructor.params, "tolerance_px", DEFAULT_TOLERANCE_PX))


def hints_from(
    prediction: Prediction,
    cameras: CameraArrays,
    names: Sequence[str],
    index: int | None = None,
    camera: int | None = None,
) -> dict[str, HintArray]:
    """Hints ``{camera_id: HintArray}`` at frame ``index`` from a :class:`Prediction`
    (all cameras, or camera number ``camera`` only): every marker with a prediction
    that falls inside the image, in marker order.

    A marker whose velocity is not known yet (seen in one frame) gets an unsure hint
    (radius ``UNSURE_HINT_RADIUS_PX``): it is where the marker was, and a fast marker
    is out of a sure hint's narrow gate."""
    xyz = prediction.at(index)
    names = tuple(names)
    ids = [c.id for c in cameras.cameras]
    radius = np.where(prediction.moving, np.nan, UNSURE_HINT_RADIUS_PX)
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


AREA_LEARNING_RATE = 0.2
# Frames in a row a marker seen by < 3 views may be placed with split views.
MAX_LEANING_FRAMES = 3
# A 2D label is trusted this many frames after the 3D result last used it.
TRUST_FRAMES = 3
TRUST_NEW_FRAMES = 10
NEVER = np.iinfo(np.int64).max // 4
# Gate px around the prediction of a marker whose velocity is not known yet.
UNSURE_HINT_RADIUS_PX = 12.0
# A 2D label this far (px) from its marker's predicted position has jumped off it.
JUMP_GATE_PX = 6.0
DEFAULT_TOLERANCE_PX = 2.0
Repairs = dict[str, "tuple[float, float] | None"]


def apply_repairs(tracker: AbstractTracker, fixes: Repairs) -> None:
    """Apply one camera's repairs from :meth:`CaptureStage.reconstruct`:
    ``correct`` a label to its point, or drop it (None)."""
    for name, xy in fixes.items():
        if xy is None:
            tracker.remove_label(name)
        else:
            tracker.correct(name, xy[0], xy[1])


@dataclass(frozen=True)
class FrameSetResult:
    index: int
    time_s: float
    cameras: dict[str, CameraResult]
    reconstruction: Reconstruction


Clicks = Sequence[tuple[str, float, float]]
Guard = Callable[[str], AbstractContextManager[Any]]


def _unguarded(camera_id: str) -> AbstractContextManager[Any]:
    return nullcontext()


class FrameSetEngine:
    """One frame set, camera POIs → 3D: the one orchestration that offline
    ``process``, replayed takes and live cameras all run.

    In order: the hints of the frame set's own index (the 3D prediction
    reprojected) → each camera's tracker → the clicks due at this frame → the
    capture stage (reconstruction and its rules) → the repairs applied to the
    trackers, before the next frame set is tracked.

    Detection is not here: it needs only the image and runs where the frame is
    (the camera's thread, or the offline loop). The camera stages are passed per
    call (the studio swaps trackers live); ``guard(camera_id)`` is held around every
    use of that camera's tracker (the studio's lock against a click arriving from
    the GUI meanwhile; nothing offline).
    """

    def __init__(self, capture: CaptureStage) -> None:
        self.capture = capture
        self._clicks: dict[str, tuple[int, list[tuple[str, float, float]]]] = {}
        self.unmatched_clicks: dict[str, list[str]] = {}

    def schedule_clicks(self, frame: int, clicks: Mapping[str, Clicks]) -> None:
        """Apply ``{camera_id: [(name, x, y)]}`` to each camera at its first frame
        ``>= frame`` (its frame then; a camera that dropped it, at its next one)."""
        for cam_id, cam_clicks in clicks.items():
            self._clicks[cam_id] = (int(frame), [(n, float(x), float(y)) for n, x, y in cam_clicks])

    def clear_clicks(self) -> None:
        self._clicks.clear()

    def clicks_due(self, index: int) -> bool:
        """Some camera has clicks for a frame at or before ``index`` (that frame set
        must be tracked: the clicks are where the markers are at their frame)."""
        return any(frame <= index for frame, _ in self._clicks.values())

    def process(
        self,
        detected: Mapping[str, POIs | None],
        index: int,
        time_s: float,
        stages: Mapping[str, CameraStage],
        guard: Guard = _unguarded,
    ) -> tuple[dict[str, CameraResult], Reconstruction, dict[str, Repairs]]:
        """Track and reconstruct frame set ``index``: ``detected`` maps camera id →
        that camera's POIs, or None / absent when it has no frame. Returns every
        camera's labelled result, the reconstruction and the repairs (applied)."""
        hints = self.capture.hints(index)
        results: dict[str, CameraResult] = {}
        for cam_id, pois in detected.items():
            stage = stages.get(cam_id)
            if pois is None or stage is None:
                continue
            with guard(cam_id):
                result = stage.track(pois, index, hints.get(cam_id))
                due = self._clicks.get(cam_id)
                if due is not None and index >= due[0]:
                    del self._clicks[cam_id]
                    missed = stage.apply_clicks(due[1])
                    if missed:
                        self.unmatched_clicks[cam_id] = missed
                    result = stage.current(index)
            results[cam_id] = result
        rec, repairs = self.capture.reconstruct(results, index, time_s)
        for cam_id, fixes in repairs.items():
            stage = stages.get(cam_id)
            if stage is not None and fixes:
                with guard(cam_id):
                    apply_repairs(stage.tracker, fixes)
        return results, rec, repairs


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
                self.settings.make_detector(),
                self.settings.make_tracker(),
            )
            for cam in calibration.cameras
        }
        self.engine = FrameSetEngine(
            CaptureStage(
                calibration,
                names,
                self.settings.make_reconstructor(),
                feedback=self.settings.feedback,
            )
        )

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
    return rec


# ---------------------------------------------------------------------- takes
@dataclass
class RunSummary:
    """What a run over a take did."""

    frames: int
    names: tuple[str, ...]
    marker_frames: int
    reconstructed: int
    dropped_frames: dict[str, int]
    timings: StageTimings
    wall_s: float
    unmatched_clicks: dict[str, list[str]]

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
) -> Iterator[tuple[int, float, dict[str, np.ndarray | None]]]:
    """Decode a take's frames ahead in a thread pool (PNG decoding releases the GIL):
    yields ``(index, time_s, {camera_id: image or None})`` for every index."""
    times = {cid: take.timestamps(cid) for cid in camera_ids}

    def load(index: int) -> tuple[dict[str, np.ndarray | None], float]:
        start = time.perf_counter()
        images = {cid: read_frame(take, cid, index) for cid in camera_ids}
        return images, time.perf_counter() - start

    with ThreadPoolExecutor(max_workers=max(1, workers), thread_name_prefix="decode") as pool:
        pending = [pool.submit(load, i) for i in range(min(lookahead, take.frame_count))]
        for index in range(take.frame_count):
            images, seconds = pending[index].result()
            pending[index] = None  # type: ignore[call-overload]  # free the images
            nxt = index + lookahead
            if nxt < take.frame_count:
                pending.append(pool.submit(load, nxt))
            timings.add("decode", seconds, len(camera_ids))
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
) -> RunSummary:
    """Process every frame of ``take``; each writer gets every frame's Reconstruction
    (writers must be opened by the caller with the pipeline's names: see
    :func:`session_names`)."""
    validate_inputs(take, calibration, labels)
    pipeline = MocapPipeline(calibration.subset(take.ids), labels.names, settings)
    pipeline.schedule_labels(labels)
    io_timings = StageTimings()
    dropped = dict.fromkeys(take.ids, 0)
    marker_frames = reconstructed = 0
    start = time.perf_counter()
    for index, time_s, images in iter_frame_sets(take, take.ids, io_timings):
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
    )


def session_names(labels: InitialLabels) -> tuple[str, ...]:
    """The marker names a take processed with these labels will have, in order."""
    return tuple(labels.names)

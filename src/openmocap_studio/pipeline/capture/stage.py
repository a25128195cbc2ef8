"""The capture stage: every camera's labelled 2D points of one frame set → 3D, and
what the 3D result tells the trackers back (hints, repairs). See
docs/architecture.md for the rules and why; each is a function of rules.py."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace
from types import ModuleType
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from openmocap_studio.model.calibration import Calibration
from openmocap_studio.model.reconstruction import Reconstruction
from openmocap_studio.pipeline.capture import rules
from openmocap_studio.pipeline.capture.hints import hints_from
from openmocap_studio.pipeline.capture.params import CaptureParams
from openmocap_studio.pipeline.feedback import (
    MarkerPredictor,
    project_markers,
    repairs_by_camera,
)
from openmocap_studio.pipeline.label_propagation import (
    confirm_two_view_labels,
    propagate_single_view_labels,
)
from openmocap_studio.pipeline.merged_blobs import (
    coincident_markers,
    merged_views,
    split_merged_blobs,
)
from openmocap_studio.pipeline.reconstruction import AbstractReconstructor
from openmocap_studio.pipeline.reconstruction.triangulation import CameraArrays, pixel_distances
from openmocap_studio.pipeline.reconstruction.view_evidence import Blobs
from openmocap_studio.pipeline.stage import Stage
from openmocap_studio.pipeline.timings import StageTimings
from openmocap_studio.pipeline.tracking.base import HintArray
from openmocap_studio.registry import Registry

if TYPE_CHECKING:
    from openmocap_studio.pipeline.runner import CameraResult

#: Camera id → ``{name: (x, y) or None}``: move a label to that point, or drop it.
Repairs = dict[str, "tuple[float, float] | None"]
#: The tolerance used when the reconstructor has none of its own, px.
DEFAULT_TOLERANCE_PX = 2.0

CAPTURE_STAGES: Registry[CaptureStage] = Registry("capture stage")


def _kernels() -> ModuleType:
    """The compiled capture kernels (numba imported on first use, not at import)."""
    from openmocap_studio.pipeline.capture import _kernels as kernels

    return kernels


@CAPTURE_STAGES.register("3d-feedback")
class CaptureStage(Stage):
    """Reconstruction of frame sets and the 3D → 2D feedback (the capture thread).

    Per frame set (with ``feedback``; see docs/architecture.md):

    1. gather every camera's measured labels; flag views whose blob holds two
       markers (pipeline/merged_blobs.py) and keep them out when the marker has
       two clean views; a marker with fewer gets the split position of the blob
       that holds its prediction in each view instead;
    2. reconstruct (the swappable reconstructor: robust, drops disagreeing views);
       a coasting marker's point of two views, one a split blob, is dropped where
       another camera shows only background at it (rules.drop_unborne_pairs: a
       ghost);
    3. two labels on one 3D point: the one that is not where its prediction says
       loses its 3D point and its 2D labels are moved back (or dropped);
    4. markers with no 3D prediction (new, or lost) named in one trusted view only
       (its label never coasted off the marker) are spread to the other views
       through epipolar geometry (pipeline/label_propagation.py): where a third
       view agrees, or a second lone one that every other camera bears out; a lost
       marker two trackers hold again gets the third view it needs there too;
    5. repairs for the views whose point was rejected, hints for the next frame.

    The rules are functions of rules.py; their constants are :class:`CaptureParams`.
    """

    Params: ClassVar[type] = CaptureParams
    params: CaptureParams

    def __init__(
        self,
        calibration: Calibration,
        names: Sequence[str],
        reconstructor: AbstractReconstructor,
        *,
        feedback: bool = True,
        params: CaptureParams | None = None,
        **overrides: Any,
    ) -> None:
        super().__init__(params, **overrides)
        self.calibration = calibration
        self.reconstructor = reconstructor
        self.feedback = feedback
        self.timings = StageTimings()
        self._arrays = CameraArrays(calibration.cameras)
        self.set_names(names)

    def on_params_changed(self) -> None:
        self._predictor.max_gap = int(self.params.max_gap_frames)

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
        predictor = MarkerPredictor(n_markers, max_gap=int(self.params.max_gap_frames))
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
        # taken up; "never" once it coasted). A view is trusted for trust_frames: an
        # untrusted single view spreads no name, a lost marker needs 3 of them.
        self._unconfirmed = unconfirmed
        self._held = np.zeros((n_cams, n_markers), bool)
        # Per view: the label has stayed on a lone blob since it was taken up
        # (rules.update_isolated): a click that cannot have swapped stays trusted.
        self._isolated = np.zeros((n_cams, n_markers), bool)
        self._prediction: tuple[int | None, np.ndarray, np.ndarray] | None = None
        self._frame_index: int | None = None
        self._leaning = np.zeros(n_markers, np.int64)

    def slots_of(self, labels: tuple[str, ...]) -> np.ndarray:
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
        # The same projection the reconstruction of this frame set uses (cached).
        _, projected = self._predicted_px(index)
        return hints_from(
            projected,
            self._predictor.velocity_known,
            self._arrays,
            self.names,
            unsure_radius_px=self.params.unsure_hint_radius_px,
        )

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
            pois = tracked.pois
            # Each label into its marker's slot, and the POIs no label holds
            # (tracked.unlabelled), in one compiled pass.
            unlabelled = _kernels().gather_labels(
                self.slots_of(tracked.names),  # (L,) marker of each label, -1 none
                np.ascontiguousarray(tracked.poi_index),
                np.ascontiguousarray(tracked.xy),
                np.ascontiguousarray(pois.area),
                points[c],
                area[c],
                held[c],
            )
            poi_xy.append(pois.xy)
            poi_area.append(pois.area)
            free.append(pois.xy[unlabelled])
            free_area.append(pois.area[unlabelled])
        measured = rules.finite_px(points)
        self._unconfirmed = rules.update_unconfirmed(self._unconfirmed, held, self._held, measured)
        self._isolated = rules.update_isolated(
            self._isolated,
            held,
            self._held,
            measured,
            points,
            area,
            poi_xy,
            poi_area,
            self.params.merge_area_ratio,
            ~self._ever_valid,  # trusted_views uses it for markers never placed only
        )
        self._held = held
        repairs: dict[str, Repairs] = {}
        with self.timings.measure("reconstruct"):
            observed = points
            if self.feedback:
                prediction, predicted = self._predicted_px(index)
                self._frame_index = index
                area_ref = self._expected_area(prediction)
                # Both fixed until this frame set's result is in: computed once.
                lost = rules.lost_markers(predicted)
                trusted = self._trusted()
                observed, leaned = self._select_views(
                    points, area, area_ref, predicted, poi_xy, poi_area, lost, trusted
                )
            rec = self.reconstructor.reconstruct(
                observed, self.calibration, self.names, index=index, time_s=time_s
            )
            if self.feedback:
                blobs = [Blobs(xy, a) for xy, a in zip(poi_xy, poi_area, strict=True)]
                coasting = self._predictor.frames_ahead(index) > 1
                rec = rules.drop_unborne_pairs(
                    rec, leaned & coasting[None, :], self._arrays, blobs, self._tolerance_px()
                )  # fmt: skip
                rec = rules.require_views_when_lost(rec, lost, self._ever_valid)
                rec = self._resolve_duplicates(rec, predicted, repairs)
                # The markers' size first: it tells a spread through a merged blob.
                self._learn_areas(area, points, observed, rec)
                rec = self._propagate(
                    rec, observed, points, free, free_area, area, blobs, repairs, lost, trusted
                )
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

    def amend(self, before: Reconstruction, after: Reconstruction) -> None:
        """A labeller changed this frame set's result (``before`` → ``after``, the same
        names): the prediction, and so the next hints and gates, follow ``after``."""
        a, b = before.xyz, after.xyz
        same = (np.isnan(a) == np.isnan(b)).all(axis=1) & (
            np.nan_to_num(a) == np.nan_to_num(b)
        ).all(axis=1)
        changed = ~same
        if not np.any(changed):
            return
        self._predictor.amend(b, after.index, changed)
        self._prediction = None
        self._ever_valid |= after.valid

    # ---------------------------------------------------------------- the steps
    def _select_views(
        self,
        points: np.ndarray,
        area: np.ndarray,
        area_ref: np.ndarray,
        predicted: np.ndarray,
        poi_xy: list[np.ndarray],
        poi_area: list[np.ndarray],
        lost: np.ndarray,
        trusted: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Step 1: clean views (not merged, near the prediction) where a marker has two;
        otherwise its blobs, split. ``lost``: :func:`rules.lost_markers` of
        ``predicted``; ``trusted``: :meth:`_trusted`. Returns the views offered to
        the reconstructor ``(C, M, 2)`` px and which of them are a split blob
        ``(C, M)`` bool."""
        p = self.params
        merged = merged_views(points, area, area_ref, predicted, p.merge_area_ratio)
        jumped = rules.jumped_views(
            points,
            predicted,
            self._predictor.velocity_known,
            p.jump_gate_px,
            p.unsure_hint_radius_px,
            self._predictor.frames_ahead(self._frame_index)
            if self._frame_index is not None
            else None,
        )
        clean = rules.clean_views(points, merged, jumped, trusted, lost, self._ever_valid)
        observed = np.where(clean[:, :, None], points, np.nan)
        weak = clean.sum(axis=0) < 2
        fill = np.zeros_like(clean)
        if np.any(weak):
            wanted = ~clean & weak[None, :]
            split = split_merged_blobs(
                poi_xy, poi_area, predicted, area_ref, wanted, p.merge_area_ratio
            )
            fill = wanted & rules.finite_px(split)
            fill, self._leaning = rules.limit_leaning(
                clean, fill, self._leaning, p.max_leaning_frames
            )
            observed[fill] = split[fill]
        else:
            self._leaning[:] = 0
        return observed, fill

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
            loser = rules.duplicate_loser(a, b, projected, predicted, rec.used)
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

    def _propagate(
        self,
        rec: Reconstruction,
        points: np.ndarray,
        held: np.ndarray,
        free: list[np.ndarray],
        free_area: list[np.ndarray],
        area: np.ndarray,
        blobs: list[Blobs],
        repairs: dict[str, Repairs],
        lost: np.ndarray,
        trusted: np.ndarray,
    ) -> Reconstruction:
        """Step 4: place markers named in one (trusted) view only, never through a
        blob that holds two markers (it would place the point off by a few px).
        Also give a lost marker two trackers hold (``held``: every label's point,
        trusted or not, ``(C, M, 2)`` px) the third view it needs.
        ``points``: the views offered to the reconstructor (``(C, M, 2)`` px);
        ``blobs``: every camera's POIs (what bears out a point of two views);
        ``lost``: the markers with no prediction; ``trusted``: :meth:`_trusted`."""
        seen = rules.finite_px(points)  # (C, M)
        views = seen.sum(axis=0)  # (M,) offered views
        held_views = rules.finite_px(held).sum(axis=0)  # (M,) labels on a POI
        missing = ~rec.valid & lost
        candidates = np.flatnonzero(missing & (views == 1) & ~(seen & ~trusted).any(axis=0))
        # A marker never placed, named in one view only (a click where the other
        # cameras saw it merged), stops being trusted there once another POI comes
        # near it; its one tracker still holds it. It is still spread from that view:
        # the spread needs a point no other name holds, seen alone in other views
        # and borne out by the rest, so a label that slid onto a neighbour's blob
        # finds no such point. Without this, it waited for a second click forever.
        orphans = np.flatnonzero(missing & ~self._ever_valid & (views == 0) & (held_views == 1))
        if len(orphans):
            points = points.copy()
            points[:, orphans] = held[:, orphans]
            candidates = np.union1d(candidates, orphans)
        # Found again by two trackers, refused for want of a third view (their
        # labels are not trusted: it is the third view that bears them out).
        pairs = np.flatnonzero(missing & (held_views == 2) & self._ever_valid)
        if not (len(candidates) or len(pairs)) or not any(len(f) for f in free):
            return rec
        ratio = self.params.merge_area_ratio

        def lone(c: int, k: np.ndarray, xyz: np.ndarray) -> np.ndarray:
            expected = self._expected_area(xyz)[c]  # NaN while the size is unknown
            with np.errstate(invalid="ignore"):
                return ~(free_area[c][k] > ratio * expected)

        placed = propagate_single_view_labels(
            self.calibration,
            self._arrays,
            points,
            free,
            candidates,
            self._tolerance_px(),
            lone=lone,
            blobs=blobs,
        )
        placed += confirm_two_view_labels(
            self._arrays, held, free, pairs, self._tolerance_px(), lone=lone
        )
        if not placed:
            return rec
        xyz, residual, used = rec.xyz.copy(), rec.residual_px.copy(), rec.used.copy()
        ids = self.calibration.ids
        tol = self._tolerance_px()
        for p in placed:
            expected = self._expected_area(p.xyz[None])[:, 0]  # (C,) px, NaN if unknown
            blob = [area[c, p.marker] if k < 0 else free_area[c][k] for c, k in p.poi_index.items()]
            ratio = self.params.merge_area_ratio
            with np.errstate(invalid="ignore"):
                if np.any(np.array(blob) > ratio * expected[list(p.poi_index)]):
                    continue
            projected = self._arrays.project(p.xyz[None])[:, 0]  # (C, 2)
            others = self._arrays.project(xyz)  # the points placed so far
            d = pixel_distances(others, projected[:, None, :])  # (C, M)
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

    def _expected_area(self, xyz: np.ndarray) -> np.ndarray:
        """``(C, M)`` px: the blob area of a lone marker at ``xyz`` in each camera,
        from the markers' common size (all markers of a set are the same size)."""
        if not np.isfinite(self._marker_size):
            return np.full((len(self.calibration), len(xyz)), np.nan)
        depth = rules.depths(self._arrays.poses, xyz)
        return rules.expected_area(self._marker_size, self._arrays.focal_px, depth)

    def _learn_areas(
        self, area: np.ndarray, points: np.ndarray, observed: np.ndarray, rec: Reconstruction
    ) -> None:
        """Learn the markers' common size from this frame's clean views (used as
        measured, not rejected): a blob much larger than that holds two markers."""
        clean = (observed[..., 0] == points[..., 0]) & (observed[..., 1] == points[..., 1])
        clean &= np.isfinite(area)
        clean &= rec.used.T & rec.valid[None, :]
        if not np.any(clean):
            return
        depth = rules.depths(self._arrays.poses, rec.xyz)
        size = rules.measured_marker_size(area, depth, self._arrays.focal_px, clean)
        if not np.isfinite(self._marker_size):
            self._marker_size = size
        else:
            self._marker_size += self.params.area_learning_rate * (size - self._marker_size)

    def _trusted(self) -> np.ndarray:
        """``(C, M)`` bool: :func:`rules.trusted_views` of the current counts."""
        p = self.params
        return rules.trusted_views(
            self._unconfirmed, self._ever_valid, p.trust_frames, p.trust_new_frames, self._isolated
        )

    def _tolerance_px(self) -> float:
        return float(getattr(self.reconstructor.params, "tolerance_px", DEFAULT_TOLERANCE_PX))

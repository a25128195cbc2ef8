"""The frame-set engine: one frame set, camera POIs → labelled 3D.

The one orchestration offline ``process``, replayed takes and live cameras all
run (docs/architecture.md): hints for the frame set's own index → each
camera's tracker → the clicks due at this frame → the capture stage → the
repairs, applied before the next frame set is tracked.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from contextlib import AbstractContextManager, nullcontext
from typing import TYPE_CHECKING, Any

import numpy as np

from openmocap_studio.model.pois import POIs
from openmocap_studio.model.reconstruction import Reconstruction
from openmocap_studio.pipeline.capture.stage import CaptureStage, Repairs
from openmocap_studio.pipeline.tracking import AbstractTracker

if TYPE_CHECKING:
    from openmocap_studio.model.marker_set import MarkerSet
    from openmocap_studio.pipeline.labelling.labeller import AbstractLabeller, LabellingResult
    from openmocap_studio.pipeline.runner import CameraResult, CameraStage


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

    def __init__(self, capture: CaptureStage, labeller: AbstractLabeller | None = None) -> None:
        self.capture = capture
        self._clicks: dict[str, tuple[int, list[tuple[str, float, float]]]] = {}
        self.unmatched_clicks: dict[str, list[str]] = {}
        self.labeller: AbstractLabeller | None = None
        #: What the labeller did to the last frame set (None without a labeller).
        self.last_labelling: LabellingResult | None = None
        self.set_labeller(labeller)

    def set_labeller(self, labeller: AbstractLabeller | None) -> None:
        """Name markers with no clicks with ``labeller`` (None: clicks only). Its
        names (a marker set's) join the session's."""
        self.labeller = labeller
        self.last_labelling = None
        if labeller is not None:
            names = list(dict.fromkeys([*self.capture.names, *labeller.names]))
            self.capture.set_names(names)
            labeller.set_names(self.capture.names)

    def set_names(self, names: Sequence[str]) -> None:
        """The session's names (the labeller's stay among them)."""
        if self.labeller is not None:
            names = list(dict.fromkeys([*names, *self.labeller.names]))
        self.capture.set_names(names)
        if self.labeller is not None:
            self.labeller.set_names(self.capture.names)

    def set_marker_set(self, marker_set: MarkerSet | None) -> bool:
        """The labeller fits ``marker_set`` from the next frame set on (None: what the
        clicks teach); its names join the session's. False without a labeller
        (clicks only: nothing fits a marker set)."""
        if self.labeller is None:
            return False
        self.labeller.set_marker_set(marker_set)
        self.set_names(self.capture.names)
        return True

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
        if self.labeller is not None:
            rec = self._label(rec, results, repairs)
        for cam_id, fixes in repairs.items():
            stage = stages.get(cam_id)
            if stage is not None and fixes:
                with guard(cam_id):
                    apply_repairs(stage.tracker, fixes)
        return results, rec, repairs

    def _label(
        self,
        rec: Reconstruction,
        results: Mapping[str, CameraResult],
        repairs: dict[str, Repairs],
    ) -> Reconstruction:
        """The labeller's pass: every camera's POIs and which of them a named marker
        used → names for the others; its repairs win over the capture stage's."""
        assert self.labeller is not None
        # rec.names are the capture stage's names: its slot of each label is the row.
        assert rec.names == self.capture.names
        valid = rec.valid
        pois_px: list[np.ndarray] = []
        pois_area: list[np.ndarray] = []
        held: list[np.ndarray] = []
        for c, cam_id in enumerate(rec.camera_ids):
            result = results.get(cam_id)
            if result is None:
                pois_px.append(np.zeros((0, 2)))
                pois_area.append(np.zeros(0))
                held.append(np.zeros(0, bool))
                continue
            tracked = result.tracked
            m = self.capture.slots_of(tracked.names)  # (L,) marker of each label
            k = tracked.poi_index
            ok = (k >= 0) & (m >= 0)
            ok[ok] = valid[m[ok]] & rec.used[m[ok], c]
            mask = np.zeros(len(tracked.pois), bool)
            mask[k[ok]] = True
            pois_px.append(tracked.pois.xy)
            pois_area.append(tracked.pois.area)
            held.append(mask)
        result = self.labeller.label(rec, pois_px, held, pois_area)
        self.last_labelling = result
        if result.named or result.dropped:
            self.capture.amend(rec, result.reconstruction)
        for cam_id, fixes in result.repairs.items():
            repairs.setdefault(cam_id, {}).update(fixes)
        return result.reconstruction


def apply_repairs(tracker: AbstractTracker, fixes: Repairs) -> None:
    """Apply one camera's repairs from :meth:`CaptureStage.reconstruct`:
    ``correct`` a label to its point, or drop it (None)."""
    for name, xy in fixes.items():
        if xy is None:
            tracker.remove_label(name)
        else:
            tracker.correct(name, xy[0], xy[1])

"""Stage configuration: algorithms and parameters per stage, pushed to the running threads.

One part of :class:`~openmocap_studio.runtime.core.MocapCore` (a mixin: the
façade combines them; they share its state, documented in ``MocapCore.__init__``).
"""

from __future__ import annotations

import contextlib
import dataclasses
from typing import Any

from openmocap_studio.cameras.base import AbstractCamera
from openmocap_studio.errors import InputError
from openmocap_studio.pipeline.runner import (
    CameraStage,
    CaptureStage,
    PipelineSettings,
)
from openmocap_studio.runtime.core.session import (
    CALL_TIMEOUT_S,
)
from openmocap_studio.runtime.settings import (
    STAGES,
    StageChoice,
    StudioSettings,
    params_dict,
    stage_registry,
)
from openmocap_studio.runtime.video_controller import VideoController


class StagesMixin:
    """The algorithm and parameters of every stage, and the studio settings."""

    def _pipeline_settings(self) -> PipelineSettings:
        s = self._settings
        return PipelineSettings(
            camera_detector_params=self._recorded_detector_params(),
            detector=s.detector.name,
            tracker=s.tracker.name,
            reconstructor=s.reconstructor.name,
            detector_params=params_dict(self._params["detector"]),
            tracker_params=params_dict(self._params["tracker"]),
            reconstructor_params=params_dict(self._params["reconstructor"]),
            capture=s.capture.name,
            capture_params=params_dict(self._params["capture"]),
            feedback=s.feedback,
        )

    def _recorded_detector_params(self) -> dict[str, dict[str, Any]]:
        """Per camera, what a replayed take's cameras ran with when it was recorded,
        for the detector parameters that are "auto" here (the rule of
        pipeline/detection/take_settings.py)."""
        from openmocap_studio.pipeline.detection.take_settings import recorded_camera_params

        src = self._source
        recorded = getattr(src, "recorded_detector", None)
        if recorded is None or recorded.name != self._settings.detector.name:
            return {}
        sizes = {c.camera_id: c.resolution for c in src.cameras}
        return recorded_camera_params(recorded, params_dict(self._params["detector"]), sizes)

    def _make_detector(self, camera: AbstractCamera, ps: PipelineSettings) -> Any:
        """The detector of one camera; a recorded source's camera chooses its
        automatic settings from frames spread over the take (as ``process`` does),
        a live one from its first frames."""
        from openmocap_studio.pipeline.detection.take_settings import detector_for_camera

        return detector_for_camera(camera, ps)

    def _camera_stage(self, camera: AbstractCamera, ps: PipelineSettings) -> CameraStage:
        w, h = camera.resolution
        return CameraStage(
            camera.camera_id, w, h, self._make_detector(camera, ps), ps.make_tracker()
        )

    def retune_detectors(self) -> None:
        """Choose every camera's automatic detector settings again (the user asked:
        the scene changed): a take from its frames, a live camera from its next ones."""
        if self._capture is None:
            return
        for vc in self._vcs.values():
            frames = vc.camera.tuning_frames()

            def again(v: Any, frames: list = frames) -> None:
                v.stage.detector.retune()
                if frames:
                    v.stage.detector.tune(frames)

            vc.submit(again).result(CALL_TIMEOUT_S)
        self.paramsChanged.emit("detector")

    def detector_summaries(self) -> dict[str, str]:
        """Camera id → one line on its detector's automatic settings (none when
        nothing is automatic or the cameras are not running)."""
        out = {}
        for cid, vc in self._vcs.items():
            line = vc.stage.detector.tuning_summary
            if line:
                out[cid] = line
        return out

    def recorded_detector(self) -> Any:
        """What each camera's detector runs with now, as a take records it
        (io.detector_settings_file.RecordedDetector)."""
        from openmocap_studio.io.detector_settings_file import RecordedDetector

        cameras: dict[str, dict[str, float]] = {}
        for cid, vc in self._vcs.items():
            det = vc.stage.detector
            in_effect = getattr(det, "settings_in_effect", None)
            if in_effect is not None:
                t, lo, hi = in_effect(vc.stage.width, vc.stage.height)
                cameras[cid] = {"threshold": t, "min_area": lo, "max_area": hi}
        return RecordedDetector(
            self._settings.detector.name, params_dict(self._params["detector"]), cameras
        )

    def _capture_stage(self, ps: PipelineSettings) -> CaptureStage:
        assert self._source is not None and self._source.calibration is not None
        return ps.make_capture(self._source.calibration, self._session_names())

    def available(self, stage: str) -> list[str]:
        return list(stage_registry(stage).names)

    def current_stage(self, stage: str) -> str:
        return self._settings.stage(stage).name

    @staticmethod
    def _make_params(stage: str, choice: StageChoice) -> Any:
        cls = stage_registry(stage).get(choice.name)
        try:
            return dataclasses.replace(cls.Params(), **dict(choice.params))
        except TypeError as exc:
            raise InputError(f"bad parameters for {stage} {choice.name!r}: {exc}") from None

    def set_stage(self, stage: str, name: str) -> None:
        """Switch the algorithm of a stage; the next frame uses it (tracker labels
        carry over)."""
        params = self._make_params(stage, StageChoice(name))
        self._settings = dataclasses.replace(self._settings, **{stage: StageChoice(name)})
        self._params[stage] = params
        self._push_stage(stage, replace=True)
        self.stageChanged.emit(stage, name)
        self.paramsChanged.emit(stage)

    def stage_params(self, stage: str) -> Any:
        self._settings.stage(stage)  # validates the stage name
        return self._params[stage]

    def update_params(self, stage: str, **changes: Any) -> None:
        """Change some parameters of a stage (validated here; InputError)."""
        try:
            params = dataclasses.replace(self.stage_params(stage), **changes)
        except TypeError as exc:
            raise InputError(f"bad parameter for the {stage}: {exc}") from None
        self._params[stage] = params
        choice = StageChoice(self._settings.stage(stage).name, params_dict(params))
        self._settings = dataclasses.replace(self._settings, **{stage: choice})
        self._push_stage(stage, replace=False, changes=changes)
        hub = getattr(self._source, "hub", None)
        if stage == "detector" and hub is not None:
            # Camera nodes detect where the cameras are: the change goes to them.
            for cam in hub.cameras.values():
                cam.set_detector_params(params_dict(params))
        self.paramsChanged.emit(stage)

    def _push_stage(self, stage: str, *, replace: bool, changes: dict | None = None) -> None:
        """Send a stage switch / parameter change to the running threads."""
        if self._capture is None:
            return
        ps = self._pipeline_settings()
        if stage == "capture":
            # One implementation so far: a switch is a parameter change.
            params = self._params["capture"]
            self._call(lambda c: c.stage.update_params(**params_dict(params)))
            return
        if stage == "reconstructor":
            if replace:
                new = ps.make_reconstructor()
                self._call(lambda c: setattr(c.stage, "reconstructor", new))
            else:
                self._call(lambda c: c.stage.reconstructor.update_params(**changes))
            return
        futures = []
        for vc in self._vcs.values():
            if stage == "detector":
                if replace:
                    det = self._make_detector(vc.camera, ps)
                    fn = lambda v, d=det: setattr(v.stage, "detector", d)  # noqa: E731
                else:
                    fn = lambda v: v.stage.detector.update_params(**changes)  # noqa: E731
            elif replace:
                tracker = ps.make_tracker()
                fn = lambda v, t=tracker: _switch_tracker(v, t)  # noqa: E731
            else:
                fn = lambda v: v.stage.tracker.update_params(**changes)  # noqa: E731
            futures.append(vc.submit(fn))
        for f in futures:
            with contextlib.suppress(RuntimeError):  # a lost camera
                f.result(CALL_TIMEOUT_S)

    def settings(self) -> StudioSettings:
        s = self._settings
        full = {st: StageChoice(s.stage(st).name, params_dict(self._params[st])) for st in STAGES}
        return dataclasses.replace(s, **full)

    def apply_settings(self, s: StudioSettings) -> None:
        """Use these algorithms and parameters (live) and keep the rest."""
        params = {st: self._make_params(st, s.stage(st)) for st in STAGES}
        old = self._settings
        self._settings = dataclasses.replace(s)
        self._params = params
        for st in STAGES:
            if self._capture is not None:
                self._push_stage(st, replace=True)
            if old.stage(st).name != s.stage(st).name:
                self.stageChanged.emit(st, s.stage(st).name)
            self.paramsChanged.emit(st)


def _switch_tracker(vc: VideoController, tracker: Any) -> None:
    """Replace a camera's tracker keeping its measured labels (camera thread)."""
    old = vc.stage.tracker.current()
    tracker.reset(vc.stage.width, vc.stage.height)
    tracker.update(old.pois)  # gives it the last frame's POIs to click on
    for name, poi in zip(old.names, old.poi_index, strict=True):
        if poi >= 0:
            x, y = old.pois.xy[poi]
            tracker.set_label(name, float(x), float(y))
    vc.stage.tracker = tracker

"""A small synchronous stand-in for ``runtime.core.MocapCore`` (same API and signals).

It runs the real pure pipeline (``CameraStage`` / ``CaptureStage``) on the GUI
thread, one frame set per :meth:`FakeCore.step` (or per tick of its own QTimer
while playing), so widget tests are deterministic and need no worker threads.
Only the GUI's unit tests use it; the integration tests drive the real core.
"""

from __future__ import annotations

import dataclasses
import time
from collections import deque
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from PySide6.QtCore import QObject, QTimer, Signal

from openmocap_studio.cameras.replay import ReplayCamera
from openmocap_studio.cameras.rig import SyntheticRig
from openmocap_studio.cameras.scenes import scene_from_name_or_file
from openmocap_studio.errors import InputError
from openmocap_studio.io.calibration_file import read_calibration
from openmocap_studio.io.labels_file import read_labels, write_labels
from openmocap_studio.io.take import read_take
from openmocap_studio.io.writers import writer_for_path
from openmocap_studio.model.calibration import Calibration
from openmocap_studio.model.labels import InitialLabels, LabelClick
from openmocap_studio.model.reconstruction import Reconstruction
from openmocap_studio.model.tracked import TrackedPoints
from openmocap_studio.pipeline.capture import CAPTURE_STAGES
from openmocap_studio.pipeline.detection import DETECTORS
from openmocap_studio.pipeline.reconstruction import RECONSTRUCTORS
from openmocap_studio.pipeline.runner import (
    CameraStage,
    CaptureStage,
    MocapPipeline,
    PipelineSettings,
)
from openmocap_studio.pipeline.tracking import TRACKERS
from openmocap_studio.runtime.core import CoreState, SourceKind
from openmocap_studio.runtime.semantics import read_skeleton
from openmocap_studio.runtime.settings import StudioSettings
from openmocap_studio.runtime.snapshots import CameraSnapshot, FrameSetSnapshot

_REGISTRIES = {
    "detector": DETECTORS,
    "tracker": TRACKERS,
    "reconstructor": RECONSTRUCTORS,
    "capture": CAPTURE_STAGES,
}


class FakeCore(QObject):
    """Synchronous MocapCore with the runtime contract's API (see module doc)."""

    stateChanged = Signal(str)
    sourceChanged = Signal()
    namesChanged = Signal()
    labelsChanged = Signal(str)
    stageChanged = Signal(str, str)
    paramsChanged = Signal(str)
    recordingFinished = Signal(str, int)
    takeRecordingFinished = Signal(str, int)
    error = Signal(str)
    playbackChanged = Signal()
    is_recording_take = False  # raw take recording: not simulated here
    take_recorder = None

    def take_stats(self) -> None:
        return None

    def __init__(self) -> None:
        super().__init__()
        self._settings = PipelineSettings()
        self._stage_names = {
            "detector": self._settings.detector,
            "tracker": self._settings.tracker,
            "reconstructor": self._settings.reconstructor,
            "capture": self._settings.capture,
        }
        self._state = CoreState.IDLE
        self._kind: SourceKind | None = None
        self._calibration: Calibration | None = None
        self._cameras: dict = {}
        self._stages: dict[str, CameraStage] = {}
        self._capture: CaptureStage | None = None
        self._names: list[str] = []
        self._bones: list[tuple[str, str]] = []
        self._latest: dict[str, CameraSnapshot] = {}
        self._latest_set: FrameSetSnapshot | None = None
        self._history: deque[FrameSetSnapshot] = deque(maxlen=2000)
        self._position = 0
        self._frame_count: int | None = None
        self._fps = 100.0
        self._loop = False
        self._timer = QTimer(self)
        self._timer.timeout.connect(self._tick)
        self._writers: list = []
        self._rec_path: str | None = None
        self._rec_frames = 0
        self._rec_times: list[float] = []
        self._pending_labels: InitialLabels | None = None
        self.rig: SyntheticRig | None = None
        self.scene = None

    # ---------------------------------------------------------------- sources
    def use_synthetic_rig(
        self,
        n_cameras: int = 4,
        scene: str = "walking",
        fps: float = 100.0,
        *,
        seed: int = 0,
        noise_sigma: float = 2.0,
        realtime: bool = True,
    ) -> None:
        self.stop()
        self.scene = scene_from_name_or_file(scene, rate_hz=fps)
        self.rig = SyntheticRig.around(self.scene, n_cameras)
        cams = self.rig.cameras(noise_sigma=noise_sigma, seed=seed, loop=True, fps=fps)
        self._names = list(getattr(self.scene, "names", []))
        self._set_source(SourceKind.SYNTHETIC, self.rig.calibration, cams, None, fps)
        self.namesChanged.emit()

    def open_take(self, path: str | Path) -> None:
        take = read_take(path)
        folder = take.path
        calibration = read_calibration(Path(folder) / "calibration.json")
        self.stop()
        cams = [ReplayCamera(take, cid) for cid in take.ids]
        labels_path = Path(folder) / "labels.json"
        labels = read_labels(labels_path) if labels_path.is_file() else None
        if labels is not None:
            self._names = list(dict.fromkeys([*self._names, *labels.names]))
        self._set_source(
            SourceKind.TAKE, calibration.subset(take.ids), cams, take.frame_count, take.fps
        )
        if labels is not None:
            self._pending_labels = labels

    def _set_source(self, kind, calibration, cams, frame_count, fps) -> None:
        self._kind, self._calibration, self._frame_count, self._fps = (
            kind,
            calibration,
            frame_count,
            float(fps),
        )
        self._cameras = {
            c.camera_id if hasattr(c, "camera_id") else cid: c
            for c, cid in zip(cams, calibration.ids, strict=True)
        }
        self._build_stages()
        self._position = 0
        self._latest.clear()
        self._latest_set = None
        self._history.clear()
        self.sourceChanged.emit()
        self.playbackChanged.emit()

    def _build_stages(self) -> None:
        # The real pure pipeline, run frame set by frame set on this thread.
        self._pipeline = MocapPipeline(self._calibration, self._names, self._settings)
        self._stages = self._pipeline.cameras
        self._capture = self._pipeline.capture

    def set_calibration(self, calibration: Calibration) -> None:
        self._calibration = calibration
        self._build_stages()
        self.sourceChanged.emit()

    @property
    def camera_ids(self) -> list[str]:
        return list(self._calibration.ids) if self._calibration else []

    @property
    def calibration(self) -> Calibration | None:
        return self._calibration

    @property
    def source_kind(self) -> SourceKind | None:
        return self._kind

    def camera_resolution(self, camera_id: str) -> tuple[int, int]:
        cam = self._calibration.camera(camera_id)
        return cam.width, cam.height

    # -------------------------------------------------------------------- run
    def start(self) -> None:
        for cam in self._cameras.values():
            cam.open()
        self._set_state(CoreState.LIVE)

    def stop(self) -> None:
        self._timer.stop()
        self.stop_recording()
        for cam in self._cameras.values():
            cam.close()
        self._set_state(CoreState.IDLE)

    @property
    def state(self) -> CoreState:
        return self._state

    def _set_state(self, state: CoreState) -> None:
        if state != self._state:
            self._state = state
            self.stateChanged.emit(state.value)

    # --------------------------------------------------------------- playback
    def play(self) -> None:
        self._timer.start(max(1, int(1000 / self._fps)))
        self.playbackChanged.emit()

    def pause(self) -> None:
        self._timer.stop()
        self.playbackChanged.emit()

    def _tick(self) -> None:
        self.step(1)

    def step(self, frames: int = 1) -> None:
        for _ in range(frames):
            if self._frame_count is not None and self._position >= self._frame_count:
                if not self._loop:
                    self._timer.stop()
                    break
                self._position = 0
            self._process(self._position)
            self._position += 1
        self.playbackChanged.emit()

    def seek(self, index: int) -> None:
        if self._frame_count is not None and not 0 <= index < self._frame_count:
            raise InputError(f"frame {index} is outside 0–{self._frame_count - 1}", "seek")
        self._position = int(index)
        self._process(self._position)
        self._position += 1
        self.playbackChanged.emit()

    def set_loop(self, loop: bool) -> None:
        self._loop = bool(loop)

    @property
    def position(self) -> int:
        return max(0, self._position - 1)

    @property
    def frame_count(self) -> int | None:
        return self._frame_count

    @property
    def is_playing(self) -> bool:
        return self._timer.isActive()

    def _read(self, cid: str, index: int) -> np.ndarray | None:
        cam = self._cameras[cid]
        if isinstance(cam, ReplayCamera):
            frame = cam.read_index(index)
            return None if frame is None else frame.image
        return cam.render(index)

    def _process(self, index: int) -> None:
        start = time.perf_counter()
        t = index / self._fps
        images = {cid: self._read(cid, index) for cid in self._stages}
        for image in images.values():
            if image is not None:
                image.setflags(write=False)
        labels = self._pending_labels
        if labels is not None and index >= labels.frame:
            self._pending_labels = None
            self._pipeline.schedule_labels(dataclasses.replace(labels, frame=index))
        result = self._pipeline.process(images, index, t)
        ms = (time.perf_counter() - start) * 1e3
        for cid in result.cameras:
            cur = self._stages[cid].current(index)
            self._latest[cid] = CameraSnapshot(
                cid, index, t, images[cid], cur.pois, cur.tracked, self._fps, 0, ms, "ok"
            )
        rec = result.reconstruction
        for writer in self._writers:
            writer.write_frame(rec)
        if self._writers:
            self._rec_frames += 1
            self._rec_times.append(t)
        stage_ms = {
            "detect": ms * 0.5,
            "track": ms * 0.2,
            "reconstruct": ms * 0.25,
            "write": ms * 0.05,
        }
        snap = FrameSetSnapshot(index, t, rec, ms, stage_ms)
        self._latest_set = snap
        self._history.append(snap)

    # -------------------------------------------------------------- semantics
    @property
    def names(self) -> list[str]:
        return list(self._names)

    def _set_names(self, names: Sequence[str]) -> None:
        self._names = list(dict.fromkeys(names))
        if self._capture is not None:
            self._capture.set_names(self._names)
        self.namesChanged.emit()

    def load_names(self, path: str | Path) -> None:
        names = [ln.strip() for ln in Path(path).read_text().splitlines() if ln.strip()]
        if not names:
            raise InputError("has no names", path)
        self._set_names(names)

    def load_skeleton(self, path: str | Path) -> None:
        skeleton = read_skeleton(path)  # the core's reader, not a copy
        self._bones = list(skeleton.bones)
        self._set_names(list(skeleton.names))

    @property
    def bones(self) -> list[tuple[str, str]]:
        return list(self._bones)

    def set_label(self, camera_id: str, name: str, x: float, y: float) -> bool:
        stage = self._stages[camera_id]
        if name not in self._names:
            self._set_names([*self._names, name])
        ok = not stage.apply_clicks([(name, x, y)])
        if ok and camera_id in self._latest:
            snap = self._latest[camera_id]
            cur = stage.current(snap.index)
            self._latest[camera_id] = dataclasses.replace(snap, tracked=cur.tracked)
        self.labelsChanged.emit(camera_id)
        return ok

    def clear_labels(self, camera_id: str | None = None) -> None:
        for cid in [camera_id] if camera_id else list(self._stages):
            stage = self._stages[cid]
            stage.tracker.reset(stage.width, stage.height)
            if cid in self._latest:
                snap = self._latest[cid]
                self._latest[cid] = dataclasses.replace(snap, tracked=TrackedPoints(pois=snap.pois))
            self.labelsChanged.emit(cid)

    def _apply_labels(self, labels: InitialLabels) -> None:
        self._set_names([*self._names, *labels.names])
        for cid, clicks in labels.cameras.items():
            if cid in self._stages:
                self._stages[cid].apply_clicks([(c.name, c.x, c.y) for c in clicks])

    def load_labels(self, path: str | Path) -> None:
        self._apply_labels(read_labels(path))

    def save_labels(self, path: str | Path) -> None:
        cams = {}
        for cid, stage in self._stages.items():
            pts = stage.tracker.current().measured_points()
            cams[cid] = tuple(LabelClick(n, x, y) for n, (x, y) in pts.items())
        write_labels(InitialLabels(self.position, cams), path)

    # ------------------------------------------------------------ marker sets
    @property
    def marker_set(self):
        return getattr(self, "_marker_set", None)

    def load_marker_set(self, path) -> None:
        from openmocap_studio.io.markerset_file import read_marker_set

        self._marker_set = read_marker_set(path) if path is not None else None
        if self._marker_set is not None:
            self._set_names([*self._names, *self._marker_set.names])

    def save_marker_set(self, path) -> None:
        from openmocap_studio.io.markerset_file import write_marker_set

        if self.marker_set is None:
            raise InputError("the GUI tests' stand-in learns no marker sets", "marker set")
        write_marker_set(self.marker_set, path)

    def create_rigid_body(self, name: str, markers) -> None:
        raise InputError("the GUI tests' stand-in makes no rigid bodies", "rigid body")

    def set_label_3d(self, name: str, xyz) -> bool:
        return False

    # ------------------------------------------------------------- algorithms
    def available(self, stage: str) -> list[str]:
        return list(_REGISTRIES[stage].names)

    def current_stage(self, stage: str) -> str:
        return self._stage_names[stage]

    def set_stage(self, stage: str, name: str) -> None:
        self._stage_names[stage] = name
        self._settings = PipelineSettings(**{k: v for k, v in self._stage_names.items()})
        if stage == "reconstructor":
            self._capture.reconstructor = self._settings.make_reconstructor()
        elif stage == "capture":
            pass  # one implementation: nothing to switch
        else:
            for st in self._stages.values():
                if stage == "detector":
                    st.detector = self._settings.make_detector()
                else:
                    st.tracker = self._settings.make_tracker()
                    st.tracker.reset(st.width, st.height)
        self.stageChanged.emit(stage, name)

    def _stage_objects(self, stage: str) -> list:
        if stage == "reconstructor":
            return [self._capture.reconstructor]
        if stage == "capture":
            return [self._capture]
        return [getattr(st, stage) for st in self._stages.values()]

    def stage_params(self, stage: str) -> object:
        return self._stage_objects(stage)[0].params

    def update_params(self, stage: str, **changes) -> None:
        for obj in self._stage_objects(stage):
            obj.update_params(**changes)
        self.paramsChanged.emit(stage)

    # -------------------------------------------------------------- recording
    def start_recording(self, path: str | Path, formats: Sequence[str] = ("trc",)) -> None:
        path = Path(path)
        writers = []
        for fmt in formats:
            target = path.with_suffix("." + fmt)
            w = writer_for_path(target)
            w.open(target, self._names, self._fps, self._calibration.units)
            writers.append(w)
        self._writers = writers
        self._rec_path = str(path.with_suffix("." + formats[0]))
        self._rec_frames = 0
        self._rec_times = []
        self._set_state(CoreState.RECORDING)

    def stop_recording(self) -> str | None:
        if not self._writers:
            return None
        for w in self._writers:
            w.close()
        self._writers = []
        self.recordingFinished.emit(self._rec_path, self._rec_frames)
        self._set_state(CoreState.LIVE)
        return self._rec_path

    @property
    def recording_path(self) -> str | None:
        return self._rec_path if self._writers else None

    @property
    def recorded_frames(self) -> int:
        return self._rec_frames

    @property
    def capture_time_s(self) -> float:
        return self._rec_times[-1] - self._rec_times[0] if len(self._rec_times) > 1 else 0.0

    # ---------------------------------------------------------------- results
    def latest_camera(self, camera_id: str) -> CameraSnapshot | None:
        return self._latest.get(camera_id)

    def latest_frame_set(self) -> FrameSetSnapshot | None:
        return self._latest_set

    def publish_labelling(
        self,
        *,
        reconstruction: Reconstruction | None = None,
        unlabelled: np.ndarray | None = None,
        confidence: np.ndarray | None = None,
        poses: tuple = (),
    ) -> FrameSetSnapshot:
        """Publish a new latest frame set (a new snapshot, as the engine does) with
        these labelling results on the last one's (or this) reconstruction."""
        last = self._latest_set
        rec = reconstruction if reconstruction is not None else last.reconstruction
        snap = dataclasses.replace(
            last,
            reconstruction=rec,
            unlabelled=np.zeros((0, 3)) if unlabelled is None else np.asarray(unlabelled, float),
            confidence=np.zeros(len(rec.names)) if confidence is None else np.asarray(confidence),
            poses=tuple(poses),
        )
        self._latest_set = snap
        self._history.append(snap)
        return snap

    def stage_history(self, seconds: float = 5.0) -> list[FrameSetSnapshot]:
        if not self._history:
            return []
        last = self._history[-1].time_s
        return [s for s in self._history if s.time_s >= last - seconds]

    @property
    def dropped_share(self) -> float:
        return 0.0  # a synchronous stand-in never drops a frame

    @property
    def cameras_ended(self) -> bool:
        return self._frame_count is not None and self._position >= self._frame_count - 1

    @property
    def fps(self) -> float | None:
        return self._fps if self._kind is not None else None

    # ------------------------------------------ not simulated by the stand-in
    def settings(self) -> StudioSettings:
        return StudioSettings()

    def camera_settings(self, camera_id: str) -> dict[str, str]:
        w, h = self.camera_resolution(camera_id)
        return {"Size": f"{w}x{h}", "fps": f"{self._fps:g}", "Exposure": "–", "Gain": "–",
                "Source": "stand-in", "Link": ""}  # fmt: skip

    def open_cameras(self, specs, calibration=None, *, sync: str = "index") -> None:
        raise InputError("the GUI tests' stand-in has no live cameras", "cameras")

    def set_camera_control(self, camera_id: str, name: str, value: float) -> float:
        raise InputError(f"{camera_id}: no {name} control")

    def start_stream(self, target: str = "127.0.0.1:9000") -> None:
        self._stream_target = target

    def stop_stream(self) -> None:
        self._stream_target = None

    @property
    def stream_target(self) -> str | None:
        return getattr(self, "_stream_target", None)

    def start_take_recording(self, path, **options) -> None:
        raise InputError("the GUI tests' stand-in records no raw takes", str(path))

    def stop_take_recording(self) -> None:
        return None

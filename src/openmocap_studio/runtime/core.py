"""MocapCore: the studio's engine, one per process, shared by every widget.

Widgets and the headless capture talk to the runtime only through this class
(docs: /tmp/runtime_contract.md, kept in docs/). It owns the source (a
synthetic rig, a take folder), the semantics (names, bones, labels), the
algorithm choices and the recording, and runs one
:class:`~openmocap_studio.runtime.video_controller.VideoController` thread per
camera plus one
:class:`~openmocap_studio.runtime.capture_controller.CaptureController` thread
(plain threads; see those modules). Results are read from lock-protected
latest-value slots (:meth:`latest_camera`, :meth:`latest_frame_set`); signals
announce changes and carry only small immutable values.

Methods are meant to be called from one thread (the GUI's, or the script's);
the workers only call back into the few lock-protected places here.
"""

from __future__ import annotations

import contextlib
import dataclasses
import enum
import gc
import sys
import threading
import time
from collections.abc import Sequence
from concurrent.futures import TimeoutError as FutureTimeout
from os import PathLike
from pathlib import Path
from typing import Any, ClassVar

from openmocap_studio.cameras.base import AbstractCamera
from openmocap_studio.errors import InputError
from openmocap_studio.io.labels_file import read_labels, write_labels
from openmocap_studio.model.calibration import Calibration
from openmocap_studio.model.labels import InitialLabels, LabelClick
from openmocap_studio.pipeline.runner import (
    CameraStage,
    CaptureStage,
    PipelineSettings,
    warm_up,
)
from openmocap_studio.runtime.capture_controller import (
    CaptureController,
    LockstepSource,
    Recording,
    recording_paths,
)
from openmocap_studio.runtime.events import Signal
from openmocap_studio.runtime.semantics import default_names, read_names, read_skeleton
from openmocap_studio.runtime.settings import (
    STAGES,
    StageChoice,
    StudioSettings,
    SyntheticSettings,
    params_dict,
    stage_registry,
)
from openmocap_studio.runtime.snapshots import CameraSnapshot, FrameSetSnapshot
from openmocap_studio.runtime.video_controller import VideoController

__all__ = [
    "CameraSnapshot",
    "CoreState",
    "FrameSetSnapshot",
    "MocapCore",
    "SourceKind",
]

#: How long a call into a worker thread may take before it is given up, s.
CALL_TIMEOUT_S = 3.0
#: Lockstep: how long a frame set waits for a camera that does not answer, s.
LOCKSTEP_BUDGET_S = 1.0
#: How long a seek waits for its frame to be shown (a camera that does not answer
#: is waited for LOCKSTEP_BUDGET_S), s.
SEEK_TIMEOUT_S = CALL_TIMEOUT_S + LOCKSTEP_BUDGET_S
#: Free-running: the latency budget is this many frame periods, at least MIN s.
#: It only delays frame sets when a camera goes silent (once: it is then not
#: waited for until it reports again); a healthy frame set leaves when complete.
#: Generous, because a first-time numba compile holds the GIL for ~100 ms.
BUDGET_PERIODS = 10.0
MIN_BUDGET_S = 0.25
#: Free-running: a camera waits before its next read while the capture thread has
#: more than this many reports per camera queued.
MAX_QUEUED_PER_CAMERA = 4
#: GIL switch interval while the studio runs, s (Python's default is 5 ms).
SWITCH_INTERVAL_S = 0.001
#: playbackChanged is emitted at most this often while playing, Hz.
PLAYBACK_SIGNAL_HZ = 10.0


class CoreState(enum.Enum):
    IDLE = "idle"
    LIVE = "live"
    RECORDING = "recording"


class SourceKind(enum.Enum):
    SYNTHETIC = "synthetic"
    TAKE = "take"
    CAMERAS = "cameras"
    HUB = "hub"


@dataclasses.dataclass
class _Source:
    kind: SourceKind
    cameras: list[AbstractCamera]
    calibration: Calibration | None
    fps: float
    frame_count: int | None
    lockstep: bool
    realtime: bool
    time_of: Any
    path: Path | None = None
    sync: str = "index"
    catch_up: bool = False
    #: A take's detector.json (io.detector_settings_file.RecordedDetector), or None.
    recorded_detector: Any = None
    #: Camera nodes' hub (runtime/hub.py NodeHub), or None.
    hub: Any = None


class MocapCore:
    """The engine (see the module docstring and the runtime contract)."""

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

    _instance: ClassVar[MocapCore | None] = None
    _instance_lock: ClassVar[threading.Lock] = threading.Lock()

    def __init__(self) -> None:
        self._state = CoreState.IDLE
        self._state_lock = threading.Lock()
        self._source: _Source | None = None
        self._names: list[str] = list(default_names())
        self._bones: list[tuple[str, str]] = []
        self._initial_labels: InitialLabels | None = None
        self._extra_names: list[str] = []  # named by clicks, beyond the initial labels
        self._name_order: list[str] = []
        self._settings = StudioSettings()
        self._params = {s: self._make_params(s, self._settings.stage(s)) for s in STAGES}
        self._vcs: dict[str, VideoController] = {}
        self._capture: CaptureController | None = None
        self._pending_recording: Recording | None = None
        self._last_recording: Recording | None = None
        self._take_recorder: Any = None  # the raw TakeRecorder (current or last)
        self._take_active = False
        self._take_closers: list[threading.Thread] = []
        self._take_lock = threading.Lock()
        self._start_position = 0
        self._playing_default = True
        self._loop = False
        self._last_playback_emit = 0.0

    # ------------------------------------------------------------ singleton
    @classmethod
    def instance(cls) -> MocapCore:
        """The process's core (created on the first call)."""
        with cls._instance_lock:
            if cls._instance is None:
                cls._instance = cls()
            return cls._instance

    @classmethod
    def reset_instance(cls) -> None:
        """Stop every thread and drop the singleton (tests)."""
        with cls._instance_lock:
            core, cls._instance = cls._instance, None
        if core is not None:
            core.stop()
            core.stop_stream()
            hub = getattr(core._source, "hub", None)
            if hub is not None:
                hub.close()

    # --------------------------------------------------------------- sources
    def use_synthetic_rig(
        self,
        n_cameras: int = 4,
        scene: str = "walking",
        fps: float = 100.0,
        *,
        seed: int = 0,
        noise_sigma: float = 2.0,
        realtime: bool = True,
        labelled: bool = True,
        width: int = 640,
        height: int = 480,
    ) -> None:
        """The demo hardware: ``n_cameras`` synthetic cameras round ``scene`` (a
        built-in name or a TRC file) at ``fps``. ``realtime`` cameras run free at
        their rate; otherwise the rig runs in lockstep as fast as it goes
        (deterministic). ``labelled``: start with every marker named (the true
        clicks at frame 0, applied on the first frame)."""
        from openmocap_studio.cameras.rig import SyntheticRig
        from openmocap_studio.cameras.scenes import scene_from_name_or_file
        from openmocap_studio.cameras.synth_take import initial_labels

        if isinstance(n_cameras, bool) or int(n_cameras) != n_cameras or n_cameras < 1:
            raise InputError(f"{n_cameras!r} cameras: need at least 1", "cameras")
        if not fps > 0:
            raise InputError(f"fps must be positive, got {fps!r}", "fps")
        the_scene = scene_from_name_or_file(scene, rate_hz=fps, seed=seed)
        rig = SyntheticRig.around(the_scene, int(n_cameras), width=width, height=height, seed=seed)
        cameras = rig.cameras(
            noise_sigma=noise_sigma, seed=seed, realtime=realtime, fps=fps, loop=True
        )
        labels = initial_labels(cameras, 0) if labelled else None
        rate = float(fps)
        self._set_source(
            _Source(
                SourceKind.SYNTHETIC,
                list(cameras),
                rig.calibration,
                rate,
                None,
                lockstep=not realtime,
                realtime=realtime,
                time_of=lambda i: i / rate,
                catch_up=realtime,
            ),
            labels,
            extra_names=the_scene.names,
        )
        self._name_order = list(the_scene.names)
        self._settings = dataclasses.replace(
            self._settings, synthetic=SyntheticSettings(int(n_cameras), str(scene), rate)
        )

    def open_take(self, path: str | PathLike[str], *, realtime: bool = True) -> None:
        """Replay a take folder (lockstep; paced at its rate when ``realtime``).
        ``calibration.json`` and ``labels.json`` beside take.json are loaded when
        present."""
        from openmocap_studio.cameras.replay import ReplayCamera
        from openmocap_studio.cameras.synth_take import CALIBRATION_FILE, LABELS_FILE
        from openmocap_studio.io.calibration_file import read_calibration
        from openmocap_studio.io.take import read_take
        from openmocap_studio.pipeline.runner import validate_inputs

        take = read_take(path)
        folder = take.json_path.parent
        calibration = None
        labels = None
        cal_path, labels_path = folder / CALIBRATION_FILE, folder / LABELS_FILE
        if cal_path.is_file():
            calibration = read_calibration(cal_path)
        if labels_path.is_file():
            labels = read_labels(labels_path)
        if calibration is not None:
            validate_inputs(take, calibration, labels, cal_path, labels_path)
            calibration = calibration.subset(take.ids)
        elif labels is not None:
            unknown = sorted(set(labels.cameras) - set(take.ids))
            if unknown or labels.frame >= take.frame_count:
                what = f"camera(s) {', '.join(unknown)}" if unknown else f"frame {labels.frame}"
                raise InputError(f"names {what}, not in the take", labels_path)
        times = {cid: take.timestamps(cid) for cid in take.ids}
        ids, fps = take.ids, take.fps
        from openmocap_studio.io.detector_settings_file import read_detector_settings

        recorded = read_detector_settings(folder)

        def time_of(index: int) -> float:
            # The rule of pipeline.runner.iter_frame_sets: the first camera with a
            # timestamp for that frame, else index / fps.
            return next((times[c][index] for c in ids if index in times[c]), index / fps)

        self._set_source(
            _Source(
                SourceKind.TAKE,
                [ReplayCamera(take, cid, on_damaged=self._on_damaged_frame) for cid in ids],
                calibration,
                fps,
                take.frame_count,
                lockstep=True,
                realtime=realtime,
                time_of=time_of,
                path=folder,
                recorded_detector=recorded,
            ),
            labels,
        )

    def use_cameras(
        self,
        cameras: Sequence[AbstractCamera],
        calibration: Calibration | None = None,
        *,
        labels: InitialLabels | None = None,
        sync: str = "index",
    ) -> None:
        """Live cameras (free-running, each at its own pace): frame sets are matched
        by frame index, or by timestamp (``sync="timestamp"``) for cameras that
        share no index."""
        cameras = list(cameras)
        if not cameras:
            raise InputError("no cameras given", "cameras")
        ids = [c.camera_id for c in cameras]
        if len(set(ids)) != len(ids):
            raise InputError(f"camera ids repeat: {ids}", "cameras")
        if sync not in ("index", "timestamp"):
            raise InputError(f"sync must be 'index' or 'timestamp', got {sync!r}", "sync")
        if calibration is not None:
            missing = [i for i in ids if i not in calibration]
            if missing:
                raise InputError(f"the calibration has no camera {', '.join(missing)}")
            calibration = calibration.subset(ids)
        fps = float(max(c.fps for c in cameras))
        self._set_source(
            _Source(
                SourceKind.CAMERAS,
                cameras,
                calibration,
                fps,
                None,
                lockstep=False,
                realtime=True,
                time_of=lambda i: i / fps,
                sync=sync,
            ),
            labels,
        )

    def use_hub(
        self,
        address: str,
        calibration: Calibration,
        *,
        labels: InitialLabels | None = None,
        keys_dir: str | PathLike[str] | None = None,
        fps: float = 100.0,
        sync: str = "index",
    ) -> None:
        """Camera nodes (``openmocap-studio node``) as the rig: listen at ``address``
        and take the nodes whose ids are cameras of ``calibration`` (runtime/hub.py).
        A node not there yet, or gone, is a lost camera until it is back. ``fps``:
        the nodes' rate (Hz), for the queues and a ``--duration``; ``sync``: "index"
        (nodes share the hub's software trigger) or "timestamp"."""
        from openmocap_studio.runtime.hub import NodeHub

        sizes = {c.id: (c.width, c.height) for c in calibration.cameras}
        hub = NodeHub(address, sizes, fps, keys_dir=keys_dir)
        try:
            self.use_cameras(list(hub.cameras.values()), calibration, labels=labels, sync=sync)
        except BaseException:
            hub.close()
            raise
        assert self._source is not None
        self._source.hub = hub
        self._source.kind = SourceKind.HUB
        self.sourceChanged.emit()

    @property
    def is_hub(self) -> bool:
        """The source is camera nodes (use_hub)."""
        return getattr(self._source, "hub", None) is not None

    def node_stats(self) -> dict[str, Any]:
        """Camera id → runtime.hub.NodeStats of a hub source's nodes ({} otherwise)."""
        hub = getattr(self._source, "hub", None)
        return hub.stats() if hub is not None else {}

    @property
    def cameras_ended(self) -> bool:
        """Every camera of a running source has ended (a replayed take's last frame,
        every node's ``end``) and the capture thread has nothing left to do."""
        if self._capture is None or not self._vcs:
            return False
        if any(vc.status != "ended" for vc in self._vcs.values()):
            return False
        return self._capture.drained

    def camera(self, camera_id: str) -> AbstractCamera:
        """The source's camera object (e.g. a SyntheticCamera, for its ground truth)."""
        for cam in self._source.cameras if self._source else []:
            if cam.camera_id == camera_id:
                return cam
        raise InputError(f"no camera {camera_id!r} (cameras: {', '.join(self.camera_ids)})")

    def camera_call(self, camera_id: str, fn: Any, timeout: float = CALL_TIMEOUT_S) -> Any:
        """``fn(camera)`` for a camera control (exposure, gain…): on the camera's own
        thread between two frames while running (drivers are not thread-safe),
        directly otherwise. Returns its result; InputError for an unknown camera."""
        camera = self.camera(camera_id)
        vc = self._vcs.get(camera_id)
        if vc is None or self._capture is None or not vc.is_alive():
            return fn(camera)
        return vc.submit(lambda v: fn(v.camera)).result(timeout)

    def set_camera_control(self, camera_id: str, name: str, value: float) -> Any:
        """Set a control of a camera (exposure, gain…) on its own thread; the value
        the camera reads back. InputError for a camera without controls."""
        if not hasattr(self.camera(camera_id), "set_control"):
            raise InputError(f"{camera_id}: no {name} control")
        return self.camera_call(camera_id, lambda c: c.set_control(name, value))

    def camera_settings(self, camera_id: str) -> dict[str, str]:
        """What camera ``camera_id`` reports about itself (size, fps, exposure,
        gain, source, a node's link: cameras/discovery.py describe_camera)."""
        from openmocap_studio.cameras.discovery import describe_camera

        return describe_camera(self.camera(camera_id))

    def open_cameras(
        self,
        specs: Sequence[tuple[Any, dict[str, Any]]],
        calibration: Calibration | None = None,
        *,
        sync: str = "index",
    ) -> None:
        """Open the cameras ``specs`` names (``(CameraInfo, settings)`` pairs, ids
        "cam0", "cam1"... in that order) here, in the engine's process, and use them
        (:meth:`use_cameras`). A camera that cannot be opened raises with the
        driver's message, and the ones already opened are closed again."""
        from openmocap_studio.cameras import discovery

        cameras: list[AbstractCamera] = []
        try:
            for info, settings in specs:
                cam = discovery.open_camera(info, **settings)
                cam.camera_id = f"cam{len(cameras)}"
                cam.open()  # fails here, with the driver's message, not in a thread
                cameras.append(cam)
            self.use_cameras(cameras, calibration, sync=sync)
        except BaseException:
            for cam in cameras:
                with contextlib.suppress(Exception):
                    cam.close()
            raise

    def set_calibration(self, calibration: Calibration) -> None:
        """Replace the calibration (it must cover every camera of the source)."""
        src = self._source
        if src is not None:
            missing = [c.camera_id for c in src.cameras if c.camera_id not in calibration]
            if missing:
                raise InputError(f"the calibration has no camera {', '.join(missing)}")
            calibration = calibration.subset([c.camera_id for c in src.cameras])
        running = self.is_running
        if running:
            self.stop()
        if src is not None:
            src.calibration = calibration
        if running:
            self.start()
        self.sourceChanged.emit()

    def _set_source(
        self, source: _Source, labels: InitialLabels | None, extra_names: Sequence[str] = ()
    ) -> None:
        running = self.is_running
        self.stop()
        old_hub = getattr(self._source, "hub", None)
        if old_hub is not None and old_hub is not source.hub:
            old_hub.close()
        self._source = source
        self._vcs = {}
        self._capture = None
        self._initial_labels = labels
        self._extra_names = []
        self._name_order: list[str] = []
        self._start_position = 0
        self._playing_default = not source.lockstep or source.kind is SourceKind.SYNTHETIC
        if source.kind is SourceKind.TAKE:
            self._playing_default = False
        self._merge_names([*extra_names, *(labels.names if labels else [])])
        self.sourceChanged.emit()
        if running:
            self.start()

    @property
    def camera_ids(self) -> list[str]:
        return [c.camera_id for c in self._source.cameras] if self._source else []

    @property
    def calibration(self) -> Calibration | None:
        return self._source.calibration if self._source else None

    @property
    def source_kind(self) -> SourceKind | None:
        return self._source.kind if self._source else None

    @property
    def fps(self) -> float | None:
        """The source's nominal rate, Hz."""
        return self._source.fps if self._source else None

    def camera_resolution(self, camera_id: str) -> tuple[int, int]:
        for cam in self._source.cameras if self._source else []:
            if cam.camera_id == camera_id:
                return cam.resolution
        raise InputError(f"no camera {camera_id!r} (cameras: {', '.join(self.camera_ids)})")

    # -------------------------------------------------------------------- run
    @property
    def state(self) -> CoreState:
        return self._state

    @property
    def is_running(self) -> bool:
        return self._capture is not None

    def _set_state(self, state: CoreState) -> None:
        with self._state_lock:
            changed = state is not self._state
            self._state = state
        if changed:
            self.stateChanged.emit(state.value)

    def _session_names(self) -> list[str]:
        names = list(self._initial_labels.names) if self._initial_labels else []
        if self._name_order:
            # A synthetic rig's markers in the scene's order (not first-clicked order).
            rank = {n: i for i, n in enumerate(self._name_order)}
            names.sort(key=lambda n: rank.get(n, len(rank)))
        return names + [n for n in self._extra_names if n not in names]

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

    def _clicks(self) -> tuple[int, dict[str, list[tuple[str, float, float]]]] | None:
        labels = self._initial_labels
        if labels is None:
            return None
        return labels.frame, {
            cam: [(c.name, c.x, c.y) for c in clicks] for cam, clicks in labels.cameras.items()
        }

    def start(self, *, playing: bool | None = None) -> None:
        """Start the camera threads and the capture thread (state LIVE). ``playing``:
        None = the source's default (live rigs play, takes open paused on their
        first frame)."""
        if self.is_running:
            return
        src = self._source
        if src is None:
            raise InputError("no source: use a synthetic rig or open a take first")
        if src.calibration is None:
            raise InputError("the source has no calibration (calibrate it, or load one)")
        ps = self._pipeline_settings()
        # Compiled kernels loaded (or compiled, the first time on a machine) now, not
        # on the capture thread while the cameras run.
        warm_up(src.calibration, ps)
        play = self._playing_default if playing is None else bool(playing)
        clicks = self._clicks()

        def rewind() -> CaptureStage:
            fresh = self._pipeline_settings()
            # On the capture thread, which runs the trackers; the lock keeps a click
            # from the GUI off the stage being replaced.
            for cam in src.cameras:
                vc = self._vcs.get(cam.camera_id)
                if vc is not None:
                    stage = self._camera_stage(cam, fresh)
                    with vc.tracker_lock:
                        vc.stage = stage
            return self._capture_stage(fresh)

        lockstep = None
        if src.lockstep:
            lockstep = LockstepSource(
                frame_count=src.frame_count,
                fps=src.fps,
                time_of=src.time_of,
                realtime=src.realtime,
                initial_clicks=clicks,
                rewind=rewind,
            )
        period = 1.0 / src.fps
        paced = all(getattr(c, "paced", True) for c in src.cameras)
        budget = max(BUDGET_PERIODS * period, MIN_BUDGET_S)
        if src.lockstep or not paced:
            # A source that delivers when asked is never late, only slow to read.
            budget = LOCKSTEP_BUDGET_S
        capture = CaptureController(
            self._capture_stage(ps),
            [cam.camera_id for cam in src.cameras],
            budget_s=budget,
            lockstep=lockstep,
            sync=src.sync,
            period_s=period,
            on_frame_set=self._on_frame_set,
            on_recording_finished=self._on_recording_finished,
            on_status=self._on_camera_status,
            on_error=self.error.emit,
            on_playback=self.playbackChanged.emit,
            on_take_done=self._on_take_done,
            playing=play,
            position=self._start_position,
        )
        capture.loop = self._loop
        capture.leave_out_when_behind = paced
        if clicks is not None and not src.lockstep:
            capture.schedule_clicks(*clicks)
        backlog = MAX_QUEUED_PER_CAMERA * len(src.cameras)

        def busy() -> bool:
            return capture.backlog() > backlog

        barrier = None if src.lockstep else threading.Barrier(len(src.cameras))
        vcs = {
            cam.camera_id: VideoController(
                cam,
                self._camera_stage(cam, ps),
                report=capture.report,
                # Cameras that can wait are read no faster than the capture processes
                # them; live ones cannot: the capture leaves out whole frame sets.
                busy=None if src.lockstep or paced else busy,
                on_status=capture.camera_status,
                lockstep=src.lockstep,
                playing=play,
                start_barrier=barrier,
                catch_up=src.catch_up and not src.lockstep,
            )
            for cam in src.cameras
        }
        capture.attach(vcs)
        self._vcs, self._capture = vcs, capture
        if getattr(self, "_stream", None) is not None:
            capture.set_stream(self._stream)
        if self._pending_recording is not None:
            # Before the thread starts: its first frame set is recorded.
            pending, self._pending_recording = self._pending_recording, None
            capture.start_recording(pending, include_latest=False)
        if self._take_active:
            capture.set_take_recorder(self._take_recorder)
        # Everything allocated so far (modules, the rig, the window) lives as long as
        # the studio: keep it out of every later garbage collection. A full
        # collection of that heap holds the interpreter for ~40-60 ms, which stalls
        # every camera several frame periods; what the capture allocates from now on
        # is young and cheap to scan.
        gc.collect()
        gc.freeze()
        if sys.getswitchinterval() > SWITCH_INTERVAL_S:
            # The default 5 ms GIL slice would hold a camera's frame behind another
            # thread's work for several frame periods.
            sys.setswitchinterval(SWITCH_INTERVAL_S)
        for vc in vcs.values():
            vc.start()
        capture.start()
        self._set_state(CoreState.RECORDING if capture.recording else CoreState.LIVE)
        self.playbackChanged.emit()

    def stop(self) -> None:
        """Stop and join every thread (state IDLE); finishes a recording. Idempotent."""
        capture, vcs = self._capture, list(self._vcs.values())
        if capture is not None:
            capture.request_stop()
        for vc in vcs:
            vc.request_stop()
        stuck = []
        if capture is not None and not capture.join():
            stuck.append("capture")
        for vc in vcs:
            if not vc.join():
                stuck.append(vc.camera_id)
        if capture is not None:
            self._start_position = max(capture.position, 0)
        self._capture = None
        pending, self._pending_recording = self._pending_recording, None
        if pending is not None:
            for w in pending.writers:
                w.close()
            self.recordingFinished.emit(pending.path, 0)
        self.stop_take_recording()
        for closer in self._take_closers:
            closer.join()
        self._take_closers = []
        if stuck:
            self.error.emit(f"thread(s) did not stop: {', '.join(stuck)}")
        self._set_state(CoreState.IDLE)

    # callbacks from the worker threads ---------------------------------------
    def _on_frame_set(self, snap: FrameSetSnapshot) -> None:
        now = time.perf_counter()
        if now - self._last_playback_emit >= 1.0 / PLAYBACK_SIGNAL_HZ:
            self._last_playback_emit = now
            self.playbackChanged.emit()

    def _on_recording_finished(self, path: str, frames: int) -> None:
        if self._capture is not None:
            self._set_state(CoreState.LIVE)
        self.recordingFinished.emit(path, frames)

    def _on_damaged_frame(self, error: Any) -> None:
        """A replayed take's frame file that cannot be decoded (a dropped frame):
        said once per file, on stderr and to the window."""
        from openmocap_studio.io.take import warn_damaged

        warn_damaged(error)
        self.error.emit(error.warning)

    def _on_camera_status(self, camera_id: str, status: str, message: str) -> None:
        if status in ("lost", "bad-frame"):
            self.error.emit(message)

    def _on_take_done(self, recorder: Any) -> None:
        """The raw recording reached its frame count (capture thread): finish it on
        a helper thread, so the capture thread does not wait for the pool."""
        closer = threading.Thread(
            target=self._finish_take, args=(recorder,), name="TakeRecorder-close", daemon=True
        )
        self._take_closers.append(closer)
        closer.start()

    def _finish_take(self, recorder: Any, labels: InitialLabels | None = None) -> Any:
        with self._take_lock:  # the capture thread's closer and stop may race
            mine = recorder is self._take_recorder and self._take_active
            if mine:
                self._take_active = False
        if not mine:
            return recorder.close()  # idempotent: waits for the other closer
        self._write_detector_settings(recorder)
        stats = recorder.close(labels, self._session_names())
        if stats.error:
            self.error.emit(stats.error)
        self.takeRecordingFinished.emit(str(stats.path), stats.total_frames)
        return stats

    def _call(self, fn: Any, timeout: float = CALL_TIMEOUT_S) -> Any:
        """Run ``fn(capture)`` on the capture thread and wait for it."""
        assert self._capture is not None
        return self._capture.call(fn).result(timeout)

    # --------------------------------------------------------------- playback
    def play(self) -> None:
        self._playing_default = True
        if self._capture is not None:
            self._call(lambda c: c.set_playing(True))
        self.playbackChanged.emit()

    def pause(self) -> None:
        self._playing_default = False
        if self._capture is not None:
            self._call(lambda c: c.set_playing(False))
        self.playbackChanged.emit()

    def step(self, frames: int = 1) -> None:
        self._playing_default = False
        if self._capture is not None:
            self._call(lambda c: c.step(frames))
        self.playbackChanged.emit()

    def seek(self, index: int) -> None:
        """Show frame ``index``. A take seeks at once (paused or not) and returns once
        the frame is shown: :attr:`position` is ``index`` and every camera's
        snapshot is of that frame, so a :meth:`step` asked next counts from there (a
        caller that read the position before the frame set was done used to count
        from the frame before the seek). Seeking to or before the frame of its
        labels restarts tracking there with them."""
        count = self.frame_count
        index = int(index)
        if index < 0 or (count is not None and index >= count):
            raise InputError(f"frame {index} is outside 0..{(count or 1) - 1}", "seek")
        if self._capture is not None:
            shown = self._call(lambda c: c.seek(index))
            if shown is not None:  # lockstep: one frame set, at most a camera's budget
                with contextlib.suppress(FutureTimeout):  # it still shows, later
                    shown.result(SEEK_TIMEOUT_S)
        else:
            self._start_position = index
        self.playbackChanged.emit()

    def set_loop(self, loop: bool) -> None:
        self._loop = bool(loop)
        if self._capture is not None:
            self._capture.loop = self._loop

    @property
    def loop(self) -> bool:
        return self._loop

    @property
    def position(self) -> int:
        """The index of the frame set shown (the last processed)."""
        if self._capture is not None and self._capture.position >= 0:
            return self._capture.position
        return self._start_position

    @property
    def frame_count(self) -> int | None:
        return self._source.frame_count if self._source else None

    @property
    def is_playing(self) -> bool:
        if self._capture is not None:
            return bool(self._capture.playing)
        return self._playing_default

    # -------------------------------------------------------------- semantics
    @property
    def names(self) -> list[str]:
        return list(self._names)

    @property
    def bones(self) -> list[tuple[str, str]]:
        return list(self._bones)

    def _merge_names(self, names: Sequence[str]) -> None:
        new = [n for n in dict.fromkeys(names) if n not in self._names]
        if new:
            self._names.extend(new)
            self.namesChanged.emit()

    def load_names(self, path: str | PathLike[str]) -> None:
        """Names from a text file, one a line (InputError for a bad file)."""
        self._names = list(read_names(path))
        self._bones = [b for b in self._bones if b[0] in self._names and b[1] in self._names]
        self.namesChanged.emit()

    def load_skeleton(self, path: str | PathLike[str]) -> None:
        """Names = the joints of a BVH HIERARCHY; keeps its bones."""
        sem = read_skeleton(path)
        self._names, self._bones = list(sem.names), list(sem.bones)
        self.namesChanged.emit()

    def set_label(self, camera_id: str, name: str, x: float, y: float) -> bool:
        """Name the POI nearest ``(x, y)`` px in the camera's latest frame (the name
        leaves any other POI of that camera). False when no POI is near, the
        camera is unknown or not running."""
        vc = self._vcs.get(camera_id)
        name = str(name).strip()
        if vc is None or self._capture is None or not name:
            return False

        def click(v: VideoController) -> bool:
            ok = bool(v.stage.tracker.set_label(name, float(x), float(y)))
            if ok:
                v.publish_current()
            return ok

        try:
            ok = bool(vc.submit(click).result(CALL_TIMEOUT_S))
        except (FutureTimeout, RuntimeError):
            return False
        if not ok:
            return False
        if name not in self._session_names():
            self._extra_names.append(name)
            names = self._session_names()
            self._capture.call(lambda c: c.set_names(names))
        self._merge_names([name])
        self.labelsChanged.emit(camera_id)
        return True

    def clear_labels(self, camera_id: str | None = None) -> None:
        """Drop every label of one camera (or of all)."""
        ids = self.camera_ids if camera_id is None else [camera_id]
        for cid in ids:
            vc = self._vcs.get(cid)
            if vc is not None and self._capture is not None:

                def clear(v: VideoController) -> None:
                    v.stage.tracker.clear_labels()
                    v.publish_current()

                with contextlib.suppress(FutureTimeout, RuntimeError):
                    vc.submit(clear).result(CALL_TIMEOUT_S)
            labels = self._initial_labels
            if labels is not None and cid in labels.cameras and self._capture is None:
                cams = {c: v for c, v in labels.cameras.items() if c != cid}
                self._initial_labels = InitialLabels(labels.frame, cams)
            self.labelsChanged.emit(cid)

    def load_labels(self, path: str | PathLike[str]) -> None:
        """Clicks from a labels.json (spec §3), applied at its frame (a take seeks
        there; live cameras apply them on their next frame)."""
        labels = read_labels(path)
        unknown = sorted(set(labels.cameras) - set(self.camera_ids))
        if unknown:
            raise InputError(f"names camera(s) {', '.join(unknown)} not in the source", path)
        self._initial_labels = labels
        self._merge_names(labels.names)
        if self._capture is not None:
            names = self._session_names()
            clicks = self._clicks()
            self._call(lambda c: c.set_names(names))
            src = self._source
            assert src is not None and clicks is not None
            if src.lockstep:
                cap = self._capture

                def rearm(c: CaptureController) -> None:
                    assert c.source is not None
                    c.source.initial_clicks = clicks

                self._call(rearm)
                frame = labels.frame
                if src.frame_count is not None:
                    frame = min(frame, src.frame_count - 1)
                cap.call(lambda c: c.seek(frame))
            else:
                # Every camera's next frame set: the clicks are now.
                self._call(lambda c: c.schedule_clicks(0, clicks[1]))
        for cid in labels.cameras:
            self.labelsChanged.emit(cid)

    def current_labels(self) -> InitialLabels:
        """The labels of every camera as they stand on its latest frame."""
        cams: dict[str, tuple[LabelClick, ...]] = {}
        for cid in self.camera_ids:
            snap = self.latest_camera(cid)
            if snap is None:
                continue
            points = snap.tracked.measured_points()
            cams[cid] = tuple(LabelClick(n, x, y) for n, (x, y) in points.items())
        return InitialLabels(frame=self.position, cameras=cams)

    def save_labels(self, path: str | PathLike[str]) -> None:
        """Write :meth:`current_labels` as a labels.json (spec §3)."""
        path = Path(path)
        if not path.parent.is_dir():
            raise InputError(f"folder {path.parent} does not exist", path)
        write_labels(self.current_labels(), path)

    # ------------------------------------------------------------- algorithms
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

    # -------------------------------------------------------------- recording
    def start_recording(
        self,
        path: str | PathLike[str],
        formats: Sequence[str] = ("trc",),
        *,
        max_frames: int | None = None,
    ) -> None:
        """Write every frame set from now on to one file per format (``take.trc`` with
        ("trc", "csv") → take.trc, take.csv), with the session's names (the labelled
        ones; the chooser's when nothing is labelled yet). A paused take starts with
        the frame shown. ``max_frames``: finish by itself after that many frames.
        InputError for a bad path or format."""
        from openmocap_studio.io.output_writer import WRITERS
        from openmocap_studio.io.writers import _load_writers, writer_for_path

        src = self._source
        if src is None:
            raise InputError("no source to record")
        if not formats:
            raise InputError("no output format given", "formats")
        _load_writers()
        known = [WRITERS.get(n).extension.lstrip(".") for n in WRITERS]
        paths = recording_paths(path, [str(f).lower().lstrip(".") for f in formats], known)
        writers = [writer_for_path(p) for p in paths]
        names = self._session_names() or list(self._names)
        units = src.calibration.units if src.calibration else "mm"
        opened = []
        try:
            for writer, p in zip(writers, paths, strict=True):
                writer.open(p, names, src.fps, units)
                opened.append(writer)
        except BaseException:
            for w in opened:
                w.close()
            raise
        self.stop_recording()
        rec = Recording(str(paths[0]), writers, max_frames)
        self._last_recording = rec
        if self._capture is not None:
            self._call(lambda c: c.start_recording(rec, include_latest=src.lockstep))
            self._set_state(CoreState.RECORDING)
        else:
            self._pending_recording = rec

    # -------------------------------------------------------------- streaming
    def start_stream(self, target: str = "127.0.0.1:9000") -> None:
        """Send every frame set over OSC to ``HOST:PORT`` (docs/streaming.md) until
        :meth:`stop_stream`; the names are the session's at the start. InputError for
        a bad address."""
        from openmocap_studio.io.osc_stream import OscStreamWriter

        src = self._source
        if src is None:
            raise InputError("no source to stream")
        stream = OscStreamWriter()
        stream.open(target, self._session_names() or list(self._names), src.fps)
        self.stop_stream()
        self._stream = stream
        self._stream_target = target
        if self._capture is not None:
            self._call(lambda c: c.set_stream(stream))

    def stop_stream(self) -> None:
        """Stop the OSC stream (idempotent)."""
        stream = getattr(self, "_stream", None)
        self._stream = None
        self._stream_target = None
        if stream is None:
            return
        if self._capture is not None:
            self._call(lambda c: c.set_stream(None))
        stream.close()

    @property
    def stream_target(self) -> str | None:
        """``HOST:PORT`` being streamed to, or None."""
        return getattr(self, "_stream_target", None)

    def stop_recording(self) -> str | None:
        """Finalise the recording; returns its path (None when not recording)."""
        if self._pending_recording is not None:
            rec, self._pending_recording = self._pending_recording, None
            for w in rec.writers:
                w.close()
            self.recordingFinished.emit(rec.path, rec.frames)
            return rec.path
        if self._capture is None:
            return None
        done = self._call(lambda c: c.finish_recording())
        if self._capture is not None:
            self._set_state(CoreState.LIVE)
        return done[0] if done else None

    def start_take_recording(
        self,
        path: str | PathLike[str],
        *,
        image_format: str = "png",
        max_frames: int | None = None,
        overwrite: bool = False,
        workers: int = 2,
    ) -> None:
        """Record the raw camera frames (and their POIs, timestamps, the calibration
        and the labels) into the take folder ``path`` from the next frame on
        (:mod:`~openmocap_studio.runtime.take_recorder`). ``max_frames``: finish
        by itself after that many frames. InputError for a bad folder."""
        from openmocap_studio.runtime.take_recorder import TakeRecorder

        src = self._source
        if src is None:
            raise InputError("no source to record")
        self.stop_take_recording()
        recorder = TakeRecorder(
            path,
            src.fps,
            [(c.camera_id, *c.resolution) for c in src.cameras],
            image_format=image_format,
            workers=workers,
            max_frames=max_frames,
            calibration=src.calibration,
            labels=self._initial_labels,
            overwrite=overwrite,
            on_error=self.error.emit,
        )
        self._take_recorder, self._take_active = recorder, True
        self._write_detector_settings(recorder)
        if self._capture is not None:
            self._call(lambda c: c.set_take_recorder(recorder))

    def _write_detector_settings(self, recorder: Any) -> None:
        """The take's detector.json: what the cameras detect with (written when the
        recording starts, and again when it ends: live automatic settings may have
        settled meanwhile)."""
        from openmocap_studio.io.detector_settings_file import write_detector_settings

        try:
            write_detector_settings(recorder.path, self.recorded_detector())
        except OSError as exc:
            self.error.emit(f"{recorder.path}: could not write the detector settings: {exc}")

    def stop_take_recording(self) -> Any:
        """Finish the raw recording (waits for the writer pool); its
        :class:`~openmocap_studio.runtime.take_recorder.RecorderStats`, or None
        when none was running."""
        recorder = self._take_recorder
        if recorder is None or not self._take_active:
            return None
        if self._capture is not None:
            with contextlib.suppress(FutureTimeout, RuntimeError):
                self._call(lambda c: c.set_take_recorder(None))
        labels = self._initial_labels
        origin = recorder.origin
        if self._capture is not None and (labels is None or (origin or 0) > labels.frame):
            labels = self.current_labels() if self.names else labels
        return self._finish_take(recorder, labels)

    @property
    def take_recorder(self) -> Any:
        """The raw TakeRecorder of the current (or last) take recording, or None."""
        return self._take_recorder

    def take_stats(self) -> Any:
        """The counts of the current (or last) raw take recording
        (:class:`~openmocap_studio.runtime.take_recorder.RecorderStats`), or None."""
        recorder = self._take_recorder
        return recorder.stats() if recorder is not None else None

    @property
    def is_recording_take(self) -> bool:
        return self._take_active

    @property
    def recording_path(self) -> str | None:
        if self._pending_recording is not None:
            return self._pending_recording.path
        rec = self._capture.recording if self._capture is not None else None
        return rec.path if rec is not None else None

    @property
    def recorded_frames(self) -> int:
        """Frames written by the current (or last) recording."""
        return self._last_recording.frames if self._last_recording else 0

    @property
    def capture_time_s(self) -> float:
        """Wall time from the first to the last frame recorded (current or last), s."""
        return self._last_recording.capture_time_s if self._last_recording else 0.0

    # ---------------------------------------------------------------- results
    def latest_camera(self, camera_id: str) -> CameraSnapshot | None:
        vc = self._vcs.get(camera_id)
        snap = vc.snapshot() if vc is not None else None
        if snap is None:
            return None
        capture = self._capture
        skipped = capture.skipped(camera_id) if capture is not None else 0
        if skipped:
            snap = dataclasses.replace(snap, dropped=snap.dropped + skipped)
        return snap

    def latest_frame_set(self) -> FrameSetSnapshot | None:
        capture = self._capture
        return capture.latest() if capture is not None else None

    def stage_history(self, seconds: float = 5.0) -> list[FrameSetSnapshot]:
        capture = self._capture
        return capture.history(seconds) if capture is not None else []

    def frame_sets_after(self, count: int) -> tuple[int, list[FrameSetSnapshot]]:
        """``(frame sets published by this run so far, those after the first
        count)``, oldest first: for a reader that follows every frame set (the
        window's engine process). A new run counts from 0 again."""
        capture = self._capture
        return capture.history_after(count) if capture is not None else (0, [])

    @property
    def overloaded(self) -> bool:
        """The capture did not keep up with the cameras in the last seconds (they
        waited for it, dropping frames): the status bar and the summary say so."""
        capture = self._capture
        if capture is None:
            return False
        return capture.overloaded or any(vc.overloaded() for vc in self._vcs.values())

    @property
    def was_overloaded(self) -> bool:
        """At some point of this run the capture did not keep up (frame sets left
        out, or cameras that had to wait for it)."""
        capture = self._capture
        if capture is not None and capture.left_out > 0:
            return True
        return any(vc.waited_at > -float("inf") for vc in self._vcs.values())

    @property
    def dropped_share(self) -> float:
        """Camera frames lost over camera frames due so far (0..1), all cameras."""
        dropped = self.dropped_frames
        delivered = sum(vc.frames for vc in self._vcs.values())
        total = dropped + delivered
        return dropped / total if total else 0.0

    @property
    def dropped_frames(self) -> int:
        """Camera frames lost so far, all cameras (gaps in their frame numbers and
        frames that came too late for their frame set)."""
        return sum(vc.gaps + vc.skipped for vc in self._vcs.values())

    @property
    def frame_sets_processed(self) -> int:
        capture = self._capture
        return capture.frame_sets if capture is not None else 0

    # --------------------------------------------------------------- settings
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

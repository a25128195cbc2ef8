"""Sources: the synthetic rig, a take folder, live cameras, camera nodes; the calibration.

One part of :class:`~openmocap_studio.runtime.core.MocapCore` (a mixin: the
façade combines them; they share its state, documented in ``MocapCore.__init__``).
"""

from __future__ import annotations

import contextlib
import dataclasses
import enum
from collections.abc import Sequence
from os import PathLike
from pathlib import Path
from typing import Any

from openmocap_studio.cameras.base import AbstractCamera
from openmocap_studio.errors import InputError
from openmocap_studio.io.labels_file import read_labels
from openmocap_studio.model.calibration import Calibration
from openmocap_studio.model.labels import InitialLabels
from openmocap_studio.runtime.core.session import (
    CALL_TIMEOUT_S,
)
from openmocap_studio.runtime.settings import (
    SyntheticSettings,
)


class SourceKind(enum.Enum):
    SYNTHETIC = "synthetic"
    TAKE = "take"
    CAMERAS = "cameras"
    HUB = "hub"


@dataclasses.dataclass
class Source:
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


class SourcesMixin:
    """Where frames come from (and the calibration that goes with them)."""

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
        clicks: bool = False,
    ) -> None:
        """The demo hardware: ``n_cameras`` synthetic cameras round ``scene`` (a
        built-in name or a TRC file) at ``fps``. ``realtime`` cameras run free at
        their rate; otherwise the rig runs in lockstep as fast as it goes
        (deterministic). ``labelled``: the rig names its markers itself from the
        start, with no clicks: the labeller fits the subject's marker set, learned
        from the scene's first seconds (as a subject calibration would); with
        ``clicks``, the true clicks at frame 0 instead (applied on the first frame)."""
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
        labels = initial_labels(cameras, 0) if labelled and clicks else None
        marker_set = _subject_marker_set(the_scene) if labelled and not clicks else None
        rate = float(fps)
        self._set_source(
            Source(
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
        self._marker_set = marker_set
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
            Source(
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
            Source(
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
        self, source: Source, labels: InitialLabels | None, extra_names: Sequence[str] = ()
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
        self._marker_set = None  # a marker set belongs to its subject: load it again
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

    def _on_damaged_frame(self, error: Any) -> None:
        """A replayed take's frame file that cannot be decoded (a dropped frame):
        said once per file, on stderr and to the window."""
        from openmocap_studio.io.take import warn_damaged

        warn_damaged(error)
        self.error.emit(error.warning)


def _subject_marker_set(scene: Any) -> Any:
    """The scene subject's marker set, learned from its first seconds (at most 3 s)."""
    from openmocap_studio.pipeline.labelling.learn import learn_marker_set

    frames = int(3 * scene.rate_hz)
    if scene.n_frames is not None:
        frames = min(frames, scene.n_frames)
    return learn_marker_set(scene.trajectories(frames))

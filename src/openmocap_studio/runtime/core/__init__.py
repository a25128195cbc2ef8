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

import threading
from typing import Any, ClassVar

from openmocap_studio.model.labels import InitialLabels
from openmocap_studio.runtime.capture_controller import CaptureController, Recording
from openmocap_studio.runtime.core.labelling import LabellingMixin
from openmocap_studio.runtime.core.outputs import OutputsMixin
from openmocap_studio.runtime.core.session import (
    BUDGET_PERIODS,
    CALL_TIMEOUT_S,
    LOCKSTEP_BUDGET_S,
    MAX_QUEUED_PER_CAMERA,
    MIN_BUDGET_S,
    PLAYBACK_SIGNAL_HZ,
    SEEK_TIMEOUT_S,
    SWITCH_INTERVAL_S,
    CoreState,
    SessionMixin,
)
from openmocap_studio.runtime.core.sources import Source, SourceKind, SourcesMixin
from openmocap_studio.runtime.core.stages import StagesMixin
from openmocap_studio.runtime.events import Signal
from openmocap_studio.runtime.semantics import default_names
from openmocap_studio.runtime.settings import STAGES, StudioSettings
from openmocap_studio.runtime.snapshots import CameraSnapshot, FrameSetSnapshot
from openmocap_studio.runtime.video_controller import VideoController

__all__ = [
    "BUDGET_PERIODS",
    "CALL_TIMEOUT_S",
    "LOCKSTEP_BUDGET_S",
    "MAX_QUEUED_PER_CAMERA",
    "MIN_BUDGET_S",
    "PLAYBACK_SIGNAL_HZ",
    "SEEK_TIMEOUT_S",
    "SWITCH_INTERVAL_S",
    "CameraSnapshot",
    "CoreState",
    "FrameSetSnapshot",
    "MocapCore",
    "Source",
    "SourceKind",
]


class MocapCore(SourcesMixin, SessionMixin, LabellingMixin, StagesMixin, OutputsMixin):
    """The engine (see the module docstring and the runtime contract): one façade
    over its parts — sources (:mod:`.sources`), the run and its results
    (:mod:`.session`), labelling (:mod:`.labelling`), stage configuration
    (:mod:`.stages`) and outputs (:mod:`.outputs`)."""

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
        self._source: Source | None = None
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

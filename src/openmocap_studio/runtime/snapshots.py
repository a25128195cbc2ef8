"""Immutable results the worker threads publish for the GUI (re-exported by core)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from openmocap_studio.model.pois import POIs
from openmocap_studio.model.reconstruction import Reconstruction
from openmocap_studio.model.tracked import TrackedPoints


@dataclass(frozen=True)
class CameraSnapshot:
    """The latest of one camera (what its pane draws).

    Attributes:
        camera_id: the camera.
        index: frame index; time_s: the frame's time, s.
        image: ``(H, W)`` uint8, never written again after publishing.
        pois: the frame's POIs; tracked: its labels (after any click since).
        fps: frames per second measured over the last second.
        dropped: frames lost so far (camera gaps + frames the capture skipped).
        latency_ms: frame arrival → detection + tracking done, ms.
        status: "ok" | "lost" | "ended".
    """

    camera_id: str
    index: int
    time_s: float
    image: np.ndarray
    pois: POIs
    tracked: TrackedPoints
    fps: float
    dropped: int
    latency_ms: float
    status: str


@dataclass(frozen=True)
class FrameSetSnapshot:
    """The latest 3D result.

    Attributes:
        index, time_s: the frame set's frame index and time (s).
        reconstruction: the labelled 3D markers.
        latency_ms: oldest camera frame arrival → 3D done, ms.
        stage_ms: this frame set's ms per stage: "detect" and "track" (the slowest
            camera: cameras run in parallel, so that is the critical path),
            "reconstruct", "write".
        cameras: ids of the cameras that contributed a frame.
        skew_ms: spread of the contributing frames' own timestamps (latest -
            earliest), ms: 0 for synced cameras, the measured sync error of
            free-running ones grouped by timestamp (below half a period).
        unlabelled: ``(U, 3)`` float64 mm, the 3D markers no name fits (grey).
        confidence: ``(M,)`` float64 in [0, 1] per reconstruction name: how well
            its distances to the other named markers fit (0: not placed).
        poses: the rigid bodies' poses (pipeline/labelling/rigid_body.BodyPose or
            None when not found), in the marker set's body order.
    """

    index: int
    time_s: float
    reconstruction: Reconstruction
    latency_ms: float
    stage_ms: dict[str, float]
    cameras: tuple[str, ...] = field(default=())
    skew_ms: float = 0.0
    unlabelled: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    confidence: np.ndarray = field(default_factory=lambda: np.zeros(0))
    poses: tuple[Any, ...] = ()

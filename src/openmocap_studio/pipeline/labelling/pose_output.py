"""Rigid-body poses as an output: solves each frame's poses and hands them to the
poses CSV and the OSC stream, shaped like an output writer (``write_frame(rec)``)
so that ``process`` and the live capture feed it with the other writers, in take
order (the pose filter needs the frames in order)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from openmocap_studio.model.marker_set import MarkerSet
from openmocap_studio.model.reconstruction import Reconstruction
from openmocap_studio.pipeline.labelling.rigid_body import BodyPose, RigidBodySolver


class PoseOutput:
    """``write_frame(rec)`` → the poses of the marker set's rigid bodies, written to
    every sink: a :class:`~openmocap_studio.io.poses_file.PosesWriter` (or anything
    with ``write_frame(rec, poses)``). ``last`` holds the latest frame's poses."""

    def __init__(self, marker_set: MarkerSet, units: str, sinks: Sequence[Any]) -> None:
        self.solver = RigidBodySolver(marker_set, units=units)
        self.sinks = list(sinks)
        self.last: list[BodyPose | None] = []

    def write_frame(self, rec: Reconstruction) -> None:
        self.last = self.solver.solve(rec)
        for sink in self.sinks:
            sink.write_frame(rec, self.last)

    def close(self) -> None:
        for sink in self.sinks:
            sink.close()

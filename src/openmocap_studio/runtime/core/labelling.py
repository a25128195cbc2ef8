"""Labelling: the session's names, bones, clicks and labels files.

One part of :class:`~openmocap_studio.runtime.core.MocapCore` (a mixin: the
façade combines them; they share its state, documented in ``MocapCore.__init__``).
"""

from __future__ import annotations

import contextlib
from collections.abc import Sequence
from concurrent.futures import TimeoutError as FutureTimeout
from os import PathLike
from pathlib import Path

import numpy as np

from openmocap_studio.errors import InputError
from openmocap_studio.io.labels_file import read_labels, write_labels
from openmocap_studio.model.labels import InitialLabels, LabelClick
from openmocap_studio.model.marker_set import MarkerSet
from openmocap_studio.runtime.capture_controller import (
    CaptureController,
)
from openmocap_studio.runtime.core.session import (
    CALL_TIMEOUT_S,
)
from openmocap_studio.runtime.semantics import read_names, read_skeleton
from openmocap_studio.runtime.video_controller import VideoController


class LabellingMixin:
    """Names, bones and labels (clicks in a pane, labels files)."""

    def _session_names(self) -> list[str]:
        names = list(self._initial_labels.names) if self._initial_labels else []
        marker_set = getattr(self, "_marker_set", None)
        if marker_set is not None:
            names += [n for n in marker_set.names if n not in names]
        if self._name_order:
            # A synthetic rig's markers in the scene's order (not first-clicked order).
            rank = {n: i for i, n in enumerate(self._name_order)}
            names.sort(key=lambda n: rank.get(n, len(rank)))
        return names + [n for n in self._extra_names if n not in names]

    @property
    def marker_set(self) -> MarkerSet | None:
        """The marker set the labeller fits (None: clicks, and what they teach)."""
        return getattr(self, "_marker_set", None)

    def load_marker_set(self, path: str | PathLike[str] | None) -> None:
        """Label with no clicks from this marker set (spec §7; None: none), from the
        next frame set on when the cameras run (InputError for a bad file)."""
        from openmocap_studio.io.markerset_file import read_marker_set

        self._use_marker_set(read_marker_set(path) if path is not None else None)

    def _use_marker_set(self, marker_set: MarkerSet | None) -> None:
        """Keep it for the next start, and hand it to the running capture: its
        labeller fits it and its bodies' poses are solved from the next frame set."""
        self._marker_set = marker_set
        if marker_set is not None:
            self._merge_names(marker_set.names)
        capture = self._capture
        if capture is not None:
            # Waited for, so that what the caller sees next was made with it.
            with contextlib.suppress(FutureTimeout, RuntimeError):
                capture.call(lambda c: c.set_marker_set(marker_set)).result(CALL_TIMEOUT_S)

    def _clicks(self) -> tuple[int, dict[str, list[tuple[str, float, float]]]] | None:
        labels = self._initial_labels
        if labels is None:
            return None
        return labels.frame, {
            cam: [(c.name, c.x, c.y) for c in clicks] for cam, clicks in labels.cameras.items()
        }

    @property
    def names(self) -> list[str]:
        return list(self._names)

    @property
    def bones(self) -> list[tuple[str, str]]:
        return list(self._bones)

    def save_marker_set(self, path: str | PathLike[str]) -> None:
        """Write the marker set in use (with the rigid bodies made in the studio), or,
        with none loaded, one learned from the frame sets of the last seconds
        (pipeline/labelling/learn.py). InputError when there is nothing to learn."""
        from openmocap_studio.io.markerset_file import write_marker_set

        marker_set = self.marker_set
        if marker_set is None:
            marker_set = self._learned_marker_set()
        write_marker_set(marker_set, path)

    def _learned_marker_set(self) -> MarkerSet:
        from openmocap_studio.model.trajectory import MarkerTrajectories
        from openmocap_studio.pipeline.labelling.learn import learn_marker_set

        history = self.stage_history(30.0)
        names = self._session_names()
        if len(history) < 10 or not names:
            raise InputError(
                "no labelled frame sets to learn a marker set from: name the markers "
                "and let the capture run a few seconds first",
                "marker set",
            )
        xyz = np.full((len(history), len(names), 3), np.nan)
        for f, snap in enumerate(history):
            rec = snap.reconstruction
            where = {n: m for m, n in enumerate(rec.names)}
            for k, n in enumerate(names):
                if n in where:
                    xyz[f, k] = rec.xyz[where[n]]
        rate = max(len(history) / max(history[-1].time_s - history[0].time_s, 1e-3), 1.0)
        return learn_marker_set(MarkerTrajectories(names, xyz, rate))

    def create_rigid_body(self, name: str, markers: Sequence[str]) -> None:
        """Make a rigid body of these named markers, at their positions in the latest
        frame set (its body frame: their centroid, the world's axes), into the
        marker set in use (a new one if none). InputError: fewer than three markers
        placed, a name taken, or a body too like another (model/body_checks.py).
        A running capture labels it and solves its pose from the next frame set."""
        from openmocap_studio.model.body_checks import check_rigid_bodies
        from openmocap_studio.model.marker_set import MarkerSet, Segment

        name = str(name).strip()
        snap = self.latest_frame_set()
        if not name:
            raise InputError("a rigid body needs a name", "rigid body")
        if snap is None:
            raise InputError("no frame set yet: start the cameras first", "rigid body")
        rec = snap.reconstruction
        where = {n: m for m, n in enumerate(rec.names)}
        markers = list(dict.fromkeys(markers))
        placed = [m for m in markers if m in where and rec.valid[where[m]]]
        if len(placed) < 3:
            raise InputError(
                f"rigid body {name!r} needs 3 or more placed markers, got {len(placed)} "
                f"({', '.join(placed) or 'none'})",
                "rigid body",
            )
        xyz = rec.xyz[[where[m] for m in placed]]
        body = xyz - xyz.mean(axis=0)
        old = self.marker_set
        names = list(old.names) if old is not None else []
        positions = old.positions.copy() if old is not None else np.zeros((0, 3))
        segments = list(old.segments) if old is not None else []
        if any(seg.name == name for seg in segments):
            raise InputError(f"a segment named {name!r} exists already", "rigid body")
        for m, p in zip(placed, body, strict=True):
            if m in names:
                positions[names.index(m)] = p
            else:
                names.append(m)
                positions = np.vstack([positions, p])
        segments.append(Segment(name, tuple(placed), rigid=True))
        marker_set = MarkerSet(
            tuple(names),
            positions,
            tuple(segments),
            old.units if old is not None else "mm",
            old.distances if old is not None else (),
            dict(old.extra) if old is not None else {},
        )
        check_rigid_bodies(marker_set, source="rigid body")
        self._use_marker_set(marker_set)

    def set_label_3d(self, name: str, xyz: Sequence[float]) -> bool:
        """Name the 3D marker at ``xyz`` (mm; a click in the 3D view): the POI it
        projects onto in every camera that sees it takes the name. False when no
        camera has a POI there."""
        src = self._source
        if src is None or src.calibration is None:
            return False
        point = np.asarray(xyz, np.float64).reshape(1, 3)
        named = False
        for cam in src.calibration.cameras:
            px = cam.project(point)[0]
            if np.isfinite(px).all() and cam.in_image(px[None])[0]:
                named |= self.set_label(cam.id, name, float(px[0]), float(px[1]))
        return named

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

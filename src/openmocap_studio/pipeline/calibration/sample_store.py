"""Samples collected for a calibration, live or from takes (pure: no Qt).

The calibration dialog keeps one :class:`SampleStore`: each new frame's POIs per
camera (polled live, or a detected take folder's), board images per camera, the
correspondences of labelled takes and the L-frame's views. The store turns them
into what each calibrator takes (``WandSamples``, ``Correspondences``, board
images) and counts them for the dialog's sample line and coverage pictures.
"""

from __future__ import annotations

from collections.abc import Hashable, Sequence
from typing import TYPE_CHECKING

import numpy as np

from openmocap_studio.pipeline.calibration.chessboard import find_corners
from openmocap_studio.pipeline.calibration.de import Correspondences
from openmocap_studio.pipeline.calibration.wand import WandSamples
from openmocap_studio.pipeline.calibration.wand_detection import find_wand

if TYPE_CHECKING:
    from openmocap_studio.pipeline.calibration.take_samples import TakePOIs

#: The L-frame's views must come from this many cameras to set the floor.
MIN_LFRAME_VIEWS = 2


class SampleStore:
    """Samples collected for calibration, live or from takes.

    Attributes:
        camera_ids: cameras, in calibration order (camera 0 = world before the floor).
        sizes: ``(width, height)`` px per camera.
        frames: per frame key, per camera index, ``(N, 2)`` px POI centroids.
        boards: per camera index, chessboard images ``(H, W)`` uint8.
        correspondences: extra DE columns ``(C, N, 2)`` px from labelled takes.
        lframe: per camera the L-frame's blobs ``(M, 2)`` px, or None.
    """

    def __init__(self, camera_ids: Sequence[str], sizes: Sequence[tuple[int, int]]) -> None:
        self.camera_ids = list(camera_ids)
        self.sizes = [(int(w), int(h)) for w, h in sizes]
        self.frames: dict[Hashable, dict[int, np.ndarray]] = {}
        self.boards: dict[int, list[np.ndarray]] = {}
        self.correspondences = np.zeros((len(self.camera_ids), 0, 2))
        self.lframe: list[np.ndarray | None] = [None] * len(self.camera_ids)
        # find_wand per (frame key, camera) for the last spacing asked: the dialog
        # recounts after every poll, and old frames need no second search.
        self._wand_cache: dict[tuple[Hashable, int], np.ndarray | None] = {}
        self._spacing: np.ndarray | None = None

    def add(self, key: Hashable, camera: int, xy: np.ndarray) -> None:
        """Camera ``camera``'s POIs ``(N, 2)`` px in frame ``key`` (replacing any)."""
        self.frames.setdefault(key, {})[camera] = np.asarray(xy, np.float64).reshape(-1, 2)
        self._wand_cache.pop((key, camera), None)

    def add_take(self, take_key: Hashable, pois: TakePOIs) -> None:
        """A detected take's frames (``take_samples.detect_take``: per camera, per
        frame, ``(N, 2)`` px or None); frame f is keyed ``(take_key, f)``."""
        for c, frames in enumerate(pois):
            for f, xy in enumerate(frames):
                if xy is not None:
                    self.add((take_key, f), c, xy)

    def add_correspondences(self, points: np.ndarray) -> None:
        """Extra DE columns ``(C, N, 2)`` px (a labelled take's, ``follow_labels``)."""
        self.correspondences = np.concatenate([self.correspondences, points], axis=1)

    def clear(self) -> None:
        """Forget the frames, boards and correspondences (the L-frame stays)."""
        self.frames.clear()
        self.boards.clear()
        self._wand_cache.clear()
        self.correspondences = np.zeros((len(self.camera_ids), 0, 2))

    # ---------------------------------------------------------------- wand
    def wand_points(self, spacing: np.ndarray) -> np.ndarray:
        """``(C, F, K, 2)`` px: the wand in every view of every collected frame."""
        if self._spacing is None or not np.array_equal(self._spacing, spacing):
            self._wand_cache.clear()
            self._spacing = np.array(spacing)
        C, keys = len(self.camera_ids), list(self.frames)
        out = np.full((C, len(keys), len(spacing), 2), np.nan)
        for f, key in enumerate(keys):
            for c, xy in self.frames[key].items():
                if (key, c) not in self._wand_cache:
                    self._wand_cache[(key, c)] = find_wand(xy, spacing)
                wand = self._wand_cache[(key, c)]
                if wand is not None:
                    out[c, f] = wand
        return out

    def wand_samples(self, spacing: np.ndarray) -> WandSamples:
        """The wand calibrator's observations."""
        return WandSamples(self.wand_points(spacing), self.camera_ids, self.sizes, spacing)

    def wand_counts(self, spacing: np.ndarray) -> tuple[int, list[int]]:
        """Frames with the wand in ≥ 2 cameras, and wand frames per camera."""
        seen = np.all(np.isfinite(self.wand_points(spacing)), axis=(2, 3))  # (C, F)
        return int(np.sum(seen.sum(axis=0) >= 2)), [int(v) for v in seen.sum(axis=1)]

    # ----------------------------------------------------------------- floor
    @property
    def lframe_seen(self) -> int:
        """Cameras that have a view of the L-frame."""
        return sum(v is not None for v in self.lframe)

    def floor_views(self) -> list[np.ndarray | None] | None:
        """The L-frame's views for ``wand_floor.calibrate_wand_floor``, or None (no
        floor) while fewer than :data:`MIN_LFRAME_VIEWS` cameras have one."""
        return list(self.lframe) if self.lframe_seen >= MIN_LFRAME_VIEWS else None

    # ------------------------------------------------------------------ DE
    def de_points(self) -> np.ndarray:
        """``(C, N, 2)`` px: frames where cameras see exactly one blob (a waved
        marker: the paper's correspondences), then the labelled takes' columns."""
        C = len(self.camera_ids)
        cols = []
        for views in self.frames.values():
            col = np.full((C, 2), np.nan)
            for c, xy in views.items():
                if len(xy) == 1:
                    col[c] = xy[0]
            if np.sum(np.isfinite(col[:, 0])) >= 2:
                cols.append(col)
        single = np.stack(cols, axis=1) if cols else np.zeros((C, 0, 2))
        return np.concatenate([single, self.correspondences], axis=1)

    def correspondence_set(self) -> Correspondences:
        """The DE calibrator's observations."""
        return Correspondences(self.de_points(), self.camera_ids, self.sizes)

    # ------------------------------------------------------------ chessboard
    def board_corners(self, camera: int, inner: tuple[int, int]) -> np.ndarray:
        """``(P, 2)`` px: the board corners found in camera ``camera``'s images."""
        found = [find_corners(b, inner) for b in self.boards.get(camera, [])]
        got = [x for x in found if x is not None]
        return np.concatenate(got) if got else np.zeros((0, 2))

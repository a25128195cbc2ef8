"""The labeller stage: names 3D markers with no clicks, from a marker set.

Runs in the capture thread after the reconstruction of each frame set
(:class:`~openmocap_studio.pipeline.capture.FrameSetEngine`). What it does, per
frame set:

1. checks the named markers against the marker set's distance ranges: a marker
   that breaks its tight ranges (a swap, a label that slid onto another marker
   after a stall) loses its name (and its 2D labels);
2. reconstructs the POIs no named marker uses (pipeline/labelling/anonymous.py)
   and tracks them (pipeline/labelling/tracks3d.py);
3. names them: the rigid bodies by their pattern, the rest by growing from the
   named markers — or, with none named yet, from the best-fitting segment
   (pipeline/labelling/fit.py);
4. hands every newly named marker to the 2D trackers as repairs (the same path
   a click takes), so that the 2D tracking and the capture stage's rules carry
   it from the next frame on.

Without a marker set it learns one on the fly from the clicked markers (their
distances while they are named), so that a stall is recovered from, so that a
marker placed again after frames unplaced, whose 2D labels slid onto a neighbour
meanwhile, is not taken back there, and so that two named markers that swapped
points get them back.
"""

from __future__ import annotations

import collections
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any, ClassVar

import numpy as np

from openmocap_studio.errors import InputError
from openmocap_studio.model.calibration import Calibration
from openmocap_studio.model.marker_set import MarkerSet
from openmocap_studio.model.reconstruction import Reconstruction
from openmocap_studio.pipeline.labelling.anonymous import (
    AnonymousPoints,
    AnonymousReconstructor,
    empty_points,
)
from openmocap_studio.pipeline.labelling.fit import (
    Bounds,
    candidate_scores,
    consistency,
    grow,
    kabsch_rms,
    match_group,
    name_costs,
    refine_by_swaps,
)
from openmocap_studio.pipeline.labelling.tracks3d import PointTracks, TrackParams
from openmocap_studio.pipeline.reconstruction.triangulation import CameraArrays
from openmocap_studio.pipeline.reconstruction.view_evidence import Blobs
from openmocap_studio.pipeline.stage import Stage
from openmocap_studio.pipeline.timings import StageTimings
from openmocap_studio.registry import Registry

#: Camera id → ``{name: (x, y) or None}`` (as the capture stage's repairs).
Repairs = dict[str, "tuple[float, float] | None"]

LABELLERS: Registry[AbstractLabeller] = Registry("labeller")

_SOURCE = "labeller"
#: Learning on the fly samples every this many frame sets (distances change slowly):
#: the clicks' own frame set, then those after the first ``_LEARN_AFTER``. The one
#: right after the clicks is left out: no velocity is known there yet (a running
#: foot's labels slid one marker along at it, and its distances, learned, hid the
#: slide from the checks after).
_LEARN_EVERY = 2
_LEARN_AFTER = 2
#: Frame sets between two checks of the named markers' ranges (swaps, confidence).
_CHECK_EVERY = 5
#: Added to a learned distance's spread: the reconstruction's own noise, mm.
_NOISE_MM = 1.0
#: Frame sets after a stall in which what the clicks taught still names markers.
_RECOVERY_FRAMES = 10
#: Frame sets between two searches for names among the same unnamed points.
_RETRY_FRAMES = 10
#: Frame sets between two searches for unnamed markers (outside a stall's recovery).
_SEARCH_EVERY = 10
#: Frame sets from the start in which every one searches for names.
_STARTUP_FRAMES = 100
#: ... or every this many when the capture is behind.
_BEHIND_EXTRA_EVERY = 2
#: Frame sets after a relabel before a gap may cause another.
_COOLDOWN = 100
#: Gaps between the last this many frame sets set the capture's own cadence.
_CADENCE_SETS = 20
#: A gap is a stall only beyond this many times the cadence's mean gap.
_STALL_FACTOR = 3.0
#: A name and a point within this distance are the same marker (mm).
_SAME_POINT_MM = 5.0
#: Frame sets a stall's relabelling waits at most for three cameras' views.
_RELABEL_WAIT = 10
#: Frame sets between two looks for swaps the ranges cannot see.
_SWAP_CHECK_EVERY = 20
#: A name is judged by its distances to this many placed names, those that vary
#: least, and doubted when they are off by more than this (mean squared spreads).
_TELLING = 6
_LOCAL_MISFIT = 25.0
#: Markers whose distances spread at most this much (mm) form a cluster.
_CLUSTER_SD_MM = 6.0
#: A marker placed again whose distances are off what the clicks taught by more
#: spreads than this (RMS) has slid onto a neighbour: it is dropped.
_MISPLACED_SD = 4.0
#: ... judged with the spreads learned from pairs seen this often while both were
#: named (learning every 2nd frame set: 10 frame sets; a toe that merges most of
#: the time has few), and a share of the distance as the spread of pairs seen
#: less (from the clicks' own frame set on: a foot lost at frame 1 of a run came
#: back 131 mm off at frame 3).
_MISPLACED_MIN_COUNT = 5
_FEW_SAMPLES_SPREAD = 0.05
#: A name the clicks' distances give a point must fit them within this many spreads
#: (RMS): a neighbour's point fits 3 (a toe on the next toe's, 38 mm off).
_NAMED_FIT_SD = 2.0
#: Frame sets between two looks for swaps by what the clicks taught, and the fit
#: (total squared spreads) a swap must gain to be undone.
_TAUGHT_SWAP_EVERY = 5
_TAUGHT_SWAP_GAIN = 100.0
#: A blob this many times its camera's median area holds two markers or more.
_MERGED_AREA_RATIO = 1.7


def merged_blobs(area: np.ndarray) -> np.ndarray:
    """``(N,)`` bool: a camera's blobs (``area`` ``(N,)`` px²) of two markers or more:
    over :data:`_MERGED_AREA_RATIO` times the camera's median blob (most blobs are
    one marker each; markers at other depths differ less than that)."""
    if len(area) < 3:
        return np.zeros(len(area), bool)
    return area > _MERGED_AREA_RATIO * float(np.median(area))


@dataclass(frozen=True)
class LabellerParams:
    """Attributes:
    tolerance_px: a view agrees with an anonymous point within this error.
    max_hard_width_mm: a pair whose distance range is at most this wide rejects a
        point on its own (tight: the markers of a segment or a body).
    min_anchors: fewer named markers than this: label from scratch.
    confirm_frames: an anonymous point seen by two cameras only is named once its
        track has been seen this many frame sets in a row.
    relabel_gap_frames: frame sets missed by every camera after which every name
        is in doubt and the frame set is labelled afresh (a stall), when the gap is
        also well beyond the capture's own recent cadence (:func:`is_stall`).
    learn_frames: samples (every second frame set) of two clicked markers seen
        together before their distance is used (learning on the fly).
    learn_max_std_mm: a learned pair spreading more than this is not tight.
    learn_margin_mm: slack added round a learned range.
    """

    tolerance_px: float = 2.0
    max_hard_width_mm: float = 60.0
    min_anchors: int = 3
    confirm_frames: int = 2
    relabel_gap_frames: int = 3
    learn_frames: int = 10
    learn_max_std_mm: float = 6.0
    learn_margin_mm: float = 8.0

    def __post_init__(self) -> None:
        for name in ("tolerance_px", "max_hard_width_mm", "learn_max_std_mm", "learn_margin_mm"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise InputError(f"{name} must be a positive number, got {value!r}", _SOURCE)
        for name in ("min_anchors", "confirm_frames", "learn_frames", "relabel_gap_frames"):
            value = getattr(self, name)
            if isinstance(value, bool) or int(value) != value or value < 1:
                raise InputError(f"{name} must be a whole number ≥ 1, got {value!r}", _SOURCE)


@dataclass(frozen=True)
class LabellingResult:
    """What the labeller did to one frame set.

    Attributes:
        reconstruction: the frame set's markers, with those named now placed and
            those found mislabelled removed.
        repairs: camera id → ``{name: (x, y) px or None}`` for the 2D trackers.
        unlabelled: ``(U, 3)`` float64 mm, the points no name fits (shown grey).
        confidence: ``(M,)`` float64 in [0, 1] per session name: the share of its
            tight ranges to the other named markers it keeps (0 when not placed).
        named: the names placed by the labeller this frame set.
        dropped: the names it took away (mislabelled).
    """

    reconstruction: Reconstruction
    repairs: dict[str, Repairs] = field(default_factory=dict)
    unlabelled: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    confidence: np.ndarray = field(default_factory=lambda: np.zeros(0))
    named: tuple[str, ...] = ()
    dropped: tuple[str, ...] = ()


class AbstractLabeller(Stage):
    """Names 3D markers (see the module docstring); chosen by name in
    :data:`LABELLERS`."""

    Params: ClassVar[type] = LabellerParams

    def __init__(
        self,
        calibration: Calibration,
        names: Sequence[str],
        marker_set: MarkerSet | None = None,
        params: Any = None,
        **overrides: Any,
    ) -> None:
        super().__init__(params, **overrides)
        self.calibration = calibration
        self.marker_set = marker_set
        self.timings = StageTimings()
        #: Set by a live capture that is behind its cameras: skip what can wait.
        self.behind = False
        #: Set by a free-running (live) capture: the checks and searches come at a
        #: cadence that bounds their cost. Offline and in lockstep every frame set
        #: is checked and searched (bench_labelling: Vicon C3D 7/5 -> 0/0 and the
        #: Hamner run with markers vanishing 18 -> 6 marker-frames > 30 mm).
        self.realtime = False
        #: False where nobody sees the grey unlabelled points and the confidences
        #: (offline ``process``): with no marker set, the searches and checks that
        #: only feed them (names come from the clicks between stalls) are skipped.
        self.watched = True
        self.set_names(names)

    def set_names(self, names: Sequence[str]) -> None:
        self.names = tuple(names)

    def set_marker_set(self, marker_set: MarkerSet | None) -> None:
        self.marker_set = marker_set
        self.set_names(self.names)

    def label(
        self,
        rec: Reconstruction,
        pois_px: Sequence[np.ndarray],
        held: Sequence[np.ndarray],
        pois_area: Sequence[np.ndarray] | None = None,
    ) -> LabellingResult:
        """Name the markers of one frame set: ``rec`` the capture stage's result,
        ``pois_px[c]`` ``(N_c, 2)`` px every POI of camera c (the calibration's
        order), ``held[c]`` ``(N_c,)`` bool the POI went into a named marker,
        ``pois_area[c]`` ``(N_c,)`` px² their blob areas (None: not known)."""
        raise NotImplementedError

    def continue_from(self, other: AbstractLabeller) -> None:
        """Start from what ``other`` learned on another pass over the same take (the
        backward pass from the labels' frame, before the forward one)."""


@LABELLERS.register("none")
class NoLabeller(AbstractLabeller):
    """Names come from clicks (or a labels file) only: the paper's way."""

    def label(
        self,
        rec: Reconstruction,
        pois_px: Sequence[np.ndarray],
        held: Sequence[np.ndarray],
        pois_area: Sequence[np.ndarray] | None = None,
    ) -> LabellingResult:
        return LabellingResult(rec, confidence=rec.valid.astype(np.float64))


class _PairStats:
    """Running statistics of every named pair's distance (learning on the fly)."""

    def __init__(self, n: int) -> None:
        self.count = np.zeros((n, n))
        self.total = np.zeros((n, n))
        self.total_sq = np.zeros((n, n))
        self.min = np.full((n, n), np.inf)
        self.max = np.full((n, n), -np.inf)
        self.reference = np.full((n, 3), np.nan)
        self._reference_count = 0

    def add(self, xyz: np.ndarray, ok: np.ndarray) -> None:
        """One frame set's named markers ``xyz`` ``(M, 3)`` mm, ``ok`` ``(M,)`` placed."""
        if ok.sum() < 2:
            return
        p = np.where(ok[:, None], xyz, np.nan)
        d = np.linalg.norm(p[:, None] - p[None], axis=2)  # (M, M), NaN for the unplaced
        seen = np.isfinite(d)
        d0 = np.where(seen, d, 0.0)
        self.count += seen
        self.total += d0
        self.total_sq += d0 * d0
        np.fmin(self.min, d, out=self.min)  # fmin/fmax skip the NaNs
        np.fmax(self.max, d, out=self.max)
        n_ok = int(ok.sum())
        if n_ok > self._reference_count:
            self._reference_count = n_ok
            self.reference = p

    def take_over(self, other: _PairStats, names: Sequence[str], mine: Sequence[str]) -> None:
        """Start from ``other``'s statistics (its markers ``names``, ours ``mine``),
        for the pairs both know."""
        src = np.array([names.index(x) if x in names else -1 for x in mine], np.int64)
        have = np.flatnonzero(src >= 0)
        for name in ("count", "total", "total_sq", "min", "max"):
            getattr(self, name)[np.ix_(have, have)] = getattr(other, name)[
                np.ix_(src[have], src[have])
            ]

    def ranges(
        self, min_count: int, max_std: float, margin: float
    ) -> tuple[np.ndarray, np.ndarray]:
        n = np.maximum(self.count, 1)
        mean = self.total / n
        std = np.sqrt(np.maximum(self.total_sq / n - mean * mean, 0.0))
        good = (self.count >= min_count) & (std <= max_std)
        slack = margin + 3 * std
        lo = np.where(good, np.maximum(self.min - slack, 0.0), np.nan)
        hi = np.where(good, self.max + slack, np.nan)
        return lo, hi


def is_stall(gap: int, recent: Sequence[int], min_gap: int) -> bool:
    """A gap of ``gap`` frames (index steps) since the last frame set is a stall,
    every name in doubt, when it is over ``min_gap`` and over _STALL_FACTOR times
    the mean of the ``recent`` gaps: a capture that steadily gets every 4th frame (a
    slow machine, a take thinned out) tracks at its own cadence, and relabelling
    each of its frame sets as a stall misnamed a third of the markers."""
    if gap <= min_gap:
        return False
    return not recent or gap > _STALL_FACTOR * (sum(recent) / len(recent))


@LABELLERS.register("marker-set")
class MarkerSetLabeller(AbstractLabeller):
    """Fits the marker set (or what the clicks taught it) to the 3D points; see the
    module docstring."""

    def set_names(self, names: Sequence[str]) -> None:
        ms = self.marker_set
        merged = list(dict.fromkeys([*names, *(ms.names if ms is not None else ())]))
        old = getattr(self, "names", ())
        self.names = tuple(merged)
        self._slot = {n: i for i, n in enumerate(self.names)}
        n = len(self.names)
        arrays = CameraArrays(self.calibration.cameras)
        self._arrays = arrays
        self._anonymous = AnonymousReconstructor(arrays, tolerance_px=self.params.tolerance_px)
        self._tracks = PointTracks(TrackParams())
        stats = _PairStats(n)
        if old and hasattr(self, "_stats"):
            stats.take_over(self._stats, old, self.names)
        self._stats = stats
        # The marker set's ranges and reference pose, in session slots.
        self._set_lo = np.full((n, n), np.nan)
        self._set_hi = np.full((n, n), np.nan)
        self._reference = np.full((n, 3), np.nan)
        self._mean = np.full((n, n), np.nan)
        self._sd = np.full((n, n), np.nan)
        self._bodies: list[tuple[str, np.ndarray, np.ndarray]] = []
        self._segments: list[np.ndarray] = []
        if ms is not None:
            lo, hi = ms.distance_bounds()
            idx = np.array([self._slot[x] for x in ms.names], np.int64)
            self._set_lo[np.ix_(idx, idx)] = lo
            self._set_hi[np.ix_(idx, idx)] = hi
            self._reference[idx] = ms.positions
            for st in ms.distances:  # the usual distance and its spread
                if st.a in self._slot and st.b in self._slot:
                    i, j = self._slot[st.a], self._slot[st.b]
                    self._mean[i, j] = self._mean[j, i] = st.mean
                    self._sd[i, j] = self._sd[j, i] = st.std + _NOISE_MM
            for seg in ms.segments:
                slots = np.array([self._slot[x] for x in seg.markers], np.int64)
                if seg.rigid:
                    self._bodies.append((seg.name, slots, ms.body_positions(seg)))
                elif len(slots) >= 3:
                    self._segments.append(slots)
        self._segments.sort(key=len, reverse=True)
        self._bounds_cache: Bounds | None = None
        self._bounds_age = 0
        self._frames = 0
        self._last_index: int | None = None
        self._gaps: collections.deque[int] = collections.deque(maxlen=_CADENCE_SETS)
        self._recovering_until = -1
        self._tried: set[int] = set()
        self._pending = False
        self._cluster_cache: list[np.ndarray] | None = None
        self._set_names = (
            np.array([self._slot[x] for x in ms.names], np.int64)
            if ms is not None
            else np.zeros(0, np.int64)
        )
        self._unlabelled = np.zeros((0, 3))
        self._was_placed = np.zeros(n, bool)  # at the last frame set
        self._ever_placed = np.zeros(n, bool)
        self._relabelled_at = -(10**9)
        self._relabel_due_since: int | None = None  # a stall's relabelling waits for views
        self._behind_at = -(10**9)
        self._tried_at = -_RETRY_FRAMES
        self._confidence: tuple[np.ndarray, np.ndarray] = (np.zeros(0, np.int64), np.zeros(0))

    def continue_from(self, other: AbstractLabeller) -> None:
        if isinstance(other, MarkerSetLabeller) and self.marker_set is None:
            # What the clicks taught: distances hold both ways in time.
            self._stats.take_over(other._stats, list(other.names), self.names)
            self._bounds_cache = None

    def _slots_of(self, names: tuple[str, ...]) -> np.ndarray:
        """``(N,)`` int64: the slot of each name, -1 if not one of ours (cached: the
        reconstruction's names are the same every frame set)."""
        if getattr(self, "_slots_key", None) != names:
            self._slots_key = names
            self._slots_value = np.array([self._slot.get(n, -1) for n in names], np.int64)
        return self._slots_value

    # ------------------------------------------------------------------ ranges
    def bounds(self) -> Bounds:
        """The distance ranges in use: the marker set's, and where it says nothing,
        those learned from the named markers so far."""
        if self._bounds_cache is None or self._bounds_age >= 25:
            p = self.params
            lo, hi = self._stats.ranges(p.learn_frames, p.learn_max_std_mm, p.learn_margin_mm)
            known = np.isfinite(self._set_lo)
            lo = np.where(known, self._set_lo, lo)
            hi = np.where(known, self._set_hi, hi)
            np.fill_diagonal(lo, np.nan)
            np.fill_diagonal(hi, np.nan)
            self._bounds_cache = Bounds.from_ranges(lo, hi, p.max_hard_width_mm)
            self._bounds_age = 0
        self._bounds_age += 1
        return self._bounds_cache

    def reference_pose(self) -> np.ndarray:
        """``(M, 3)`` mm: the marker set's reference pose, else the learned one."""
        if np.isfinite(self._reference).all(axis=1).sum() >= 3:
            return self._reference
        return self._stats.reference

    # ------------------------------------------------------------------- label
    def label(
        self,
        rec: Reconstruction,
        pois_px: Sequence[np.ndarray],
        held: Sequence[np.ndarray],
        pois_area: Sequence[np.ndarray] | None = None,
    ) -> LabellingResult:
        with self.timings.measure("label"):
            return self._label(rec, pois_px, held, pois_area)

    def _label(
        self,
        rec: Reconstruction,
        pois_px: Sequence[np.ndarray],
        held: Sequence[np.ndarray],
        pois_area: Sequence[np.ndarray] | None = None,
    ) -> LabellingResult:
        p = self.params
        slot_of_rec = self._slots_of(rec.names)
        n = len(self.names)
        xyz = np.full((n, 3), np.nan)
        have = slot_of_rec >= 0
        xyz[slot_of_rec[have]] = rec.xyz[have]
        valid = np.isfinite(xyz).all(axis=1)
        bounds = self.bounds()
        ids = self.calibration.ids
        repairs: dict[str, Repairs] = {}

        # 1. Named markers that break their tight ranges lose their names. After a
        # stall (every camera lost frames) or when many break at once, every name
        # is in doubt: the frame set is labelled afresh.
        dropped: list[str] = []
        slots = np.flatnonzero(valid)
        confidence = np.zeros(n)
        gap = rec.index - self._last_index if self._last_index is not None else 1
        self._last_index = rec.index
        # What the clicks taught (no marker set) is trusted around a stall only: in
        # between, the clicks' own path runs as it always did (its ranges come from
        # a few seconds of motion; the next motion may stretch them) — but for a
        # marker placed again, which is dropped when it clearly does not fit.
        taught_only = self.marker_set is None
        stalled = is_stall(gap, self._gaps, p.relabel_gap_frames)
        self._gaps.append(gap)
        # After a stall the frame set is labelled afresh — not again within a
        # second, and not after frames the capture left out itself (a machine that
        # cannot keep up leaves gaps too: relabelling each would only deepen them).
        if self.behind:
            self._behind_at = rec.index
        # A gap right after the capture was behind is frames it left out itself (an
        # overload, the cameras went on): the names are checked, not relabelled.
        overload = rec.index - self._behind_at <= _COOLDOWN
        if stalled and not overload and rec.index - self._relabelled_at >= _COOLDOWN:
            self._relabel_due_since = rec.index
        # Labelled afresh from three views or more where the rig has them: two views
        # cannot tell a ghost from a marker (a walker back in two of four cameras
        # first was named wrong, for good). Until the others are back (a few frame
        # sets at most), every name is in doubt: none is given.
        awaiting_views = (
            self._relabel_due_since is not None
            and rec.index - self._relabel_due_since < _RELABEL_WAIT
            and sum(len(px) > 0 for px in pois_px) < min(3, len(ids))
        )
        relabel = self._relabel_due_since is not None and not awaiting_views
        if relabel:
            self._relabelled_at = rec.index
            self._relabel_due_since = None
        if stalled and not overload and not relabel and not taught_only:
            self._recovering_until = rec.index + _RECOVERY_FRAMES
        recovering = relabel or rec.index <= self._recovering_until
        # The per-frame cost stays small: the range checks every 5th frame set, the
        # search for unnamed markers every 10th, every frame set around a stall.
        # Live, the cadence bounds the cost; offline every frame set (0) — but what
        # the clicks taught is used around stalls only: its searches keep the cadence.
        every = self._frames if self.realtime or taught_only else 0
        check = recovering or every % _CHECK_EVERY == 0
        # ... and every frame set while unnamed points wait for names that are missing.
        # (every frame set in the first second too while names are missing: a
        # subject is named at the start; once it is, those searches only cost)
        missing = valid[self._set_names].sum() < len(self._set_names)
        # (What the clicks taught names nothing between stalls: no start-up searches.)
        starting = self._frames < _STARTUP_FRAMES and missing
        search = recovering or starting or self._pending or every % _SEARCH_EVERY == 0
        # What the clicks taught looks, now and then, for named markers every
        # tracker lost (a toe merged with the next one for good): they come back
        # where a point of three views fits their distances within 2 spreads.
        retry_lost = (
            taught_only
            and not recovering
            and len(ids) >= 3  # with two cameras a ghost fits as well as a marker
            and every % _SEARCH_EVERY == 0
            and bool(np.any(~valid & self._ever_placed))
        )
        if retry_lost:
            search = True
        if taught_only and not recovering and not self.watched and not retry_lost:
            # Outside a stall's recovery what the clicks taught names nothing and
            # drops nothing: its checks give confidences, its searches grey points
            # and 3D tracks that the next relabelling starts afresh.
            check = search = False
        if self.behind and not recovering:
            # The capture is behind the cameras: the extra searches (every frame set
            # at the start or while points wait for names) come every 2nd. The regular
            # checks and searches go on: the frame sets it gets are further apart,
            # so names break more often (skipping the checks when behind left 16
            # misnamed marker-frames, and 8 % unnamed, in a capture of every 5th
            # frame set), and nothing else names a marker still unnamed.
            extra = (starting or self._pending) and self._frames % _BEHIND_EXTRA_EVERY == 0
            search = missing and (extra or self._frames % _SEARCH_EVERY == 0)
        bad = np.zeros(0, np.int64)
        # Markers placed again after frame sets unplaced: their 2D labels may have
        # slid onto a neighbour meanwhile (a toe's, through its merge with the next).
        back = valid & ~self._was_placed & self._ever_placed
        self._ever_placed |= valid
        self._was_placed = valid.copy()
        if len(slots) >= 2 and check:
            broken, hard = consistency(bounds, slots, xyz[slots])
            confidence[slots] = np.where(hard > 0, 1.0 - broken / np.maximum(hard, 1), 0.5)
            self._confidence = (slots, confidence[slots].copy())
            bad = slots[(broken >= 2) & (2 * broken > hard)]
            if taught_only and not recovering:
                bad = bad[:0]
            # Many at once: a marker set can say who is who again; what the clicks
            # taught (bones of a symmetric body) may not tell left from right.
            relabel |= not (taught_only or awaiting_views) and len(bad) >= max(3, len(slots) // 10)
        elif len(slots) >= 2:  # between checks: the last one's, for the markers still placed
            last_slots, last_conf = self._confidence
            keep = valid[last_slots]
            confidence[last_slots[keep]] = last_conf[keep]
        elif len(slots):
            confidence[slots] = 0.5
        # Placed again and fitting only doubtfully: moved if a free point fits clearly
        # better (searched for this frame set).
        doubtful: dict[int, float] = {}
        if taught_only and back.any() and len(slots) >= 2:
            returned = np.flatnonzero(back)
            misfit = self._misfits(xyz, valid, returned)
            misplaced = returned[misfit > _MISPLACED_SD]
            doubtful = {
                int(s): float(m)
                for s, m in zip(returned, misfit, strict=True)
                if _NAMED_FIT_SD < m <= _MISPLACED_SD
            }
            search |= bool(doubtful)
            bad = np.union1d(bad, misplaced)
            if len(misplaced) and len(ids) >= 3:
                # Searched for at once, as after a stall; with two cameras every
                # point is two views and a ghost fits as well as a marker.
                self._recovering_until = rec.index + _RECOVERY_FRAMES
        if awaiting_views:
            bad = np.flatnonzero(valid)
            check = search = False
        if len(bad) and not relabel:
            dropped = [self.names[s] for s in bad]
            valid[bad] = False
            xyz[bad] = np.nan
            confidence[bad] = 0.0
        # Swaps the ranges cannot see (markers close together keep alike distances
        # to each other): every named marker's distances to all the others, now and
        # then, and a swap undone where it fits clearly better.
        swapped: dict[int, np.ndarray] = {}
        if (
            not taught_only
            and not relabel
            and not self.behind
            and (recovering or every % _SWAP_CHECK_EVERY == 0)
            and np.isfinite(self._mean).any()
        ):
            swapped = self._undo_swaps(xyz, valid)
            for s_, new_xyz in swapped.items():
                xyz[s_] = new_xyz
                valid[s_] = bool(np.isfinite(new_xyz).all())
        elif (
            taught_only
            and not relabel
            and not self.behind
            and len(slots) >= 3
            and every % _TAUGHT_SWAP_EVERY == 0
        ):
            swapped = self._swap_back(xyz, valid)
            for s_, new_xyz in swapped.items():
                xyz[s_] = new_xyz
        doubted = np.zeros(n, bool)
        if relabel and np.any(valid):
            doubted = valid.copy()
            valid[:] = False
            held = [np.zeros(len(h), bool) for h in held]
            self._tracks = PointTracks(self._tracks.params)
        self._frames += 1
        # Learning on the fly is for the clicks (a marker set knows its distances).
        first = self._frames == 1  # the clicks' own frame set: the surest distances
        if (
            taught_only
            and (first or (self._frames > _LEARN_AFTER and self._frames % _LEARN_EVERY == 0))
            and not dropped
            and not relabel
        ):
            self._stats.add(xyz, valid)

        # 2. The POIs left over: views of named markers that their 3D point did not
        # use go back to them; the rest, in 3D.
        free_mask = [~np.asarray(h, bool) for h in held]
        if search and any(f.any() for f in free_mask) and not taught_only:
            self._attach_views(rec, slot_of_rec, valid, pois_px, free_mask, repairs)
        free = [np.asarray(px)[f] for px, f in zip(pois_px, free_mask, strict=True)]
        if search:
            seeds = self._tracks.predict(rec.index) if len(self._tracks) else None
            # Every blob, named or not, is evidence for or against a point.
            blobs = merged = None
            if pois_area is not None:
                blobs = [
                    Blobs(np.asarray(px), np.asarray(a))
                    for px, a in zip(pois_px, pois_area, strict=True)
                ]
                merged = [
                    np.where(merged_blobs(b.area), np.sqrt(b.area / np.pi), np.nan)[f]
                    for b, f in zip(blobs, free_mask, strict=True)
                ]
            points = self._anonymous.reconstruct(free, seeds, blobs=blobs, merged=merged)
        else:
            points = empty_points(len(free))
        if search and (len(points) or len(self._tracks)):
            track_ids = self._tracks.update(points.xyz, rec.index)
            hits = self._tracks.hits_of(track_ids)
        else:
            track_ids = hits = np.zeros(0, np.int64)
        usable = (points.n_views >= 3) | (hits >= p.confirm_frames)
        if retry_lost:
            usable = points.n_views >= 3  # its tracks see every 10th frame set only

        # 3. Names for them.
        named: dict[int, int] = {}  # slot → point
        wanted = np.flatnonzero(~valid)
        if relabel:
            usable = points.n_views >= 2  # no track history to wait for
        if relabel:
            self._recovering_until = rec.index + _RECOVERY_FRAMES
            recovering = True
        # Try again only with points not tried yet, or now and then (a marker hidden
        # for a while would make every frame set search for it).
        usable_ids = set(track_ids[usable].tolist()) if len(points) else set()
        fresh = bool(usable_ids - self._tried) or self._frames - self._tried_at >= _RETRY_FRAMES
        if search:
            # The next frame set searches too only while something new waits: a
            # point not confirmed yet (its track needs searches in a row), or one
            # not tried; points tried in vain wait for the next regular search.
            waiting = (len(points) > 0) & ~usable
            self._pending = (
                bool(len(wanted))
                and not taught_only
                and (bool(np.any(waiting)) or bool(usable_ids - self._tried))
            )
        if (
            len(wanted)
            and np.any(usable)
            and (recovering or not taught_only or retry_lost)
            and (fresh or relabel)
        ):
            self._tried, self._tried_at = usable_ids, self._frames
            # A fresh labelling weighs the names held before it (where they still
            # sit on a point) against what it finds: a symmetric body whose seed
            # segment has a marker hidden fits only mirrored, and continuity is
            # then the better guess (the demo walker was named left for right).
            prior = None
            if relabel:  # (not the names that break their ranges)
                keep_prior = doubted.copy()
                keep_prior[bad] = False
                prior = np.where(keep_prior[:, None], xyz, np.nan)
            named = self._name_points(bounds, xyz, valid, wanted, points, usable, prior)
            if taught_only and named and not relabel:
                named = self._fitting(named, points, xyz, valid)
        doubtful = {s: m for s, m in doubtful.items() if valid[s] and s not in named}
        if doubtful and len(points) and not relabel:
            moved = self._moved_to_better(doubtful, named, points, usable, xyz, valid)
            for s in moved:
                dropped.append(self.names[s])  # off its point, named on the better one
            named.update(moved)
        if np.any(doubted):
            dropped = self._settle_doubted(bounds, xyz, doubted, named, points)
            confidence[doubted] = 0.0
            named = {
                s: q for s, q in named.items() if not (doubted[s] and _same(xyz[s], points.xyz[q]))
            }

        # A cluster of markers left part-named while as many unnamed points wait
        # beside it may have been named shifted (a foot's markers each on a
        # neighbour's point: distances alone cannot tell): name it again as a
        # whole, preferring the placement that names every one of them.
        if search and not taught_only and not relabel and len(points):
            for s_, point in self._rematch_clusters(bounds, xyz, valid, named, points, usable):
                if np.isfinite(point).all():
                    swapped[s_] = point
                    xyz[s_] = point
                    valid[s_] = True

        # 4. Into the reconstruction and the 2D trackers.
        if swapped:
            rec = self._apply_swaps(rec, swapped, repairs)
        if named or dropped:
            rec = self._apply(rec, dropped, named, points, free, repairs)
            for name in dropped:
                for cam_id in ids:  # a name found again this frame set keeps its place
                    repairs.setdefault(cam_id, {}).setdefault(name, None)
            confidence[list(named)] = 1.0
        keep = np.ones(len(points), bool)
        keep[list(named.values())] = False
        if search:
            unlabelled = points.xyz[keep & usable]
            self._unlabelled = unlabelled
        else:  # between searches: the last search's points (the view would blink)
            unlabelled = self._unlabelled
        return LabellingResult(
            rec,
            repairs,
            unlabelled,
            confidence,
            tuple(self.names[s] for s in [*named, *swapped]),
            tuple(dropped),
        )

    def _clusters(self) -> list[np.ndarray]:
        """Groups of markers that keep their distances closely (learned spread at
        most :data:`_CLUSTER_SD_MM`), 3 or more: a foot, a thigh cluster."""
        if self._cluster_cache is None:
            tight = np.isfinite(self._sd) & (self._sd <= _CLUSTER_SD_MM)
            np.fill_diagonal(tight, True)
            # Connected components of the tight graph.
            label = -np.ones(len(tight), np.int64)
            groups = []
            for start in range(len(tight)):
                if label[start] >= 0:
                    continue
                stack, members = [start], []
                label[start] = start
                while stack:
                    k = stack.pop()
                    members.append(k)
                    for j in np.flatnonzero(tight[k] & (label < 0)):
                        label[j] = start
                        stack.append(int(j))
                if 3 <= len(members) <= 8:
                    groups.append(np.array(sorted(members), np.int64))
            self._cluster_cache = groups
        return self._cluster_cache

    def _rematch_clusters(
        self,
        bounds: Bounds,
        xyz: np.ndarray,
        valid: np.ndarray,
        named: dict[int, int],
        points: AnonymousPoints,
        usable: np.ndarray,
    ) -> list[tuple[int, np.ndarray]]:
        """``[(slot, point)]``: a better placement of a part-named cluster over its
        points and the unnamed points near it (one that names more of it)."""
        if not np.isfinite(self._sd).any():
            return []
        taken = set(named.values())
        free = [q for q in range(len(points)) if q not in taken and usable[q]]
        if not free:
            return []
        out: list[tuple[int, np.ndarray]] = []
        for group in self._clusters():
            have = group[valid[group]]
            missing = len(group) - len(have)
            if not len(have) or not missing:
                continue
            centre = xyz[have].mean(axis=0)
            reach = float(np.nanmax(self._mean[np.ix_(group, group)])) + 30.0
            near = [q for q in free if np.linalg.norm(points.xyz[q] - centre) <= reach]
            if len(near) < missing:
                continue
            region = np.vstack([xyz[have], points.xyz[near]])
            matches = match_group(bounds, group, region, limit=64, max_steps=5000)
            if not matches:
                continue
            # The whole cluster placed: the one that fits its learned distances best.
            costs = []
            for m in matches:
                assign = {int(s_): int(q) for s_, q in zip(group, m, strict=True)}
                costs.append(sum(name_costs(self._mean, self._sd, assign, region).values()))
            best = matches[int(np.argmin(costs))]
            for s_, q in zip(group, best, strict=True):
                out.append((int(s_), region[q]))
            self._pending = True
        return out

    def _undo_swaps(self, xyz: np.ndarray, valid: np.ndarray) -> dict[int, np.ndarray]:
        """``{slot: NaN}`` for the named markers :func:`refine_by_swaps` would move or
        drop (their names are searched for again)."""
        slots = np.flatnonzero(valid)
        if len(slots) < 3:
            return {}
        start = {int(s_): k for k, s_ in enumerate(slots)}
        refined = refine_by_swaps(self._mean, self._sd, start, xyz[slots])
        # A name its neighbours disown (on a neighbour's point, say) is in doubt too.
        local = name_costs(self._mean, self._sd, start, xyz[slots], telling=_TELLING)
        refined = {s_: k for s_, k in refined.items() if local.get(s_, 0.0) <= _LOCAL_MISFIT}
        # The names a swap would move, and those that fit none of the others, are in
        # doubt: they lose their points (NaN) and are named again by the search,
        # which sees every point (a swap may be one step of a longer cycle, through
        # a point no name holds).
        doubt = [s_ for s_ in start if refined.get(s_, -1) != start[s_]]
        if doubt:
            self._pending = True
            self._tried = set()  # search for them at once, among every point
        return {s_: np.full(3, np.nan) for s_ in doubt}

    def _swap_back(self, xyz: np.ndarray, valid: np.ndarray) -> dict[int, np.ndarray]:
        """``{slot: its right point}`` for named markers that swapped points with each
        other, by what the clicks taught (:func:`refine_by_swaps` over the learned
        distances of the pairs that kept them, a segment's, a swap taken only where
        it fits by far better: a swap breaks several of them by many spreads at
        once). A pure exchange of points: no name is dropped (between stalls, what
        the clicks taught names nothing)."""
        slots = np.flatnonzero(valid)
        mean, sd = self._taught_moments()
        # Only the pairs that kept their distance (a segment's markers): the others'
        # spreads over a second or two of motion say little of the next (the two
        # heels of a walk, 55 frame sets in, looked swapped by them).
        tight = sd <= _CLUSTER_SD_MM
        mean, sd = np.where(tight, mean, np.nan), np.where(tight, sd, np.nan)
        start = {int(s_): k for k, s_ in enumerate(slots)}
        refined = refine_by_swaps(
            mean, sd, start, xyz[slots], min_gain=_TAUGHT_SWAP_GAIN, max_misfit=np.inf
        )
        return {s_: xyz[slots[k]].copy() for s_, k in refined.items() if k != start[s_]}

    def _apply_swaps(
        self, rec: Reconstruction, swapped: dict[int, np.ndarray], repairs: dict[str, Repairs]
    ) -> Reconstruction:
        """``rec`` with the swapped names at their right points; every camera's label
        moved there (the tracker takes the POI nearest the point's projection)."""
        xyz = rec.xyz.copy()
        where = {n_: m for m, n_ in enumerate(rec.names)}
        projected = self._arrays.project(np.array(list(swapped.values())))  # (C, S, 2)
        ids = self.calibration.ids
        used = rec.used.copy()
        for k, (s_, point) in enumerate(swapped.items()):
            name = self.names[s_]
            xyz[where[name]] = point
            if not np.isfinite(point).all():
                used[where[name]] = False
                for cam_id in ids:
                    repairs.setdefault(cam_id, {})[name] = None
                continue
            for c, cam_id in enumerate(ids):
                px = projected[c, k]
                if np.isfinite(px).all() and self.calibration.cameras[c].in_image(px[None])[0]:
                    repairs.setdefault(cam_id, {})[name] = (float(px[0]), float(px[1]))
        valid = np.isfinite(xyz).all(axis=1)
        return replace(
            rec,
            xyz=xyz,
            used=used,
            residual_px=np.where(valid, rec.residual_px, np.nan),
        )

    def _settle_doubted(
        self,
        bounds: Bounds,
        xyz: np.ndarray,
        doubted: np.ndarray,
        named: dict[int, int],
        points: AnonymousPoints,
    ) -> list[str]:
        """After a fresh labelling: the names it did not place keep their old point
        when that fits every range to the freshly named markers and no fresh name
        sits there; the others are dropped. Returns the dropped names."""
        anchors = np.array(list(named), np.int64)
        anchor_xyz = points.xyz[[named[a] for a in anchors]] if len(anchors) else np.zeros((0, 3))
        dropped: list[str] = []
        for s in np.flatnonzero(doubted):
            if s in named:
                continue
            # What the clicks taught knows few pairs: a name it cannot judge stays.
            taught_only = self.marker_set is None
            keep = len(anchors) >= self.params.min_anchors or taught_only
            if len(anchors):
                feasible, support, violations = candidate_scores(
                    bounds, anchors, anchor_xyz, np.array([s]), xyz[s][None]
                )
                near = np.linalg.norm(anchor_xyz - xyz[s], axis=1) < _SAME_POINT_MM
                enough = support[0, 0] >= 2 or taught_only
                keep &= bool(feasible[0, 0] and violations[0, 0] == 0 and enough)
                keep &= not near.any()
            if not keep:
                dropped.append(self.names[s])
        return dropped

    def _attach_views(
        self,
        rec: Reconstruction,
        slot_of_rec: np.ndarray,
        valid: np.ndarray,
        pois_px: Sequence[np.ndarray],
        free_mask: list[np.ndarray],
        repairs: dict[str, Repairs],
    ) -> int:
        """Free POIs where a named marker projects, in a camera its 3D point did not
        use, go to that marker (a repair: its 2D label there from the next frame);
        they are taken out of ``free_mask``. Returns how many."""
        rows = np.flatnonzero(rec.valid & (slot_of_rec >= 0))
        rows = rows[valid[slot_of_rec[rows]]]
        if not len(rows):
            return 0
        projected = self._arrays.project(rec.xyz[rows])  # (C, R, 2)
        tol = self.params.tolerance_px
        ids = self.calibration.ids
        count = 0
        for c, (px, f) in enumerate(zip(pois_px, free_mask, strict=True)):
            k = np.flatnonzero(f)
            if not len(k):
                continue
            d = np.linalg.norm(projected[c][:, None, :] - px[k][None, :, :], axis=2)  # (R, K)
            d[rec.used[rows, c]] = np.inf
            d[~np.isfinite(d)] = np.inf
            near = d < tol
            # One POI per marker and one marker per POI, both unambiguous.
            ok = (near.sum(axis=1) == 1)[:, None] & (near.sum(axis=0) == 1)[None, :] & near
            for r, j in zip(*np.nonzero(ok), strict=True):
                name = rec.names[rows[r]]
                xy = px[k[j]]
                repairs.setdefault(ids[c], {})[name] = (float(xy[0]), float(xy[1]))
                f[k[j]] = False
                count += 1
        return count

    def _name_points(
        self,
        bounds: Bounds,
        xyz: np.ndarray,
        valid: np.ndarray,
        wanted: np.ndarray,
        points: AnonymousPoints,
        usable: np.ndarray,
        prior: np.ndarray | None = None,
    ) -> dict[int, int]:
        """``{slot: point index}`` for wanted names among the usable points.
        ``prior``: ``(n, 3)`` mm where each name was before a fresh labelling (NaN:
        nowhere); a fresh labelling keeps those names on the points still there
        unless it finds a solution that names more or fits the reference better."""
        cand = np.flatnonzero(usable)
        anchors = np.flatnonzero(valid)
        # One array of every point: the named markers first, then the candidates.
        all_xyz = np.concatenate([xyz[anchors], points.xyz[cand]])
        start = {int(s): i for i, s in enumerate(anchors)}
        offset = len(anchors)
        assignment = dict(start)
        # Rigid bodies by their own pattern (each on its own).
        for _, slots, body in self._bodies:
            if valid[slots].all():
                continue
            found = self._find_body(bounds, slots, body, all_xyz, set(assignment.values()))
            if found is not None:
                for s, q in zip(slots, found, strict=True):
                    if int(s) not in assignment:
                        assignment[int(s)] = int(q)
        if len(assignment) < self.params.min_anchors:
            before = dict(assignment)
            if prior is not None and len(cand):
                # Each earlier name on the candidate its point is.
                cand_xyz = points.xyz[cand]
                for s in np.flatnonzero(np.isfinite(prior).all(axis=1)):
                    if int(s) in before:
                        continue
                    d = np.linalg.norm(cand_xyz - prior[s], axis=1)
                    q = int(np.argmin(d))
                    if d[q] < _SAME_POINT_MM and offset + q not in before.values():
                        before[int(s)] = offset + q
            assignment = self._from_scratch(bounds, all_xyz, assignment, before)
        wanted_list = [int(w) for w in wanted]
        assignment = grow(bounds, assignment, all_xyz, wanted_list, stats=self._grow_stats())
        # Groups nobody is named in yet (a foot that came into view): match each as
        # a whole among the points that fit the named markers, then grow again.
        for group in self._seed_groups(bounds):
            missing = np.array([s for s in group if s not in assignment], np.int64)
            if len(missing) < 3 or len(missing) < len(group) - 1:
                continue
            found = self._match_segment(bounds, missing, all_xyz, assignment)
            if found:
                assignment.update(found)
                assignment = grow(
                    bounds, assignment, all_xyz, wanted_list, stats=self._grow_stats()
                )
        # With what the clicks taught, two or more of a named group still unnamed (a
        # shank's upper and rear markers: each fits the other's point as well, so grow
        # names neither): matched together, their distances to the named ones telling
        # the ways apart. (A marker set's segments: its foot markers were named
        # shifted so after a stall; its cluster rematch does this job.)
        for group in self._seed_groups(bounds) if self.marker_set is None else ():
            missing = np.array([s for s in group if s not in assignment], np.int64)
            if len(missing) < 2 or len(missing) == len(group):
                continue
            found = self._match_segment(bounds, missing, all_xyz, assignment)
            if found:
                assignment.update(found)
        out: dict[int, int] = {}
        for s, q in assignment.items():
            if s in start or q < offset:
                continue
            out[s] = int(cand[q - offset])
        return out

    def _match_segment(
        self,
        bounds: Bounds,
        slots: np.ndarray,
        points: np.ndarray,
        assignment: dict[int, int],
    ) -> dict[int, int]:
        """The one placement of a group's names ``slots`` on free points that keeps
        every range to the named markers and within the group; ``{}`` when there is
        none, or two that fit the reference pose about as well."""
        taken = set(assignment.values())
        free = np.array([q for q in range(len(points)) if q not in taken], np.int64)
        if len(free) < len(slots):
            return {}
        anchors = np.array(list(assignment), np.int64)
        feasible, _, violations = candidate_scores(
            bounds, anchors, points[[assignment[a] for a in anchors]], slots, points[free]
        )
        allowed = feasible & (violations == 0)
        matches = match_group(bounds, slots, points[free], allowed, limit=64)
        if not matches:
            return {}
        reference = self.reference_pose()[slots]
        if len(slots) < 3:  # two points have one distance, the same either way round
            fits = np.zeros(len(matches))
        else:
            fits = np.array([kabsch_rms(reference, points[free[m]]) for m in matches])
        if len(matches) > 1:
            if not np.isfinite(fits).any():
                return {}
            order = np.argsort(np.where(np.isfinite(fits), fits, np.inf))
            best, second = fits[order[0]], fits[order[1]]
            if second > 2 * best + 2.0:
                match = matches[order[0]]
            else:  # two placements fit as well: the distances to the named may tell
                alike = [matches[k] for k in order if fits[k] <= 2 * best + 2.0]
                told = self._told_by_distances(slots, free, alike, points, assignment)
                if told is None:
                    return {}  # wait for more evidence
                match = told
        else:
            match = matches[0]
        return {int(s): int(free[q]) for s, q in zip(slots, match, strict=True)}

    def _taught_moments(self) -> tuple[np.ndarray, np.ndarray]:
        """What the clicks taught: ``(n, n)`` mean and spread mm of each pair's
        distance, from pairs seen once on; a pair seen fewer than
        ``_MISPLACED_MIN_COUNT`` times has a spread nobody measured: a share of its
        distance (near pairs, on one segment, tell; far ones across joints less)."""
        mean, sd = self._moments(1)
        few = self._stats.count < _MISPLACED_MIN_COUNT
        return mean, np.where(few, np.maximum(sd, _FEW_SAMPLES_SPREAD * mean), sd)

    def _misfits(self, xyz: np.ndarray, valid: np.ndarray, which: np.ndarray) -> np.ndarray:
        """``(len(which),)`` the RMS spreads by which each slot of ``which`` (placed)
        is off what the clicks taught, over its most telling pairs to the other
        placed markers (``valid``, at ``xyz`` ``(n, 3)`` mm)."""
        mean, sd = self._taught_moments()
        placed = {int(s): int(s) for s in np.flatnonzero(valid)}
        misfit = name_costs(mean, sd, placed, xyz, telling=_TELLING)
        return np.sqrt([misfit[int(s)] for s in which])

    def _misplaced(
        self, xyz: np.ndarray, valid: np.ndarray, back: np.ndarray, limit: float = _MISPLACED_SD
    ) -> np.ndarray:
        """The slots of ``back`` (markers placed again) whose distances to the other
        placed markers are off what the clicks taught by over ``limit`` spreads
        (RMS over each one's most telling pairs)."""
        slots = np.flatnonzero(back)
        return slots[self._misfits(xyz, valid, slots) > limit].astype(np.int64)

    def _moved_to_better(
        self,
        doubtful: dict[int, float],
        named: dict[int, int],
        points: AnonymousPoints,
        usable: np.ndarray,
        xyz: np.ndarray,
        valid: np.ndarray,
    ) -> dict[int, int]:
        """``{slot: point}`` for the markers placed again that fit what the clicks
        taught only doubtfully (``doubtful``: slot → its misfit, RMS spreads) and
        that a usable point nobody is named on fits clearly better: within
        ``_NAMED_FIT_SD`` and half the misfit where it is. A shank marker back on its
        neighbour's point (71 mm off) misfit 2.5 there and 1.1 on its own point."""
        taken = set(named.values())
        free = [q for q in np.flatnonzero(usable) if int(q) not in taken]
        moved: dict[int, int] = {}
        for s, misfit in doubtful.items():
            if not free:
                break
            trial = xyz.copy()
            fits = []
            for q in free:
                trial[s] = points.xyz[q]
                fits.append(self._misfits(trial, valid, np.array([s]))[0])
            k = int(np.argmin(fits))
            if fits[k] <= _NAMED_FIT_SD and fits[k] <= 0.5 * misfit:
                moved[s] = int(free.pop(k))
        return moved

    def _fitting(
        self, named: dict[int, int], points: AnonymousPoints, xyz: np.ndarray, valid: np.ndarray
    ) -> dict[int, int]:
        """``named`` (slot → point) without the names that, on their points, would be
        :meth:`_misplaced` among the placed markers and each other."""
        placed = xyz.copy()
        fresh = np.zeros(len(valid), bool)
        for s, q in named.items():
            placed[s] = points.xyz[q]
            fresh[s] = True
        off = set(self._misplaced(placed, valid | fresh, fresh, _NAMED_FIT_SD).tolist())
        return {s: q for s, q in named.items() if s not in off}

    def _told_by_distances(
        self,
        slots: np.ndarray,
        free: np.ndarray,
        matches: Sequence[np.ndarray],
        points: np.ndarray,
        assignment: dict[int, int],
    ) -> np.ndarray | None:
        """The one of ``matches`` (placements of ``slots`` on ``points[free]``) whose
        distances to the named markers fit their usual values clearly best (half the
        misfit of any other, over each name's most telling pairs); None when none
        does. A group's own shape can fit two ways (a shank's three markers, upper
        and rear swapped, 2.6 against 1.1 mm); its place on the body does not."""
        mean, sd = self._moments()
        costs = []
        for m in matches:
            placed = {**assignment, **{int(s): int(free[q]) for s, q in zip(slots, m, strict=True)}}
            misfit = name_costs(mean, sd, placed, points, telling=_TELLING)
            costs.append(sum(misfit[int(s)] for s in slots))
        order = np.argsort(costs)
        best, second = costs[order[0]], costs[order[1]]
        if not (second > 2 * best + 1.0):
            return None
        return matches[int(order[0])]

    def _find_body(
        self,
        bounds: Bounds,
        slots: np.ndarray,
        body: np.ndarray,
        points: np.ndarray,
        taken: set[int],
    ) -> np.ndarray | None:
        """The points of one rigid body: its pattern's best proper fit."""
        allowed = np.ones((len(slots), len(points)), bool)
        allowed[:, list(taken)] = False
        matches = match_group(bounds, slots, points, allowed, limit=64)
        best, best_rms = None, np.inf
        for match in matches:
            rms = kabsch_rms(body, points[match])
            if rms < best_rms:
                best, best_rms = match, rms
        return best

    def _from_scratch(
        self,
        bounds: Bounds,
        points: np.ndarray,
        assignment: dict[int, int],
        prior: dict[int, int] | None = None,
    ) -> dict[int, int]:
        """No (or too few) named markers: match each segment in turn, grow from it,
        keep the solution naming the most markers whose reference pose fits best.
        ``prior`` (the names held before, on their points) is kept instead when it
        names about as many (one fewer at most) and fits the reference pose less
        than half as far: the fresh solution is then a mirror image or a shift."""
        groups = self._seed_groups(bounds)
        wanted = list(range(len(self.names)))
        reference = self.reference_pose()
        best, best_key = assignment, (len(assignment), -np.inf)

        def key(solution: dict[int, int]) -> tuple[int, float]:
            named = np.array(list(solution), np.int64)
            fit = kabsch_rms(reference[named], points[[solution[s] for s in named]])
            return len(solution), -fit if np.isfinite(fit) else -1e9

        taken = set(assignment.values())
        # The most telling groups first: those that fit the fewest places (a
        # triangle of skin markers may fit a dozen triangles of other markers).
        seeds = []
        for group in groups[:12]:
            group = np.array([s for s in group if s not in assignment], np.int64)
            if len(group) < 3:
                continue
            allowed = np.ones((len(group), len(points)), bool)
            allowed[:, list(taken)] = False
            matches = match_group(bounds, group, points, allowed, limit=64, max_steps=5000)
            if matches:
                seeds.append((len(matches), -len(group), group, matches))
        seeds.sort(key=lambda seed: seed[:2])
        for _, _, group, matches in seeds[:3]:
            if len(best) >= 0.9 * len(points):
                break  # (nearly) every point named: no better solution to look for
            for match in matches:
                start = dict(assignment)
                start.update({int(s): int(q) for s, q in zip(group, match, strict=True)})
                grown = grow(bounds, start, points, wanted, stats=self._grow_stats())
                grown_key = key(grown)
                if grown_key > best_key:
                    best, best_key = grown, grown_key
        if prior and len(prior) > len(assignment):
            kept = grow(bounds, prior, points, wanted, stats=self._grow_stats())
            kept_key = key(kept)
            if kept_key[0] >= best_key[0] - 1 and -kept_key[1] < 0.5 * -best_key[1]:
                best = kept
        return self._refine(best, points)

    def _grow_stats(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The marker set's learned (mean, sd) for :func:`grow`; None without."""
        return (self._mean, self._sd) if np.isfinite(self._mean).any() else None

    def _moments(self, min_count: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``(M, M)`` mm each: every pair's usual distance and its spread (noise
        included), the marker set's, or with none what the clicks taught (every pair
        seen ``min_count`` times, default ``learn_frames``, loose ones too); NaN
        where unknown."""
        if np.isfinite(self._mean).any():
            return self._mean, self._sd
        n = np.maximum(self._stats.count, 1)
        mu = self._stats.total / n
        std = np.sqrt(np.maximum(self._stats.total_sq / n - mu * mu, 0.0))
        ok = self._stats.count >= (self.params.learn_frames if min_count is None else min_count)
        return np.where(ok, mu, np.nan), np.where(ok, std + _NOISE_MM, np.nan)

    def _refine(self, assignment: dict[int, int], points: np.ndarray) -> dict[int, int]:
        """:func:`refine_by_swaps` with the marker set's learned statistics (or, with
        none, what the clicks taught)."""
        mean, sd = self._moments()
        return refine_by_swaps(mean, sd, assignment, points)

    def _seed_groups(self, bounds: Bounds) -> list[np.ndarray]:
        """Groups of at least 3 markers to match as a whole: the marker set's
        segments whose every pair has a hard range, then the groups the hard ranges
        tie together (a segment of skin markers may spread too much to match alone)."""
        hard = bounds.hard
        tight = [g for g in self._segments if hard[np.ix_(g, g)].sum() == len(g) * (len(g) - 1)]
        return tight + self._learned_groups(bounds)

    def _learned_groups(self, bounds: Bounds) -> list[np.ndarray]:
        """Groups of markers tied by hard ranges (when the marker set has no
        segments): each marker with the ones it has hard ranges to, largest first."""
        hard = bounds.hard
        groups = [np.flatnonzero(hard[m] | (np.arange(len(hard)) == m)) for m in range(len(hard))]
        groups = [g for g in groups if len(g) >= 3]
        groups.sort(key=len, reverse=True)
        return groups

    def _apply(
        self,
        rec: Reconstruction,
        dropped: list[str],
        named: dict[int, int],
        points: AnonymousPoints,
        free: list[np.ndarray],
        repairs: dict[str, Repairs],
    ) -> Reconstruction:
        """``rec`` with the dropped names removed and the named points placed (the
        names new to it appended); the named points' POIs into ``repairs``."""
        names = list(rec.names)
        new = [self.names[s] for s in named if self.names[s] not in names]
        names.extend(new)
        xyz = np.vstack([rec.xyz, np.full((len(new), 3), np.nan)])
        residual = np.concatenate([rec.residual_px, np.full(len(new), np.nan)])
        used = np.vstack([rec.used, np.zeros((len(new), len(rec.camera_ids)), bool)])
        rejected = np.vstack([rec.rejected, np.zeros((len(new), len(rec.camera_ids)), bool)])
        for name in dropped:
            m = names.index(name)
            xyz[m] = np.nan
            residual[m] = np.nan
            used[m] = False
        ids = self.calibration.ids
        for s, q in named.items():
            name = self.names[s]
            m = names.index(name)
            xyz[m] = points.xyz[q]
            residual[m] = points.residual_px[q]
            used[m] = False
            for c, k in enumerate(points.views[q]):
                if k < 0:
                    continue
                used[m, c] = True
                px = free[c][k]
                repairs.setdefault(ids[c], {})[name] = (float(px[0]), float(px[1]))
        return replace(
            rec, names=tuple(names), xyz=xyz, residual_px=residual, used=used, rejected=rejected
        )


def _same(a: np.ndarray, b: np.ndarray, tolerance_mm: float = 1e-6) -> bool:
    """Two points are the same (a name placed where it already was)."""
    return bool(np.all(np.abs(a - b) <= tolerance_mm))

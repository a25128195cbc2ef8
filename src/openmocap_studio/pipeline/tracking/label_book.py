"""Label bookkeeping shared by every tracker: who holds which POI, hints, clicks, corrections.

A concrete tracker only says how its per-label motion state is predicted and
updated (:meth:`LabelledTracker._predict`, :meth:`LabelledTracker._measure`,
:meth:`LabelledTracker._gate`, :meth:`LabelledTracker._fresh`); everything
else (association, coasting, dropping, acquiring from hints, the user's
clicks, the 3D corrections, building :class:`TrackedPoints`) lives here once.

Per-label state, one row per held label in insertion order:
``pos`` ``(M, 2)`` px, ``vel`` ``(M, 2)`` px/frame, ``extra`` ``(M, K)`` the
tracker's own extra state (the Kalman covariance), ``coast`` ``(M,)`` frames
since the last POI, ``poi`` ``(M,)`` index of this frame's POI or -1.

Frames, not updates: an update given its frame ``index`` predicts over every
frame since the last update (``steps`` of them, more than one when frame sets
were left out), the coast counts grow by ``steps`` and ``max_coast_frames``,
the 3D corrections' velocities and the gates count frames. Updates without an
index are one frame apart, as they always were (with ``steps == 1`` every
number is what it was before frames were counted).
"""

from __future__ import annotations

import math
from abc import abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from itertools import chain
from types import ModuleType
from typing import ClassVar

import numpy as np

from openmocap_studio.errors import InputError
from openmocap_studio.model.pois import POIs
from openmocap_studio.model.tracked import TrackedPoints
from openmocap_studio.pipeline.tracking.association import associate, associate_arrays
from openmocap_studio.pipeline.tracking.base import AbstractTracker, HintArray, Hints

_SOURCE = "tracker"
# split_hints' ``sure`` for a HintArray: its NaN radii are the sure hints.
_NAN_IS_SURE = np.zeros(0, np.bool_)

_KERNELS: ModuleType | None = None


def _kernels() -> ModuleType:
    """The compiled tracking kernels (numba imported on first use, not at import)."""
    global _KERNELS
    if _KERNELS is None:
        from openmocap_studio.pipeline.tracking import _kernels as kernels

        _KERNELS = kernels
    return _KERNELS


def _check_positive(name: str, value: float) -> None:
    if not (math.isfinite(value) and value > 0):
        raise InputError(f"{name} must be a positive number, got {value!r}", _SOURCE)


@dataclass(frozen=True)
class TrackerParams:
    """Parameters every tracker shares.

    Attributes:
        search_radius: gate of a label without a hint, percent of the image
            diagonal (5 % as in the original OpenMoCap: 40 px at 640x480).
        max_coast_frames: frames a label may go without a POI (moving on its
            prediction) before it is dropped.
        hint_radius_px: gate around a 3D hint, px.
        acquire_radius_px: a label not held is picked up from its hint when an
            unclaimed POI lies within this distance, px.
        click_radius_px: :meth:`set_label` names the nearest POI within this
            distance of the click, px.
    """

    search_radius: float = 5.0
    max_coast_frames: int = 10
    hint_radius_px: float = 6.0
    acquire_radius_px: float = 3.0
    click_radius_px: float = 10.0

    def __post_init__(self) -> None:
        _check_positive("search_radius", self.search_radius)
        if self.search_radius > 100:
            raise InputError(
                f"search_radius is a percent of the image diagonal, got {self.search_radius}",
                _SOURCE,
            )
        if int(self.max_coast_frames) != self.max_coast_frames or self.max_coast_frames < 0:
            raise InputError(
                f"max_coast_frames must be a whole number ≥ 0, got {self.max_coast_frames!r}",
                _SOURCE,
            )
        _check_positive("hint_radius_px", self.hint_radius_px)
        _check_positive("acquire_radius_px", self.acquire_radius_px)
        _check_positive("click_radius_px", self.click_radius_px)


def _parse_hints(
    hints: Hints,
) -> tuple[tuple[str, ...], np.ndarray, np.ndarray, np.ndarray] | None:
    """A mapping of ``(x, y)`` / ``(x, y, radius)`` sequences as arrays: names ``(H,)``,
    ``xy`` ``(H, 2)`` px, ``radius`` ``(H,)`` px (NaN for a sure hint) and ``sure``
    ``(H,)`` bool (an ``(x, y, nan)`` hint is not sure: its gate is NaN, as it always
    was). Every number goes through ``float`` as in the reference loop, in one
    C-level pass. None for anything that is not 2 or 3 numbers, which the
    reference loop then rejects with its own message."""
    values = list(hints.values())
    try:
        lengths = list(map(len, values))
        flat = list(map(float, chain.from_iterable(values)))
    except (TypeError, ValueError):
        return None
    if not set(lengths) <= {2, 3} or len(flat) != sum(lengths):
        return None
    xy, radius, sure = _kernels().unpack_hints(
        np.array(flat, np.float64), np.array(lengths, np.int64)
    )
    return tuple(hints), xy, radius, sure


class LabelledTracker(AbstractTracker):
    """Label bookkeeping over a per-label motion model given by the subclass.

    Call :meth:`reset` with the image size before the first :meth:`update`
    (the search radius is a fraction of the image diagonal).
    """

    Params: ClassVar[type] = TrackerParams
    extra_width: ClassVar[int] = 0
    """Columns of the subclass's extra per-label state."""

    def __init__(self, params: TrackerParams | None = None, **overrides: object) -> None:
        super().__init__(params, **overrides)
        self.width = 0
        self.height = 0
        self._pois = POIs()
        # Frames counted since reset (each update adds its steps): correct()'s anchors.
        self._frame = -1
        # The frame index of the last update, None when not known (no update yet, or
        # updates without an index), and the frames that update advanced.
        self._index: int | None = None
        self._steps = 1
        # correct(): where and when each label was last put by the 3D.
        self._anchors: dict[str, tuple[int, np.ndarray]] = {}
        # search_radius_px for (params, width, height): params change live
        # (update_params, or a new params object), so the key is checked per use.
        self._search_key: tuple[object, int, int] | None = None
        self._search_px = 0.0
        # Bumped whenever the label rows change (added, renamed, dropped): the
        # HintArray name → row lookup below is valid for one layout.
        self._layout = 0
        self._hint_names: tuple[str, ...] | None = None
        self._hint_layout = -1
        self._hint_rows = np.zeros(0, np.int64)
        self.clear_labels()

    # -- the motion model (subclass) ------------------------------------------------

    @abstractmethod
    def _predict(
        self, pos: np.ndarray, vel: np.ndarray, extra: np.ndarray, steps: int = 1
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``steps`` frames ahead (≥ 1): ``(M, 2), (M, 2), (M, K)`` → new arrays of the
        same shapes."""

    @abstractmethod
    def _measure(
        self,
        pos: np.ndarray,
        vel: np.ndarray,
        extra: np.ndarray,
        z: np.ndarray,
        steps: int = 1,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Update states predicted ``steps`` frames ahead with their POI centroids ``z``
        ``(L, 2)`` px → new arrays (velocities stay px per frame)."""

    def _gate(
        self, pos: np.ndarray, vel: np.ndarray, extra: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Gate radius and spread (both ``(M,)`` px) around each prediction of a label
        without hint: the search radius, and a third of it. Both are new float64
        arrays (the caller writes the hinted labels' gates into them)."""
        search = self.search_radius_px
        gate = np.empty(len(pos))
        gate.fill(search)
        sigma = np.empty(len(pos))
        sigma.fill(search / 3.0)  # the same float as gate / 3.0, without the division pass
        return gate, sigma

    def _fresh(self, n: int) -> np.ndarray:
        """``(n, K)`` extra state of labels just (re)started on a POI."""
        return np.zeros((n, self.extra_width))

    # -- public API ---------------------------------------------------------------

    @property
    def search_radius_px(self) -> float:
        """The search radius in px for the current image size."""
        params = self.params
        key = self._search_key
        # Recomputed when the params object or the image size changes; a cheap
        # identity check instead of a hypot per label and frame.
        if key is None or key[0] is not params or key[1] != self.width or key[2] != self.height:
            self._search_px = params.search_radius / 100.0 * math.hypot(self.width, self.height)
            self._search_key = (params, self.width, self.height)
        return self._search_px

    def reset(self, width: int, height: int) -> None:
        """Forget every label; the image is ``width`` x ``height`` px."""
        if int(width) <= 0 or int(height) <= 0:
            raise InputError(f"image size must be positive, got {width}x{height}", _SOURCE)
        super().reset(width, height)
        self._pois = POIs()
        self._frame = -1
        self._index = None
        self._steps = 1

    @property
    def labels(self) -> list[str]:
        """Names currently held (measured or coasting), in the order they were first held."""
        return list(self._names)

    def current(self) -> TrackedPoints:
        """The labels of the last frame as they stand now: the last :meth:`update`
        plus any later :meth:`set_label` / :meth:`correct`."""
        return TrackedPoints(tuple(self._names), self._pos.copy(), self._poi.copy(), self._pois)

    def clear_labels(self) -> None:
        """Drop every label."""
        self._names: list[str] = []
        self._rows: dict[str, int] = {}
        self._layout += 1
        self._pos = np.zeros((0, 2))
        self._vel = np.zeros((0, 2))
        self._extra = np.zeros((0, self.extra_width))
        self._coast = np.zeros(0, np.int64)
        self._poi = np.zeros(0, np.int64)
        # The predicted state of this frame before its POI was applied, so a POI
        # taken away by correct() leaves its old holder coasting; prior coast -1
        # marks a label that began this frame (it is dropped instead).
        self._prior_pos = np.zeros((0, 2))
        self._prior_vel = np.zeros((0, 2))
        self._prior_extra = np.zeros((0, self.extra_width))
        self._prior_coast = np.zeros(0, np.int64)
        self._anchors.clear()

    def remove_label(self, name: str) -> None:
        """Drop one label (nothing happens when it is not held)."""
        self._anchors.pop(name, None)
        row = self._rows.get(name)
        if row is not None:
            keep = np.ones(len(self._names), bool)
            keep[row] = False
            self._keep(keep)

    def update(
        self, pois: POIs, hints: Hints | None = None, *, index: int | None = None
    ) -> TrackedPoints:
        """Advance to frame ``index``: associate the held labels with ``pois``, coast
        or drop the rest, and acquire labels not held from their ``hints``.

        Args:
            pois: this frame's POIs (centroids ``(N, 2)`` px).
            hints: ``{label: (x, y)}`` px, the reprojected 3D prediction of some
                labels in this camera. A hint replaces the label's own prediction
                and narrows its gate to ``hint_radius_px``; non-finite hints are
                ignored (no 3D prediction).
            index: this frame's index. The labels are predicted over the frames
                since the last update's index (frames left out count); without an
                index, or without a previous one, going back, or jumping ahead by
                more than ``max_coast_frames`` (a seek), one frame.

        Returns:
            Every held label: measured ones at their POI's centroid, coasting ones
            at their predicted position (the hint when given) with ``poi_index`` -1.
        """
        if self.width <= 0 or self.height <= 0:
            raise InputError(
                "call reset(width, height) before update(): the search radius is "
                "a percent of the image diagonal",
                self.name or _SOURCE,
            )
        if not isinstance(pois, POIs):
            pois = POIs(np.asarray(pois, np.float64))
        xy = pois.xy
        steps = 1
        if index is not None:
            index = int(index)
            if self._index is not None and index > self._index:
                steps = index - self._index
                if steps > max(int(self.params.max_coast_frames), 1):
                    # Longer than any label may coast (a seek, a long stall): not a
                    # gap to predict over; the labels stay where they were, as one
                    # frame (the 3D prediction gives no hints that far either).
                    steps = 1
            self._index = index
        elif self._index is not None:
            self._index += 1
        self._steps = steps
        self._frame += steps
        self._pois = pois
        hint_rows, hint_xy, hint_radius, new_labels, new_pick, new_xy = self._split_hints(hints)

        pos_p, vel_p, ext_p = self._predict(self._pos, self._vel, self._extra, steps)
        kernels = _kernels()
        if len(pos_p):
            gates, sigmas = self._gate(pos_p, vel_p, ext_p)
            centers = kernels.hint_centers(pos_p, gates, sigmas, hint_rows, hint_xy, hint_radius)
            assign = associate_arrays(centers, gates, xy, sigmas)
            if len(xy):
                # Every row through the (row-wise) measurement update, then the
                # unmeasured rows back to their prediction: fewer calls than
                # gathering and scattering the measured rows, the same numbers.
                # An unmeasured row's index -1 reads some POI; its result is unused.
                pos_m, vel_m, ext_m = self._measure(pos_p, vel_p, ext_p, xy[assign], steps)
            else:
                pos_m, vel_m, ext_m = pos_p, vel_p, ext_p
            pos, vel, ext, coast, kept = kernels.settle(
                assign,
                pos_m,
                vel_m,
                ext_m,
                pos_p,
                vel_p,
                ext_p,
                hint_rows,
                centers,
                self._coast,
                steps,
                int(self.params.max_coast_frames),
            )
        else:
            assign = self._poi
            pos, vel, ext, coast, kept = pos_p, vel_p, ext_p, self._coast, 0

        self._prior_pos, self._prior_vel, self._prior_extra = pos_p, vel_p, ext_p
        self._prior_coast = self._coast
        self._pos, self._vel, self._extra = pos, vel, ext
        self._coast = coast
        self._poi = assign
        if kept < len(coast):
            self._keep(coast <= self.params.max_coast_frames)
        if len(new_xy):
            self._acquire(new_labels, new_pick, new_xy, xy)
        return self.current()

    def set_label(self, name: str, x: float, y: float) -> bool:
        """Name the POI of the last frame nearest to ``(x, y)`` px (within
        ``click_radius_px``). The name leaves any other POI; a label the POI had
        under another name is renamed (it keeps its motion state). Returns False,
        changing nothing, when no POI is near enough."""
        j, d = self._pois.nearest(float(x), float(y))
        if j < 0 or d > self.params.click_radius_px:
            return False
        holder = self._holder(j)
        if holder == name:
            return True
        self._anchors.pop(name, None)
        if holder is not None:
            # The same physical marker under a new name: keep its state.
            self.remove_label(name)
            self._anchors.pop(holder, None)
            row = self._rows.pop(holder)
            self._names[row] = name
            self._rows[name] = row
            self._layout += 1
            return True
        self._place(name, self._pois.xy[j], np.zeros(2), j)
        return True

    def correct(self, name: str, x: float, y: float) -> None:
        """The 3D reconstruction says ``name`` is at ``(x, y)`` px this frame.

        The label moves to the POI nearest to that point within
        ``hint_radius_px``, taking it from any label that had it (that label
        coasts from its prediction, and its hint brings it back next frame). With
        no POI that near, the label coasts from ``(x, y)``. Its velocity becomes
        the one implied by the previous :meth:`correct` of this label (when it was
        at most ``max_coast_frames`` frames ago), else zero. A label not held is
        added.
        """
        target = np.array([float(x), float(y)])
        if not np.isfinite(target).all():
            raise InputError(f"correct({name!r}) got a non-finite position {x}, {y}", _SOURCE)
        vel = np.zeros(2)
        anchor = self._anchors.get(name)
        if anchor is not None:
            dt = self._frame - anchor[0]
            if 0 < dt <= self.params.max_coast_frames:
                vel = (target - anchor[1]) / dt
        self._anchors[name] = (self._frame, target)

        j, d = self._pois.nearest(target[0], target[1])
        if j < 0 or d > self.params.hint_radius_px:
            self._place(name, target, vel, -1)
            return
        holder = self._holder(j)
        if holder is not None and holder != name:
            self._evict(holder)
        self._place(name, self._pois.xy[j], vel, j)

    # -- internals ------------------------------------------------------------------

    def _hint_px(self) -> float:
        """The gate of a sure hint this frame, px: ``hint_radius_px`` one frame after
        the last update, ``steps`` times that over ``steps`` frames (a prediction
        that many frames ahead is that much less sure)."""
        if self._steps == 1:
            return self.params.hint_radius_px
        return self.params.hint_radius_px * self._steps

    def _unsure_scale(self) -> float:
        """What an unsure hint's own radius is multiplied by this frame: 1 one frame
        after the last update, ``steps`` over ``steps`` frames (an unsure hint is
        where the marker was: it may have moved that many frames since)."""
        return 1.0 if self._steps == 1 else float(self._steps)

    def _split_hints(
        self, hints: Hints | None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, Sequence[str], np.ndarray, np.ndarray]:
        """Rows of held labels with a hint ``(K,)``, their hints ``(K, 2)`` and gates
        ``(K,)`` px, and the labels not held that a hint may start (in the hints'
        order: it breaks ties in :meth:`_acquire`): ``labels`` with ``pick``
        ``(L,)`` int64 indices into it, and their hints ``(L, 2)`` px.

        A hint is ``(x, y)`` (gate ``hint_radius_px``) or ``(x, y, radius_px)`` for a
        hint less sure than usual (capped at the search radius; ``inf`` means the
        search radius: the 3D prediction of a marker whose velocity is unknown).
        Over ``steps`` frames (frames left out since the last update) both gates are
        ``steps`` times wider (still capped at the search radius).
        A :class:`HintArray` (NaN radius: a sure hint, as it reads as a mapping)
        goes to the compiled split directly; a plain mapping is read into arrays
        first (:func:`_parse_hints`)."""
        if not hints:
            empty = np.zeros(0, np.int64)
            return empty, np.zeros((0, 2)), np.zeros(0), (), empty, np.zeros((0, 2))
        if type(hints) is HintArray:
            return self._split_arrays(hints.names, hints.xy, hints.radius, _NAN_IS_SURE)
        parsed = _parse_hints(hints)
        if parsed is None:  # not plain sequences: the reference loop (and its errors)
            return self._split_hints_reference(hints)
        return self._split_arrays(*parsed)

    def _split_arrays(
        self, names: tuple[str, ...], xy: np.ndarray, radius: np.ndarray, sure: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, Sequence[str], np.ndarray, np.ndarray]:
        """:meth:`_split_hints` of hints as arrays: ``names`` ``(H,)``, ``xy`` ``(H, 2)``
        px, ``radius`` ``(H,)`` px and ``sure`` ``(H,)`` bool (empty: NaN radius is
        sure), in one compiled pass."""
        # The capture stage sends the same names every frame: map them to rows
        # once per names tuple and label layout.
        if self._hint_layout != self._layout or not (
            names is self._hint_names or names == self._hint_names
        ):
            held = self._rows
            self._hint_rows = np.fromiter(
                (held.get(n, -1) for n in names), np.int64, count=len(names)
            )
            self._hint_names = names
            self._hint_layout = self._layout
        rows, held_xy, gates, new_idx = _kernels().split_hints(
            self._hint_rows,
            xy,
            radius,
            sure,
            float(self._hint_px()),
            float(self.search_radius_px),
            self._unsure_scale(),
        )
        new_xy = xy[new_idx] if len(new_idx) else np.zeros((0, 2))
        return rows, held_xy, gates, names, new_idx, new_xy

    def _split_hints_reference(
        self, hints: Hints
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, Sequence[str], np.ndarray, np.ndarray]:
        """:meth:`_split_hints` one label at a time: the rules as first written, for
        any mapping of any sequences (and the error for a malformed hint)."""
        rows: list[int] = []
        held_xy: list[tuple[float, float]] = []
        radii: list[float] = []
        new_names: list[str] = []
        new_xy: list[tuple[float, float]] = []
        hint_px = self._hint_px()
        search_px = self.search_radius_px
        held = self._rows
        for label, value in hints.items():
            try:
                numbers = [float(v) for v in value]
                if len(numbers) not in (2, 3):
                    raise ValueError
            except (TypeError, ValueError):
                raise InputError(
                    f"hint for {label!r} is not (x, y) or (x, y, radius): {value!r}", _SOURCE
                ) from None
            x, y = numbers[:2]
            if not (math.isfinite(x) and math.isfinite(y)):
                continue
            radius = numbers[2] * self._unsure_scale() if len(numbers) == 3 else hint_px
            row = held.get(label)
            if row is None:
                if len(numbers) == 2:  # only a sure hint starts a label
                    new_names.append(label)
                    new_xy.append((x, y))
            else:
                rows.append(row)
                held_xy.append((x, y))
                radii.append(min(max(radius, hint_px), search_px))
        return (
            np.asarray(rows, np.int64),
            np.asarray(held_xy, np.float64).reshape(-1, 2),
            np.asarray(radii, np.float64),
            new_names,
            np.arange(len(new_names)),
            np.asarray(new_xy, np.float64).reshape(-1, 2),
        )

    def _acquire(
        self,
        labels: Sequence[str],
        pick: np.ndarray,
        centers: np.ndarray,
        xy: np.ndarray,
    ) -> None:
        """Start the labels not held, ``labels[pick]`` (``pick`` ``(L,)`` int64), on the
        unclaimed POIs ``xy`` ``(N, 2)`` px within ``acquire_radius_px`` of their hints
        ``centers`` ``(L, 2)`` px (one optimal assignment, after the held labels took
        theirs)."""
        acquire_px = float(self.params.acquire_radius_px)
        # Most frames no unclaimed POI is near any such hint (a marker hidden in
        # this view): one compiled pass says so before any assignment is built.
        free_idx = _kernels().free_points_near(centers, acquire_px, xy, self._poi)
        if not len(free_idx):
            return
        got = associate(centers, np.full(len(centers), acquire_px), xy[free_idx])
        for k in np.flatnonzero(got >= 0).tolist():
            j = int(free_idx[got[k]])
            self._place(labels[int(pick[k])], xy[j], np.zeros(2), j)

    def _holder(self, j: int) -> str | None:
        """The label fed by POI ``j`` this frame, if any."""
        rows = np.flatnonzero(self._poi == j)
        return self._names[int(rows[0])] if len(rows) else None

    def _evict(self, name: str) -> None:
        """``name`` loses its POI this frame: back to its prediction, coasting (or
        dropped when it began this frame or has coasted too long)."""
        row = self._rows[name]
        prior_coast = int(self._prior_coast[row])
        coast = prior_coast + self._steps
        if prior_coast < 0 or coast > self.params.max_coast_frames:
            self.remove_label(name)
            return
        self._pos[row] = self._prior_pos[row]
        self._vel[row] = self._prior_vel[row]
        self._extra[row] = self._prior_extra[row]
        self._coast[row] = coast
        self._poi[row] = -1

    def _place(self, name: str, xy: np.ndarray, vel: np.ndarray, poi: int) -> None:
        """Put ``name`` at ``xy`` px with velocity ``vel`` px/frame and a fresh model
        state, on POI ``poi`` (-1: coasting from there); adds the label if needed."""
        row = self._rows.get(name)
        if row is None:
            row = len(self._names)
            self._names.append(name)
            self._rows[name] = row
            self._layout += 1
            self._pos = np.vstack([self._pos, np.zeros((1, 2))])
            self._vel = np.vstack([self._vel, np.zeros((1, 2))])
            self._extra = np.vstack([self._extra, np.zeros((1, self.extra_width))])
            self._coast = np.append(self._coast, 0)
            self._poi = np.append(self._poi, -1)
            self._prior_pos = np.vstack([self._prior_pos, np.zeros((1, 2))])
            self._prior_vel = np.vstack([self._prior_vel, np.zeros((1, 2))])
            self._prior_extra = np.vstack([self._prior_extra, np.zeros((1, self.extra_width))])
            self._prior_coast = np.append(self._prior_coast, -1)
        self._pos[row] = xy
        self._vel[row] = vel
        self._extra[row] = self._fresh(1)[0]
        self._poi[row] = poi
        # Losing this POI later in the frame leaves the label coasting from here.
        self._prior_pos[row] = xy
        self._prior_vel[row] = vel
        self._prior_extra[row] = self._extra[row]
        self._coast[row] = 0 if poi >= 0 else max(int(self._coast[row]), 0) + 1

    def _keep(self, keep: np.ndarray) -> None:
        """Keep only the label rows where ``keep`` ``(M,)`` bool is True."""
        if keep.all():
            return
        for attr in (
            "_pos",
            "_vel",
            "_extra",
            "_coast",
            "_poi",
            "_prior_pos",
            "_prior_vel",
            "_prior_extra",
            "_prior_coast",
        ):
            setattr(self, attr, getattr(self, attr)[keep])
        self._names = [n for n, k in zip(self._names, keep, strict=True) if k]
        self._rows = {n: i for i, n in enumerate(self._names)}
        self._layout += 1
        for gone in set(self._anchors) - set(self._rows):
            del self._anchors[gone]

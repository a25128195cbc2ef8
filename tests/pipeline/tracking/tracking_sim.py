"""Synthetic markers for the tracker tests: true 2D paths → POIs with known owners."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from openmocap_studio.model.pois import POIs
from openmocap_studio.model.tracked import TrackedPoints
from openmocap_studio.pipeline.tracking.base import AbstractTracker

WIDTH, HEIGHT = 640, 480


def detect(
    truth: np.ndarray,
    rng: np.random.Generator,
    noise_px: float = 0.1,
    merge_px: float = 0.0,
) -> tuple[POIs, list[frozenset[int]]]:
    """POIs of one frame from ``truth`` ``(K, 2)`` px (NaN rows: marker hidden).

    Markers closer than ``merge_px`` become one blob at their mean (as a blob
    detector would see them). POIs come out in random order. Returns the POIs and,
    for each, the set of marker indices it belongs to.
    """
    visible = np.flatnonzero(np.isfinite(truth).all(axis=1))
    groups: list[list[int]] = []
    for k in visible:
        for g in groups:
            if any(np.hypot(*(truth[k] - truth[i])) < merge_px for i in g):
                g.append(int(k))
                break
        else:
            groups.append([int(k)])
    rng.shuffle(groups)
    xy = np.array([truth[g].mean(axis=0) for g in groups]).reshape(-1, 2)
    xy = xy + rng.normal(0.0, noise_px, xy.shape)
    return POIs(xy), [frozenset(g) for g in groups]


@dataclass
class Record:
    tracked: TrackedPoints
    owners: list[frozenset[int]]


HintFn = Callable[[int, np.ndarray], dict[str, tuple[float, float]] | None]


def run(
    tracker: AbstractTracker,
    paths: np.ndarray,
    names: list[str],
    seed: int = 0,
    noise_px: float = 0.1,
    merge_px: float = 0.0,
    hints: HintFn | None = None,
) -> list[Record]:
    """Track ``paths`` ``(T, K, 2)`` px: frame 0 is labelled by clicking each
    visible marker's true position, then frames 1.. are tracked (with
    ``hints(t, truth)`` when given). Returns one Record per frame from 1."""
    rng = np.random.default_rng(seed)
    tracker.reset(WIDTH, HEIGHT)
    pois, _ = detect(paths[0], rng, noise_px, merge_px)
    tracker.update(pois)
    for k, name in enumerate(names):
        if np.isfinite(paths[0, k]).all():
            assert tracker.set_label(name, *paths[0, k])
    out = []
    for t in range(1, len(paths)):
        pois, owners = detect(paths[t], rng, noise_px, merge_px)
        h = hints(t, paths[t]) if hints else None
        out.append(Record(tracker.update(pois, h), owners))
    return out


def true_hints(
    names: list[str], seed: int = 1, noise_px: float = 0.3, paths: np.ndarray | None = None
) -> Callable[[int, np.ndarray], dict[str, tuple[float, float]]]:
    """Hints at the true positions plus noise (the reprojected 3D of other cameras):
    of the markers this camera sees, or of ``paths[t]`` ``(T, K, 2)`` when given
    (markers hidden here but seen by the other cameras)."""
    rng = np.random.default_rng(seed)

    def hints(t: int, truth: np.ndarray) -> dict[str, tuple[float, float]]:
        if paths is not None:
            truth = paths[t]
        p = truth + rng.normal(0.0, noise_px, truth.shape)
        return {n: (float(x), float(y)) for n, (x, y) in zip(names, p, strict=True)}

    return hints


def wrong_frames(records: list[Record], names: list[str]) -> list[tuple[int, str]]:
    """(frame, label) wherever a measured label sits on a POI that is not its marker."""
    ids = {n: k for k, n in enumerate(names)}
    bad = []
    for t, rec in enumerate(records, start=1):
        for n, j in zip(rec.tracked.names, rec.tracked.poi_index, strict=True):
            if j >= 0 and ids[n] not in rec.owners[j]:
                bad.append((t, n))
    return bad


def swap_events(records: list[Record], names: list[str]) -> int:
    """How many times a label went from right (or unseen) to a wrong marker."""
    wrong = set(wrong_frames(records, names))
    return sum(1 for t, n in wrong if (t - 1, n) not in wrong)


def max_labels_per_poi(records: list[Record]) -> int:
    """The most labels any POI carried in any frame (must be ≤ 1)."""
    worst = 0
    for rec in records:
        idx = rec.tracked.poi_index[rec.tracked.poi_index >= 0]
        if len(idx):
            worst = max(worst, int(np.bincount(idx).max()))
    return worst

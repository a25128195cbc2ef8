"""Both trackers on synthetic markers with known truth: crossings, merges, dropouts, hints."""

from __future__ import annotations

import numpy as np
import pytest
from tracking_sim import (
    HEIGHT,
    WIDTH,
    detect,
    max_labels_per_poi,
    run,
    swap_events,
    true_hints,
    wrong_frames,
)

from openmocap_studio.pipeline.tracking import TRACKERS, AbstractTracker

TRACKER_NAMES = ["alpha-beta", "kalman"]


def make(name: str) -> AbstractTracker:
    return TRACKERS.create(name)


def x_crossing(frames: int = 61) -> np.ndarray:
    """A goes down-right, B down-left, crossing 2.5 px apart at frame 30 (B half a
    frame ahead), both at 5 px/frame. ``(T, 2, 2)`` px."""
    t = np.arange(frames, dtype=float)[:, None]
    a = np.hstack([200 + 4 * t, 150 + 3 * t])
    b = np.hstack([440 - 4 * (t + 0.5), 150 + 3 * (t + 0.5)])
    return np.stack([a, b], axis=1)


@pytest.mark.parametrize("tracker", TRACKER_NAMES)
def test_x_crossing_keeps_names(tracker: str) -> None:
    records = run(make(tracker), x_crossing(), ["A", "B"], noise_px=0.2)
    assert len(records) == 60
    assert wrong_frames(records, ["A", "B"]) == []
    measured = sum(int(r.tracked.measured.sum()) for r in records)
    assert measured == 120  # both labels on a POI in all 60 frames
    assert max_labels_per_poi(records) == 1


def shallow_crossing(frames: int = 61) -> np.ndarray:
    """Two markers at 3 px/frame crossing at a shallow angle (±1 px/frame in y):
    2 px apart at frames 29 and 31, so a 3 px blob detector merges them in
    frames 29, 30, 31. ``(T, 2, 2)`` px."""
    t = np.arange(frames, dtype=float)[:, None]
    a = np.hstack([100 + 3 * t, 240 + (t - 30)])
    b = np.hstack([100 + 3 * t, 240 - (t - 30)])
    return np.stack([a, b], axis=1)


@pytest.mark.parametrize("tracker", TRACKER_NAMES)
def test_merged_blob_one_label_coasts_then_no_swap(tracker: str) -> None:
    records = run(make(tracker), shallow_crossing(), ["A", "B"], merge_px=3.0, seed=4)
    merged = [t for t, r in enumerate(records, start=1) if len(r.tracked.pois) == 1]
    assert merged == [29, 30, 31]
    for t in merged:
        tracked = records[t - 1].tracked
        assert sorted(tracked.names) == ["A", "B"]
        assert int(tracked.measured.sum()) == 1  # one label on the blob, one coasting
    assert max_labels_per_poi(records) == 1
    assert wrong_frames(records, ["A", "B"]) == []
    after = records[31:]  # frames 32..60: separate again, both measured
    assert all(int(r.tracked.measured.sum()) == 2 for r in after)


def vanishing(hidden: range, frames: int = 70) -> np.ndarray:
    """A moves at (2, 1) px/frame and is hidden in ``hidden``; B stays near (500, 400)."""
    t = np.arange(frames, dtype=float)[:, None]
    a = np.hstack([100 + 2 * t, 100 + 1 * t])
    a[list(hidden)] = np.nan
    b = np.hstack([500 + 0 * t, 400 + 0.5 * np.sin(t / 5)])
    return np.stack([a, b], axis=1)


@pytest.mark.parametrize("tracker", TRACKER_NAMES)
def test_short_dropout_is_reacquired(tracker: str) -> None:
    records = run(make(tracker), vanishing(range(20, 25)), ["A", "B"])
    a_poi = [dict(zip(r.tracked.names, r.tracked.poi_index, strict=True))["A"] for r in records]
    coasting = [t for t, j in enumerate(a_poi, start=1) if j < 0]
    assert coasting == [20, 21, 22, 23, 24]
    assert all("A" in r.tracked.names for r in records)
    assert wrong_frames(records, ["A", "B"]) == []


@pytest.mark.parametrize("tracker", TRACKER_NAMES)
def test_long_dropout_drops_the_label(tracker: str) -> None:
    trk = make(tracker)
    assert trk.params.max_coast_frames == 10
    records = run(trk, vanishing(range(20, 50)), ["A", "B"])
    held = [t for t, r in enumerate(records, start=1) if "A" in r.tracked.names]
    assert held == list(range(1, 30))  # 10 coasting frames (20..29), dropped at 30
    assert trk.labels == ["B"]
    assert len(records[-1].tracked.unlabelled) == 1  # A is back, unnamed
    assert wrong_frames(records, ["A", "B"]) == []


def parallel(frames: int = 30) -> np.ndarray:
    """A and B side by side 20 px apart moving right at 3 px/frame."""
    t = np.arange(frames, dtype=float)[:, None]
    a = np.hstack([100 + 3 * t, 200 + 0 * t])
    b = np.hstack([100 + 3 * t, 220 + 0 * t])
    return np.stack([a, b], axis=1)


def _swap_by_correct(trk: AbstractTracker, truth: np.ndarray) -> None:
    trk.correct("A", *truth[1])
    trk.correct("B", *truth[0])
    now = trk.current()
    pos = dict(zip(now.names, now.xy, strict=True))
    assert np.hypot(*(pos["A"] - truth[1])) < 1 and np.hypot(*(pos["B"] - truth[0])) < 1
    assert len(set(now.poi_index.tolist())) == 2


@pytest.mark.parametrize("tracker", TRACKER_NAMES)
def test_hints_undo_a_swap(tracker: str) -> None:
    paths = parallel()
    names = ["A", "B"]
    rng = np.random.default_rng(0)
    hints = true_hints(names)
    trk = make(tracker)
    trk.reset(WIDTH, HEIGHT)
    trk.update(detect(paths[0], rng)[0])
    trk.set_label("A", *paths[0, 0])
    trk.set_label("B", *paths[0, 1])
    wrong = 0
    for t in range(1, len(paths)):
        pois, owners = detect(paths[t], rng)
        tracked = trk.update(pois, hints(t, paths[t]) if t > 10 else None)
        if t == 10:
            _swap_by_correct(trk, paths[t])
            tracked = trk.current()
        for n, j in zip(tracked.names, tracked.poi_index, strict=True):
            wrong += j >= 0 and names.index(n) not in owners[j]
    assert wrong == 2  # both labels wrong at frame 10 only; the hints of frame 11 fix it


@pytest.mark.parametrize("tracker", TRACKER_NAMES)
def test_correct_repairs_a_swap_without_hints(tracker: str) -> None:
    paths = parallel()
    names = ["A", "B"]
    rng = np.random.default_rng(0)
    trk = make(tracker)
    trk.reset(WIDTH, HEIGHT)
    trk.update(detect(paths[0], rng)[0])
    trk.set_label("A", *paths[0, 0])
    trk.set_label("B", *paths[0, 1])
    wrong = []
    for t in range(1, len(paths)):
        pois, owners = detect(paths[t], rng)
        trk.update(pois)
        if t == 5:
            _swap_by_correct(trk, paths[t])  # labels now on each other's marker
        if t == 12:
            trk.correct("A", *paths[t, 0])  # the 3D says where they really are
            trk.correct("B", *paths[t, 1])
        tracked = trk.current()
        wrong += [
            t
            for n, j in zip(tracked.names, tracked.poi_index, strict=True)
            if j >= 0 and names.index(n) not in owners[j]
        ]
    # Swapped labels follow the wrong marker 5..11, then stay right after correct().
    assert wrong == [t for t in range(5, 12) for _ in range(2)]


@pytest.mark.parametrize("tracker", TRACKER_NAMES)
def test_label_not_held_is_acquired_from_its_hint(tracker: str) -> None:
    trk = make(tracker)
    trk.reset(WIDTH, HEIGHT)
    pois = detect(
        np.array([[100.0, 100.0], [300.0, 300.0], [400.0, 100.0]]), np.random.default_rng(0)
    )[0]
    trk.update(pois)
    assert trk.set_label("A", 100, 100)
    hints = {"C": (301.0, 300.5), "D": (405.0, 100.0), "E": (100.5, 100.0)}
    tracked = trk.update(pois, hints)
    got = dict(zip(tracked.names, tracked.poi_index, strict=True))
    # C is 1.1 px from a free POI: acquired; D is 5 px away (> 3 px); E's POI is A's.
    assert sorted(got) == ["A", "C"]
    assert np.allclose(pois.xy[got["C"]], [300, 300], atol=0.5)
    assert np.allclose(pois.xy[got["A"]], [100, 100], atol=0.5)


def sharp_turn(frames: int = 21) -> np.ndarray:
    """A comes from the left along y=200 and, at (300, 200) at frame 10, turns down;
    B comes down along x=305 and, at (305, 200), turns right. After the turn each
    marker is where the other's straight-line prediction goes. ``(T, 2, 2)`` px."""
    s = 6.0 * (np.arange(frames, dtype=float) - 10)
    a = np.where(
        (s < 0)[:, None], np.stack([300 + s, 200 + 0 * s], 1), np.stack([300 + 0 * s, 200 + s], 1)
    )
    b = np.where(
        (s < 0)[:, None], np.stack([305 + 0 * s, 200 + s], 1), np.stack([305 + s, 200 + 0 * s], 1)
    )
    return np.stack([a, b], axis=1)


@pytest.mark.parametrize("tracker", TRACKER_NAMES)
def test_hints_stop_a_swap_at_a_sharp_turn(tracker: str) -> None:
    names = ["A", "B"]
    alone = run(make(tracker), sharp_turn(), names)
    assert swap_events(alone, names) == 2  # 2D prediction alone swaps both labels
    hinted = run(make(tracker), sharp_turn(), names, hints=true_hints(names))
    assert wrong_frames(hinted, names) == []
    assert sum(int(r.tracked.measured.sum()) for r in hinted) == 40


def random_walk(
    rng: np.random.Generator, markers: int = 30, frames: int = 300, dropout: float = 0.03
) -> np.ndarray:
    """Smooth random motion (damped random acceleration, bounced off the borders)
    with random dropouts of 1–8 frames. ``(T, K, 2)`` px, NaN while hidden."""
    pos = rng.uniform([40, 40], [WIDTH - 40, HEIGHT - 40], (markers, 2))
    vel = rng.normal(0, 2, (markers, 2))
    out = np.empty((frames, markers, 2))
    for t in range(frames):
        out[t] = pos
        vel = 0.95 * vel + rng.normal(0, 0.5, vel.shape)
        pos = pos + vel
        for axis, size in ((0, WIDTH), (1, HEIGHT)):
            low, high = pos[:, axis] < 10, pos[:, axis] > size - 10
            vel[low | high, axis] *= -1
            pos[:, axis] = np.clip(pos[:, axis], 10, size - 10)
    hidden = np.zeros((frames, markers), bool)
    for t, k in zip(*np.nonzero(rng.random((frames, markers)) < dropout / 4), strict=True):
        if t > 0:
            hidden[t : t + rng.integers(1, 9), k] = True
    out[hidden] = np.nan
    return out


@pytest.mark.parametrize("tracker", TRACKER_NAMES)
def test_random_walk_stress(tracker: str) -> None:
    rng = np.random.default_rng(11)
    full = random_walk(rng, dropout=0.0)
    paths = random_walk(np.random.default_rng(11))  # same motion, with dropouts
    assert np.isnan(paths).any()
    names = [f"M{k:02d}" for k in range(paths.shape[1])]
    alone = run(make(tracker), paths, names, merge_px=3.0, seed=5)
    seen_here = run(make(tracker), paths, names, merge_px=3.0, seed=5, hints=true_hints(names))
    # Hints of the markers hidden here too (the other cameras see them).
    all_hints = true_hints(names, paths=full)
    hinted = run(make(tracker), paths, names, merge_px=3.0, seed=5, hints=all_hints)
    for records in (alone, seen_here, hinted):
        assert max_labels_per_poi(records) == 1
    counts = [swap_events(r, names) for r in (alone, seen_here, hinted)]
    print(
        f"{tracker}: swaps {counts[0]} without hints, {counts[1]} with hints of visible "
        f"markers, {counts[2]} with hints of all"
    )
    assert counts[1] == 0 and counts[2] == 0
    # With hints every visible, unmerged marker is named in every frame.
    missing = 0
    for rec in hinted:
        solo = {next(iter(o)) for o in rec.owners if len(o) == 1}
        named = set(rec.tracked.measured_points())
        missing += len({names[k] for k in solo} - named)
    assert missing == 0

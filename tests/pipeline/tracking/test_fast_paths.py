"""The trackers' fast paths give the results of the code they replace, to the bit.

* :func:`associate` assigns the labels that compete with no other without the
  solver and hands the solver only the rows that compete: compared with the
  solver on the whole gated problem (the original implementation, kept here).
* A :class:`HintArray` and a plain mapping are split by one compiled pass:
  compared with the per-label reference loop.
* The Kalman filter's compiled predict/measure: compared with its numpy formulas.
"""

from __future__ import annotations

import dataclasses
from types import MappingProxyType

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from openmocap_studio.errors import InputError
from openmocap_studio.model.pois import POIs
from openmocap_studio.pipeline.tracking import TRACKERS, association, label_book
from openmocap_studio.pipeline.tracking import _kernels as kernels
from openmocap_studio.pipeline.tracking.association import associate
from openmocap_studio.pipeline.tracking.base import HintArray
from openmocap_studio.pipeline.tracking.label_book import LabelledTracker

TRACKER_NAMES = ["alpha-beta", "kalman"]


def _reference_associate(
    centers: np.ndarray, gates: np.ndarray, points: np.ndarray, sigmas: np.ndarray | None = None
) -> np.ndarray:
    """The original association: the solver on every label and point with an allowed pair."""
    centers = np.asarray(centers, np.float64).reshape(-1, 2)
    gates = np.asarray(gates, np.float64).reshape(-1)
    sigmas = gates / 3.0 if sigmas is None else np.asarray(sigmas, np.float64).reshape(-1)
    points = np.asarray(points, np.float64).reshape(-1, 2)
    m, n = len(centers), len(points)
    out = np.full(m, -1, np.int64)
    if m == 0 or n == 0:
        return out
    diff = centers[:, None, :] - points[None, :, :]
    d2 = np.einsum("mnk,mnk->mn", diff, diff)
    allowed = d2 <= (gates * gates)[:, None]
    rows = np.flatnonzero(allowed.any(axis=1))
    if not len(rows):
        return out
    cols = np.flatnonzero(allowed[rows].any(axis=0))
    sub_ok = allowed[np.ix_(rows, cols)]
    sig = sigmas[rows]
    log_term = 2.0 * np.log(sig)
    cost = 0.5 * d2[np.ix_(rows, cols)] / (sig * sig)[:, None] + log_term[:, None]
    miss = float(np.max(0.5 * (gates[rows] / sig) ** 2 + log_term))
    r, c = sub_ok.shape
    span = max(abs(miss), float(np.abs(np.where(sub_ok, cost, 0.0)).max()))
    forbidden = (2.0 * span + 1.0) * (r + 1)
    full = np.full((r, c + r), forbidden)
    full[:, :c] = np.where(sub_ok, cost, forbidden)
    full[np.arange(r), c + np.arange(r)] = miss
    ri, ci = linear_sum_assignment(full)
    hit = ci < c
    ri, ci = ri[hit], ci[hit]
    hit = sub_ok[ri, ci]
    out[rows[ri[hit]]] = cols[ci[hit]]
    return out


def _random_problem(
    rng: np.random.Generator, kind: str, m: int, n: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
    if kind == "grid":  # integer coordinates: points on gate circles, equal costs (ties)
        centers = rng.integers(0, 6, (m, 2)).astype(float)
        points = rng.integers(0, 6, (n, 2)).astype(float)
        gates = rng.integers(1, 4, m).astype(float)
        sigmas = None if rng.random() < 0.5 else rng.integers(1, 3, m).astype(float)
    elif kind == "copies":  # labels on the same spot, points on the same spot
        spots = rng.uniform(0, 10, (3, 2))
        centers = spots[rng.integers(0, 3, m)]
        points = spots[rng.integers(0, 3, n)] + rng.integers(0, 2, (n, 2))
        gates = np.full(m, 2.0)
        sigmas = None
    elif kind == "tracker":  # ~40 labels on their own blobs, a few competing wide gates
        points = rng.uniform(0, [1280, 720], (n, 2))
        on_blobs = points[: min(m, n)] + rng.normal(0, 1.0, (min(m, n), 2))
        centers = np.concatenate([on_blobs, rng.uniform(0, [1280, 720], (m - len(on_blobs), 2))])
        gates = np.where(rng.random(m) < 0.1, 73.0, np.where(rng.random(m) < 0.5, 6.0, 12.0))
        if n:
            centers[rng.random(m) < 0.1] = points[0]  # a blob several labels want
        sigmas = gates / 3.0
    else:  # uniform
        centers = rng.uniform(0, 30, (m, 2))
        points = rng.uniform(0, 30, (n, 2))
        gates = rng.uniform(1, 10, m)
        sigmas = None if rng.random() < 0.5 else rng.uniform(0.3, 5, m)
    return centers, gates, points, sigmas


@pytest.mark.parametrize("kind", ["grid", "copies", "uniform", "tracker"])
def test_associate_equals_the_solver_on_the_whole_problem(kind: str) -> None:
    rng = np.random.default_rng(["grid", "copies", "uniform", "tracker"].index(kind))
    size = 45 if kind == "tracker" else 12
    for _ in range(400 if kind == "tracker" else 3000):
        m, n = (int(v) for v in rng.integers(0, size, 2))
        problem = _random_problem(rng, kind, m, n)
        assert associate(*problem).tolist() == _reference_associate(*problem).tolist()


def test_unambiguous_frames_skip_the_solver(monkeypatch: pytest.MonkeyPatch) -> None:
    """One allowed point per label, one label per point: every allowed pair is the
    assignment (a match never costs more than a miss), no solver call; a point on
    the gate circle of the widest label (match and miss too close to call) still
    goes to the solver, which gives the answer it always gave."""
    calls = []

    def counting_solver(cost: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        calls.append(cost.shape)
        return linear_sum_assignment(cost)

    monkeypatch.setattr(association, "linear_sum_assignment", counting_solver)
    rng = np.random.default_rng(7)
    grid = np.stack(np.meshgrid(np.arange(10), np.arange(10)), -1).reshape(-1, 2)
    for trial in range(600):
        m = int(rng.integers(1, 45))
        points = rng.permutation(grid)[: m + 5] * 20.0 + rng.uniform(0, 1, (m + 5, 2))
        centers = points[:m] + rng.uniform(-4, 4, (m, 2))  # each near its own point
        gates = rng.uniform(3.0, 6.0, m)  # some points out of the gate
        sigmas = gates / rng.uniform(2.0, 4.0, m)
        on_circle = trial % 2 == 1
        if on_circle:  # the widest miss's label has its point on its gate circle
            widest = int(np.argmax(0.5 * (gates / sigmas) ** 2 + 2 * np.log(sigmas)))
            gates[widest] = np.hypot(*(centers[widest] - points[widest]))
        calls.clear()
        got = associate(centers, gates, points, sigmas).tolist()
        assert got == _reference_associate(centers, gates, points, sigmas).tolist()
        if not on_circle:
            assert calls == [], "the solver ran on an unambiguous problem"


def test_competing_labels_skip_the_solver_unless_too_close_or_too_many(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    calls = []

    def counting_solver(cost: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        calls.append(cost.shape)
        return linear_sum_assignment(cost)

    monkeypatch.setattr(association, "linear_sum_assignment", counting_solver)

    def check(centers: list, gates: list, points: list, solver: bool) -> None:
        problem = (np.array(centers, float), np.array(gates, float), np.array(points, float))
        calls.clear()
        assert associate(*problem).tolist() == _reference_associate(*problem).tolist()
        assert bool(calls) == solver

    # Two labels want one blob (the nearer wins), a third label is on its own.
    check([[0, 0], [2, 0], [50, 50]], [6, 6, 6], [[0.5, 0], [50, 50.5]], solver=False)
    # A label with two blobs in its gate next to one with one of them.
    check([[0, 0], [3, 0]], [6, 6], [[1, 0], [4, 0], [9, 9]], solver=False)
    # Two labels on the same spot with the same gate: a tie only the solver breaks.
    check([[0, 0], [0, 0], [50, 50]], [6, 6, 6], [[0.5, 0], [50, 50.5]], solver=True)
    # Seven labels in one crowd of seven blobs: 8^7 choices, too many to try.
    crowd = [[float(k), 0.0] for k in range(7)]
    check([[k + 0.1, 0.2] for k in range(7)], [20] * 7, crowd, solver=True)


def _hint_array(hints: dict[str, tuple[float, ...]]) -> HintArray:
    xy = np.array([v[:2] for v in hints.values()], np.float64).reshape(-1, 2)
    radius = np.array([v[2] if len(v) == 3 else np.nan for v in hints.values()], np.float64)
    return HintArray(tuple(hints), xy, radius)


def _random_hints(
    rng: np.random.Generator, truth: np.ndarray, names: list[str]
) -> dict[str, tuple[float, ...]]:
    """Hints near the truth for a random subset of labels: sure, unsure (12 px, inf),
    non-finite, and for labels the tracker does not hold."""
    hints: dict[str, tuple[float, ...]] = {}
    for k in rng.permutation(len(names)):
        if rng.random() < 0.3 or not np.isfinite(truth[k]).all():
            continue
        x, y = (float(v) for v in truth[k] + rng.normal(0, 0.5, 2))
        u = rng.random()
        if u < 0.1:
            hints[names[k]] = (float("nan"), y)
        elif u < 0.25:
            hints[names[k]] = (x, y, 12.0)
        elif u < 0.3:
            hints[names[k]] = (x, y, float("inf"))
        elif u < 0.33:
            hints[names[k]] = (x, y, 2.0)  # below hint_radius_px: raised to it
        else:
            hints[names[k]] = (x, y)
    return hints


def _outputs(trk: LabelledTracker, frames: list, clicks: dict) -> list[tuple]:
    out = []
    for f, (pois, hints) in enumerate(frames):
        for name, x, y in clicks.get(f, []):
            trk.set_label(name, x, y)
        tp = trk.update(pois, hints)
        out.append((tp.names, tp.xy.tobytes(), tp.poi_index.tobytes()))
    return out


@pytest.mark.parametrize("tracker", TRACKER_NAMES)
def test_hint_array_and_mapping_match_the_reference_loop(
    tracker: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    rng = np.random.default_rng(11)
    k = 30
    names = [f"M{i}" for i in range(k)]
    pos = rng.uniform(50, [1230, 670], (k, 2))
    vel = rng.normal(0, 3, (k, 2))
    frames_dict, frames_array = [], []
    for _ in range(80):
        vel += rng.normal(0, 0.7, (k, 2))
        pos += vel
        truth = pos.copy()
        truth[rng.random(k) < 0.1] = np.nan  # hidden this frame
        seen = np.flatnonzero(np.isfinite(truth).all(axis=1))
        xy = truth[rng.permutation(seen)] + rng.normal(0, 0.2, (len(seen), 2))
        hints = _random_hints(rng, pos, names)
        frames_dict.append((POIs(xy), hints or None))
        frames_array.append((POIs(xy), _hint_array(hints) if hints else None))
    clicks = {0: [(names[i], *frames_dict[0][0].xy[i]) for i in range(0, 12)]}

    def run(frames: list) -> list[tuple]:
        trk = TRACKERS.create(tracker)
        trk.reset(1280, 720)
        return _outputs(trk, frames, clicks)

    fast_dict = run(frames_dict)
    fast_array = run(frames_array)
    monkeypatch.setattr(label_book, "_parse_hints", lambda _hints: None)
    reference = run(frames_dict)
    assert fast_dict == reference
    assert fast_array == reference
    assert any(len(names_) > 20 for names_, _, _ in reference)  # labels were acquired


@pytest.mark.parametrize("tracker", TRACKER_NAMES)
def test_hint_rules_on_both_paths(tracker: str) -> None:
    """A NaN radius in a HintArray is a sure hint (as it reads as a mapping: (x, y));
    an (x, y, nan) tuple is an unsure hint whose gate matches nothing."""
    three = POIs([[100.0, 100.0], [200.0, 100.0], [300.0, 100.0]])
    for hints in (
        HintArray(("Z",), [[200.5, 100.0]], [np.nan]),
        {"Z": (200.5, 100.0)},
        MappingProxyType({"Z": (200.5, 100.0)}),
    ):
        trk = TRACKERS.create(tracker)
        trk.reset(640, 480)
        trk.update(three)
        assert trk.update(three, hints).names == ("Z",)
    trk = TRACKERS.create(tracker)
    trk.reset(640, 480)
    trk.update(three)
    assert trk.update(three, {"Z": (200.5, 100.0, float("nan"))}).names == ()
    trk.set_label("A", 100, 100)
    out = trk.update(three, {"A": (100.0, 100.0, float("nan"))})
    assert out.poi_index.tolist() == [-1] and out.xy.tolist() == [[100.0, 100.0]]


@pytest.mark.parametrize("bad", [(1.0, 2.0, 3.0, 4.0), "xy", (1.0,), (1.0, "y"), 7])
def test_malformed_hints_raise_the_reference_message(bad: object) -> None:
    trk = TRACKERS.create("alpha-beta")
    trk.reset(640, 480)
    trk.update(POIs([[1.0, 1.0]]))
    with pytest.raises(InputError, match=r"hint for 'A' is not \(x, y\) or \(x, y, radius\)"):
        trk.update(POIs([[1.0, 1.0]]), {"B": (1.0, 1.0), "A": bad})
    # Any sequence of numbers (or of numeric strings) still reads as before.
    trk.clear_labels()
    out = trk.update(POIs([[1.0, 1.0]]), {"A": iter([1.0, 1.0])})
    assert out.names == ("A",)
    out = trk.update(POIs([[9.0, 1.0]]), {"A": np.array(["9", "1.0"]), "B": [1, 1]})
    assert out.names == ("A",) and out.poi_index.tolist() == [0]


def test_search_radius_follows_params_and_image_size() -> None:
    trk = TRACKERS.create("alpha-beta")
    trk.reset(640, 480)
    assert trk.search_radius_px == pytest.approx(40.0)
    trk.update_params(search_radius=10.0)
    assert trk.search_radius_px == pytest.approx(80.0)
    trk.reset(1280, 960)
    assert trk.search_radius_px == pytest.approx(160.0)
    trk.params = dataclasses.replace(trk.params, search_radius=5.0)  # no hook called
    assert trk.search_radius_px == pytest.approx(80.0)


def test_kalman_kernels_equal_the_numpy_formulas() -> None:
    rng = np.random.default_rng(5)
    m = 200
    pos, vel, z = rng.normal(0, 300, (m, 2)), rng.normal(0, 5, (m, 2)), rng.normal(0, 300, (m, 2))
    cov = np.abs(rng.normal(0, 10, (m, 3)))
    q2, r2 = 3.0**2, 0.5**2
    a, b, c = cov[:, 0], cov[:, 1], cov[:, 2]
    want_p = np.stack([a + 2 * b + c + q2 / 4, b + c + q2 / 2, c + q2], axis=1)
    got = kernels.kalman_predict(pos, vel, cov, q2, 1)
    assert got[0].tobytes() == (pos + vel).tobytes()
    assert got[1].tobytes() == vel.tobytes()
    assert got[2].tobytes() == want_p.tobytes()
    s = a + r2
    residual = z - pos
    want_m = (
        pos + (a / s)[:, None] * residual,
        vel + (b / s)[:, None] * residual,
        np.stack([a * r2 / s, b * r2 / s, c - b * b / s], axis=1),
    )
    got = kernels.kalman_measure(pos, vel, cov, z, r2)
    for g, w in zip(got, want_m, strict=True):
        assert g.tobytes() == w.tobytes()

"""Gated optimal assignment: one POI per label, global optimum, forbidden gates, speed."""

from __future__ import annotations

import itertools
import time

import numpy as np

from openmocap_studio.pipeline.tracking.association import associate


def _costs(centers: np.ndarray, gates: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, float]:
    """Match costs ``(M, N)`` (inf beyond the gate) and the miss cost, as documented."""
    sigma = gates / 3.0
    d = np.hypot(*(centers[:, None, :] - points[None, :, :]).transpose(2, 0, 1))
    cost = 0.5 * (d / sigma[:, None]) ** 2 + 2 * np.log(sigma)[:, None]
    ok = d <= gates[:, None]
    miss = float(np.max(0.5 * 9 + 2 * np.log(sigma)[ok.any(axis=1)], initial=0.0))
    return np.where(ok, cost, np.inf), miss


def _brute_force_cost(centers: np.ndarray, gates: np.ndarray, points: np.ndarray) -> float:
    """Smallest total over every one-to-one partial matching."""
    cost, miss = _costs(centers, gates, points)
    best = np.inf
    for choice in itertools.product(range(-1, len(points)), repeat=len(centers)):
        used = [j for j in choice if j >= 0]
        if len(used) == len(set(used)):
            best = min(best, sum(miss if j < 0 else cost[i, j] for i, j in enumerate(choice)))
    return float(best)


def _cost(centers, gates, points, out) -> float:
    cost, miss = _costs(centers, gates, points)
    return float(sum(miss if j < 0 else cost[i, j] for i, j in enumerate(out)))


def test_one_poi_never_feeds_two_labels() -> None:
    # Greedy nearest-POI (the original) gives POI 0 to both labels: both are nearest to it.
    centers = np.array([[0.0, 0.0], [3.0, 0.0]])
    points = np.array([[2.0, 0.0], [6.0, 0.0]])
    out = associate(centers, np.array([10.0, 10.0]), points)
    assert out.tolist() == [0, 1]


def test_single_poi_two_labels_goes_to_the_nearer() -> None:
    out = associate(np.array([[0.0, 0.0], [3.0, 0.0]]), np.array([10.0, 10.0]), [[2.5, 0.0]])
    assert out.tolist() == [-1, 0]


def test_gate_forbids_far_points() -> None:
    out = associate(np.array([[0.0, 0.0]]), np.array([10.0]), [[10.5, 0.0]])
    assert out.tolist() == [-1]
    assert associate(np.zeros((0, 2)), np.zeros(0), [[1.0, 1.0]]).tolist() == []
    assert associate([[1.0, 1.0]], [5.0], np.zeros((0, 2))).tolist() == [-1]


def test_narrow_gate_weighs_more() -> None:
    # Label 0 has a 3D hint (gate 6 px) 0.4 px from POI 0; label 1 predicts 0.1 px from
    # POI 0 with a 40 px gate, and POI 1 is beyond label 0's gate. Plain (or
    # gate-normalised) distances would give POI 0 to label 1 and leave label 0 unmatched.
    centers = np.array([[0.0, 0.0], [0.5, 0.0]])
    points = np.array([[0.4, 0.0], [9.0, 0.0]])
    assert associate(centers, np.array([6.0, 40.0]), points).tolist() == [0, 1]
    # Alone on POI 0, the hinted label still wins it.
    assert associate(centers, np.array([6.0, 40.0]), points[:1]).tolist() == [0, -1]


def test_matches_brute_force_optimum() -> None:
    rng = np.random.default_rng(3)
    for _ in range(150):
        m, n = rng.integers(1, 5), rng.integers(0, 5)
        centers = rng.uniform(0, 20, (m, 2))
        points = rng.uniform(0, 20, (n, 2))
        gates = rng.uniform(2, 12, m)
        out = associate(centers, gates, points)
        used = out[out >= 0]
        assert len(used) == len(set(used.tolist()))
        for i, j in enumerate(out):
            if j >= 0:
                assert np.hypot(*(centers[i] - points[j])) <= gates[i] + 1e-12
        assert (
            abs(_cost(centers, gates, points, out) - _brute_force_cost(centers, gates, points))
            < 1e-9
        )


def test_fifty_labels_sixty_pois_under_a_millisecond() -> None:
    rng = np.random.default_rng(0)
    points = rng.uniform(0, [640, 480], (60, 2))
    centers = points[:50] + rng.normal(0, 3, (50, 2))
    gates = np.full(50, 40.0)  # 5 % of the 640x480 diagonal: many candidates per label
    associate(centers, gates, points)
    times = []
    for _ in range(50):
        t0 = time.perf_counter()
        out = associate(centers, gates, points)
        times.append(time.perf_counter() - t0)
    assert out.tolist() == list(range(50))
    median_ms = 1e3 * float(np.median(times))
    print(f"associate 50x60: {median_ms:.3f} ms")
    assert median_ms < 1.0

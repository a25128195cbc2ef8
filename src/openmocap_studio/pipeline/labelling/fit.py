"""Fitting a marker set to unnamed 3D points: which point is which marker.

The marker set says what distance each pair of its markers keeps (a range:
tight within a segment or a rigid body, loose across joints). Naming is a
constraint problem: an injective assignment of names to points such that every
named pair's distance is in its range. Markers already named (anchors) pin the
rest down; with none, a group of markers that keep their distances (a segment)
is matched first and the others grow from it. Distances cannot tell a subject
from its mirror image (left ↔ right): a proper rigid fit of the reference pose
(:func:`kabsch_rms`) decides between them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Bounds:
    """The distance range of every marker pair, ``(M, M)`` float64 mm each; NaN where
    unknown. ``hard``: ``(M, M)`` bool, the pair's range is tight enough to reject a
    candidate on its own (the others only count as evidence)."""

    lo: np.ndarray
    hi: np.ndarray
    hard: np.ndarray

    @classmethod
    def from_ranges(cls, lo: np.ndarray, hi: np.ndarray, max_hard_width_mm: float) -> Bounds:
        known = np.isfinite(lo) & np.isfinite(hi)
        hard = known & ((hi - lo) <= max_hard_width_mm)
        np.fill_diagonal(hard, False)
        return cls(np.asarray(lo, np.float64), np.asarray(hi, np.float64), hard)


def kabsch_rms(reference: np.ndarray, observed: np.ndarray) -> float:
    """RMS distance (mm) of ``observed`` ``(K, 3)`` from ``reference`` ``(K, 3)`` after
    the best proper rigid motion (rotation with det +1: a mirror image fits badly).
    NaN rows are left out; NaN with fewer than 3 pairs."""
    ok = np.isfinite(reference).all(axis=1) & np.isfinite(observed).all(axis=1)
    if ok.sum() < 3:
        return float("nan")
    a, b = reference[ok], observed[ok]
    a0, b0 = a - a.mean(axis=0), b - b.mean(axis=0)
    u, _, vt = np.linalg.svd(a0.T @ b0)
    d = np.sign(np.linalg.det(u @ vt)) or 1.0
    r = (u @ np.diag([1.0, 1.0, d]) @ vt).T
    return float(np.sqrt(np.mean(np.sum((a0 @ r.T - b0) ** 2, axis=1))))


def pair_checks(
    bounds: Bounds, slots_a: np.ndarray, xyz_a: np.ndarray, slots_b: np.ndarray, xyz_b: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For every (name a, point a) × (name b, point b): ``(ok, hard, known)``, each
    ``(A, B)`` bool — the distance is in range, the range is hard, it is known."""
    d = np.linalg.norm(xyz_a[:, None, :] - xyz_b[None, :, :], axis=2)
    lo = bounds.lo[np.ix_(slots_a, slots_b)]
    hi = bounds.hi[np.ix_(slots_a, slots_b)]
    known = np.isfinite(lo) & np.isfinite(hi)
    with np.errstate(invalid="ignore"):
        ok = (d >= lo) & (d <= hi)
    return ok | ~known, bounds.hard[np.ix_(slots_a, slots_b)], known


def candidate_scores(
    bounds: Bounds,
    anchor_slots: np.ndarray,
    anchor_xyz: np.ndarray,
    wanted: np.ndarray,
    points: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """How well each point fits each wanted name, given the named anchors.

    Returns ``(feasible (W, P) bool, support (W, P) int, violations (W, P) int)``:
    no hard range to an anchor broken; the ranges to anchors kept (hard ones count
    double); the loose ranges broken."""
    n_w, n_p = len(wanted), len(points)
    if not len(anchor_slots) or not n_w or not n_p:
        zeros = np.zeros((n_w, n_p), np.int64)
        return np.ones((n_w, n_p), bool), zeros, zeros
    d = np.linalg.norm(points[:, None, :] - anchor_xyz[None, :, :], axis=2)  # (P, A)
    lo = bounds.lo[np.ix_(wanted, anchor_slots)]  # (W, A)
    hi = bounds.hi[np.ix_(wanted, anchor_slots)]
    hard = bounds.hard[np.ix_(wanted, anchor_slots)]
    known = np.isfinite(lo) & np.isfinite(hi)
    with np.errstate(invalid="ignore"):
        inside = (d[None] >= lo[:, None, :]) & (d[None] <= hi[:, None, :])  # (W, P, A)
    broken = known[:, None, :] & ~inside
    feasible = ~(broken & hard[:, None, :]).any(axis=2)
    kept = known[:, None, :] & inside
    support = (kept * (1 + hard[:, None, :])).sum(axis=2)
    violations = (broken & ~hard[:, None, :]).sum(axis=2)
    return feasible, support, violations


def match_group(
    bounds: Bounds,
    slots: Sequence[int],
    points: np.ndarray,
    allowed: np.ndarray | None = None,
    *,
    limit: int = 500,
    max_steps: int = 20000,
) -> list[np.ndarray]:
    """Every injective placement of the group's names ``slots`` on ``points`` ``(P, 3)``
    whose every known pair distance is in range: ``(G,)`` int point index per name.
    ``allowed`` ``(G, P)`` bool restricts each name's points. At most ``limit``, and
    at most ``max_steps`` placements tried (a bounded cost per frame set: a crowd
    of points with loose ranges could otherwise take seconds)."""
    slots = np.asarray(slots, np.int64)
    n_g, n_p = len(slots), len(points)
    if n_g == 0 or n_p < n_g:
        return []
    d = np.linalg.norm(points[:, None, :] - points[None, :, :], axis=2)
    lo = bounds.lo[np.ix_(slots, slots)]
    hi = bounds.hi[np.ix_(slots, slots)]
    known = np.isfinite(lo) & np.isfinite(hi)
    out: list[np.ndarray] = []
    chosen = np.full(n_g, -1, np.int64)
    allow = np.ones((n_g, n_p), bool) if allowed is None else allowed

    def fits(g: int, p: int) -> bool:
        for h in range(g):
            q = chosen[h]
            if q == p:
                return False
            if known[g, h] and not (lo[g, h] <= d[p, q] <= hi[g, h]):
                return False
        return True

    steps = [0]

    def search(g: int) -> None:
        if len(out) >= limit or steps[0] >= max_steps:
            return
        if g == n_g:
            out.append(chosen.copy())
            return
        for p in np.flatnonzero(allow[g]):
            steps[0] += 1
            if steps[0] >= max_steps:
                return
            if fits(g, int(p)):
                chosen[g] = p
                search(g + 1)
        chosen[g] = -1

    search(0)
    return out


def grow(
    bounds: Bounds,
    assignment: dict[int, int],
    points: np.ndarray,
    wanted: Sequence[int],
    *,
    min_support: int = 2,
    stats: tuple[np.ndarray, np.ndarray] | None = None,
    max_misfit: float = 9.0,
) -> dict[int, int]:
    """Name more points from the names already placed (``{slot: point}``): repeatedly
    give each wanted name the one point that fits all its hard ranges to the placed
    names with the most support (and no rival within its support), until nothing
    changes. With learned ``stats`` (``(mean, sd)``, ``(M, M)`` mm), the point must
    also fit them: its distances to the placed names off by at most
    ``max_misfit`` squared spreads on average (the right point may not be among
    the candidates yet: the best of the others is then no answer).
    Returns the grown assignment (a new dict)."""
    placed = dict(assignment)
    remaining = [w for w in wanted if w not in placed]
    while remaining:
        taken = set(placed.values())
        free = np.array([p for p in range(len(points)) if p not in taken], np.int64)
        if not len(free):
            break
        slots = np.array(list(placed), np.int64)
        anchor_xyz = points[[placed[s] for s in slots]]
        w_arr = np.array(remaining, np.int64)
        feasible, support, violations = candidate_scores(
            bounds, slots, anchor_xyz, w_arr, points[free]
        )
        score = np.where(feasible & (violations == 0), support, -1)
        best: dict[int, tuple[int, int]] = {}
        for i, w in enumerate(remaining):
            order = np.argsort(-score[i])
            top = int(score[i, order[0]])
            if top < min_support:
                continue
            second = int(score[i, order[1]]) if len(order) > 1 else -1
            q = int(free[order[0]])
            if second >= top:
                # Two points keep as many ranges (a pair of alike markers, a wrist's):
                # the learned distances may still tell them apart, clearly.
                if stats is None:
                    continue  # wait for more anchors
                tied = [int(free[k]) for k in order if score[i, k] == top]
                fits = [_misfit(stats, w, points[t], slots, anchor_xyz) for t in tied]
                rank = np.argsort(fits)
                if not (fits[rank[0]] <= max_misfit and fits[rank[1]] >= 2 * fits[rank[0]] + 6):
                    continue
                q = tied[int(rank[0])]
            elif stats is not None and _misfit(stats, w, points[q], slots, anchor_xyz) > max_misfit:
                continue
            best[w] = (q, top)
        # A point wanted by two names goes to neither (unless one is clearly better).
        by_point: dict[int, list[tuple[int, int]]] = {}
        for w, (p, s) in best.items():
            by_point.setdefault(p, []).append((s, w))
        added = False
        for p, claims in by_point.items():
            claims.sort(reverse=True)
            if len(claims) > 1 and claims[0][0] == claims[1][0]:
                continue
            placed[claims[0][1]] = p
            added = True
        if not added:
            break
        remaining = [w for w in remaining if w not in placed]
    return placed


def _misfit(
    stats: tuple[np.ndarray, np.ndarray],
    slot: int,
    point: np.ndarray,
    anchors: np.ndarray,
    anchor_xyz: np.ndarray,
    telling: int = 6,
) -> float:
    """Mean squared spreads the distances of ``point`` (as name ``slot``) to the
    anchors are off, over its ``telling`` pairs with the smallest spreads (0 with
    no statistics)."""
    mean, sd = stats
    mu, sg = mean[slot, anchors], sd[slot, anchors]
    known = np.flatnonzero(np.isfinite(mu) & np.isfinite(sg))
    if not len(known):
        return 0.0
    # Its neighbours say the most (the pairs that vary least); far markers' loose
    # distances would dilute them.
    known = known[np.argsort(sg[known])[:telling]]
    d = np.linalg.norm(anchor_xyz[known] - point, axis=1)
    z = (d - mu[known]) / sg[known]
    return float(np.mean(np.minimum(z * z, 100.0)))


def consistency(
    bounds: Bounds, slots: np.ndarray, xyz: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """For named points ``xyz`` ``(N, 3)`` of ``slots`` ``(N,)``: ``(broken, hard)``
    ``(N,)`` int — how many hard ranges each breaks, and how many it has."""
    ok, hard, known = pair_checks(bounds, slots, xyz, slots, xyz)
    np.fill_diagonal(hard, False)
    hard &= known
    return (hard & ~ok).sum(axis=1), hard.sum(axis=1)


def refine_by_swaps(
    mean: np.ndarray,
    sd: np.ndarray,
    assignment: dict[int, int],
    points: np.ndarray,
    *,
    min_gain: float = 4.0,
    max_misfit: float = 16.0,
    max_rounds: int = 50,
) -> dict[int, int]:
    """Improve a labelling with every pair statistic known: swap the points of two
    names while that lowers the total misfit by ``min_gain`` (squared spreads), then
    drop a name whose mean misfit to the others is over ``max_misfit`` (it sits on a
    point no name fits). ``mean``/``sd``: ``(M, M)`` mm, each pair's usual distance
    and spread, NaN unknown. Markers close together (a foot's) keep distances to
    each other alike; their distances to the rest tell them apart.

    Returns a new assignment ``{slot: point}``."""
    placed = dict(assignment)
    for _ in range(max_rounds):
        slots = np.array(list(placed), np.int64)
        if len(slots) < 3:
            return placed
        where = np.array([placed[s] for s in slots], np.int64)
        xyz = points[where]
        d = np.linalg.norm(xyz[:, None] - xyz[None], axis=2)  # (N, N) point-point
        mu = mean[np.ix_(slots, slots)]  # (N name, N other name)
        sg = sd[np.ix_(slots, slots)]
        known = np.isfinite(mu) & np.isfinite(sg)
        np.fill_diagonal(known, False)
        # A swap gains at most what its two names cost where they are (a cost is
        # never negative): when no two cost min_gain together, no swap can, and the
        # (N, N, N) costs below need not be made (the usual case: nothing swapped).
        with np.errstate(invalid="ignore"):
            z_here = (d - mu) / sg  # (a, k): name a on its own point
        here = np.where(known, np.minimum(z_here * z_here, 100.0), 0.0).sum(axis=1)
        if np.sort(here)[-2:].sum() < min_gain:
            break
        # cost[a, q]: name a put on name q's point, against every other name k.
        with np.errstate(invalid="ignore"):
            z = (d[None, :, :] - mu[:, None, :]) / sg[:, None, :]  # (a, q, k)
        z2 = np.where(known[:, None, :], np.minimum(z * z, 100.0), 0.0)
        n = len(slots)
        own = np.arange(n)
        # Leave out k = a and k = q (the pair itself moves together in a swap).
        z2[own, :, own] = 0.0
        z2[:, own, own] = 0.0
        cost = z2.sum(axis=2)  # (a, q)
        here = cost[own, own]
        gain = here[:, None] + here[None, :] - cost - cost.T  # swap a <-> b
        np.fill_diagonal(gain, 0.0)
        a, b = np.unravel_index(int(np.argmax(gain)), gain.shape)
        if gain[a, b] < min_gain:
            break
        sa, sb = int(slots[a]), int(slots[b])
        placed[sa], placed[sb] = placed[sb], placed[sa]
    if max_misfit == np.inf:
        return placed  # (every misfit is finite: none would be dropped)
    costs = name_costs(mean, sd, placed, points)
    return {s: q for s, q in placed.items() if costs.get(s, 0.0) <= max_misfit}


def name_costs(
    mean: np.ndarray,
    sd: np.ndarray,
    assignment: dict[int, int],
    points: np.ndarray,
    *,
    telling: int | None = None,
) -> dict[int, float]:
    """``{slot: misfit}``: each placed name's mean squared number of spreads its
    distances to the other placed names are off (0 when none is known); with
    ``telling``, over only that many of its pairs with the smallest spreads (its
    neighbours: far markers' loose distances would dilute them)."""
    slots = np.array(list(assignment), np.int64)
    if len(slots) < 2:
        return dict.fromkeys(assignment, 0.0)
    xyz = points[[assignment[s] for s in slots]]
    d = np.linalg.norm(xyz[:, None] - xyz[None], axis=2)
    mu, sg = mean[np.ix_(slots, slots)], sd[np.ix_(slots, slots)]
    known = np.isfinite(mu) & np.isfinite(sg)
    np.fill_diagonal(known, False)
    with np.errstate(invalid="ignore"):
        z = (d - mu) / sg
    z2 = np.where(known, np.minimum(z * z, 100.0), 0.0)
    if telling is not None:
        order = np.argsort(np.where(known, sg, np.inf), axis=1)[:, :telling]
        rows = np.arange(len(slots))[:, None]
        z2, known = z2[rows, order], known[rows, order]
    count = known.sum(axis=1)
    cost = np.where(count > 0, (z2 * known).sum(axis=1) / np.maximum(count, 1), 0.0)
    return {int(s): float(c) for s, c in zip(slots, cost, strict=True)}

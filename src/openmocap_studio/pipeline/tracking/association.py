"""Gated global assignment of POIs to labels: the one association all trackers share.

The original OpenMoCap gave each label the nearest POI within its radius in a
greedy loop, so two labels could take the same POI and the first label in the
loop won a conflict. Here every frame is one optimal assignment problem
(``scipy.optimize.linear_sum_assignment``): each POI feeds at most one label,
and conflicts go to the assignment with the smallest total cost.

Costs are distances divided by each label's gate radius, so a label whose
centre is reliable (a 3D hint, ~0.5 px, gate of a few px) weighs more than one
coasting on a 2D prediction with a wide search radius. A label may also stay
unassigned at cost 1 (the cost of a POI right on its gate), which keeps one
label's miss from forcing a chain of wrong matches on its neighbours.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment


def associate(centers: np.ndarray, gates: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Match labels to points one-to-one, minimising the total gated cost.

    Args:
        centers: ``(M, 2)`` float64 px, where each label is expected (its
            prediction, or its hint).
        gates: ``(M,)`` float64 px > 0, each label's gate radius: points farther
            than that from its centre are forbidden to it.
        points: ``(N, 2)`` float64 px, the candidate POI centroids.

    Returns:
        ``(M,)`` int64 index into ``points`` for each label, -1 for no match. No
        index appears twice.
    """
    centers = np.asarray(centers, np.float64).reshape(-1, 2)
    gates = np.asarray(gates, np.float64).reshape(-1)
    points = np.asarray(points, np.float64).reshape(-1, 2)
    m, n = len(centers), len(points)
    out = np.full(m, -1, np.int64)
    if m == 0 or n == 0:
        return out
    diff = centers[:, None, :] - points[None, :, :]
    cost = np.sqrt(np.einsum("mnk,mnk->mn", diff, diff)) / gates[:, None]
    allowed = cost <= 1.0
    # Only labels and points with at least one allowed pair take part: keeps
    # the solver's problem small when most labels have a single candidate.
    rows = np.flatnonzero(allowed.any(axis=1))
    if not len(rows):
        return out
    cols = np.flatnonzero(allowed[rows].any(axis=0))
    sub_ok = allowed[np.ix_(rows, cols)]
    r, c = sub_ok.shape
    # Any forbidden entry costs more than every feasible total (each ≤ 1 per row),
    # and a feasible total always exists (every row may take its own miss column).
    forbidden = 2.0 * r + 2.0
    full = np.full((r, c + r), forbidden)
    full[:, :c] = np.where(sub_ok, cost[np.ix_(rows, cols)], forbidden)
    full[np.arange(r), c + np.arange(r)] = 1.0
    ri, ci = linear_sum_assignment(full)
    hit = ci < c
    ri, ci = ri[hit], ci[hit]
    hit = sub_ok[ri, ci]
    out[rows[ri[hit]]] = cols[ci[hit]]
    return out

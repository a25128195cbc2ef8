"""Gated global assignment of POIs to labels: the one association all trackers share.

The original OpenMoCap gave each label the nearest POI within its radius in a
greedy loop, so two labels could take the same POI and the first label in the
loop won a conflict. Here every frame is one optimal assignment problem
(``scipy.optimize.linear_sum_assignment``): each POI feeds at most one label,
and conflicts go to the assignment with the smallest total cost.

Each label has a centre (its prediction, or its 3D hint), a gate radius
beyond which POIs are forbidden to it, and a spread ``sigma`` (px). The cost
of a match is its negative log-likelihood under an isotropic Gaussian,
``0.5 (d / sigma)² + 2 ln sigma``: a label whose centre is reliable (a 3D hint,
~0.5 px) beats one coasting on a wide 2D prediction for a POI both could
explain, even when the POI happens to sit closer to the wide one's centre.
Leaving a label unmatched costs the same for every label: the highest cost
any allowed match can have, so a label takes a POI inside its gate unless
another label needs it more.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment


def associate(
    centers: np.ndarray,
    gates: np.ndarray,
    points: np.ndarray,
    sigmas: np.ndarray | None = None,
) -> np.ndarray:
    """Match labels to points one-to-one, minimising the total gated cost.

    Args:
        centers: ``(M, 2)`` float64 px, where each label is expected (its
            prediction, or its hint).
        gates: ``(M,)`` float64 px > 0, each label's gate radius: points farther
            than that from its centre are forbidden to it.
        points: ``(N, 2)`` float64 px, the candidate POI centroids.
        sigmas: ``(M,)`` float64 px > 0, the spread of each label's centre;
            ``gates / 3`` when not given.

    Returns:
        ``(M,)`` int64 index into ``points`` for each label, -1 for no match. No
        index appears twice.
    """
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
    # Only labels and points with at least one allowed pair take part: keeps
    # the solver's problem small when most labels have a single candidate.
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
    # A forbidden entry costs more than any feasible total, and a feasible total
    # always exists (every row may take its own miss column).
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

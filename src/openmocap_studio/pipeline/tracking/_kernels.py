"""Compiled gating for :func:`~openmocap_studio.pipeline.tracking.association.associate`.

Imported lazily by :mod:`association` (importing numba costs about half a second).
The kernels are ``nogil`` (one tracker per camera thread) and ``cache=True``
(compiled once per machine).

Every float is computed with the same IEEE operations in the same order as the
numpy expressions the association was first written with (``dx * dx + dy * dy``
is what ``np.einsum`` gives for two terms; ``x ** 2`` is ``x * x``; no fastmath,
so no fused multiply-add), so the cost matrix handed to the solver, and hence
the assignment, is bit for bit the same. Logarithms are taken by numpy outside
(numba's ``log`` may differ from numpy's in the last bit).
"""

from __future__ import annotations

import numpy as np
from numba import njit

# Return codes of gate_and_cost.
NO_PAIRS = 0  # no label has an allowed point: nothing matched
SOLVED = 1  # unambiguous: ``out`` holds the assignment
SOLVE = 2  # ambiguous: solve the returned matrix


@njit(cache=True, nogil=True)
def gate_and_cost(
    centers: np.ndarray,
    gates: np.ndarray,
    sigmas: np.ndarray,
    log_terms: np.ndarray,
    points: np.ndarray,
    out: np.ndarray,
) -> tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Gate every label/point pair and either assign directly or build the solver's matrix.

    Args:
        centers: ``(M, 2)`` float64 px, contiguous.
        gates: ``(M,)`` float64 px.
        sigmas: ``(M,)`` float64 px.
        log_terms: ``(M,)`` float64, ``2 ln sigma`` (numpy's log).
        points: ``(N, 2)`` float64 px, contiguous, ``N > 0``.
        out: ``(M,)`` int64, all -1; filled in when the result is :data:`SOLVED`.

    Returns:
        ``(code, full, allowed, rows, cols)``: the code; for :data:`SOLVE` the
        ``(R, C + R)`` cost matrix (the match costs of the R labels with an allowed
        point against the C points allowed to any label, then one miss column per
        label, forbidden entries large), the ``(R, C)`` allowed mask and the label
        and point indices of its rows and columns (ascending).
    """
    m = centers.shape[0]
    n = points.shape[0]
    d2 = np.empty((m, n))
    allowed = np.zeros((m, n), np.bool_)
    row_count = np.zeros(m, np.int64)
    col_count = np.zeros(n, np.int64)
    for i in range(m):
        cx = centers[i, 0]
        cy = centers[i, 1]
        g2 = gates[i] * gates[i]
        for j in range(n):
            dx = cx - points[j, 0]
            dy = cy - points[j, 1]
            d = dx * dx + dy * dy
            d2[i, j] = d
            if d <= g2:
                allowed[i, j] = True
                row_count[i] += 1
                col_count[j] += 1
    r = 0
    ambiguous = False
    for i in range(m):
        if row_count[i] > 0:
            r += 1
            if row_count[i] > 1:
                ambiguous = True
    c = 0
    for j in range(n):
        if col_count[j] > 0:
            c += 1
            if col_count[j] > 1:
                ambiguous = True
    rows = np.empty(r, np.int64)
    cols = np.empty(c, np.int64)
    empty = np.empty((0, 0))
    empty_ok = np.empty((0, 0), np.bool_)
    if r == 0:
        return NO_PAIRS, empty, empty_ok, rows, cols
    k = 0
    for i in range(m):
        if row_count[i] > 0:
            rows[k] = i
            k += 1
    k = 0
    for j in range(n):
        if col_count[j] > 0:
            cols[k] = j
            k += 1

    # Leaving a label unmatched costs the highest cost any allowed match can have.
    miss = -np.inf
    for a in range(r):
        i = rows[a]
        q = gates[i] / sigmas[i]
        v = 0.5 * (q * q) + log_terms[i]
        if v > miss:
            miss = v
    # Match costs; span and the smallest entry of the matrix as the solver sees it.
    cost = np.zeros((r, c))
    span = abs(miss)
    low = miss
    for a in range(r):
        i = rows[a]
        s2 = sigmas[i] * sigmas[i]
        lt = log_terms[i]
        for b in range(c):
            j = cols[b]
            if allowed[i, j]:
                v = 0.5 * d2[i, j] / s2 + lt
                cost[a, b] = v
                if abs(v) > span:
                    span = abs(v)
                if v < low:
                    low = v

    if not ambiguous:
        # Each label has one allowed point and no other label wants it. The
        # solver (shortest augmenting paths from each row in turn) then finds
        # every row's sink in its first step without moving a dual variable, so
        # each label simply takes the cheaper of its point and its miss column,
        # the point on a tie; the solver first shifts the matrix by its minimum,
        # so compare the shifted values as it does.
        for a in range(r):
            i = rows[a]
            for b in range(c):
                if allowed[i, cols[b]]:
                    if cost[a, b] - low <= miss - low:
                        out[i] = cols[b]
                    break
        return SOLVED, empty, empty_ok, rows, cols

    # A forbidden entry costs more than any feasible total, and a feasible total
    # always exists (every row may take its own miss column).
    forbidden = (2.0 * span + 1.0) * (r + 1)
    full = np.full((r, c + r), forbidden)
    sub_ok = np.zeros((r, c), np.bool_)
    for a in range(r):
        i = rows[a]
        for b in range(c):
            if allowed[i, cols[b]]:
                full[a, b] = cost[a, b]
                sub_ok[a, b] = True
        full[a, c + a] = miss
    return SOLVE, full, sub_ok, rows, cols


@njit(cache=True, nogil=True)
def scatter(
    col_of_row: np.ndarray, sub_ok: np.ndarray, rows: np.ndarray, cols: np.ndarray, out: np.ndarray
) -> None:
    """Write the solver's ``(R,)`` column per row into ``out`` ``(M,)``: real, allowed
    columns only (a miss column, index ≥ C, leaves -1)."""
    c = cols.shape[0]
    for a in range(col_of_row.shape[0]):
        b = col_of_row[a]
        if b < c and sub_ok[a, b]:
            out[rows[a]] = cols[b]

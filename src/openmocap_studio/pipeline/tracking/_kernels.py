"""Compiled inner loops of the trackers: gating and association, hint splitting,
the per-label state after association, the Kalman filter's equations.

Imported lazily (importing numba costs about half a second). The kernels are
``cache=True`` (compiled once per machine) and not ``nogil``: they take microseconds
on the capture thread, and releasing the lock around each let a camera thread take
it for up to a switch interval (1 ms) per call.

Every float is computed with the same IEEE operations in the same order as the
numpy expressions these loops replace (``dx * dx + dy * dy`` is what
``np.einsum`` gives for two terms; ``x ** 2`` is ``x * x``; no fastmath, so no
fused multiply-add), so the trackers' outputs, and the cost matrix handed to the
solver, are bit for bit the same. Logarithms are taken by numpy outside
(numba's ``log`` may differ from numpy's in the last bit). With
``error_model="numpy"`` a division by zero gives inf/NaN as in numpy instead of
raising (and the loops carry no zero checks)."""

from __future__ import annotations

import numpy as np
from numba import njit

# Return codes of gate_and_cost.
SOLVED = 0  # ``out`` holds the assignment
SOLVE = 1  # labels compete: solve the returned matrix, then scatter()

# A match decided without the solver must beat (or lose to) the miss cost by more
# than this, relative to the forbidden cost (the largest number in the problem):
# far beyond any rounding a solver can make, so its unique optimum is certain.
# Closer calls (a point on the gate circle of the widest label, two labels with
# the same cost for a blob) go to the solver.
_MARGIN = 1e-9
# Competing labels are settled without the solver by trying every assignment of
# their group when it has at most this many.
_MAX_TRIALS = 1024


@njit(cache=True, error_model="numpy")
def _root(parent: np.ndarray, k: int) -> int:
    while parent[k] != k:
        parent[k] = parent[parent[k]]  # path halving
        k = parent[k]
    return k


@njit(cache=True, error_model="numpy")
def _solve_components(
    cost: np.ndarray,
    allowed: np.ndarray,
    row_count: np.ndarray,
    miss: float,
    margin: float,
    out: np.ndarray,
) -> bool:
    """The optimal assignment, group by group, when it is certain.

    Labels and points joined by allowed pairs form independent groups: the
    optimum of the whole problem is each group's optimum. A group's optimum is
    found by trying every one-to-one choice of its labels (an allowed point each,
    or the miss); it is certain when it beats the next best choice by more than
    ``margin`` (then every exact solver finds it, whatever its order of work or
    its rounding). Writes the certain optimum into ``out`` ``(M,)`` and returns
    True, or returns False (``out`` partly written) when some group is too close
    to call or too large to try: the caller then asks the solver.

    Args:
        cost: ``(M, N)`` match costs, read where ``allowed``.
        allowed: ``(M, N)`` bool.
        row_count: ``(M,)`` allowed points per label.
        miss: the cost of leaving a label unmatched.
        margin: the smallest gap to the next best total that counts as certain.
        out: ``(M,)`` int64, -1 on entry.
    """
    m, n = allowed.shape
    parent = np.arange(m + n)
    for i in range(m):
        for j in range(n):
            if allowed[i, j]:
                a = _root(parent, i)
                b = _root(parent, m + j)
                if a != b:
                    parent[b] = a
    root = np.empty(m, np.int64)
    for i in range(m):
        root[i] = _root(parent, i)
    done = np.zeros(m, np.bool_)
    members = np.empty(m, np.int64)
    options = np.empty((m, n + 1), np.int64)  # allowed points of each member, then -1
    n_options = np.empty(m, np.int64)
    pick = np.empty(m, np.int64)
    best_pick = np.empty(m, np.int64)
    used = np.zeros(n, np.bool_)
    for first in range(m):
        if row_count[first] == 0 or done[first]:
            continue
        k = 0
        trials = 1
        for i in range(first, m):
            if row_count[i] > 0 and root[i] == root[first]:
                done[i] = True
                members[k] = i
                w = 0
                for j in range(n):
                    if allowed[i, j]:
                        options[k, w] = j
                        w += 1
                options[k, w] = -1
                n_options[k] = w + 1
                trials *= w + 1
                k += 1
                if trials > _MAX_TRIALS:
                    return False
        # Every choice, odometer order; a point taken twice is no choice.
        best = np.inf
        second = np.inf
        for t in range(k):
            pick[t] = 0
        while True:
            total = 0.0
            ok = True
            for t in range(k):
                j = options[t, pick[t]]
                if j < 0:
                    total += miss
                elif used[j]:
                    ok = False
                else:
                    used[j] = True
                    total += cost[members[t], j]
            for t in range(k):
                j = options[t, pick[t]]
                if j >= 0:
                    used[j] = False
            if ok:
                if total < best:
                    second = best
                    best = total
                    for t in range(k):
                        best_pick[t] = pick[t]
                elif total < second:
                    second = total
            t = 0
            while t < k:
                pick[t] += 1
                if pick[t] < n_options[t]:
                    break
                pick[t] = 0
                t += 1
            if t == k:
                break
        if not (second - best > margin):
            return False
        for t in range(k):
            out[members[t]] = options[t, best_pick[t]]
    return True


@njit(cache=True, error_model="numpy")
def gate_and_cost(
    centers: np.ndarray,
    gates: np.ndarray,
    sigmas: np.ndarray,
    log_terms: np.ndarray,
    points: np.ndarray,
    out: np.ndarray,
) -> tuple[int, np.ndarray, np.ndarray, float]:
    """Gate every label/point pair; assign directly when no label competes, else build
    the solver's matrix.

    The problem is the one :func:`associate` always solved: the R labels with an
    allowed point (ascending) against the C points allowed to any label
    (ascending) then one miss column per label, ``(R, C + R)``, forbidden
    entries large. When each label has at most one allowed point and no point is
    allowed to two labels, the rows are independent: each label takes its point
    when that costs less than the miss, which is the unique optimum, the answer
    of any exact solver (when a match and the miss are too close to call, the
    matrix goes to the solver after all). Otherwise the whole matrix is returned,
    entry for entry the one built with numpy before (same operations, same
    order), so the solver answers as it always did, ties included.

    Args:
        centers: ``(M, 2)`` float64 px, C-contiguous.
        gates: ``(M,)`` float64 px.
        sigmas: ``(M,)`` float64 px.
        log_terms: ``(M,)`` float64, ``2 ln sigma`` (numpy's log).
        points: ``(N, 2)`` float64 px, C-contiguous, ``N > 0``.
        out: ``(M,)`` int64, all -1: receives the assignment when :data:`SOLVED`.

    Returns:
        ``(code, full, index, forbidden)``: :data:`SOLVED`, or :data:`SOLVE` with
        the ``(R, C + R)`` matrix, ``index`` ``(R + C,)`` int64: the label of each
        row, then the point of each of the C columns, and the forbidden cost.
    """
    m = centers.shape[0]
    n = points.shape[0]
    empty = np.empty((0, 0))
    no_index = np.empty(0, np.int64)
    cost = np.empty((m, n))
    allowed = np.zeros((m, n), np.bool_)
    row_count = np.zeros(m, np.int64)
    row_point = np.full(m, -1, np.int64)  # the (last) allowed point of each label
    col_count = np.zeros(n, np.int64)
    for i in range(m):
        cx = centers[i, 0]
        cy = centers[i, 1]
        g2 = gates[i] * gates[i]
        s2 = sigmas[i] * sigmas[i]
        lt = log_terms[i]
        for j in range(n):
            dx = cx - points[j, 0]
            dy = cy - points[j, 1]
            d2 = dx * dx + dy * dy  # as np.einsum("mnk,mnk->mn") (no fused multiply-add)
            if d2 <= g2:
                allowed[i, j] = True
                cost[i, j] = 0.5 * d2 / s2 + lt
                row_count[i] += 1
                row_point[i] = j
                col_count[j] += 1
    r = 0
    ambiguous = False
    for i in range(m):
        if row_count[i] > 0:
            r += 1
            if row_count[i] > 1:
                ambiguous = True
    if r == 0:
        return SOLVED, empty, no_index, 0.0
    c = 0
    col_of_point = np.full(n, -1, np.int64)
    for j in range(n):
        if col_count[j] > 0:
            col_of_point[j] = c
            c += 1
            if col_count[j] > 1:
                ambiguous = True

    # Leaving a label unmatched costs the highest cost any allowed match can have.
    miss = -np.inf
    for i in range(m):
        if row_count[i] > 0:
            q = gates[i] / sigmas[i]
            v = 0.5 * (q * q) + log_terms[i]  # 0.5 * (gate / sigma) ** 2 + 2 ln sigma
            if v > miss:
                miss = v
    span = abs(miss)
    for i in range(m):
        if row_count[i] > 0:
            for j in range(n):
                if allowed[i, j] and abs(cost[i, j]) > span:
                    span = abs(cost[i, j])
    # A forbidden entry costs more than any feasible total, and a feasible total
    # always exists (every row may take its own miss column).
    forbidden = (2.0 * span + 1.0) * (r + 1)

    margin = _MARGIN * forbidden
    if not ambiguous:
        certain = True
        for i in range(m):
            if row_count[i] > 0:
                j = row_point[i]
                if cost[i, j] < miss - margin:
                    out[i] = j
                elif cost[i, j] <= miss + margin:
                    certain = False
    else:
        certain = _solve_components(cost, allowed, row_count, miss, margin, out)
    if certain:
        return SOLVED, empty, no_index, 0.0
    out[:] = -1

    full = np.full((r, c + r), forbidden)
    index = np.empty(r + c, np.int64)
    a = 0
    for i in range(m):
        if row_count[i] == 0:
            continue
        for j in range(n):
            if allowed[i, j]:
                full[a, col_of_point[j]] = cost[i, j]
        full[a, c + a] = miss
        index[a] = i
        a += 1
    for j in range(n):
        if col_of_point[j] >= 0:
            index[r + col_of_point[j]] = j
    return SOLVE, full, index, forbidden


@njit(cache=True, error_model="numpy")
def scatter(
    col_of_row: np.ndarray, full: np.ndarray, index: np.ndarray, forbidden: float, out: np.ndarray
) -> None:
    """Write the solver's column ``(K,)`` of each row of ``full`` ``(K, C + R)`` into
    ``out`` ``(M,)``: a point column with an allowed entry gives that point; a miss
    column (or a ``forbidden`` entry, which a feasible problem never uses) leaves -1."""
    k = full.shape[0]
    c = index.shape[0] - k
    for a in range(k):
        b = col_of_row[a]
        if b < c and full[a, b] < forbidden:
            out[index[a]] = index[k + b]


@njit(cache=True, error_model="numpy")
def split_hints(
    rows_of_hint: np.ndarray,
    xy: np.ndarray,
    radius: np.ndarray,
    sure: np.ndarray,
    hint_px: float,
    search_px: float,
    unsure_scale: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Split one camera's hints into those of held labels and those that may start one.

    Args:
        rows_of_hint: ``(H,)`` int64 the row of each hint's label, -1 when not held.
        xy: ``(H, 2)`` float64 px; a hint with a non-finite coordinate is ignored.
        radius: ``(H,)`` float64 px gate of an unsure hint.
        sure: ``(H,)`` bool the hint is sure (gate ``hint_px``), or empty: the NaN
            radii are the sure hints (a :class:`HintArray`).
        hint_px: the gate of a sure hint, px.
        search_px: the largest gate, px.
        unsure_scale: an unsure hint's radius is multiplied by this (1.0: as given;
            more for a hint several frames ahead).

    Returns:
        ``(rows, held_xy, gates, new)``: for the held labels with a hint, in hint
        order, their rows ``(K,)``, hints ``(K, 2)`` px and gates ``(K,)`` px
        (``min(max(radius * unsure_scale, hint_px), search_px)`` with ``hint_px`` for a sure
        hint, compared as Python's ``min``/``max`` do: an unsure NaN stays NaN);
        and the indices ``(L,)`` of the sure hints of labels not held, in hint order.
    """
    h = rows_of_hint.shape[0]
    nan_is_sure = sure.shape[0] == 0
    rows = np.empty(h, np.int64)
    held_xy = np.empty((h, 2))
    gates = np.empty(h)
    new = np.empty(h, np.int64)
    k = 0
    n_new = 0
    for i in range(h):
        x = xy[i, 0]
        y = xy[i, 1]
        if not (np.isfinite(x) and np.isfinite(y)):
            continue
        r = radius[i]
        is_sure = (r != r) if nan_is_sure else sure[i]
        row = rows_of_hint[i]
        if row < 0:
            if is_sure:  # only a sure hint starts a label
                new[n_new] = i
                n_new += 1
            continue
        g = hint_px if is_sure else r * unsure_scale
        if hint_px > g:  # max(g, hint_px)
            g = hint_px
        if search_px < g:  # min(g, search_px)
            g = search_px
        rows[k] = row
        held_xy[k, 0] = x
        held_xy[k, 1] = y
        gates[k] = g
        k += 1
    return rows[:k], held_xy[:k], gates[:k], new[:n_new]


@njit(cache=True, error_model="numpy")
def free_points_near(
    centers: np.ndarray, radius: float, points: np.ndarray, poi_of_row: np.ndarray
) -> np.ndarray:
    """The points no label holds, when one of them lies within ``radius`` px of a centre.

    Args:
        centers: ``(L, 2)`` float64 px.
        radius: px; the gate test is :func:`gate_and_cost`'s.
        points: ``(N, 2)`` float64 px.
        poi_of_row: ``(M,)`` int64 the point each label holds, -1 for none.

    Returns:
        ``(F,)`` int64 ascending indices of the free points, or empty when none of
        them is near a centre (an assignment would match nothing).
    """
    n = points.shape[0]
    taken = np.zeros(n, np.bool_)
    for i in range(poi_of_row.shape[0]):
        if poi_of_row[i] >= 0:
            taken[poi_of_row[i]] = True
    r2 = radius * radius
    near = False
    n_free = 0
    for j in range(n):
        if taken[j]:
            continue
        n_free += 1
        if not near:
            for i in range(centers.shape[0]):
                dx = centers[i, 0] - points[j, 0]
                dy = centers[i, 1] - points[j, 1]
                if dx * dx + dy * dy <= r2:
                    near = True
                    break
    if not near:
        return np.empty(0, np.int64)
    free = np.empty(n_free, np.int64)
    k = 0
    for j in range(n):
        if not taken[j]:
            free[k] = j
            k += 1
    return free


@njit(cache=True, error_model="numpy")
def hint_centers(
    pos: np.ndarray,
    gates: np.ndarray,
    sigmas: np.ndarray,
    hint_rows: np.ndarray,
    hint_xy: np.ndarray,
    hint_gates: np.ndarray,
) -> np.ndarray:
    """The association's centres ``(M, 2)`` px: the predictions ``pos`` with the hints
    ``hint_xy`` ``(K, 2)`` px in rows ``hint_rows`` ``(K,)``, whose ``gates`` and
    ``sigmas`` ``(M,)`` px become ``hint_gates`` ``(K,)`` and a third of it (in place)."""
    centers = pos.copy()
    for k in range(hint_rows.shape[0]):
        i = hint_rows[k]
        centers[i, 0] = hint_xy[k, 0]
        centers[i, 1] = hint_xy[k, 1]
        gates[i] = hint_gates[k]
        sigmas[i] = hint_gates[k] / 3.0
    return centers


@njit(cache=True, error_model="numpy")
def settle(
    assign: np.ndarray,
    pos_m: np.ndarray,
    vel_m: np.ndarray,
    ext_m: np.ndarray,
    pos_p: np.ndarray,
    vel_p: np.ndarray,
    ext_p: np.ndarray,
    hint_rows: np.ndarray,
    centers: np.ndarray,
    coast: np.ndarray,
    steps: int,
    max_coast: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """Each label's state after this frame's association.

    Args:
        assign: ``(M,)`` int64 POI of each label, -1 for none.
        pos_m, vel_m, ext_m: ``(M, 2)``, ``(M, 2)``, ``(M, K)`` the states updated with
            their POIs (read for the measured rows only).
        pos_p, vel_p, ext_p: the predicted states, same shapes.
        hint_rows: ``(H,)`` int64 rows with a hint; ``centers`` ``(M, 2)`` px holds it.
        coast: ``(M,)`` int64 frames since each label's last POI, before this frame.
        steps: frames since the last update (a coasting label's count grows by it).
        max_coast: frames a label may coast.

    Returns:
        ``(pos, vel, ext, coast, kept)``: new arrays, a measured label's updated
        state, a coasting one's prediction (on its hint when it has one: the other
        cameras see it there), the new coast counts, and how many labels are within
        ``max_coast``.
    """
    m = assign.shape[0]
    width = ext_p.shape[1]
    pos = np.empty((m, 2))
    vel = np.empty((m, 2))
    ext = np.empty((m, width))
    new_coast = np.empty(m, np.int64)
    hinted = np.zeros(m, np.bool_)
    for k in range(hint_rows.shape[0]):
        hinted[hint_rows[k]] = True
    kept = 0
    for i in range(m):
        if assign[i] >= 0:
            pos[i, 0] = pos_m[i, 0]
            pos[i, 1] = pos_m[i, 1]
            vel[i, 0] = vel_m[i, 0]
            vel[i, 1] = vel_m[i, 1]
            for w in range(width):
                ext[i, w] = ext_m[i, w]
            new_coast[i] = 0
        else:
            if hinted[i]:
                pos[i, 0] = centers[i, 0]
                pos[i, 1] = centers[i, 1]
            else:
                pos[i, 0] = pos_p[i, 0]
                pos[i, 1] = pos_p[i, 1]
            vel[i, 0] = vel_p[i, 0]
            vel[i, 1] = vel_p[i, 1]
            for w in range(width):
                ext[i, w] = ext_p[i, w]
            new_coast[i] = coast[i] + steps
        if new_coast[i] <= max_coast:
            kept += 1
    return pos, vel, ext, new_coast, kept


@njit(cache=True, error_model="numpy")
def kalman_predict(
    pos: np.ndarray, vel: np.ndarray, cov: np.ndarray, q2: float, steps: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:meth:`KalmanTracker._predict` (same operations, same order): ``(M, 2)`` px,
    ``(M, 2)`` px/frame, ``(M, 3)`` covariance ``(P_pp, P_pv, P_vv)``, ``q2`` px²/frame⁴,
    ``steps`` frames ahead (≥ 1).

    One frame: ``F = [[1, 1], [0, 1]]``, ``Q = q2 [[1/4, 1/2], [1/2, 1]]``. ``T`` frames
    (the one-frame model applied ``T`` times, in closed form): ``F = [[1, T], [0, 1]]``,
    ``Q = q2 [[T³/3 - T/12, T²/2], [T²/2, T]]`` (the sum of the one-frame noise
    carried over the frames after it); with ``T = 1`` that is the one-frame model,
    which keeps its own expressions (and floats)."""
    m = pos.shape[0]
    pos_p = np.empty((m, 2))
    vel_p = np.empty((m, 2))
    cov_p = np.empty((m, 3))
    if steps == 1:
        q2_4 = q2 / 4
        q2_2 = q2 / 2
        for i in range(m):
            for k in range(2):
                pos_p[i, k] = pos[i, k] + vel[i, k]
                vel_p[i, k] = vel[i, k]
            a = cov[i, 0]
            b = cov[i, 1]
            c = cov[i, 2]
            cov_p[i, 0] = a + 2.0 * b + c + q2_4
            cov_p[i, 1] = b + c + q2_2
            cov_p[i, 2] = c + q2
        return pos_p, vel_p, cov_p
    t = float(steps)
    q_pp = q2 * (t * t * t / 3.0 - t / 12.0)
    q_pv = q2 * (t * t / 2.0)
    q_vv = q2 * t
    for i in range(m):
        for k in range(2):
            pos_p[i, k] = pos[i, k] + vel[i, k] * t
            vel_p[i, k] = vel[i, k]
        a = cov[i, 0]
        b = cov[i, 1]
        c = cov[i, 2]
        cov_p[i, 0] = a + 2.0 * t * b + t * t * c + q_pp
        cov_p[i, 1] = b + t * c + q_pv
        cov_p[i, 2] = c + q_vv
    return pos_p, vel_p, cov_p


@njit(cache=True, error_model="numpy")
def kalman_measure(
    pos: np.ndarray, vel: np.ndarray, cov: np.ndarray, z: np.ndarray, r2: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:meth:`KalmanTracker._measure` (same operations, same order): the states of
    :func:`kalman_predict` updated with their POIs ``z`` ``(M, 2)`` px, ``r2`` px²."""
    m = pos.shape[0]
    pos_u = np.empty((m, 2))
    vel_u = np.empty((m, 2))
    cov_u = np.empty((m, 3))
    for i in range(m):
        a = cov[i, 0]
        b = cov[i, 1]
        c = cov[i, 2]
        s = a + r2
        k_pos = a / s
        k_vel = b / s
        for k in range(2):
            residual = z[i, k] - pos[i, k]
            pos_u[i, k] = pos[i, k] + k_pos * residual
            vel_u[i, k] = vel[i, k] + k_vel * residual
        cov_u[i, 0] = a * r2 / s
        cov_u[i, 1] = b * r2 / s
        cov_u[i, 2] = c - b * b / s
    return pos_u, vel_u, cov_u


@njit(cache=True, error_model="numpy")
def unpack_hints(
    flat: np.ndarray, lengths: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Hints given as ``(x, y)`` or ``(x, y, radius)``, concatenated in ``flat``
    ``(S,)`` with their ``lengths`` ``(H,)`` (2 or 3), as ``xy`` ``(H, 2)`` px,
    ``radius`` ``(H,)`` px (NaN for a sure hint) and ``sure`` ``(H,)`` bool."""
    h = lengths.shape[0]
    xy = np.empty((h, 2))
    radius = np.full(h, np.nan)
    sure = np.empty(h, np.bool_)
    k = 0
    for i in range(h):
        xy[i, 0] = flat[k]
        xy[i, 1] = flat[k + 1]
        sure[i] = lengths[i] == 2
        if lengths[i] == 3:
            radius[i] = flat[k + 2]
        k += lengths[i]
    return xy, radius, sure

"""Compiled POI detection: threshold, 8-connected labelling and weighted centroids in one pass.

Imported lazily by :mod:`threshold_cc` (importing numba costs about half a second).
All kernels are ``nogil`` so one detector per camera thread runs in parallel, and
``cache=True`` so the compilation happens once per machine, not once per process.

The algorithm is the same as the OpenCV backend (:mod:`centroid`), step by step,
so the two agree to rounding:

1. A row whose maximum is below the threshold is skipped after one vectorised
   pass (nearly all of a mocap frame is dark); the others are scanned in 128-pixel
   segments, and a dark segment is skipped likewise. In
   the others, runs of pixels ``>= threshold`` (and not masked) are recorded, 8
   pixels at a time.
2. Runs are merged with the runs of the previous row they touch (8-connectivity:
   overlapping or diagonal) by union-find; components are numbered by their first
   run in raster order.
3. Per component whose area is in range: the weighted centroid over its bounding
   box padded by ``pad`` px, see :func:`_blob_centroid`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

# Row segments whose maximum is taken first; long enough for LLVM's vector loop
# (shorter trip counts run in its scalar remainder).
_SEGMENT = 128

# Columns of the run table.
_Y, _X0, _X1, _MAX, _PARENT = 0, 1, 2, 3, 4


@njit(cache=True, nogil=True)
def _find(runs: np.ndarray, r: int) -> int:
    while runs[r, _PARENT] != r:
        runs[r, _PARENT] = runs[runs[r, _PARENT], _PARENT]  # path halving
        r = runs[r, _PARENT]
    return r


@njit(cache=True, nogil=True)
def _append_run(runs: np.ndarray, n: int, y: int, x0: int, x1: int, vmax: int) -> None:
    runs[n, _Y] = y
    runs[n, _X0] = x0
    runs[n, _X1] = x1
    runs[n, _MAX] = vmax
    runs[n, _PARENT] = n


@njit(cache=True, nogil=True)
def _link_run(runs: np.ndarray, new: int, p: int, prev_end: int) -> int:
    """Union run ``new`` with the previous row's runs it touches; returns the first
    previous run that a later run of this row can still touch."""
    x0 = runs[new, _X0]
    x1 = runs[new, _X1]
    while p < prev_end and runs[p, _X1] < x0 - 1:
        p += 1
    q = p
    while q < prev_end and runs[q, _X0] <= x1 + 1:
        a = _find(runs, q)
        b = _find(runs, new)
        if a != b:
            if a < b:
                runs[b, _PARENT] = a
            else:
                runs[a, _PARENT] = b
        q += 1
    return p


@njit(cache=True, nogil=True)
def _segment_max(flat: np.ndarray, start: int, n: int) -> np.uint8:
    """Brightest of ``flat[start:start + n]`` (1D uint8). Unsigned indices spare the
    negative-index check, so LLVM vectorises the loop (slices would cost atomic
    reference counts here): this pass over every pixel is the cost floor."""
    m = np.uint8(0)
    base = np.uint64(start)
    for i in range(n):
        m = max(m, flat[base + np.uint64(i)])
    return m


@njit(cache=True, nogil=True)
def _mark_on(flat: np.ndarray, start: int, n: int, tm1: np.uint8, on: np.ndarray, at: int) -> None:
    """``on[at + i]`` != 0 where ``flat[start + i] > tm1``, i < n (vectorised likewise)."""
    base = np.uint64(start)
    dst = np.uint64(at)
    for i in range(n):
        j = np.uint64(i)
        on[dst + j] = max(flat[base + j], tm1) - tm1


@njit(cache=True, nogil=True)
def _close_run(
    runs: np.ndarray, n: int, y: int, x0: int, x1: int, vmax: int, p: int, prev_end: int
) -> int:
    _append_run(runs, n, y, x0, x1, vmax)
    if y > 0:
        p = _link_run(runs, n, p, prev_end)
    return p


@njit(cache=True, nogil=True)
def _scan_runs(
    image: np.ndarray, mask: np.ndarray, use_mask: bool, threshold: int, runs: np.ndarray
) -> tuple[int, np.ndarray]:
    """Fill ``runs`` (``(capacity, 5)`` int32: y, x0, x1 inclusive, max value,
    union-find parent) with the runs of pixels ``>= threshold`` and not masked.
    Returns their count (-1 when ``runs`` is too small) and ``(H + 1,)`` int64 the
    first run of each row. ``mask`` is ``(H, W)`` uint8, 1 where pixels are ignored.
    ``runs`` is allocated by the caller and never grown here: an array reassigned
    inside the loop would be reference counted (atomically) at every segment."""
    h, w = image.shape
    n = 0
    row_start = np.empty(h + 1, np.int64)
    t8 = np.uint8(threshold)
    tm1 = np.uint8(max(threshold - 1, 0))
    n_words = (w + 7) // 8
    # ``on[i]`` != 0 where pixel i of the current segment is in a blob; read 8 at a time.
    on = np.zeros(n_words * 8, np.uint8)
    words = on.view(np.uint64)
    flat = image.reshape(-1)
    mask_flat = mask.reshape(-1)
    for y in range(h):
        if n + (w + 1) // 2 > runs.shape[0]:  # a row holds at most (w + 1) // 2 runs
            return -1, row_start
        row_start[y] = n
        p = row_start[y - 1] if y > 0 else 0
        prev_end = n
        row0 = y * w
        if _segment_max(flat, row0, w) < t8:
            continue  # a dark row (most of them): one vectorised pass, no segments
        in_run = False
        start = 0
        vmax = 0
        for c0 in range(0, w, _SEGMENT):
            c1 = min(c0 + _SEGMENT, w)
            if _segment_max(flat, row0 + c0, c1 - c0) < t8:
                if in_run:
                    p = _close_run(runs, n, y, start, c0 - 1, vmax, p, prev_end)
                    n += 1
                    in_run = False
                continue
            if threshold == 0:
                for i in range(c0, c1):
                    on[i] = 1
            else:
                _mark_on(flat, row0 + c0, c1 - c0, tm1, on, c0)
            if use_mask:
                for i in range(c0, c1):
                    if mask_flat[row0 + i]:
                        on[i] = 0
            for k in range(c0 // 8, (c1 + 7) // 8):
                if words[k] == 0:
                    if in_run:
                        p = _close_run(runs, n, y, start, 8 * k - 1, vmax, p, prev_end)
                        n += 1
                        in_run = False
                    continue
                for i in range(8 * k, min(8 * k + 8, c1)):
                    if on[i]:
                        v = flat[row0 + i]
                        if not in_run:
                            in_run = True
                            start = i
                            vmax = v
                        elif v > vmax:
                            vmax = v
                    elif in_run:
                        p = _close_run(runs, n, y, start, i - 1, vmax, p, prev_end)
                        n += 1
                        in_run = False
        if in_run:
            p = _close_run(runs, n, y, start, w - 1, vmax, p, prev_end)
            n += 1
    row_start[h] = n
    return n, row_start


@njit(cache=True, nogil=True)
def _neighbour_nearer(state: np.ndarray, py: int, px: int, pad: int) -> bool:
    """True when, within L∞ distance ``pad`` of patch pixel ``(py, px)``, another
    component's pixel (``state`` 2) is strictly nearer than any own pixel (1).

    Searched ring by ring (radius 1..pad, clipped to the patch): the first ring that
    holds a component pixel decides. Equal to comparing the two exact chessboard
    distance transforms of the patch, at a fraction of the cost for the small pads
    the detector uses (a blob's box has ~100 free pixels, two transforms ~4x that).
    """
    ph, pw = state.shape
    for r in range(1, pad + 1):
        own = False
        other = False
        top = py - r
        bottom = py + r
        left = px - r
        right = px + r
        for yy in range(max(top, 0), min(bottom, ph - 1) + 1):
            whole_row = yy in (top, bottom)
            step = 1 if whole_row else right - left
            xx = left
            while xx <= right:
                if 0 <= xx < pw:
                    s = state[yy, xx]
                    if s == 1:
                        own = True
                    elif s == 2:
                        other = True
                xx += step
        if own:
            return False
        if other:
            return True
    return False


@njit(cache=True, nogil=True)
def _median_of_counts(counts: np.ndarray, lo: int, hi: int, n: int) -> float:
    """Median of ``n`` uint8 levels given as ``counts[v]`` (``(256,)`` int64, zero
    outside ``lo..hi``); the mean of the two middle ones when ``n`` is even (as
    ``np.median``). Clears ``counts[lo:hi + 1]`` for the next blob."""
    half = n // 2
    want = half if n % 2 == 1 else half - 1  # rank of the (lower) middle value
    cum = 0
    lower = -1
    upper = -1
    for v in range(lo, hi + 1):
        cum += counts[v]
        if lower < 0 and cum > want:
            lower = v
        if cum > half:
            upper = v
            break
    for v in range(lo, hi + 1):
        counts[v] = 0
    if n % 2 == 1:
        return float(lower)
    return (lower + upper) / 2.0


@njit(cache=True, nogil=True)
def _blob_centroid(
    image: np.ndarray,
    mask: np.ndarray,
    use_mask: bool,
    runs: np.ndarray,
    n_runs: int,
    row_start: np.ndarray,
    comp_of_run: np.ndarray,
    comp: int,
    bx: tuple[int, int, int, int],
    pad: int,
    counts: np.ndarray,
) -> tuple[float, float]:
    """Intensity-weighted centroid ``(x, y)`` px of component ``comp``.

    Weights ``max(I - background, 0)`` over its bounding box ``bx`` = (x0, y0, x1, y1)
    padded by ``pad``: its own pixels and the unlabelled, unmasked ones (the soft
    edge below the threshold), minus those nearer (L∞, within ``pad``) to another
    component. The background is the median of those free pixels on the box's
    outer ring. ``counts`` is ``(256,)`` int64 scratch, all zero (and left so).
    """
    h, w = image.shape
    x0 = max(bx[0] - pad, 0)
    y0 = max(bx[1] - pad, 0)
    x1 = min(bx[2] + pad, w - 1)
    y1 = min(bx[3] + pad, h - 1)
    # The patch reaches ``pad`` further so that every other-component pixel within
    # ``pad`` of a box pixel is seen.
    ex0 = max(x0 - pad, 0)
    ey0 = max(y0 - pad, 0)
    ex1 = min(x1 + pad, w - 1)
    ey1 = min(y1 + pad, h - 1)
    ph = ey1 - ey0 + 1
    pw = ex1 - ex0 + 1
    # 0 free, 1 own, 2 other component, 3 masked
    state = np.zeros((ph, pw), np.uint8)
    # The other components' pixels in the patch: their bounding box (oy0 > oy1: none).
    ox0, oy0, ox1, oy1 = pw, ph, -1, -1
    for yy in range(ey0, ey1 + 1):
        for r in range(row_start[yy], row_start[yy + 1]):
            rx0 = runs[r, _X0]
            rx1 = runs[r, _X1]
            if rx1 < ex0:
                continue
            if rx0 > ex1:
                break
            code = 1 if comp_of_run[r] == comp else 2
            c0 = max(rx0, ex0) - ex0  # the run's columns in the patch
            c1 = min(rx1, ex1) - ex0
            if code == 2:
                ox0 = min(ox0, c0)
                ox1 = max(ox1, c1)
                oy0 = min(oy0, yy - ey0)
                oy1 = max(oy1, yy - ey0)
            for px in range(c0, c1 + 1):
                state[yy - ey0, px] = code
        if use_mask:
            for xx in range(ex0, ex1 + 1):
                if mask[yy, xx] and state[yy - ey0, xx - ex0] == 0:
                    state[yy - ey0, xx - ex0] = 3
    if oy1 >= 0:
        # Only the box's pixels are weighed, so only they need the test, and only
        # those within pad of the other pixels' bounding box can fail it.
        for py in range(max(y0 - ey0, oy0 - pad), min(y1 - ey0, oy1 + pad) + 1):
            for px in range(max(x0 - ex0, ox0 - pad), min(x1 - ex0, ox1 + pad) + 1):
                if state[py, px] == 0 and _neighbour_nearer(state, py, px, pad):
                    state[py, px] = 4  # the soft edge of a neighbour
    # Background: median of the free pixels on the box's outer ring (a histogram of
    # their levels: sorting ~40 floats per blob cost more than the rest of it).
    n_ring = 0
    lo = 255
    hi = 0
    for yy in range(y0, y1 + 1):
        edge_row = yy in (y0, y1)
        for xx in range(x0, x1 + 1):
            if (edge_row or xx in (x0, x1)) and state[yy - ey0, xx - ex0] == 0:
                v = image[yy, xx]
                counts[v] += 1
                lo = min(lo, v)
                hi = max(hi, v)
                n_ring += 1
    background = 0.0
    if n_ring > 0:
        background = _median_of_counts(counts, lo, hi, n_ring)
    sw = 0.0
    sx = 0.0
    sy = 0.0
    for yy in range(y0, y1 + 1):
        for xx in range(x0, x1 + 1):
            s = state[yy - ey0, xx - ex0]
            if s <= 1:
                wt = image[yy, xx] - background
                if wt > 0.0:
                    sw += wt
                    sx += wt * (xx - x0)
                    sy += wt * (yy - y0)
    if sw > 0.0:
        return x0 + sx / sw, y0 + sy / sw
    # Flat box (e.g. background as bright as the blob): the plain mean of its pixels.
    cnt = 0.0
    sx = 0.0
    sy = 0.0
    for yy in range(y0, y1 + 1):
        for xx in range(x0, x1 + 1):
            if state[yy - ey0, xx - ex0] == 1:
                cnt += 1.0
                sx += xx - x0
                sy += yy - y0
    return x0 + sx / cnt, y0 + sy / cnt


@njit(cache=True, nogil=True)
def detect_numba(
    image: np.ndarray,
    mask: np.ndarray,
    use_mask: bool,
    threshold: int,
    min_area: float,
    max_area: float,
    pad: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(H, W)`` uint8 image, ``(H, W)`` uint8 mask (1 = ignored, used when ``use_mask``) →
    ``(N, 2)`` float64 centroids px, ``(N,)`` area px, ``(N,)`` peak, unsorted."""
    h, w = image.shape
    capacity = 4096
    while True:
        runs = np.empty((capacity, 5), np.int32)
        n_runs, row_start = _scan_runs(image, mask, use_mask, threshold, runs)
        if n_runs >= 0:
            break
        capacity = min(capacity * 8, h * ((w + 1) // 2) + 1)
    comp_of_run = np.empty(n_runs, np.int32)
    root_comp = np.full(n_runs, -1, np.int32)
    n_comp = 0
    for r in range(n_runs):
        root = _find(runs, r)
        if root_comp[root] < 0:
            root_comp[root] = n_comp
            n_comp += 1
        comp_of_run[r] = root_comp[root]
    area = np.zeros(n_comp, np.int64)
    peak = np.zeros(n_comp, np.int64)
    box = np.empty((n_comp, 4), np.int64)  # x0, y0, x1, y1
    box[:, 0] = image.shape[1]
    box[:, 1] = image.shape[0]
    box[:, 2] = -1
    box[:, 3] = -1
    for r in range(n_runs):
        c = comp_of_run[r]
        area[c] += runs[r, _X1] - runs[r, _X0] + 1
        peak[c] = max(peak[c], runs[r, _MAX])
        box[c, 0] = min(box[c, 0], runs[r, _X0])
        box[c, 1] = min(box[c, 1], runs[r, _Y])
        box[c, 2] = max(box[c, 2], runs[r, _X1])
        box[c, 3] = max(box[c, 3], runs[r, _Y])
    n_keep = 0
    for c in range(n_comp):
        if min_area <= area[c] <= max_area:
            n_keep += 1
    xy = np.empty((n_keep, 2), np.float64)
    out_area = np.empty(n_keep, np.float64)
    out_peak = np.empty(n_keep, np.float64)
    counts = np.zeros(256, np.int64)
    k = 0
    for c in range(n_comp):
        if not (min_area <= area[c] <= max_area):
            continue
        bx = (box[c, 0], box[c, 1], box[c, 2], box[c, 3])
        cx, cy = _blob_centroid(
            image, mask, use_mask, runs, n_runs, row_start, comp_of_run, c, bx, pad, counts
        )
        xy[k, 0] = cx
        xy[k, 1] = cy
        out_area[k] = area[c]
        out_peak[k] = peak[c]
        k += 1
    return xy, out_area, out_peak


_NO_MASK = np.zeros((1, 1), np.uint8)


def warm_up() -> None:
    """Load (or compile, the first time on this machine) the kernels: call it at start
    so the first camera frame does not pay for it."""
    image = np.zeros((8, 70), np.uint8)
    image[2:5, 1:4] = 255
    image[2:4, 30:40] = 250
    image[3:6, 38:41] = 240
    detect_numba(image, _NO_MASK, False, 230, 1.0, 1e9, 2)
    detect_numba(image, (image > 245).view(np.uint8), True, 230, 1.0, 1e9, 2)

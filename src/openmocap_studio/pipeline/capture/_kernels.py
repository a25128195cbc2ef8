"""Compiled inner loops of the capture stage: the pairwise px distances behind the
merged-blob and coincident-marker tests (``C x M x M`` of them per frame set, which
numpy builds as several ``(C, M, M)`` temporaries) and the split of merged blobs
(a Python loop over cameras and markers in numpy).

Imported lazily (importing numba costs about half a second). The kernels are
``cache=True`` (compiled once per machine), not ``nogil`` (they keep the interpreter
lock: they take microseconds on the capture thread, and releasing the lock around
each let a camera thread take it for up to a switch interval (1 ms) per call);
:func:`warm_up` runs each with the argument types of the hot path
(pipeline/tracking/warm_up.py calls it).

Every float is computed with the same IEEE operations in the same order as the
numpy expressions these loops replace (``np.linalg.norm`` of a 2-vector is
``sqrt(dx * dx + dy * dy)``; ``np.nan_to_num`` maps NaN and ±inf as below; a sum
is numpy's: sequential along an axis, pairwise for a whole 1D array, see
:func:`_numpy_sum`; no fastmath, so no fused multiply-add): the stage's decisions
and the split positions are the same bit for bit."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_BIG = np.finfo(np.float64).max  # np.nan_to_num's value for +inf


@njit(cache=True, error_model="numpy")
def _nan_to_num(value: float, nan: float) -> float:
    """``np.nan_to_num(value, nan=nan)`` of one float."""
    if math.isnan(value):
        return nan
    if math.isinf(value):
        return _BIG if value > 0.0 else -_BIG
    return value


@njit(cache=True, error_model="numpy")
def _numpy_sum(a: np.ndarray) -> float:
    """``a.sum()`` of a 1D float64 array, summed as numpy does (pairwise: runs of
    fewer than 8 in order, blocks of up to 128 with 8 interleaved partial sums)."""
    n = len(a)
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[i]
        return res
    if n <= 128:
        r = a[:8].copy()
        i = 8
        while i < n - n % 8:
            for j in range(8):
                r[j] += a[i + j]
            i += 8
        res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
        while i < n:
            res += a[i]
            i += 1
        return res
    half = n // 2
    half -= half % 8
    return _numpy_sum(a[:half]) + _numpy_sum(a[half:])


@njit(cache=True, error_model="numpy")
def merged_views(
    points: np.ndarray,
    area: np.ndarray,
    area_ref: np.ndarray,
    predicted: np.ndarray,
    area_ratio: float,
    margin_px: float,
) -> np.ndarray:
    """:func:`openmocap_studio.pipeline.merged_blobs.merged_views` (see there):
    ``points``, ``predicted`` ``(C, M, 2)`` px, ``area``, ``area_ref`` ``(C, M)`` px →
    ``(C, M)`` bool. ``margin_px``: the merge margin."""
    n_cams, n_markers = area.shape
    out = np.zeros((n_cams, n_markers), np.bool_)
    have = np.empty(n_markers, np.bool_)
    pred_ok = np.empty(n_markers, np.bool_)
    own = np.empty(n_markers)
    for c in range(n_cams):
        for m in range(n_markers):
            out[c, m] = area[c, m] > area_ratio * area_ref[c, m]
            have[m] = np.isfinite(points[c, m, 0]) and np.isfinite(points[c, m, 1])
            pred_ok[m] = np.isfinite(predicted[c, m, 0]) and np.isfinite(predicted[c, m, 1])
            dx = points[c, m, 0] - predicted[c, m, 0]
            dy = points[c, m, 1] - predicted[c, m, 1]
            own[m] = math.sqrt(dx * dx + dy * dy)  # m's blob to m's prediction
        for m in range(n_markers):
            if out[c, m] or not have[m]:
                continue
            # Another marker k predicted inside m's blob, not measured nearer its own.
            reach = math.sqrt(_nan_to_num(area[c, m], 1.0) / np.pi) + margin_px
            for k in range(n_markers):
                if k == m or not pred_ok[k]:
                    continue
                dx = points[c, m, 0] - predicted[c, k, 0]
                dy = points[c, m, 1] - predicted[c, k, 1]
                d = math.sqrt(dx * dx + dy * dy)
                if d < reach and not (have[k] and own[k] <= d):
                    out[c, m] = True
                    break
    return out


@njit(cache=True, error_model="numpy")
def coincident_markers(projected: np.ndarray, valid: np.ndarray, tolerance_px: float) -> np.ndarray:
    """:func:`openmocap_studio.pipeline.merged_blobs.coincident_markers` (see there):
    ``projected`` ``(C, M, 2)`` px, ``valid`` ``(M,)`` → ``(P, 2)`` int64 marker pairs
    ``a < b``, in the order of ``np.nonzero`` of the upper triangle."""
    n_cams = projected.shape[0]
    idx = np.flatnonzero(valid)
    n = len(idx)
    out = np.empty((max(n * (n - 1) // 2, 0), 2), np.int64)
    count = 0
    for i in range(n):
        a = idx[i]
        for j in range(i + 1, n):
            b = idx[j]
            seen = 0
            close = True
            for c in range(n_cams):
                dx = projected[c, a, 0] - projected[c, b, 0]
                dy = projected[c, a, 1] - projected[c, b, 1]
                d = math.sqrt(dx * dx + dy * dy)
                if np.isfinite(d):
                    seen += 1
                    if not d < tolerance_px:
                        close = False
                        break
            if close and seen >= 2:
                out[count, 0] = a
                out[count, 1] = b
                count += 1
    return out[:count]


@njit(cache=True, error_model="numpy")
def split_merged_blobs(
    poi_xy: np.ndarray,
    poi_area: np.ndarray,
    poi_start: np.ndarray,
    predicted: np.ndarray,
    area_ref: np.ndarray,
    wanted: np.ndarray,
    area_ratio: float,
    margin_px: float,
) -> np.ndarray:
    """:func:`openmocap_studio.pipeline.merged_blobs.split_merged_blobs` (see there),
    every camera's POIs in one array: camera c's are rows ``poi_start[c]`` to
    ``poi_start[c + 1]`` of ``poi_xy`` ``(N, 2)`` px and ``poi_area`` ``(N,)`` px.
    ``predicted`` ``(C, M, 2)`` px, ``area_ref`` ``(C, M)`` px, ``wanted`` ``(C, M)``
    bool → ``(C, M, 2)`` px, NaN where no blob holds the marker's prediction."""
    n_cams, n_markers = wanted.shape
    out = np.full((n_cams, n_markers, 2), np.nan)
    blob_of = np.empty(n_markers, np.int64)
    weights = np.empty(n_markers)
    members = np.empty(n_markers, np.int64)
    reach = np.empty(len(poi_area))  # each blob's radius plus the margin, px
    for j in range(len(poi_area)):
        reach[j] = math.sqrt(_nan_to_num(poi_area[j], 1.0) / np.pi) + margin_px
    for c in range(n_cams):
        first, stop = poi_start[c], poi_start[c + 1]
        if stop == first:
            continue
        needed = False
        for m in range(n_markers):
            ok = np.isfinite(predicted[c, m, 0]) and np.isfinite(predicted[c, m, 1])
            blob_of[m] = -1
            if not ok:
                continue
            needed |= wanted[c, m]
            # The nearest blob whose disk (plus the margin) holds m's prediction.
            best = np.inf
            for j in range(first, stop):
                dx = predicted[c, m, 0] - poi_xy[j, 0]
                dy = predicted[c, m, 1] - poi_xy[j, 1]
                d = math.sqrt(dx * dx + dy * dy)
                if d < reach[j] and d < best:
                    best = d
                    blob_of[m] = j
        if not needed:
            continue
        for m in range(n_markers):
            weights[m] = _nan_to_num(area_ref[c, m], 1.0)
        for m in range(n_markers):
            b = blob_of[m]
            if not wanted[c, m] or b < 0:
                continue
            n = 0
            known = True
            for k in range(n_markers):
                if blob_of[k] == b:
                    members[n] = k
                    n += 1
                    known &= np.isfinite(area_ref[c, k])
            w = weights[members[:n]]
            total = _numpy_sum(w)
            if known and poi_area[b] > area_ratio * total:
                continue  # the blob holds a marker nobody named: it cannot be split
            k0 = members[0]
            sx = w[0] * predicted[c, k0, 0]
            sy = w[0] * predicted[c, k0, 1]
            for i in range(1, n):
                k = members[i]
                sx += w[i] * predicted[c, k, 0]
                sy += w[i] * predicted[c, k, 1]
            out[c, m, 0] = predicted[c, m, 0] + (poi_xy[b, 0] - sx / total)
            out[c, m, 1] = predicted[c, m, 1] + (poi_xy[b, 1] - sy / total)
    return out


@njit(cache=True, error_model="numpy")
def gather_labels(
    slots: np.ndarray,
    poi_index: np.ndarray,
    xy: np.ndarray,
    poi_area: np.ndarray,
    points: np.ndarray,
    area: np.ndarray,
    held: np.ndarray,
) -> np.ndarray:
    """One camera's labels into the frame set's arrays: for each label ``i`` with a
    marker slot ``slots[i] >= 0`` (``(L,)`` int64), ``held[slot] = True`` and, when it
    is on a POI (``poi_index[i] >= 0``), ``points[slot] = xy[i]`` (``(M, 2)`` px)
    and ``area[slot] = poi_area[poi_index[i]]`` (``(M,)`` px), in place. Returns
    the ``(K,)`` int64 indices of the POIs no label uses (any label, in the
    session or not), ascending."""
    used = np.zeros(len(poi_area), np.bool_)
    for i in range(len(slots)):
        k = poi_index[i]
        if k >= 0:
            used[k] = True
        s = slots[i]
        if s < 0:
            continue
        held[s] = True
        if k >= 0:
            points[s, 0] = xy[i, 0]
            points[s, 1] = xy[i, 1]
            area[s] = poi_area[k]
    return np.flatnonzero(~used)


def warm_up() -> None:
    """Run every kernel once with the argument types of the capture stage."""
    pts = np.array([[[10.0, 10.0], [11.0, 10.0], [np.nan, np.nan]]])
    area = np.array([[20.0, np.nan, np.nan]])
    merged_views(pts, area, area * 0.5, pts + 0.5, 1.3, 1.5)
    coincident_markers(np.concatenate([pts, pts]), np.array([True, True, False]), 2.0)
    blobs = np.array([[10.5, 10.0], [50.0, 50.0]])
    split_merged_blobs(
        blobs,
        np.array([40.0, 9.0]),
        np.array([0, 2], np.int64),
        pts,
        area,
        np.array([[True, True, True]]),
        1.3,
        1.5,
    )
    _numpy_sum(np.ones(200))
    points, area, held = np.full((3, 2), np.nan), np.full(3, np.nan), np.zeros(3, np.bool_)
    gather_labels(
        np.array([0, -1, 2], np.int64),
        np.array([1, 0, -1], np.int64),
        blobs[[0, 1, 1]],
        np.array([40.0, 9.0]),
        points,
        area,
        held,
    )

"""Gap filling: cubic spline over short gaps, rigid-body fill from three markers that
move with the missing one.

A gap is a run of missing frames with a present sample on both sides; runs at the
start or end of the take are never filled (that would be extrapolation). A gap
longer than ``max_gap`` frames is never filled, not even in part.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from scipy.interpolate import CubicSpline

from openmocap_studio.errors import InputError
from openmocap_studio.model.trajectory import MarkerTrajectories
from openmocap_studio.pipeline.calibration.geometry import kabsch
from openmocap_studio.pipeline.postprocessing.report import ChangeReport


def find_gaps(present: np.ndarray) -> list[tuple[int, int]]:
    """Interior gaps of one marker: ``(start, stop)`` frame ranges (stop exclusive) of
    missing samples with a present sample just before and just after.

    Args:
        present: ``(F,)`` bool.
    """
    present = np.asarray(present, bool)
    edges = np.diff(np.concatenate(([1], present.astype(np.int8), [1])))
    starts = np.flatnonzero(edges == -1)
    stops = np.flatnonzero(edges == 1)
    n = len(present)
    return [(int(a), int(b)) for a, b in zip(starts, stops, strict=True) if a > 0 and b < n]


def _check_limit(max_gap: int | None, what: str) -> None:
    if max_gap is None:
        return
    if isinstance(max_gap, bool) or int(max_gap) != max_gap or max_gap < 1:
        raise InputError(f"gap limit must be a whole number of frames >= 1, got {max_gap!r}", what)


def fill_gaps_spline(
    trajectories: MarkerTrajectories, max_gap: int, *, context: int = 10
) -> tuple[MarkerTrajectories, ChangeReport]:
    """Fill every interior gap of at most ``max_gap`` frames with a cubic spline
    through the present samples within ``context`` frames (at least the gap's
    length) on each side.

    Returns new trajectories (the input is unchanged) and the report (``changed`` =
    the filled samples; longer gaps listed in ``skipped``).
    """
    _check_limit(max_gap, "--fill-gaps")
    xyz = trajectories.xyz.copy()
    present = np.all(np.isfinite(xyz), axis=2)
    changed = np.zeros(present.shape, bool)
    skipped: list[str] = []
    for m, name in enumerate(trajectories.names):
        for start, stop in find_gaps(present[:, m]):
            length = stop - start
            if length > max_gap:
                skipped.append(f"{name}: gap of {length} frames at {start} (limit {max_gap})")
                continue
            reach = max(context, length)
            lo, hi = max(0, start - reach), min(len(xyz), stop + reach)
            frames = np.arange(lo, hi)
            frames = frames[present[lo:hi, m]]
            # At least the two ends are knots; with 2 or 3 knots not-a-knot is a line or
            # a parabola.
            spline = CubicSpline(frames, xyz[frames, m], axis=0, bc_type="not-a-knot")
            xyz[start:stop, m] = spline(np.arange(start, stop))
            changed[start:stop, m] = True
    report = ChangeReport("spline fill", list(trajectories.names), changed, skipped)
    return replace(trajectories, xyz=xyz), report


def rigidity(trajectories: MarkerTrajectories) -> np.ndarray:
    """``(M, M)`` float64 mm: standard deviation over time of each pair's distance
    (NaN for pairs seen together in fewer than 3 frames). Small = they move as one body."""
    xyz = trajectories.xyz
    m = xyz.shape[1]
    out = np.full((m, m), np.nan)
    for i in range(m):
        d = np.linalg.norm(xyz[:, i : i + 1] - xyz, axis=2)  # (F, M)
        ok = np.isfinite(d)
        count = ok.sum(axis=0)
        mean = np.where(ok, d, 0.0).sum(axis=0) / np.maximum(count, 1)
        var = np.where(ok, (d - mean) ** 2, 0.0).sum(axis=0) / np.maximum(count - 1, 1)
        out[i] = np.where(count >= 3, np.sqrt(var), np.nan)
    return out


def _triangle_area(points: np.ndarray) -> float:
    return 0.5 * float(np.linalg.norm(np.cross(points[1] - points[0], points[2] - points[0])))


def fill_gaps_rigid(
    trajectories: MarkerTrajectories,
    max_gap: int | None = None,
    *,
    max_rigidity_mm: float = 5.0,
    min_triangle_mm2: float = 100.0,
    candidates: int = 8,
) -> tuple[MarkerTrajectories, ChangeReport]:
    """Fill interior gaps (of at most ``max_gap`` frames; None: any length) of a
    marker from three donor markers that move rigidly with it.

    Donors, per gap: the markers present over the whole gap and at both of its
    ends, whose distance to the missing marker varies least over the take (standard
    deviation at most ``max_rigidity_mm``); among the ``candidates`` most rigid,
    the three spanning the largest triangle (at least ``min_triangle_mm2``). In each
    gap frame the marker is placed by the donors' rigid motion (Kabsch) from the
    frame before the gap and from the frame after, blended linearly in time so the
    fill meets both ends exactly.
    """
    _check_limit(max_gap, "--fill-gaps")
    xyz = trajectories.xyz.copy()
    present = np.all(np.isfinite(xyz), axis=2)
    changed = np.zeros(present.shape, bool)
    skipped: list[str] = []
    details: dict[str, str] = {}
    stiff = rigidity(trajectories)
    for m, name in enumerate(trajectories.names):
        gaps = find_gaps(present[:, m])
        if not gaps:
            continue
        order = [int(k) for k in np.argsort(np.where(np.isfinite(stiff[m]), stiff[m], np.inf))]
        order = [k for k in order if k != m and stiff[m, k] <= max_rigidity_mm]
        used: set[str] = set()
        for start, stop in gaps:
            length = stop - start
            if max_gap is not None and length > max_gap:
                skipped.append(f"{name}: gap of {length} frames at {start} (limit {max_gap})")
                continue
            before, after = start - 1, stop
            span = slice(before, after + 1)
            ok = [k for k in order if present[span, k].all()][:candidates]
            best: tuple[int, int, int] | None = None
            best_area = min_triangle_mm2
            for a in range(len(ok)):
                for b in range(a + 1, len(ok)):
                    for c in range(b + 1, len(ok)):
                        area = _triangle_area(xyz[before, [ok[a], ok[b], ok[c]]])
                        if area > best_area:
                            best, best_area = (ok[a], ok[b], ok[c]), area
            if best is None:
                skipped.append(f"{name}: gap at {start}: no three rigid donors present")
                continue
            donors = list(best)
            for i in range(start, stop):
                fits = []
                for ref in (before, after):
                    rot, shift = kabsch(xyz[ref, donors], xyz[i, donors])
                    fits.append(rot @ xyz[ref, m] + shift)
                w = (i - before) / (after - before)
                xyz[i, m] = (1.0 - w) * fits[0] + w * fits[1]
            changed[start:stop, m] = True
            used.update(trajectories.names[k] for k in donors)
        if used:
            details[name] = "donors " + ", ".join(sorted(used))
    report = ChangeReport("rigid fill", list(trajectories.names), changed, skipped, details=details)
    return replace(trajectories, xyz=xyz), report

"""Rigid bodies a distance-based labeller can use: enough markers, not collinear
(else their pose cannot be solved), and each pair of bodies told apart by its
pattern of marker distances (else one body's markers fit the other).

Distances are all a labeller sees before it knows which body is which, so two
bodies whose distance patterns match (a copy, a mirror image, a body that is
part of another) are refused when the set is loaded, not mislabelled later.
"""

from __future__ import annotations

import math
from os import PathLike

import numpy as np

from openmocap_studio.errors import InputError
from openmocap_studio.model.marker_set import (
    RIGID_TOLERANCE_FRACTION,
    RIGID_TOLERANCE_MM,
    MarkerSet,
    Segment,
)

#: Two bodies' distances are each measured within the rigid tolerance, so their
#: patterns must differ by twice it (mm, plus that fraction of the body's size).
MIN_SEPARATION_MM = 2.0 * RIGID_TOLERANCE_MM
MIN_SEPARATION_FRACTION = 2.0 * RIGID_TOLERANCE_FRACTION
#: A rigid body's markers must stand this far (mm) off their best-fit line: the
#: rotation about a line is not seen otherwise.
MIN_OFF_LINE_MM = 2.0 * RIGID_TOLERANCE_MM
MIN_BODY_MARKERS = 3

Source = str | PathLike[str]

# mm per unit, to turn the tolerances (mm) into a marker set's units.
_MM_PER_UNIT = {"mm": 1.0, "cm": 10.0, "m": 1000.0}


def pairwise_distances(positions: np.ndarray) -> np.ndarray:
    """``(K, K)`` float64 distances between the rows of ``positions`` ``(K, 3)``."""
    p = np.asarray(positions, np.float64).reshape(-1, 3)
    return np.linalg.norm(p[:, None, :] - p[None, :, :], axis=-1)


def off_line_distance(positions: np.ndarray) -> float:
    """How far (units of ``positions`` ``(K, 3)``) the marker farthest from the
    markers' best-fit line stands off it; 0 for fewer than 3 markers."""
    p = np.asarray(positions, np.float64).reshape(-1, 3)
    if len(p) < 3:
        return 0.0
    centred = p - p.mean(axis=0)
    direction = np.linalg.svd(centred, full_matrices=False)[2][0]
    off = centred - np.outer(centred @ direction, direction)
    return float(np.linalg.norm(off, axis=1).max())


def distinguishability(a_positions: np.ndarray, b_positions: np.ndarray) -> float:
    """How far apart two bodies' distance patterns are at their closest, mm.

    Args:
        a_positions: ``(K, 3)`` float64 mm, one body's markers (any frame).
        b_positions: ``(L, 3)`` float64 mm, the other's.

    Returns:
        Over every injective correspondence of the smaller body's markers into the
        larger's, the smallest max-abs difference of corresponding pairwise
        distances (mm). 0 for a copy of a body (moved, rotated or mirrored: distances
        do not see those) and for a body whose pattern is part of the other's.

    A depth-first search over the correspondences, pruned as soon as a partial one
    is no better than the best complete one found (bodies have 3–8 markers).
    """
    da, db = pairwise_distances(a_positions), pairwise_distances(b_positions)
    if len(da) > len(db):
        da, db = db, da
    k, n = len(da), len(db)
    if k < 2:
        return 0.0
    best = math.inf
    assigned: list[int] = []
    used = [False] * n

    def search(worst: float) -> None:
        nonlocal best
        i = len(assigned)
        if i == k:
            best = worst
            return
        for j in range(n):
            if used[j]:
                continue
            # The new marker's distances to those already placed.
            step = max((abs(da[i, u] - db[j, v]) for u, v in enumerate(assigned)), default=0.0)
            w = max(worst, step)
            if w >= best:
                continue
            used[j] = True
            assigned.append(j)
            search(w)
            assigned.pop()
            used[j] = False
            if best == 0.0:
                return

    search(0.0)
    return float(best)


def mm_per_unit(units: str) -> float:
    """mm in one of ``units`` ("mm", "cm", "m"); 1 for any other (taken as mm)."""
    return _MM_PER_UNIT.get(units, 1.0)


def check_body_shape(marker_set: MarkerSet, body: Segment, source: Source | None = None) -> None:
    """InputError (naming ``source``) when rigid ``body`` has fewer than 3 markers,
    a marker without a position, or markers (nearly) on one line."""
    where = f"rigid body {body.name!r}"
    if len(body.markers) < MIN_BODY_MARKERS:
        raise InputError(
            f"{where} has {len(body.markers)} marker(s); a rigid body needs at least "
            f"{MIN_BODY_MARKERS} (its pose cannot be solved from fewer)",
            source,
        )
    positions = marker_set.body_positions(body)
    missing = [m for m, p in zip(body.markers, positions, strict=True) if not np.isfinite(p).all()]
    if missing:
        raise InputError(
            f'{where}: marker(s) {", ".join(missing)} have no "position" '
            "(required for a rigid body)",
            source,
        )
    off = off_line_distance(positions)
    need = MIN_OFF_LINE_MM / mm_per_unit(marker_set.units)
    if off < need:
        raise InputError(
            f"{where}: its markers are collinear (the farthest stands {off:.2f} "
            f"{marker_set.units} off their line, at least {need:.2f} needed): its "
            "rotation about that line cannot be solved",
            source,
        )


def check_rigid_bodies(
    marker_set: MarkerSet,
    min_separation_mm: float = MIN_SEPARATION_MM,
    min_separation_fraction: float = MIN_SEPARATION_FRACTION,
    *,
    source: Source | None = None,
) -> None:
    """Refuse rigid bodies a labeller could not use or could not tell apart.

    Each rigid body must pass :func:`check_body_shape`; each pair must have
    :func:`distinguishability` of at least ``min_separation_mm`` plus
    ``min_separation_fraction`` of the smaller body's largest distance (mm,
    converted to the set's ``units`` when they are cm or m).

    Raises:
        InputError naming ``source``, the body (or both bodies), the measured
        separation and the one needed.
    """
    bodies = marker_set.rigid_bodies
    for body in bodies:
        check_body_shape(marker_set, body, source)
    scale = mm_per_unit(marker_set.units)
    units = marker_set.units
    positions = [marker_set.body_positions(b) for b in bodies]
    for i, a in enumerate(bodies):
        for j in range(i + 1, len(bodies)):
            b = bodies[j]
            pa, pb = positions[i], positions[j]
            small = pa if len(pa) <= len(pb) else pb
            need = min_separation_mm / scale + min_separation_fraction * float(
                pairwise_distances(small).max()
            )
            got = distinguishability(pa, pb)
            if got >= need:
                continue
            note = ""
            if len(pa) != len(pb):
                (s, sn), (g, gn) = sorted([(a, len(pa)), (b, len(pb))], key=lambda t: t[1])
                note = f" ({s.name!r} matches {sn} of the {gn} markers of {g.name!r})"
            raise InputError(
                f"rigid bodies {a.name!r} and {b.name!r} cannot be told apart: their "
                f"marker distances differ by {got:.2f} {units} where {need:.2f} {units} "
                f"is needed{note}; move a marker of one of them",
                source,
            )

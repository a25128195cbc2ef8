"""Learning a marker set (file-formats.md §7) from a labelled take: a reference
pose, every marker pair's distance statistics, and the segments (groups of
markers whose mutual distances hardly change).

A human subject's segments are skin over bone, so learned segments are never
rigid bodies (``rigid: false``); a user marks rigid bodies by hand or in the studio.
"""

from __future__ import annotations

import numpy as np
from scipy.cluster.hierarchy import fcluster, linkage
from scipy.spatial.distance import squareform

from openmocap_studio.model.body_checks import mm_per_unit, off_line_distance
from openmocap_studio.model.marker_set import DistanceStats, MarkerSet, Segment
from openmocap_studio.model.trajectory import MarkerTrajectories
from openmocap_studio.pipeline.calibration.geometry import kabsch

#: Largest spread (std, mm) of every distance within a learned segment: skin
#: markers on one bone move a few mm against each other, across a joint tens of mm.
DEFAULT_SEGMENT_STD_MM = 5.0
#: Fewest frames a pair must be seen together in for its statistics to count.
DEFAULT_MIN_FRAMES = 10
#: Anchors placing a marker missing from the reference frame must span this much
#: (mm off their line), or the rotation carrying the marker over is not known.
_MIN_ANCHOR_SPREAD_MM = 5.0
# Frame rows per chunk of the (frames, M, M) distance array: bounded memory.
_CHUNK_CELLS = 2_000_000


def frames_used(trajectories: MarkerTrajectories) -> int:
    """How many frames show at least two markers (the frames distances are learned from)."""
    present = np.isfinite(trajectories.xyz).all(axis=2)
    return int((present.sum(axis=1) >= 2).sum())


def distance_statistics(
    xyz: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Every marker pair's distance over the frames where both are present.

    Args:
        xyz: ``(F, M, 3)`` float64 positions, NaN where a marker is missing.

    Returns:
        ``(count, mean, std, min, max)``, each ``(M, M)``: ``count`` int frames seen
        together, the others float64 in ``xyz``'s units, NaN where ``count`` is 0.
    """
    f, m = xyz.shape[:2]
    present = np.isfinite(xyz).all(axis=2)
    count = np.zeros((m, m), np.int64)
    total = np.zeros((m, m))
    low = np.full((m, m), np.inf)
    high = np.full((m, m), -np.inf)
    step = max(1, _CHUNK_CELLS // max(m * m, 1))

    def chunks():
        for start in range(0, f, step):
            block = xyz[start : start + step]
            seen = present[start : start + step]
            both = seen[:, :, None] & seen[:, None, :]
            d = np.linalg.norm(block[:, :, None, :] - block[:, None, :, :], axis=-1)
            yield both, np.where(both, d, 0.0), d

    # Two passes (sum, then squared deviations from the mean): exact for the
    # sub-mm spread of a metre-long distance, where sum-of-squares cancels.
    for both, d0, d in chunks():
        count += both.sum(axis=0)
        total += d0.sum(axis=0)
        low = np.minimum(low, np.where(both, d, np.inf).min(axis=0, initial=np.inf))
        high = np.maximum(high, np.where(both, d, -np.inf).max(axis=0, initial=-np.inf))
    seen_any = count > 0
    mean = np.divide(total, count, out=np.full((m, m), np.nan), where=seen_any)
    square = np.zeros((m, m))
    for both, _, d in chunks():
        square += np.where(both, (d - np.where(seen_any, mean, 0.0)) ** 2, 0.0).sum(axis=0)
    std = np.sqrt(np.divide(square, count, out=np.full((m, m), np.nan), where=seen_any))
    low = np.where(seen_any, low, np.nan)
    high = np.where(seen_any, high, np.nan)
    return count, mean, std, low, high


def cluster_segments(std: np.ndarray, known: np.ndarray, threshold: float) -> list[list[int]]:
    """Groups of ≥ 2 markers whose every mutual distance spread is at most ``threshold``.

    Args:
        std: ``(M, M)`` float64 distance std of each pair.
        known: ``(M, M)`` bool, the pair was seen together often enough to judge.
        threshold: the largest std allowed within a group (``std``'s units).

    Returns:
        Marker indices per group, each sorted, groups ordered by their first marker.
        Complete linkage: a group's *every* pair is within ``threshold``, so one
        marker near two bones does not chain them into one segment.
    """
    m = len(std)
    if m < 2:
        return []
    # Unknown pairs can never share a group: a spread far over any threshold.
    big = 1e6 * max(float(threshold), 1.0)
    spread = np.where(known, np.nan_to_num(std, nan=big), big)
    spread = np.minimum(np.maximum(spread, spread.T), big)
    np.fill_diagonal(spread, 0.0)
    labels = fcluster(linkage(squareform(spread, checks=False), "complete"), threshold, "distance")
    groups = [sorted(np.flatnonzero(labels == k).tolist()) for k in np.unique(labels)]
    return sorted((g for g in groups if len(g) >= 2), key=lambda g: g[0])


def reference_pose(
    xyz: np.ndarray, segments: list[list[int]], min_spread: float = _MIN_ANCHOR_SPREAD_MM
) -> tuple[np.ndarray, int | None]:
    """The markers in one frame, relative to their centroid.

    Args:
        xyz: ``(F, M, 3)`` float64, NaN where missing.
        segments: marker indices of each segment (the anchors a missing marker moves with).
        min_spread: anchors must stand this far off their line (``xyz``'s units).

    Returns:
        ``(positions, frame)``: ``(M, 3)`` float64 and the row used (the first with
        the most markers; None when no frame has any). A marker missing there is
        carried over from the nearest frame that has it and ≥ 3 of its segment's
        markers present in both frames, by their rigid motion (Kabsch), so it sits
        where it would have been; NaN when no frame allows that.
    """
    f, m = xyz.shape[:2]
    present = np.isfinite(xyz).all(axis=2)
    counts = present.sum(axis=1)
    if f == 0 or counts.max(initial=0) == 0:
        return np.full((m, 3), np.nan), None
    ref = int(np.argmax(counts))
    positions = np.where(present[ref][:, None], xyz[ref], np.nan)
    mates = [sorted({j for g in segments if i in g for j in g} - {i}) for i in range(m)]
    order = np.argsort(np.abs(np.arange(f) - ref), kind="stable")
    for i in np.flatnonzero(~present[ref]):
        anchors_ref = [j for j in mates[i] if present[ref, j]]
        if len(anchors_ref) < 3:
            continue
        for g in order:
            if not present[g, i]:
                continue
            anchors = [j for j in anchors_ref if present[g, j]]
            if len(anchors) < 3 or off_line_distance(xyz[g, anchors]) < min_spread:
                continue
            rot, shift = kabsch(xyz[g, anchors], xyz[ref, anchors])
            positions[i] = rot @ xyz[g, i] + shift
            break
    finite = np.isfinite(positions).all(axis=1)
    return positions - positions[finite].mean(axis=0), ref


def learn_marker_set(
    trajectories: MarkerTrajectories,
    *,
    segment_std_mm: float = DEFAULT_SEGMENT_STD_MM,
    min_frames: int = DEFAULT_MIN_FRAMES,
) -> MarkerSet:
    """A marker set learned from labelled trajectories.

    Args:
        trajectories: ``xyz`` ``(F, M, 3)`` float64 in ``units``, NaN where missing.
        segment_std_mm: the largest distance std (mm, converted to ``units`` for cm
            or m) between any two markers of one segment.
        min_frames: pairs seen together in fewer frames get no statistics and are
            never put in one segment.

    Returns:
        A MarkerSet with the trajectories' names and units; ``positions`` ``(M, 3)``
        the reference pose (:func:`reference_pose`, centroid at 0); ``distances``
        for every pair seen together in ≥ ``min_frames`` frames; non-rigid
        ``segments`` ``segment1``, ``segment2``, … (:func:`cluster_segments`, in the
        order of their first marker); ``extra["learned"]`` how it was learned
        (frames used, the reference frame's row, the parameters).
    """
    if segment_std_mm <= 0 or min_frames < 1:
        raise ValueError(
            f"need segment_std_mm > 0 and min_frames >= 1, got {segment_std_mm}, {min_frames}"
        )
    names = list(trajectories.names)
    xyz = trajectories.xyz
    # A marker with any coordinate missing is missing.
    xyz = np.where(np.isfinite(xyz).all(axis=2, keepdims=True), xyz, np.nan)
    count, mean, std, low, high = distance_statistics(xyz)
    known = count >= min_frames
    np.fill_diagonal(known, False)
    threshold = segment_std_mm / mm_per_unit(trajectories.units)
    groups = cluster_segments(std, known, threshold)
    positions, ref = reference_pose(
        xyz, groups, _MIN_ANCHOR_SPREAD_MM / mm_per_unit(trajectories.units)
    )
    segments = [
        Segment(f"segment{k}", tuple(names[i] for i in g), rigid=False)
        for k, g in enumerate(groups, start=1)
    ]
    distances = [
        DistanceStats(
            names[i],
            names[j],
            float(mean[i, j]),
            float(std[i, j]),
            float(low[i, j]),
            float(high[i, j]),
        )
        for i, j in zip(*np.nonzero(np.triu(known, 1)), strict=True)
    ]
    learned = {
        "frames": trajectories.n_frames,
        "frames_used": frames_used(trajectories),
        "reference_row": ref,
        "segment_std_mm": float(segment_std_mm),
        "min_frames": int(min_frames),
    }
    return MarkerSet(
        tuple(names),
        positions,
        tuple(segments),
        trajectories.units,
        tuple(distances),
        {"learned": learned},
    )

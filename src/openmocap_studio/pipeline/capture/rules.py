"""The capture stage's rules, one function each, on arrays (no state).

Shapes: ``C`` cameras, ``M`` markers; px are distorted image px. The stage
(stage.py) keeps the state across frame sets and calls these in order.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from openmocap_studio.model.reconstruction import Reconstruction
from openmocap_studio.pipeline.reconstruction.triangulation import CameraArrays, pixel_distances
from openmocap_studio.pipeline.reconstruction.view_evidence import Blobs, evidence

#: "Never confirmed": the frame-set count of a label that coasted off its marker.
NEVER = np.iinfo(np.int64).max // 4
#: The jump gate widens with the frames a prediction reaches over, up to this many.
MAX_GATE_FRAMES = 3


def finite_px(points: np.ndarray) -> np.ndarray:
    """``(...)`` bool: both coordinates of each ``(..., 2)`` point are finite (what
    ``np.all(np.isfinite(points), axis=-1)`` says, without a reduction's overhead)."""
    return np.isfinite(points[..., 0]) & np.isfinite(points[..., 1])


def lost_markers(predicted: np.ndarray) -> np.ndarray:
    """``(M,)`` bool: markers with a 3D prediction in no camera (new, or lost).
    ``predicted``: ``(C, M, 2)`` px, NaN where none."""
    return ~finite_px(predicted).any(axis=0)


def trusted_views(
    unconfirmed: np.ndarray,
    ever_valid: np.ndarray,
    trust_frames: int,
    trust_new_frames: int,
    isolated: np.ndarray | None = None,
) -> np.ndarray:
    """``(C, M)`` bool: a view whose label can be believed without other views — the
    3D result used it within ``trust_frames`` frame sets, or (a marker never
    placed yet) it was taken up (the click) within ``trust_new_frames`` and has not
    coasted since, or has stayed on a lone blob since (``isolated``, from
    :func:`update_isolated`). ``unconfirmed``: ``(C, M)`` frame sets since the 3D
    result last used each label (:data:`NEVER` once it coasted); ``ever_valid``:
    ``(M,)``."""
    recent = unconfirmed <= trust_frames
    new = unconfirmed <= trust_new_frames
    if isolated is not None:
        new = new | isolated
    return recent | (~ever_valid[None, :] & new)


def update_isolated(
    isolated: np.ndarray,
    held: np.ndarray,
    held_before: np.ndarray,
    measured: np.ndarray,
    points: np.ndarray,
    area: np.ndarray,
    poi_xy: Sequence[np.ndarray],
    poi_area: Sequence[np.ndarray],
    merge_area_ratio: float,
    watched: np.ndarray,
) -> np.ndarray:
    """The next ``(C, M)`` bool: the label has stayed on a lone blob since it was
    taken up. A label taken up afresh starts isolated; it stops being so, until
    taken up again, at the first frame it coasts, sits on a blob larger than
    ``merge_area_ratio`` times the camera's median POI area (two markers merged), or
    has another POI within two blob diameters (where a tracker can swap labels).

    ``points`` ``(C, M, 2)`` px and ``area`` ``(C, M)`` of each held label's POI;
    ``poi_xy[c]`` ``(N_c, 2)`` px and ``poi_area[c]`` ``(N_c,)`` every POI of camera c;
    ``watched`` ``(M,)`` bool the markers to follow (the others are False: once every
    marker is placed this costs nothing)."""
    out = isolated | (held & ~held_before)
    out &= measured & watched[None, :]
    if not out.any():
        return out  # every marker placed (the usual frame set): no camera to look at
    for c in range(len(poi_xy)):
        labels = np.flatnonzero(out[c])
        if not len(labels):
            continue
        xy, blob = poi_xy[c], poi_area[c]
        if len(xy) < 2:
            continue
        median_area = float(np.median(blob))
        near_px = 4.0 * np.sqrt(max(median_area, 1.0) / np.pi)  # two diameters
        d = pixel_distances(points[c, labels][:, None, :], xy[None, :, :])  # (L, N)
        nearest_other = np.partition(d, 1, axis=1)[:, 1]  # its own POI is at 0
        with np.errstate(invalid="ignore"):
            bad = (area[c, labels] > merge_area_ratio * median_area) | (nearest_other < near_px)
        out[c, labels[bad]] = False
    return out


def update_unconfirmed(
    unconfirmed: np.ndarray, held: np.ndarray, held_before: np.ndarray, measured: np.ndarray
) -> np.ndarray:
    """The next ``(C, M)`` counts: a label taken up afresh (a click, a hint, a spread)
    starts trusted (0), one that coasted (held but not measured) is :data:`NEVER`
    until the 3D result uses it again; the others age by one frame set."""
    out = np.where(held & ~held_before, 0, unconfirmed + 1)
    out[held & ~measured] = NEVER
    return out


def jumped_views(
    points: np.ndarray,
    predicted: np.ndarray,
    velocity_known: np.ndarray,
    jump_gate_px: float,
    unsure_radius_px: float,
    frames_ahead: np.ndarray | None = None,
) -> np.ndarray:
    """``(C, M)`` bool: a label farther from its marker's predicted position than the
    gate has left the marker (two views can agree on a wrong point along their
    epipolar line). The gate is wider for a marker whose velocity is not known
    (its prediction is where it was), and for a prediction ``frames_ahead`` ``(M,)``
    frames past the last sighting (frames left out): a constant-velocity
    prediction's error grows with the square of the frames it reaches over.
    ``points``, ``predicted``: ``(C, M, 2)`` px."""
    gate = np.where(velocity_known, jump_gate_px, unsure_radius_px)
    if frames_ahead is not None:
        gate = gate * np.minimum(frames_ahead, MAX_GATE_FRAMES) ** 2
    with np.errstate(invalid="ignore"):
        return pixel_distances(points, predicted) > gate[None, :]


def clean_views(
    points: np.ndarray,
    merged: np.ndarray,
    jumped: np.ndarray,
    trusted: np.ndarray,
    lost: np.ndarray,
    ever_valid: np.ndarray,
) -> np.ndarray:
    """``(C, M)`` bool: the views to reconstruct from as measured — a point, not on a
    merged blob, not jumped; a lost marker only from views whose label never left
    it or from three untrusted views that agree (two labels that coasted off it
    can settle on one wrong marker together); a marker lost after it was seen
    only from three views (two wrong labels always meet along their epipolar lines)."""
    clean = finite_px(points) & ~merged & ~jumped
    untrusted = clean & ~trusted & lost[None, :]
    clean &= ~(untrusted & (untrusted.sum(axis=0) < 3)[None, :])
    relost = lost & ever_valid & (clean.sum(axis=0) < 3)
    return clean & ~relost[None, :]


def limit_leaning(
    clean: np.ndarray, fill: np.ndarray, leaning: np.ndarray, max_leaning_frames: int
) -> tuple[np.ndarray, np.ndarray]:
    """A split position leans on the prediction: with two views an error along their
    epipolar line feeds the next prediction and drifts. A marker seen by fewer than
    three views (clean or split, ``(C, M)`` bool each) may lean on split views for
    ``max_leaning_frames`` frame sets in a row. ``leaning``: ``(M,)`` frame sets it
    has leaned so far. Returns the split views to use and the new counts."""
    few = (clean | fill).sum(axis=0) < 3
    now = np.any(fill, axis=0) & few
    counts = np.where(now, leaning + 1, 0)
    return fill & ~(now & (counts > max_leaning_frames))[None, :], counts


def only(rec: Reconstruction, keep: np.ndarray) -> Reconstruction:
    """``rec`` with the markers not in ``keep`` ``(M,)`` bool unplaced (no point, no
    residual, no views used)."""
    return replace(
        rec,
        xyz=np.where(keep[:, None], rec.xyz, np.nan),
        residual_px=np.where(keep, rec.residual_px, np.nan),
        used=rec.used & keep[:, None],
    )


def require_views_when_lost(
    rec: Reconstruction, lost: np.ndarray, ever_valid: np.ndarray
) -> Reconstruction:
    """A marker lost after it was seen comes back only where three views agree (the
    reconstructor may have kept two of the views offered)."""
    weak = rec.valid & lost & ever_valid & (rec.used.sum(axis=1) < 3)
    if not np.any(weak):
        return rec
    return only(rec, ~weak)


def drop_unborne_pairs(
    rec: Reconstruction,
    leaned: np.ndarray,
    arrays: CameraArrays,
    blobs: Sequence[Blobs],
    tolerance_px: float,
) -> Reconstruction:
    """A point of two views, one of them leaned on (``leaned`` ``(C, M)`` bool: the
    split-blob views of markers whose prediction coasts), stands unless another
    camera refutes it: it lands inside that camera's image, in front of it, on no
    blob (:func:`~openmocap_studio.pipeline.reconstruction.view_evidence.evidence`,
    ``blobs``: every camera's POIs; a camera that cannot see it says nothing, so a
    two-camera rig keeps its points). A prediction drifting over a cluster finds
    blobs to lean on in any two cameras, and two rays near an epipolar line always
    meet: such a point may be a ghost that a third camera sees as background."""
    pair = rec.valid & (rec.used.sum(axis=1) == 2) & (rec.used & leaned.T).any(axis=1)
    if not np.any(pair):
        return rec
    keep = np.ones(len(rec.names), bool)
    for m in np.flatnonzero(pair):
        views = set(np.flatnonzero(rec.used[m]).tolist())  # the cameras it was made of
        keep[m] = evidence(arrays, rec.xyz[m], views, blobs, tolerance_px)[1] == 0
    return rec if keep.all() else only(rec, keep)


def duplicate_loser(
    a: int, b: int, projected: np.ndarray, predicted: np.ndarray, used: np.ndarray
) -> int:
    """Of two markers ``a``, ``b`` on one 3D point, the one whose prediction is farther
    (px, mean over cameras; ``projected``, ``predicted`` ``(C, M, 2)``), or has none,
    or is seen by fewer views (``used`` ``(M, C)`` bool)."""

    def miss(m: int) -> float:
        d = np.linalg.norm(projected[:, m] - predicted[:, m], axis=1)
        d = d[np.isfinite(d)]
        return float(d.mean()) if len(d) else np.inf

    da, db = miss(a), miss(b)
    if da != db:
        return a if da > db else b
    return a if used[a].sum() < used[b].sum() else b


def depths(poses: np.ndarray, xyz: np.ndarray) -> np.ndarray:
    """``(C, M)`` depth of each point ``xyz`` ``(M, 3)`` in each camera (``poses``
    ``(C, 3, 4)`` [R | t]); NaN for NaN points."""
    R, t = poses[:, :, :3], poses[:, :, 3]
    return np.einsum("cj,mj->cm", R[:, 2, :], xyz) + t[:, 2:3]


def expected_area(marker_size: float, focal_px: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """``(C, M)`` px: the blob area of a lone marker at ``depth`` ``(C, M)`` in cameras
    of focal ``focal_px`` ``(C,)``, from the markers' common size (``sqrt(area) *
    depth / focal``; NaN when not learned yet)."""
    if not np.isfinite(marker_size):
        return np.full(depth.shape, np.nan)
    with np.errstate(invalid="ignore", divide="ignore"):
        side = marker_size * focal_px[:, None] / depth
    return np.where(side > 0, side * side, np.nan)


def measured_marker_size(
    area: np.ndarray, depth: np.ndarray, focal_px: np.ndarray, clean: np.ndarray
) -> float:
    """This frame set's markers' common size from its clean views (``(C, M)`` area px,
    depth, bool): the median of ``sqrt(area) * depth / focal`` (merged blobs do not
    move a median); NaN without a clean view."""
    if not np.any(clean):
        return float("nan")
    with np.errstate(invalid="ignore"):
        sizes = np.sort(np.sqrt(area[clean]) * depth[clean] / focal_px[np.nonzero(clean)[0]])
    # np.median's numbers without its overhead: the middle value, or the mean
    # (a + b) / 2 of the middle two; NaN if any is NaN (sorted last).
    n = len(sizes)
    if np.isnan(sizes[-1]):
        return float("nan")
    mid = n // 2
    if n % 2:
        return float(sizes[mid])
    return float((sizes[mid - 1] + sizes[mid]) / 2.0)

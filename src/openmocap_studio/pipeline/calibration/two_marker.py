"""Matching the ends of a 2-marker wand across views.

One view of a 2-marker wand shows two blobs that cannot be told apart. Two
views of the same frame allow two pairings, and only the right one is
consistent with the epipolar geometry of the pair. So, for every camera pair
sharing frames:

1. RANSAC on the fundamental matrix (in pixels: no focal needed): a sample is
   4 frames, every relative ordering of them (8 hypotheses, 8 correspondences
   each) gives an F by the normalised 8-point algorithm; a frame supports F when
   its better pairing has a small Sampson error.
2. F refitted on the supporting frames (twice), then each shared frame is
   decided: "same order", "swapped", or undecided when both pairings fit (the
   wand along an epipolar line) or neither does.

Then per frame, the views are put in one order: a root camera keeps its image
order and the others follow the decided pair relations (a breadth-first walk,
each camera taking the vote of its already-ordered neighbours; a camera whose
neighbours disagree, or that no decision reaches, is dropped from that frame).
Both ends are then the same physical marker in every kept view of a frame; the
wand's direction may differ between frames, which the symmetric wand model
does not mind.

Radial distortion bends epipolar lines, so the thresholds are loose and
relative (the wrong pairing is usually off by tens of pixels); the bundle
adjustment's outlier pass removes the rare wrong decision.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: RANSAC samples (each tries 8 orderings of 4 frames).
RANSAC_SAMPLES = 400
#: A frame supports a RANSAC hypothesis when its better pairing is within this (px, RMS of the two).
INLIER_PX = 3.0
#: A decided pairing fits within this (px) ...
DECIDE_PX = 12.0
#: ... and the other pairing is worse by this factor plus DECIDE_MARGIN_PX.
DECIDE_RATIO = 3.0
DECIDE_MARGIN_PX = 4.0


@dataclass(frozen=True)
class PairOrdering:
    """The relation of two cameras' wand orders.

    Attributes:
        frames: ``(n,)`` frame indices both cameras saw.
        relation: ``(n,)`` int8: 0 same order, 1 swapped, -1 undecided.
        inliers: frames supporting the final F.
    """

    frames: np.ndarray
    relation: np.ndarray
    inliers: int


def _hartley(x: np.ndarray) -> np.ndarray:
    """Normalising transform ``(3, 3)`` of points ``(n, 2)``: centroid 0, mean distance √2."""
    mu = x.mean(axis=0)
    d = float(np.mean(np.linalg.norm(x - mu, axis=1))) or 1.0
    s = np.sqrt(2.0) / d
    return np.array([[s, 0.0, -s * mu[0]], [0.0, s, -s * mu[1]], [0.0, 0.0, 1.0]])


def _eight_point(a: np.ndarray, b: np.ndarray, Ta: np.ndarray, Tb: np.ndarray) -> np.ndarray:
    """Fundamental matrices ``(H, 3, 3)`` (``b^T F a = 0``) from ``a``, ``b`` ``(H, n, 2)`` px,
    n ≥ 8, least squares, rank 2; ``Ta``, ``Tb`` normalise the pixels."""
    ah = np.concatenate([a, np.ones((*a.shape[:-1], 1))], axis=-1) @ Ta.T
    bh = np.concatenate([b, np.ones((*b.shape[:-1], 1))], axis=-1) @ Tb.T
    A = (bh[..., :, None] * ah[..., None, :]).reshape(*a.shape[:-1], 9)
    # Null vector from the 9x9 normal matrix (Hartley-normalised, so well conditioned):
    # an SVD of A would build its (n, n) U for nothing.
    _, vecs = np.linalg.eigh(np.swapaxes(A, -1, -2) @ A)
    F = vecs[..., :, 0].reshape(-1, 3, 3)
    U, S, Vt = np.linalg.svd(F)
    S[:, 2] = 0.0
    F = U @ (S[:, :, None] * Vt)
    F = Tb.T @ F @ Ta
    return F / np.linalg.norm(F, axis=(1, 2), keepdims=True)


def _sampson_px(F: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Sampson distances px of correspondences ``a``, ``b`` ``(M, 2)`` under
    ``F`` ``(H, 3, 3)`` → ``(H, M)`` (plain matrix products: fast for many F)."""
    ah = np.hstack([a, np.ones((len(a), 1))]).T  # (3, M)
    bh = np.hstack([b, np.ones((len(b), 1))]).T
    Fa = F @ ah  # epipolar lines in b, (H, 3, M)
    Ftb = np.swapaxes(F, 1, 2) @ bh  # epipolar lines in a
    num = np.sum(bh[None] * Fa, axis=1) ** 2
    den = Fa[:, 0] ** 2 + Fa[:, 1] ** 2 + Ftb[:, 0] ** 2 + Ftb[:, 1] ** 2
    return np.sqrt(num / np.maximum(den, 1e-300))


def _pairing_errors(F: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """RMS Sampson px of both pairings per frame: ``a``, ``b`` ``(n, 2, 2)`` →
    ``(H, n, 2)`` (last axis: same order, swapped)."""
    n = len(a)
    same = _sampson_px(F, a.reshape(-1, 2), b.reshape(-1, 2)).reshape(-1, n, 2)
    swap = _sampson_px(F, a.reshape(-1, 2), b[:, ::-1].reshape(-1, 2)).reshape(-1, n, 2)
    return np.sqrt(0.5 * np.stack([np.sum(same**2, -1), np.sum(swap**2, -1)], axis=-1))


def order_pair(a: np.ndarray, b: np.ndarray, rng: np.random.Generator) -> np.ndarray | None:
    """Relation of two views of the same 2-marker wand frames.

    Args:
        a, b: ``(n, 2, 2)`` px, each frame's two ends in each view's own order.
        rng: for the RANSAC samples.

    Returns:
        ``(n,)`` int8: 0 same order, 1 swapped, -1 undecided; None when no
        epipolar geometry explains the frames (fewer than 16 supporting).
    """
    n = len(a)
    if n < 8:
        return None
    Ta, Tb = _hartley(a.reshape(-1, 2)), _hartley(b.reshape(-1, 2))
    # Every pairing of the 4 sampled frames: 16 hypotheses per sample.
    flips = np.array([[(k >> m) & 1 for m in range(4)] for k in range(16)], bool)
    # Hypotheses are scored on at most 400 frames (the decision uses all).
    probe = rng.choice(n, min(n, 300), replace=False)
    pa, pb = a[probe], b[probe]
    best_F, best_count = None, -1
    samples, needed = 0, RANSAC_SAMPLES
    while samples < needed:
        idx = np.stack([rng.choice(n, 4, replace=False) for _ in range(16)])  # (S, 4)
        samples += 16
        sa = a[idx]  # (S, 4, 2, 2)
        sb = b[idx]
        sb_h = np.where(flips[None, :, :, None, None], sb[:, None, :, ::-1], sb[:, None])
        sa_h = np.broadcast_to(sa[:, None], sb_h.shape)
        Fs = _eight_point(sa_h.reshape(-1, 8, 2), sb_h.reshape(-1, 8, 2), Ta, Tb)
        err = _pairing_errors(Fs, pa, pb).min(axis=-1)  # (H, probe)
        count = np.sum(err < INLIER_PX, axis=1)
        h = int(np.argmax(count))
        if count[h] > best_count:
            best_F, best_count = Fs[h], int(count[h])
            # Adaptive stop: 99.9 % sure a sample of 4 supporting frames was drawn.
            w = min(best_count / len(probe), 0.999)
            needed = min(RANSAC_SAMPLES, int(np.ceil(np.log(1e-3) / np.log(1.0 - w**4))))
    if best_F is None or best_count < min(16, len(probe) // 2):
        return None
    F = best_F
    for _ in range(2):  # refit on the frames it explains, with their pairing
        e = _pairing_errors(F[None], a, b)[0]
        pick = np.argmin(e, axis=1)
        good = e[np.arange(n), pick] < max(INLIER_PX, 2.0 * np.median(e.min(axis=1)))
        if good.sum() < 8:
            break
        bb = np.where(pick[good, None, None] == 1, b[good][:, ::-1], b[good])
        F = _eight_point(a[good].reshape(1, -1, 2), bb.reshape(1, -1, 2), Ta, Tb)[0]
    e = _pairing_errors(F[None], a, b)[0]
    pick = np.argmin(e, axis=1)
    lo, hi = e.min(axis=1), e.max(axis=1)
    decided = (lo < DECIDE_PX) & (hi > DECIDE_RATIO * lo + DECIDE_MARGIN_PX)
    if np.sum(decided & (lo < INLIER_PX)) < 16:
        return None
    return np.where(decided, pick, -1).astype(np.int8)


def order_two_marker_views(
    points: np.ndarray, min_shared: int = 15, seed: int = 0
) -> tuple[np.ndarray, dict[tuple[int, int], PairOrdering]]:
    """Put the two ends of a 2-marker wand in one order across the views of each frame.

    Args:
        points: ``(C, F, 2, 2)`` px, each view's ends in any order, NaN where unseen.
        min_shared: fewest shared frames for a pair to be matched.
        seed: RANSAC seed (deterministic results).

    Returns:
        ``(C, F, 2, 2)`` px with consistent ends per frame (views that could not
        be ordered are NaN), and the pair relations that were found.
    """
    pts = np.asarray(points, np.float64)
    C, F = pts.shape[:2]
    seen = np.all(np.isfinite(pts), axis=(2, 3))
    rng = np.random.default_rng(seed)
    # relation[i, j, f]: 0 same, 1 swapped, -1 unknown.
    relation = np.full((C, C, F), -1, np.int8)
    pairs: dict[tuple[int, int], PairOrdering] = {}
    for i in range(C):
        for j in range(i + 1, C):
            frames = np.nonzero(seen[i] & seen[j])[0]
            if len(frames) < min_shared:
                continue
            rel = order_pair(pts[i, frames], pts[j, frames], rng)
            if rel is None:
                continue
            relation[i, j, frames] = rel
            relation[j, i, frames] = rel
            pairs[(i, j)] = PairOrdering(frames, rel, int(np.sum(rel >= 0)))
    out = np.full_like(pts, np.nan)
    decided = relation >= 0
    for f in np.nonzero(seen.sum(axis=0) >= 2)[0]:
        cams = np.nonzero(seen[:, f])[0]
        degree = decided[cams][:, cams, f].sum(axis=1)
        if degree.max() == 0:
            continue
        root = int(cams[np.argmax(degree)])
        flip = {root: 0}
        dropped: set[int] = set()
        while True:
            best, best_votes = None, []
            for j in cams:
                if j in flip or j in dropped:
                    continue
                votes = [flip[i] ^ int(relation[i, j, f]) for i in flip if decided[i, j, f]]
                if len(votes) > len(best_votes):
                    best, best_votes = int(j), votes
            if best is None:
                break
            if len(set(best_votes)) == 1:
                flip[best] = best_votes[0]
            else:
                dropped.add(best)  # its neighbours disagree: a wrong decision somewhere
        if len(flip) < 2:
            continue
        for c, fl in flip.items():
            out[c, f] = pts[c, f, ::-1] if fl else pts[c, f]
    return out, pairs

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

Most of the work is not the solver's: the gating and costs are compiled
(:mod:`._kernels`, same floats as the numpy expressions they replace), and a
frame whose optimum is certain without it (labels that compete with no other,
small groups of competing labels whose best choice beats the next by more than
rounding) is assigned directly. Only a close call or a large tangle goes to the
solver, on the very matrix it always got, so the answer is always the one the
solver gives.
"""

from __future__ import annotations

from types import ModuleType

import numpy as np

_KERNELS: ModuleType | None = None


def linear_sum_assignment(cost: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``scipy.optimize.linear_sum_assignment``, imported on the first call: the
    package costs ~1 s of start-up, and most frames are settled without it."""
    from scipy.optimize import linear_sum_assignment as solve

    return solve(cost)


def _kernels() -> ModuleType:
    """The compiled gating kernels (numba imported on first use, not at import)."""
    global _KERNELS
    if _KERNELS is None:
        from openmocap_studio.pipeline.tracking import _kernels

        _KERNELS = _kernels
    return _KERNELS


def _f64(a: object, shape: tuple[int, ...]) -> np.ndarray:
    """``a`` as a C-contiguous float64 array of ``shape`` (no copy when it already is)."""
    if type(a) is np.ndarray and a.dtype == np.float64 and a.flags.c_contiguous:
        return a.reshape(shape)
    return np.ascontiguousarray(a, np.float64).reshape(shape)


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
    centers = _f64(centers, (-1, 2))
    gates = _f64(gates, (-1,))
    sigmas = gates / 3.0 if sigmas is None else _f64(sigmas, (-1,))
    # The log of every sigma is taken, not only of the labels with an allowed
    # point: a zero gate (a label that can match nothing) must not warn.
    with np.errstate(divide="ignore", invalid="ignore"):
        return associate_arrays(centers, gates, _f64(points, (-1, 2)), sigmas)


def associate_arrays(
    centers: np.ndarray, gates: np.ndarray, points: np.ndarray, sigmas: np.ndarray
) -> np.ndarray:
    """:func:`associate` of arrays already C-contiguous float64 of the documented
    shapes, ``sigmas`` given and > 0 (the trackers' per-frame call: no
    conversions)."""
    m = len(centers)
    out = np.full(m, -1, np.int64)
    if m == 0 or len(points) == 0:
        return out
    kernels = _kernels()
    # Only labels and points with at least one allowed pair take part. When the
    # optimum is certain (no label with a choice and no point wanted twice: every
    # allowed pair is the optimum, as a match never costs more than the miss; or
    # each group of competing labels has a clear best choice) the kernel assigns
    # it; otherwise it builds the matrix this function always solved, to the bit.
    code, full, index, forbidden = kernels.gate_and_cost(
        centers, gates, sigmas, 2.0 * np.log(sigmas), points, out
    )
    if code == kernels.SOLVE:
        _, col_of_row = linear_sum_assignment(full)
        kernels.scatter(col_of_row, full, index, forbidden, out)
    return out

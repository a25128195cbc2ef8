"""Spike removal: samples far from what their neighbours predict become missing.

Each present sample is compared with the leave-one-out prediction of a quadratic
fitted (least squares) to the present samples within ``half`` frames on each side,
the sample itself excluded: smooth motion, accelerations included, is predicted to
well under a millimetre, a spike is not. A sample is a spike when its prediction
error exceeds ``max(min_mm, k * 1.4826 * median error)`` of its marker and is the
largest within its window (a spike also spoils its neighbours' predictions, by a
smaller amount); removal repeats until nothing is left over the threshold. An
extrapolated prediction (the take's first and last frames) is less sure: its
threshold is ``edge_factor`` times larger. Spikes
become NaN, ready for gap filling.
"""

from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np

from openmocap_studio.errors import InputError
from openmocap_studio.model.trajectory import MarkerTrajectories
from openmocap_studio.pipeline.postprocessing.report import ChangeReport


def _prediction_weights(offsets: np.ndarray) -> np.ndarray | None:
    """Weights ``w`` (len(offsets),) with ``x(0) ≈ w @ x(offsets)`` for a least-squares
    quadratic; None when the offsets cannot fix one (fewer than 3, or one side)."""
    if len(offsets) < 3:
        return None
    design = np.vander(offsets.astype(np.float64), 3, increasing=True)  # 1, t, t^2
    pinv = np.linalg.pinv(design)
    if np.linalg.matrix_rank(design) < 3:
        return None
    return pinv[0]  # the constant term is the value at t = 0


def prediction_errors(xyz: np.ndarray, half: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """``(F, M)`` mm: distance of each sample to its leave-one-out quadratic prediction
    from the present samples within ``half`` frames (NaN where missing or not
    predictable), and ``(F, M)`` bool: the prediction was an extrapolation (every
    neighbour on one side, as at the take's ends).

    Args:
        xyz: ``(F, M, 3)`` NaN where missing.
    """
    f, m = xyz.shape[:2]
    present = np.all(np.isfinite(xyz), axis=2)
    offsets = np.array([d for d in range(-half, half + 1) if d != 0])
    full = _prediction_weights(offsets)
    assert full is not None
    err = np.full((f, m), np.nan)
    one_sided = np.zeros((f, m), bool)
    # Interior samples with every neighbour present: one weighted sum for all of them.
    if f > 2 * half:
        centre = np.arange(half, f - half)
        stack = np.stack([xyz[centre + d] for d in offsets])  # (K, F', M, 3)
        ok = present[centre] & np.all(np.stack([present[centre + d] for d in offsets]), axis=0)
        pred = np.einsum("k,kfmc->fmc", full, np.nan_to_num(stack))
        dist = np.linalg.norm(xyz[centre] - pred, axis=2)
        err[centre[:, None].repeat(m, 1)[ok], np.nonzero(ok)[1]] = dist[ok]
    else:
        ok = np.zeros((0, m), bool)
    # The rest (edges, neighbours missing): per sample, with the neighbours there are.
    done = np.zeros((f, m), bool)
    if f > 2 * half:
        done[half : f - half] = ok
    cache: dict[tuple[int, ...], np.ndarray | None] = {}
    for i, j in zip(*np.nonzero(present & ~done), strict=True):
        have = [d for d in offsets if 0 <= i + d < f and present[i + d, j]]
        key = tuple(have)
        if key not in cache:
            cache[key] = _prediction_weights(np.array(have))
        w = cache[key]
        if w is not None:
            pred = w @ xyz[i + np.array(have), j]
            err[i, j] = float(np.linalg.norm(xyz[i, j] - pred))
            one_sided[i, j] = have[0] > 0 or have[-1] < 0
    return err, one_sided


def remove_spikes(
    trajectories: MarkerTrajectories,
    *,
    half: int = 3,
    k: float = 8.0,
    min_mm: float = 10.0,
    edge_factor: float = 2.0,
    max_rounds: int = 10,
) -> tuple[MarkerTrajectories, ChangeReport]:
    """Remove (NaN) spikes (see the module docstring). Returns new trajectories and
    the report (``changed`` = the removed samples)."""
    if half < 2:
        raise InputError(f"spike window half-width must be >= 2 frames, got {half}", "--despike")
    if not (k > 0 and min_mm >= 0):
        raise InputError(f"spike threshold must be positive (k={k}, min={min_mm} mm)", "--despike")
    xyz = trajectories.xyz.copy()
    spikes = np.zeros(xyz.shape[:2], bool)
    err, one_sided = prediction_errors(xyz, half)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a marker never present
        scale = np.nanmedian(err, axis=0)
    limit = np.maximum(min_mm, k * 1.4826 * np.nan_to_num(scale, nan=0.0))
    for _ in range(max_rounds):
        e = np.nan_to_num(err, nan=0.0)
        padded = np.pad(e, ((half, half), (0, 0)))
        local_max = np.max(np.stack([padded[d : d + len(e)] for d in range(2 * half + 1)]), axis=0)
        judged = np.where(one_sided, e / edge_factor, e)
        new = (judged > limit[None, :]) & (e >= local_max)
        if not new.any():
            break
        spikes |= new
        xyz[new] = np.nan
        err, one_sided = prediction_errors(xyz, half)
    report = ChangeReport("despike", list(trajectories.names), spikes)
    for i, name in enumerate(trajectories.names):
        if spikes[:, i].any():
            report.details[name] = f"threshold {limit[i]:.1f} mm"
    return replace(trajectories, xyz=xyz), report

"""Accuracy of a reconstruction against ground truth (synthetic takes, benchmarks)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from openmocap_studio.model.calibration import Calibration
from openmocap_studio.model.trajectory import MarkerTrajectories
from openmocap_studio.pipeline.feedback import project_markers


@dataclass(frozen=True)
class AccuracyReport:
    """Errors of reconstructed markers against the truth (distances in the truth's units).

    ``coverage`` is the fraction of the marker-frames seen by ≥ 2 cameras that were
    reconstructed, over the markers the result names (a marker nobody labelled
    cannot be reconstructed with a name); ``swapped`` counts reconstructed marker-frames more than
    ``gross_mm`` from their own truth but within ``gross_mm`` of another marker's
    (a label swap); ``gross`` counts all marker-frames off by more than ``gross_mm``.
    """

    rms_mm: float
    max_mm: float
    gross: int
    swapped: int
    reconstructed: int
    visible_2plus: int
    reconstructed_of_visible: int
    gross_mm: float

    @property
    def coverage(self) -> float:
        return self.reconstructed_of_visible / self.visible_2plus if self.visible_2plus else 1.0

    def summary(self) -> str:
        return (
            f"RMS {self.rms_mm:.3f} mm, max {self.max_mm:.2f} mm, "
            f"{self.gross} marker-frames > {self.gross_mm:g} mm ({self.swapped} swapped), "
            f"coverage {100 * self.coverage:.2f} % of {self.visible_2plus} marker-frames seen "
            f"by >= 2 cameras"
        )


def visible_counts(calibration: Calibration, truth: MarkerTrajectories) -> np.ndarray:
    """``(F, M)`` int: how many cameras see each true marker (in front, inside the image)."""
    counts = np.zeros(truth.xyz.shape[:2], np.int64)
    for f in range(truth.n_frames):
        projected = project_markers(calibration, truth.xyz[f])
        counts[f] = np.all(np.isfinite(projected), axis=2).sum(axis=0)
    return counts


def compare(
    result: MarkerTrajectories,
    truth: MarkerTrajectories,
    calibration: Calibration,
    *,
    gross_mm: float = 30.0,
) -> AccuracyReport:
    """Match markers by name (missing names count as not reconstructed) and frames by row."""
    n = min(result.n_frames, truth.n_frames)
    true_xyz = truth.xyz[:n]
    ours = np.full_like(true_xyz, np.nan)
    for m, name in enumerate(truth.names):
        if name in result.names:
            ours[:, m] = result.xyz[:n, result.names.index(name)]
    got = np.all(np.isfinite(ours), axis=2) & np.all(np.isfinite(true_xyz), axis=2)
    err = np.linalg.norm(ours - true_xyz, axis=2)
    errors = err[got]
    # Distance of each reconstructed point to every other true marker of its frame.
    d_other = np.linalg.norm(ours[:, :, None, :] - true_xyz[:, None, :, :], axis=3)
    idx = np.arange(true_xyz.shape[1])
    d_other[:, idx, idx] = np.inf
    with np.errstate(invalid="ignore"):
        near_other = np.nanmin(np.where(np.isfinite(d_other), d_other, np.inf), axis=2) < gross_mm
    gross = got & (err > gross_mm)
    named = np.array([name in result.names for name in truth.names])
    visible = (visible_counts(calibration, truth)[:n] >= 2) & named[None, :]
    return AccuracyReport(
        rms_mm=float(np.sqrt(np.mean(errors**2))) if errors.size else float("nan"),
        max_mm=float(errors.max()) if errors.size else float("nan"),
        gross=int(gross.sum()),
        swapped=int((gross & near_other).sum()),
        reconstructed=int(got.sum()),
        visible_2plus=int(visible.sum()),
        reconstructed_of_visible=int((got & visible).sum()),
        gross_mm=gross_mm,
    )

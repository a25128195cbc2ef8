"""Accuracy of a reconstruction against ground truth (synthetic takes, benchmarks)."""

from __future__ import annotations

import time
from dataclasses import dataclass
from os import PathLike
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from openmocap_studio.model.calibration import Calibration
from openmocap_studio.model.trajectory import MarkerTrajectories
from openmocap_studio.pipeline.feedback import project_markers

if TYPE_CHECKING:
    from openmocap_studio.model.labels import InitialLabels
    from openmocap_studio.model.marker_set import MarkerSet
    from openmocap_studio.pipeline.runner import PipelineSettings, RunSummary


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


@dataclass(frozen=True)
class TakeEvaluation:
    """One rendered take through ``process``, against its ground truth."""

    report: AccuracyReport
    summary: RunSummary
    trc: MarkerTrajectories  # what was written, read back
    seconds: float  # the processing (run_take) alone


def evaluate_take(
    take_dir: str | PathLike[str],
    out: str | PathLike[str],
    labels: InitialLabels | None = None,
    settings: PipelineSettings | None = None,
    *,
    marker_set: MarkerSet | None = None,
) -> TakeEvaluation:
    """Process a rendered take (a folder with take.json, calibration.json and
    ground_truth.trc: :func:`~openmocap_studio.cameras.synth_take.render_take`) as
    ``openmocap-studio process`` does, the TRC to ``out``, and compare it with the
    truth. ``labels``: default the take's labels.json (none when a ``marker_set``
    is given)."""
    from openmocap_studio.io.calibration_file import read_calibration
    from openmocap_studio.io.labels_file import read_labels
    from openmocap_studio.io.take import read_take
    from openmocap_studio.io.trc import TrcWriter, read_trc
    from openmocap_studio.pipeline.runner import run_take, session_names

    folder = Path(take_dir)
    take = read_take(folder)
    calibration = read_calibration(folder / "calibration.json")
    if labels is None and marker_set is None:
        labels = read_labels(folder / "labels.json")
    writer = TrcWriter()
    writer.open(out, session_names(labels, marker_set), take.fps, calibration.units)
    start = time.perf_counter()
    try:
        summary = run_take(take, calibration, labels, [writer], settings, marker_set=marker_set)
    finally:
        writer.close()
    seconds = time.perf_counter() - start
    trc = read_trc(out)
    report = compare(trc, read_trc(folder / "ground_truth.trc"), calibration)
    return TakeEvaluation(report, summary, trc, seconds)

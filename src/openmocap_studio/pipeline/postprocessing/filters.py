"""Zero-phase Butterworth low-pass (scipy.signal ``sosfiltfilt``), per run of present
samples: gaps are never bridged, so a filter cannot invent data there."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from scipy.signal import butter, sosfiltfilt

from openmocap_studio.errors import InputError
from openmocap_studio.model.trajectory import MarkerTrajectories
from openmocap_studio.pipeline.postprocessing.report import ChangeReport


def _runs(present: np.ndarray) -> list[tuple[int, int]]:
    """``(start, stop)`` of the runs of present samples (stop exclusive)."""
    padded = np.concatenate(([False], present, [False]))
    edges = np.diff(padded.astype(np.int8))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return list(zip(starts.tolist(), stops.tolist(), strict=True))


def lowpass(
    trajectories: MarkerTrajectories, cutoff_hz: float, *, order: int = 4
) -> tuple[MarkerTrajectories, ChangeReport]:
    """Filter every marker's runs of present samples with a zero-phase Butterworth
    low-pass of ``order`` (applied forward and back, so the effective order is
    doubled and there is no lag) at ``cutoff_hz``.

    Runs shorter than 3 samples are left as they are (listed in ``skipped``); runs
    shorter than scipy's default padding are filtered with padding ``len - 1``.
    Returns new trajectories and the report (``max_change_mm`` per marker).
    """
    nyquist = trajectories.rate_hz / 2.0
    if not 0 < cutoff_hz < nyquist:
        raise InputError(
            f"cut-off {cutoff_hz} Hz must be between 0 and half the frame rate ({nyquist:g} Hz)",
            "--lowpass",
        )
    if order < 1:
        raise InputError(f"filter order must be >= 1, got {order}", "--lowpass")
    sos = butter(order, cutoff_hz / nyquist, output="sos")
    default_pad = 3 * (2 * len(sos) + 1)
    xyz = trajectories.xyz.copy()
    present = np.all(np.isfinite(xyz), axis=2)
    changed = np.zeros(present.shape, bool)
    max_change = np.zeros(len(trajectories.names))
    skipped: list[str] = []
    for m, name in enumerate(trajectories.names):
        for start, stop in _runs(present[:, m]):
            n = stop - start
            if n < 3:
                skipped.append(f"{name}: {n} samples at {start} too short to filter")
                continue
            before = xyz[start:stop, m]
            after = sosfiltfilt(sos, before, axis=0, padlen=min(default_pad, n - 1))
            moved = np.linalg.norm(after - before, axis=1)
            xyz[start:stop, m] = after
            changed[start:stop, m] = moved > 0
            max_change[m] = max(max_change[m], float(moved.max()))
    report = ChangeReport("low-pass", list(trajectories.names), changed, skipped, max_change)
    report.details = {"filter": f"Butterworth order {order}, {cutoff_hz:g} Hz, zero phase"}
    return replace(trajectories, xyz=xyz), report

"""Gap filling, spike removal and low-pass on a real walk (gaps and spikes cut in it:
the original samples are the ground truth)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from openmocap_studio.errors import InputError
from openmocap_studio.io.trc import read_trc
from openmocap_studio.model.trajectory import MarkerTrajectories
from openmocap_studio.pipeline.postprocessing import (
    fill_gaps_rigid,
    fill_gaps_spline,
    find_gaps,
    lowpass,
    remove_spikes,
)

GAP_LENGTHS = (3, 5, 10, 20)  # frames at 60 Hz: 50 ms to 330 ms


@pytest.fixture
def walk(data_dir: Path) -> MarkerTrajectories:
    return read_trc(data_dir / "opensim_gait2354_subject01_walk1.trc")


def _cut(walk: MarkerTrajectories, seed: int = 0) -> tuple[MarkerTrajectories, np.ndarray, dict]:
    """Gaps of each length in every marker (one per marker, at random places)."""
    rng = np.random.default_rng(seed)
    mask = np.zeros(walk.xyz.shape[:2], bool)
    length_of = {}
    for m in range(walk.n_markers):
        length = GAP_LENGTHS[m % len(GAP_LENGTHS)]
        start = int(rng.integers(5, walk.n_frames - length - 5))
        mask[start : start + length, m] = True
        length_of[m] = length
    xyz = walk.xyz.copy()
    xyz[mask] = np.nan
    return replace(walk, xyz=xyz), mask, length_of


def _errors(filled: np.ndarray, truth: np.ndarray, mask: np.ndarray) -> np.ndarray:
    return np.linalg.norm(filled - truth, axis=2)[mask]


def test_find_gaps_only_interior() -> None:
    present = np.array([0, 1, 1, 0, 0, 1, 0, 1, 0], bool)
    assert find_gaps(present) == [(3, 5), (6, 7)]


def test_spline_fill_error_and_limit(walk: MarkerTrajectories) -> None:
    cut, mask, length_of = _cut(walk)
    filled, report = fill_gaps_spline(cut, max_gap=10)
    assert np.all(np.isnan(cut.xyz[mask]))  # the input is left as it was
    short = np.zeros_like(mask)
    for m, length in length_of.items():
        if length <= 10:
            short[:, m] = mask[:, m]
    assert np.array_equal(report.changed, short)
    long_ = mask & ~short
    assert np.all(np.isnan(filled.xyz[long_]))  # never a fill across a longer gap
    assert len(report.skipped) == int(long_.any(axis=0).sum())
    assert np.array_equal(filled.xyz[~mask], walk.xyz[~mask])  # the rest untouched
    lines = []
    for length in (3, 5, 10):
        cols = [m for m, n in length_of.items() if n == length]
        e = _errors(filled.xyz[:, cols], walk.xyz[:, cols], mask[:, cols])
        lines.append(f"{length} frames: RMS {np.sqrt(np.mean(e**2)):.2f} mm, max {e.max():.2f}")
        # Measured on this walk (seed 0): 3 -> 1.45, 5 -> 1.72, 10 -> 6.49 mm RMS.
        assert np.sqrt(np.mean(e**2)) < {3: 3.0, 5: 4.0, 10: 15.0}[length]
    print("spline fill error:", "; ".join(lines))


def test_rigid_fill_error_and_limit(walk: MarkerTrajectories) -> None:
    cut, mask, length_of = _cut(walk, seed=1)
    filled, report = fill_gaps_rigid(cut, max_gap=10, max_rigidity_mm=8.0)
    long_ = np.zeros_like(mask)
    for m, length in length_of.items():
        if length > 10:
            long_[:, m] = mask[:, m]
    assert np.all(np.isnan(filled.xyz[long_]))
    assert not (report.changed & long_).any() and not (report.changed & ~mask).any()
    assert report.n_changed > 0.5 * (mask & ~long_).sum()  # most short gaps had donors
    e = _errors(filled.xyz, walk.xyz, report.changed)
    print(
        f"rigid fill error: {report.n_changed} samples, RMS {np.sqrt(np.mean(e**2)):.2f} mm, "
        f"max {e.max():.2f} mm; {len(report.skipped)} gaps left alone"
    )
    assert np.sqrt(np.mean(e**2)) < 10.0
    # Without a limit the 20-frame gaps are filled too, from donors.
    unlimited, report2 = fill_gaps_rigid(cut, max_rigidity_mm=8.0)
    assert report2.n_changed > report.n_changed
    e2 = _errors(unlimited.xyz, walk.xyz, report2.changed)
    print(f"rigid fill, no limit: RMS {np.sqrt(np.mean(e2**2)):.2f} mm over {report2.n_changed}")


def test_rigid_fill_exact_on_a_rigid_body() -> None:
    # Four markers on one body, rotating and moving: the fill is exact.
    rng = np.random.default_rng(2)
    body = rng.uniform(-100, 100, (4, 3))
    t = np.linspace(0, 2, 120)
    xyz = np.empty((120, 4, 3))
    for i, ti in enumerate(t):
        a = 1.5 * ti
        rot = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
        xyz[i] = body @ rot.T + [300 * ti, 50 * np.sin(3 * ti), 1000]
    cut = xyz.copy()
    cut[40:80, 3] = np.nan
    traj = MarkerTrajectories(["a", "b", "c", "d"], cut, 60.0)
    filled, report = fill_gaps_rigid(traj)
    assert report.n_changed == 40 and report.details["d"] == "donors a, b, c"
    assert np.max(np.abs(filled.xyz - xyz)) < 1e-9


def test_despike_finds_every_spike_and_nothing_else(walk: MarkerTrajectories) -> None:
    rng = np.random.default_rng(3)
    xyz = walk.xyz.copy()
    spots = [(0, 5), (30, 3), (60, 10), (61, 30), (90, 20), (100, 33), (150, 7)]
    for i, m in spots:
        direction = rng.normal(size=3)
        xyz[i, m] += 30.0 * direction / np.linalg.norm(direction)  # 30 mm spikes
    cleaned, report = remove_spikes(replace(walk, xyz=xyz))
    assert sorted(map(tuple, np.argwhere(report.changed).tolist())) == sorted(spots)
    assert np.all(np.isnan(cleaned.xyz[tuple(np.array(spots).T)]))
    assert remove_spikes(walk)[1].n_changed == 0  # the clean walk has none
    # Removed spikes refilled by the spline come back close to the truth.
    refilled, _ = fill_gaps_spline(cleaned, max_gap=2)
    inside = [(i, m) for i, m in spots if 0 < i < walk.n_frames - 1]
    e = [np.linalg.norm(refilled.xyz[i, m] - walk.xyz[i, m]) for i, m in inside]
    assert max(e) < 3.0


def test_lowpass_zero_phase_and_gaps() -> None:
    rate, f = 100.0, 500
    t = np.arange(f) / rate
    slow = 100.0 * np.sin(2 * np.pi * 1.0 * t)
    noise = 5.0 * np.sin(2 * np.pi * 25.0 * t)
    xyz = np.zeros((f, 1, 3))
    xyz[:, 0, 0] = slow + noise
    xyz[200:210, 0] = np.nan
    traj = MarkerTrajectories(["a"], xyz, rate)
    out, report = lowpass(traj, 6.0)
    assert np.all(np.isnan(out.xyz[200:210, 0]))  # gaps stay gaps
    body = np.r_[30:170, 240:470]  # away from the ends of the runs
    # 25 Hz removed, 1 Hz kept with no lag (zero phase).
    assert np.max(np.abs(out.xyz[body, 0, 0] - slow[body])) < 0.5
    assert report.max_change_mm is not None and 4.0 < report.max_change_mm[0] < 8.0
    with pytest.raises(InputError, match="half the frame rate"):
        lowpass(traj, 60.0)


def test_reports_summarise() -> None:
    xyz = np.zeros((10, 1, 3))
    xyz[4:6] = np.nan
    _, report = fill_gaps_spline(MarkerTrajectories(["a"], xyz, 10.0), 5)
    assert report.summary() == "spline fill: 2 samples in 1 markers (a 2)"
    with pytest.raises(InputError, match="whole number"):
        fill_gaps_spline(MarkerTrajectories(["a"], xyz, 10.0), 0)

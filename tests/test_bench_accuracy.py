"""scripts/bench_accuracy.py --quick as a regression test: the walking capture
through 2, 4 and 8 synthetic cameras must keep its accuracy (no marker-frame off
by more than 30 mm, no swap, RMS and coverage as measured when the capture stage
was tuned)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "bench_accuracy.py"

# (cameras, RMS mm at most, coverage at least): the numbers of the tuned stage
# (RMS 0.60 / 0.21 / 0.11 mm, coverage 36.1 / 94.7 / 99.3 %) with a little room.
# 4 cameras since names spread through two lone views (2026-12-25): coverage
# 99.9 %, RMS 0.34 mm, of which the 5582 marker-frames placed before 0.195 mm (was
# 0.215) and the 301 seen by two views only 1.26 mm.
LIMITS = {2: (0.8, 0.35), 4: (0.4, 0.99), 8: (0.15, 0.99)}


def _bench():
    spec = importlib.util.spec_from_file_location("bench_accuracy", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.slow
@pytest.mark.parametrize("cameras", sorted(LIMITS))
def test_walking_capture_accuracy_holds(cameras: int, tmp_path: Path) -> None:
    bench = _bench()
    (case,) = [c for c in bench.cases(quick=True) if c[2] == cameras]
    _, trajectory, n, seed, wide = case
    report, _ = bench.run_case(tmp_path, trajectory, n, seed, wide)
    rms_max, coverage_min = LIMITS[cameras]
    assert report.gross == 0 and report.swapped == 0, report.summary()
    assert report.rms_mm <= rms_max, report.summary()
    assert report.coverage >= coverage_min, report.summary()


def test_the_sweep_runs_every_rig_with_labels_at_both_frames() -> None:
    """``--sweep``: 25 rigs of the walk always, 10 of the two runs when ../shared has
    them, each labelled at frame 0 and at frame 50."""
    bench = _bench()
    cases = bench.sweep_cases()
    rigs = {(motion, n, seed) for motion, _, n, seed, _ in cases}
    assert sorted(frame for *_, frame in cases) == [0] * len(rigs) + [50] * len(rigs)
    walk = {r for r in rigs if r[0] == "walk"}
    assert len(walk) == 25 and len(rigs) in (25, 35)
    assert ("walk", 4, 0) not in walk  # --rigs has those

"""Automatic detector settings against the best hand-picked ones, on rigs nobody tuned.

For markers 2, 3, 5, 10 and 30 px across, dim (peak 120) and bright (saturated),
each camera with a lamp reflection and hot pixels: the real walking capture
(41 markers) is rendered through 4 synthetic cameras and processed

- with no detector options (``threshold``/``min_area``/``max_area`` "auto"), and
- with every setting of a grid of thresholds x min areas x max areas,

and the script prints, per case, the automatic result, the best of the grid
(highest coverage, then lowest RMS) and the ratios. Usage::

    python scripts/bench_auto_detector.py [--frames 60] [--quick] [--out DIR]

``--quick`` runs 3, 10 px dim + bright only (the regression test runs two cases).
"""

from __future__ import annotations

import argparse
import itertools
import shutil
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from openmocap_studio.cameras.rig import SyntheticRig
from openmocap_studio.cameras.scenes import TrajectoryScene
from openmocap_studio.cameras.synth_take import render_take
from openmocap_studio.pipeline.evaluation import AccuracyReport, evaluate_take
from openmocap_studio.pipeline.runner import PipelineSettings

ROOT = Path(__file__).resolve().parents[1]
WALK = ROOT / "tests" / "data" / "opensim_gait2354_subject01_walk1.trc"
SIZES_PX = (2, 3, 5, 10, 30)
PEAKS = {"dim": 120.0, "bright": 255.0}
THRESHOLDS = (40, 70, 100, 130, 170, 210, 235)
MIN_AREAS = (1, 2, 5, 15, 50)
MAX_AREA_FACTORS = (4.0, 12.0, 40.0)  # x the markers' typical area


@dataclass(frozen=True)
class Case:
    size_px: int
    brightness: str

    @property
    def name(self) -> str:
        return f"{self.size_px:>2} px {self.brightness}"


def render_case(case: Case, out: Path, frames: int, seed: int = 0) -> Path:
    """The walk through 4 cameras (640x480; 1280x960 for markers >= 10 px so that
    they stay apart) with markers ``case.size_px`` across (median), a reflection
    and 20 hot pixels per camera."""
    scene = TrajectoryScene.from_file(WALK)
    wide = case.size_px >= 10
    size = dict(width=1280, height=960, focal_px=1200.0) if wide else {}
    rig = SyntheticRig.around(scene, 4, seed=seed, **size)
    lo, hi = rig.disk_radius_range(scene, range(0, scene.n_frames or frames, 10))
    radius_mm = rig.marker_radius_mm or scene.marker_radius_mm
    # Disk radius px is proportional to the radius mm: scale to the wanted diameter.
    radius_mm *= (case.size_px / 2.0) / (0.5 * (lo + hi))
    rig = SyntheticRig.around(scene, 4, seed=seed, marker_radius_mm=radius_mm, **size)
    render_take(
        scene,
        rig,
        out,
        frames=frames,
        noise_sigma=2.0,
        seed=seed,
        reflections=1,
        hot_pixels=20,
        marker_peak=PEAKS[case.brightness],
        marker_radius_mm=radius_mm,
        overwrite=True,
    )
    return out


def process(take_dir: Path, params: dict, out: Path) -> AccuracyReport:
    return evaluate_take(take_dir, out, settings=PipelineSettings(detector_params=params)).report


def _better(a: AccuracyReport, b: AccuracyReport | None) -> bool:
    if b is None:
        return True
    if a.gross != b.gross:
        return a.gross < b.gross
    if abs(a.coverage - b.coverage) > 1e-9:
        return a.coverage > b.coverage
    return a.rms_mm < b.rms_mm


def run_case(case: Case, work: Path, frames: int, grid: bool = True) -> dict:
    take = render_case(case, work / "take", frames)
    out = work / "out.trc"
    auto = process(take, {}, out)
    area = np.pi * (case.size_px / 2.0) ** 2
    best, best_params = None, None
    if grid:
        for t, lo, k in itertools.product(THRESHOLDS, MIN_AREAS, MAX_AREA_FACTORS):
            hi = max(k * area, lo + 1.0)
            params = {"threshold": t, "min_area": float(lo), "max_area": float(hi)}
            report = process(take, params, out)
            if _better(report, best):
                best, best_params = report, params
    return {"case": case, "auto": auto, "best": best, "best_params": best_params}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", type=Path, help="keep the takes here")
    args = ap.parse_args(argv)
    sizes = (3, 10) if args.quick else SIZES_PX
    cases = [Case(s, b) for s in sizes for b in PEAKS]
    root = args.out or Path(tempfile.mkdtemp(prefix="bench_auto_"))
    print(f"walk, 4 cameras, {args.frames} frames, 1 reflection + 20 hot pixels per camera")
    print(
        f"{'case':<14} {'auto RMS':>9} {'auto cov':>9} {'best RMS':>9} {'best cov':>9} "
        f"{'RMS ratio':>9} {'cov diff':>9}  best settings"
    )
    start = time.perf_counter()
    for case in cases:
        r = run_case(case, root / case.name.replace(" ", ""), args.frames)
        a, b = r["auto"], r["best"]
        print(
            f"{case.name:<14} {a.rms_mm:>8.3f}m {100 * a.coverage:>8.2f}% "
            f"{b.rms_mm:>8.3f}m {100 * b.coverage:>8.2f}% {a.rms_mm / b.rms_mm:>9.2f} "
            f"{100 * (a.coverage - b.coverage):>+8.2f}%  {r['best_params']}",
            flush=True,
        )
    print(f"({time.perf_counter() - start:.0f} s)")
    if args.out is None:
        shutil.rmtree(root, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

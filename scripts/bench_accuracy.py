"""Accuracy over several captures and rigs: the capture stage's regression harness.

Run ``python scripts/bench_accuracy.py`` (``--quick`` for the walking takes only).
Renders real marker captures through synthetic rigs (640x480, f 600 px, k1 -0.1,
noise σ 2), processes each with the true calibration and the synth's frame-0
labels, and prints RMS / max error, marker-frames off by more than 30 mm
(swaps among them) and coverage against the ground truth. Captures: the OpenSim
walk (tests/data) through 2, 4 and 8 cameras; the two OpenSim running captures
through 4 and 6 cameras (from ../shared/data when present); the walk through a
wider rig framed for a wand volume (markers smaller in the images).

The capture stage is tuned on these: a change should not add a gross error to
any line (the target is 0 everywhere).

``--rigs``: instead, the first 100 frames of the walk through eight rigs nobody
tuned for (4 cameras, seeds 0-5; 8 cameras, seeds 0-1), labelled with the
synth's clicks at frame 0 and at frame 50 (tracked both ways, spec §3): 16 runs,
each line and the totals (gross marker-frames, mean coverage). Rigs differ in
where merged blobs and markers seen by two cameras only fall, which is what the
labelling rules get wrong; one rig's result moves a lot with a small change.

``--sweep``: the same over 35 more rigs and two more motions nobody tuned for
(70 runs, about 7 minutes): the walk through 4 cameras (seeds 6-21), 6 cameras
(0-4) and 8 cameras (2-5); the Hamner run through 4 cameras (0-3) and 8 (0);
the Rajagopal run through 4 cameras (0-3) and 6 (0). The runs need
../shared/data; without it, the walk's only.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

from openmocap_studio.cameras.rig import SyntheticRig
from openmocap_studio.cameras.scenes import TrajectoryScene, WandScene
from openmocap_studio.cameras.synth_take import render_take
from openmocap_studio.io.labels_file import read_labels
from openmocap_studio.model.labels import InitialLabels
from openmocap_studio.pipeline.evaluation import AccuracyReport, evaluate_take

ROOT = Path(__file__).resolve().parents[1]
WALK = ROOT / "tests" / "data" / "opensim_gait2354_subject01_walk1.trc"
SHARED = ROOT.parent / "shared" / "data" / "trajectories"
HEADER = f"{'RMS mm':>7} {'max mm':>7} {'>30mm':>6} {'swaps':>6} {'coverage':>9}"
RUNS = ("opensim_rajagopal_motion_capture_run.trc", "opensim_hamner_subject02_running.trc")


def cases(quick: bool) -> list[tuple[str, Path, int, int, bool]]:
    """(label, trajectory, cameras, seed, wand-volume rig)."""
    out = [(f"walk, {n} cameras", WALK, n, 0, False) for n in (2, 4, 8)]
    if quick:
        return out
    for name in RUNS:
        if (SHARED / name).is_file():
            out += [
                (f"{name.split('_')[1]} run, {n} cameras", SHARED / name, n, 3, False)
                for n in (4, 6)
            ]
    out.append(("walk, 4 cameras, wand-volume rig", WALK, 4, 0, True))
    return out


def run_case(tmp: Path, trajectory: Path, n_cameras: int, seed: int, wide: bool):
    scene = TrajectoryScene.from_file(trajectory)
    if wide:
        wand = WandScene()
        lo = np.minimum(scene.bounds()[0], wand.bounds()[0])
        hi = np.maximum(scene.bounds()[1], wand.bounds()[1])
        rig = SyntheticRig.around(
            np.stack([lo, hi]), n_cameras, seed=seed, marker_radius_mm=wand.marker_radius_mm
        )
    else:
        rig = SyntheticRig.around(scene, n_cameras, seed=seed)
    take_dir = render_take(scene, rig, tmp / "take", noise_sigma=2.0, seed=seed).take_dir
    return process_and_compare(take_dir, read_labels(take_dir / "labels.json"), tmp / "out.trc")


def process_and_compare(
    take_dir: Path, labels: InitialLabels, out: Path
) -> tuple[AccuracyReport, float]:
    """Run ``process`` on the rendered take in ``take_dir`` with ``labels``, the
    TRC to ``out``: its accuracy against the take's ground truth, and the seconds
    the processing took."""
    result = evaluate_take(take_dir, out, labels)
    return result.report, result.seconds


def rig_cases() -> list[tuple[int, int, int]]:
    """(cameras, rig seed, labels' frame) of ``--rigs``."""
    rigs = [(4, seed) for seed in range(6)] + [(8, seed) for seed in range(2)]
    return [(n, seed, frame) for n, seed in rigs for frame in (0, 50)]


def sweep_cases() -> list[tuple[str, Path, int, int, int]]:
    """(motion, trajectory, cameras, rig seed, labels' frame) of ``--sweep``."""
    rigs = [("walk", WALK, 4, seed) for seed in range(6, 22)]
    rigs += [("walk", WALK, 6, seed) for seed in range(5)]
    rigs += [("walk", WALK, 8, seed) for seed in range(2, 6)]
    hamner, rajagopal = (SHARED / name for name in reversed(RUNS))
    if hamner.is_file():
        rigs += [("Hamner", hamner, 4, seed) for seed in range(4)] + [("Hamner", hamner, 8, 0)]
    if rajagopal.is_file():
        rigs += [("Rajagopal", rajagopal, 4, seed) for seed in range(4)]
        rigs += [("Rajagopal", rajagopal, 6, 0)]
    return [(*rig, frame) for rig in rigs for frame in (0, 50)]


def run_rigs(sweep: bool = False) -> int:
    from openmocap_studio.cameras.synth_take import initial_labels

    if sweep:
        cases = sweep_cases()
    else:
        cases = [("walk", WALK, n, seed, frame) for n, seed, frame in rig_cases()]
    print(f"{'100 frames':<40} {HEADER}")
    gross, coverage = 0, []
    scenes: dict[Path, TrajectoryScene] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for motion, trajectory, n, seed, frame in cases:
            scene = scenes.setdefault(trajectory, TrajectoryScene.from_file(trajectory))
            rig = SyntheticRig.around(scene, n, seed=seed)
            take_dir = Path(tmp) / f"{motion}c{n}s{seed}"
            if not (take_dir / "take.json").is_file():
                render_take(scene, rig, take_dir, frames=100, noise_sigma=2.0, seed=0)
            cams = rig.cameras(scene, noise_sigma=2.0, seed=0, loop=False)
            labels = initial_labels(cams, frame)
            report, _ = process_and_compare(take_dir, labels, Path(tmp) / "out.trc")
            gross += report.gross
            coverage.append(report.coverage)
            label = f"{n} cameras, rig seed {seed}, labels at frame {frame}"
            if sweep:
                label = f"{motion}, {label}"
            print(
                f"{label:<40} {report.rms_mm:>7.3f} {report.max_mm:>7.1f} {report.gross:>6d} "
                f"{report.swapped:>6d} {100 * report.coverage:>8.2f}%",
                flush=True,
            )
    print(
        f"{len(coverage)} runs: {gross} marker-frames off by > 30 mm in all, "
        f"mean coverage {100 * np.mean(coverage):.2f} %"
    )
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="the walking takes only")
    parser.add_argument(
        "--rigs", action="store_true", help="the walk through eight rigs, labels at frames 0 and 50"
    )
    parser.add_argument(
        "--sweep", action="store_true", help="70 runs: 35 more rigs, the walk and two runs"
    )
    args = parser.parse_args()
    if args.rigs or args.sweep:
        return run_rigs(sweep=args.sweep)
    print(f"{'capture':<40} {HEADER}")
    worst = 0
    for label, trajectory, n, seed, wide in cases(args.quick):
        with tempfile.TemporaryDirectory() as tmp:
            report, _ = run_case(Path(tmp), trajectory, n, seed, wide)
        worst = max(worst, report.gross)
        print(
            f"{label:<40} {report.rms_mm:>7.3f} {report.max_mm:>7.1f} {report.gross:>6d} "
            f"{report.swapped:>6d} {100 * report.coverage:>8.2f}%",
            flush=True,
        )
    print(f"most marker-frames off by > 30 mm in one capture: {worst}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

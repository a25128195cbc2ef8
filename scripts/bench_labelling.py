"""Labelling with no clicks, measured (issue 11's must-show numbers).

Real marker trajectories (the OpenSim walks and runs, the C3D test files) are
seen through synthetic rigs of 4 and 8 cameras, and every placed marker is
scored against its truth:

1. a marker set learned from the first half labels the second half, no clicks;
2. clicks at frame 0 plus that marker set, with stalls of 5, 20 and 50 frames in
   every camera and 2 % random single-camera drops (and the same with clicks
   only: the labeller learns from them);
3. markers vanishing and returning (clusters, as in a countermovement jump);
4. rigid bodies flying and turning fast, found with no clicks;
5. (``--render``) rendered images through the real detector: ``process`` with
   labels at the middle frame, and with the marker set and no labels.

Cases 1-4 see the markers through a perfect detector (pois_from_truth: the true
projections plus 0.15 px noise, blob areas by depth); case 5 renders PNG frames.

    python scripts/bench_labelling.py [--quick] [--render]
"""

from __future__ import annotations

import argparse
import os
import tempfile
from pathlib import Path

import numpy as np

from openmocap_studio.cameras.rig import SyntheticRig
from openmocap_studio.cameras.scenes import TrajectoryScene
from openmocap_studio.model.trajectory import MarkerTrajectories
from openmocap_studio.pipeline.labelling.learn import learn_marker_set
from openmocap_studio.pipeline.labelling.trial import run_rigid_body_trial, run_trial

HERE = Path(__file__).resolve().parent
SHARED = HERE.parent.parent / "shared" / "data" / "trajectories"
LOCAL = HERE.parent / "tests" / "data"


def trajectory_files(quick: bool) -> list[Path]:
    names = ["opensim_gait2354_subject01_walk1.trc"]
    if not quick:
        names += [
            "opensim_hamner_subject02_running.trc",
            "opensim_rajagopal_motion_capture_run.trc",
            "ezc3dtest_Qualisys.c3d",
            "ezc3dtest_Vicon.c3d",
        ]
    out = []
    for name in names:
        for folder in (SHARED, LOCAL):
            if (folder / name).is_file():
                out.append(folder / name)
                break
        else:
            print(f"  (skipped {name}: not in {SHARED} or {LOCAL})")
    return out


def load(path: Path, max_frames: int) -> tuple[TrajectoryScene, MarkerTrajectories]:
    scene = TrajectoryScene.from_file(path)
    truth = scene.trajectories()
    if truth.n_frames > max_frames:
        truth = MarkerTrajectories(
            truth.names, truth.xyz[:max_frames], truth.rate_hz, truth.units, truth.first_frame
        )
    return scene, truth


def halves(truth: MarkerTrajectories) -> tuple[MarkerTrajectories, range]:
    half = truth.n_frames // 2
    first = MarkerTrajectories(truth.names, truth.xyz[:half], truth.rate_hz, truth.units)
    return first, range(half, truth.n_frames)


def line(label: str, trial, extra: str = "") -> None:
    print(
        f"  {label:<44} RMS {trial.rms_mm():6.3f} mm  gross {trial.gross():4d}  "
        f"coverage {100 * trial.coverage():6.2f} %  labeller median "
        f"{trial.labeller_median_us():6.0f} µs {extra}"
    )


def learned_cases(files: list[Path], cameras: list[int], max_frames: int) -> None:
    print("\n1. Marker set learned from the first half labels the second half, no clicks")
    print("   (targets: RMS <= 1 mm, 0 marker-frames > 30 mm, coverage >= 98 %)")
    for path in files:
        scene, truth = load(path, max_frames)
        learned = learn_marker_set(halves(truth)[0])
        for n in cameras:
            cal = SyntheticRig.around(scene, n, seed=1).calibration
            trial = run_trial(truth, cal, halves(truth)[1], marker_set=learned)
            first = trial.frames_to_label(0.95)
            line(
                f"{path.stem[:30]} {truth.n_markers}m {n}c",
                trial,
                f" 95 % labelled after {first} frame sets",
            )


def stall_cases(files: list[Path], max_frames: int) -> None:
    print("\n2. Stalls in every camera (+ 2 % single-camera drops), clicks at frame 0")
    print("   (targets: 0 gross outside the stall, every marker back within 5 frames)")
    for path in files[:2]:
        scene, truth = load(path, max_frames)
        learned = learn_marker_set(halves(truth)[0])
        cal = SyntheticRig.around(scene, 4, seed=1).calibration
        at = truth.n_frames // 2
        for stall in (5, 20, 50):
            for with_set in (True, False):
                trial = run_trial(
                    truth,
                    cal,
                    range(truth.n_frames),
                    marker_set=learned if with_set else None,
                    clicks_at=0,
                    stall=range(at, at + stall),
                    drop=0.02,
                )
                back = slice(at + stall + 5, None)
                who = "marker set" if with_set else "clicks only"
                line(
                    f"{path.stem[:24]} stall {stall:2d} {who}",
                    trial,
                    f" coverage from 5 frames after: {100 * trial.coverage(back):.2f} %",
                )


def vanishing_cases(files: list[Path], max_frames: int, seed: int = 7) -> None:
    print("\n3. Markers vanishing and returning (each hidden 5-40 frames, ~10 % of the time)")
    print("   (targets: coverage >= 97 %, 0 gross)")
    rng = np.random.default_rng(seed)
    for path in files[:3]:
        scene, truth = load(path, max_frames)
        learned = learn_marker_set(halves(truth)[0])
        xyz = truth.xyz.copy()
        f, m = xyz.shape[:2]
        hidden = 0
        while hidden < 0.1 * f * m:
            k, start, length = rng.integers(m), rng.integers(f), rng.integers(5, 41)
            xyz[start : start + length, k] = np.nan
            hidden += length
        gappy = MarkerTrajectories(truth.names, xyz, truth.rate_hz, truth.units)
        cal = SyntheticRig.around(scene, 4, seed=1).calibration
        trial = run_trial(gappy, cal, halves(truth)[1], marker_set=learned)
        line(f"{path.stem[:30]} 4c, gaps", trial)


def rigid_body_cases() -> None:
    print("\n4. Rigid bodies flying and turning fast (~1.5 m/s, ~360 °/s), no clicks, 4 cameras")
    print("   (targets: found >= 99 %, position RMS <= 1 mm, rotation RMS <= 0.5°)")
    for n in (2, 3, 5):
        print(f"  {n} bodies: {run_rigid_body_trial(n, frames=300).summary()}")


def rendered_cases(files: list[Path], max_frames: int) -> None:
    """Real images through the real detector, via ``process``."""
    from openmocap_studio.cameras.synth_take import initial_labels, render_take
    from openmocap_studio.io.labels_file import write_labels
    from openmocap_studio.io.markerset_file import write_marker_set
    from openmocap_studio.pipeline.evaluation import evaluate_take

    print("\n5. Rendered images through the real detector (process)")
    print("   (targets: labels at the middle frame: coverage >= 99 %, 0 gross)")
    for path in files[:1]:
        scene, truth = load(path, max_frames)
        rig = SyntheticRig.around(scene, 4, seed=1)
        with tempfile.TemporaryDirectory() as tmp:
            take_dir = Path(tmp) / "take"
            frames = min(truth.n_frames, max_frames)
            render_take(scene, rig, take_dir, frames=frames)
            mid = frames // 2
            labels = initial_labels(rig.cameras(scene, loop=False), mid)
            write_labels(labels, take_dir / "labels_mid.json")
            learned = learn_marker_set(halves(truth)[0])
            write_marker_set(learned, take_dir / "markerset.json")
            for label, lab, ms in (
                ("labels at the middle frame", labels, None),
                ("marker set, no labels", None, learned),
                ("labels at the middle + marker set", labels, learned),
            ):
                result = evaluate_take(take_dir, Path(tmp) / "out.trc", lab, marker_set=ms)
                print(
                    f"  {path.stem[:24]} {label:<34} {result.report.summary()} "
                    f"({result.seconds:.1f} s)"
                )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="one take, 4 cameras")
    parser.add_argument("--render", action="store_true", help="also case 5 (rendered images)")
    parser.add_argument("--max-frames", type=int, default=600)
    args = parser.parse_args()
    load_avg = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    print(f"bench_labelling: {os.cpu_count()} cores, load average {load_avg}")
    files = trajectory_files(args.quick)
    cameras = [4] if args.quick else [4, 8]
    learned_cases(files, cameras, args.max_frames)
    stall_cases(files, args.max_frames)
    vanishing_cases(files, args.max_frames)
    rigid_body_cases()
    if args.render:
        rendered_cases(files, min(args.max_frames, 300))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Benchmark: wand calibration of 4 cameras x 3000 wand frames (target ≤ 60 s),
and the issue's end-to-end check on rendered images.

Default: times the calibration from wand observations (projected points with σ
px noise on a 4-camera SyntheticRig, focal 600 px, k1 -0.1) and, with
``--take``, the detection of a rendered take as well.

``--walk``: for 4 and 8 cameras, renders (noise σ 2 grey levels) a wand take, an
L-frame take and the walking take (tests/data gait TRC) through one rig framed
around all their volumes, calibrates from the first two (wand + floor), then
reconstructs the walk with that calibration and with the true one, and prints
camera centre / focal errors, wand length std, reprojection RMS and the walk's
RMS against the ground truth (the scenario of
tests/pipeline/calibration/test_calibration_end_to_end.py).

    python scripts/bench_calibration.py [--cameras 4] [--frames 3000] [--sigma 0.1] [--take]
    python scripts/bench_calibration.py --walk [--wand-frames 600]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from openmocap_studio.cameras.rig import SyntheticRig
from openmocap_studio.cameras.scenes import WandScene
from openmocap_studio.pipeline.calibration import CALIBRATORS
from openmocap_studio.pipeline.calibration.wand import WandSamples

SPACING = np.array([0.0, 150.0, 500.0])


def observations(rig: SyntheticRig, scene: WandScene, frames: int, sigma: float) -> np.ndarray:
    rng = np.random.default_rng(0)
    markers = np.stack([scene.positions(i) for i in range(frames)])  # (F, K, 3) mm
    out = np.full((len(rig), frames, len(SPACING), 2), np.nan)
    for c, cam in enumerate(rig.models):
        px = cam.project(markers.reshape(-1, 3)).reshape(frames, len(SPACING), 2)
        ok = np.all(cam.in_image(px.reshape(-1, 2), 8.0).reshape(frames, -1), axis=1)
        out[c, ok] = px[ok] + rng.normal(0.0, sigma, (int(ok.sum()), len(SPACING), 2))
    return out


def _end_to_end_module():
    """The scenario shared with the end-to-end test (one definition of it)."""
    import importlib.util

    path = (
        Path(__file__).resolve().parents[1]
        / "tests"
        / "pipeline"
        / "calibration"
        / "test_calibration_end_to_end.py"
    )
    spec = importlib.util.spec_from_file_location("calibration_end_to_end", path)
    module = importlib.util.module_from_spec(spec)  # type: ignore[arg-type]
    spec.loader.exec_module(module)  # type: ignore[union-attr]
    return module


def walk(wand_frames: int) -> None:
    e2e = _end_to_end_module()
    for n in (4, 8):
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            rig, done, accuracy, walk_take = e2e.calibrate_and_walk(Path(tmp), n, wand_frames)
            elapsed = time.perf_counter() - t0
            reference = e2e.reconstruct(walk_take, rig.calibration, Path(tmp) / "truth.trc")
        q = done.result.quality
        centre = [
            float(np.linalg.norm(e.center - t.center))
            for e, t in zip(done.calibration.cameras, rig.models, strict=True)
        ]
        focal = [
            100 * abs(e.K[0, 0] / t.K[0, 0] - 1)
            for e, t in zip(done.calibration.cameras, rig.models, strict=True)
        ]
        print(
            f"== {n} cameras, {wand_frames} wand frames (render + detect + calibrate + walk "
            f"{elapsed:.1f} s)"
        )
        print(f"  camera centres after the floor: max {max(centre):.2f} mm (limit 5)")
        print(f"  focal: max {max(focal):.3f} % (limit 0.5)")
        print(
            f"  wand length error: mean {q.wand_length_error_mean_mm:+.3f} mm, "
            f"std {q.wand_length_error_std_mm:.3f} mm (limit 0.5)"
        )
        print(
            f"  reprojection RMS: {q.rms_px:.3f} px (limit 0.3); coverage "
            + ", ".join(f"{100 * c.coverage:.0f} %" for c in q.cameras)
        )
        print(f"  L-frame misfit: {done.lframe_misfit_mm:.3f} mm")
        print(f"  walk, wand calibration: {accuracy.summary()}")
        print(f"  walk, true calibration: {reference.summary()}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cameras", type=int, default=4)
    ap.add_argument("--frames", type=int, default=3000)
    ap.add_argument("--sigma", type=float, default=0.1, help="px noise on projected points")
    ap.add_argument("--take", action="store_true", help="render a take and detect it too")
    ap.add_argument("--walk", action="store_true", help="end to end: calibrate, then the walk")
    ap.add_argument("--wand-frames", type=int, default=600, help="wand frames for --walk")
    args = ap.parse_args()
    if args.walk:
        walk(args.wand_frames)
        return
    scene = WandScene(seed=1)
    rig = SyntheticRig.around(scene, args.cameras)
    if args.take:
        from openmocap_studio.cameras.synth_take import render_take
        from openmocap_studio.io.take import read_frame, read_take
        from openmocap_studio.pipeline.calibration.wand_detection import collect_wand_points
        from openmocap_studio.pipeline.detection import threshold_cc  # noqa: F401
        from openmocap_studio.pipeline.detection.base import DETECTORS

        with tempfile.TemporaryDirectory() as tmp:
            render_take(scene, rig, Path(tmp) / "wand", frames=args.frames)
            take = read_take(Path(tmp) / "wand")
            t0 = time.perf_counter()
            pois = []
            for cam in take.cameras:
                det = DETECTORS.create("threshold-cc")
                pois.append(
                    [det.detect(read_frame(take, cam.id, i)).xy for i in range(take.frame_count)]
                )
            pts = collect_wand_points(pois, SPACING)
            dt = time.perf_counter() - t0
            print(f"detection: {dt:.1f} s for {args.cameras} x {args.frames} frames")
    else:
        pts = observations(rig, scene, args.frames, args.sigma)
    samples = WandSamples(
        pts, [m.id for m in rig.models], [(m.width, m.height) for m in rig.models], SPACING
    )
    t0 = time.perf_counter()
    result = CALIBRATORS.create("wand").calibrate(samples)
    elapsed = time.perf_counter() - t0
    print(f"calibration: {elapsed:.1f} s for {args.cameras} cameras x {args.frames} wand frames")
    print(result.quality.summary())
    ref = rig.models[0]
    for est, true in zip(result.calibration.cameras, rig.models, strict=True):
        # compare in camera 0's frame (no floor here)
        centre_true = ref.R @ true.center + ref.t
        print(
            f"  {est.id}: centre error {np.linalg.norm(est.center - centre_true):.2f} mm, "
            f"focal error {100 * (est.K[0, 0] / true.K[0, 0] - 1):+.3f} %"
        )


if __name__ == "__main__":
    main()

"""Pipeline benchmark: detection speed, whole-pipeline frame sets/s, and label swaps.

Run ``python scripts/bench_pipeline.py`` (``--quick`` for a short run). Prints, in
one run on this machine:

1. POI detection µs per 640x480 frame (20 markers): ours, the plain OpenCV way
   (threshold + findContours + moments) and a plain read of the frame (the floor),
   with ratios (from scripts/bench_detection.py);
2. whole-pipeline frame sets/s (detect → track → reconstruct, frames already in
   memory) for 2, 4 and 8 cameras on the walking capture, with PNG decoding of a
   frame reported apart;
3. accuracy and label swaps on the 4-camera walking take: ours against a plain
   per-camera nearest-neighbour pipeline (the original OpenMoCap's greedy loop, all
   cameras triangulated with no outlier rejection, no 3D feedback).

Targets (issue 2): detection ≤ 3x the floor; ≥ 500 frame sets/s for 4 cameras.
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import tempfile
import time
from collections.abc import Mapping
from pathlib import Path

import cv2
import numpy as np

from openmocap_studio.cameras.rig import SyntheticRig
from openmocap_studio.cameras.scenes import TrajectoryScene
from openmocap_studio.cameras.synth_take import render_take
from openmocap_studio.io.calibration_file import read_calibration
from openmocap_studio.io.labels_file import read_labels
from openmocap_studio.io.take import read_frame, read_take
from openmocap_studio.io.trc import TrcWriter, read_trc
from openmocap_studio.model.pois import POIs
from openmocap_studio.model.tracked import TrackedPoints
from openmocap_studio.pipeline.evaluation import compare
from openmocap_studio.pipeline.runner import MocapPipeline, PipelineSettings, run_take
from openmocap_studio.pipeline.tracking import TRACKERS, AbstractTracker

HERE = Path(__file__).resolve().parent
WALK = HERE.parent / "tests" / "data" / "opensim_gait2354_subject01_walk1.trc"


def _load_detection_bench():
    spec = importlib.util.spec_from_file_location("bench_detection", HERE / "bench_detection.py")
    module = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    spec.loader.exec_module(module)
    return module


@TRACKERS.register("nearest-baseline")
class NearestNeighbourTracker(AbstractTracker):
    """The baseline: the original OpenMoCap's tracker. Each label in turn takes the
    POI nearest its alpha-beta prediction within 5 % of the image diagonal — greedy,
    so one POI can feed two labels — and ignores 3D hints and corrections."""

    def __init__(self, params: object = None) -> None:
        super().__init__(params)
        self._pos: dict[str, np.ndarray] = {}
        self._vel: dict[str, np.ndarray] = {}
        self._last = POIs()
        self._tracked = TrackedPoints()

    def update(self, pois: POIs, hints: Mapping[str, tuple[float, float]] | None = None):
        radius = 0.05 * float(np.hypot(self.width, self.height))
        names, xy, index = [], [], []
        for name in list(self._pos):
            predicted = self._pos[name] + self._vel[name]
            j, d = pois.nearest(*predicted)
            if j >= 0 and d <= radius:
                residual = pois.xy[j] - predicted
                self._pos[name] = predicted + 1.0 * residual
                self._vel[name] = self._vel[name] + 0.8 * residual
            else:
                self._pos[name] = predicted
                j = -1
            names.append(name)
            xy.append(self._pos[name])
            index.append(j)
        self._last = pois
        # poi_index may repeat here: that is the original's flaw this baseline shows.
        self._tracked = TrackedPoints(names, np.reshape(xy, (-1, 2)), index, pois)
        return self._tracked

    def current(self) -> TrackedPoints:
        names = list(self._pos)
        xy = np.reshape([self._pos[n] for n in names], (-1, 2))
        index = [self._last.nearest(*p)[0] for p in xy]
        return TrackedPoints(names, xy, index, self._last)

    def set_label(self, name: str, x: float, y: float) -> bool:
        j, d = self._last.nearest(x, y)
        if j < 0 or d > 10.0:
            return False
        self._pos[name] = self._last.xy[j].copy()
        self._vel[name] = np.zeros(2)
        return True

    def correct(self, name: str, x: float, y: float) -> None:
        """The baseline has no 3D feedback."""

    def remove_label(self, name: str) -> None:
        self._pos.pop(name, None)
        self._vel.pop(name, None)

    def clear_labels(self) -> None:
        self._pos, self._vel = {}, {}

    @property
    def labels(self) -> list[str]:
        return list(self._pos)


BASELINE = PipelineSettings(
    tracker="nearest-baseline",
    reconstructor_params={"tolerance_px": 1e9},  # every camera, no outlier rejection
    feedback=False,
)


def render(out: Path, n_cameras: int) -> Path:
    scene = TrajectoryScene.from_file(WALK)
    rig = SyntheticRig.around(scene, n_cameras, seed=0)
    return render_take(scene, rig, out / f"walk{n_cameras}", noise_sigma=2.0).take_dir


def frame_sets_per_s(take_dir: Path, repeats: int) -> tuple[float, float]:
    """Frame sets/s of detect + track + reconstruct over the take's frames held in
    memory, and the µs to decode one PNG frame (reported apart)."""
    take = read_take(take_dir)
    cal = read_calibration(take_dir / "calibration.json")
    labels = read_labels(take_dir / "labels.json")
    t0 = time.perf_counter()
    frames = [{c: read_frame(take, c, i) for c in take.ids} for i in range(take.frame_count)]
    decode_us = 1e6 * (time.perf_counter() - t0) / (take.frame_count * len(take.ids))
    best = 0.0
    for _ in range(repeats):
        pipeline = MocapPipeline(cal, labels.names)
        pipeline.schedule_labels(labels)
        t0 = time.perf_counter()
        for i, images in enumerate(frames):
            pipeline.process(images, i, i / take.fps)
        best = max(best, len(frames) / (time.perf_counter() - t0))
    return best, decode_us


def accuracy(take_dir: Path, settings: PipelineSettings | None, out: Path):
    take = read_take(take_dir)
    cal = read_calibration(take_dir / "calibration.json")
    labels = read_labels(take_dir / "labels.json")
    writer = TrcWriter()
    writer.open(out, labels.names, take.fps, cal.units)
    try:
        run_take(take, cal, labels, [writer], settings)
    finally:
        writer.close()
    return compare(read_trc(out), read_trc(take_dir / "ground_truth.trc"), cal)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats")
    args = parser.parse_args()
    cv2.setNumThreads(1)
    detection = _load_detection_bench()
    print(detection.format_table(detection.bench_detection(100 if args.quick else 300)))
    print()
    with tempfile.TemporaryDirectory() as tmp:
        tmp_path = Path(tmp)
        takes = {n: render(tmp_path, n) for n in (2, 4, 8)}
        print("Whole pipeline (detect + track + reconstruct, one thread, frames in memory)")
        print(f"{'cameras':>7} {'frame sets/s':>13} {'PNG decode µs/frame':>20}")
        for n, take_dir in takes.items():
            rate, decode = frame_sets_per_s(take_dir, 1 if args.quick else 3)
            print(f"{n:>7} {rate:>13.0f} {decode:>20.0f}")
        print()
        print("Walking capture (41 markers, 151 frames, 640x480, noise σ 2), true calibration")
        for n, take_dir in takes.items():
            ours = accuracy(take_dir, None, tmp_path / f"ours{n}.trc")
            base = accuracy(take_dir, BASELINE, tmp_path / f"base{n}.trc")
            print(f"  {n} cameras, ours:     {ours.summary()}")
            print(f"  {n} cameras, baseline: {base.summary()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

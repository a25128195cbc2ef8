"""POI detection speed: µs per 640x480 frame with 20 markers, single-threaded.

Run ``python scripts/bench_detection.py``; ``bench_detection()`` returns the numbers
so that other scripts (bench_pipeline.py) can print them too.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import cv2
import numpy as np

from openmocap_studio.cameras.synthetic import render_markers
from openmocap_studio.pipeline.detection.threshold_cc import (
    ThresholdCCDetector,
    numba_available,
    warm_up,
)

WIDTH, HEIGHT, MARKERS, THRESHOLD = 640, 480, 20, 230


def _frame(seed: int = 0) -> np.ndarray:
    """A 640x480 frame with 20 markers (radius 1.5–6 px, noise σ 3, background 12)."""
    rng = np.random.default_rng(seed)
    cols, rows = 5, 4
    gx, gy = np.meshgrid(np.arange(cols), np.arange(rows))
    xy = np.column_stack(
        [(gx.ravel() + 0.5) * WIDTH / cols, (gy.ravel() + 0.5) * HEIGHT / rows]
    ) + rng.uniform(-30, 30, (MARKERS, 2))
    radii = rng.uniform(1.5, 6.0, MARKERS)
    return render_markers(xy, radii, WIDTH, HEIGHT, noise_sigma=3, background=12, rng=rng)


def _best_us(fn: Callable[[], object], repeats: int, rounds: int = 5) -> float:
    """Best of ``rounds`` means over ``repeats`` calls, µs (the machine is shared)."""
    fn()
    best = float("inf")
    for _ in range(rounds):
        t0 = time.perf_counter()
        for _ in range(repeats):
            fn()
        best = min(best, (time.perf_counter() - t0) / repeats * 1e6)
    return best


def _contours_moments(image: np.ndarray) -> int:
    """The plain OpenCV way: threshold, findContours, one moments call per contour."""
    _, binary = cv2.threshold(image, THRESHOLD - 1, 255, cv2.THRESH_BINARY)
    contours, _ = cv2.findContours(binary, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    n = 0
    for c in contours:
        m = cv2.moments(c)
        if m["m00"] > 0:
            n += 1
    return n


def _cc_stats(image: np.ndarray, algorithm: int | None) -> int:
    _, binary = cv2.threshold(image, THRESHOLD - 1, 1, cv2.THRESH_BINARY)
    if algorithm is None:
        n = cv2.connectedComponentsWithStats(binary, connectivity=8)[0]
    else:
        n = cv2.connectedComponentsWithStatsWithAlgorithm(binary, 8, cv2.CV_32S, algorithm)[0]
    return n - 1


def bench_detection(repeats: int = 300) -> dict[str, float | int | str]:
    """µs per frame of each way to find the markers, and the ratios.

    Keys: ``floor_max_us`` (``image.max()``, one read of the frame),
    ``floor_minmaxloc_us``, ``ours_numba_us`` (absent without numba),
    ``ours_opencv_us``, ``cv_contours_moments_us`` (the plain OpenCV baseline),
    ``cv_cc_stats_us``, ``cv_cc_stats_bbdt_us``, ``<name>_vs_floor`` and
    ``<name>_vs_baseline`` ratios, ``markers_found``, ``threads`` (1).
    """
    previous_threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        warm_up()
        image = _frame()
        px = {"area_unit": "px", "min_area": 1.0, "max_area": 5000.0}
        opencv_det = ThresholdCCDetector(backend="opencv", **px)
        out: dict[str, float | int | str] = {"threads": cv2.getNumThreads()}
        out["markers_found"] = len(opencv_det.detect(image))
        out["floor_max_us"] = _best_us(image.max, repeats)
        out["floor_minmaxloc_us"] = _best_us(lambda: cv2.minMaxLoc(image), repeats)
        if numba_available():
            numba_det = ThresholdCCDetector(backend="numba", **px)
            out["ours_numba_us"] = _best_us(lambda: numba_det.detect(image), repeats)
        out["ours_opencv_us"] = _best_us(lambda: opencv_det.detect(image), max(repeats // 10, 5))
        out["cv_contours_moments_us"] = _best_us(lambda: _contours_moments(image), repeats)
        out["cv_cc_stats_us"] = _best_us(lambda: _cc_stats(image, None), repeats)
        out["cv_cc_stats_bbdt_us"] = _best_us(lambda: _cc_stats(image, cv2.CCL_BBDT), repeats)
        floor = float(out["floor_max_us"])
        baseline = float(out["cv_contours_moments_us"])
        for key in [k for k in out if k.endswith("_us")]:
            name = key[:-3]
            out[f"{name}_vs_floor"] = float(out[key]) / floor
            out[f"{name}_vs_baseline"] = float(out[key]) / baseline
        return out
    finally:
        cv2.setNumThreads(previous_threads)


def format_table(result: dict[str, float | int | str]) -> str:
    """The numbers of :func:`bench_detection` as a text table."""
    labels = {
        "floor_max_us": "floor: image.max() (one read of the frame)",
        "floor_minmaxloc_us": "floor: cv2.minMaxLoc",
        "ours_numba_us": "ours, numba backend",
        "ours_opencv_us": "ours, opencv backend",
        "cv_contours_moments_us": "OpenCV threshold+findContours+moments (baseline)",
        "cv_cc_stats_us": "OpenCV threshold+connectedComponentsWithStats",
        "cv_cc_stats_bbdt_us": "OpenCV threshold+connectedComponentsWithStats BBDT",
    }
    lines = [
        f"POI detection, {WIDTH}x{HEIGHT}, {MARKERS} markers, "
        f"cv2 threads = {result['threads']}, ours found {result['markers_found']}",
        f"{'method':<52} {'µs/frame':>9} {'× floor':>8} {'× baseline':>10}",
    ]
    for key, label in labels.items():
        if key in result:
            name = key[:-3]
            lines.append(
                f"{label:<52} {float(result[key]):>9.1f} "
                f"{float(result[name + '_vs_floor']):>8.2f} "
                f"{float(result[name + '_vs_baseline']):>10.2f}"
            )
    return "\n".join(lines)


if __name__ == "__main__":
    print(format_table(bench_detection()))

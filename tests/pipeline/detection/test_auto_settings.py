"""Automatic detector settings: markers 2-40 px across, dim and saturated, with a lamp
reflection and hot pixels, found exactly with no options; the real OpenMoCap frames."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from openmocap_studio.cameras.synthetic import render_markers, render_static_artifacts
from openmocap_studio.pipeline.detection.auto_settings import (
    AutoTuner,
    choose,
    measure,
    sample_indices,
)
from openmocap_studio.pipeline.detection.threshold_cc import ThresholdCCDetector

DATA = Path(__file__).resolve().parents[2] / "data"
W, H = 640, 480


def frames(
    diameter_px: float,
    peak: float,
    *,
    n_frames: int = 8,
    markers: int = 12,
    reflections: int = 1,
    hot_pixels: int = 30,
    seed: int = 0,
) -> tuple[list[np.ndarray], list[np.ndarray], np.ndarray]:
    """``n_frames`` images of ``markers`` moving disks (diameter px, core grey level
    ``peak``) on a noisy background (12 ± 2) with static artefacts; and per frame
    the ``(markers, 2)`` true centres px; the artefacts' image."""
    rng = np.random.default_rng(seed)
    static = render_static_artifacts(W, H, reflections=reflections, hot_pixels=hot_pixels, rng=rng)
    margin = diameter_px + 8
    # Markers on a jittered grid, far enough apart that none touches another.
    cols = 4
    rows = -(-markers // cols)
    gx = np.linspace(margin + 20, W - margin - 20, cols)
    gy = np.linspace(margin + 20, H - margin - 20, rows)
    grid = np.array([(x, y) for y in gy for x in gx])[:markers]
    start = grid + rng.uniform(-8.0, 8.0, grid.shape)
    velocity = rng.uniform(-2.0, 2.0, (markers, 2))
    images, truths = [], []
    for i in range(n_frames):
        xy = start + i * velocity
        image = render_markers(
            xy, np.full(markers, diameter_px / 2.0), W, H, noise_sigma=2.0, rng=rng, peak=peak
        )
        np.maximum(image, static, out=image)
        images.append(image)
        truths.append(xy)
    return images, truths, static


def clear_of(xy: np.ndarray, static: np.ndarray, reach: float) -> np.ndarray:
    """``(N,)`` bool: the marker is at least ``reach`` px from every artefact pixel."""
    dist = cv2.distanceTransform((static == 0).astype(np.uint8), cv2.DIST_L2, 5)
    ix = np.clip(np.round(xy).astype(int), 0, [W - 1, H - 1])
    return dist[ix[:, 1], ix[:, 0]] > reach


@pytest.mark.parametrize("peak", [120.0, 255.0], ids=["dim", "saturated"])
@pytest.mark.parametrize("diameter", [2.0, 3.0, 5.0, 10.0, 30.0])
def test_markers_of_every_size_found_exactly_with_no_options(diameter: float, peak: float) -> None:
    images, truths, static = frames(diameter, peak, markers=8 if diameter > 20 else 12)
    det = ThresholdCCDetector()
    choice = det.tune(images)
    assert choice is not None and choice.marker_peak is not None
    for image, xy in zip(images, truths, strict=True):
        pois = det.detect(image)
        ok = clear_of(xy, static, diameter / 2 + 3)
        # Every marker clear of the artefacts found, within 0.1 px of its centre ...
        d = np.linalg.norm(pois.xy[None, :, :] - xy[ok, None, :], axis=2)
        # (2-3 px dim markers: a few noisy pixels; 0.25 px.)
        tolerance = 0.25 if diameter <= 3 and peak < 255 else 0.1
        assert np.all(d.min(axis=1) < tolerance), (diameter, peak, choice.summary(), d)
        # ... and nothing else: no hot pixel, no lamp (a marker touching the lamp may
        # be lost in it, never doubled).
        assert len(pois) <= len(xy), (len(pois), len(xy), choice.summary())
        assert len(pois) >= ok.sum()


def test_the_threshold_keeps_close_saturated_markers_apart_and_dim_small_ones_whole() -> None:
    big, _, _ = frames(10.0, 255.0)
    small, _, _ = frames(3.0, 120.0)
    high = choose([measure(im) for im in big])
    low = choose([measure(im) for im in small])
    # Saturated: the top of the range (90 % of the way to the peak), like the
    # original's hand-picked 230; dim 3 px: well below, so that they stay >= 3 px.
    assert high.threshold >= 225
    assert 12 + 0.45 * (120 - 12) <= low.threshold <= 12 + 0.75 * (120 - 12)
    assert low.min_area_px == 2.0 and high.min_area_px >= 5
    assert high.max_area_px < 0.4e-2 * W * H  # the lamp (2-4x that) refused


@pytest.mark.parametrize("size", [320, 640, 1280])
@pytest.mark.parametrize("count", [1, 5, 10])
def test_real_frames_give_exactly_their_markers_with_no_options(size: int, count: int) -> None:
    image = cv2.imread(str(DATA / f"{size}bM{count}.png"), cv2.IMREAD_GRAYSCALE)
    assert image is not None
    offline, live = ThresholdCCDetector(), ThresholdCCDetector()
    offline.tune([image])
    assert len(offline.detect(image)) == count
    assert len(live.detect(image)) == count  # a live camera chooses from its first frame


def test_a_static_streak_the_area_bounds_let_through_is_masked_a_static_marker_is_not() -> None:
    images, truths, _ = frames(6.0, 255.0, reflections=0, hot_pixels=0)
    for im in images:
        cv2.line(im, (40, 400), (90, 440), 255, 1)  # a thin shiny edge, always there
        cv2.circle(im, (600, 40), 3, 255, -1)  # a marker at rest (an L-frame's)
    det = ThresholdCCDetector()
    choice = det.tune(images)
    assert choice.masked == 1
    pois = det.detect(images[0])
    assert len(pois) == len(truths[0]) + 1  # the moving markers and the static one
    assert pois.nearest(600.0, 40.0)[1] < 0.2


def test_no_markers_yet_gives_safe_defaults_and_live_tuning_settles() -> None:
    empty = np.full((H, W), 12, np.uint8)
    choice = choose([measure(empty)])
    assert choice.marker_peak is None and choice.threshold >= 22 and choice.min_area_px == 2.0
    images, _, _ = frames(4.0, 200.0, n_frames=170)
    tuner = AutoTuner(every=10)
    chosen = [i for i, im in enumerate(images) if tuner.offer(im) is not None]
    assert chosen == [0, 10, 30, 70, 150] and tuner.settled
    # A light switched on: the background moves, the choice starts again.
    bright = [np.clip(im.astype(int) + 60, 0, 255).astype(np.uint8) for im in images]
    again = [i for i, im in enumerate(bright) if tuner.offer(im) is not None]
    assert again and tuner.choice.background > 60


def test_explicit_values_win_over_automatic_ones() -> None:
    images, _, _ = frames(5.0, 255.0)
    det = ThresholdCCDetector(min_area=7.0)
    det.tune(images)
    threshold, lo, hi = det.settings_in_effect(W, H)
    chosen = det.auto_choice
    assert (threshold, lo, hi) == (chosen.threshold, 7.0, chosen.max_area_px)
    fixed = ThresholdCCDetector(threshold=200, min_area=3.0, max_area=90.0)
    assert fixed.tune(images) is None and fixed.settings_in_effect(W, H) == (200, 3.0, 90.0)
    assert "auto" not in (fixed.tuning_summary or "")


def test_sample_indices_spread_over_the_take() -> None:
    assert sample_indices(0) == [] and sample_indices(5) == [0, 1, 2, 3, 4]
    idx = sample_indices(1000)
    assert len(idx) == 16 and idx[0] == 0 and idx[-1] == 999

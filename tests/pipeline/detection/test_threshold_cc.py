"""ThresholdCCDetector: real frames, sub-pixel accuracy, filters, mask, both backends."""

from __future__ import annotations

import threading
from pathlib import Path

import cv2
import numpy as np
import pytest

from openmocap_studio.cameras.synthetic import render_markers
from openmocap_studio.errors import InputError
from openmocap_studio.pipeline.detection import DETECTORS
from openmocap_studio.pipeline.detection.threshold_cc import (
    ThresholdCCDetector,
    ThresholdCCParams,
    numba_available,
    warm_up,
)

BACKENDS = ["opencv", pytest.param("numba", marks=pytest.mark.skipif(
    not numba_available(), reason="numba does not import"))]  # fmt: skip
PX = {"threshold": 230, "area_unit": "px", "min_area": 1, "max_area": 5000}


@pytest.fixture(scope="module", autouse=True)
def _compiled() -> None:
    warm_up()


def render_disks(
    centers: np.ndarray,
    radii: np.ndarray,
    width: int,
    height: int,
    *,
    noise_sigma: float,
    background: float,
    rng: np.random.Generator,
    supersample: int = 8,
) -> np.ndarray:
    """Hard-edged disks anti-aliased by pixel coverage (``supersample``² samples per
    pixel), saturating at 255 over ``background``; an independent second renderer."""
    image = np.full((height, width), float(background))
    off = (np.arange(supersample) + 0.5) / supersample - 0.5
    for (cx, cy), r in zip(centers, radii, strict=True):
        x0, x1 = int(np.floor(cx - r - 1)), int(np.ceil(cx + r + 1))
        y0, y1 = int(np.floor(cy - r - 1)), int(np.ceil(cy + r + 1))
        xs = (np.arange(x0, x1 + 1)[:, None] + off).ravel()
        ys = (np.arange(y0, y1 + 1)[:, None] + off).ravel()
        inside = (xs[None, :] - cx) ** 2 + (ys[:, None] - cy) ** 2 <= r * r
        cover = inside.reshape(y1 - y0 + 1, supersample, x1 - x0 + 1, supersample).mean((1, 3))
        image[y0 : y1 + 1, x0 : x1 + 1] += (255.0 - background) * cover
    image += rng.normal(0.0, noise_sigma, image.shape)
    return np.clip(np.rint(image), 0, 255).astype(np.uint8)


def scattered(rng: np.random.Generator, n: int, width: int, height: int, margin: float = 12):
    """``n`` sub-pixel centres on a jittered grid (no overlaps) and radii 1.5–6 px."""
    cols = int(np.ceil(np.sqrt(n * width / height)))
    rows = int(np.ceil(n / cols))
    gx, gy = np.meshgrid(np.arange(cols), np.arange(rows))
    sx, sy = (width - 2 * margin) / cols, (height - 2 * margin) / rows
    xy = np.column_stack([margin + (gx.ravel() + 0.5) * sx, margin + (gy.ravel() + 0.5) * sy])
    xy = xy[:n] + rng.uniform(-0.25, 0.25, (n, 2)) * [sx, sy]
    return xy, rng.uniform(1.5, 6.0, n)


def match(found: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """``(N, 2)`` errors found - nearest truth; each truth matched exactly once."""
    d = np.hypot(*(found[:, None, :] - truth[None, :, :]).transpose(2, 0, 1))
    j = d.argmin(1)
    assert len(set(j)) == len(truth) == len(found)
    return found - truth[j]


def binary_mean(image: np.ndarray, threshold: int) -> np.ndarray:
    """Centroids as the plain mean of the pixels >= threshold (the naive way)."""
    _, _, stats, cents = cv2.connectedComponentsWithStats(
        (image >= threshold).view(np.uint8), connectivity=8
    )
    return cents[1:][stats[1:, 4] >= 1]


# --- real frames of the original OpenMoCap -----------------------------------------


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("width", [320, 640, 1280])
@pytest.mark.parametrize("markers", [1, 5, 10])
def test_original_frames(data_dir: Path, width: int, markers: int, backend: str) -> None:
    rgb = cv2.imread(str(data_dir / f"{width}bM{markers}.png"), cv2.IMREAD_COLOR)
    gray = cv2.cvtColor(rgb, cv2.COLOR_BGR2GRAY)
    pois = ThresholdCCDetector(backend=backend).detect(gray)  # the original defaults
    assert len(pois) == markers
    assert np.all(pois.peak >= 230) and np.all(pois.area > 0)
    h, w = gray.shape
    assert np.all((pois.xy >= 0) & (pois.xy <= [w - 1, h - 1]))
    # Sorted by y then x.
    assert np.all(np.diff(pois.xy[:, 1]) >= 0)


# --- sub-pixel accuracy --------------------------------------------------------------


@pytest.mark.parametrize("renderer", ["coverage", "render_markers"])
@pytest.mark.parametrize("backend", BACKENDS)
def test_subpixel_accuracy(renderer: str, backend: str) -> None:
    rng = np.random.default_rng(7)
    det = ThresholdCCDetector(backend=backend, **PX)
    errors, naive = [], []
    for _ in range(6):
        truth, radii = scattered(rng, 40, 640, 480)
        if renderer == "coverage":
            image = render_disks(truth, radii, 640, 480, noise_sigma=3, background=12, rng=rng)
        else:
            image = render_markers(truth, radii, 640, 480, noise_sigma=3, background=12, rng=rng)
        errors.append(match(det.detect(image).xy, truth))
        naive.append(match(binary_mean(image, 230), truth))
    rms = np.sqrt(np.mean(np.sum(np.concatenate(errors) ** 2, 1)))
    rms_naive = np.sqrt(np.mean(np.sum(np.concatenate(naive) ** 2, 1)))
    assert rms <= 0.05, rms
    # The plain mean of the pixels above the threshold is several times worse.
    assert rms_naive > 3 * rms and rms_naive > 0.06, (rms, rms_naive)


@pytest.mark.parametrize("backend", BACKENDS)
def test_neighbour_soft_edge_left_out(backend: str) -> None:
    # Two markers 2-3 px apart (edge to edge): each centroid ignores the other's pixels.
    rng = np.random.default_rng(3)
    det = ThresholdCCDetector(backend=backend, **PX)
    errs = []
    for _ in range(20):
        c = np.array([[100.0, 80.0], [100.0, 80.0]]) + rng.uniform(0, 1, (2, 2))
        r = rng.uniform(2.5, 4.0, 2)
        c[1, 0] += r[0] + r[1] + rng.uniform(2.5, 3.5)
        image = render_disks(c, r, 200, 160, noise_sigma=3, background=12, rng=rng)
        pois = det.detect(image)
        errs.append(match(pois.xy, c))
    rms = np.sqrt(np.mean(np.sum(np.concatenate(errs) ** 2, 1)))
    assert rms <= 0.08, rms


# --- the two backends agree ----------------------------------------------------------


@pytest.mark.skipif(not numba_available(), reason="numba does not import")
def test_backends_agree() -> None:
    rng = np.random.default_rng(11)
    for trial in range(60):
        h, w = int(rng.integers(1, 90)), int(rng.integers(1, 130))
        kind = trial % 3
        if kind == 0:  # noise: many odd-shaped components touching each other
            image = rng.integers(0, 256, (h, w)).astype(np.uint8)
        else:  # markers, some crowded, some on the border
            xy = rng.uniform(-2, [w + 2, h + 2], (int(rng.integers(1, 15)), 2))
            image = render_markers(
                xy, rng.uniform(0.8, 5, len(xy)), w, h, noise_sigma=3, background=12, rng=rng
            )
        params = dict(
            threshold=int(rng.integers(0, 256)) if kind == 0 else int(rng.integers(120, 250)),
            area_unit="px",
            min_area=float(rng.integers(0, 4)),
            max_area=float(rng.integers(4, 2000)),
            pad_px=int(rng.integers(0, 4)),
        )
        mask = rng.random((h, w)) < 0.05 if trial % 2 else None
        a_det = ThresholdCCDetector(backend="numba", **params)
        b_det = ThresholdCCDetector(backend="opencv", **params)
        a_det.set_mask(mask)
        b_det.set_mask(mask)
        a, b = a_det.detect(image), b_det.detect(image)
        assert len(a) == len(b), (trial, params)
        np.testing.assert_allclose(a.xy, b.xy, rtol=0, atol=1e-9)
        np.testing.assert_array_equal(a.area, b.area)
        np.testing.assert_array_equal(a.peak, b.peak)


# --- filters, mask, parameters ---------------------------------------------------------


@pytest.mark.parametrize("backend", BACKENDS)
def test_area_filter_px_and_percent(backend: str) -> None:
    image = np.zeros((100, 100), np.uint8)
    image[10:12, 10:12] = 255  # 4 px
    image[30:33, 30:33] = 255  # 9 px
    image[60:66, 60:66] = 255  # 36 px
    det = ThresholdCCDetector(backend=backend, area_unit="px", min_area=4, max_area=9)
    assert sorted(det.detect(image).area) == [4, 9]  # bounds are inclusive
    det.update_params(min_area=5, max_area=100)
    assert sorted(det.detect(image).area) == [9, 36]
    # 0.05 % of 10 000 px = 5 px, 0.2 % = 20 px.
    det.update_params(area_unit="percent", min_area=0.05, max_area=0.2)
    assert list(det.detect(image).area) == [9]


@pytest.mark.parametrize("backend", BACKENDS)
def test_mask_and_threshold_change(backend: str) -> None:
    rng = np.random.default_rng(1)
    xy = np.array([[20.3, 20.6], [60.1, 30.2], [90.7, 70.4]])
    image = render_markers(xy, [3, 3, 3], 120, 100, noise_sigma=2, background=12, rng=rng)
    image[80:84, 10:14] = 200  # dimmer blob
    det = ThresholdCCDetector(backend=backend, **PX)
    assert len(det.detect(image)) == 3
    det.update_params(threshold=190)
    assert len(det.detect(image)) == 4
    mask = np.zeros(image.shape, bool)
    mask[25:36, 55:66] = True  # hides the second marker
    det.set_mask(mask)
    pois = det.detect(image)
    assert len(pois) == 3 and pois.nearest(60.1, 30.2)[1] > 10
    det.set_mask(None)
    assert len(det.detect(image)) == 4
    det.set_mask(np.zeros((5, 5), bool))
    with pytest.raises(InputError, match="mask"):
        det.detect(image)


@pytest.mark.parametrize("backend", BACKENDS)
def test_empty_white_and_border(backend: str) -> None:
    det = ThresholdCCDetector(backend=backend)
    empty = det.detect(np.zeros((480, 640), np.uint8))
    assert len(empty) == 0 and empty.xy.shape == (0, 2)
    assert len(det.detect(np.full((480, 640), 255, np.uint8))) == 0  # > max area
    # Blobs cut by the four borders and the corners are found, inside the image.
    image = np.full((60, 80), 10, np.uint8)
    for y, x in [(0, 40), (59, 40), (30, 0), (30, 79), (0, 0), (59, 79)]:
        image[max(y - 2, 0) : y + 3, max(x - 2, 0) : x + 3] = 250
    pois = ThresholdCCDetector(backend=backend, **PX).detect(image)
    assert len(pois) == 6
    assert np.all((pois.xy >= 0) & (pois.xy <= [79, 59]))
    # Flat blocks: the centroid of the part inside the image, exactly.
    expected = [[1, 1], [40, 1], [1, 30], [78, 30], [40, 58], [78, 58]]
    np.testing.assert_allclose(pois.xy, expected, atol=1e-12)


@pytest.mark.parametrize("backend", BACKENDS)
def test_symmetric_blob_exact_and_pixel_centres(backend: str) -> None:
    # A symmetric blob centred on pixel (7, 4): the centroid is (7, 4) exactly.
    image = np.full((12, 16), 12, np.uint8)
    image[3:6, 6:9] = 240
    image[4, 7] = 255
    image[2, 7] = image[6, 7] = image[4, 5] = image[4, 9] = 120
    pois = ThresholdCCDetector(backend=backend, **PX).detect(image)
    assert len(pois) == 1
    np.testing.assert_allclose(pois.xy[0], [7.0, 4.0], atol=1e-12)
    assert pois.area[0] == 9 and pois.peak[0] == 255


def test_bad_input_and_params() -> None:
    det = ThresholdCCDetector()
    with pytest.raises(ValueError, match="uint8"):
        det.detect(np.zeros((10, 10), np.float32))
    with pytest.raises(ValueError, match="2D"):
        det.detect(np.zeros((10, 10, 3), np.uint8))
    for bad, field in [
        ({"threshold": 256}, "threshold"),
        ({"threshold": -1}, "threshold"),
        ({"threshold": 2.5}, "threshold"),
        ({"min_area": -1.0}, "min_area"),
        ({"min_area": 0.5, "max_area": 0.1}, "min_area"),
        ({"max_area": 101.0, "area_unit": "percent"}, "max_area"),
        ({"threshold": "high"}, "threshold"),
        ({"min_area": "auto", "max_area": "big"}, "max_area"),
        ({"area_unit": "mm"}, "area_unit"),
        ({"backend": "cuda"}, "backend"),
        ({"pad_px": -1}, "pad_px"),
    ]:
        with pytest.raises(InputError, match=field):
            ThresholdCCParams(**bad)
    with pytest.raises(InputError, match="threshold"):
        det.update_params(threshold=300)
    assert det.params.threshold == "auto"  # unchanged after a refused update


def test_registered_and_params_from_cli() -> None:
    assert DETECTORS.get("threshold-cc") is ThresholdCCDetector
    det = DETECTORS.create("threshold-cc", min_area=3, max_area=900, area_unit="px")
    assert det.settings_in_effect(640, 480)[1:] == (3.0, 900.0)
    percent = ThresholdCCDetector(threshold=230, min_area=0.005, max_area=0.4, area_unit="percent")
    assert percent.settings_in_effect(640, 480) == pytest.approx((230, 15.36, 1228.8))
    default = ThresholdCCParams()
    assert (default.threshold, default.min_area, default.max_area) == ("auto",) * 3
    assert default.automatic and not ThresholdCCParams(230, 2, 50).automatic
    assert ThresholdCCDetector(backend="opencv").active_backend == "opencv"
    if numba_available():
        assert ThresholdCCDetector().active_backend == "numba"


@pytest.mark.skipif(not numba_available(), reason="numba does not import")
def test_threads_share_nothing() -> None:
    # One detector per camera thread (the kernel releases the GIL): same results.
    rng = np.random.default_rng(2)
    images = []
    for _ in range(4):
        xy, r = scattered(rng, 20, 640, 480)
        images.append(render_markers(xy, r, 640, 480, noise_sigma=3, background=12, rng=rng))
    expected = [ThresholdCCDetector(**PX).detect(im).xy for im in images]
    results: dict[int, list[np.ndarray]] = {}

    def work(i: int) -> None:
        det = ThresholdCCDetector(**PX)
        results[i] = [det.detect(images[i]).xy for _ in range(50)]

    threads = [threading.Thread(target=work, args=(i,)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for i in range(4):
        for xy in results[i]:
            np.testing.assert_array_equal(xy, expected[i])

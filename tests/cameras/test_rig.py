"""The synthetic rig: framing, true calibration, and markers the default detector sees."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from openmocap_studio.cameras.rig import MAX_DISK_RADIUS_PX, MIN_DISK_RADIUS_PX, SyntheticRig
from openmocap_studio.cameras.scenes import LFrameScene, TrajectoryScene, WalkingScene, WandScene
from openmocap_studio.cameras.synthetic import SyntheticCamera
from openmocap_studio.errors import InputError

WALK = "opensim_gait2354_subject01_walk1.trc"
# The original OpenMoCap detector defaults (architecture.md §7).
THRESHOLD = 230
MIN_AREA, MAX_AREA = 0.00005, 0.004  # fractions of the image


@pytest.fixture(scope="module")
def walk() -> TrajectoryScene:
    return TrajectoryScene.from_file(Path(__file__).resolve().parents[1] / "data" / WALK)


@pytest.mark.parametrize("n_cameras", [2, 4, 8])
def test_walk_trc_projects_inside_every_image(walk: TrajectoryScene, n_cameras: int) -> None:
    rig = SyntheticRig.around(walk, n_cameras)
    points = walk.xyz.reshape(-1, 3)
    points = points[np.isfinite(points).all(axis=1)]
    assert len(rig.calibration) == n_cameras
    for model in rig.calibration:
        px = model.project(points)
        depth = model.to_camera(points)[:, 2]
        radius = 600.0 * walk.marker_radius_mm / depth
        margin = np.min(
            np.stack([px[:, 0] + 0.5, 639.5 - px[:, 0], px[:, 1] + 0.5, 479.5 - px[:, 1]], axis=1),
            axis=1,
        )
        assert np.all(margin - radius >= 11.9)  # the whole disk, plus a margin
        assert np.all((radius >= MIN_DISK_RADIUS_PX) & (radius <= MAX_DISK_RADIUS_PX))
    lo, hi = rig.disk_radius_range()
    # measured: 3.96–5.50 px (2 cams), 3.42–5.12 (4), 3.40–5.03 (8), 20 mm markers
    assert MIN_DISK_RADIUS_PX <= lo < hi <= MAX_DISK_RADIUS_PX


def test_true_calibration(walk: TrajectoryScene) -> None:
    rig = SyntheticRig.around(walk, 4, k1=-0.12, k2=0.01, focal_px=620.0, jitter=0.0)
    cal = rig.calibration
    assert cal.units == "mm" and cal.ids == ["cam0", "cam1", "cam2", "cam3"]
    target = walk.bounds().mean(axis=0)
    centres = np.stack([m.center for m in cal])
    horizontal = np.linalg.norm(centres[:, :2] - target[:2], axis=1)
    assert horizontal == pytest.approx(np.full(4, rig.distance_mm))
    azimuth = np.unwrap(np.arctan2(centres[:, 1] - target[1], centres[:, 0] - target[0]))
    assert np.diff(azimuth) == pytest.approx(np.full(3, math.pi / 2))
    elevation = np.degrees(np.arctan2(centres[:, 2] - target[2], horizontal))
    assert elevation == pytest.approx([16.0, 6.0, 16.0, 6.0])  # alternating heights
    for model in cal:
        assert model.dist == pytest.approx([-0.12, 0.01, 0.0, 0.0, 0.0])
        assert model.K[0, 0] == model.K[1, 1] == 620.0
        assert model.project(target[None])[0] == pytest.approx([319.5, 239.5])
        # image y points down: a point above the target is higher in the image
        assert model.project((target + np.array([0, 0, 100.0]))[None])[0, 1] < 239.5


def test_seed_jitters_the_rig(walk: TrajectoryScene) -> None:
    a = SyntheticRig.around(walk, 4, seed=1)
    b = SyntheticRig.around(walk, 4, seed=1)
    c = SyntheticRig.around(walk, 4, seed=2)
    assert np.array_equal(a.calibration.cameras[1].R, b.calibration.cameras[1].R)
    assert not np.allclose(a.calibration.cameras[1].t, c.calibration.cameras[1].t)


def test_rig_from_bounds_and_given_distance() -> None:
    bounds = np.array([[-500.0, -500.0, 0.0], [500.0, 500.0, 1000.0]])
    rig = SyntheticRig.around(bounds, 3, distance_mm=3000.0, height_mm=1500.0, jitter=0.0)
    centres = np.stack([m.center for m in rig.calibration])
    assert np.linalg.norm(centres[:, :2], axis=1) == pytest.approx(np.full(3, 3000.0))
    assert centres[:, 2] == pytest.approx([1620.0, 1380.0, 1620.0])
    with pytest.raises(InputError, match="give the scene"):
        rig.cameras()
    cams = rig.cameras(LFrameScene(), noise_sigma=0.0)
    assert [c.camera_id for c in cams] == ["cam0", "cam1", "cam2"]
    assert all(isinstance(c, SyntheticCamera) for c in cams)
    with pytest.raises(InputError):
        SyntheticRig.around(bounds, 0)
    with pytest.raises(InputError):
        SyntheticRig.around(np.array([[0, 0, 0], [-1, 1, 1]]), 2)


def detected_blobs(image: np.ndarray, pad: int = 3) -> np.ndarray:
    """The original detector's rule with plain OpenCV: pixels >= 230, 8-connected
    components with an area of 0.005 %–0.4 % of the image. Returns their ``(N, 2)``
    (x, y) centroids, weighted by the intensity above the local background over
    the bounding box padded by ``pad`` px (which takes in the soft edge)."""
    mask = (image >= THRESHOLD).astype(np.uint8)
    n, _, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    h, w = image.shape
    out = []
    for i in range(1, n):
        x, y, bw, bh, area = stats[i]
        if not MIN_AREA * image.size <= area <= MAX_AREA * image.size:
            continue
        x0, y0 = max(x - pad, 0), max(y - pad, 0)
        x1, y1 = min(x + bw + pad, w), min(y + bh + pad, h)
        box = image[y0:y1, x0:x1].astype(np.float64)
        ring = np.concatenate([box[0], box[-1], box[:, 0], box[:, -1]])
        weights = np.clip(box - np.median(ring), 0.0, None)
        ys, xs = np.mgrid[y0:y1, x0:x1]
        out.append([(weights * xs).sum(), (weights * ys).sum()] / weights.sum())
    return np.array(out).reshape(-1, 2)


def check_detectable(rig: SyntheticRig, scene, frames: range) -> tuple[int, float]:
    """Every visible marker whose disk is clear of the others (by 6 px) is found as
    a blob within 0.1 px: returns (markers checked, worst centroid error px)."""
    checked, worst = 0, 0.0
    for cam in rig.cameras(scene, noise_sigma=2.0, seed=3):
        for i in frames:
            centers, radii, visible = cam.project(i)
            blobs = detected_blobs(cam.render(i))
            idx = np.nonzero(visible)[0]
            c, r = centers[idx], radii[idx]
            gap = np.linalg.norm(c[:, None] - c[None], axis=2) - (r[:, None] + r[None])
            np.fill_diagonal(gap, np.inf)
            for k in np.nonzero(gap.min(axis=1) > 6.0)[0]:
                error = np.linalg.norm(blobs - c[k], axis=1)
                assert error.size and error.min() < 0.1, (cam.camera_id, i, scene.names[idx[k]])
                worst = max(worst, float(error.min()))
                checked += 1
    return checked, worst


def test_walk_trc_markers_are_detected_with_default_settings(walk: TrajectoryScene) -> None:
    rig = SyntheticRig.around(walk, 4)
    checked, worst = check_detectable(rig, walk, range(0, 151, 15))
    assert checked > 0.4 * 4 * 11 * 41  # measured 45 % clear of the others by 6 px
    assert worst < 0.1  # measured 0.026 px with noise 2


@pytest.mark.parametrize("scene", [WalkingScene(), WandScene(seed=2)], ids=["walking", "wand"])
def test_procedural_markers_are_detected_with_default_settings(scene) -> None:
    rig = SyntheticRig.around(scene, 4)
    lo, hi = rig.disk_radius_range(frames=range(0, 2000, 10))
    assert lo >= MIN_DISK_RADIUS_PX and hi <= MAX_DISK_RADIUS_PX
    checked, _ = check_detectable(rig, scene, range(0, 2000, 97))
    assert checked > 0.5 * 4 * 21 * scene.n_markers  # walking 54 %, wand 92 % measured


def test_lframe_is_detected_by_a_rig_built_for_the_wand() -> None:
    rig = SyntheticRig.around(WandScene(), 4)
    lframe = LFrameScene(offset_mm=(-200.0, -100.0, 0.0))
    lo, hi = rig.disk_radius_range(lframe, frames=[0])
    assert lo >= MIN_DISK_RADIUS_PX and hi <= MAX_DISK_RADIUS_PX
    checked, _ = check_detectable(rig, lframe, range(1))
    assert checked == 4 * 3


def test_rig_framed_for_a_marker_radius_films_with_it() -> None:
    wand = WandScene()
    small = SyntheticRig.around(wand, 4)
    big = SyntheticRig.around(wand, 4, marker_radius_mm=40.0)
    assert big.marker_radius_mm == 40.0 and small.marker_radius_mm == wand.marker_radius_mm
    assert all(c.marker_radius_mm == 40.0 for c in big.cameras())
    # another scene in the same rig keeps its own markers
    assert big.cameras(LFrameScene())[0].marker_radius_mm == LFrameScene().marker_radius_mm
    lo_small, _ = small.disk_radius_range(frames=range(0, 1000, 50))
    lo_big, hi_big = big.disk_radius_range(frames=range(0, 1000, 50))
    assert lo_big > 1.5 * lo_small and hi_big <= MAX_DISK_RADIUS_PX

"""The IR marker renderer and the synthetic camera: geometry, accuracy, determinism."""

from __future__ import annotations

import math
import time

import cv2
import numpy as np
import pytest

from openmocap_studio.cameras.base import CameraError
from openmocap_studio.cameras.scenes import LFrameScene, PendulumScene, Scene
from openmocap_studio.cameras.synthetic import (
    EDGE_SIGMA_PX,
    SyntheticCamera,
    _draw_disks,
    _draw_disks_numpy,
    project_markers,
    project_markers_numpy,
    render_markers,
    render_static_artifacts,
)
from openmocap_studio.errors import InputError
from openmocap_studio.model.camera_model import CameraModel

BACKGROUND = 12.0


def weighted_centroid(image: np.ndarray, centre: np.ndarray, half: int) -> np.ndarray:
    """Background-subtracted intensity-weighted centroid (x, y) over a window."""
    cx, cy = np.round(centre).astype(int)
    window = image[cy - half : cy + half + 1, cx - half : cx + half + 1].astype(np.float64)
    weights = np.clip(window - BACKGROUND, 0.0, None)
    ys, xs = np.mgrid[cy - half : cy + half + 1, cx - half : cx + half + 1]
    return np.array([(weights * xs).sum(), (weights * ys).sum()]) / weights.sum()


class StaticScene(Scene):
    """Fixed points, for exact geometry tests."""

    def __init__(self, points: np.ndarray, radius: float = 20.0, n_frames: int | None = None):
        self._points = np.asarray(points, np.float64).reshape(-1, 3)
        self.names = [f"m{i}" for i in range(len(self._points))]
        self.rate_hz = 50.0
        self.n_frames = n_frames
        self.marker_radius_mm = radius

    def positions(self, index: int) -> np.ndarray:
        return self._points.copy()

    def bounds(self) -> np.ndarray:
        return np.stack([self._points.min(0), self._points.max(0)])


def axis_camera(dist: np.ndarray | None = None, cam_id: str = "cam0") -> CameraModel:
    """At the origin looking along +Y (world), image y = -Z: a simple known camera."""
    return CameraModel.look_at(
        cam_id, [0, 0, 0], [0, 1000, 0], focal_px=600.0, width=640, height=480, dist=dist
    )


# ------------------------------------------------------------------ render_markers
@pytest.mark.parametrize("radius", [3.0, 4.5, 8.0, 15.0])
def test_centroid_is_the_true_centre_at_subpixel_positions(radius: float) -> None:
    rng = np.random.default_rng(7)
    errors = []
    for _ in range(40):
        centre = np.array([100.0, 80.0]) + rng.uniform(-0.5, 0.5, 2)
        image = render_markers(centre[None], [radius], 200, 160, noise_sigma=0.0)
        found = weighted_centroid(image, centre, int(radius) + 5)
        errors.append(np.abs(found - centre).max())
    assert max(errors) < 0.02  # measured: < 0.002 px (uint8 rounding)


def test_profile_is_saturated_in_the_core_and_soft_at_the_edge() -> None:
    image = render_markers([[50.3, 40.7]], [6.0], 100, 80, noise_sigma=0.0)
    assert image[41, 50] == 255 and image.max() == 255
    assert image[0, 0] == BACKGROUND
    # Along a row through the centre, the grey level falls from 255 to the
    # background over ~2 px at r = 6: a soft, monotonic edge.
    row = image[41, 50:62].astype(int)
    assert np.all(np.diff(row) <= 0)
    ramp = np.count_nonzero((row > BACKGROUND + 5) & (row < 250))
    assert 1 <= ramp <= 3


@pytest.mark.parametrize("radius", [3.5, 7.0, 12.0])
def test_half_intensity_area_is_the_disk_area(radius: float) -> None:
    image = render_markers([[60.2, 50.6]], [radius], 120, 100, noise_sigma=0.0)
    half = BACKGROUND + 0.5 * (255 - BACKGROUND)
    area = np.count_nonzero(image >= half)
    assert math.sqrt(area / math.pi) == pytest.approx(radius, abs=0.12)


def test_skips_nan_offimage_and_nonpositive_markers() -> None:
    centres = np.array([[np.nan, 10.0], [-3.0, 20.0], [50.0, 500.0], [30.0, 30.0], [60.0, 40]])
    radii = np.array([5.0, 5.0, 5.0, 0.0, 4.0])
    image = render_markers(centres, radii, 100, 80, noise_sigma=0.0)
    lit = image > BACKGROUND
    n, _, _, cents = cv2.connectedComponentsWithStats(lit.astype(np.uint8))
    assert n == 2  # only the last marker
    assert np.allclose(cents[1], [60.0, 40.0], atol=0.05)


def test_noise_statistics_and_out_buffer() -> None:
    out = np.zeros((240, 320), np.uint8)
    image = render_markers(
        np.zeros((0, 2)), [], 320, 240, noise_sigma=3.0, rng=np.random.default_rng(1), out=out
    )
    assert image is out
    assert out.mean() == pytest.approx(BACKGROUND, abs=0.05)
    assert out.std() == pytest.approx(3.0, rel=0.05)


def test_render_validates_arguments() -> None:
    with pytest.raises(InputError):
        render_markers([[1, 1]], [1], 10, 10, out=np.zeros((5, 5), np.uint8))
    with pytest.raises(InputError):
        render_markers([[1, 1]], [1], 0, 10)
    with pytest.raises(InputError, match="radii"):
        render_markers([[1, 1], [2, 2]], [1, 2, 3], 10, 10)
    with pytest.raises(InputError):
        render_markers([[1, 1]], [1], 10, 10, noise_sigma=-1.0)


def test_static_artifacts_are_too_big_or_too_small_for_the_detector() -> None:
    w, h = 640, 480
    layer = render_static_artifacts(
        w, h, reflections=3, hot_pixels=25, rng=np.random.default_rng(3)
    )
    _, _, stats, _ = cv2.connectedComponentsWithStats((layer >= 230).astype(np.uint8), 8)
    areas = np.sort(stats[1:, cv2.CC_STAT_AREA])
    max_area, min_area = 0.004 * w * h, 0.00005 * w * h
    assert np.count_nonzero(areas == 1) == 25  # hot pixels, none merged
    big = areas[areas > 1]
    assert len(big) >= 2  # reflections (two may touch)
    assert np.all(big > max_area)
    assert not np.any((areas >= min_area) & (areas <= max_area))


# ------------------------------------------------------------- project_markers
def test_project_markers_radius_is_f_r_over_z() -> None:
    cam = axis_camera()
    points = np.array([[0, 1000, 0], [200, 3000, 100], [0, 1500, 0]], float)
    centers, radii, visible = project_markers(cam, points, 20.0)
    assert visible.all()
    assert radii == pytest.approx([600 * 20 / 1000, 600 * 20 / 3000, 600 * 20 / 1500])
    assert centers[0] == pytest.approx([319.5, 239.5])
    assert centers[1] == pytest.approx([319.5 + 600 * 200 / 3000, 239.5 - 600 * 100 / 3000])


def test_behind_camera_offimage_and_folded_points_are_not_visible() -> None:
    cam = axis_camera(dist=np.array([-0.1, 0, 0, 0, 0]))
    points = np.array(
        [
            [0, -1000, 0],  # behind
            [0, 10, 0],  # closer than its own radius
            [700, 1000, 0],  # off the image side
            [np.nan, np.nan, np.nan],  # absent
            # beyond the radial model's fold (r_norm > 1.83 for k1 = -0.1): the
            # polynomial would bring it back into the image
            [2900, 1000, 0],
            [100, 1000, 50],  # visible
        ]
    )
    centers, radii, visible = project_markers(cam, points, 20.0)
    assert visible.tolist() == [False, False, False, False, False, True]
    assert np.isnan(centers[:5]).all() and np.isnan(radii[:5]).all()
    # the folded one really would land inside the image without the guard
    folded = cam.project(points[4:5])[0]
    assert cam.in_image(folded[None])[0]


def test_the_compiled_projection_is_the_numpy_one() -> None:
    """project_markers' compiled pass against project_markers_numpy: random points
    through a distorted lens, some behind, off the image, folded or absent."""
    cam = axis_camera(dist=np.array([-0.12, 0.03, 0.001, -0.002, 0.004]))
    rng = np.random.default_rng(3)
    points = rng.uniform([-3000, -1500, -2000], [3000, 5000, 2000], (2000, 3))
    points[::37] = np.nan
    got = project_markers(cam, points, 20.0)
    want = project_markers_numpy(cam, points, 20.0)
    assert 200 < want[2].sum() < 1900  # every case is there
    np.testing.assert_array_equal(got[2], want[2])
    np.testing.assert_allclose(got[0], want[0], rtol=0, atol=1e-9)
    np.testing.assert_allclose(got[1], want[1], rtol=1e-12, atol=0)


@pytest.mark.parametrize("peak", [255.0, 140.0, 12.6])
def test_the_compiled_drawer_draws_the_numpy_image(peak) -> None:
    """The compiled drawer skips pixels a disk changes by under half a grey level,
    and the disks render_markers leaves out: the image is the plain numpy
    drawing's, pixel for pixel (overlaps and dim disks included)."""
    rng = np.random.default_rng(5)
    centers = rng.uniform([-5, -5], [165, 125], (60, 2))
    radii = rng.uniform(0.5, 9.0, 60)
    base = rng.integers(0, 60, (120, 160)).astype(np.uint8)
    got, want = base.copy(), base.copy()
    amplitude, scale = peak - BACKGROUND, 1.0 / (EDGE_SIGMA_PX * math.sqrt(2.0))
    margin = 4.0 * EDGE_SIGMA_PX + 1.0
    radii[::7] = np.nan  # the compiled drawer skips these and off-image centres itself
    _draw_disks(got, centers, radii, amplitude, scale, margin)
    drawn = (
        np.isfinite(radii)
        & (centers[:, 0] >= -0.5)
        & (centers[:, 0] <= 160 - 0.5)
        & (centers[:, 1] >= -0.5)
        & (centers[:, 1] <= 120 - 0.5)
    )
    _draw_disks_numpy(want, centers[drawn], radii[drawn], amplitude, scale, margin)
    assert 30 < drawn.sum() < 60
    np.testing.assert_array_equal(got, want)


# ------------------------------------------------------------- SyntheticCamera
def test_camera_draws_disk_of_radius_f_r_over_z_at_the_distorted_projection() -> None:
    cam_model = axis_camera(dist=np.array([-0.1, 0.02, 0, 0, 0]))
    points = np.array([[0.3, 2000, 0.2], [600, 2400, -400]])  # centre and near a corner
    scene = StaticScene(points, radius=30.0)
    cam = SyntheticCamera(cam_model, scene, noise_sigma=0.0)
    image = cam.render(0)
    expected = cam_model.project(points)
    half = BACKGROUND + 0.5 * (255 - BACKGROUND)
    for (x, y), depth in zip(expected, points[:, 1], strict=True):
        found = weighted_centroid(image, np.array([x, y]), 16)
        assert found == pytest.approx([x, y], abs=0.02)
        ix, iy = round(x), round(y)
        patch = image[iy - 16 : iy + 17, ix - 16 : ix + 17]
        radius = math.sqrt(np.count_nonzero(patch >= half) / math.pi)
        assert radius == pytest.approx(600 * 30 / depth, abs=0.15)


def test_markers_behind_or_outside_are_not_drawn() -> None:
    points = np.array([[0, -2000, 0], [5000, 1000, 0], [0, 1000, 2000]])
    cam = SyntheticCamera(axis_camera(), StaticScene(points), noise_sigma=0.0)
    image = cam.render(0)
    assert np.all(image == BACKGROUND)


def test_same_seed_same_bytes_other_seed_or_camera_differs() -> None:
    scene = PendulumScene(3, pivot_mm=(0, 3000, 800), length_mm=700, spacing_mm=150)
    model = axis_camera()
    a = SyntheticCamera(model, scene, seed=5, reflections=1, hot_pixels=3)
    b = SyntheticCamera(model, scene, seed=5, reflections=1, hot_pixels=3)
    c = SyntheticCamera(model, scene, seed=6, reflections=1, hot_pixels=3)
    d = SyntheticCamera(axis_camera(cam_id="cam1"), scene, seed=5)
    assert np.array_equal(a.render(17), b.render(17))
    assert not np.array_equal(a.render(17), c.render(17))
    assert not np.array_equal(a.render(17), a.render(18))
    # same markers, different noise between cameras of one seed
    diff = a.render(3).astype(int) - d.render(3).astype(int)
    assert np.count_nonzero(diff) > 0.5 * diff.size - 4 * 640 * 3
    assert np.array_equal(a.static_layer, b.static_layer)
    assert not np.array_equal(a.static_layer, c.static_layer)


def test_read_seek_loop_and_frame_count() -> None:
    scene = StaticScene([[0, 1000, 0]], n_frames=5)
    cam = SyntheticCamera(axis_camera(), scene, loop=False, seed=1)
    with pytest.raises(CameraError):
        cam.read()
    with cam:
        assert cam.frame_count == 5 and cam.fps == 50.0 and cam.resolution == (640, 480)
        frames = [cam.read() for _ in range(6)]
        assert [f.index for f in frames[:5]] == [0, 1, 2, 3, 4] and frames[5] is None
        assert frames[3].time_s == pytest.approx(3 / 50) and frames[3].camera_id == "cam0"
        cam.seek(2)
        again = cam.read()
        assert again.index == 2 and np.array_equal(again.image, frames[2].image)
        with pytest.raises(InputError):
            cam.seek(5)
    looped = SyntheticCamera(axis_camera(), scene, seed=1)
    assert looped.frame_count is None
    with looped:
        looped.seek(7)
        frame = looped.read()
        assert frame.index == 7 and frame.time_s == pytest.approx(7 / 50)
        assert np.array_equal(looped.positions(7), scene.positions(2))


def test_other_fps_samples_the_scene_in_time() -> None:
    scene = PendulumScene(1, pivot_mm=(0, 3000, 800), length_mm=700, rate_hz=100.0)
    cam = SyntheticCamera(axis_camera(), scene, fps=40.0)
    assert cam.positions(3) == pytest.approx(scene.positions_at(3 / 40.0))
    finite = StaticScene([[0, 1000, 0]], n_frames=11)  # 50 Hz, 0.2 s
    assert SyntheticCamera(axis_camera(), finite, fps=25.0, loop=False).frame_count == 6


def test_realtime_paces_reads_at_fps() -> None:
    cam = SyntheticCamera(axis_camera(), LFrameScene(), fps=50.0, realtime=True, noise_sigma=0)
    with cam:
        start = time.monotonic()
        for _ in range(6):
            cam.read()
        elapsed = time.monotonic() - start
    assert elapsed >= 5 / 50.0 - 0.005
    assert elapsed < 1.0


def test_camera_validates_arguments() -> None:
    scene = LFrameScene()
    with pytest.raises(InputError):
        SyntheticCamera(axis_camera(), scene, fps=0)
    with pytest.raises(InputError):
        SyntheticCamera(axis_camera(), scene, seed=-1)
    with pytest.raises(InputError):
        SyntheticCamera(axis_camera(), scene, marker_radius_mm=0)

"""Linear-eigen triangulation and reprojection (pure functions) on synthetic rigs."""

from __future__ import annotations

import numpy as np
import pytest
from recon_rig import markers, project, ring_rig

from openmocap_studio.model.calibration import Calibration
from openmocap_studio.model.camera_model import CameraModel
from openmocap_studio.pipeline.reconstruction import triangulation as tri
from openmocap_studio.pipeline.reconstruction.triangulation import (
    CameraArrays,
    camera_pairs,
    normalize_points,
    pixel_distances,
    poses_of,
    reprojection_px,
    reprojection_residuals,
    triangulate_dlt,
    triangulate_pairs,
)


def _normalized(calibration: Calibration, xyz: np.ndarray) -> np.ndarray:
    return normalize_points(calibration, project(calibration, xyz))


@pytest.mark.parametrize("n_cameras", [2, 4, 8])
def test_noise_free_points_are_exact(n_cameras: int) -> None:
    cal = ring_rig(n_cameras)
    xyz = markers(60)
    out = triangulate_dlt(_normalized(cal, xyz), poses_of(cal))
    assert out.shape == (60, 3)
    assert np.max(np.abs(out - xyz)) < 1e-6  # mm


def _dlt_rows(points_norm: np.ndarray, P: np.ndarray) -> np.ndarray:
    """The reference DLT system ``(M, 2C, 4)`` (numpy, written out here): rows
    ``x P[2] - P[0]`` and ``y P[2] - P[1]`` divided by their rotation part's norm."""
    xy = points_norm.transpose(1, 0, 2)  # (M, C, 2)
    rows = xy[:, :, :, None] * P[None, :, 2:3, :] - P[None, :, 0:2, :]
    rows /= np.linalg.norm(rows[..., :3], axis=-1, keepdims=True)
    return rows.reshape(len(xy), -1, 4)


def test_same_solution_as_svd_of_the_system() -> None:
    """The inverse-iteration solver returns the SVD null vector, both for consistent
    (noisy) systems and for badly inconsistent ones (the SVD fallback)."""
    rng = np.random.default_rng(1)
    cal = ring_rig(5)
    xyz = markers(50, seed=1)
    px = project(cal, xyz)
    px[:, :25] += rng.normal(0.0, 0.5, (5, 25, 2))  # small noise: fast path
    px[:, 25:] += rng.normal(0.0, 60.0, (5, 25, 2))  # gross disagreement: fallback
    pts = normalize_points(cal, px)
    P, center, scale = tri._world_normalisation(poses_of(cal))
    A = _dlt_rows(pts, P)
    vh = np.linalg.svd(A)[2][:, -1, :]
    ref = vh[:, :3] / vh[:, 3:4] * scale + center
    out = triangulate_dlt(pts, poses_of(cal))
    np.testing.assert_allclose(out, ref, rtol=0, atol=1e-7)
    # And the result does minimise the system: no other unit vector does better.
    v = np.hstack([(out - center) / scale, np.ones((50, 1))])
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    s_min = np.linalg.svd(A, compute_uv=False)[:, -1]
    np.testing.assert_allclose(np.linalg.norm(np.einsum("mri,mi->mr", A, v), axis=1), s_min)


def test_fewer_than_two_views_is_nan() -> None:
    cal = ring_rig(4)
    xyz = markers(5)
    pts = _normalized(cal, xyz)
    pts[1:, 0] = np.nan  # marker 0: one view
    pts[:, 1] = np.nan  # marker 1: no view
    pts[2:, 2] = np.nan  # marker 2: two views, still fine
    out = triangulate_dlt(pts, poses_of(cal))
    assert np.all(np.isnan(out[:2]))
    assert np.max(np.abs(out[2:] - xyz[2:])) < 1e-6


def test_weights_mask_views_out() -> None:
    cal = ring_rig(4)
    xyz = markers(10)
    pts = _normalized(cal, xyz)
    clean = pts.copy()
    pts[3] += 0.05  # camera 3 is wrong for every marker
    mask = np.ones((4, 10), bool)
    mask[3] = False
    out = triangulate_dlt(pts, poses_of(cal), mask)
    assert np.max(np.abs(out - xyz)) < 1e-6
    # (C, 1) broadcasts; a zero weight equals a missing point.
    w = np.array([[1.0], [2.0], [0.5], [0.0]])
    np.testing.assert_allclose(triangulate_dlt(pts, poses_of(cal), w), xyz, atol=1e-6)
    clean[3] = np.nan
    np.testing.assert_allclose(
        triangulate_dlt(clean, poses_of(cal)), triangulate_dlt(pts, poses_of(cal), mask), atol=1e-9
    )
    # Only one view left: NaN.
    one = np.zeros((4, 10), bool)
    one[0] = True
    assert np.all(np.isnan(triangulate_dlt(pts, poses_of(cal), one)))


def test_parallel_rays_are_nan_not_a_far_point() -> None:
    """Two side-by-side cameras looking the same way see a point at infinity on
    their optical axes: there is no 3D position."""
    K = np.array([[600.0, 0.0, 320.0], [0.0, 600.0, 240.0], [0.0, 0.0, 1.0]])
    a = CameraModel("a", 640, 480, K, t=np.zeros(3))
    b = CameraModel("b", 640, 480, K, t=np.array([-500.0, 0.0, 0.0]))
    pts = np.zeros((2, 1, 2))
    assert np.all(np.isnan(triangulate_dlt(pts, poses_of([a, b]))))


def test_pairs_match_two_camera_triangulation() -> None:
    cal = ring_rig(4)
    rng = np.random.default_rng(2)
    xyz = markers(12, seed=2)
    pts = normalize_points(cal, project(cal, xyz) + rng.normal(0.0, 0.4, (4, 12, 2)))
    pts[2, 5] = np.nan
    pairs = camera_pairs(4)
    assert pairs.tolist() == [[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]]
    out = triangulate_pairs(pts, poses_of(cal))
    assert out.shape == (6, 12, 3)
    for p, (i, j) in enumerate(pairs):
        mask = np.zeros((4, 1))
        mask[[i, j]] = 1.0
        np.testing.assert_allclose(out[p], triangulate_dlt(pts, poses_of(cal), mask), atol=1e-9)
    # Pairs with camera 2 miss marker 5.
    assert np.isnan(out[[1, 3, 5], 5]).all() and np.isfinite(out[[0, 2, 4], 5]).all()
    # A chosen subset of pairs, in that order.
    sub = triangulate_pairs(pts, poses_of(cal), np.array([[2, 3], [0, 1]]))
    np.testing.assert_allclose(sub, out[[5, 0]], atol=1e-12)
    assert camera_pairs(1).shape == (0, 2)
    assert camera_pairs(8).shape == (28, 2)


def test_reprojection_matches_camera_model() -> None:
    """The batched projection is CameraModel.project, term for term (radial,
    tangential, skew), with NaN for missing points and points behind a camera."""
    K = np.array([[610.0, 0.7, 330.0], [0.0, 605.0, 250.0], [0.0, 0.0, 1.0]])
    cams = [
        CameraModel.look_at("x", [3000, 0, 1500], [0, 0, 1000], focal_px=600, width=640, height=480,
                            dist=np.array([-0.12, 0.03, 0.001, -0.002, 0.004])),
        CameraModel("y", 640, 480, K, np.array([0.05, -0.01, 0.002, 0.001, 0.0]),
                    CameraModel.look_at("t", [0, 3000, 1200], [0, 0, 1000], focal_px=1,
                                        width=2, height=2).R, np.array([10.0, -20.0, 3000.0])),
        CameraModel.look_at("z", [-2500, -2500, 2000], [0, 0, 1000], focal_px=800, width=1280,
                            height=1024),
    ]  # fmt: skip
    xyz = np.vstack([markers(30, seed=3), [[np.nan] * 3], [[6000.0, 0.0, 1500.0]]])
    out = reprojection_px(cams, xyz)
    assert out.shape == (3, 32, 2)
    for c, cam in enumerate(cams):
        np.testing.assert_allclose(out[c], cam.project(xyz), rtol=0, atol=1e-9, equal_nan=True)
    assert np.isnan(out[:, 30]).all()
    assert np.isnan(out[0, 31]).all()  # behind camera x
    # A prebuilt CameraArrays and a Calibration give the same numbers.
    np.testing.assert_array_equal(reprojection_px(CameraArrays(cams), xyz), out)
    np.testing.assert_array_equal(reprojection_px(Calibration(tuple(cams)), xyz), out)


def test_residuals() -> None:
    cal = ring_rig(3)
    xyz = markers(8)
    px = project(cal, xyz)
    px[1, 2] += [3.0, 4.0]
    px[0, 5] = np.nan
    res = reprojection_residuals(cal, xyz, px)
    assert res.shape == (3, 8)
    assert res[1, 2] == pytest.approx(5.0, abs=1e-9)
    assert np.isnan(res[0, 5])
    others = np.ones((3, 8), bool)
    others[1, 2] = others[0, 5] = False
    assert np.max(res[others]) < 1e-9
    assert pixel_distances(np.array([1.0, 1.0]), np.array([4.0, 5.0])) == 5.0


def test_camera_arrays_batch_as_the_functions() -> None:
    cal = ring_rig(4)
    xyz = markers(20)
    arrays = CameraArrays(cal)
    assert len(arrays) == 4 and arrays.poses.shape == (4, 3, 4)
    px = project(cal, xyz)
    pts = arrays.normalize(px)
    # Bit for bit with OpenCV 5.1 (compiled: test_reconstruction_kernels.py).
    np.testing.assert_allclose(pts, normalize_points(cal, px), rtol=0, atol=1e-12)
    np.testing.assert_allclose(arrays.triangulate(pts), xyz, atol=1e-6)
    np.testing.assert_allclose(
        arrays.triangulate_pairs(pts), triangulate_pairs(pts, poses_of(cal)), atol=1e-9
    )
    with pytest.raises(ValueError, match=r"\(4, M, 2\)"):
        arrays.triangulate(pts[:3])


def test_bad_shapes_raise() -> None:
    poses = poses_of(ring_rig(3))
    with pytest.raises(ValueError, match="points_norm"):
        triangulate_dlt(np.zeros((3, 4)), poses)
    with pytest.raises(ValueError, match="poses"):
        triangulate_dlt(np.zeros((2, 4, 2)), poses)
    with pytest.raises(ValueError, match="pairs"):
        triangulate_pairs(np.zeros((3, 4, 2)), poses, np.array([[0, 3]]))


def test_empty_inputs() -> None:
    assert triangulate_dlt(np.zeros((0, 3, 2)), np.zeros((0, 3, 4))).shape == (3, 3)
    assert triangulate_dlt(np.zeros((2, 0, 2)), poses_of(ring_rig(2))).shape == (0, 3)
    assert triangulate_pairs(np.zeros((2, 0, 2)), poses_of(ring_rig(2))).shape == (1, 0, 3)
    assert reprojection_px([], markers(2)).shape == (0, 2, 2)

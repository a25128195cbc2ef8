"""The linear-eigen reconstructor on synthetic rigs with known ground truth: accuracy
against the first-order (Cramér-Rao) bound, outlier rejection, NaN semantics."""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import pytest
from recon_rig import markers, project, ring_rig, rms_3d

from openmocap_studio.errors import InputError
from openmocap_studio.model.calibration import Calibration
from openmocap_studio.pipeline.reconstruction import RECONSTRUCTORS
from openmocap_studio.pipeline.reconstruction.linear_eigen import (
    LinearEigenParams,
    LinearEigenReconstructor,
)
from openmocap_studio.pipeline.reconstruction.triangulation import reprojection_residuals


def _names(m: int) -> list[str]:
    return [f"M{i}" for i in range(m)]


def _predicted_rms_mm(cal: Calibration, xyz: np.ndarray, sigma_px: float) -> float:
    """First-order RMS 3D error of the optimal estimator for isotropic Gaussian 2D noise
    ``sigma_px`` in every view: ``sqrt(mean trace(σ² (JᵀJ)⁻¹))``, J the ``(2C, 3)``
    Jacobian of the distorted projections (central differences)."""
    h = 1e-3  # mm
    cols = []
    for k in range(3):
        d = np.zeros(3)
        d[k] = h
        cols.append((project(cal, xyz + d) - project(cal, xyz - d)) / (2 * h))
    J = np.stack(cols, axis=-1).transpose(1, 0, 2, 3).reshape(len(xyz), -1, 3)
    cov = sigma_px**2 * np.linalg.inv(J.transpose(0, 2, 1) @ J)
    return float(np.sqrt(np.mean(np.trace(cov, axis1=1, axis2=2))))


def test_registered_and_params_validated() -> None:
    assert RECONSTRUCTORS.get("linear-eigen") is LinearEigenReconstructor
    rec = RECONSTRUCTORS.create("linear-eigen", tolerance_px=2.0)
    assert rec.params == LinearEigenParams(2.0, 2)
    for bad in ({"tolerance_px": 0.0}, {"tolerance_px": -1}, {"tolerance_px": float("nan")},
                {"tolerance_px": "3"}, {"min_cameras": 1}, {"min_cameras": 2.5},
                {"min_cameras": True}):  # fmt: skip
        with pytest.raises(InputError, match="linear-eigen"):
            LinearEigenReconstructor(**bad)
    with pytest.raises(InputError, match="min_cameras"):
        rec.update_params(min_cameras=0)


@pytest.mark.parametrize("n_cameras", [2, 4, 8])
def test_noise_free_is_exact(n_cameras: int) -> None:
    cal = ring_rig(n_cameras)
    xyz = markers(40)
    px = project(cal, xyz)
    assert all(cam.in_image(px[c]).all() for c, cam in enumerate(cal.cameras))
    out = LinearEigenReconstructor().reconstruct(px, cal, _names(40), index=7, time_s=0.07)
    assert np.max(np.abs(out.xyz - xyz)) < 1e-6  # mm
    assert np.max(out.residual_px) < 1e-6
    assert out.used.shape == out.rejected.shape == (40, n_cameras)
    assert out.used.all() and not out.rejected.any()
    assert (out.index, out.time_s) == (7, 0.07)


@pytest.mark.parametrize("n_cameras", [2, 4, 8])
def test_noise_reaches_the_first_order_bound(n_cameras: int) -> None:
    """σ = 0.3 px in every view. The bound for this rig (f = 600 px, 3 m) is about
    4.2 mm (2 cameras), 1.7 mm (4), 1.2 mm (8); linear-eigen stays within 12 % of it
    (it is within ~4 % here; 800 markers give the RMS to ~1.5 %)."""
    cal = ring_rig(n_cameras)
    xyz = markers(800, seed=5)
    rng = np.random.default_rng(11)
    px = project(cal, xyz) + rng.normal(0.0, 0.3, (n_cameras, 800, 2))
    out = LinearEigenReconstructor().reconstruct(px, cal, _names(800))
    bound = _predicted_rms_mm(cal, xyz, 0.3)
    assert bound < {2: 4.5, 4: 1.8, 8: 1.3}[n_cameras]
    assert out.valid.all() and not out.rejected.any()
    err = rms_3d(out.xyz, xyz)
    assert 0.9 * bound < err < 1.12 * bound
    # Residuals: RMS over the views used, of the order of the noise.
    res = reprojection_residuals(cal, out.xyz, px)
    np.testing.assert_allclose(out.residual_px, np.sqrt(np.mean(res**2, axis=0)), rtol=1e-12)
    assert 0.1 < np.median(out.residual_px) < 0.4


def test_swap_in_one_view_is_rejected() -> None:
    """Two markers swapped in one of 4 cameras: both are still right (from the 3 other
    views) and that camera is rejected for both, not for the other markers."""
    cal = ring_rig(4)
    xyz = markers(40, seed=2)
    px = project(cal, xyz)
    px[2, [5, 9]] = px[2, [9, 5]]
    out = LinearEigenReconstructor().reconstruct(px, cal, _names(40))
    assert np.max(np.abs(out.xyz - xyz)) < 1e-6
    expected = np.zeros((40, 4), bool)
    expected[[5, 9], 2] = True
    np.testing.assert_array_equal(out.rejected, expected)
    np.testing.assert_array_equal(out.used, ~expected)
    assert np.max(out.residual_px) < 1e-6


def test_swap_with_noise_equals_the_three_other_views() -> None:
    cal = ring_rig(4)
    xyz = markers(40, seed=3)
    rng = np.random.default_rng(3)
    px = project(cal, xyz) + rng.normal(0.0, 0.3, (4, 40, 2))
    swapped = px.copy()
    swapped[1, [0, 1]] = swapped[1, [1, 0]]
    rec = LinearEigenReconstructor()
    out = rec.reconstruct(swapped, cal, _names(40))
    without = px.copy()
    without[1, [0, 1]] = np.nan
    ref = rec.reconstruct(without, cal, _names(40))
    np.testing.assert_allclose(out.xyz, ref.xyz, rtol=0, atol=1e-9)
    assert out.rejected[[0, 1], 1].all() and out.rejected.sum() == 2
    assert np.max(np.linalg.norm(out.xyz[:2] - xyz[:2], axis=1)) < 5.0  # 3 views, σ 0.3 px


@pytest.mark.parametrize("n_cameras", [8, 12])
def test_wild_outliers_in_two_views_per_marker(n_cameras: int) -> None:
    """Every marker has a wild 2D point (30-300 px off) in 2 random cameras."""
    cal = ring_rig(n_cameras)
    xyz = markers(40, seed=4)
    rng = np.random.default_rng(4)
    px = project(cal, xyz)
    wrong = np.zeros((40, n_cameras), bool)
    for m in range(40):
        cams = rng.choice(n_cameras, 2, replace=False)
        wrong[m, cams] = True
        angle = rng.uniform(0, 2 * np.pi, 2)
        px[cams, m] += rng.uniform(30, 300, 2)[:, None] * np.stack(
            [np.cos(angle), np.sin(angle)], axis=1
        )
    out = LinearEigenReconstructor().reconstruct(px, cal, _names(40))
    assert np.max(np.abs(out.xyz - xyz)) < 1e-6
    np.testing.assert_array_equal(out.rejected, wrong)
    np.testing.assert_array_equal(out.used, ~wrong)


def test_outliers_with_noise_and_missing_points() -> None:
    cal = ring_rig(8)
    xyz = markers(60, seed=6)
    rng = np.random.default_rng(6)
    px = project(cal, xyz) + rng.normal(0.0, 0.3, (8, 60, 2))
    missing = rng.random((8, 60)) < 0.25
    missing[:, :3] = False  # keep some fully seen
    px[missing] = np.nan
    wrong = np.zeros((8, 60), bool)
    wrong[3, ::3] = True
    wrong[3] &= ~missing[3]
    px[wrong] += [80.0, -40.0]
    out = LinearEigenReconstructor().reconstruct(px, cal, _names(60))
    n_good = (~missing & ~wrong).sum(axis=0)
    ok = n_good >= 2
    assert out.valid[ok].all()
    err = np.linalg.norm(out.xyz[ok] - xyz[ok], axis=1)
    assert np.max(err) < 10.0 and np.sqrt(np.mean(err**2)) < 3.0
    np.testing.assert_array_equal(out.rejected.T[wrong & ok], True)
    assert not out.used.T[missing].any()


def test_single_view_markers_are_nan() -> None:
    cal = ring_rig(4)
    xyz = markers(6)
    px = project(cal, xyz)
    px[1:, 0] = np.nan  # seen by camera 0 only
    px[:3, 1] = np.nan  # seen by camera 3 only
    px[:, 2] = np.nan  # seen by none
    out = LinearEigenReconstructor().reconstruct(px, cal, _names(6))
    np.testing.assert_array_equal(out.valid, [False, False, False, True, True, True])
    assert np.isnan(out.xyz[:3]).all() and np.isnan(out.residual_px[:3]).all()
    assert not out.used[:3].any() and not out.rejected.any()
    assert np.max(np.abs(out.xyz[3:] - xyz[3:])) < 1e-6
    assert "M0" not in out.as_dict() and set(out.as_dict()) == {"M3", "M4", "M5"}


def test_two_disagreeing_views_give_nan_not_a_wrong_point() -> None:
    cal = ring_rig(2)
    xyz = markers(10, seed=8)
    px = project(cal, xyz)
    px[1, 4] += [0.0, 25.0]  # off the epipolar line: the rays miss each other
    px[0, 7] += [6.0, 6.0]
    out = LinearEigenReconstructor().reconstruct(px, cal, _names(10))
    assert not out.valid[4] and not out.valid[7]
    assert out.rejected[[4, 7]].all() and not out.used[[4, 7]].any()
    keep = np.ones(10, bool)
    keep[[4, 7]] = False
    assert np.max(np.abs(out.xyz[keep] - xyz[keep])) < 1e-6
    # Same with 4 cameras when only 2 see the marker.
    cal4 = ring_rig(4)
    px4 = project(cal4, xyz)
    px4[[0, 3], 2] = np.nan
    px4[2, 2] += [10.0, -10.0]
    out4 = LinearEigenReconstructor().reconstruct(px4, cal4, _names(10))
    assert not out4.valid[2] and out4.rejected[2].tolist() == [False, True, True, False]


def test_min_cameras() -> None:
    cal = ring_rig(4)
    xyz = markers(5)
    px = project(cal, xyz)
    px[:2, 0] = np.nan  # 2 views
    px[0, 1] = np.nan  # 3 views
    px[3, 2] += 50.0  # 4 views, 3 agree
    out = LinearEigenReconstructor(min_cameras=3).reconstruct(px, cal, _names(5))
    np.testing.assert_array_equal(out.valid, [False, True, True, True, True])
    assert not out.rejected[0].any()  # too few views is not a disagreement
    assert out.rejected[2].tolist() == [False, False, False, True]
    assert np.max(np.abs(out.xyz[1:] - xyz[1:])) < 1e-6
    out4 = LinearEigenReconstructor(min_cameras=4).reconstruct(px, cal, _names(5))
    np.testing.assert_array_equal(out4.valid, [False, False, False, True, True])
    # Two views that disagree, under min_cameras=3: too few views, not a disagreement.
    px[2, 0] += 40.0
    out = LinearEigenReconstructor(min_cameras=3).reconstruct(px, cal, _names(5))
    assert not out.valid[0] and not out.rejected[0].any()


def test_distortion_matters() -> None:
    """A wide lens (f = 300 px, k1 = -0.1) over a large volume: reconstructing the
    distorted pixels as if they were ideal is off by tens of mm (and by several
    tolerances in px); undistorting first is exact."""
    cal = ring_rig(4, focal_px=300.0, radius=3500.0)
    xyz = markers(200, seed=5, half=1800.0)
    px = project(cal, xyz)
    assert all(cam.in_image(px[c]).all() for c, cam in enumerate(cal.cameras))
    names = _names(200)
    ours = LinearEigenReconstructor().reconstruct(px, cal, names)
    assert ours.valid.all() and np.max(np.abs(ours.xyz - xyz)) < 1e-6
    no_lens = Calibration(tuple(dataclasses.replace(c, dist=np.zeros(5)) for c in cal.cameras))
    naive = LinearEigenReconstructor(tolerance_px=1e6).reconstruct(px, no_lens, names)
    err = np.linalg.norm(naive.xyz - xyz, axis=1)
    assert np.median(err) > 15.0 and np.max(err) > 100.0
    # Through the real lens the naive points miss their own observations by
    # far more than the default 3 px tolerance.
    assert np.nanmax(reprojection_residuals(cal, naive.xyz, px)) > 5 * 3.0


def test_order_names_and_cameras() -> None:
    cal = ring_rig(4)
    xyz = markers(8, seed=9)
    rng = np.random.default_rng(9)
    px = project(cal, xyz) + rng.normal(0.0, 0.3, (4, 8, 2))
    px[1, 3] = np.nan
    rec = LinearEigenReconstructor()
    names = [f"N{i}" for i in (3, 1, 0, 7, 2, 5, 6, 4)]
    out = rec.reconstruct(px, cal, names)
    assert out.names == tuple(names) and out.camera_ids == ("cam0", "cam1", "cam2", "cam3")
    assert out.xyz.shape == (8, 3) and out.residual_px.shape == (8,)
    assert not out.used[3, 1] and out.used[3].sum() == 3
    # Markers permuted: rows permute.
    perm = rng.permutation(8)
    out_m = rec.reconstruct(px[:, perm], cal, [names[i] for i in perm])
    np.testing.assert_allclose(out_m.xyz, out.xyz[perm], atol=1e-9)
    assert out_m.names == tuple(names[i] for i in perm)
    # Cameras reordered in the calibration (and the points with them): same 3D,
    # used/rejected columns follow the calibration's order.
    order = [2, 0, 3, 1]
    cal_r = cal.subset([f"cam{i}" for i in order])
    out_c = rec.reconstruct(px[order], cal_r, names)
    np.testing.assert_allclose(out_c.xyz, out.xyz, atol=1e-9)
    assert out_c.camera_ids == ("cam2", "cam0", "cam3", "cam1")
    np.testing.assert_array_equal(out_c.used, out.used[:, order])


def test_calibration_cache_follows_the_object() -> None:
    rec = LinearEigenReconstructor()
    xyz = markers(10)
    a, b = ring_rig(4), ring_rig(4, radius=4000.0)
    for cal in (a, b, a, b):
        out = rec.reconstruct(project(cal, xyz), cal, _names(10))
        assert np.max(np.abs(out.xyz - xyz)) < 1e-6
    assert rec._rig(a)[0] is rec._rig(a)[0]


def test_empty_and_bad_input() -> None:
    cal = ring_rig(3)
    rec = LinearEigenReconstructor()
    out = rec.reconstruct(np.zeros((3, 0, 2)), cal, [])
    assert out.xyz.shape == (0, 3) and out.used.shape == (0, 3)
    with pytest.raises(InputError, match=r"shape \(2, 4, 2\).*\(3, 4, 2\)"):
        rec.reconstruct(np.zeros((2, 4, 2)), cal, _names(4))
    with pytest.raises(InputError, match="shape"):
        rec.reconstruct(np.zeros((3, 4, 2)), cal, _names(5))
    pts = project(cal, markers(4))
    pts[0, 0, 0] = np.inf
    with pytest.raises(InputError, match="infinite"):
        rec.reconstruct(pts, cal, _names(4))
    with pytest.raises(InputError, match="numeric"):
        rec.reconstruct([[["a", "b"]]], cal, _names(1))


def test_common_case_is_fast() -> None:
    """4 cameras, 40 markers, no outlier: well under a millisecond per frame (about
    0.25 ms on the development machine; the bound leaves room for a loaded CI box)."""
    cal = ring_rig(4)
    xyz = markers(40)
    rng = np.random.default_rng(0)
    px = project(cal, xyz) + rng.normal(0.0, 0.3, (4, 40, 2))
    rec = LinearEigenReconstructor()
    names = _names(40)
    rec.reconstruct(px, cal, names)
    best = np.inf
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(50):
            rec.reconstruct(px, cal, names)
        best = min(best, (time.perf_counter() - t0) / 50)
    assert best < 2e-3


def test_mixed_focal_lengths() -> None:
    """Views are weighted by focal length (a longer lens measures finer angles): still
    exact without noise, still rejects a swap, and no worse than equal weights."""
    base = ring_rig(4)
    cams = list(base.cameras)
    K = cams[1].K.copy()
    K[0, 0] = K[1, 1] = 1500.0
    cams[1] = dataclasses.replace(cams[1], K=K)
    cal = Calibration(tuple(cams))
    xyz = markers(300, seed=12, half=300.0)
    px = project(cal, xyz)
    assert all(cam.in_image(px[c]).all() for c, cam in enumerate(cal.cameras))
    rec = LinearEigenReconstructor()
    swapped = px.copy()
    swapped[3, [0, 1]] = swapped[3, [1, 0]]
    out = rec.reconstruct(swapped, cal, _names(300))
    assert np.max(np.abs(out.xyz - xyz)) < 1e-6
    assert out.rejected[:2, 3].all() and out.rejected.sum() == 2
    rng = np.random.default_rng(12)
    noisy = px + rng.normal(0.0, 0.3, px.shape)
    err = rms_3d(rec.reconstruct(noisy, cal, _names(300)).xyz, xyz)
    assert err < 1.12 * _predicted_rms_mm(cal, xyz, 0.3)


def test_real_walk_with_occlusions_and_swaps(data_dir) -> None:
    """A real gait capture (41 markers, 151 frames, OpenSim walk) seen by 8 synthetic
    cameras: 0.3 px noise, 15 % of the 2D points occluded, and in a third of the
    frames two markers swapped in one camera. No wrong point ever comes out; swaps
    that matter (points more than 2 tolerances apart) are rejected."""
    from openmocap_studio.io.trc import read_trc

    walk = read_trc(data_dir / "opensim_gait2354_subject01_walk1.trc")
    y_up = walk.xyz
    truth = np.stack([y_up[..., 0] - 575.0, -y_up[..., 2], y_up[..., 1]], axis=-1)  # Z up
    cal = ring_rig(8, radius=3500.0)
    rng = np.random.default_rng(21)
    rec = LinearEigenReconstructor()
    names = walk.names
    n_frames, n_markers = truth.shape[:2]
    errors, missed, false_rejects, swaps_caught, swaps_that_matter = [], 0, 0, 0, 0
    for f in range(n_frames):
        px = project(cal, truth[f]) + rng.normal(0.0, 0.3, (8, n_markers, 2))
        px[rng.random((8, n_markers)) < 0.15] = np.nan
        clean = np.isfinite(px[:, :, 0])
        swapped = np.zeros((8, n_markers), bool)
        if f % 3 == 0:
            c = rng.integers(8)
            a, b = rng.choice(n_markers, 2, replace=False)
            if clean[c, a] and clean[c, b]:
                if np.linalg.norm(px[c, a] - px[c, b]) > 2 * 3.0:
                    swapped[c, [a, b]] = True
                    swaps_that_matter += 1
                px[c, [a, b]] = px[c, [b, a]]
        out = rec.reconstruct(px, cal, names, index=f)
        good_views = (clean & ~swapped).sum(axis=0)
        ok = out.valid
        missed += int(np.sum(~ok & (good_views >= 3)))
        errors.append(np.linalg.norm(out.xyz[ok] - truth[f][ok], axis=1))
        swaps_caught += int(np.sum(out.rejected.T & swapped))
        false_rejects += int(np.sum(out.rejected.T & ~swapped))
    err = np.concatenate(errors)
    assert len(err) > 0.97 * n_frames * n_markers
    assert np.sqrt(np.mean(err**2)) < 2.0 and np.max(err) < 10.0  # mm: no wrong point
    assert missed == 0
    assert swaps_that_matter > 30 and swaps_caught == 2 * swaps_that_matter
    assert false_rejects < 0.001 * n_frames * n_markers * 8


def test_largest_consensus_wins_and_a_tie_gives_nan() -> None:
    """5 cameras: 3 see marker 0 where it is, 2 see (consistently) another point: the
    3 win. 4 cameras split 2 against 2 between two points: no majority, NaN."""
    xyz = markers(3, seed=13)
    elsewhere = xyz[0] + [200.0, -150.0, 100.0]
    cal5 = ring_rig(5)
    px = project(cal5, xyz)
    px[[3, 4], 0] = project(cal5, elsewhere[None])[[3, 4], 0]
    out = LinearEigenReconstructor().reconstruct(px, cal5, _names(3))
    assert np.max(np.abs(out.xyz - xyz)) < 1e-6
    assert out.rejected[0].tolist() == [False, False, False, True, True]
    cal4 = ring_rig(4)
    px = project(cal4, xyz)
    px[[2, 3], 0] = project(cal4, elsewhere[None])[[2, 3], 0]
    out = LinearEigenReconstructor().reconstruct(px, cal4, _names(3))
    assert not out.valid[0] and out.rejected[0].all()
    assert out.valid[1:].all() and np.max(np.abs(out.xyz[1:] - xyz[1:])) < 1e-6


def test_degenerate_rigs() -> None:
    rec = LinearEigenReconstructor()
    out = rec.reconstruct(np.zeros((0, 3, 2)), Calibration(()), _names(3))
    assert out.xyz.shape == (3, 3) and np.isnan(out.xyz).all() and out.used.shape == (3, 0)
    one = ring_rig(1)
    out = rec.reconstruct(project(one, markers(3)), one, _names(3))
    assert np.isnan(out.xyz).all() and not out.rejected.any()
    three = ring_rig(3)
    out = rec.reconstruct(np.full((3, 3, 2), np.nan), three, _names(3))
    assert np.isnan(out.xyz).all() and np.isnan(out.residual_px).all()

"""The Ceres wand bundle adjustment: its compiled cost against the numpy model,
convergence to the truth, held unknowns, the robust loss and progress/cancel."""

from __future__ import annotations

import numpy as np
import pytest
from calib_synth import random_wand_poses, wand_observations

from openmocap_studio.cameras.rig import SyntheticRig
from openmocap_studio.cameras.scenes import WandScene
from openmocap_studio.pipeline.calibration.base import CalibrationCancelled
from openmocap_studio.pipeline.calibration.bundle_adjustment import (
    WandBundle,
    _observation_kernel,
    _residuals,
    _tangent_basis,
    adjust,
)
from openmocap_studio.pipeline.calibration.geometry import matrix_to_rotvec, rotvec_to_matrix

SPACING = np.array([0.0, 150.0, 500.0])


def _truth(n_cameras: int = 3, n_frames: int = 200, sigma: float = 0.1, seed: int = 0):
    """True bundle in camera 0's frame (the adjustment's world) and its observations."""
    scene = WandScene(seed=1)
    models = SyntheticRig.around(scene, n_cameras).models
    rng = np.random.default_rng(seed)
    b = scene.bounds()
    markers = random_wand_poses(n_frames, rng, SPACING, b.mean(axis=0), 0.5 * (b[1] - b[0]))
    obs = wand_observations(models, markers, sigma, rng)
    R0, t0 = models[0].R, models[0].t
    cams = []
    for m in models:
        R = m.R @ R0.T
        cams.append([m.K[0, 0], *m.K[:2, 2], *m.dist[:2], *matrix_to_rotvec(R), *(m.t - R @ t0)])
    X = markers @ R0.T + t0
    d = X[:, -1] - X[:, 0]
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    centre = X.mean(axis=1)  # spacing offsets from their mean sum to zero
    return WandBundle(np.array(cams), centre, d, SPACING), obs


def _perturbed(truth: WandBundle, seed: int = 1) -> WandBundle:
    rng = np.random.default_rng(seed)
    cams = truth.cameras.copy()
    cams[:, 0] *= 1.1
    cams[:, 3] = 0.0
    cams[1:, 5:8] += rng.normal(0.0, np.radians(1.0), (len(cams) - 1, 3))
    cams[1:, 8:11] += rng.normal(0.0, 30.0, (len(cams) - 1, 3))
    d = truth.directions + rng.normal(0.0, 0.05, truth.directions.shape)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    centres = truth.centres + rng.normal(0.0, 10.0, truth.centres.shape)
    return WandBundle(cams, centres, d, truth.spacing)


def _centre(cam: np.ndarray) -> np.ndarray:
    return -rotvec_to_matrix(cam[5:8]).T @ cam[8:11]


def test_kernel_matches_the_model_and_its_derivatives() -> None:
    """The compiled residual equals _residuals; its analytic Jacobians equal
    central differences of _residuals (the model the old LM differentiated)."""
    kernel = _observation_kernel()
    rng = np.random.default_rng(4)
    truth, _ = _truth()
    d0 = truth.directions[:5]
    u, v = _tangent_basis(d0)
    s = SPACING - SPACING.mean()
    for trial in range(20):
        cam = truth.cameras[trial % 3].copy()
        cam[3:5] = rng.normal(0.0, [0.1, 0.02])
        cam[5:8] += rng.normal(0.0, 0.3, 3) if trial else -cam[5:8]  # trial 0: rvec 0
        fr = np.concatenate([truth.centres[trial % 5], rng.normal(0.0, 0.1, 2)])
        f, k = trial % 5, trial % 3
        target = rng.normal(300.0, 50.0, 2)
        const = np.concatenate([target, [s[k]], d0[f], u[f], v[f]])

        def model(
            cam: np.ndarray, fr: np.ndarray, f: int = f, k: int = k, target: np.ndarray = target
        ) -> np.ndarray:
            frs = np.zeros((5, 5))
            frs[f] = fr
            one = np.array([0])
            return _residuals(
                cam[None], frs, d0, u, v, s, one, np.array([f]), np.array([k]), target[None]
            )[0]

        res, jc, jf = np.zeros(2), np.zeros(22), np.zeros(10)
        kernel(cam, fr, const, res, jc, jf, True)
        assert res == pytest.approx(model(cam, fr), abs=1e-9)
        for block, jac, size in ((cam, jc.reshape(2, 11), 11), (fr, jf.reshape(2, 5), 5)):
            for j in range(size):
                h = 1e-6 * max(1.0, abs(block[j]))
                hi, lo = block.copy(), block.copy()
                hi[j] += h
                lo[j] -= h
                if size == 11:
                    num = (model(hi, fr) - model(lo, fr)) / (2 * h)
                else:
                    num = (model(cam, hi) - model(cam, lo)) / (2 * h)
                assert jac[:, j] == pytest.approx(num, rel=1e-5, abs=1e-5 * max(1, abs(block[j])))


def test_converges_to_the_truth_with_camera_0_held() -> None:
    truth, obs = _truth()
    start = _perturbed(truth)
    rms_seen: list[tuple[int, float]] = []
    bundle, res = adjust(start, obs, max_nfev=50, on_iteration=lambda i, e: rms_seen.append((i, e)))
    assert res.shape == obs.shape
    assert np.array_equal(np.isnan(res), np.isnan(obs))
    assert np.sqrt(np.nanmean(np.sum(res**2, axis=-1))) == pytest.approx(0.1 * np.sqrt(2), rel=0.15)
    assert np.array_equal(bundle.cameras[0, 5:], start.cameras[0, 5:])  # the world frame
    for est, true in zip(bundle.cameras, truth.cameras, strict=True):
        assert np.linalg.norm(_centre(est) - _centre(true)) < 3.0
        assert est[0] == pytest.approx(true[0], rel=0.005)
        assert est[3] == pytest.approx(true[3], abs=0.02)  # k1 (the wand tests' bound)
    assert np.allclose(np.linalg.norm(bundle.directions, axis=1), 1.0)
    lengths = np.linalg.norm(bundle.markers[:, -1] - bundle.markers[:, 0], axis=1)
    assert np.allclose(lengths, SPACING[-1] - SPACING[0])  # exact by construction
    # Iteration 0 is the start; the RMS then falls to the noise.
    assert rms_seen[0][0] == 0 and rms_seen[0][1] > 10 * rms_seen[-1][1]
    assert rms_seen[-1][1] < 0.2


def test_held_intrinsics_and_k2_stay() -> None:
    truth, obs = _truth()
    start = _perturbed(truth)
    start.cameras[:2, :5] = truth.cameras[:2, :5]
    fix = np.array([True, True, False])  # camera 0: every unknown held (a constant block)
    fix_k2 = np.array([True, False, True])
    bundle, _ = adjust(start, obs, fix_intrinsics=fix, fix_k2=fix_k2, max_nfev=50)
    assert np.array_equal(bundle.cameras[:2, :5], start.cameras[:2, :5])
    assert np.array_equal(bundle.cameras[0], start.cameras[0])
    assert np.array_equal(bundle.cameras[fix_k2, 4], start.cameras[fix_k2, 4])
    assert not np.array_equal(bundle.cameras[2, :4], start.cameras[2, :4])
    assert np.linalg.norm(_centre(bundle.cameras[2]) - _centre(truth.cameras[2])) < 3.0


def test_huber_loss_resists_outliers_that_plain_least_squares_follows() -> None:
    truth, obs = _truth()
    clean, _ = adjust(truth, obs, max_nfev=50)
    bad = obs.copy()
    views = np.nonzero(np.isfinite(bad[1, :, 0, 0]))[0][:6]
    bad[1, views, 0] += 40.0  # six 40 px outliers in camera 1
    robust, _ = adjust(truth, bad, max_nfev=50)
    plain, _ = adjust(truth, bad, loss="linear", max_nfev=50)
    # Measured: 1.6 mm (Huber: a linear tail, not a rejection) against 52 mm.
    moved = [
        np.linalg.norm(_centre(b.cameras[1]) - _centre(clean.cameras[1])) for b in (robust, plain)
    ]
    assert moved[0] < 3.0 and moved[1] > 20.0


def test_a_raising_progress_cancels_the_solve() -> None:
    truth, obs = _truth()
    calls: list[int] = []

    def cancel(i: int, _rms: float) -> None:
        calls.append(i)
        if i == 2:
            raise CalibrationCancelled("stop")

    with pytest.raises(CalibrationCancelled):
        adjust(_perturbed(truth), obs, max_nfev=50, on_iteration=cancel)
    assert calls == [0, 1, 2]

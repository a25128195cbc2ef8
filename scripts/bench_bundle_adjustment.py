"""Benchmark: the wand bundle adjustment, Ceres (the studio's) vs the hand-written LM.

The same wand problems go through both solvers: 4 and 8 cameras
(``SyntheticRig.around(WandScene)``: 640x480, f 600 px, k1 -0.1), 600 and 3000
random wand poses (``calib_synth``, the wand tests' generator), σ 0.1 px, and
2 % of the marker observations moved 5–50 px in a random direction (outliers;
``--outliers`` sets the share). Each solver runs the wand calibrator's
bundle-adjustment stage (``WandCalibrator.calibrate``): Huber pass, drop the
observations beyond max(3 px, 5 x RMS), plain least-squares pass, 50
iterations at most each, on every frame two cameras see (the calibrator's
default ``max_frames`` would keep 1200).

Starts: "good" is the calibrator's own initialisation (essential matrices,
focal search) from the samples before the outliers were added; "poor" is that
start with every focal x 1.3 and every camera but 0 turned by N(0, 3°) and
moved by N(0, 100 mm) per axis, the wand poses left where they were.

Printed per case and solver: wall and CPU time (each the best of
``--repeat`` runs, the solvers interleaved; Ceres' problem building included,
numba's first compile not: it is printed apart),
iterations of the two passes, final cost ½Σ‖r‖² px² and RMS over the kept
observations, injected outliers still kept, and the largest camera-centre (mm)
and focal (%) error against the truth (in camera 0's frame, which both hold).

    python scripts/bench_bundle_adjustment.py [--repeat 2] [--quick] [--outliers 0.02]

The hand-written solver lives here only, as the comparison (the studio's
``bundle_adjustment.adjust`` is Ceres since it won this benchmark).
"""

from __future__ import annotations

import argparse
import importlib.util
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from openmocap_studio.cameras.rig import SyntheticRig
from openmocap_studio.cameras.scenes import WandScene
from openmocap_studio.pipeline.calibration.bundle_adjustment import (
    N_CAM,
    N_FRAME,
    WandBundle,
    _directions,
    _residuals,
    _tangent_basis,
)
from openmocap_studio.pipeline.calibration.bundle_adjustment import adjust as ceres_adjust
from openmocap_studio.pipeline.calibration.geometry import rotvec_to_matrix
from openmocap_studio.pipeline.calibration.quality import image_coverage, rms
from openmocap_studio.pipeline.calibration.wand import (
    WandCalibrator,
    WandParams,
    WandSamples,
    outlier_limit,
)

SPACING = np.array([0.0, 150.0, 500.0])
SIGMA_PX = 0.1  # detection noise of the wand tests
OUTLIER_SHARE = 0.02
ROOT = Path(__file__).resolve().parents[1]


def _calib_synth():
    """The wand tests' synthetic generator (tests/pipeline/calibration/calib_synth.py)."""
    path = ROOT / "tests" / "pipeline" / "calibration" / "calib_synth.py"
    spec = importlib.util.spec_from_file_location("calib_synth", path)
    module = importlib.util.module_from_spec(spec)  # type: ignore[arg-type]
    spec.loader.exec_module(module)  # type: ignore[union-attr]
    return module


# --------------------------------------------------------------- hand-written LM
def lm_adjust(
    initial: WandBundle,
    obs: np.ndarray,
    *,
    fix_intrinsics: np.ndarray | None = None,
    fix_k2: np.ndarray | None = None,
    loss: str = "soft_l1",
    f_scale_px: float = 1.0,
    max_nfev: int = 100,
    on_iteration: Callable[[int, float], None] | None = None,
) -> tuple[WandBundle, np.ndarray]:
    """The studio's bundle adjustment before Ceres (same signature and problem as
    ``bundle_adjustment.adjust``): ``obs`` ``(C, F, K, 2)`` px → refined bundle and
    residuals ``(C, F, K, 2)`` px."""
    C, F = obs.shape[:2]
    seen = np.all(np.isfinite(obs), axis=-1)
    cam_idx, frame_idx, k_idx = np.nonzero(seen)
    target = obs[cam_idx, frame_idx, k_idx]
    s = initial.spacing - initial.spacing.mean()
    d0 = initial.directions
    u, v = _tangent_basis(d0)
    free = np.ones((C, N_CAM), bool)
    free[0, 5:] = False
    if fix_intrinsics is not None:
        free[np.asarray(fix_intrinsics, bool), :5] = False
    if fix_k2 is not None:
        free[np.asarray(fix_k2, bool), 4] = False
    cams, fr = _levenberg_marquardt(
        initial.cameras.copy(),
        np.hstack([initial.centres, np.zeros((F, 2))]),
        free,
        lambda cams, fr: _residuals(cams, fr, d0, u, v, s, cam_idx, frame_idx, k_idx, target),
        cam_idx,
        frame_idx,
        huber_px=f_scale_px if loss != "linear" else None,
        max_iter=max_nfev,
        on_iteration=on_iteration,
    )
    r = _residuals(cams, fr, d0, u, v, s, cam_idx, frame_idx, k_idx, target)
    out = np.full(obs.shape, np.nan)
    out[cam_idx, frame_idx, k_idx] = r
    return WandBundle(cams, fr[:, :3], _directions(fr, d0, u, v), initial.spacing), out


def _levenberg_marquardt(
    cams: np.ndarray,
    fr: np.ndarray,
    free: np.ndarray,
    residual_fn: Callable[[np.ndarray, np.ndarray], np.ndarray],
    cam_idx: np.ndarray,
    frame_idx: np.ndarray,
    *,
    huber_px: float | None,
    max_iter: int,
    on_iteration: Callable[[int, float], None] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Levenberg–Marquardt with the Schur complement on the wand-frame blocks.

    Each observation depends on one camera (11 unknowns) and one frame (5), so
    the Jacobian is computed in 16 residual evaluations (all cameras, or all
    frames, perturbed at once: forward differences) and the normal equations
    reduce to a dense ``11 C`` system. Huber weights (IRLS) give the robust loss.
    """
    C, F = len(cams), len(fr)
    n = len(cam_idx)

    def robust(r: np.ndarray) -> tuple[float, np.ndarray]:
        e = np.linalg.norm(r, axis=1)
        if huber_px is None:
            return float(np.sum(e * e)), np.ones(n)
        w = np.where(e <= huber_px, 1.0, huber_px / np.maximum(e, 1e-12))
        rho = np.where(e <= huber_px, e * e, 2.0 * huber_px * e - huber_px**2)
        return float(np.sum(rho)), w

    r = residual_fn(cams, fr)
    cost, w = robust(r)
    lam = 1e-3
    eye_c = np.eye(N_CAM)
    rel = 0.0
    for iteration in range(max_iter):
        Jc = np.zeros((n, 2, N_CAM))
        for j in range(N_CAM):
            if not free[:, j].any():
                continue
            h = 1e-6 * np.maximum(1.0, np.abs(cams[:, j]))
            cp = cams.copy()
            cp[:, j] += h
            Jc[:, :, j] = (residual_fn(cp, fr) - r) / h[cam_idx, None]
        Jc *= free[cam_idx][:, None, :]
        Jf = np.zeros((n, 2, N_FRAME))
        for j in range(N_FRAME):
            h = 1e-6 * np.maximum(1.0, np.abs(fr[:, j]))
            fp = fr.copy()
            fp[:, j] += h
            Jf[:, :, j] = (residual_fn(cams, fp) - r) / h[frame_idx, None]
        sw = np.sqrt(w)[:, None, None]
        Jc, Jf, rw = Jc * sw, Jf * sw, r * sw[:, :, 0]
        U = np.zeros((C, N_CAM, N_CAM))
        np.add.at(U, cam_idx, np.einsum("nij,nik->njk", Jc, Jc))
        V = np.zeros((F, N_FRAME, N_FRAME))
        np.add.at(V, frame_idx, np.einsum("nij,nik->njk", Jf, Jf))
        W = np.zeros((F, C, N_CAM, N_FRAME))
        np.add.at(W, (frame_idx, cam_idx), np.einsum("nij,nik->njk", Jc, Jf))
        gc = np.zeros((C, N_CAM))
        np.add.at(gc, cam_idx, np.einsum("nij,ni->nj", Jc, rw))
        gf = np.zeros((F, N_FRAME))
        np.add.at(gf, frame_idx, np.einsum("nij,ni->nj", Jf, rw))
        U[~free] = 0.0
        U += (~free)[:, :, None] * eye_c  # fixed unknowns: identity rows, zero step
        improved = False
        for _try in range(10):
            Ud = U + lam * (np.einsum("cii->ci", U)[:, :, None] * eye_c + 1e-9 * eye_c)
            Vd = (
                V
                + lam * (np.einsum("fii->fi", V)[:, :, None] * np.eye(N_FRAME))
                + 1e-9 * np.eye(N_FRAME)
            )
            Vinv = np.linalg.inv(Vd)
            Y = np.einsum("fcij,fjk->fcik", W, Vinv)
            S = -np.einsum("fcik,fdlk->cidl", Y, W)
            for c in range(C):
                S[c, :, c, :] += Ud[c]
            rhs = -(gc - np.einsum("fcik,fk->ci", Y, gf))
            rhs[~free] = 0.0
            dc = np.linalg.solve(S.reshape(C * N_CAM, C * N_CAM), rhs.ravel()).reshape(C, N_CAM)
            dc[~free] = 0.0
            df = -np.einsum("fij,fj->fi", Vinv, gf + np.einsum("fcik,ci->fk", W, dc))
            cams_new, fr_new = cams + dc, fr + df
            r_new = residual_fn(cams_new, fr_new)
            cost_new, w_new = robust(r_new)
            if np.isfinite(cost_new) and cost_new < cost:
                improved = True
                rel = (cost - cost_new) / max(cost, 1e-300)
                cams, fr, r, cost, w = cams_new, fr_new, r_new, cost_new, w_new
                lam = max(lam / 3.0, 1e-9)
                break
            lam *= 4.0
        if on_iteration is not None:
            on_iteration(iteration, float(np.sqrt(cost / max(n, 1))))
        if not improved or rel < 1e-10:
            break
    return cams, fr


# --------------------------------------------------------------------- problems
def make_problem(n_cameras: int, n_frames: int, outlier_share: float, seed: int = 0):
    """A wand take with known truth: (true models, samples with outliers, frames
    two cameras see, outlier mask ``(C, F, K)`` over those frames, good start,
    fix_k2 ``(C,)``). The good start is the calibrator's initialisation from the
    samples before the outliers were added (from the samples with them it lands
    0.7–1.5 m and 16–30 % of focal away here: a poor start of its own)."""
    synth = _calib_synth()
    scene = WandScene(seed=1)
    models = SyntheticRig.around(scene, n_cameras).models
    rng = np.random.default_rng(seed)
    b = scene.bounds()
    markers = synth.random_wand_poses(n_frames, rng, SPACING, b.mean(axis=0), 0.5 * (b[1] - b[0]))
    clean = synth.wand_observations(models, markers, SIGMA_PX, rng)
    ids, sizes = [m.id for m in models], [(m.width, m.height) for m in models]
    seen = np.all(np.isfinite(clean), axis=(2, 3))
    frames = np.nonzero(np.sum(seen, axis=0) >= 2)[0]
    start = WandCalibrator()._initialise(WandSamples(clean, ids, sizes, SPACING), seen, frames)
    # Outliers: a share of the marker observations moved 5-50 px in a random direction.
    pts = clean.copy()
    observed = np.nonzero(np.isfinite(pts[..., 0]))
    pick = rng.random(len(observed[0])) < outlier_share
    where = tuple(i[pick] for i in observed)
    angle = rng.uniform(0.0, 2.0 * np.pi, int(pick.sum()))
    shift = rng.uniform(5.0, 50.0, int(pick.sum()))
    pts[where] += shift[:, None] * np.stack([np.cos(angle), np.sin(angle)], axis=1)
    outlier = np.zeros(pts.shape[:3], bool)
    outlier[where] = True
    samples = WandSamples(pts, ids, sizes, SPACING)
    k2_min = WandParams().k2_min_coverage
    fix_k2 = np.array(
        [
            image_coverage(pts[c][seen[c]].reshape(-1, 2), *sizes[c]) < k2_min
            for c in range(n_cameras)
        ]
    )
    return models, samples, frames, outlier[:, frames], start, fix_k2


def poor_start(start: WandBundle, seed: int = 5) -> WandBundle:
    """``start`` with focals x 1.3, cameras 1.. turned N(0, 3°) and moved N(0, 100 mm)."""
    rng = np.random.default_rng(seed)
    cams = start.cameras.copy()
    cams[:, 0] *= 1.3
    cams[1:, 5:8] += rng.normal(0.0, np.radians(3.0), (len(cams) - 1, 3))
    cams[1:, 8:11] += rng.normal(0.0, 100.0, (len(cams) - 1, 3))
    return WandBundle(cams, start.centres.copy(), start.directions.copy(), start.spacing)


def errors(bundle: WandBundle, models: list) -> tuple[float, float]:
    """Largest camera-centre error mm and focal error % against the truth, in
    camera 0's frame (the bundle's world: metric, camera 0 held)."""
    ref = models[0]
    centre, focal = [], []
    for c, true in enumerate(models):
        R = rotvec_to_matrix(bundle.cameras[c, 5:8])
        est = -R.T @ bundle.cameras[c, 8:11]
        centre.append(float(np.linalg.norm(est - (ref.R @ true.center + ref.t))))
        focal.append(100.0 * abs(bundle.cameras[c, 0] / true.K[0, 0] - 1.0))
    return max(centre), max(focal)


def two_passes(
    adjust: Callable, first: int, start: WandBundle, obs: np.ndarray, fix_k2: np.ndarray
):
    """WandCalibrator.calibrate's bundle-adjustment stage: (bundle, residuals
    ``(C, F, K, 2)`` px with NaN where dropped or unseen, iterations per pass).
    ``first``: 1 if the solver reports its first iteration as 0, 0 if its 0 is the
    start (Ceres)."""
    iterations: list[int] = []

    def count(i: int, _rms: float) -> None:
        iterations[-1] = i + first

    iterations.append(0)
    bundle, res = adjust(start, obs, fix_k2=fix_k2, max_nfev=50, on_iteration=count)
    err = np.linalg.norm(res, axis=-1)
    limit = outlier_limit(err, WandParams().outlier_px)
    kept = obs.copy()
    kept[err > limit] = np.nan
    iterations.append(0)
    bundle, res = adjust(
        bundle, kept, fix_k2=fix_k2, loss="linear", max_nfev=50, on_iteration=count
    )
    return bundle, res, iterations


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=2, help="runs per case (best time kept)")
    ap.add_argument("--quick", action="store_true", help="600 frames only")
    ap.add_argument(
        "--outliers", type=float, default=OUTLIER_SHARE, help="share of outlier observations"
    )
    args = ap.parse_args()
    solvers = {"hand LM": (lm_adjust, 1), "Ceres": (ceres_adjust, 0)}
    # numba compiles the Ceres cost kernel once (then loads it from its cache).
    _, samples, frames, _, start, fix_k2 = make_problem(2, 60, 0.0)
    t0 = time.perf_counter()
    ceres_adjust(start, samples.points[:, frames], fix_k2=fix_k2, max_nfev=1)
    print(f"Ceres cost kernel: compiled or loaded in {time.perf_counter() - t0:.2f} s")
    print(
        f"{'cams':>4} {'frames':>6} {'start':>5} {'solver':>8} {'obs':>6} {'time s':>7} "
        f"{'cpu s':>6} {'iter':>6} {'cost px²':>9} {'RMS px':>7} {'outl.':>5} {'centre mm':>9} "
        f"{'focal %':>7}"
    )
    for n_frames in (600,) if args.quick else (600, 3000):
        for n_cameras in (4, 8):
            models, samples, frames, outlier, good, fix_k2 = make_problem(
                n_cameras, n_frames, args.outliers
            )
            obs = samples.points[:, frames]
            n_obs = int(np.sum(np.isfinite(obs[..., 0])))
            for start_name, start in (("good", good), ("poor", poor_start(good))):
                c0, f0 = errors(start, models)
                print(
                    f"{n_cameras:>4} {n_frames:>6} {start_name:>5} {'(start)':>8} {n_obs:>6} "
                    f"{'':>7} {'':>6} {'':>6} {'':>9} {'':>7} {'':>5} {c0:>9.2f} {f0:>7.3f}"
                )
                best: dict[str, float] = {}
                best_cpu: dict[str, float] = {}
                got: dict[str, tuple] = {}
                for _ in range(args.repeat):  # solvers interleaved: the same load for both
                    for name, (adjust, first) in solvers.items():
                        t0, c0 = time.perf_counter(), time.process_time()
                        got[name] = two_passes(adjust, first, start, obs.copy(), fix_k2)
                        dt, dc = time.perf_counter() - t0, time.process_time() - c0
                        best[name] = min(best.get(name, np.inf), dt)
                        best_cpu[name] = min(best_cpu.get(name, np.inf), dc)
                for name, (bundle, res, its) in got.items():
                    e2 = np.sum(res**2, axis=-1)
                    kept = np.isfinite(e2)
                    centre, focal = errors(bundle, models)
                    print(
                        f"{n_cameras:>4} {n_frames:>6} {start_name:>5} {name:>8} "
                        f"{int(kept.sum()):>6} {best[name]:>7.2f} {best_cpu[name]:>6.2f} "
                        f"{its[0]:>3}+{its[1]:<2} "
                        f"{0.5 * float(e2[kept].sum()):>9.3f} {rms(res.reshape(-1, 2)):>7.4f} "
                        f"{int(np.sum(kept & outlier)):>5} {centre:>9.3f} {focal:>7.4f}"
                    )


if __name__ == "__main__":
    main()

"""Differential-evolution self-calibration (the original OpenMoCap method, fixed).

Unknowns, relative to camera 0 (identity pose): the focal length of every camera
(principal point at the image centre, no distortion), and for camera c ≥ 1 a
rotation vector and a translation. The cost of a candidate is the mean
reprojection error (px) of every correspondence after linear triangulation with
that candidate; points behind a camera cost the image diagonal. The population
is evaluated in one vectorised call (``differential_evolution(vectorized=True)``)
and the best individual is polished with ``least_squares``.

Gauge: two views fix the geometry only up to scale, so camera 1's translation
is a unit direction (the cam0–cam1 baseline is the unit); translations of
cameras ≥ 2 are in that unit. The result is ``"unitless"`` unless a reference
distance between two correspondences is given (then mm).

The original overwrote every individual's focal with 500 and returned
individual 0 instead of the best; this returns the polished best and says
whether the data determine the focal at all (two views whose principal axes
nearly intersect do not: the cost is flat along the focal).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.optimize import differential_evolution, least_squares
from scipy.sparse import coo_matrix, csr_matrix

from openmocap_studio.model.calibration import Calibration
from openmocap_studio.model.camera_model import CameraModel
from openmocap_studio.pipeline.calibration.base import (
    CALIBRATORS,
    AbstractCalibrator,
    CalibrationCancelled,
    CalibrationError,
    CalibrationResult,
    CameraQuality,
    ProgressCallback,
    QualityReport,
    report,
)
from openmocap_studio.pipeline.calibration.geometry import (
    matrix_to_rotvec,
    project_points,
    rotvec_to_matrix,
    triangulate_batched,
)
from openmocap_studio.pipeline.calibration.params import DEParams
from openmocap_studio.pipeline.calibration.quality import image_coverage, rms

__all__ = ["Correspondences", "DECalibrator", "DEParams"]

#: A correspondence needs this many cameras to be triangulated.
MIN_VIEWS = 2
#: Fewest usable correspondences (the relative pose has 5 dof per camera, plus focals).
MIN_CORRESPONDENCES = 12


@dataclass(frozen=True)
class Correspondences:
    """The same 3D points seen by C cameras.

    Attributes:
        points: ``(C, N, 2)`` float64 px (as detected), NaN where camera c does
            not see point n. Collected over seconds of a waved labelled marker or
            from several labelled markers of a static scene.
        camera_ids: the C camera ids; camera 0 becomes the world frame.
        sizes: ``(width, height)`` px of each camera.
        names: optional name per point (e.g. labels of a static scene), for references.
    """

    points: np.ndarray
    camera_ids: tuple[str, ...]
    sizes: tuple[tuple[int, int], ...]
    names: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        pts = np.asarray(self.points, np.float64)
        if pts.ndim != 3 or pts.shape[2] != 2:
            raise CalibrationError(f"points must have shape (C, N, 2), got {pts.shape}")
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "camera_ids", tuple(self.camera_ids))
        object.__setattr__(self, "sizes", tuple((int(w), int(h)) for w, h in self.sizes))
        if len(self.camera_ids) != pts.shape[0] or len(self.sizes) != pts.shape[0]:
            raise CalibrationError(
                f"{pts.shape[0]} cameras of points but {len(self.camera_ids)} ids "
                f"and {len(self.sizes)} sizes"
            )


class _Model:
    """Parameter vector ↔ cameras, batched over candidates.

    Layout: focals (1 if shared else C), then camera 1: rvec (3), azimuth,
    elevation of the unit translation; then cameras c ≥ 2: rvec (3), t (3).
    """

    def __init__(self, n_cameras: int, centres: np.ndarray, shared_focal: bool) -> None:
        self.C = n_cameras
        self.centres = centres  # (C, 2) principal points px
        self.nf = 1 if shared_focal else n_cameras
        self.n = self.nf + 5 + 6 * (n_cameras - 2)

    def focal_slice(self) -> slice:
        return slice(0, self.nf)

    def decode(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(S, n)`` → focals ``(S, C)``, R ``(S, C, 3, 3)``, t ``(S, C, 3)``."""
        S = x.shape[0]
        f = np.broadcast_to(x[:, : self.nf], (S, self.C)) if self.nf == 1 else x[:, : self.nf]
        rvec = np.zeros((S, self.C, 3))
        t = np.zeros((S, self.C, 3))
        o = self.nf
        rvec[:, 1] = x[:, o : o + 3]
        az, el = x[:, o + 3], x[:, o + 4]
        t[:, 1] = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=1)
        o += 5
        for c in range(2, self.C):
            rvec[:, c] = x[:, o : o + 3]
            t[:, c] = x[:, o + 3 : o + 6]
            o += 6
        return np.ascontiguousarray(f), rotvec_to_matrix(rvec), t

    def reproject(self, x: np.ndarray, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Candidates ``(S, n)``, observations ``(C, N, 2)`` px → reprojected pixels
        ``(S, C, N, 2)`` and depths ``(S, C, N)`` (NaN where not triangulated)."""
        f, R, t = self.decode(x)
        xn = (obs[None] - self.centres[None, :, None, :]) / f[:, :, None, None]
        poses = np.concatenate([R, t[..., None]], axis=-1)
        X = triangulate_batched(xn, poses)  # (S, N, 3)
        return project_points(X[:, None], R, t, f, np.broadcast_to(self.centres, (*f.shape, 2)))


def _essential_seeds(
    obs: np.ndarray,
    seen: np.ndarray,
    centres: np.ndarray,
    model: _Model,
    lo: np.ndarray,
    hi: np.ndarray,
) -> list[np.ndarray]:
    """Parameter vectors from essential matrices camera 0 ↔ c at a few focals.

    Args:
        obs: ``(C, N, 2)`` px; seen: ``(C, N)`` bool; centres: ``(C, 2)`` px.

    Returns:
        Up to 5 vectors ``(n,)`` within the bounds (none when a camera shares
        fewer than 8 points with camera 0).
    """
    fs = model.focal_slice()
    f_lo, f_hi = float(np.min(lo[fs])), float(np.max(hi[fs]))
    focals = np.geomspace(f_lo, f_hi, 5) if f_hi > 1.05 * f_lo else [np.sqrt(f_lo * f_hi)]
    seeds = []
    for f in focals:
        x = np.zeros(model.n)
        x[fs] = f
        xn = (obs - centres[:, None, :]) / f
        depth_ref = np.full(obs.shape[1], np.nan)
        o = model.nf
        for c in range(1, model.C):
            common = seen[0] & seen[c]
            if common.sum() < 8:
                return seeds
            a, b = xn[0][common], xn[c][common]
            E, mask = cv2.findEssentialMat(
                a, b, np.eye(3), method=cv2.RANSAC, prob=0.999, threshold=2.0 / f
            )
            if E is None or E.shape[0] < 3:
                return seeds
            _, R, t, _ = cv2.recoverPose(E[:3], a, b, np.eye(3), mask=mask)
            t = t.reshape(3) / max(np.linalg.norm(t), 1e-12)
            P = np.stack([np.hstack([np.eye(3), np.zeros((3, 1))]), np.hstack([R, t[:, None]])])
            X = triangulate_batched(np.stack([a, b]), P)
            if c == 1:
                depth_ref[common] = X[:, 2]
                az, el = np.arctan2(t[1], t[0]), np.arcsin(np.clip(t[2], -1.0, 1.0))
                x[o : o + 5] = [*matrix_to_rotvec(R), az, el]
                o += 5
            else:
                both = np.isfinite(depth_ref[common]) & (X[:, 2] > 0)
                scale = (
                    float(np.median(depth_ref[common][both] / X[both, 2])) if both.any() else 1.0
                )
                x[o : o + 6] = [*matrix_to_rotvec(R), *(t * scale)]
                o += 6
        seeds.append(np.clip(x, lo, hi))
    return seeds


@dataclass
class _Bundle:
    """Result of :func:`_bundle`: camera vector, points ``(N, 3)``, cost (half the
    sum of squared px residuals) and the camera block of ``(J^T J)^-1`` (Schur)."""

    x_cam: np.ndarray
    points: np.ndarray
    cost: float
    camera_covariance: np.ndarray


def _bundle(
    model: _Model,
    obs: np.ndarray,
    seen: np.ndarray,
    x_cam: np.ndarray,
    f_lo: np.ndarray,
    f_hi: np.ndarray,
    fixed_focal: np.ndarray | None = None,
    max_nfev: int | None = None,
) -> _Bundle:
    """Bundle adjustment of the DE model: cameras ``x_cam`` and the N points.

    Args:
        obs: ``(C, N, 2)`` px; seen: ``(C, N)`` bool; f_lo, f_hi: focal bounds px.
        fixed_focal: focals to hold fixed (the profile test), else they are free.
    """
    fs = model.focal_slice()
    C, N = seen.shape
    cam_idx, pt_idx = np.nonzero(seen)
    n_obs = len(cam_idx)
    free_f = fixed_focal is None
    nfree = model.n if free_f else model.n - model.nf

    def full(y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        xc = y[:nfree] if free_f else np.concatenate([fixed_focal, y[:nfree]])
        return xc, y[nfree:].reshape(N, 3)

    centres = np.broadcast_to(model.centres, (C, 2))

    def residuals(y: np.ndarray) -> np.ndarray:
        xc, X = full(y)
        f, R, t = (a[0] for a in model.decode(xc[None]))
        proj, _ = project_points(X[None], R, t, f, centres)
        return (proj[cam_idx, pt_idx] - obs[cam_idx, pt_idx]).ravel()

    # Which camera-vector entries each camera's projection depends on.
    owner = np.full(model.n, -1)  # -1: every camera (a shared focal)
    if model.nf > 1:
        owner[: model.nf] = np.arange(C)
    owner[model.nf : model.nf + 5] = 1
    for c in range(2, C):
        o = model.nf + 5 + 6 * (c - 2)
        owner[o : o + 6] = c
    owner = owner if free_f else owner[model.nf :]
    rows, cols = [], []
    for j, who in enumerate(owner):
        hit = np.nonzero((cam_idx == who) | (who == -1))[0]
        rows += [2 * hit, 2 * hit + 1]
        cols += [np.full(2 * len(hit), j)]
    r_pt = np.repeat(np.arange(2 * n_obs), 3)
    c_pt = nfree + 3 * np.repeat(pt_idx, 6) + np.tile(np.arange(3), 2 * n_obs)
    rows_a = np.concatenate([*rows, r_pt])
    cols_a = np.concatenate([*cols, c_pt])
    sparsity = coo_matrix(
        (np.ones(len(rows_a)), (rows_a, cols_a)), shape=(2 * n_obs, nfree + 3 * N)
    ).tocsr()

    # Initial points: triangulated with the starting cameras.
    xc0 = x_cam if free_f else np.concatenate([fixed_focal, x_cam[model.nf :]])
    f, R, t = model.decode(xc0[None])
    xn = (obs[None] - model.centres[None, :, None, :]) / f[:, :, None, None]
    X0 = triangulate_batched(xn, np.concatenate([R, t[..., None]], axis=-1))[0]
    X0 = np.where(np.isfinite(X0), X0, 0.0)
    y0 = np.concatenate([xc0 if free_f else xc0[model.nf :], X0.ravel()])
    lo = np.full(len(y0), -np.inf)
    hi = np.full(len(y0), np.inf)
    if free_f:
        lo[fs], hi[fs] = f_lo, f_hi
        y0[fs] = np.clip(y0[fs], f_lo + 1e-9 * f_lo, f_hi - 1e-9 * f_hi)
    res = least_squares(
        residuals,
        y0,
        jac_sparsity=sparsity,
        bounds=(lo, hi),
        x_scale="jac",
        method="trf",
        tr_solver="lsmr",
        max_nfev=max_nfev,
    )
    xc, X = full(res.x)
    # Camera block of (J^T J)^-1 by the Schur complement over the 3x3 point blocks.
    J = csr_matrix(res.jac)
    Jc, Jp = J[:, :nfree].toarray(), J[:, nfree:]
    U = Jc.T @ Jc
    W = (Jp.T @ Jc).reshape(N, 3, nfree)  # rows: point blocks
    JpTJp = (Jp.T @ Jp).toarray()
    V = np.stack([JpTJp[3 * i : 3 * i + 3, 3 * i : 3 * i + 3] for i in range(N)])
    Vinv = np.linalg.pinv(V)
    S = U - np.einsum("nik,nij,njl->kl", W, Vinv, W)
    cov = np.linalg.pinv(S)
    if not free_f:  # report in the full camera layout (zeros for the fixed focals)
        full_cov = np.zeros((model.n, model.n))
        full_cov[model.nf :, model.nf :] = cov
        cov = full_cov
    return _Bundle(xc, X, float(res.cost), cov)


def _check(obs: Correspondences) -> np.ndarray:
    """Usable columns: correspondences seen by ≥ 2 cameras; CalibrationError if too few."""
    C = obs.points.shape[0]
    if C < 2:
        raise CalibrationError("differential evolution needs at least 2 cameras")
    seen = np.all(np.isfinite(obs.points), axis=2)
    usable = np.sum(seen, axis=0) >= MIN_VIEWS
    if usable.sum() < MIN_CORRESPONDENCES:
        raise CalibrationError(
            f"only {int(usable.sum())} correspondences are seen by two cameras "
            f"(need ≥ {MIN_CORRESPONDENCES}, better ≥ 100): label more markers or wave "
            "the labelled marker longer through the volume both cameras see"
        )
    for c in range(1, C):
        shared = int(np.sum(seen[0] & seen[c]))
        linked = int(np.sum(seen[c] & (np.sum(seen, axis=0) >= 2)))
        if linked < 6:
            raise CalibrationError(
                f"camera {obs.camera_ids[c]} shares only {linked} points with the others "
                f"({shared} with {obs.camera_ids[0]}): show the marker where it and another "
                "camera both see it"
            )
    return usable


class DECalibrator(AbstractCalibrator):
    """``calibrate(Correspondences, progress) -> CalibrationResult`` by differential evolution."""

    Params = DEParams

    def calibrate(
        self, observations: Correspondences, progress: ProgressCallback | None = None
    ) -> CalibrationResult:
        p: DEParams = self.params
        usable = _check(observations)
        obs = observations.points[:, usable]
        C, N = obs.shape[:2]
        centres = np.array([[(w - 1) / 2.0, (h - 1) / 2.0] for w, h in observations.sizes])
        diag = np.array([np.hypot(w, h) for w, h in observations.sizes])
        model = _Model(C, centres, p.shared_focal)
        seen = np.all(np.isfinite(obs), axis=2)  # (C, N)
        n_obs = int(seen.sum())

        def cost(xT: np.ndarray) -> np.ndarray:
            x = np.atleast_2d(xT.T)
            proj, z = model.reproject(x, obs)
            err = np.linalg.norm(proj - obs[None], axis=-1)  # (S, C, N)
            bad = ~(np.isfinite(err) & (z > 0))
            err = np.where(bad, diag[None, :, None], err)
            return np.sum(np.where(seen[None], err, 0.0), axis=(1, 2)) / n_obs

        rot = np.radians(p.max_rotation_deg)
        bounds = [(p.focal_min_px, p.focal_max_px)] * model.nf
        bounds += [(-rot, rot)] * 3 + [(-np.pi, np.pi), (-np.pi / 2, np.pi / 2)]
        for _ in range(2, C):
            bounds += [(-rot, rot)] * 3 + [(-p.translation_range, p.translation_range)] * 3
        lo, hi = np.array(bounds).T

        rng = np.random.default_rng(p.seed)
        # Latin hypercube of exactly `individuals` individuals (scipy's popsize is a multiplier).
        S = p.individuals
        strata = (
            rng.permuted(np.tile(np.arange(S), (model.n, 1)), axis=1).T + rng.random((S, model.n))
        ) / S
        init = lo + strata * (hi - lo)
        if p.essential_seeds:
            seeds = _essential_seeds(obs, seen, centres, model, lo, hi)[: max(1, S // 3)]
            if seeds:
                init[: len(seeds)] = seeds

        history: list[float] = []
        cancelled = False

        def callback(intermediate_result: object) -> bool:
            nonlocal cancelled
            fun = float(intermediate_result.fun)  # type: ignore[attr-defined]
            history.append(fun)
            try:
                report(progress, 0.95 * len(history) / p.generations, fun)
            except CalibrationCancelled:
                cancelled = True
                return True
            return False

        result = differential_evolution(
            cost,
            bounds,
            strategy=p.strategy,
            maxiter=p.generations,
            mutation=p.differential_variation,
            recombination=p.recombination,
            init=init,
            rng=rng,
            polish=False,
            vectorized=True,
            updating="deferred",
            callback=callback,
            tol=1e-10,
            atol=0.0,
        )
        if cancelled:
            raise CalibrationCancelled("differential evolution cancelled")
        x_best = np.asarray(result.x, np.float64)
        de_cost = float(result.fun)

        fs = model.focal_slice()
        if p.polish:
            # Full bundle adjustment (points as unknowns): the maximum-likelihood
            # refinement. The triangulation-based cost alone is biased (it pushed
            # the focal to its upper bound on every test rig).
            if self._focal_given():
                # Bounds this tight mean "the focal is known" (from a chessboard): hold
                # it at their centre, since two views cannot refine it (it would
                # wander to a bound on the noise).
                centre = np.sqrt(lo[fs] * hi[fs])
                x_best = _bundle(model, obs, seen, x_best, lo[fs], hi[fs], fixed_focal=centre).x_cam
            else:
                x_best = _bundle(model, obs, seen, x_best, lo[fs], hi[fs]).x_cam
        report(progress, 0.97, float(cost(x_best[:, None])[0]))

        focal_std, focal_status, profile = self._focal_assessment(model, obs, seen, x_best, lo, hi)
        report(progress, 1.0, float(cost(x_best[:, None])[0]))

        f, R, t = (a[0] for a in model.decode(x_best[None]))
        scale, units = 1.0, "unitless"
        if p.reference is not None:
            scale, units = self._reference_scale(observations, usable, model, x_best, p.reference)
        proj, _ = model.reproject(x_best[None], obs)
        err = np.linalg.norm(proj[0] - obs, axis=-1)  # (C, N)
        cams, qual = [], []
        for c, (cid, (w, h)) in enumerate(
            zip(observations.camera_ids, observations.sizes, strict=True)
        ):
            K = np.array([[f[c], 0.0, centres[c, 0]], [0.0, f[c], centres[c, 1]], [0, 0, 1]])
            cams.append(CameraModel(cid, w, h, K, np.zeros(5), R[c], t[c] * scale))
            qual.append(
                CameraQuality(
                    cid,
                    rms(err[c][seen[c]]),
                    int(seen[c].sum()),
                    image_coverage(obs[c][seen[c]], w, h),
                    float(f[c]),
                    float(focal_std[c]),
                )
            )
        total_rms = rms(err[seen])
        warnings = []
        if focal_status == "not determined":
            warnings.append(
                "the focal length is not determined by these views (the cost is flat along "
                "it): calibrate the focal with a chessboard and give tight focal bounds, "
                "or add a camera whose axis does not cross the others"
            )
        for q in qual:
            if q.coverage < 0.3:
                warnings.append(
                    f"{q.id}: samples cover only {100 * q.coverage:.0f} % of the image: "
                    "move the marker over the whole view"
                )
        quality = QualityReport(
            method=self.name,
            cameras=tuple(qual),
            rms_px=total_rms,
            n_samples=N,
            focal_determined=focal_status != "not determined",
            focal_status=focal_status,
            warnings=tuple(warnings),
            extra={
                "generations": len(history),
                "de_cost_px": de_cost,
                "cost_history": history,
                "focal_profile_chi2": profile,
                "units": units,
            },
        )
        calibration = Calibration(
            tuple(cams), units, rms_reprojection_px=total_rms, method=self.name
        )
        return CalibrationResult(calibration, quality)

    def _focal_given(self) -> bool:
        """Focal bounds within about ±2 tolerances: the user knows the focal."""
        p: DEParams = self.params
        return p.focal_max_px / p.focal_min_px <= 1.0 + 4.0 * p.focal_tolerance

    def _focal_assessment(
        self,
        model: _Model,
        obs: np.ndarray,
        seen: np.ndarray,
        x: np.ndarray,
        lo: np.ndarray,
        hi: np.ndarray,
    ) -> tuple[np.ndarray, str, float]:
        """Focal 1-sigma per camera (px, from the bundle Jacobian), status, and the
        profile chi-square: the cost increase (in noise variances) when every focal
        is forced 10 % off and the rest re-fitted. A flat profile: not determined."""
        p: DEParams = self.params
        fs = model.focal_slice()
        best = _bundle(model, obs, seen, x, lo[fs], hi[fs], max_nfev=3)
        m = 2 * int(seen.sum())
        dof = max(m - len(x) - 3 * obs.shape[1], 1)
        sigma2 = max(2.0 * best.cost / dof, 1e-12)
        std_f = np.sqrt(np.clip(np.diag(best.camera_covariance)[fs] * sigma2, 0.0, None))
        std = np.broadcast_to(std_f, (model.C,)).copy() if model.nf == 1 else std_f
        f0 = best.x_cam[fs]
        if self._focal_given():
            return std, "given by the bounds", float("nan")
        chi2 = float("inf")
        for factor in (0.9, 1.1):
            ff = f0 * factor
            if np.any(ff < lo[fs]) or np.any(ff > hi[fs]):
                continue
            off = _bundle(model, obs, seen, x, lo[fs], hi[fs], fixed_focal=ff, max_nfev=100)
            chi2 = min(chi2, 2.0 * (off.cost - best.cost) / sigma2)
        rel = float(np.max(std_f / f0))
        determined = rel < p.focal_tolerance and chi2 > 9.0
        if not determined:  # the linearised std is meaningless along a flat valley
            std = np.full(model.C, np.inf)
        return std, "determined" if determined else "not determined", chi2

    @staticmethod
    def _reference_scale(
        observations: Correspondences,
        usable: np.ndarray,
        model: _Model,
        x: np.ndarray,
        reference: tuple[int, int, float],
    ) -> tuple[float, str]:
        i, j, mm = int(reference[0]), int(reference[1]), float(reference[2])
        index = np.cumsum(usable) - 1
        n_all = len(usable)
        if not (0 <= i < n_all and 0 <= j < n_all) or i == j or not (usable[i] and usable[j]):
            raise CalibrationError(
                f"reference points {i} and {j} must be two different correspondences "
                "seen by two cameras"
            )
        if mm <= 0:
            raise CalibrationError(f"reference distance must be positive, got {mm}")
        f, R, t = model.decode(x[None])
        obs = observations.points[:, usable][:, [index[i], index[j]]]
        xn = (obs[None] - model.centres[None, :, None, :]) / f[:, :, None, None]
        X = triangulate_batched(xn, np.concatenate([R, t[..., None]], axis=-1))[0]
        return mm / float(np.linalg.norm(X[0] - X[1])), "mm"


CALIBRATORS.register("differential-evolution")(DECalibrator)

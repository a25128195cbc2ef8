"""Sparse bundle adjustment of C cameras and F wand poses.

Unknowns: per camera ``[f, cx, cy, k1, k2, rvec (3), t (3)]`` (camera 0's pose is
held: it is the world frame), per wand frame its centre (3) and a direction
(two tangent coordinates about the initial direction). Markers sit at
``centre + (s_k - mean s) * direction``, so every wand length is exact and
gives the metric scale. Solved by Levenberg–Marquardt with the Schur
complement on the frame blocks and a Huber loss (see :func:`_levenberg_marquardt`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from openmocap_studio.pipeline.calibration.geometry import rotvec_to_matrix

N_CAM = 11  # f, cx, cy, k1, k2, rvec(3), t(3)
N_FRAME = 5  # centre(3), tangent (2)


@dataclass
class WandBundle:
    """Camera parameters ``(C, 11)`` and wand frames: centres ``(F, 3)``, unit
    directions ``(F, 3)``; markers ``(F, K, 3)``."""

    cameras: np.ndarray
    centres: np.ndarray
    directions: np.ndarray
    spacing: np.ndarray

    @property
    def markers(self) -> np.ndarray:
        s = self.spacing - self.spacing.mean()
        return self.centres[:, None, :] + s[None, :, None] * self.directions[:, None, :]


def _tangent_basis(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors ``(F, 3)`` perpendicular to each direction ``d`` ``(F, 3)``."""
    helper = np.where(np.abs(d[:, 0:1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    u = np.cross(d, helper)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return u, np.cross(d, u)


def project_cameras(cams: np.ndarray, X: np.ndarray, cam_idx: np.ndarray) -> np.ndarray:
    """Points ``X`` ``(n, 3)`` through cameras ``cams[cam_idx]`` (11-vectors) → px ``(n, 2)``."""
    p = cams[cam_idx]
    R = rotvec_to_matrix(p[:, 5:8])
    pc = np.einsum("nij,nj->ni", R, X) + p[:, 8:11]
    with np.errstate(divide="ignore", invalid="ignore"):
        xn = pc[:, :2] / pc[:, 2:3]
    r2 = np.sum(xn * xn, axis=1)
    radial = 1.0 + r2 * (p[:, 3] + r2 * p[:, 4])
    return p[:, 0:1] * xn * radial[:, None] + p[:, 1:3]


def adjust(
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
    """Refine ``initial`` on observations.

    Args:
        initial: starting cameras and wand frames.
        obs: ``(C, F, K, 2)`` px, NaN where not seen.
        fix_intrinsics: ``(C,)`` bool, hold that camera's f, c, k (known intrinsics).
        fix_k2: ``(C,)`` bool, hold k2 (samples do not reach the image corners,
            where alone k2 is observable).
        loss, f_scale_px: robust loss of least_squares and its scale px.
        on_iteration: ``on_iteration(iteration, rms px)`` after each accepted step
            (progress, live cost plot; it may raise to cancel).

    Returns:
        The refined bundle and the residuals ``(C, F, K, 2)`` px (NaN where unseen).
    """
    C, F = obs.shape[:2]
    seen = np.all(np.isfinite(obs), axis=-1)
    cam_idx, frame_idx, k_idx = np.nonzero(seen)
    target = obs[cam_idx, frame_idx, k_idx]
    s = initial.spacing - initial.spacing.mean()
    d0 = initial.directions
    u, v = _tangent_basis(d0)

    # Free camera entries: camera 0 keeps its pose (world frame); fixed intrinsics stay.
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
    d = _directions(fr, d0, u, v)
    centres = fr[:, :3]
    out = np.full(obs.shape, np.nan)
    out[cam_idx, frame_idx, k_idx] = r
    return WandBundle(cams, centres, d, initial.spacing), out


def _directions(fr: np.ndarray, d0: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    d = d0 + fr[:, 3:4] * u + fr[:, 4:5] * v
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def _residuals(
    cams: np.ndarray,
    fr: np.ndarray,
    d0: np.ndarray,
    u: np.ndarray,
    v: np.ndarray,
    s: np.ndarray,
    cam_idx: np.ndarray,
    frame_idx: np.ndarray,
    k_idx: np.ndarray,
    target: np.ndarray,
) -> np.ndarray:
    """Reprojection residuals ``(n, 2)`` px of every observation."""
    d = _directions(fr, d0, u, v)
    X = fr[frame_idx, :3] + s[k_idx, None] * d[frame_idx]
    return project_cameras(cams, X, cam_idx) - target


def _levenberg_marquardt(
    cams: np.ndarray,
    fr: np.ndarray,
    free: np.ndarray,
    residual_fn: object,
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
    frames, perturbed at once) and the normal equations reduce to a dense
    ``11 C`` system. Huber weights (IRLS) give the robust loss. scipy's
    ``least_squares(jac_sparsity=..., tr_solver="lsmr")`` had not converged after
    200 evaluations (about a minute) on 4 cameras x 600 frames; this converges in
    a few seconds.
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

    r = residual_fn(cams, fr)  # type: ignore[operator]
    cost, w = robust(r)
    lam = 1e-3
    eye_c = np.eye(N_CAM)
    for iteration in range(max_iter):
        Jc = np.zeros((n, 2, N_CAM))
        for j in range(N_CAM):
            if not free[:, j].any():
                continue
            h = 1e-6 * np.maximum(1.0, np.abs(cams[:, j]))
            cp = cams.copy()
            cp[:, j] += h
            Jc[:, :, j] = (residual_fn(cp, fr) - r) / h[cam_idx, None]  # type: ignore[operator]
        Jc *= free[cam_idx][:, None, :]
        Jf = np.zeros((n, 2, N_FRAME))
        for j in range(N_FRAME):
            h = 1e-6 * np.maximum(1.0, np.abs(fr[:, j]))
            fp = fr.copy()
            fp[:, j] += h
            Jf[:, :, j] = (residual_fn(cams, fp) - r) / h[frame_idx, None]  # type: ignore[operator]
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
            r_new = residual_fn(cams_new, fr_new)  # type: ignore[operator]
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

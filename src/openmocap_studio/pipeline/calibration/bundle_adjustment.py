"""Sparse bundle adjustment of C cameras and F wand poses, solved by Ceres.

Unknowns: per camera ``[f, cx, cy, k1, k2, rvec (3), t (3)]`` (camera 0's pose is
held: it is the world frame), per wand frame its centre (3) and a direction
(two tangent coordinates about the initial direction). Markers sit at
``centre + (s_k - mean s) * direction``, so every wand length is exact and
gives the metric scale. One Ceres residual block per observation (2 px
residuals, a Huber loss on their norm), analytic Jacobians, Levenberg–Marquardt
with the dense Schur complement on the 5-unknown frame blocks.

Ceres (pyceres) replaced a hand-written Schur-complement LM with
finite-difference Jacobians: the same minimum from good and poor starts, in
1.3–2.1x less wall time on 4–8 cameras x 600–3000 frames (docs/calibration.md,
"Bundle adjustment: hand-written LM vs Ceres"; ``scripts/bench_bundle_adjustment.py``
keeps the old solver as the comparison).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import cache

import numpy as np
import pyceres

from openmocap_studio.pipeline.calibration.geometry import rotvec_to_matrix

N_CAM = 11  # f, cx, cy, k1, k2, rvec(3), t(3)
N_FRAME = 5  # centre(3), tangent (2)
#: Ceres stops when an iteration lowers the cost by less than this fraction.
FUNCTION_TOLERANCE = 1e-10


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


def _directions(fr: np.ndarray, d0: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Unit wand directions ``(F, 3)`` of frame unknowns ``fr`` ``(F, 5)``."""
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


@cache
def _observation_kernel() -> Callable[..., None]:
    """The compiled residual and Jacobians of one observation (numba is imported
    on first use: importing it costs about half a second).

    ``kernel(cam (11,), fr (5,), k (12,), res (2,), jc (22,), jf (10,), want_jac)``
    writes ``res`` (px) and, when ``want_jac``, the row-major Jacobians
    d res / d cam ``(2, 11)`` into ``jc`` and d res / d fr ``(2, 5)`` into ``jf``.
    ``k`` holds the observation's constants: target px (2), marker offset along
    the wand mm (1), the frame's initial direction d0 (3) and tangents u (3), v (3).
    The model is :func:`_residuals`' (tested against it and finite differences).
    """
    from numba import njit

    @njit(cache=True, nogil=True, error_model="numpy")
    def kernel(cam, fr, k, res, jc, jf, want_jac):  # pragma: no cover - compiled
        # Direction d = n / |n|, n = d0 + a u + b v; marker X = centre + s d.
        n0 = k[3] + fr[3] * k[6] + fr[4] * k[9]
        n1 = k[4] + fr[3] * k[7] + fr[4] * k[10]
        n2 = k[5] + fr[3] * k[8] + fr[4] * k[11]
        nn = np.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
        d0, d1, d2 = n0 / nn, n1 / nn, n2 / nn
        s = k[2]
        X0, X1, X2 = fr[0] + s * d0, fr[1] + s * d1, fr[2] + s * d2
        # Rodrigues R = I + a W + b W^2 (W = [w]x, series near 0 as rotvec_to_matrix);
        # c belongs to the left Jacobian below.
        w0, w1, w2 = cam[5], cam[6], cam[7]
        th2 = w0 * w0 + w1 * w1 + w2 * w2
        if th2 < 1e-12:
            a, b, c = 1.0 - th2 / 6.0, 0.5 - th2 / 24.0, 1.0 / 6.0 - th2 / 120.0
        else:
            th = np.sqrt(th2)
            a = np.sin(th) / th
            b = (1.0 - np.cos(th)) / th2
            c = (th - np.sin(th)) / (th2 * th)
        R00 = 1.0 - b * (w1 * w1 + w2 * w2)
        R11 = 1.0 - b * (w0 * w0 + w2 * w2)
        R22 = 1.0 - b * (w0 * w0 + w1 * w1)
        R01, R10 = -a * w2 + b * w0 * w1, a * w2 + b * w0 * w1
        R02, R20 = a * w1 + b * w0 * w2, -a * w1 + b * w0 * w2
        R12, R21 = -a * w0 + b * w1 * w2, a * w0 + b * w1 * w2
        q0 = R00 * X0 + R01 * X1 + R02 * X2
        q1 = R10 * X0 + R11 * X1 + R12 * X2
        q2 = R20 * X0 + R21 * X1 + R22 * X2
        iz = 1.0 / (q2 + cam[10])
        x, y = (q0 + cam[8]) * iz, (q1 + cam[9]) * iz
        r2 = x * x + y * y
        f, k1, k2 = cam[0], cam[3], cam[4]
        rad = 1.0 + r2 * (k1 + r2 * k2)
        res[0] = f * x * rad + cam[1] - k[0]
        res[1] = f * y * rad + cam[2] - k[1]
        if not want_jac:
            return
        # B = d px / d(camera-frame point) (2x3): the lens, then the perspective division.
        g = 2.0 * (k1 + 2.0 * k2 * r2)
        A00, A01 = f * (rad + x * g * x), f * x * g * y
        A10, A11 = f * y * g * x, f * (rad + y * g * y)
        B00, B01, B02 = A00 * iz, A01 * iz, -(A00 * x + A01 * y) * iz
        B10, B11, B12 = A10 * iz, A11 * iz, -(A10 * x + A11 * y) * iz
        jc[0], jc[11] = x * rad, y * rad
        jc[1], jc[12], jc[2], jc[13] = 1.0, 0.0, 0.0, 1.0
        jc[3], jc[14] = f * x * r2, f * y * r2
        jc[4], jc[15] = f * x * r2 * r2, f * y * r2 * r2
        # d(R X)/dw = -[R X]x J_l(w), J_l = I + b W + c W^2 (SO(3) left Jacobian).
        J00 = 1.0 - c * (w1 * w1 + w2 * w2)
        J11 = 1.0 - c * (w0 * w0 + w2 * w2)
        J22 = 1.0 - c * (w0 * w0 + w1 * w1)
        J01, J10 = -b * w2 + c * w0 * w1, b * w2 + c * w0 * w1
        J02, J20 = b * w1 + c * w0 * w2, -b * w1 + c * w0 * w2
        J12, J21 = -b * w0 + c * w1 * w2, b * w0 + c * w1 * w2
        M00, M01, M02 = q2 * J10 - q1 * J20, q2 * J11 - q1 * J21, q2 * J12 - q1 * J22
        M10, M11, M12 = q0 * J20 - q2 * J00, q0 * J21 - q2 * J01, q0 * J22 - q2 * J02
        M20, M21, M22 = q1 * J00 - q0 * J10, q1 * J01 - q0 * J11, q1 * J02 - q0 * J12
        jc[5] = B00 * M00 + B01 * M10 + B02 * M20
        jc[6] = B00 * M01 + B01 * M11 + B02 * M21
        jc[7] = B00 * M02 + B01 * M12 + B02 * M22
        jc[16] = B10 * M00 + B11 * M10 + B12 * M20
        jc[17] = B10 * M01 + B11 * M11 + B12 * M21
        jc[18] = B10 * M02 + B11 * M12 + B12 * M22
        jc[8], jc[9], jc[10] = B00, B01, B02
        jc[19], jc[20], jc[21] = B10, B11, B12
        # C = B R = d px / d X; dX/d(a, b) = s (I - d d^T) (u, v) / |n|.
        C00 = B00 * R00 + B01 * R10 + B02 * R20
        C01 = B00 * R01 + B01 * R11 + B02 * R21
        C02 = B00 * R02 + B01 * R12 + B02 * R22
        C10 = B10 * R00 + B11 * R10 + B12 * R20
        C11 = B10 * R01 + B11 * R11 + B12 * R21
        C12 = B10 * R02 + B11 * R12 + B12 * R22
        jf[0], jf[1], jf[2] = C00, C01, C02
        jf[5], jf[6], jf[7] = C10, C11, C12
        for j in range(2):
            o = 6 + 3 * j
            dt = d0 * k[o] + d1 * k[o + 1] + d2 * k[o + 2]
            e0 = s * (k[o] - d0 * dt) / nn
            e1 = s * (k[o + 1] - d1 * dt) / nn
            e2 = s * (k[o + 2] - d2 * dt) / nn
            jf[3 + j] = C00 * e0 + C01 * e1 + C02 * e2
            jf[8 + j] = C10 * e0 + C11 * e1 + C12 * e2

    return kernel


_NO_JACOBIAN = np.zeros(0)


class _ObservationCost(pyceres.CostFunction):
    """One marker seen by one camera: 2 residuals px, blocks camera (11) and frame (5).

    pyceres offers no autodiff and no batched cost to Python, so every block is
    one Python call into the compiled kernel: about 3.5 µs per block and
    evaluation, ~1 µs of it numba's dispatch and the kernel, the rest pyceres'
    call into Python.

    pyceres 2.6 reads the Jacobian pointers on a cost's first call, so that
    call must ask for Jacobians (``pyceres.solve``'s first evaluation does;
    ``Problem.evaluate_residuals`` before a solve would crash). A constant
    block's Jacobian arrives as a scratch array, not None: written, ignored.
    """

    def __init__(self, kernel: Callable[..., None], constants: np.ndarray) -> None:
        super().__init__()
        self.set_num_residuals(2)
        self.set_parameter_block_sizes([N_CAM, N_FRAME])
        self._kernel = kernel
        self._k = constants

    def Evaluate(  # Ceres' name
        self,
        parameters: list[np.ndarray],
        residuals: np.ndarray,
        jacobians: list[np.ndarray] | None,
    ) -> bool:
        if jacobians is None:
            self._kernel(
                parameters[0], parameters[1], self._k, residuals, _NO_JACOBIAN, _NO_JACOBIAN, False
            )
        else:
            self._kernel(
                parameters[0], parameters[1], self._k, residuals, jacobians[0], jacobians[1], True
            )
        return True


class _Progress(pyceres.IterationCallback):
    """``on_iteration(iteration, rms px)`` after each Ceres iteration; an exception
    it raises (a cancel) aborts the solve and is raised again after it (none may
    cross the C++ solver)."""

    def __init__(self, on_iteration: Callable[[int, float], None], n: int) -> None:
        super().__init__()
        self._on_iteration = on_iteration
        self._n = max(n, 1)
        self.error: BaseException | None = None

    def __call__(self, summary: pyceres.IterationSummary) -> pyceres.CallbackReturnType:
        try:
            # Ceres' cost is half the sum of the (robust) squared residuals.
            self._on_iteration(summary.iteration, float(np.sqrt(2.0 * summary.cost / self._n)))
        except BaseException as exc:  # re-raised after the solve
            self.error = exc
            return pyceres.CallbackReturnType.SOLVER_ABORT
        return pyceres.CallbackReturnType.SOLVER_CONTINUE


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
        loss, f_scale_px: ``"linear"`` is plain least squares; any other value
            a Huber loss on each observation's 2-D residual norm, quadratic up to
            ``f_scale_px`` px and linear beyond.
        max_nfev: most Levenberg–Marquardt iterations.
        on_iteration: ``on_iteration(iteration, rms px)`` after each iteration
            (0 is the start; progress, live cost plot; it may raise to cancel).

    Returns:
        The refined bundle and the residuals ``(C, F, K, 2)`` px (NaN where unseen).
    """
    C = obs.shape[0]
    seen = np.all(np.isfinite(obs), axis=-1)
    cam_idx, frame_idx, k_idx = np.nonzero(seen)
    n = len(cam_idx)
    target = obs[cam_idx, frame_idx, k_idx]
    s = initial.spacing - initial.spacing.mean()
    d0 = initial.directions
    u, v = _tangent_basis(d0)
    # Ceres keeps pointers into these arrays: one per block, alive until the end.
    cams = [np.array(c, np.float64) for c in initial.cameras]
    frames = [np.concatenate([c, [0.0, 0.0]]) for c in np.asarray(initial.centres, np.float64)]
    if n:
        kernel = _observation_kernel()
        constants = np.hstack([target, s[k_idx, None], d0[frame_idx], u[frame_idx], v[frame_idx]])
        problem = pyceres.Problem()
        # The problem does not own its loss and manifolds: `held` keeps them alive.
        robust = None if loss == "linear" else pyceres.HuberLoss(float(f_scale_px))
        held: list[object] = [robust]
        for i in range(n):
            problem.add_residual_block(
                _ObservationCost(kernel, constants[i]),
                robust,
                [cams[cam_idx[i]], frames[frame_idx[i]]],
            )
        # Held unknowns: camera 0's pose (the world frame), known intrinsics, k2.
        free = np.ones((C, N_CAM), bool)
        free[0, 5:] = False
        if fix_intrinsics is not None:
            free[np.asarray(fix_intrinsics, bool), :5] = False
        if fix_k2 is not None:
            free[np.asarray(fix_k2, bool), 4] = False
        for c in range(C):
            if not problem.has_parameter_block(cams[c]) or free[c].all():
                continue
            if not free[c].any():
                problem.set_parameter_block_constant(cams[c])
            else:
                manifold = pyceres.SubsetManifold(N_CAM, np.nonzero(~free[c])[0].tolist())
                held.append(manifold)
                problem.set_manifold(cams[c], manifold)
        options = pyceres.SolverOptions()
        options.linear_solver_type = pyceres.LinearSolverType.DENSE_SCHUR
        options.max_num_iterations = int(max_nfev)
        options.function_tolerance = FUNCTION_TOLERANCE
        # Every cost is a Python call under the interpreter lock: a second thread
        # only contends for it (measured 4x slower on 8 cameras x 3000 frames).
        options.num_threads = 1
        options.logging_type = pyceres.LoggingType.SILENT
        progress = None if on_iteration is None else _Progress(on_iteration, n)
        if progress is not None:
            options.callbacks = [progress]
        summary = pyceres.SolverSummary()
        pyceres.solve(options, problem, summary)
        if progress is not None and progress.error is not None:
            raise progress.error
    cams_out = np.stack(cams)
    fr = np.stack(frames)
    r = _residuals(cams_out, fr, d0, u, v, s, cam_idx, frame_idx, k_idx, target)
    out = np.full(obs.shape, np.nan)
    out[cam_idx, frame_idx, k_idx] = r
    return WandBundle(cams_out, fr[:, :3], _directions(fr, d0, u, v), initial.spacing), out

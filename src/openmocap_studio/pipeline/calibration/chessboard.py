"""Chessboard intrinsics of one camera (OpenCV findChessboardCorners + cornerSubPix +
calibrateCamera).

The result is a calibration file (spec §2) with one camera at the identity pose
(``R = I``, ``t = 0``, units mm): K and dist are what matter; the wand
calibration can start from (or hold) them.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from openmocap_studio.model.calibration import Calibration
from openmocap_studio.model.camera_model import CameraModel
from openmocap_studio.pipeline.calibration.base import (
    CALIBRATORS,
    AbstractCalibrator,
    CalibrationError,
    CalibrationResult,
    CameraQuality,
    ProgressCallback,
    QualityReport,
    report,
)
from openmocap_studio.pipeline.calibration.params import ChessboardParams, parse_inner
from openmocap_studio.pipeline.calibration.quality import image_coverage

__all__ = ["ChessboardCalibrator", "ChessboardParams", "find_corners", "parse_inner"]

#: Fewest boards with corners found for a trustworthy calibration.
MIN_VIEWS = 3


def find_corners(image: np.ndarray, inner: tuple[int, int]) -> np.ndarray | None:
    """``(H, W)`` uint8 (or BGR) image → ``(P, 2)`` px sub-pixel corners, or None."""
    gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    found, corners = cv2.findChessboardCorners(gray, inner, flags=flags)
    if not found:
        return None
    criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_MAX_ITER, 40, 1e-3)
    corners = cv2.cornerSubPix(gray, corners, (5, 5), (-1, -1), criteria)
    return corners.reshape(-1, 2).astype(np.float64)


class ChessboardCalibrator(AbstractCalibrator):
    """``calibrate(images, progress) -> CalibrationResult``; ``images``: a sequence of
    ``(H, W)`` uint8 (or BGR) arrays of one camera. ``quality.extra["found"]`` lists
    which images had the board, ``["per_view_rms_px"]`` the error of each view."""

    Params = ChessboardParams

    def calibrate(
        self, observations: Sequence[np.ndarray], progress: ProgressCallback | None = None
    ) -> CalibrationResult:
        p: ChessboardParams = self.params
        images = list(observations)
        if not images:
            raise CalibrationError("no chessboard images given")
        h, w = images[0].shape[:2]
        cols, rows = p.inner
        board = np.zeros((cols * rows, 3), np.float32)
        board[:, :2] = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2) * p.square_mm
        found, img_pts = [], []
        for i, img in enumerate(images):
            if img.shape[:2] != (h, w):
                raise CalibrationError(
                    f"image {i} is {img.shape[1]}x{img.shape[0]}, the first is {w}x{h}"
                )
            corners = find_corners(img, p.inner)
            found.append(corners is not None)
            if corners is not None:
                img_pts.append(corners.astype(np.float32))
            report(progress, 0.8 * (i + 1) / len(images), float("nan"))
        if len(img_pts) < MIN_VIEWS:
            raise CalibrationError(
                f"the {cols}x{rows} inner-corner board was found in {len(img_pts)} of "
                f"{len(images)} images (need ≥ {MIN_VIEWS}): check --inner, and show the "
                "whole board, flat and well lit, at several angles"
            )
        rms_px, K, dist, rvecs, tvecs = cv2.calibrateCamera(
            [board] * len(img_pts), img_pts, (w, h), None, None
        )
        per_view = []
        for pts, rv, tv in zip(img_pts, rvecs, tvecs, strict=True):
            proj, _ = cv2.projectPoints(board, rv, tv, K, dist)
            e = np.linalg.norm(proj.reshape(-1, 2) - pts, axis=1)
            per_view.append(float(np.sqrt(np.mean(e * e))))
        report(progress, 1.0, float(rms_px))
        dist5 = np.zeros(5)
        d = np.asarray(dist, np.float64).reshape(-1)[:5]
        dist5[: len(d)] = d
        cam = CameraModel(p.camera_id, w, h, K, dist5)
        coverage = image_coverage(np.concatenate(img_pts), w, h)
        warnings = []
        if coverage < 0.5:
            warnings.append(
                f"the board covered {100 * coverage:.0f} % of the image: show it near the "
                "edges and corners too, or the distortion there is a guess"
            )
        quality = QualityReport(
            method=self.name,
            cameras=(
                CameraQuality(
                    p.camera_id, float(rms_px), len(img_pts) * len(board), coverage, float(K[0, 0])
                ),
            ),
            rms_px=float(rms_px),
            n_samples=len(img_pts),
            focal_determined=True,
            focal_status="determined",
            warnings=tuple(warnings),
            extra={"found": found, "per_view_rms_px": per_view},
        )
        calibration = Calibration((cam,), "mm", rms_reprojection_px=float(rms_px), method=self.name)
        return CalibrationResult(calibration, quality)


CALIBRATORS.register("chessboard")(ChessboardCalibrator)

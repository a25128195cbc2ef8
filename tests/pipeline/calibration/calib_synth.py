"""Synthetic cameras and observations with known truth for the calibration tests."""

from __future__ import annotations

import numpy as np

from openmocap_studio.cameras.rig import SyntheticRig
from openmocap_studio.cameras.scenes import LFrameScene, WandScene
from openmocap_studio.model.camera_model import CameraModel
from openmocap_studio.pipeline.calibration.wand import WandSamples

#: The spec's wand, mm.
SPACING = np.array([0.0, 150.0, 500.0])


def ring_cameras(
    angles_deg: list[float],
    *,
    focal_px: float = 800.0,
    radius_mm: float = 2500.0,
    height_mm: float = 1500.0,
    target: tuple[float, float, float] = (0.0, 0.0, 800.0),
    dist: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0),
    width: int = 640,
    height: int = 480,
) -> list[CameraModel]:
    """Cameras on a circle around the Z axis at the given azimuths, looking at ``target``."""
    cams = []
    for i, a in enumerate(np.radians(angles_deg)):
        eye = np.array([radius_mm * np.sin(a), -radius_mm * np.cos(a), height_mm + 100.0 * (i % 2)])
        cams.append(
            CameraModel.look_at(
                f"cam{i}",
                eye,
                np.array(target),
                focal_px=focal_px,
                width=width,
                height=height,
                dist=np.array(dist),
            )
        )
    return cams


def project_noisy(
    cams: list[CameraModel], points: np.ndarray, sigma_px: float, rng: np.random.Generator
) -> np.ndarray:
    """``(N, 3)`` world points → ``(C, N, 2)`` px with Gaussian noise, NaN outside an image."""
    out = []
    for cam in cams:
        px = cam.project(points) + rng.normal(0.0, sigma_px, (len(points), 2))
        px[~cam.in_image(px)] = np.nan
        out.append(px)
    return np.stack(out)


def random_wand_poses(
    n: int,
    rng: np.random.Generator,
    spacing: np.ndarray,
    centre: np.ndarray,
    half_size: np.ndarray,
) -> np.ndarray:
    """``(n, K, 3)`` mm markers of a wand at random positions in a box and random
    directions (a wave sampled at random instants)."""
    mid = centre + rng.uniform(-1.0, 1.0, (n, 3)) * half_size
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    offsets = spacing - 0.5 * (spacing[0] + spacing[-1])
    return mid[:, None, :] + offsets[None, :, None] * d[:, None, :]


def wand_observations(
    models: list[CameraModel], markers: np.ndarray, sigma_px: float, rng: np.random.Generator
) -> np.ndarray:
    """Markers ``(F, K, 3)`` → ``(C, F, K, 2)`` px with noise; NaN where any marker
    of the wand leaves the image (the detector would reject that view)."""
    F, K, _ = markers.shape
    out = np.full((len(models), F, K, 2), np.nan)
    for c, m in enumerate(models):
        px = m.project(markers.reshape(-1, 3)).reshape(F, K, 2)
        ok = np.all(m.in_image(px.reshape(-1, 2), 8.0).reshape(F, K), axis=1)
        out[c, ok] = px[ok] + rng.normal(0.0, sigma_px, (int(ok.sum()), K, 2))
    return out


def synthetic_wand_rig(
    n_cameras: int, n_frames: int, sigma: float, seed: int = 0
) -> tuple[SyntheticRig, WandSamples, np.random.Generator]:
    """A rig framed around the default wand wave and ``n_frames`` wand samples in
    its views (noise ``sigma`` px); the generator goes on for more noise."""
    scene = WandScene(seed=1)
    rig = SyntheticRig.around(scene, n_cameras)
    models = rig.models
    rng = np.random.default_rng(seed)
    b = scene.bounds()
    markers = random_wand_poses(n_frames, rng, SPACING, b.mean(axis=0), 0.5 * (b[1] - b[0]))
    pts = wand_observations(models, markers, sigma, rng)
    samples = WandSamples(
        pts, [m.id for m in models], [(m.width, m.height) for m in models], SPACING
    )
    return rig, samples, rng


def synthetic_lframe_views(
    rig: SyntheticRig, rng: np.random.Generator, sigma: float
) -> list[np.ndarray]:
    """Per camera the L-frame at the origin seen for 50 frames, averaged (a static
    take), ``(3, 2)`` px in an order other than the layout's."""
    lframe = LFrameScene().positions_at(0.0)
    views = []
    for m in rig.models:
        px = m.project(lframe)
        views.append(
            np.mean([px + rng.normal(0.0, sigma, px.shape) for _ in range(50)], axis=0)[::-1]
        )
    return views

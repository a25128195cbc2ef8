"""A rig of synthetic cameras around a capture volume: the studio's demo hardware."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from openmocap_studio.cameras.scenes import Scene, _box_corners, _v
from openmocap_studio.cameras.synthetic import (
    PacingClock,
    SyntheticCamera,
    _monotonic_radius,
    project_markers,
)
from openmocap_studio.errors import InputError
from openmocap_studio.model.calibration import Calibration
from openmocap_studio.model.camera_model import CameraModel

#: Disk radii (px) the original detector defaults see reliably: at least ~20 px of
#: pixels >= 230 (min area 15.4 px at 640x480) and at most ~1000 (max 1229 px),
#: with the soft edge of synthetic.EDGE_SIGMA_PX.
MIN_DISK_RADIUS_PX = 3.2
MAX_DISK_RADIUS_PX = 18.0
#: Default marker radius for a rig built around bare bounds.
DEFAULT_MARKER_RADIUS_MM = 20.0
#: Camera elevations above the volume centre, alternating (degrees): a rig whose
#: centres are not coplanar with the target calibrates better, and L-frames on the
#: floor are never seen edge-on.
ELEVATIONS_DEG = (16.0, 6.0)


class SyntheticRig:
    """Cameras with a known (true) calibration, filming a scene.

    Build one with :meth:`around`; ``calibration`` is the ground truth (mm),
    :meth:`cameras` makes the :class:`SyntheticCamera` objects.
    """

    def __init__(
        self,
        calibration: Calibration,
        scene: Scene | None = None,
        *,
        marker_radius_mm: float | None = None,
        distance_mm: float | None = None,
    ) -> None:
        self._calibration = calibration
        self.scene = scene
        #: the marker radius the rig was framed for (mm), if known
        self.marker_radius_mm = marker_radius_mm
        #: horizontal distance of the cameras from the volume centre (mm), if known
        self.distance_mm = distance_mm

    @property
    def calibration(self) -> Calibration:
        """The true calibration (units mm): K, dist ``[k1, k2, 0, 0, 0]``, R, t."""
        return self._calibration

    @property
    def models(self) -> list[CameraModel]:
        return list(self._calibration.cameras)

    def __len__(self) -> int:
        return len(self._calibration)

    @classmethod
    def around(
        cls,
        scene_or_bounds: Scene | np.ndarray | Sequence[Sequence[float]],
        n_cameras: int = 4,
        *,
        width: int = 640,
        height: int = 480,
        focal_px: float = 600.0,
        k1: float = -0.1,
        k2: float = 0.0,
        height_mm: float | None = None,
        distance_mm: float | None = None,
        seed: int = 0,
        jitter: float = 1.0,
        margin_px: float = 12.0,
        marker_radius_mm: float | None = None,
    ) -> SyntheticRig:
        """``n_cameras`` cameras evenly on a circle round the volume centre, all
        looking at it.

        Args:
            scene_or_bounds: a :class:`Scene` (framed by its :meth:`Scene.hull_points`)
                or ``(2, 3)`` mm min/max corners of the volume.
            width, height, focal_px, k1, k2: every camera's image size px, focal
                length px (principal point at the image centre) and radial
                distortion.
            height_mm: camera heights (z, mm), alternating ±4 % of the distance
                around it; None: cameras look down from elevations alternating
                between :data:`ELEVATIONS_DEG`.
            distance_mm: horizontal distance from the volume centre; None: the
                smallest distance at which the whole volume (plus the marker
                radius and ``margin_px``) is inside every image, and the nearest
                marker still below :data:`MAX_DISK_RADIUS_PX`. The rotation of the
                circle is chosen to make that distance smallest.
            seed, jitter: small random perturbations of each camera's azimuth
                (±8 % of the spacing), height (±3 % of the distance) and aim point
                (±2 % of the distance), scaled by ``jitter`` (0: a perfectly
                symmetric rig), so a rig is never degenerate.
            marker_radius_mm: None: the scene's, or :data:`DEFAULT_MARKER_RADIUS_MM`.

        Raises InputError for a bad count, size or a volume that cannot be framed.
        """
        if isinstance(n_cameras, bool) or int(n_cameras) != n_cameras or n_cameras < 1:
            raise InputError(f"need at least 1 camera, got {n_cameras!r}", "n_cameras")
        n_cameras = int(n_cameras)
        if width < 2 or height < 2 or not focal_px > 0:
            raise InputError(f"bad camera: {width}x{height} px, focal {focal_px} px", "rig")
        scene = scene_or_bounds if isinstance(scene_or_bounds, Scene) else None
        if scene is not None:
            hull = np.asarray(scene.hull_points(), np.float64)
            bounds = scene.bounds()
        else:
            bounds = np.asarray(scene_or_bounds, np.float64)
            if (
                bounds.shape != (2, 3)
                or not np.all(np.isfinite(bounds))
                or np.any(bounds[1] < bounds[0])
            ):
                raise InputError(
                    "bounds must be [[xmin, ymin, zmin], [xmax, ymax, zmax]] mm", "rig"
                )
            hull = _box_corners(bounds)
        radius_mm = (
            float(marker_radius_mm)
            if marker_radius_mm is not None
            else scene.marker_radius_mm
            if scene is not None
            else DEFAULT_MARKER_RADIUS_MM
        )
        target = 0.5 * (bounds[0] + bounds[1])
        dist = np.array([k1, k2, 0.0, 0.0, 0.0])
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x51C]))
        step = 2.0 * math.pi / n_cameras
        jit = float(jitter)
        d_azimuth = jit * 0.08 * step * rng.uniform(-1.0, 1.0, n_cameras)
        d_height = jit * 0.03 * rng.uniform(-1.0, 1.0, n_cameras)
        d_target = jit * 0.02 * rng.uniform(-1.0, 1.0, (n_cameras, 3))

        def build(distance: float, phase: float) -> list[CameraModel]:
            models = []
            for i in range(n_cameras):
                azimuth = phase + i * step + d_azimuth[i]
                if height_mm is None:
                    elevation = math.radians(ELEVATIONS_DEG[i % len(ELEVATIONS_DEG)])
                    z = target[2] + distance * (math.tan(elevation) + d_height[i])
                else:
                    z = height_mm + distance * ((0.04 if i % 2 == 0 else -0.04) + d_height[i])
                eye = target + _v(distance * math.cos(azimuth), distance * math.sin(azimuth), 0.0)
                eye[2] = z
                models.append(
                    CameraModel.look_at(
                        f"cam{i}",
                        eye,
                        target + distance * d_target[i],
                        focal_px=focal_px,
                        width=width,
                        height=height,
                        dist=dist,
                    )
                )
            return models

        def fits(models: list[CameraModel]) -> bool:
            for model in models:
                pc = model.to_camera(hull)
                depth = pc[:, 2]
                if np.any(depth <= radius_mm):
                    return False
                if np.any(np.hypot(pc[:, 0], pc[:, 1]) / depth >= _monotonic_radius(model.dist)):
                    return False
                if np.min(depth) < focal_px * radius_mm / MAX_DISK_RADIUS_PX:
                    return False
                px = model.project(hull)
                margin = margin_px + focal_px * radius_mm / depth
                if not (
                    np.all(px[:, 0] - margin >= -0.5)
                    and np.all(px[:, 0] + margin <= width - 0.5)
                    and np.all(px[:, 1] - margin >= -0.5)
                    and np.all(px[:, 1] + margin <= height - 0.5)
                ):
                    return False
            return True

        def smallest_distance(phase: float, iterations: int) -> float:
            size = float(np.max(np.ptp(hull, axis=0))) + 2.0 * radius_mm
            lo, hi = 0.0, max(size, 1.0)
            while not fits(build(hi, phase)):
                hi *= 2.0
                if hi > 1e3 * max(size, 1.0):
                    raise InputError("the volume cannot be framed by these cameras", "rig")
            for _ in range(iterations):  # bisection: relative precision 2**-iterations
                mid = 0.5 * (lo + hi)
                if fits(build(mid, phase)):
                    hi = mid
                else:
                    lo = mid
            return hi

        if distance_mm is not None:
            if not distance_mm > 0:
                raise InputError(f"distance must be positive, got {distance_mm}", "distance_mm")
            phase = -0.5 * math.pi  # cam0 on the -Y side, looking along +Y
            distance = float(distance_mm)
        else:
            # Coarse search of the circle's rotation, then a fine distance for the best.
            phases = -0.5 * math.pi + step * np.arange(8) / 8.0
            coarse = [smallest_distance(p, 12) for p in phases]
            phase = float(phases[int(np.argmin(coarse))])
            distance = smallest_distance(phase, 30) * 1.001
        models = build(distance, phase)
        calibration = Calibration(tuple(models), "mm", method="synthetic (ground truth)")
        return cls(calibration, scene, marker_radius_mm=radius_mm, distance_mm=distance)

    def cameras(
        self,
        scene: Scene | None = None,
        *,
        noise_sigma: float = 2.0,
        seed: int = 0,
        **options: object,
    ) -> list[SyntheticCamera]:
        """One :class:`SyntheticCamera` per camera (ids "cam0" ...), filming ``scene``
        (default: the rig's, with the marker radius the rig was framed for; another
        scene keeps its own). ``options`` go to SyntheticCamera (fps,
        marker_radius_mm, reflections, hot_pixels, loop, realtime)."""
        scene = self.scene if scene is None else scene
        if scene is None:
            raise InputError("this rig was built around bounds: give the scene to film", "rig")
        radius = self._radius_for(scene)
        if radius is not None:
            options.setdefault("marker_radius_mm", radius)
        options.setdefault("clock", PacingClock())  # one time base: a synced rig
        return [
            SyntheticCamera(model, scene, noise_sigma=noise_sigma, seed=seed, **options)  # type: ignore[arg-type]
            for model in self._calibration.cameras
        ]

    def _radius_for(self, scene: Scene) -> float | None:
        """The marker radius the rig was framed for, when it films that scene."""
        return self.marker_radius_mm if scene is self.scene else None

    def disk_radius_range(
        self, scene: Scene | None = None, frames: Sequence[int] | None = None
    ) -> tuple[float, float]:
        """``(min, max)`` px disk radius of every visible marker over ``frames``
        (default: every frame of a finite scene, 10 s of an endless one at its
        rate) in every camera."""
        scene = self.scene if scene is None else scene
        if scene is None:
            raise InputError("this rig was built around bounds: give the scene", "rig")
        if frames is None:
            frames = range(scene.n_frames or int(10 * scene.rate_hz))
        radius = self._radius_for(scene) or scene.marker_radius_mm
        lo, hi = math.inf, 0.0
        for i in frames:
            points = scene.positions(i)
            for model in self._calibration.cameras:
                _, radii, visible = project_markers(model, points, radius)
                if visible.any():
                    lo = min(lo, float(radii[visible].min()))
                    hi = max(hi, float(radii[visible].max()))
        return lo, hi

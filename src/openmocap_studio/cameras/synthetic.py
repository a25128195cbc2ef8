"""Synthetic IR camera: renders a scene's markers as an infrared camera sees them.

:func:`render_markers` is the ground truth of the detector accuracy tests: each
marker is a disk whose intensity depends only on the distance from the true
centre (pixel centres at integer coordinates), so the blob is symmetric about
that centre and its intensity-weighted centroid carries no half-pixel bias.

The disk edge is the disk blurred by a small Gaussian (lens blur plus pixel
integration, ``edge_sigma_px``): ``0.5 * erfc((d - r) / (sigma * sqrt(2)))``.
Unlike a linear ramp, this profile is smooth, so sampling it on the pixel grid
aliases almost nothing (centroid bias < 0.001 px at noise 0, against ~0.02 px
for a 1 px linear ramp).
"""

from __future__ import annotations

import collections
import functools
import math
import threading
import time
import weakref
import zlib
from typing import Any, ClassVar

import numpy as np
from scipy.special import erfc

from openmocap_studio.cameras.base import AbstractCamera, CameraError
from openmocap_studio.cameras.scenes import Scene
from openmocap_studio.errors import InputError
from openmocap_studio.model.camera_model import CameraModel
from openmocap_studio.model.frame import Frame

#: Standard deviation (px) of the blurred disk edge: a lens blur of ~0.47 px
#: combined with the pixel's own box integration (variance 1/12 px²).
EDGE_SIGMA_PX = 0.55
#: A paced synthetic camera renders a frame this long before its time (s), at most
#: this share of a frame period, and hands it over at its time.
RENDER_AHEAD_S = 0.003
RENDER_AHEAD_PERIODS = 0.3
#: The detector defaults of the original OpenMoCap, used to size artefacts.
DETECTOR_MAX_AREA_FRACTION = 0.004


class PacingClock:
    """The time base of a rig's paced cameras: synced cameras expose together, so
    frame ``i`` is due at one time in all of them. Each camera anchors its pacing
    here when it starts (the first anchors the rig; the others, starting within a
    period, take its time base); an anchor more than a period in the past is from
    an earlier run and is replaced."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._anchor: tuple[float, int] | None = None

    def due(self, index: int, fps: float, now: float, *, rejoin: bool = False) -> float:
        """When frame ``index`` is due (monotonic s) for a camera starting at ``now``.
        ``rejoin``: the camera skipped ahead to catch up with the rig (it fell
        behind): it takes the rig's time base however late it is, never a new one
        (a new anchor would put the rig's cameras on different clocks)."""
        with self._lock:
            anchor = self._anchor
            if anchor is not None:
                due = anchor[0] + (index - anchor[1]) / fps
                if rejoin or due >= now - 1.0 / fps:
                    return due
            self._anchor = (now, index)
            return now


def render_markers(
    centers: np.ndarray,
    radii: np.ndarray,
    width: int,
    height: int,
    *,
    noise_sigma: float = 2.0,
    background: float = 12.0,
    rng: np.random.Generator | None = None,
    out: np.ndarray | None = None,
    edge_sigma_px: float = EDGE_SIGMA_PX,
    peak: float = 255.0,
) -> np.ndarray:
    """Render bright marker disks on a dark, noisy IR background.

    Args:
        centers: ``(N, 2)`` float px, the true image positions (pixel centres at
            integers). Rows with a NaN or outside the image are skipped.
        radii: ``(N,)`` float px disk radii (non-positive ones are skipped); the
            blurred-edge profile is exact for radii well above ``edge_sigma_px``
            (markers here are >= 3 px).
        width, height: image size px.
        noise_sigma: standard deviation of the additive Gaussian sensor noise
            (grey levels); 0 for a noise-free image.
        background: mean grey level of the dark background.
        rng: noise source (it picks which pre-drawn noise frame, and where in
            it, this image gets); None draws fresh entropy (use a seeded
            generator for reproducible images).
        out: optional ``(height, width)`` uint8 array to render into.
        edge_sigma_px: softness of the disk edge (px).
        peak: grey level of a disk's core (255: saturated markers; lower: dim
            ones, e.g. far from the ring light).

    Returns:
        ``(height, width)`` uint8: background + noise, each disk rising to a
        saturated core (255) through a soft edge, overlapping disks add up,
        clipped to 0–255.
    """
    width, height = int(width), int(height)
    if width <= 0 or height <= 0:
        raise InputError(f"image size must be positive, got {width}x{height}", "render_markers")
    centers = np.asarray(centers, np.float64).reshape(-1, 2)
    radii = np.asarray(radii, np.float64).reshape(-1)
    if len(radii) != len(centers):
        raise InputError(f"{len(centers)} centres but {len(radii)} radii", "render_markers")
    _check_out(out, width, height, "render_markers")
    if not noise_sigma >= 0:
        raise InputError(f"noise_sigma must be >= 0, got {noise_sigma}", "render_markers")
    pick = None
    if noise_sigma > 0:
        rng = np.random.default_rng() if rng is None else rng
        dx, dy, k = (int(v) for v in rng.integers(0, [_NOISE_PAD, _NOISE_PAD, _NOISE_BANK]))
        pick = (dx, dy, k)
    return _render_checked(
        centers, radii, width, height, float(noise_sigma), float(background), pick, out,
        float(edge_sigma_px), float(peak),
    )  # fmt: skip


def _check_out(out: np.ndarray | None, width: int, height: int, source: str) -> None:
    """An ``out`` array to render into must be ``(height, width)`` uint8 (or None)."""
    if out is not None and (out.shape != (height, width) or out.dtype != np.uint8):
        raise InputError(
            f"out must be a ({height}, {width}) uint8 array, got {out.shape} {out.dtype}",
            source,
        )


def _render_checked(
    centers: np.ndarray,
    radii: np.ndarray,
    width: int,
    height: int,
    noise_sigma: float,
    background: float,
    pick: tuple[int, int, int] | None,
    out: np.ndarray | None,
    edge_sigma_px: float,
    peak: float,
) -> np.ndarray:
    """:func:`render_markers` once its arguments are checked: ``pick`` = ``(dx, dy,
    k)`` is the noise window (offsets px within _NOISE_PAD, bank frame), None for a
    noise-free image; ``centers`` ``(N, 2)`` and ``radii`` ``(N,)`` float64."""
    if out is None:
        out = np.empty((height, width), np.uint8)
    if pick is not None:
        dx, dy, k = pick
        bank = _noise_bank(width, height, background, noise_sigma)
        np.copyto(out, bank[k, dy : dy + height, dx : dx + width])
    else:
        out.fill(round(background))
    amplitude = peak - background
    scale = 1.0 / (edge_sigma_px * math.sqrt(2.0))
    _draw_disks(out, centers, radii, amplitude, scale, 4.0 * edge_sigma_px + 1.0)
    return out


_MASK64 = (1 << 64) - 1


def _noise_pick(seed: int, key: int, index: int) -> tuple[int, int, int]:
    """The noise window of a camera's frame ``index``: ``(dx, dy, k)``, a fixed
    function of the camera's seed and key and the index (a splitmix64 hash: a live
    camera renders 100 frames a second, and a seeded numpy generator per frame cost
    ~25 µs of Python under the interpreter lock)."""
    z = (seed * 0x9E3779B97F4A7C15 + key * 0xBF58476D1CE4E5B9 + index + 1) & _MASK64
    for _ in range(2):
        z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _MASK64
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _MASK64
        z ^= z >> 31
    return z % _NOISE_PAD, (z >> 16) % _NOISE_PAD, (z >> 32) % _NOISE_BANK


def _draw_disks_numpy(
    out: np.ndarray,
    centers: np.ndarray,
    radii: np.ndarray,
    amplitude: float,
    scale: float,
    margin: float,
) -> None:
    """Add each disk ``amplitude * 0.5 erfc((d - r) * scale)`` over its patch of ``out``
    (uint8, in place; overlapping disks add up, rounded to nearest, saturated)."""
    height, width = out.shape
    for (cx, cy), r in zip(centers, radii, strict=True):
        reach = r + margin  # the edge is < 1e-8 beyond 4 sigma
        x0, x1 = max(0, math.floor(cx - reach)), min(width, math.ceil(cx + reach) + 1)
        y0, y1 = max(0, math.floor(cy - reach)), min(height, math.ceil(cy + reach) + 1)
        dx_ = np.arange(x0, x1, dtype=np.float64) - cx
        dy_ = np.arange(y0, y1, dtype=np.float64)[:, None] - cy
        distance = np.sqrt(dx_ * dx_ + dy_ * dy_)
        profile = 0.5 * erfc((distance - r) * scale)
        patch = out[y0:y1, x0:x1].astype(np.float32) + (amplitude * profile).astype(np.float32)
        np.copyto(out[y0:y1, x0:x1], np.clip(patch + 0.5, 0.0, 255.0), casting="unsafe")


def _make_numba_drawer():  # -> a compiled function, or None
    """The same drawing compiled (nogil: camera threads render in parallel), or None
    without numba. Rendering is most of a live synthetic camera's frame time."""
    try:
        import numba
    except ImportError:  # pragma: no cover - numba is a dependency; keep working without
        return None

    @numba.njit(cache=True, nogil=True)
    def draw(out, centers, radii, amplitude, scale, margin):  # pragma: no cover - compiled
        height, width = out.shape
        # Beyond d - r = cut / scale a disk adds under 0.49 grey levels, which the
        # rounding below turns into nothing: those pixels are skipped (the image is
        # the same; half the erfc calls of a disk's square patch are saved).
        lo, hi = -10.0, 10.0
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if amplitude * 0.5 * math.erfc(mid) >= 0.49:
                lo = mid
            else:
                hi = mid
        cut = hi / scale if amplitude > 0.0 else 1e9  # (a dark disk: no cut)
        for k in range(centers.shape[0]):
            cx, cy, r = centers[k, 0], centers[k, 1], radii[k]
            # Not drawn: a NaN, a non-positive radius, a centre off the image.
            if not (math.isfinite(cx) and math.isfinite(cy) and math.isfinite(r) and r > 0.0):
                continue
            if not (-0.5 <= cx <= width - 0.5 and -0.5 <= cy <= height - 0.5):
                continue
            if r + cut <= 0.0:
                continue  # too faint to change any pixel
            reach = min(r + margin, r + cut + 1.0)
            far = (r + cut) * (r + cut)
            # int(): an integer type for numba's range on every numba version.
            x0 = max(0, int(math.floor(cx - reach)))  # noqa: RUF046
            x1 = min(width, int(math.ceil(cx + reach)) + 1)  # noqa: RUF046
            y0 = max(0, int(math.floor(cy - reach)))  # noqa: RUF046
            y1 = min(height, int(math.ceil(cy + reach)) + 1)  # noqa: RUF046
            for y in range(y0, y1):
                dy = y - cy
                for x in range(x0, x1):
                    dx = x - cx
                    d2 = dx * dx + dy * dy
                    if d2 > far:
                        continue
                    d = math.sqrt(d2)
                    value = np.float32(out[y, x]) + np.float32(
                        amplitude * 0.5 * math.erfc((d - r) * scale)
                    )
                    value = value + np.float32(0.5)
                    if value > 255.0:
                        value = np.float32(255.0)
                    out[y, x] = np.uint8(value)

    return draw


_NUMBA_DRAW = _make_numba_drawer()


def _draw_disks(
    out: np.ndarray,
    centers: np.ndarray,
    radii: np.ndarray,
    amplitude: float,
    scale: float,
    margin: float,
) -> None:
    """Draw the disks whose centre is in the image and radius positive (NaN rows
    and the others are left out): compiled, the kernel skips them in its pass
    (building the mask took ~10 numpy calls under the interpreter lock)."""
    if _NUMBA_DRAW is not None:
        _NUMBA_DRAW(
            out,
            np.ascontiguousarray(centers, np.float64),
            np.ascontiguousarray(radii, np.float64),
            amplitude,
            scale,
            margin,
        )
        return
    height, width = out.shape
    with np.errstate(invalid="ignore"):
        ok = (
            np.all(np.isfinite(centers), axis=1)
            & np.isfinite(radii)
            & (radii > 0)
            & (centers[:, 0] >= -0.5)
            & (centers[:, 0] <= width - 0.5)
            & (centers[:, 1] >= -0.5)
            & (centers[:, 1] <= height - 0.5)
        )
    _draw_disks_numpy(out, centers[ok], radii[ok], amplitude, scale, margin)


# Sensor noise is cut from a few pre-drawn frames at a random offset: a frame's
# noise is still a function of ``rng`` alone, and drawing it costs a copy instead
# of a full-frame Gaussian draw (0.6 ms at 640x480, most of a live frame's budget).
_NOISE_BANK = 8
_NOISE_PAD = 64
_NOISE_CACHE: dict[tuple[int, int, float, float], np.ndarray] = {}
_NOISE_LOCK = threading.Lock()


def _noise_bank(width: int, height: int, background: float, sigma: float) -> np.ndarray:
    """``(_NOISE_BANK, height + pad, width + pad)`` uint8 frames of background +
    Gaussian noise (rounded, saturated), drawn once per size and level."""
    key = (width, height, background, sigma)
    with _NOISE_LOCK:
        bank = _NOISE_CACHE.get(key)
        if bank is None:
            rng = np.random.default_rng(np.random.SeedSequence([width, height, 0x5EED]))
            shape = (_NOISE_BANK, height + _NOISE_PAD, width + _NOISE_PAD)
            noise = rng.normal(background, sigma, shape).astype(np.float32)
            bank = np.clip(noise + 0.5, 0.0, 255.0).astype(np.uint8)
            bank.setflags(write=False)
            if len(_NOISE_CACHE) > 8:
                _NOISE_CACHE.clear()
            _NOISE_CACHE[key] = bank
        return bank


def _to_uint8(image: np.ndarray, out: np.ndarray | None) -> np.ndarray:
    """Round float grey levels to uint8 with saturation (in place on ``image``)."""
    image += np.float32(0.5)  # truncation below then rounds to nearest
    np.clip(image, 0.0, 255.0, out=image)
    if out is None:
        return image.astype(np.uint8)
    np.copyto(out, image, casting="unsafe")
    return out


def render_static_artifacts(
    width: int,
    height: int,
    *,
    reflections: int = 0,
    hot_pixels: int = 0,
    rng: np.random.Generator,
    edge_sigma_px: float = EDGE_SIGMA_PX,
) -> np.ndarray:
    """The fixed bright things of one camera that are not markers.

    - ``reflections``: large saturated ellipses (a lamp, a shiny surface), each
      with 2–4x the detector's maximum blob area (0.4 % of the image), fully
      inside the image so that no crop of one looks like a marker.
    - ``hot_pixels``: single saturated pixels (area 1, below the detector's
      minimum area), none adjacent to another.

    Returns ``(height, width)`` uint8, 0 where there is nothing; combine with a
    frame by ``np.maximum``.
    """
    layer = np.zeros((height, width), np.float32)
    max_area = DETECTOR_MAX_AREA_FRACTION * width * height
    scale = 1.0 / (edge_sigma_px * math.sqrt(2.0))
    for _ in range(int(reflections)):
        area = rng.uniform(2.0, 4.0) * max_area
        aspect = rng.uniform(1.0, 2.5)
        a = math.sqrt(area * aspect / math.pi) + 1.0  # semi-axes px (+1: the soft edge)
        b = a / aspect
        a = min(a, 0.45 * min(width, height))
        b = min(b, a)
        angle = rng.uniform(0.0, math.pi)
        reach = a + 4.0 * edge_sigma_px + 1.0
        cx = rng.uniform(reach, max(reach, width - 1 - reach))
        cy = rng.uniform(reach, max(reach, height - 1 - reach))
        x0, x1 = max(0, math.floor(cx - reach)), min(width, math.ceil(cx + reach) + 1)
        y0, y1 = max(0, math.floor(cy - reach)), min(height, math.ceil(cy + reach) + 1)
        dx = np.arange(x0, x1, dtype=np.float64) - cx
        dy = np.arange(y0, y1, dtype=np.float64)[:, None] - cy
        u = dx * math.cos(angle) + dy * math.sin(angle)
        v = -dx * math.sin(angle) + dy * math.cos(angle)
        # Distance to the ellipse's edge, approximately, scaled along the minor axis.
        rho = np.sqrt((u / a) ** 2 + (v / b) ** 2)
        profile = 0.5 * erfc((rho - 1.0) * b * scale)
        np.maximum(layer[y0:y1, x0:x1], 255.0 * profile, out=layer[y0:y1, x0:x1])
    if hot_pixels > 0:
        taken = np.zeros((height + 2, width + 2), bool)  # padded: neighbours of a hot pixel
        placed = 0
        for _ in range(int(hot_pixels) * 20):
            if placed == hot_pixels:
                break
            x, y = int(rng.integers(0, width)), int(rng.integers(0, height))
            if taken[y : y + 3, x : x + 3].any() or layer[y, x] > 0:
                continue
            taken[y + 1, x + 1] = True
            layer[y, x] = 255.0
            placed += 1
    return _to_uint8(layer, None)


def _monotonic_radius(dist: np.ndarray) -> float:
    """Largest undistorted normalized radius up to which the radial lens model
    ``r (1 + k1 r² + k2 r⁴ + k3 r⁶)`` still increases; beyond it, points fold back
    into the image and must not be drawn."""
    k1, k2, _, _, k3 = (float(v) for v in dist)
    return _monotonic_radius_cached(k1, k2, k3)


@functools.lru_cache(maxsize=256)
def _monotonic_radius_cached(k1: float, k2: float, k3: float) -> float:
    # d/dr of r (1 + k1 u + k2 u² + k3 u³), u = r²: 1 + 3 k1 u + 5 k2 u² + 7 k3 u³.
    roots = np.roots([7.0 * k3, 5.0 * k2, 3.0 * k1, 1.0]) if (k1, k2, k3) != (0, 0, 0) else []
    u = [r.real for r in roots if abs(r.imag) < 1e-12 and r.real > 0]
    return math.sqrt(min(u)) if u else math.inf


def project_markers(
    model: CameraModel, points: np.ndarray, radius_mm: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where a camera sees spherical markers (:func:`project_markers_numpy`, in one
    compiled ``nogil`` pass where numba is there: a live synthetic camera projects
    every frame, and ~30 small numpy calls held the interpreter ~0.25 ms a frame)."""
    if _project_kernel() is None:  # pragma: no cover - numba is a dependency
        return project_markers_numpy(model, points, radius_mm)
    return _project_with(_lens_of(model), points, radius_mm)


def _lens_of(model: CameraModel) -> tuple:
    """What the compiled projection needs of ``model`` (computed once per camera:
    a synthetic camera projects every frame)."""
    return (
        np.ascontiguousarray(model.R, np.float64),
        np.ascontiguousarray(model.t, np.float64),
        np.ascontiguousarray(model.K, np.float64),
        np.ascontiguousarray(model.dist, np.float64),
        bool(model.has_distortion),
        _monotonic_radius(model.dist),
        float(model.width),
        float(model.height),
    )


def _project_with(
    lens: tuple, points: np.ndarray, radius_mm: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`project_markers` through the compiled pass, given :func:`_lens_of`."""
    R, t, K, dist, has_dist, r_max, width, height = lens
    points = np.ascontiguousarray(points, np.float64).reshape(-1, 3)
    m = len(points)
    centers = np.empty((m, 2))
    radii = np.empty(m)
    visible = np.empty(m, np.bool_)
    _project_kernel()(
        points, R, t, K, dist, has_dist, max(float(radius_mm), 1e-6), float(radius_mm),
        r_max, width, height, centers, radii, visible,
    )  # fmt: skip
    return centers, radii, visible


@functools.lru_cache(maxsize=1)
def _project_kernel():  # -> a compiled function, or None
    """:func:`project_markers_numpy`'s arithmetic per point, compiled."""
    try:
        import numba
    except ImportError:  # pragma: no cover - numba is a dependency; keep working without
        return None

    @numba.njit(cache=True, nogil=True)
    def project(  # pragma: no cover - compiled
        points, R, t, K, dist, has_dist, min_depth, radius_mm, r_max, width, height,
        centers, radii, visible,
    ):  # fmt: skip
        k1, k2, p1, p2, k3 = dist[0], dist[1], dist[2], dist[3], dist[4]
        focal = 0.5 * (K[0, 0] + K[1, 1])
        for i in range(points.shape[0]):
            X, Y, Z = points[i, 0], points[i, 1], points[i, 2]
            x = X * R[0, 0] + Y * R[0, 1] + Z * R[0, 2] + t[0]
            y = X * R[1, 0] + Y * R[1, 1] + Z * R[1, 2] + t[1]
            z = X * R[2, 0] + Y * R[2, 1] + Z * R[2, 2] + t[2]
            ok = math.isfinite(x) and math.isfinite(y) and math.isfinite(z) and z > min_depth
            u = v = math.nan
            if ok:
                xn, yn = x / z, y / z
                ok = math.hypot(x, y) / z < r_max
                if has_dist:
                    r2 = xn * xn + yn * yn
                    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
                    xd = xn * radial + 2.0 * p1 * xn * yn + p2 * (r2 + 2.0 * xn * xn)
                    yd = yn * radial + p1 * (r2 + 2.0 * yn * yn) + 2.0 * p2 * xn * yn
                else:
                    xd, yd = xn, yn
                u = K[0, 0] * xd + K[0, 1] * yd + K[0, 2]
                v = K[1, 1] * yd + K[1, 2]
                ok = ok and -0.5 <= u <= width - 0.5 and -0.5 <= v <= height - 0.5
            visible[i] = ok
            if ok:
                centers[i, 0], centers[i, 1] = u, v
                radii[i] = focal * radius_mm / z
            else:
                centers[i, 0] = centers[i, 1] = radii[i] = math.nan

    return project


def project_markers_numpy(
    model: CameraModel, points: np.ndarray, radius_mm: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where a camera sees spherical markers.

    Args:
        model: the camera.
        points: ``(M, 3)`` float mm marker centres in the world, NaN rows = absent.
        radius_mm: marker radius.

    Returns:
        ``centers`` ``(M, 2)`` float64 px (distorted projections, NaN where not
        visible), ``radii`` ``(M,)`` float64 px (``f * r / Z``, f the mean focal
        length, NaN where not visible) and ``visible`` ``(M,)`` bool: in front of
        the camera (depth > the marker radius), within the lens model's valid
        field and centre inside the image.
    """
    points = np.asarray(points, np.float64).reshape(-1, 3)
    pc = model.to_camera(points)
    depth = pc[:, 2]
    centers = model.project(points)
    with np.errstate(invalid="ignore", divide="ignore"):
        r_norm = np.hypot(pc[:, 0], pc[:, 1]) / depth
        visible = (
            np.all(np.isfinite(points), axis=1)
            & (depth > max(float(radius_mm), 1e-6))
            & (r_norm < _monotonic_radius(model.dist))
            & model.in_image(centers)
        )
        focal = 0.5 * (model.K[0, 0] + model.K[1, 1])
        radii = focal * float(radius_mm) / depth
    centers[~visible] = np.nan
    radii = np.where(visible, radii, np.nan)
    return centers, radii, visible


class _SharedPositions:
    """The last few frames of one scene's marker positions, shared by the cameras
    filming it (thread-safe; values are copied out, never shared)."""

    _by_scene: ClassVar[weakref.WeakKeyDictionary[Any, _SharedPositions]] = (
        weakref.WeakKeyDictionary()
    )
    _registry_lock: ClassVar[threading.Lock] = threading.Lock()
    SIZE = 16

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._items: collections.OrderedDict[Any, np.ndarray] = collections.OrderedDict()

    @classmethod
    def of(cls, scene: Any) -> _SharedPositions:
        with cls._registry_lock:
            shared = cls._by_scene.get(scene)
            if shared is None:
                shared = cls._by_scene[scene] = cls()
            return shared

    def get(self, key: Any, compute: Any) -> np.ndarray:
        with self._lock:
            value = self._items.get(key)
        if value is None:
            value = compute(key)
            with self._lock:
                self._items[key] = value
                while len(self._items) > self.SIZE:
                    self._items.popitem(last=False)
        return value.copy()


def _camera_key(camera_id: str) -> int:
    """A stable number per camera id, so cameras with one seed get different noise."""
    return zlib.crc32(camera_id.encode("utf-8"))


class SyntheticCamera(AbstractCamera):
    """A camera filming a :class:`Scene` through a :class:`CameraModel`.

    Frame ``i`` (``time_s = i / fps``) shows the scene at that time: every marker
    in front of the camera and inside the image is a disk of radius ``f r / Z`` px
    at its distorted projection (:func:`project_markers`, :func:`render_markers`).
    Images are deterministic: frame ``i`` depends only on ``(seed, camera id, i)``,
    so the same seed gives the same bytes after any seek, and cameras with
    different ids get different noise.

    Args:
        model: intrinsics, distortion, pose and image size; its id is the camera id.
        scene: what is filmed.
        fps: frame rate; None = the scene's rate. At another rate, the scene is
            sampled in time (:meth:`Scene.positions_at`).
        noise_sigma: Gaussian sensor noise (grey levels).
        seed: non-negative int.
        marker_radius_mm: None = the scene's.
        reflections, hot_pixels: static artefacts of this camera
            (:func:`render_static_artifacts`), fixed by ``seed`` and the id.
        loop: a finite scene restarts after its last frame (an endless camera);
            False: ``read`` returns None after the last frame.
        realtime: ``read`` waits until the frame's time (live use).
        background: mean grey level of the dark background.
        marker_peak: grey level of a marker's core (255 saturated; lower: dim markers).
    """

    def __init__(
        self,
        model: CameraModel,
        scene: Scene,
        *,
        fps: float | None = None,
        noise_sigma: float = 2.0,
        seed: int = 0,
        marker_radius_mm: float | None = None,
        reflections: int = 0,
        hot_pixels: int = 0,
        loop: bool = True,
        realtime: bool = False,
        background: float = 12.0,
        marker_peak: float = 255.0,
        clock: PacingClock | None = None,
    ) -> None:
        source = f"synthetic camera {model.id!r}"
        fps = scene.rate_hz if fps is None else float(fps)
        if not (math.isfinite(fps) and fps > 0):
            raise InputError(f"fps must be a positive number, got {fps}", source)
        if not noise_sigma >= 0:
            raise InputError(f"noise_sigma must be >= 0, got {noise_sigma}", source)
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
            raise InputError(f"seed must be a non-negative integer, got {seed!r}", source)
        radius = scene.marker_radius_mm if marker_radius_mm is None else float(marker_radius_mm)
        if not (math.isfinite(radius) and radius > 0):
            raise InputError(f"marker radius must be positive, got {radius} mm", source)
        if reflections < 0 or hot_pixels < 0:
            raise InputError("reflections and hot_pixels must be >= 0", source)
        self.model = model
        self._lens: tuple | None = None  # (model, _lens_of(model)) for project()
        self.scene = scene
        self.camera_id = model.id
        self.noise_sigma = float(noise_sigma)
        self.seed = int(seed)
        self.marker_radius_mm = radius
        self.loop = bool(loop)
        self.realtime = bool(realtime)
        self.background = float(background)
        if not (math.isfinite(marker_peak) and background < marker_peak <= 255.0):
            raise InputError(
                f"marker_peak must be in ({background:g}, 255], got {marker_peak}", source
            )
        self.marker_peak = float(marker_peak)
        self._fps = fps
        self._key = _camera_key(model.id)
        self._same_rate = math.isclose(fps, scene.rate_hz, rel_tol=1e-12)
        self._static: np.ndarray | None = None
        if reflections or hot_pixels:
            rng = np.random.default_rng(np.random.SeedSequence([self.seed, self._key, 1]))
            self._static = render_static_artifacts(
                model.width, model.height, reflections=reflections, hot_pixels=hot_pixels, rng=rng
            )
        self._index = 0
        self._open = False
        self._clock: tuple[float, int] | None = None  # (monotonic time, index) of pacing start
        #: The time base this camera shares with the rest of its rig (synced cameras
        #: expose together), or its own.
        self.pacing_clock = clock if clock is not None else PacingClock()
        self._rejoin = False

    # ----------------------------------------------------------- properties
    @property
    def resolution(self) -> tuple[int, int]:
        return self.model.width, self.model.height

    @property
    def fps(self) -> float:
        return self._fps

    @property
    def frame_count(self) -> int | None:
        n = self.scene.n_frames
        if n is None or self.loop:
            return None
        if self._same_rate:
            return n
        # Camera frames whose time falls within the scene's recorded span.
        return math.floor((n - 1) * self._fps / self.scene.rate_hz + 1e-9) + 1

    @property
    def paced(self) -> bool:
        return self.realtime

    @property
    def static_layer(self) -> np.ndarray | None:
        """``(H, W)`` uint8 reflections and hot pixels of this camera, or None."""
        return self._static

    # -------------------------------------------------------------- control
    def open(self) -> None:
        self._open = True
        self._clock = None
        self._rejoin = False

    def close(self) -> None:
        self._open = False

    def seek(self, index: int) -> None:
        index = int(index)
        count = self.frame_count
        if index < 0 or (count is not None and index >= count):
            raise InputError(
                f"cannot seek to frame {index} (frames: {count if count else 'endless'})",
                f"synthetic camera {self.camera_id!r}",
            )
        self._index = index
        self._clock = None
        self._rejoin = self._open  # a running camera catching up keeps the rig's clock

    # ------------------------------------------------------------ rendering
    def positions(self, index: int) -> np.ndarray:
        """``(M, 3)`` float64 mm world positions of the scene's markers at camera
        frame ``index`` (NaN = absent), looping a finite scene if ``loop``.

        The cameras of a rig film one scene at one rate: the first camera to reach a
        frame computes it (a procedural scene is ~0.1 ms of Python), the others
        take a copy (:class:`_SharedPositions`)."""
        return _SharedPositions.of(self.scene).get((index, self._fps, self.loop), self._positions)

    def _positions(self, key: tuple[int, float, bool]) -> np.ndarray:
        index = key[0]
        n = self.scene.n_frames
        if self._same_rate:
            if n is not None:
                index = index % n if self.loop else index
            return self.scene.positions(index)
        t = index / self._fps
        if n is not None and self.loop:
            t = math.fmod(t, n / self.scene.rate_hz)
        return self.scene.positions_at(t)

    def project(self, index: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Ground truth of frame ``index``: ``(centers (M, 2) px, radii (M,) px,
        visible (M,) bool)`` of the scene's markers (:func:`project_markers`)."""
        if _project_kernel() is None:  # pragma: no cover - numba is a dependency
            return project_markers(self.model, self.positions(index), self.marker_radius_mm)
        if self._lens is None or self._lens[0] is not self.model:
            self._lens = (self.model, _lens_of(self.model))
        return _project_with(self._lens[1], self.positions(index), self.marker_radius_mm)

    def tuning_frames(self) -> list:
        """Frames spread over its first 10 s (or its whole scene): a synthetic camera
        can render them ahead, so its detector chooses its automatic settings before
        the capture starts, as for a take (no sampling on the camera thread)."""
        from openmocap_studio.pipeline.detection.auto_settings import sample_indices

        count = self.frame_count
        span = int(10 * self.fps) if count is None else min(count, int(10 * self.fps))
        return [self.render(i) for i in sample_indices(max(span, 1))]

    def render(self, index: int, out: np.ndarray | None = None) -> np.ndarray:
        """The ``(H, W)`` uint8 image of frame ``index`` (no pacing, no state change)."""
        centers, radii, visible = self.project(index)
        # The camera's settings were checked when it was made: no second check a frame.
        _check_out(out, self.model.width, self.model.height, f"synthetic camera {self.camera_id!r}")
        pick = _noise_pick(self.seed, self._key, index) if self.noise_sigma > 0 else None
        image = _render_checked(
            centers[visible], radii[visible], self.model.width, self.model.height,
            float(self.noise_sigma), float(self.background), pick, out,
            EDGE_SIGMA_PX, self.marker_peak,
        )  # fmt: skip
        if self._static is not None:
            np.maximum(image, self._static, out=image)
        return image

    def read(self) -> Frame | None:
        """The next frame, or None after the last frame of a finite, non-looping scene."""
        if not self._open:
            raise CameraError(f"synthetic camera {self.camera_id!r} is not open")
        count = self.frame_count
        index = self._index
        if count is not None and index >= count:
            return None
        if self.realtime:
            now = time.monotonic()
            if self._clock is None:
                due0 = self.pacing_clock.due(index, self._fps, now, rejoin=self._rejoin)
                self._clock, self._rejoin = (due0, index), False
            due = self._clock[0] + (index - self._clock[1]) / self._fps
            # Rendered shortly before its time, then handed over at its time, as a
            # camera's sensor has the frame at its exposure: the render (~0.5 ms,
            # mostly Python holding the interpreter) is this simulation's cost, not
            # latency of the rig it stands for. Rendered at the due time, four
            # cameras' renders queued behind one another and spread their frames'
            # arrivals by 2 ms; rendered right after the previous frame, they
            # competed with that frame set's processing.
            ahead = min(RENDER_AHEAD_S, RENDER_AHEAD_PERIODS / self._fps)
            if due - ahead > now:
                time.sleep(due - ahead - now)
            image = self.render(index)
            now = time.monotonic()
            if due > now:
                time.sleep(due - now)
        else:
            image = self.render(index)
        self._index = index + 1
        return Frame(image, index, index / self._fps, self.camera_id)

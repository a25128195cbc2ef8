"""What a synthetic camera films: 3D marker positions over time (mm, Z up).

A :class:`Scene` gives ``(M, 3)`` marker centres for each frame index. Recorded
trajectories (:class:`TrajectoryScene`) are finite; the procedural scenes
(:class:`PendulumScene`, :class:`WandScene`, :class:`LFrameScene`,
:class:`WalkingScene`) are endless functions of time, deterministic by seed.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from os import PathLike
from pathlib import Path

import numpy as np

from openmocap_studio.errors import InputError
from openmocap_studio.model.trajectory import MarkerTrajectories

#: Marker radius of recorded trajectories: 40 mm markers stay >= 3 px wide at the
#: distance a 640x480, f = 600 px rig needs to frame a walking subject.
TRAJECTORY_MARKER_RADIUS_MM = 20.0
#: Default wand marker centres along the wand (file-formats.md §5).
WAND_SPACING_MM = (0.0, 150.0, 500.0)
#: Default L-frame marker centres (file-formats.md §5).
LFRAME_POINTS_MM = ((0.0, 0.0, 0.0), (400.0, 0.0, 0.0), (0.0, 200.0, 0.0))


def _v(x: float, y: float, z: float) -> np.ndarray:
    """A 3-vector (mm)."""
    return np.array([x, y, z], np.float64)


def _box_corners(bounds: np.ndarray) -> np.ndarray:
    """``(2, 3)`` min/max → ``(8, 3)`` corners."""
    lo, hi = bounds
    return np.array(
        [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    )


class Scene(ABC):
    """Markers moving in the capture volume.

    Attributes:
        names: the M marker names.
        rate_hz: frames per second of :meth:`positions`.
        n_frames: frames of a recorded scene; None for an endless procedural one.
        marker_radius_mm: radius of the (spherical) markers.
    """

    names: list[str]
    rate_hz: float
    n_frames: int | None
    marker_radius_mm: float

    @abstractmethod
    def positions(self, index: int) -> np.ndarray:
        """``(M, 3)`` float64 mm marker centres at frame ``index`` (Z up); NaN rows
        are markers absent in that frame."""

    def positions_at(self, time_s: float) -> np.ndarray:
        """``(M, 3)`` float64 mm at ``time_s`` seconds: linear interpolation of the
        neighbouring frames (NaN if either is NaN), clamped to a finite scene's span."""
        f = float(time_s) * self.rate_hz
        if self.n_frames is not None:
            f = min(max(f, 0.0), self.n_frames - 1.0)
        i0 = math.floor(f + 1e-9)
        w = f - i0
        if w <= 1e-9:
            return self.positions(i0)
        return (1.0 - w) * self.positions(i0) + w * self.positions(i0 + 1)

    @abstractmethod
    def bounds(self) -> np.ndarray:
        """``(2, 3)`` mm: min and max corner of every marker centre the scene has."""

    def hull_points(self) -> np.ndarray:
        """``(K, 3)`` mm points whose convex hull holds every marker centre (used to
        frame the scene in cameras); default: the corners of :meth:`bounds`."""
        return _box_corners(self.bounds())

    @property
    def n_markers(self) -> int:
        return len(self.names)

    def trajectories(self, frames: int | None = None) -> MarkerTrajectories:
        """The first ``frames`` frames (default: all of a finite scene) as trajectories (mm)."""
        count = self.n_frames if frames is None else int(frames)
        if count is None:
            raise InputError("an endless scene needs a frame count", type(self).__name__)
        if self.n_frames is not None and count > self.n_frames:
            raise InputError(f"{count} frames asked, the scene has {self.n_frames}", "frames")
        xyz = (
            np.stack([self.positions(i) for i in range(count)])
            if count
            else np.zeros((0, self.n_markers, 3))
        )
        return MarkerTrajectories(list(self.names), xyz, self.rate_hz, "mm")


def _check_rate(rate_hz: float, source: str) -> float:
    rate_hz = float(rate_hz)
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise InputError(f"rate must be a positive number, got {rate_hz}", source)
    return rate_hz


def _check_radius(radius_mm: float, source: str) -> float:
    radius_mm = float(radius_mm)
    if not (math.isfinite(radius_mm) and radius_mm > 0):
        raise InputError(f"marker radius must be positive, got {radius_mm} mm", source)
    return radius_mm


# ----------------------------------------------------------------- recorded data
_AXES = {"x": 0, "y": 1, "z": 2}


def detect_up_axis(xyz: np.ndarray) -> tuple[int, int]:
    """Guess the vertical axis of human marker data.

    Heuristic: a standing or walking person is taller than wide or deep, so the
    vertical axis is the one with the largest per-frame extent across markers
    (median over frames: robust to a frame with few markers, and a walk's long
    travel does not count, as it is not within one frame). Its sign: mocap
    floors are at 0 of the vertical axis, so the data lie on the positive side
    when that axis points up (the larger of ``|min|`` and ``|max|`` is above the
    floor).

    Args:
        xyz: ``(F, M, 3)`` positions, NaN = missing.

    Returns:
        ``(axis, sign)``: axis 0/1/2 and +1 or -1 (up is ``sign * e_axis``).
    """
    xyz = np.asarray(xyz, np.float64)
    with np.errstate(all="ignore"):
        finite = np.isfinite(xyz).all(axis=2)
        usable = finite.sum(axis=1) >= 2
        if not usable.any():
            raise InputError("no frame has two markers: cannot tell the up axis", "up_axis")
        frames = xyz[usable]
        extent = np.nanmax(frames, axis=1) - np.nanmin(frames, axis=1)  # (F', 3)
        axis = int(np.argmax(np.nanmedian(extent, axis=0)))
        values = frames[..., axis]
        lo, hi = float(np.nanmin(values)), float(np.nanmax(values))
    sign = 1 if abs(hi) >= abs(lo) else -1
    return axis, sign


def rotation_to_z_up(axis: int, sign: int) -> np.ndarray:
    """``(3, 3)`` proper rotation taking ``sign * e_axis`` to +Z (so ``p_new = R @ p``).

    Y up (OpenSim) → ``(x, y, z) ↦ (x, -z, y)``: a walk along +X stays along +X.
    """
    # Cyclic permutations are rotations; each brings the axis to Z.
    perm = {0: [[0, 1, 0], [0, 0, 1], [1, 0, 0]], 1: [[1, 0, 0], [0, 0, -1], [0, 1, 0]]}
    R = np.array(perm.get(axis, np.eye(3)), np.float64)
    if sign < 0:  # half turn about X: Z → -Z, keeps det +1
        R = np.diag([1.0, -1.0, -1.0]) @ R
    return R


class TrajectoryScene(Scene):
    """Recorded marker trajectories placed in the capture volume.

    The data are converted to mm, turned Z up (``up_axis`` "x"/"y"/"z" says which
    file axis points up, with its positive direction; "auto" guesses it with
    :func:`detect_up_axis`), and moved so that the horizontal centre of their
    bounding box over all frames is at ``centre[:2]`` and the lowest marker centre
    of the whole take sits one marker radius above the floor ``z = centre[2]``.
    """

    def __init__(
        self,
        trajectories: MarkerTrajectories,
        *,
        up_axis: str = "auto",
        centre: Sequence[float] = (0.0, 0.0, 0.0),
        marker_radius_mm: float = TRAJECTORY_MARKER_RADIUS_MM,
        source: str | PathLike[str] | None = None,
    ) -> None:
        where = "trajectories" if source is None else str(source)
        self.source = where
        scale = {"mm": 1.0, "m": 1000.0}.get(trajectories.units)
        if scale is None:
            raise InputError(
                f"units {trajectories.units!r} cannot be placed in a metric volume (need mm or m)",
                where,
            )
        if trajectories.n_frames == 0 or trajectories.n_markers == 0:
            raise InputError("no frames or no markers", where)
        xyz = trajectories.xyz * scale
        if not np.isfinite(xyz).any():
            raise InputError("every marker is missing in every frame", where)
        key = str(up_axis).lower()
        if key == "auto":
            axis, sign = detect_up_axis(xyz)
        elif key.lstrip("+-") in _AXES:
            axis, sign = _AXES[key.lstrip("+-")], -1 if key.startswith("-") else 1
        else:
            raise InputError(f"up_axis must be auto, x, y or z (or -x...), got {up_axis!r}", where)
        self.up_axis = ("-" if sign < 0 else "") + "xyz"[axis]
        xyz = xyz @ rotation_to_z_up(axis, sign).T
        centre = np.asarray(centre, np.float64).reshape(-1)
        if centre.shape != (3,) or not np.all(np.isfinite(centre)):
            raise InputError(
                f"centre must be 3 finite numbers (x, y, floor z), got {centre}", where
            )
        self.marker_radius_mm = _check_radius(marker_radius_mm, where)
        lo, hi = np.nanmin(xyz, axis=(0, 1)), np.nanmax(xyz, axis=(0, 1))
        shift = np.array(
            [
                centre[0] - 0.5 * (lo[0] + hi[0]),
                centre[1] - 0.5 * (lo[1] + hi[1]),
                centre[2] + self.marker_radius_mm - lo[2],
            ]
        )
        self._xyz = xyz + shift
        self._xyz.setflags(write=False)
        self.names = list(trajectories.names)
        self.rate_hz = _check_rate(trajectories.rate_hz, where)
        self.n_frames = trajectories.n_frames

    @classmethod
    def from_file(
        cls,
        path: str | PathLike[str],
        *,
        up_axis: str = "auto",
        centre: Sequence[float] = (0.0, 0.0, 0.0),
        marker_radius_mm: float = TRAJECTORY_MARKER_RADIUS_MM,
    ) -> TrajectoryScene:
        """Load a trajectory file, by extension: ``.trc`` (zeros read as missing, the
        way many exporters write gaps). InputError for any other extension."""
        path = Path(path)
        suffix = path.suffix.lower()
        if suffix == ".trc":
            from openmocap_studio.io.trc import read_trc

            trajectories = read_trc(path, zeros_as_missing=True)
        elif suffix == ".c3d":
            # Hook: a C3D reader (io.c3d.read_c3d) plugs in here when it exists.
            try:
                from openmocap_studio.io.c3d import read_c3d  # type: ignore[import-not-found]
            except ImportError:
                raise InputError("C3D files cannot be read yet (use a .trc file)", path) from None
            trajectories = read_c3d(path)
        else:
            raise InputError(
                f"unknown trajectory file type {suffix or '(none)'!r} (expected .trc)", path
            )
        return cls(
            trajectories,
            up_axis=up_axis,
            centre=centre,
            marker_radius_mm=marker_radius_mm,
            source=path,
        )

    @property
    def xyz(self) -> np.ndarray:
        """``(F, M, 3)`` float64 mm, read-only: the placed positions of every frame."""
        return self._xyz

    def positions(self, index: int) -> np.ndarray:
        index = int(index)
        if not 0 <= index < self.n_frames:
            raise IndexError(f"frame {index} of {self.n_frames} ({self.source})")
        return self._xyz[index].copy()

    def bounds(self) -> np.ndarray:
        return np.stack([np.nanmin(self._xyz, axis=(0, 1)), np.nanmax(self._xyz, axis=(0, 1))])

    def hull_points(self) -> np.ndarray:
        points = self._xyz[np.isfinite(self._xyz).all(axis=2)]
        try:
            from scipy.spatial import ConvexHull, QhullError

            return points[ConvexHull(points).vertices]
        except (ValueError, QhullError):  # flat or tiny data: the box always works
            return super().hull_points()


# ------------------------------------------------------------------ procedural
class ProceduralScene(Scene):
    """An endless scene defined as a function of time: ``positions(i) = positions_at(i / rate)``."""

    n_frames = None

    def positions(self, index: int) -> np.ndarray:
        return self.positions_at(int(index) / self.rate_hz)

    @abstractmethod
    def positions_at(self, time_s: float) -> np.ndarray:
        """``(M, 3)`` float64 mm marker centres at ``time_s`` seconds."""


def _smooth_signal(rng: np.random.Generator, n: int, f_lo: float, f_hi: float):
    """A smooth random function of time with values in [-1, 1]: a normalised sum
    of ``n`` sinusoids at random frequencies (Hz) and phases."""
    freqs = rng.uniform(f_lo, f_hi, n)
    phases = rng.uniform(0.0, 2.0 * math.pi, n)
    amps = rng.uniform(0.5, 1.0, n)
    amps /= amps.sum()

    def signal(t: float) -> float:
        return float(np.dot(amps, np.sin(2.0 * math.pi * freqs * t + phases)))

    return signal


class PendulumScene(ProceduralScene):
    """``n_markers`` markers on a rod swinging from a pivot (a conical pendulum:
    swing in X with amplitude ``amplitude_deg``, a smaller one in Y, period of an
    ideal pendulum of the rod's length). Markers sit at ``length_mm``,
    ``length_mm - spacing_mm``, ... from the pivot; names "pendulum0", ..."""

    def __init__(
        self,
        n_markers: int = 1,
        *,
        pivot_mm: Sequence[float] = (0.0, 0.0, 1800.0),
        length_mm: float = 1000.0,
        spacing_mm: float = 200.0,
        amplitude_deg: float = 30.0,
        cross_amplitude_deg: float = 10.0,
        rate_hz: float = 100.0,
        marker_radius_mm: float = 20.0,
    ) -> None:
        if n_markers < 1 or length_mm <= 0 or spacing_mm * (n_markers - 1) >= length_mm:
            raise InputError(
                f"{n_markers} markers {spacing_mm} mm apart do not fit on a {length_mm} mm rod",
                "PendulumScene",
            )
        if not 0 <= amplitude_deg < 80 or not 0 <= cross_amplitude_deg < 80:
            raise InputError("amplitudes must be in [0, 80) degrees", "PendulumScene")
        self.names = [f"pendulum{i}" for i in range(n_markers)]
        self.rate_hz = _check_rate(rate_hz, "PendulumScene")
        self.marker_radius_mm = _check_radius(marker_radius_mm, "PendulumScene")
        self.pivot = np.asarray(pivot_mm, np.float64).reshape(3)
        self.length_mm = float(length_mm)
        self._along = self.length_mm - spacing_mm * np.arange(n_markers)
        self._a = math.radians(amplitude_deg)
        self._b = math.radians(cross_amplitude_deg)
        self.omega = math.sqrt(9810.0 / self.length_mm)  # rad/s, g in mm/s²

    def positions_at(self, time_s: float) -> np.ndarray:
        phase = self.omega * float(time_s)
        ax, ay = self._a * math.cos(phase), self._b * math.sin(phase)
        direction = np.array([math.sin(ax), math.sin(ay), -math.cos(ax) * math.cos(ay)])
        direction /= np.linalg.norm(direction)
        return self.pivot + self._along[:, None] * direction

    def bounds(self) -> np.ndarray:
        L = self.length_mm
        reach_x, reach_y = L * math.sin(self._a), L * math.sin(self._b)
        low = L * math.cos(0.0)
        high = min(self._along) * math.cos(self._a) * math.cos(self._b)
        return np.array(
            [
                self.pivot + _v(-reach_x, -reach_y, -low),
                self.pivot + _v(reach_x, reach_y, -high),
            ]
        )


class WandScene(ProceduralScene):
    """A calibration wand (collinear markers at ``spacing_mm`` along it, spec §5)
    waved through a box ``volume_mm`` (x, y, z sizes) centred at ``centre_mm``:
    its midpoint wanders smoothly over the box and it turns smoothly in every
    direction (azimuth spinning, elevation within ±``max_elevation_deg``), so all
    markers stay inside the box. Deterministic by ``seed``. Names "wand0", ...

    ``spacing_mm=(0, 500)`` is a two-marker wand.
    """

    def __init__(
        self,
        spacing_mm: Sequence[float] = WAND_SPACING_MM,
        *,
        volume_mm: Sequence[float] = (1400.0, 1400.0, 1500.0),
        centre_mm: Sequence[float] = (0.0, 0.0, 800.0),
        seed: int = 0,
        rate_hz: float = 100.0,
        speed: float = 1.0,
        max_elevation_deg: float = 70.0,
        marker_radius_mm: float = 22.0,
    ) -> None:
        spacing = np.asarray(spacing_mm, np.float64).reshape(-1)
        if len(spacing) < 2 or not np.all(np.isfinite(spacing)) or np.any(np.diff(spacing) <= 0):
            raise InputError(
                f"wand spacing must be 2+ increasing numbers, got {list(spacing)}", "--wand"
            )
        volume = np.asarray(volume_mm, np.float64).reshape(3)
        self.spacing_mm = spacing
        self.names = [f"wand{i}" for i in range(len(spacing))]
        self.rate_hz = _check_rate(rate_hz, "WandScene")
        self.marker_radius_mm = _check_radius(marker_radius_mm, "WandScene")
        half_length = 0.5 * (spacing[-1] - spacing[0])
        if np.any(volume <= 2.0 * half_length):
            raise InputError(
                f"a {2 * half_length:.0f} mm wand does not fit in a {volume} mm volume",
                "WandScene",
            )
        self.volume_mm = volume
        self.centre_mm = np.asarray(centre_mm, np.float64).reshape(3)
        self._offsets = spacing - 0.5 * (spacing[0] + spacing[-1])
        self._range = 0.5 * volume - half_length  # the midpoint's reach, so every marker fits
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x3A4D]))
        s = float(speed)
        self._move = [_smooth_signal(rng, 3, 0.04 * s, 0.22 * s) for _ in range(3)]
        self._elevation = _smooth_signal(rng, 3, 0.05 * s, 0.3 * s)
        self._azimuth_wobble = _smooth_signal(rng, 3, 0.05 * s, 0.3 * s)
        self._spin = rng.choice([-1.0, 1.0]) * rng.uniform(0.6, 1.2) * s  # rad/s
        self._azimuth0 = rng.uniform(0.0, 2.0 * math.pi)
        self._max_elevation = math.radians(max_elevation_deg)

    def pose_at(self, time_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Midpoint ``(3,)`` mm and unit direction ``(3,)`` (first → last marker)."""
        t = float(time_s)
        mid = self.centre_mm + self._range * np.array([m(t) for m in self._move])
        elevation = self._max_elevation * self._elevation(t)
        azimuth = self._azimuth0 + self._spin * t + 1.5 * self._azimuth_wobble(t)
        direction = np.array(
            [
                math.cos(elevation) * math.cos(azimuth),
                math.cos(elevation) * math.sin(azimuth),
                math.sin(elevation),
            ]
        )
        return mid, direction

    def positions_at(self, time_s: float) -> np.ndarray:
        mid, direction = self.pose_at(time_s)
        return mid + self._offsets[:, None] * direction

    def bounds(self) -> np.ndarray:
        half = 0.5 * self.volume_mm
        return np.stack([self.centre_mm - half, self.centre_mm + half])


class LFrameScene(ProceduralScene):
    """A static L-frame lying on the floor (spec §5): ``points_mm`` in the frame's
    own axes (corner, long arm +X, short arm +Y), turned by ``rotation_deg`` about
    Z, moved by ``offset_mm``, with marker centres ``floor_offset_mm`` above the
    floor. Names "lframe0" (corner), "lframe1" (long arm), "lframe2" (short arm)."""

    def __init__(
        self,
        points_mm: Sequence[Sequence[float]] = LFRAME_POINTS_MM,
        *,
        offset_mm: Sequence[float] = (0.0, 0.0, 0.0),
        rotation_deg: float = 0.0,
        floor_offset_mm: float = 0.0,
        rate_hz: float = 100.0,
        marker_radius_mm: float = 20.0,
    ) -> None:
        points = np.asarray(points_mm, np.float64)
        if points.ndim != 2 or points.shape[1] != 3 or len(points) < 3:
            raise InputError(
                f"L-frame needs 3+ points (x, y, z), got shape {points.shape}", "--lframe"
            )
        a = math.radians(rotation_deg)
        rot = np.array(
            [[math.cos(a), -math.sin(a), 0.0], [math.sin(a), math.cos(a), 0.0], [0, 0, 1]]
        )
        self._points = points @ rot.T + np.asarray(offset_mm, np.float64).reshape(3)
        self._points[:, 2] += float(floor_offset_mm)
        self._points.setflags(write=False)
        self.names = [f"lframe{i}" for i in range(len(points))]
        self.rate_hz = _check_rate(rate_hz, "LFrameScene")
        self.marker_radius_mm = _check_radius(marker_radius_mm, "LFrameScene")

    def positions_at(self, time_s: float) -> np.ndarray:
        return self._points.copy()

    def bounds(self) -> np.ndarray:
        return np.stack([self._points.min(axis=0), self._points.max(axis=0)])


#: Joint names of resources/default_skeleton.bvh (no end sites), in file order.
WALKING_MARKERS = (
    "Hips", "Chest", "Neck", "Head",
    "LeftCollar", "LeftUpArm", "LeftLowArm", "LeftHand",
    "RightCollar", "RightUpArm", "RightLowArm", "RightHand",
    "LeftUpLeg", "LeftLowLeg", "LeftFoot",
    "RightUpLeg", "RightLowLeg", "RightFoot",
)  # fmt: skip


class WalkingScene(ProceduralScene):
    """A procedural person walking counter-clockwise on a circle of ``radius_mm``
    round ``centre_mm`` (on the floor), one marker per joint of the default
    skeleton (:data:`WALKING_MARKERS`), on the skin where a marker set puts it.

    Segment lengths are the default skeleton's, scaled to ``height_mm``. Legs
    swing ±22° at the hip with the knee bending in swing, arms swing opposite;
    the pelvis height follows the stance leg so a foot is always on the floor.
    """

    def __init__(
        self,
        *,
        radius_mm: float = 1500.0,
        centre_mm: Sequence[float] = (0.0, 0.0),
        height_mm: float = 1750.0,
        speed_mm_s: float = 1100.0,
        stride_hz: float = 0.9,
        rate_hz: float = 100.0,
        marker_radius_mm: float = 40.0,
    ) -> None:
        if not radius_mm > 0 or not 1000.0 <= height_mm <= 2500.0:
            raise InputError(
                f"need a positive radius and a height of 1000–2500 mm, got {radius_mm}, "
                f"{height_mm}",
                "WalkingScene",
            )
        self.names = list(WALKING_MARKERS)
        self.rate_hz = _check_rate(rate_hz, "WalkingScene")
        self.marker_radius_mm = _check_radius(marker_radius_mm, "WalkingScene")
        self.radius_mm = float(radius_mm)
        self.centre_mm = np.asarray(centre_mm, np.float64).reshape(2)
        self.speed_mm_s = float(speed_mm_s)
        self.stride_hz = float(stride_hz)
        s = height_mm / 72.1  # the default skeleton is 72.1 units from ankle floor to head top
        self._s = s
        self.thigh, self.shin, self.ankle_h = 18.0 * s, 17.4 * s, 3.6 * s
        self.upper_arm, self.forearm = 11.9 * s, 10.3 * s
        self.height_mm = float(height_mm)

    # Body frame: x forward, y left, z up, origin on the floor below the pelvis.
    def _body(self, phase: float) -> np.ndarray:
        s = self._s
        pts: dict[str, np.ndarray] = {}
        swing = math.radians(22.0) * math.sin(phase)  # left hip flexion (+ = forward)
        legs = {}
        for side, hip_angle, ph in ((1.0, swing, phase), (-1.0, -swing, phase + math.pi)):
            knee_flex = math.radians(8.0 + 52.0 * max(0.0, math.cos(ph)) ** 3)
            knee = self.thigh * np.array([math.sin(hip_angle), -math.cos(hip_angle)])
            shank = hip_angle - knee_flex
            ankle = knee + self.shin * np.array([math.sin(shank), -math.cos(shank)])
            legs[side] = (knee, ankle)
        # Pelvis height: the lower ankle stands ankle_h above the floor.
        drop = max(-legs[1.0][1][1], -legs[-1.0][1][1])
        hip_z = drop + self.ankle_h
        sway = 0.012 * self.height_mm * math.cos(phase)  # over the stance leg
        hip_c = np.array([0.0, sway, hip_z])
        pts["Hips"] = hip_c + _v(-4.5 * s, 0.0, 2.0 * s)  # sacrum, behind the pelvis
        chest = hip_c + _v(0.0, 0.0, 5.2 * s)
        neck = chest + _v(0.0, 0.0, 18.6 * s)
        pts["Chest"] = chest + _v(4.5 * s, 0.0, 9.0 * s)  # sternum, in front
        pts["Neck"] = neck + _v(-2.0 * s, 0.0, 2.5 * s)  # back of the neck
        pts["Head"] = neck + _v(0.0, 0.0, 5.4 * s + 3.9 * s)  # top of the head
        for side, name, ph in ((1.0, "Left", phase), (-1.0, "Right", phase + math.pi)):
            knee, ankle = legs[side]
            hip_j = hip_c + _v(0.0, side * 3.9 * s, 0.0)
            pts[f"{name}UpLeg"] = hip_j + _v(0.0, side * 2.6 * s, -3.0 * s)  # trochanter
            pts[f"{name}LowLeg"] = hip_j + _v(knee[0], side * 1.8 * s, knee[1])  # lateral knee
            pts[f"{name}Foot"] = hip_j + _v(ankle[0], side * 1.5 * s, ankle[1])  # lateral ankle
            collar = chest + _v(1.9 * s, side * 1.1 * s, 16.2 * s)
            pts[f"{name}Collar"] = collar + _v(2.2 * s, side * 2.1 * s, -3.0 * s)  # clavicle
            shoulder = collar + _v(0.0, side * 5.8 * s, 0.0)
            pts[f"{name}UpArm"] = shoulder + _v(0.0, 0.0, 1.2 * s)  # acromion
            arm = -math.radians(18.0) * math.sin(ph)  # opposite to the same-side leg
            abduct = math.radians(9.0)
            elbow = shoulder + self.upper_arm * np.array(
                [math.sin(arm), side * math.sin(abduct), -math.cos(arm) * math.cos(abduct)]
            )
            fore = arm + math.radians(30.0 + 15.0 * (1.0 + math.sin(-ph)))
            wrist = elbow + self.forearm * np.array(
                [math.sin(fore), side * math.sin(abduct), -math.cos(fore) * math.cos(abduct)]
            )
            pts[f"{name}LowArm"] = elbow + _v(-1.2 * s, side * 0.8 * s, 0.0)  # olecranon
            pts[f"{name}Hand"] = wrist + _v(0.0, side * 1.0 * s, 0.0)  # lateral wrist
        return np.stack([pts[n] for n in self.names])

    def positions_at(self, time_s: float) -> np.ndarray:
        t = float(time_s)
        angle = self.speed_mm_s * t / self.radius_mm
        phase = 2.0 * math.pi * self.stride_hz * t
        radial = np.array([math.cos(angle), math.sin(angle)])
        forward = np.array([-radial[1], radial[0]])
        left = -radial  # counter-clockwise: the circle's centre is on the left
        body = self._body(phase)
        xy = self.centre_mm + self.radius_mm * radial
        world = np.empty_like(body)
        world[:, :2] = xy + body[:, :1] * forward + body[:, 1:2] * left
        world[:, 2] = body[:, 2]
        return world

    @property
    def _reach_mm(self) -> float:
        """Farthest horizontal distance of a marker from the walking circle (hands: 0.18 h)."""
        return 0.2 * self.height_mm

    def bounds(self) -> np.ndarray:
        r = self.radius_mm + self._reach_mm
        c = self.centre_mm
        return np.array([[c[0] - r, c[1] - r, 0.0], [c[0] + r, c[1] + r, self.height_mm + 50.0]])

    def hull_points(self) -> np.ndarray:
        # A 24-gon prism circumscribing the walked annulus: tighter than its box.
        n = 24
        r = (self.radius_mm + self._reach_mm) / math.cos(math.pi / n)
        a = 2.0 * math.pi * np.arange(n) / n
        ring = np.stack([self.centre_mm[0] + r * np.cos(a), self.centre_mm[1] + r * np.sin(a)], 1)
        top = self.height_mm + 50.0
        return np.vstack(
            [np.column_stack([ring, np.zeros(n)]), np.column_stack([ring, np.full(n, top)])]
        )


SCENE_NAMES = ("walking", "wand", "pendulum", "lframe")


def scene_from_name_or_file(
    name_or_path: str | PathLike[str], *, rate_hz: float | None = None, seed: int = 0
) -> Scene:
    """A built-in scene by name (:data:`SCENE_NAMES`, ``rate_hz`` default 100 Hz,
    ``seed`` for the wand) or a trajectory file (:meth:`TrajectoryScene.from_file`;
    its own rate, ``rate_hz`` ignored)."""
    key = str(name_or_path).strip().lower()
    rate = 100.0 if rate_hz is None else rate_hz
    if key == "walking":
        return WalkingScene(rate_hz=rate)
    if key == "wand":
        return WandScene(seed=seed, rate_hz=rate)
    if key == "pendulum":
        return PendulumScene(3, rate_hz=rate)
    if key == "lframe":
        return LFrameScene(rate_hz=rate)
    path = Path(name_or_path)
    if not path.is_file():
        raise InputError(f"no such file, and not a built-in scene ({', '.join(SCENE_NAMES)})", path)
    return TrajectoryScene.from_file(path)

"""Rigid-body poses from labelled 3D markers (file-formats.md §7 segments with
``rigid: true``; written as §8 poses).

Once a frame's markers are labelled, each rigid body of the marker set is solved:

1. :func:`solve_pose`: a least-squares rigid fit (Kabsch, never a reflection) of
   the body's reference positions to its seen markers, dropping markers that do
   not fit (a mislabelled marker or a ghost must not tilt the body);
2. :class:`RigidBodyTracker`: a predictor-corrector over time that smooths the
   measurement noise without lagging the motion. Position, and rotation as a
   rotation vector in the world frame, each follow a constant-*acceleration*
   model (an alpha-beta-gamma filter): a body moving at constant velocity or
   accelerating at a constant rate is followed with no steady-state bias, only
   changes of acceleration (jerk) are smoothed a little. The first frames of a
   track use the growing-memory least-squares gains (exact on any quadratic
   motion), so a new track has no start-up transient either. A measurement too
   far from the prediction (an impact, a wrong fit) restarts the track on it;
3. :class:`RigidBodySolver`: both, for every rigid body of a marker set, frame by
   frame from :class:`~openmocap_studio.model.reconstruction.Reconstruction`\\ s.

Conventions: ``x_world = R @ x_body + t``; quaternions are ``(w, x, y, z)``, unit,
the rotation from body frame to world. A new track starts with ``w ≥ 0``; after
that each quaternion takes the sign nearest the previous one, so a body turning
through 360° gives a continuous curve (ending at ``-q``), not a jump.
Units: :class:`RigidBodySolver` takes the reconstruction's units (the
calibration's) and the marker set's to mm, so its poses and every ``*_mm``
parameter are mm; :func:`solve_pose` and :class:`RigidBodyTracker` work in the
units they are given (the thresholds' mm then mean those units).

Usage (what ``process --poses`` needs)::

    solver = RigidBodySolver(marker_set, units=calibration.units)
    with PosesWriter() as out:                      # io.poses_file
        out.open("take_poses.csv", marker_set)
        for rec in reconstructions:                 # labelled, in frame order
            out.write_frame(rec, solver.solve(rec))
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from openmocap_studio.errors import InputError
from openmocap_studio.model.marker_set import MarkerSet, Segment
from openmocap_studio.model.reconstruction import Reconstruction
from openmocap_studio.pipeline.stage import Stage

_SOURCE = "rigid-body solver"
#: Fewest markers a pose is solved from (two leave the rotation about their line).
MIN_MARKERS = 3


# ------------------------------------------------------------------ rotations
# Plain float arithmetic on 3-vectors and 3x3 matrices: numpy's per-call cost is
# most of the time on arrays this small (the solver runs every frame, live).
def _quaternion(m: list[list[float]]) -> tuple[float, float, float, float]:
    """Shepperd's method: the largest of the four squares first, so no component
    is found by dividing by a small one; unit, ``w ≥ 0``."""
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = m
    trace = m00 + m11 + m22
    if trace >= m00 and trace >= m11 and trace >= m22:
        s = 2.0 * math.sqrt(max(1.0 + trace, 1e-300))
        q = (0.25 * s, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s)
    elif m00 >= m11 and m00 >= m22:
        s = 2.0 * math.sqrt(max(1.0 + m00 - m11 - m22, 1e-300))
        q = ((m21 - m12) / s, 0.25 * s, (m01 + m10) / s, (m02 + m20) / s)
    elif m11 >= m22:
        s = 2.0 * math.sqrt(max(1.0 - m00 + m11 - m22, 1e-300))
        q = ((m02 - m20) / s, (m01 + m10) / s, 0.25 * s, (m12 + m21) / s)
    else:
        s = 2.0 * math.sqrt(max(1.0 - m00 - m11 + m22, 1e-300))
        q = ((m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, 0.25 * s)
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if q[0] < 0:
        n = -n
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


def _matrix(w: float, x: float, y: float, z: float) -> np.ndarray:
    n = w * w + x * x + y * y + z * z
    k = 2.0 / n  # normalises on the way
    return np.array(
        [
            [1.0 - k * (y * y + z * z), k * (x * y - w * z), k * (x * z + w * y)],
            [k * (x * y + w * z), 1.0 - k * (x * x + z * z), k * (y * z - w * x)],
            [k * (x * z - w * y), k * (y * z + w * x), 1.0 - k * (x * x + y * y)],
        ]
    )


def quaternion_from_matrix(rotation: np.ndarray) -> np.ndarray:
    """``(4,)`` unit quaternion ``(w, x, y, z)`` with ``w ≥ 0`` of a ``(3, 3)``
    rotation matrix."""
    return np.array(_quaternion(np.asarray(rotation, np.float64).tolist()))


def matrix_from_quaternion(quaternion: np.ndarray) -> np.ndarray:
    """``(3, 3)`` rotation matrix of a quaternion ``(w, x, y, z)`` (normalised first)."""
    w, x, y, z = np.asarray(quaternion, np.float64).tolist()
    return _matrix(w, x, y, z)


def rotation_vector(rotation: np.ndarray) -> np.ndarray:
    """``(3,)`` rad: the rotation vector (axis × angle, angle in [0, π]) of a
    ``(3, 3)`` rotation matrix (through the quaternion: accurate at small angles)."""
    w, x, y, z = _quaternion(np.asarray(rotation, np.float64).tolist())
    n = math.sqrt(x * x + y * y + z * z)
    # 2 atan2(n, w) / n, which tends to 2 / w as n -> 0.
    k = 2.0 * math.atan2(n, w) / n if n > 1e-12 else 2.0 / w
    return np.array([k * x, k * y, k * z])


def rotation_from_vector(vector: np.ndarray) -> np.ndarray:
    """``(3, 3)`` rotation matrix of a rotation vector ``(3,)`` rad."""
    x, y, z = np.asarray(vector, np.float64).tolist()
    angle = math.sqrt(x * x + y * y + z * z)
    # sin(θ/2)/θ, with its series below 1e-4 rad (relative error < 1e-17).
    k = math.sin(0.5 * angle) / angle if angle > 1e-4 else 0.5 - angle * angle / 48.0
    return _matrix(math.cos(0.5 * angle), k * x, k * y, k * z)


def rotation_angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    """The angle, degrees, of the rotation between ``(3, 3)`` rotations ``a`` and ``b``
    (of ``a.T @ b``)."""
    w = _quaternion((np.asarray(a).T @ np.asarray(b)).tolist())[0]
    return math.degrees(2.0 * math.acos(min(w, 1.0)))


def _det3(m: np.ndarray) -> float:
    (a, b, c), (d, e, f), (g, h, i) = m.tolist()
    return a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)


# --------------------------------------------------------------------- fitting
def _rotation_of(h: np.ndarray) -> np.ndarray:
    """The proper rotation ``R`` maximising ``trace(R h)`` for a ``(3, 3)``
    cross-covariance ``h`` of centred body (rows) and world (columns) points."""
    u, _, vt = np.linalg.svd(h)
    # The sign of the smallest singular direction is what separates a rotation
    # from a reflection: flip it when det(V U^T) = -1.
    r = vt.T @ u.T
    if _det3(r) < 0:
        vt[2] = -vt[2]
        r = vt.T @ u.T
    return r


def _fit(b: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unweighted Kabsch: ``(R, t, squared distances (K,))`` of ``b``, ``w`` ``(K, 3)``."""
    cb = b.sum(axis=0) / len(b)
    cw = w.sum(axis=0) / len(w)
    r = _rotation_of((b - cb).T @ (w - cw))
    t = cw - r @ cb
    d = w - b @ r.T - t
    return r, t, np.einsum("ij,ij->i", d, d)


def kabsch(
    body: np.ndarray, world: np.ndarray, weights: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, float]:
    """The rigid motion that best maps ``body`` onto ``world`` (least squares).

    Args:
        body: ``(K, 3)`` float64 the markers in the body frame (units: u).
        world: ``(K, 3)`` float64 the same markers seen in the world (u), finite.
        weights: ``(K,)`` float64 ≥ 0 per marker (None: all 1).

    Returns:
        ``(R, t, rms)``: ``R`` ``(3, 3)`` a proper rotation (det +1, never a
        reflection, even for mirrored or planar points), ``t`` ``(3,)`` u, with
        ``x_world ≈ R @ x_body + t``; ``rms`` u, the (weighted) RMS distance of
        the world points to the fitted body.
    """
    b = np.asarray(body, np.float64).reshape(-1, 3)
    w = np.asarray(world, np.float64).reshape(-1, 3)
    if len(b) != len(w):
        raise ValueError(f"body has {len(b)} points, world {len(w)}")
    if weights is None:
        r, t, sq = _fit(b, w)
        return r, t, math.sqrt(float(sq.mean()))
    wt = np.asarray(weights, np.float64).reshape(len(b))
    total = float(wt.sum())
    if not total > 0 or bool((wt < 0).any()):
        raise ValueError("weights must be >= 0 with a positive sum")
    cb = wt @ b / total
    cw = wt @ w / total
    r = _rotation_of((b - cb).T @ ((w - cw) * wt[:, None]))
    t = cw - r @ cb
    d = w - b @ r.T - t
    return r, t, math.sqrt(float(wt @ np.einsum("ij,ij->i", d, d)) / total)


def off_line_rms(points: np.ndarray) -> float:
    """RMS distance (units of ``points`` ``(K, 3)``) of the points to their best-fit
    line: 0 when they are collinear (the rotation about that line is not seen).

    The line runs along the scatter matrix's largest eigenvalue, the squared
    distances to it sum to the other two: ``(trace − λ_max) / K``."""
    p = np.asarray(points, np.float64).reshape(-1, 3)
    if len(p) < 2:
        return 0.0
    c = p - p.sum(axis=0) / len(p)
    (a00, a01, a02), (_, a11, a12), (_, _, a22) = (c.T @ c).tolist()
    # Closed-form largest eigenvalue of a symmetric 3x3 (the trigonometric method).
    q = (a00 + a11 + a22) / 3.0
    off = a01 * a01 + a02 * a02 + a12 * a12
    p2 = (a00 - q) ** 2 + (a11 - q) ** 2 + (a22 - q) ** 2 + 2.0 * off
    if p2 <= 0.0:
        return math.sqrt(max(2.0 * q, 0.0) / len(p))  # isotropic: all three equal
    sd = math.sqrt(p2 / 6.0)
    b00, b11, b22 = (a00 - q) / sd, (a11 - q) / sd, (a22 - q) / sd
    b01, b02, b12 = a01 / sd, a02 / sd, a12 / sd
    det = (
        b00 * (b11 * b22 - b12 * b12)
        - b01 * (b01 * b22 - b12 * b02)
        + b02 * (b01 * b12 - b11 * b02)
    )
    phi = math.acos(min(1.0, max(-1.0, 0.5 * det))) / 3.0
    largest = q + 2.0 * sd * math.cos(phi)
    return math.sqrt(max(3.0 * q - largest, 0.0) / len(p))


@dataclass(frozen=True, eq=False)
class BodyPose:
    """One rigid body's pose in one frame.

    Attributes:
        body: the rigid body's (segment's) name.
        index: the frame index (0-based, the take's); time_s: seconds from the take start.
        position_mm: ``(3,)`` float64, the body frame's origin in the world (mm, or
            the reconstruction's units).
        quaternion: ``(4,)`` float64 ``(w, x, y, z)``, unit: rotation body → world.
        markers: how many of the body's markers the pose was fitted to.
        residual_mm: RMS distance of those markers to the fitted body (the rigid
            fit of this frame's markers, before temporal filtering).
        kept: ``(K,)`` bool, in the body's marker order: the markers fitted (False:
            not seen, or seen and rejected as not fitting).
    """

    body: str
    index: int
    time_s: float
    position_mm: np.ndarray
    quaternion: np.ndarray
    markers: int
    residual_mm: float
    kept: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))

    def __post_init__(self) -> None:
        for name, shape, dtype in (
            ("position_mm", (3,), np.float64),
            ("quaternion", (4,), np.float64),
            ("kept", (-1,), bool),
        ):
            value = np.array(getattr(self, name), dtype).reshape(shape)
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    @property
    def rotation(self) -> np.ndarray:
        """``(3, 3)`` float64: the rotation body → world (``x_world = R x_body + t``)."""
        return matrix_from_quaternion(self.quaternion)

    def transform(self, body_points: np.ndarray) -> np.ndarray:
        """``(K, 3)`` world points of ``body_points`` ``(K, 3)`` (body frame)."""
        return np.asarray(body_points, np.float64) @ self.rotation.T + self.position_mm


def _continuous(q: np.ndarray, reference: np.ndarray | None) -> np.ndarray:
    """``q`` or ``-q`` (the same rotation), whichever is nearer ``reference``."""
    if reference is not None and float(q @ reference) < 0:
        return -q
    return q


def solve_pose(
    body_positions: np.ndarray,
    observed: np.ndarray,
    *,
    outlier_mm: float = 5.0,
    max_rms_mm: float = 5.0,
    min_spread_mm: float = 1.0,
    reference_quaternion: np.ndarray | None = None,
    body: str = "",
    index: int = 0,
    time_s: float = 0.0,
) -> BodyPose | None:
    """A rigid body's pose from its markers of one frame.

    Kabsch on the seen markers; then, while the worst marker is more than
    ``outlier_mm`` off the fitted body and more than 3 markers are kept, the
    marker whose removal fits the rest best is dropped and the body refitted (a
    50 mm ghost drags the first fit so much that the worst *residual* can be a
    good marker; the leave-one-out fit is not fooled).

    Args:
        body_positions: ``(K, 3)`` float64 mm, the body's markers in its own frame.
        observed: ``(K, 3)`` float64 mm, the same markers in the world this frame,
            NaN rows where not seen.
        outlier_mm: a marker farther than this from the fitted body is rejected.
        max_rms_mm: no pose (None) when the markers kept still fit worse (RMS mm).
        min_spread_mm: the markers kept must stand this far (RMS, mm) off their
            best-fit line, else the rotation about it is unknown: None.
        reference_quaternion: ``(4,)`` the previous frame's quaternion: the sign
            nearest it is returned (None: ``w ≥ 0``).
        body, index, time_s: copied into the pose.

    Returns:
        The pose, or None with fewer than 3 markers seen (or kept), collinear
        markers, or a fit worse than ``max_rms_mm``.
    """
    ref = np.asarray(body_positions, np.float64).reshape(-1, 3)
    obs = np.asarray(observed, np.float64).reshape(len(ref), 3)
    kept = np.isfinite(obs).all(axis=1) & np.isfinite(ref).all(axis=1)

    def usable(mask: np.ndarray) -> bool:
        return int(mask.sum()) >= MIN_MARKERS and off_line_rms(ref[mask]) >= min_spread_mm

    if not usable(kept):
        return None
    r, t, sq = _fit(ref[kept], obs[kept])
    while int(kept.sum()) > MIN_MARKERS and float(sq.max()) > outlier_mm * outlier_mm:
        best: tuple[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None
        for i in np.flatnonzero(kept):
            trial = kept.copy()
            trial[i] = False
            if not usable(trial):
                continue
            fit = _fit(ref[trial], obs[trial])
            if best is None or float(fit[2].sum()) < best[0]:
                best = (float(fit[2].sum()), trial, *fit)
        if best is None:
            break
        _, kept, r, t, sq = best
    rms = math.sqrt(float(sq.mean()))
    if rms > max_rms_mm:
        return None
    q = _continuous(quaternion_from_matrix(r), reference_quaternion)
    return BodyPose(body, int(index), float(time_s), t, q, int(kept.sum()), float(rms), kept)


# --------------------------------------------------------------------- filtering
@dataclass(frozen=True)
class RigidBodyParams:
    """How rigid bodies are fitted and filtered.

    Attributes:
        outlier_mm: a marker farther than this (mm) from the fitted body is left out
            of the fit (while more than 3 remain).
        max_rms_mm: a fit whose kept markers are still farther than this (RMS mm)
            is no pose: the body is reported not found.
        min_spread_mm: the fitted markers must stand this far (RMS mm) off their
            best-fit line (collinear markers leave a rotation unknown).
        position_alpha: share of the new measurement in the filtered position,
            (0, 1]: 1 writes the raw fit; lower smooths more noise but follows a
            change of acceleration more slowly (the velocity and acceleration
            gains follow from it: the alpha-beta-gamma relation
            β = 2(2 − α) − 4√(1 − α), γ = β²/(2α)).
        rotation_alpha: the same for the rotation.
        reset_mm: a measured position this far (mm) from the prediction restarts
            the track on the measurement (an impact: the model no longer holds).
        reset_deg: the same for the rotation, degrees.
        max_gap_frames: a body unseen for more frames than this starts a new track
            when seen again; within it the track predicts across the gap.
    """

    outlier_mm: float = 5.0
    max_rms_mm: float = 5.0
    min_spread_mm: float = 1.0
    position_alpha: float = 0.6
    rotation_alpha: float = 0.6
    reset_mm: float = 10.0
    reset_deg: float = 5.0
    max_gap_frames: int = 10

    def __post_init__(self) -> None:
        for name in ("outlier_mm", "max_rms_mm", "min_spread_mm", "reset_mm", "reset_deg"):
            value = getattr(self, name)
            if isinstance(value, bool) or not (math.isfinite(value) and value > 0):
                raise InputError(f"{name} must be a positive number, got {value!r}", _SOURCE)
        for name in ("position_alpha", "rotation_alpha"):
            value = getattr(self, name)
            if isinstance(value, bool) or not (math.isfinite(value) and 0 < value <= 1):
                raise InputError(f"{name} must be in (0, 1], got {value!r}", _SOURCE)
        gap = self.max_gap_frames
        if isinstance(gap, bool) or int(gap) != gap or gap < 0:
            raise InputError(f"max_gap_frames must be a whole number ≥ 0, got {gap!r}", _SOURCE)


def abg_gains(alpha: float) -> tuple[float, float, float]:
    """Steady-state alpha-beta-gamma gains ``(α, β, γ)`` for position gain ``alpha``
    (Gray & Murray's optimal relation; the update is ``x += α r``,
    ``v += β r / dt``, ``a += 2 γ r / dt²`` for a residual ``r``)."""
    beta = 2.0 * (2.0 - alpha) - 4.0 * math.sqrt(1.0 - alpha)
    return alpha, beta, beta * beta / (2.0 * alpha)


def _growing_memory_gains(n: int) -> tuple[float, float, float]:
    """Gains of the least-squares quadratic fit to all ``n + 1`` samples so far
    (the expanding-memory polynomial filter, sample ``n`` 0-based): exact on any
    quadratic motion from the third sample, the start of every track."""
    d = (n + 1) * (n + 2) * (n + 3)
    return 3.0 * (3 * n * n + 3 * n + 2) / d, 18.0 * (2 * n + 1) / d, 30.0 / d


class _Channel:
    """One alpha-beta-gamma channel: a value (a position ``(3,)`` or a rotation
    ``(3, 3)``), its rate and its acceleration (``(3,)`` each; for a rotation: the
    angular velocity and acceleration in the world frame, rad/s and rad/s²)."""

    def __init__(self, value: np.ndarray, rotation: bool) -> None:
        self.rotation = rotation
        self.value = value
        self.rate = np.zeros(3)
        self.accel = np.zeros(3)
        self.samples = 1

    def predict(self, dt: float) -> np.ndarray:
        """The value ``dt`` s after the last one, at constant acceleration."""
        step = self.rate * dt + 0.5 * self.accel * dt * dt
        if self.rotation:
            return rotation_from_vector(step) @ self.value
        return self.value + step

    def residual(self, measured: np.ndarray, predicted: np.ndarray) -> np.ndarray:
        """``(3,)`` measured − predicted (for a rotation: the rotation vector, rad,
        taking the prediction to the measurement in the world frame)."""
        if self.rotation:
            return rotation_vector(measured @ predicted.T)
        return measured - predicted

    def correct(
        self, predicted: np.ndarray, r: np.ndarray, dt: float, steady: tuple[float, float, float]
    ) -> None:
        """Take the measurement (its residual ``r`` from ``predicted``) with the
        track's gains: least-squares ones until they fall below ``steady``."""
        start = _growing_memory_gains(self.samples)
        a, b, g = start if start[0] > steady[0] else steady
        self.samples += 1
        self.rate = self.rate + self.accel * dt + (b / dt) * r
        self.accel = self.accel + (2.0 * g / (dt * dt)) * r
        if self.rotation:
            self.value = rotation_from_vector(a * r) @ predicted
        else:
            self.value = predicted + a * r


class RigidBodyTracker:
    """One rigid body's pose over time: filters the per-frame fits of
    :func:`solve_pose` (module docstring), without lag at constant velocity,
    angular velocity or acceleration.

    A frame where the body was not found (``None``) outputs ``None`` and keeps the
    track; when the body is seen again within ``max_gap_frames`` the track
    predicts across the gap, after a longer gap a new track starts. Time steps
    come from the poses' ``time_s``; a time that does not increase starts a new
    track.
    """

    def __init__(self, params: RigidBodyParams | None = None) -> None:
        self.params = RigidBodyParams() if params is None else params
        self._position: _Channel | None = None
        self._rotation: _Channel | None = None
        self._last_index = 0
        self._last_time = 0.0
        self._last_quaternion: np.ndarray | None = None

    def reset(self) -> None:
        """Forget the track (the next pose starts a new one, with ``w ≥ 0``)."""
        self._position = self._rotation = None
        self._last_quaternion = None

    def _start(self, pose: BodyPose) -> None:
        self._position = _Channel(pose.position_mm.copy(), rotation=False)
        self._rotation = _Channel(pose.rotation, rotation=True)

    def update(self, measured: BodyPose | None) -> BodyPose | None:
        """The filtered pose of the frame ``measured`` was fitted in, or None when
        the body was not found in it (the track is kept)."""
        if measured is None:
            return None
        p = self.params
        gap = measured.index - self._last_index - 1
        dt = measured.time_s - self._last_time
        if self._position is None or self._rotation is None or gap > p.max_gap_frames:
            self._last_quaternion = None  # a new track: w >= 0
            self._start(measured)
        elif not dt > 0:
            self._start(measured)
        else:
            self._filter(measured, dt)
        self._last_index, self._last_time = measured.index, measured.time_s
        assert self._position is not None and self._rotation is not None
        q = _continuous(quaternion_from_matrix(self._rotation.value), self._last_quaternion)
        self._last_quaternion = q
        return BodyPose(
            measured.body,
            measured.index,
            measured.time_s,
            self._position.value,
            q,
            measured.markers,
            measured.residual_mm,
            measured.kept,
        )

    def _filter(self, measured: BodyPose, dt: float) -> None:
        p = self.params
        pos, rot = self._position, self._rotation
        assert pos is not None and rot is not None
        z_pos, z_rot = measured.position_mm, measured.rotation
        pred_pos, pred_rot = pos.predict(dt), rot.predict(dt)
        r_pos, r_rot = pos.residual(z_pos, pred_pos), rot.residual(z_rot, pred_rot)
        # Far from the prediction: the motion changed beyond the model (an impact)
        # or the state is wrong; following the measurement is right, not smoothing.
        # Not before the track has its rates (3 samples): a fast body's first
        # prediction is off by its whole motion.
        far_pos = p.position_alpha < 1 and float(np.linalg.norm(r_pos)) > p.reset_mm
        far_rot = p.rotation_alpha < 1 and math.degrees(float(np.linalg.norm(r_rot))) > p.reset_deg
        if pos.samples >= 3 and (far_pos or far_rot):
            self._start(measured)
            return
        pos.correct(pred_pos, r_pos, dt, abg_gains(p.position_alpha))
        rot.correct(pred_rot, r_rot, dt, abg_gains(p.rotation_alpha))
        # Alpha 1 is no filtering: the channel is the measurement itself (its rate
        # states are then unused; the gains at alpha 1 sit on the stability edge).
        if p.position_alpha >= 1:
            pos.value = z_pos.copy()
        if p.rotation_alpha >= 1:
            rot.value = z_rot


# ------------------------------------------------------------------ the solver
#: mm per unit of a calibration or marker set.
MM_PER_UNIT = {"mm": 1.0, "cm": 10.0, "m": 1000.0}


def mm_per_unit(units: str, source: str = _SOURCE) -> float:
    """How many mm one ``units`` is ("mm" 1, "cm" 10, "m" 1000); InputError for
    units with no metric size ("unitless"): a pose in mm cannot be told."""
    try:
        return MM_PER_UNIT[units]
    except KeyError:
        known = ", ".join(MM_PER_UNIT)
        raise InputError(f"units {units!r} have no size in mm (one of {known})", source) from None


class RigidBodySolver(Stage):
    """Every rigid body of a marker set, frame by frame: fit, reject outliers,
    filter (module docstring). One tracker per body, so feed it the frames of
    one take in order (``reset`` between takes or after a seek).

    Args:
        marker_set: the bodies are its segments with ``rigid: true``, in order;
            each of their markers needs a ``position``.
        params: :class:`RigidBodyParams` (None: the defaults); ``**overrides``
            replace some of them.
        units: the units of the reconstructions solved (the calibration's); the
            marker set's positions are in its own ``units``. Both are taken to mm:
            the poses and the ``*_mm`` parameters are always mm.

    Example::

        solver = RigidBodySolver(marker_set, units=calibration.units)
        for rec in reconstructions:
            poses = solver.solve(rec)  # one BodyPose or None per solver.body_names
    """

    name: ClassVar[str] = "rigid-body"
    Params: ClassVar[type] = RigidBodyParams
    params: RigidBodyParams

    def __init__(
        self,
        marker_set: MarkerSet,
        params: RigidBodyParams | None = None,
        *,
        units: str = "mm",
        **overrides: float,
    ) -> None:
        super().__init__(params, **overrides)
        self.marker_set = marker_set
        self.bodies: tuple[Segment, ...] = marker_set.rigid_bodies
        self._scale = mm_per_unit(units)
        set_scale = mm_per_unit(marker_set.units, "marker set")
        self._positions: list[np.ndarray] = []
        for body in self.bodies:
            positions = marker_set.body_positions(body) * set_scale
            missing = [
                m
                for m, ok in zip(body.markers, np.isfinite(positions).all(axis=1), strict=True)
                if not ok
            ]
            if missing:
                raise InputError(
                    f"rigid body {body.name!r}: markers {missing} have no position", "marker set"
                )
            self._positions.append(positions)
        self.trackers = [RigidBodyTracker(self.params) for _ in self.bodies]
        self._slots: dict[tuple[str, ...], list[np.ndarray]] = {}

    @property
    def body_names(self) -> tuple[str, ...]:
        """The rigid bodies' names, in the order :meth:`solve` returns them."""
        return tuple(b.name for b in self.bodies)

    def on_params_changed(self) -> None:
        for tracker in self.trackers:
            tracker.params = self.params

    def reset(self) -> None:
        """Forget every track (a new take, a seek)."""
        for tracker in self.trackers:
            tracker.reset()

    def observed(self, rec: Reconstruction) -> list[np.ndarray]:
        """Per body: ``(K, 3)`` float64 mm, its markers in ``rec`` (NaN rows where not
        reconstructed or not among ``rec.names``)."""
        slots = self._slots.get(rec.names)
        if slots is None:
            where = {n: i for i, n in enumerate(rec.names)}
            # Index M (one past the end) reads a NaN row: a marker rec does not name.
            slots = [
                np.array([where.get(m, len(rec.names)) for m in b.markers]) for b in self.bodies
            ]
            self._slots[rec.names] = slots
        padded = np.vstack([rec.xyz * self._scale, np.full((1, 3), np.nan)])
        return [padded[s] for s in slots]

    def solve(self, rec: Reconstruction) -> list[BodyPose | None]:
        """One pose per rigid body (``body_names`` order) for the frame ``rec``, or
        None where the body was not found (fewer than 3 of its markers, collinear
        ones, or a fit worse than ``max_rms_mm``)."""
        p = self.params
        out: list[BodyPose | None] = []
        for body, positions, observed, tracker in zip(
            self.bodies, self._positions, self.observed(rec), self.trackers, strict=True
        ):
            measured = solve_pose(
                positions,
                observed,
                outlier_mm=p.outlier_mm,
                max_rms_mm=p.max_rms_mm,
                min_spread_mm=p.min_spread_mm,
                body=body.name,
                index=rec.index,
                time_s=rec.time_s,
            )
            out.append(tracker.update(measured))
        return out


__all__ = [
    "MIN_MARKERS",
    "BodyPose",
    "RigidBodyParams",
    "RigidBodySolver",
    "RigidBodyTracker",
    "abg_gains",
    "kabsch",
    "matrix_from_quaternion",
    "mm_per_unit",
    "off_line_rms",
    "quaternion_from_matrix",
    "rotation_angle_deg",
    "rotation_from_vector",
    "rotation_vector",
    "solve_pose",
]

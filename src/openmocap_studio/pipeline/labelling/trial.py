"""Labelling trials against ground truth (tests and scripts/bench_labelling.py).

Known 3D markers are seen through a rig as a perfect detector would report them
(:func:`~openmocap_studio.cameras.synth_pois.pois_from_truth`: projection plus
noise, blob areas by depth, shuffled), run through the frame-set engine with its
labeller, optionally with stalls (frame sets every camera misses) and random
single-camera drops, and every placed marker is scored against its truth.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from openmocap_studio.cameras.synth_pois import pois_from_truth
from openmocap_studio.model.calibration import Calibration
from openmocap_studio.model.marker_set import MarkerSet
from openmocap_studio.model.trajectory import MarkerTrajectories
from openmocap_studio.pipeline.reconstruction.triangulation import CameraArrays
from openmocap_studio.pipeline.runner import MocapPipeline, PipelineSettings

GROSS_MM = 30.0


@dataclass(frozen=True)
class TrialResult:
    """Per frame of the trial (rows) and marker of the truth (columns).

    Attributes:
        frames: ``(F,)`` the take's frame indices run.
        errors: ``(F, M)`` mm from the truth, NaN where the marker was not placed
            (or the frame set was stalled).
        seen2: ``(F, M)`` bool, the marker was in view of at least two cameras.
        stalled: ``(F,)`` bool, every camera missed the frame set.
        labeller_us: ``(F,)`` µs the labeller took on each frame set (0 when stalled).
    """

    frames: np.ndarray
    errors: np.ndarray
    seen2: np.ndarray
    stalled: np.ndarray
    labeller_us: np.ndarray

    @property
    def placed(self) -> np.ndarray:
        return np.isfinite(self.errors)

    def gross(self, rows: slice | np.ndarray = slice(None)) -> int:
        """Marker-frames placed more than 30 mm from their truth."""
        e = self.errors[rows]
        return int(np.sum(e[np.isfinite(e)] > GROSS_MM))

    def rms_mm(self) -> float:
        e = self.errors[self.placed]
        e = e[e <= GROSS_MM]
        return float(np.sqrt(np.mean(e * e))) if len(e) else float("nan")

    def coverage(self, rows: slice | np.ndarray = slice(None)) -> float:
        """Placed share of the marker-frames seen by >= 2 cameras (stalls left out)."""
        seen = self.seen2[rows] & ~self.stalled[rows][:, None]
        return float((self.placed[rows] & seen).sum() / max(seen.sum(), 1))

    def frames_to_label(self, share: float = 0.95) -> int | None:
        """Frame sets from the first until ``share`` of the seen markers are placed."""
        for row in range(len(self.frames)):
            seen = self.seen2[row]
            if seen.any() and (self.placed[row] & seen).sum() >= share * seen.sum():
                return row
        return None

    def summary(self) -> str:
        return (
            f"RMS {self.rms_mm():.3f} mm, {self.gross()} marker-frames > {GROSS_MM:g} mm, "
            f"coverage {100 * self.coverage():.2f} % of {int(self.seen2.sum())} seen by >= 2 "
            f"cameras; labeller median {self.labeller_median_us():.0f} µs per frame set"
        )

    def labeller_median_us(self) -> float:
        us = self.labeller_us[~self.stalled]
        return float(np.median(us)) if len(us) else 0.0


def true_clicks(
    calibration: Calibration, xyz: np.ndarray, names: Iterable[str]
) -> dict[str, list[tuple[str, float, float]]]:
    """``{camera id: [(name, x, y)]}``: a click at every marker each camera sees."""
    arrays = CameraArrays(calibration.cameras)
    px = arrays.project(xyz)
    names = list(names)
    out: dict[str, list[tuple[str, float, float]]] = {}
    for c, cam in enumerate(calibration.cameras):
        ok = np.isfinite(px[c]).all(axis=1)
        ok[ok] = cam.in_image(px[c][ok])
        out[cam.id] = [
            (names[m], float(px[c, m, 0]), float(px[c, m, 1])) for m in np.flatnonzero(ok)
        ]
    return out


def run_trial(
    truth: MarkerTrajectories,
    calibration: Calibration,
    frames: Iterable[int],
    *,
    marker_set: MarkerSet | None = None,
    clicks_at: int | None = None,
    stall: Iterable[int] = (),
    drop: float = 0.0,
    noise_px: float = 0.15,
    marker_radius_mm: float = 12.0,
    settings: PipelineSettings | None = None,
    seed: int = 0,
    watched: bool = False,
) -> TrialResult:
    """Run the engine over ``frames`` of ``truth`` seen by ``calibration``'s cameras:
    the labeller fits ``marker_set`` (None: it learns from the clicks), with the
    true clicks at frame ``clicks_at`` (None: no clicks). ``stall``: frames every
    camera misses; ``drop``: the chance each camera misses each other frame;
    ``watched``: the labeller feeds a display (as live) or nobody (as ``process``)."""
    frames = np.array(list(frames), np.int64)
    stalled_frames = set(stall)
    arrays = CameraArrays(calibration.cameras)
    names = truth.names
    rng = np.random.default_rng(seed)
    drops = np.random.default_rng(seed + 1)
    pipeline = MocapPipeline(
        calibration, names if clicks_at is not None else [], settings, marker_set
    )
    if clicks_at is not None:
        pipeline.engine.schedule_clicks(
            clicks_at, true_clicks(calibration, truth.xyz[clicks_at], names)
        )
    labeller = pipeline.engine.labeller
    if labeller is not None:
        labeller.watched = watched
    errors = np.full((len(frames), len(names)), np.nan)
    seen2 = np.zeros((len(frames), len(names)), bool)
    stalled = np.zeros(len(frames), bool)
    order: list[int] | None = None
    labeller_us = np.zeros(len(frames))
    for row, f in enumerate(frames):
        detected, visible = pois_from_truth(
            calibration,
            truth.xyz[f],
            rng,
            noise_px=noise_px,
            marker_radius_mm=marker_radius_mm,
            arrays=arrays,
        )
        seen2[row] = visible.sum(axis=0) >= 2
        if int(f) in stalled_frames:
            stalled[row] = True
            continue
        for cam_id in list(detected):
            if drop and drops.random() < drop:
                detected[cam_id] = None  # type: ignore[assignment]
        time_s = float(truth.time_s[f]) if truth.time_s is not None else f / truth.rate_hz
        before = labeller.timings.total_s.get("label", 0.0) if labeller is not None else 0.0
        _, rec, _ = pipeline.engine.process(detected, int(f), time_s, pipeline.cameras)
        if labeller is not None:
            labeller_us[row] = 1e6 * (labeller.timings.total_s.get("label", 0.0) - before)
        if order is None or len(order) != len(names):
            order = [rec.names.index(n) for n in names]
        errors[row] = np.linalg.norm(rec.xyz[order] - truth.xyz[f], axis=1)
    return TrialResult(frames, errors, seen2, stalled, labeller_us)


@dataclass(frozen=True)
class RigidBodyTrial:
    """``found`` ``(F, B)`` bool; the errors of every found pose: position mm and
    rotation degrees (the angle of R_est^T R_true)."""

    found: np.ndarray
    position_mm: np.ndarray
    rotation_deg: np.ndarray

    def summary(self) -> str:
        return (
            f"found {100 * self.found.mean():.2f} %, position RMS "
            f"{np.sqrt(np.mean(self.position_mm**2)):.3f} mm, rotation RMS "
            f"{np.sqrt(np.mean(self.rotation_deg**2)):.3f} deg"
        )


def run_rigid_body_trial(
    n_bodies: int, frames: int = 200, *, n_cameras: int = 4, seed: int = 0
) -> RigidBodyTrial:
    """:func:`~openmocap_studio.cameras.rigid_bodies.flying_bodies` seen by a rig,
    labelled with no clicks and their poses solved every frame set."""
    from openmocap_studio.cameras.rig import SyntheticRig
    from openmocap_studio.cameras.rigid_bodies import flying_bodies
    from openmocap_studio.pipeline.labelling.rigid_body import RigidBodySolver

    flight = flying_bodies(n_bodies, frames, seed=seed)
    truth = flight.trajectories.xyz
    flat = truth.reshape(-1, 3)
    rig = SyntheticRig.around(np.stack([flat.min(0), flat.max(0)]), n_cameras, seed=3)
    cal = rig.calibration
    arrays = CameraArrays(cal.cameras)
    pipeline = MocapPipeline(cal, [], marker_set=flight.marker_set)
    solver = RigidBodySolver(flight.marker_set)
    found = np.zeros((frames, n_bodies), bool)
    pos_err: list[float] = []
    rot_err: list[float] = []
    rng = np.random.default_rng(0)
    for f in range(frames):
        detected, _ = pois_from_truth(cal, truth[f], rng, noise_px=0.1, arrays=arrays)
        _, rec, _ = pipeline.engine.process(detected, f, f / 100.0, pipeline.cameras)
        for b, pose in enumerate(solver.solve(rec)):
            if pose is None:
                continue
            found[f, b] = True
            pos_err.append(float(np.linalg.norm(pose.position_mm - flight.positions[b, f])))
            cos = (np.trace(pose.rotation.T @ flight.rotations[b, f]) - 1) / 2
            rot_err.append(float(np.degrees(np.arccos(np.clip(cos, -1, 1)))))
    return RigidBodyTrial(found, np.array(pos_err), np.array(rot_err))

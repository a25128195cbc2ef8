"""Rigid bodies found by their pattern with no clicks, and their poses solved:
2-5 bodies of 4-6 markers flying and turning fast through a 4-camera rig."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from openmocap_studio.cameras.rig import SyntheticRig
from openmocap_studio.cameras.synth_pois import pois_from_truth
from openmocap_studio.model.marker_set import MarkerSet, Segment
from openmocap_studio.pipeline.labelling.labeller import MarkerSetLabeller
from openmocap_studio.pipeline.labelling.rigid_body import RigidBodySolver
from openmocap_studio.pipeline.reconstruction.triangulation import CameraArrays
from openmocap_studio.pipeline.runner import MocapPipeline

RATE_HZ = 100.0


def _bodies(n_bodies: int, rng: np.random.Generator) -> list[np.ndarray]:
    """Body-frame marker positions (K, 3) mm, 4-6 markers each, 60-160 mm apart."""
    out = []
    for b in range(n_bodies):
        k = 4 + b % 3
        while True:
            pts = rng.uniform(-90, 90, (k, 3))
            d = np.linalg.norm(pts[:, None] - pts[None], axis=2)[np.triu_indices(k, 1)]
            if d.min() > 50:
                break
        out.append(pts - pts.mean(axis=0))
    return out


def _flight(n_bodies: int, frames: int, rng: np.random.Generator):
    """Each body's (F, 3, 3) rotation and (F, 3) position: ~1.5 m/s, ~360 °/s."""
    t = np.arange(frames) / RATE_HZ
    poses = []
    for b in range(n_bodies):
        phase = rng.uniform(0, 2 * np.pi, 3)
        centre = np.array([(b - n_bodies / 2) * 400.0, 0.0, 1200.0])
        pos = centre + np.stack(
            [
                500 * np.sin(2.0 * t + phase[0]),
                500 * np.sin(1.5 * t + phase[1]),
                200 * np.sin(2.5 * t + phase[2]),
            ],
            axis=1,
        )
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        wobble = np.stack([np.sin(t), np.cos(1.3 * t), 0.5 * np.sin(0.7 * t)], 1)
        rotvec = (2 * np.pi * t)[:, None] * axis + 0.5 * wobble
        poses.append((Rotation.from_rotvec(rotvec).as_matrix(), pos))
    return poses


@pytest.mark.parametrize("n_bodies", [2, 5])
def test_rigid_bodies_are_found_with_no_clicks_and_their_poses_solved(n_bodies) -> None:
    rng = np.random.default_rng(n_bodies)
    shapes = _bodies(n_bodies, rng)
    names, positions, segments = [], [], []
    for b, shape in enumerate(shapes):
        body_names = [f"body{b}_{i}" for i in range(len(shape))]
        names += body_names
        positions.append(shape)
        segments.append(Segment(f"body{b}", tuple(body_names), rigid=True))
    marker_set = MarkerSet(tuple(names), np.vstack(positions), tuple(segments))
    frames = 200
    flight = _flight(n_bodies, frames, rng)
    truth = np.zeros((frames, len(names), 3))
    k = 0
    for shape, (rot, pos) in zip(shapes, flight, strict=True):
        truth[:, k : k + len(shape)] = np.einsum("fij,kj->fki", rot, shape) + pos[:, None]
        k += len(shape)
    lo, hi = np.nanmin(truth.reshape(-1, 3), 0), np.nanmax(truth.reshape(-1, 3), 0)
    cal = SyntheticRig.around(np.stack([lo, hi]), 4, seed=3).calibration
    arrays = CameraArrays(cal.cameras)
    pipeline = MocapPipeline(cal, [])
    pipeline.engine.set_labeller(MarkerSetLabeller(cal, [], marker_set))
    solver = RigidBodySolver(marker_set)
    found = np.zeros((frames, n_bodies), bool)
    pos_err, rot_err = [], []
    poi_rng = np.random.default_rng(0)
    for f in range(frames):
        detected, _ = pois_from_truth(cal, truth[f], poi_rng, noise_px=0.1, arrays=arrays)
        _, rec, _ = pipeline.engine.process(detected, f, f / RATE_HZ, pipeline.cameras)
        for b, pose in enumerate(solver.solve(rec)):
            if pose is None:
                continue
            found[f, b] = True
            rot, pos = flight[b][0][f], flight[b][1][f]
            pos_err.append(np.linalg.norm(pose.position_mm - pos))
            cos = (np.trace(pose.rotation.T @ rot) - 1) / 2
            rot_err.append(np.degrees(np.arccos(np.clip(cos, -1, 1))))
    print(
        f"{n_bodies} bodies: found {100 * found.mean():.2f} %, position RMS "
        f"{np.sqrt(np.mean(np.square(pos_err))):.3f} mm, rotation RMS "
        f"{np.sqrt(np.mean(np.square(rot_err))):.3f} deg"
    )
    assert found.mean() >= 0.99
    assert np.sqrt(np.mean(np.square(pos_err))) <= 1.0
    assert np.sqrt(np.mean(np.square(rot_err))) <= 0.5

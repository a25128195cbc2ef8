"""Rigid bodies found by their pattern with no clicks, and their poses solved:
2-5 bodies of 4-6 markers flying and turning fast through a 4-camera rig."""

from __future__ import annotations

import numpy as np
import pytest

from openmocap_studio.cameras.rig import SyntheticRig
from openmocap_studio.cameras.rigid_bodies import flying_bodies
from openmocap_studio.cameras.synth_pois import pois_from_truth
from openmocap_studio.errors import InputError
from openmocap_studio.model.marker_set import MarkerSet, Segment
from openmocap_studio.pipeline.labelling.body_checks import check_rigid_bodies
from openmocap_studio.pipeline.labelling.rigid_body import RigidBodySolver
from openmocap_studio.pipeline.reconstruction.triangulation import CameraArrays
from openmocap_studio.pipeline.runner import MocapPipeline


def pose_errors(n_bodies: int, frames: int = 200, seed: int = 0):
    """(found (F, B) bool, position errors mm, rotation errors deg) with no clicks."""
    flight = flying_bodies(n_bodies, frames, seed=seed)
    truth = flight.trajectories.xyz
    flat = truth.reshape(-1, 3)
    cal = SyntheticRig.around(np.stack([flat.min(0), flat.max(0)]), 4, seed=3).calibration
    arrays = CameraArrays(cal.cameras)
    pipeline = MocapPipeline(cal, [], marker_set=flight.marker_set)
    solver = RigidBodySolver(flight.marker_set)
    found = np.zeros((frames, n_bodies), bool)
    pos_err, rot_err = [], []
    rng = np.random.default_rng(0)
    for f in range(frames):
        detected, _ = pois_from_truth(cal, truth[f], rng, noise_px=0.1, arrays=arrays)
        _, rec, _ = pipeline.engine.process(detected, f, f / 100.0, pipeline.cameras)
        for b, pose in enumerate(solver.solve(rec)):
            if pose is None:
                continue
            found[f, b] = True
            pos_err.append(np.linalg.norm(pose.position_mm - flight.positions[b, f]))
            cos = (np.trace(pose.rotation.T @ flight.rotations[b, f]) - 1) / 2
            rot_err.append(np.degrees(np.arccos(np.clip(cos, -1, 1))))
    return found, np.array(pos_err), np.array(rot_err)


@pytest.mark.parametrize("n_bodies", [2, 5])
def test_rigid_bodies_are_found_with_no_clicks_and_their_poses_solved(n_bodies) -> None:
    found, pos_err, rot_err = pose_errors(n_bodies)
    assert found.mean() >= 0.99
    assert np.sqrt(np.mean(pos_err**2)) <= 1.0
    assert np.sqrt(np.mean(rot_err**2)) <= 0.5


def test_two_bodies_made_too_alike_are_refused() -> None:
    flight = flying_bodies(2, 2)
    ms = flight.marker_set
    twin = ms.positions.copy()
    twin[4:8] = twin[0:4] + 0.5  # body1's first four markers: body0's pattern
    segments = (ms.segments[0], Segment("body1", ms.segments[1].markers[:4], rigid=True))
    alike = MarkerSet(ms.names, twin, segments)
    with pytest.raises(InputError, match=r"body0.*body1|body1.*body0"):
        check_rigid_bodies(alike)

"""Rigid bodies found by their pattern with no clicks, and their poses solved:
2-5 bodies of 4-6 markers flying and turning fast through a 4-camera rig."""

from __future__ import annotations

import numpy as np
import pytest

from openmocap_studio.cameras.rigid_bodies import flying_bodies
from openmocap_studio.errors import InputError
from openmocap_studio.model.body_checks import check_rigid_bodies
from openmocap_studio.model.marker_set import MarkerSet, Segment
from openmocap_studio.pipeline.labelling.trial import run_rigid_body_trial


@pytest.mark.parametrize("n_bodies", [2, 5])
def test_rigid_bodies_are_found_with_no_clicks_and_their_poses_solved(n_bodies) -> None:
    trial = run_rigid_body_trial(n_bodies)
    assert trial.found.mean() >= 0.99
    assert np.sqrt(np.mean(trial.position_mm**2)) <= 1.0
    assert np.sqrt(np.mean(trial.rotation_deg**2)) <= 0.5


def test_two_bodies_made_too_alike_are_refused() -> None:
    flight = flying_bodies(2, 2)
    ms = flight.marker_set
    twin = ms.positions.copy()
    twin[4:8] = twin[0:4] + 0.5  # body1's first four markers: body0's pattern
    segments = (ms.segments[0], Segment("body1", ms.segments[1].markers[:4], rigid=True))
    alike = MarkerSet(ms.names, twin, segments)
    with pytest.raises(InputError, match=r"body0.*body1|body1.*body0"):
        check_rigid_bodies(alike)

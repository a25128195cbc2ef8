"""Paced synthetic cameras of one rig share a time base (cameras/synthetic.py PacingClock)."""

from __future__ import annotations

import pytest

from openmocap_studio.cameras.rig import SyntheticRig
from openmocap_studio.cameras.scenes import scene_from_name_or_file
from openmocap_studio.cameras.synthetic import PacingClock


def test_clock_anchors_once_and_replaces_a_stale_anchor():
    clock = PacingClock()
    assert clock.due(0, 100.0, now=10.0) == 10.0  # the first camera anchors the rig
    # A second camera starting 4 ms later on frame 0 keeps the rig's time base.
    assert clock.due(0, 100.0, now=10.004) == 10.0
    assert clock.due(3, 100.0, now=10.004) == pytest.approx(10.03)
    # Seconds later (a new run): that anchor is stale, the camera anchors again.
    assert clock.due(5, 100.0, now=20.0) == 20.0


def test_rig_cameras_share_one_time_base():
    scene = scene_from_name_or_file("walking", rate_hz=10.0, seed=0)
    rig = SyntheticRig.around(scene, 3, width=160, height=120, seed=0)
    # 10 Hz: the cameras start well within one period of each other.
    cameras = rig.cameras(realtime=True, fps=10.0)
    assert len({id(c.pacing_clock) for c in cameras}) == 1
    for cam in cameras:
        cam.render(0)  # the drawing kernel loaded: reads are quick
    for cam in cameras:
        cam.open()
        assert cam.read() is not None
        cam.close()
    # Frame 0 is due at one time in every camera: the first one's start.
    assert len({cam._clock for cam in cameras}) == 1

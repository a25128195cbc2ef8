"""The labeller on rendered frames of the demo rig (4 cameras round the walking
scene, 100 Hz) when the capture gets only every Nth frame set: a slow machine's
steady cadence is not a stall. Against the scene's ground truth."""

from __future__ import annotations

import numpy as np
import pytest

from openmocap_studio.cameras.rig import SyntheticRig
from openmocap_studio.cameras.scenes import scene_from_name_or_file
from openmocap_studio.model.trajectory import MarkerTrajectories
from openmocap_studio.pipeline.labelling.learn import learn_marker_set
from openmocap_studio.pipeline.runner import MocapPipeline

FRAMES = 240
GROSS_MM = 30.0


@pytest.fixture(scope="module")
def demo():
    scene = scene_from_name_or_file("walking", rate_hz=100.0, seed=0)
    truth = scene.trajectories(FRAMES)
    rig = SyntheticRig.around(scene, 4, seed=0)
    cameras = rig.cameras(realtime=False)
    marker_set = learn_marker_set(
        MarkerTrajectories(truth.names, truth.xyz, truth.rate_hz, truth.units)
    )
    return truth, rig.calibration, cameras, marker_set


@pytest.mark.parametrize("step", [1, 4])
def test_every_nth_frame_set_keeps_its_names(demo, step) -> None:
    """Every ``step``-th frame set only, named by the marker set with no clicks:
    every marker placed within 30 mm of its truth, none misnamed. Before the
    labeller judged gaps by the capture's cadence, each gap of 4 was a "stall",
    every frame set was labelled afresh and 405 of 1 350 marker-frames were misnamed."""
    truth, calibration, cameras, marker_set = demo
    pipeline = MocapPipeline(calibration, [], None, marker_set)
    names = list(truth.names)
    placed = gross = cells = 0
    for index in range(0, FRAMES, step):
        images = {cam.camera_id: cam.render(index) for cam in cameras}
        rec = pipeline.process(images, index, index / 100.0).reconstruction
        for j, name in enumerate(rec.names):
            if name not in names or not np.isfinite(rec.xyz[j]).all():
                continue
            error = np.linalg.norm(rec.xyz[j] - truth.xyz[index, names.index(name)])
            gross += int(error > GROSS_MM)
            placed += int(error <= GROSS_MM)
        cells += len(names)
    assert gross == 0
    assert placed / cells >= 0.95

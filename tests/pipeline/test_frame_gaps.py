"""Frame sets left out (an overloaded capture): the labels survive the gaps."""

from __future__ import annotations

import numpy as np
import pytest

from openmocap_studio.cameras.rig import SyntheticRig
from openmocap_studio.model.pois import POIs
from openmocap_studio.pipeline.runner import MocapPipeline, PipelineSettings

VELOCITY_MM = np.array([14.0, 6.0, -3.0])  # per frame: ~3 px per frame in each view
FAST_MM = 3.0 * VELOCITY_MM  # ~9 px per frame


def _grid_rig() -> tuple[SyntheticRig, np.ndarray]:
    """A 4-camera rig round a volume, and 9 markers 200 mm apart in it (a grid that
    moves at VELOCITY_MM per frame from one side of the volume)."""
    lo, hi = np.array([-1200.0, -1200.0, 0.0]), np.array([1200.0, 1200.0, 1800.0])
    rig = SyntheticRig.around(np.stack([lo, hi]), 4, seed=3)
    grid = np.array([[x, y, 0.0] for x in (-200, 0, 200) for y in (-200, 0, 200)], np.float64)
    start = np.array([-600.0, -250.0, 1000.0]) + grid
    return rig, start


def _run(keep, tracker: str, frames: int = 80, feedback: bool = True, velocity=VELOCITY_MM):
    """Process frame sets ``i`` with ``keep(i)`` (frame 0 always: the clicks) of the
    moving grid; returns, per processed frame after 5, the markers within 5 mm of
    the truth (all named, in order)."""
    rig, start = _grid_rig()
    cal = rig.calibration
    names = [f"m{k}" for k in range(len(start))]
    pipeline = MocapPipeline(cal, names, PipelineSettings(tracker=tracker, feedback=feedback))
    rng = np.random.default_rng(0)
    good = []
    for i in range(frames):
        if i > 0 and not keep(i):
            continue
        xyz = start + velocity * i
        detected = {}
        for cam in cal.cameras:
            px = cam.project(xyz)
            ok = np.all(np.isfinite(px), axis=1) & cam.in_image(px)
            pts = px[ok] + rng.normal(0.0, 0.05, (int(ok.sum()), 2))
            order = rng.permutation(len(pts))
            detected[cam.id] = POIs(pts[order], np.full(len(pts), 9.0), np.full(len(pts), 255.0))
            if i == 0:
                clicks = [(names[m], *map(float, px[m])) for m in np.flatnonzero(ok)]
                pipeline.engine.schedule_clicks(0, {cam.id: clicks})
        _, rec, _ = pipeline.engine.process(detected, i, i / 60.0, pipeline.cameras)
        if i > 5:
            d = np.linalg.norm(rec.xyz - xyz, axis=1)
            good.append(int(np.sum(d < 5.0)))
    return good, len(start)


@pytest.mark.parametrize("tracker", ["alpha-beta", "kalman"])
@pytest.mark.parametrize(
    "keep",
    [
        pytest.param(lambda i: True, id="all"),
        pytest.param(lambda i: i % 2 == 0, id="every-2nd"),
        pytest.param(lambda i: i % 3 == 0, id="every-3rd"),
        pytest.param(lambda i: i % 8 < 3, id="3-of-8"),
    ],
)
def test_labels_survive_frame_sets_left_out(keep, tracker: str) -> None:
    """Every marker is placed right in every frame set processed, however many frame
    sets were left out before it."""
    good, n = _run(keep, tracker)
    assert good and min(good) == n, good


@pytest.mark.parametrize("tracker", ["alpha-beta", "kalman"])
@pytest.mark.parametrize(
    "keep",
    [
        pytest.param(lambda i: i % 3 == 0, id="every-3rd"),
        pytest.param(lambda i: i % 8 < 3, id="3-of-8"),
    ],
)
def test_the_trackers_alone_predict_over_the_frames_left_out(keep, tracker: str) -> None:
    """Without the 3D feedback (no hints: each camera's tracker on its own), markers
    ~9 px per frame: a tracker that took the 6 frames of a 3-of-8 gap for one would
    look ~45 px behind the marker (past its search radius); counting frames, it
    looks where the marker is."""
    good, n = _run(keep, tracker, frames=60, feedback=False, velocity=FAST_MM)
    assert good and min(good) == n, good

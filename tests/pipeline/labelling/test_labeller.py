"""The labeller on a real walk (OpenSim gait2354, 41 markers, 60 Hz) seen through a
synthetic rig: POIs from the true markers (pois_from_truth), so every number is
against ground truth."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from openmocap_studio.cameras.rig import SyntheticRig
from openmocap_studio.cameras.scenes import TrajectoryScene
from openmocap_studio.cameras.synth_pois import pois_from_truth
from openmocap_studio.model.trajectory import MarkerTrajectories
from openmocap_studio.pipeline.labelling.labeller import (
    LABELLERS,
    MarkerSetLabeller,
    NoLabeller,
)
from openmocap_studio.pipeline.labelling.learn import learn_marker_set
from openmocap_studio.pipeline.reconstruction.triangulation import CameraArrays
from openmocap_studio.pipeline.runner import MocapPipeline

WALK = Path(__file__).parents[2] / "data" / "opensim_gait2354_subject01_walk1.trc"
GROSS_MM = 30.0


@pytest.fixture(scope="module")
def walk() -> MarkerTrajectories:
    """The walk as the scene places it in the rig's world (Z up, on the floor)."""
    return TrajectoryScene.from_file(WALK).trajectories()


def _run(walk, n_cameras, frames, *, marker_set=None, clicks_at=None, stall=(), drop=0.0):
    """Run the frame-set engine over ``frames`` → (errors (F, M) mm NaN where not
    placed, seen by >= 2 cameras (F, M) bool, per-frame names placed by the labeller)."""
    scene = TrajectoryScene.from_file(WALK)
    rig = SyntheticRig.around(scene, n_cameras, seed=1)
    cal = rig.calibration
    arrays = CameraArrays(cal.cameras)
    names = walk.names
    rng = np.random.default_rng(0)
    drops = np.random.default_rng(5)
    pipeline = MocapPipeline(cal, names if clicks_at is not None else [])
    pipeline.engine.set_labeller(MarkerSetLabeller(cal, [], marker_set))
    if clicks_at is not None:
        _, visible = pois_from_truth(cal, walk.xyz[clicks_at], rng, noise_px=0.0, arrays=arrays)
        px = arrays.project(walk.xyz[clicks_at])
        pipeline.engine.schedule_clicks(
            clicks_at,
            {
                cam.id: [(n, *px[c, m]) for m, n in enumerate(names) if visible[c, m]]
                for c, cam in enumerate(cal.cameras)
            },
        )
    errors = np.full((len(frames), len(names)), np.nan)
    seen2 = np.zeros((len(frames), len(names)), bool)
    for row, f in enumerate(frames):
        detected, visible = pois_from_truth(cal, walk.xyz[f], rng, arrays=arrays)
        seen2[row] = visible.sum(axis=0) >= 2
        if f in stall:
            continue
        for cam_id in list(detected):
            if drops.random() < drop:
                detected[cam_id] = None
        _, rec, _ = pipeline.engine.process(detected, f, f / walk.rate_hz, pipeline.cameras)
        order = [rec.names.index(n) for n in names]
        errors[row] = np.linalg.norm(rec.xyz[order] - walk.xyz[f], axis=1)
    return errors, seen2


def test_labellers_are_registered() -> None:
    assert set(LABELLERS.names) >= {"marker-set", "none"}
    assert LABELLERS.get("none") is NoLabeller


@pytest.mark.parametrize("n_cameras", [4, 8])
def test_a_learned_marker_set_labels_another_stretch_with_no_clicks(walk, n_cameras) -> None:
    """Learned from frames 0-69, frames 80-150 are labelled from their first frame."""
    learned = learn_marker_set(
        MarkerTrajectories(walk.names, walk.xyz[:70], walk.rate_hz, walk.units)
    )
    frames = range(80, walk.n_frames)
    errors, seen2 = _run(walk, n_cameras, frames, marker_set=learned)
    placed = np.isfinite(errors)
    assert np.sum(errors[placed] > GROSS_MM) == 0
    assert np.sqrt(np.mean(errors[placed] ** 2)) <= 1.0
    assert (placed & seen2).sum() / seen2.sum() >= 0.98
    # Labelled from the first frame set on.
    assert (placed[0] & seen2[0]).sum() >= 0.9 * seen2[0].sum()


@pytest.mark.parametrize(
    ("stall", "with_marker_set"),
    [
        (5, True),
        (20, True),
        (50, True),
        (5, False),
        pytest.param(
            20,
            False,
            marks=pytest.mark.xfail(
                reason="clicks only, 20-frame stall: 0 gross but ~93 % found again (the "
                "clicks teach only the tight pairs)",
                strict=False,
            ),
        ),
        pytest.param(
            50,
            False,
            marks=pytest.mark.xfail(
                reason="clicks only, 50-frame stall: ~100 marker-frames > 30 mm (what the "
                "clicks taught in 75 frames does not place every marker afresh)",
                strict=False,
            ),
        ),
    ],
)
def test_a_stall_in_every_camera_is_recovered_from(walk, stall, with_marker_set) -> None:
    """Clicks at frame 0 (and a marker set learned from frames 0-69, or none: it
    learns one on the fly); every camera loses ``stall`` frames from frame 75, and
    2 % of the camera frames are dropped."""
    learned = learn_marker_set(
        MarkerTrajectories(walk.names, walk.xyz[:70], walk.rate_hz, walk.units)
    )
    frames = range(0, walk.n_frames)
    stalled = set(range(75, 75 + stall))
    errors, seen2 = _run(
        walk,
        4,
        frames,
        marker_set=learned if with_marker_set else None,
        clicks_at=0,
        stall=stalled,
        drop=0.02,
    )
    placed = np.isfinite(errors)
    assert np.sum(errors[placed] > GROSS_MM) == 0
    after = 75 + stall + 5  # found again within 5 frames of the stall
    rest = slice(after, None)
    assert (placed[rest] & seen2[rest]).sum() / seen2[rest].sum() >= 0.97


def test_no_labeller_keeps_the_clicks_path(walk) -> None:
    """The "none" labeller changes nothing: the clicks' result, frame for frame."""
    scene = TrajectoryScene.from_file(WALK)
    cal = SyntheticRig.around(scene, 4, seed=1).calibration
    outputs = []
    for labeller in (None, NoLabeller(cal, walk.names)):
        rng = np.random.default_rng(0)
        pipeline = MocapPipeline(cal, walk.names)
        pipeline.engine.set_labeller(labeller)
        px = CameraArrays(cal.cameras).project(walk.xyz[0])
        _, visible = pois_from_truth(cal, walk.xyz[0], np.random.default_rng(1), noise_px=0.0)
        pipeline.engine.schedule_clicks(
            0,
            {
                cam.id: [(n, *px[c, m]) for m, n in enumerate(walk.names) if visible[c, m]]
                for c, cam in enumerate(cal.cameras)
            },
        )
        xyz = []
        for f in range(30):
            detected, _ = pois_from_truth(cal, walk.xyz[f], rng)
            _, rec, _ = pipeline.engine.process(detected, f, f / 60, pipeline.cameras)
            xyz.append(rec.xyz)
        outputs.append(np.array(xyz))
    np.testing.assert_array_equal(outputs[0], outputs[1])

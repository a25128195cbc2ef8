"""The labeller on a real walk (OpenSim gait2354, 41 markers, 60 Hz) seen through
synthetic rigs (pipeline/labelling/trial.py: a perfect detector on the true
markers), so every number is against ground truth."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from openmocap_studio.cameras.rig import SyntheticRig
from openmocap_studio.cameras.scenes import TrajectoryScene
from openmocap_studio.model.trajectory import MarkerTrajectories
from openmocap_studio.pipeline.labelling.labeller import LABELLERS, NoLabeller, is_stall
from openmocap_studio.pipeline.labelling.learn import learn_marker_set
from openmocap_studio.pipeline.labelling.trial import run_trial
from openmocap_studio.pipeline.runner import PipelineSettings

WALK = Path(__file__).parents[2] / "data" / "opensim_gait2354_subject01_walk1.trc"


@pytest.fixture(scope="module")
def walk() -> MarkerTrajectories:
    """The walk as the scene places it in the rig's world (Z up, on the floor)."""
    return TrajectoryScene.from_file(WALK).trajectories()


@pytest.fixture(scope="module")
def learned(walk):
    """The subject's marker set, learned from frames 0-69."""
    return learn_marker_set(MarkerTrajectories(walk.names, walk.xyz[:70], walk.rate_hz, walk.units))


def _rig(n_cameras: int):
    return SyntheticRig.around(TrajectoryScene.from_file(WALK), n_cameras, seed=1).calibration


def test_labellers_are_registered() -> None:
    assert set(LABELLERS.names) >= {"marker-set", "none"}
    assert LABELLERS.get("none") is NoLabeller


@pytest.mark.parametrize("n_cameras", [4, 8])
def test_a_learned_marker_set_labels_another_stretch_with_no_clicks(
    walk, learned, n_cameras
) -> None:
    """Learned from frames 0-69, frames 80-150 are labelled from their first frame."""
    trial = run_trial(walk, _rig(n_cameras), range(80, walk.n_frames), marker_set=learned)
    assert trial.gross() == 0
    assert trial.rms_mm() <= 1.0
    assert trial.coverage() >= 0.98
    assert trial.frames_to_label(0.9) == 0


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
                reason="clicks only, 50-frame stall: 0 gross, 97.4 % found again within 5 "
                "frames (bench_labelling --quick), at the edge of the 97 % asked (96.98 % "
                "before a second lone view could spread a name)",
                strict=False,
            ),
        ),
    ],
)
def test_a_stall_in_every_camera_is_recovered_from(walk, learned, stall, with_marker_set) -> None:
    """Clicks at frame 0 (and the learned marker set, or none: it learns one on the
    fly); every camera loses ``stall`` frames from frame 75, and 2 % of the camera
    frames are dropped."""
    trial = run_trial(
        walk,
        _rig(4),
        range(walk.n_frames),
        marker_set=learned if with_marker_set else None,
        clicks_at=0,
        stall=range(75, 75 + stall),
        drop=0.02,
    )
    assert trial.gross() == 0
    rest = slice(75 + stall + 5, None)  # found again within 5 frames of the stall
    assert trial.coverage(rest) >= 0.97


def test_a_gap_is_a_stall_beyond_the_captures_own_cadence() -> None:
    assert not is_stall(3, [1] * 20, 3)  # not over the minimum
    assert is_stall(4, [1] * 20, 3)  # after frame-by-frame tracking
    assert is_stall(20, [], 3)  # nothing to compare with yet
    assert not is_stall(4, [4] * 20, 3)  # every 4th frame is the cadence
    assert not is_stall(21, [1, 21] * 10, 3)  # bursts of 2 frames: still the cadence
    assert is_stall(40, [4] * 20, 3)  # a stall of a capture at every 4th frame


def test_with_clicks_only_and_no_stall_the_clicks_path_is_unchanged(walk) -> None:
    """Without a marker set the labeller only learns until a stall: the result is the
    "none" labeller's (the paper's clicks path), frame for frame."""
    cal = _rig(4)
    results = [
        run_trial(walk, cal, range(60), clicks_at=0, settings=PipelineSettings(labeller=name))
        for name in ("none", "marker-set")
    ]
    np.testing.assert_array_equal(results[0].errors, results[1].errors)
    assert results[0].gross() == 0


def test_offline_with_clicks_only_what_only_a_display_needs_changes_no_name(walk) -> None:
    """``process`` (nobody watching) skips the clicks-only checks and searches that
    only feed the grey points and confidences: through a 20-frame stall and 2 %
    drops every marker-frame comes out as with a display watching."""
    cal = _rig(4)
    runs = [
        run_trial(walk, cal, range(120), clicks_at=0, stall=range(60, 80), drop=0.02, watched=w)
        for w in (True, False)
    ]
    np.testing.assert_array_equal(runs[0].errors, runs[1].errors)
    assert np.isfinite(runs[0].errors[90:]).mean() >= 0.8  # names came back after the stall


def test_a_blob_well_over_its_cameras_median_area_is_merged() -> None:
    from openmocap_studio.pipeline.labelling.labeller import merged_blobs

    area = np.array([30.0, 34.0, 28.0, 31.0, 60.0, 45.0])
    assert merged_blobs(area).tolist() == [False, False, False, False, True, False]
    assert merged_blobs(np.array([30.0, 90.0])).tolist() == [False, False]  # too few to tell

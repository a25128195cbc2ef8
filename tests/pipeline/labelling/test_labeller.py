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


def _taught(names: list[str], layout: np.ndarray, noise_mm: float, seed: int):
    """A labeller with no marker set that learned ``layout`` ``(M, 3)`` mm from the
    clicks: 20 frame sets with ``noise_mm`` of noise."""
    from openmocap_studio.pipeline.labelling.labeller import MarkerSetLabeller

    labeller = MarkerSetLabeller(_rig(4), names)
    rng = np.random.default_rng(seed)
    for _ in range(20):
        labeller._stats.add(
            layout + rng.normal(0, noise_mm, layout.shape), np.ones(len(names), bool)
        )
    return labeller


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
        (20, False),
        (50, False),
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
    """Without a marker set the labeller only learns until a stall (and undoes swaps,
    which this walk has none of): the result is the "none" labeller's (the paper's
    clicks path), frame for frame."""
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


@pytest.mark.parametrize(
    ("anchors", "expected"),
    [
        # One named 60 mm from the upper marker, 108 mm from the rear one.
        ([(0.0, -60.0, 0.0), (87.0, 24.0, 250.0)], [0, 1, 2]),
        # On the plane halfway between the two that swap: nothing tells them apart.
        ([(0.0, 24.0, 300.0), (50.0, 24.0, -300.0)], None),
    ],
)
def test_a_group_that_fits_two_ways_is_told_by_its_distances_to_the_named(
    anchors, expected
) -> None:
    """Three markers whose shape alone fits upper and rear swapped (a shank after a
    stall) are placed by their learned distances to two named markers, when those
    tell; otherwise not at all."""
    names = ["Upper", "Front", "Rear", "X", "Y"]
    # Front as far from Upper as from Rear: swapped, the shape is the same.
    layout = np.array([(0.0, 0.0, 0.0), (87.0, 24.0, 0.0), (0.0, 48.0, 0.0), *anchors])
    labeller = _taught(names, layout, 0.3, seed=0)
    slots = np.array([labeller.names.index(n) for n in names[:3]])
    assignment = {labeller.names.index("X"): 3, labeller.names.index("Y"): 4}
    free = np.array([0, 1, 2])
    right, swapped = np.array([0, 1, 2]), np.array([2, 1, 0])
    told = labeller._told_by_distances(slots, free, [swapped, right], layout, assignment)
    if expected is None:
        assert told is None
    else:
        np.testing.assert_array_equal(told, expected)


@pytest.mark.parametrize(("offset_mm", "dropped"), [(0.0, False), (3.0, False), (45.0, True)])
def test_a_marker_placed_again_off_what_the_clicks_taught_is_dropped(offset_mm, dropped) -> None:
    """With clicks only, a marker placed again after frames unplaced is checked
    against the distances learned while it was named: on a neighbour 45 mm away
    (a toe's labels slid through a merge) it loses its name; where it belongs, or
    within noise of it, it keeps it. A marker that stayed placed is not judged."""
    layout = np.array(
        [(0.0, 0.0, 0.0), (110.0, 10.0, 20.0), (150.0, 50.0, 0.0), (260.0, 0.0, 0.0), (0, 0, 400)]
    )
    labeller = _taught(["Heel", "Midfoot", "Lat", "Tip", "Knee"], layout, 0.5, seed=1)
    xyz = layout.copy()
    xyz[3] -= (offset_mm, 0.0, 0.0)  # Tip, placed again: towards the heel
    slot = labeller.names.index("Tip")
    back = np.zeros(len(labeller.names), bool)
    back[slot] = True
    valid = np.ones(len(labeller.names), bool)
    assert (slot in labeller._misplaced(xyz, valid, back)) is dropped
    assert not len(labeller._misplaced(xyz, valid, np.zeros_like(back)))
    # Searched for again: the name goes only to a point that fits within 2 spreads.
    from openmocap_studio.pipeline.labelling.anonymous import AnonymousPoints

    points = AnonymousPoints(xyz[3:4], np.zeros(1), np.zeros((1, 4), np.int64), -np.ones(1, int))
    unplaced = valid.copy()
    unplaced[slot] = False
    kept = labeller._fitting({slot: 0}, points, np.where(unplaced[:, None], xyz, np.nan), unplaced)
    assert (slot not in kept) is dropped


@pytest.mark.parametrize("swap", [("Toe", "Midfoot"), ("Heel", "Knee"), None])
def test_two_named_markers_that_swapped_points_are_swapped_back(swap) -> None:
    """With clicks only, two named markers on each other's points (a toe and the
    midfoot marker 70 mm behind it, where the foot moves that far a frame) break
    their distances to every other marker: they get their points back, and no
    name is dropped. Points within noise of the layout are left as they are."""
    layout = np.array(
        [(0.0, 0.0, 0.0), (110.0, 10.0, 20.0), (150.0, 50.0, 0.0), (180.0, 0.0, 0.0), (0, 0, 400)]
    )
    names = ["Heel", "Midfoot", "Lat", "Toe", "Knee"]
    labeller = _taught(names, layout, 0.5, seed=2)
    xyz = layout + np.random.default_rng(3).normal(0.0, 0.5, layout.shape)
    valid = np.ones(len(names), bool)
    if swap is None:
        assert labeller._swap_back(xyz, valid) == {}
        return
    a, b = (labeller.names.index(n) for n in swap)
    swapped = xyz.copy()
    swapped[[a, b]] = xyz[[b, a]]
    back = labeller._swap_back(swapped, valid)
    assert set(back) == {a, b}
    np.testing.assert_array_equal(back[a], xyz[a])
    np.testing.assert_array_equal(back[b], xyz[b])


def test_a_swap_undone_moves_both_names_in_the_reconstruction_and_the_trackers() -> None:
    """Through ``label`` (a frame set of a capture with clicks only): the two names
    are at their right points in the reconstruction it returns, and every camera
    that sees them gets a repair moving its labels there."""
    from openmocap_studio.model.reconstruction import Reconstruction

    layout = np.array(
        [(0.0, 0.0, 900.0), (110.0, 10.0, 920.0), (150.0, 50.0, 900.0), (180, 0, 900), (0, 0, 1300)]
    )
    names = ["Heel", "Midfoot", "Lat", "Toe", "Knee"]
    labeller = _taught(names, layout, 0.5, seed=2)
    labeller.watched = False  # as offline: nothing but the swap check can act
    swapped = layout.copy()
    swapped[[1, 3]] = layout[[3, 1]]
    ids = labeller.calibration.ids
    rec = Reconstruction(0, 0.0, tuple(names), swapped, np.zeros(5), ids)
    none = [np.zeros((0, 2)) for _ in ids]
    result = labeller.label(rec, none, [np.zeros(0, bool) for _ in ids], none)
    np.testing.assert_array_equal(result.reconstruction.xyz, layout)
    assert set(result.named) == {"Midfoot", "Toe"} and not result.dropped
    seen = [c for c in ids if set(result.repairs.get(c, {})) == {"Midfoot", "Toe"}]
    assert seen, result.repairs


def test_the_frame_set_right_after_the_clicks_teaches_nothing() -> None:
    """What the clicks teach starts from their own frame set; the next one, where
    no velocity is known yet (a running foot's labels slid one marker along there),
    is left out, and learning goes on every second frame set after it."""
    from openmocap_studio.model.reconstruction import Reconstruction
    from openmocap_studio.pipeline.labelling.labeller import MarkerSetLabeller

    layout = np.array([(0.0, 0.0, 900.0), (110.0, 10.0, 920.0), (150.0, 50.0, 900.0)])
    names = ("Heel", "Midfoot", "Toe")
    labeller = MarkerSetLabeller(_rig(4), names)
    labeller.watched = False
    ids = labeller.calibration.ids
    none = [np.zeros((0, 2)) for _ in ids]
    counts = []
    for index in range(5):
        xyz = layout.copy()
        if index == 1:
            xyz[1] = layout[2]  # the midfoot's labels on the toe's point
        rec = Reconstruction(index, index / 60, names, xyz, np.zeros(3), ids)
        labeller.label(rec, none, [np.zeros(0, bool) for _ in ids], none)
        counts.append(int(labeller._stats.count[0, 1]))
    assert counts == [1, 1, 1, 2, 2]
    assert labeller._stats.total[0, 1] == pytest.approx(2 * np.linalg.norm(layout[1] - layout[0]))


@pytest.mark.parametrize("offset_mm", [0.0, 40.0])
def test_with_clicks_only_a_marker_every_tracker_lost_is_named_again_where_it_fits(
    walk, offset_mm
) -> None:
    """A named marker no tracker holds any more (a toe merged with the next one) is
    looked for every 10th frame set: named again on a point of three views or more
    that fits what the clicks taught within 2 spreads (its own place), not on one
    40 mm off it."""
    from openmocap_studio.model.reconstruction import Reconstruction
    from openmocap_studio.pipeline.labelling.labeller import MarkerSetLabeller

    names = ("R.Heel", "R.Midfoot.Sup", "R.Toe.Lat", "R.Toe.Tip", "R.Shank.Upper")
    layout = walk.xyz[0, [walk.names.index(n) for n in names]]
    cal = _rig(4)
    labeller = MarkerSetLabeller(cal, names)
    labeller.watched = False
    arrays = labeller._arrays
    ids = cal.ids
    lost = names.index("R.Toe.Tip")
    found = []
    for index in range(32):
        xyz = layout.copy()
        here = layout.copy()
        if index >= 25:  # every tracker lost the toe: its blob is free in every view
            xyz[lost] = np.nan
            here[lost] += (offset_mm, 0.0, 0.0)
        px = arrays.project(here)  # (C, 5, 2)
        held = [np.isfinite(xyz).all(axis=1) for _ in ids]
        area = [np.full(len(names), 30.0) for _ in ids]
        rec = Reconstruction(index, index / 60, names, xyz, np.zeros(len(names)), ids)
        result = labeller.label(rec, list(px), held, area)
        if "R.Toe.Tip" in result.named:
            found.append(index)
            np.testing.assert_allclose(result.reconstruction.xyz[lost], layout[lost], atol=1e-6)
    assert found == ([30] if offset_mm == 0.0 else [])


@pytest.mark.parametrize(("offset_mm", "dropped"), [(0.0, False), (5.0, False), (130.0, True)])
def test_a_return_before_anything_was_learned_but_the_clicks_frame(offset_mm, dropped) -> None:
    """One sample of each distance (the clicks' own frame set): the spread is taken
    as 5 % of the distance, so a foot marker back 130 mm off three frames after
    the clicks is dropped, and one back where it was (or 5 mm off) is kept."""
    from openmocap_studio.pipeline.labelling.labeller import MarkerSetLabeller

    names = ["Heel", "Midfoot", "Lat", "Tip", "Knee", "Hip"]
    labeller = MarkerSetLabeller(_rig(4), names)
    layout = np.array(
        [(0, 0, 0), (110, 10, 20), (150, 50, 0), (260, 0, 0), (0, 0, 450), (0, 0, 900)], float
    )
    labeller._stats.add(layout, np.ones(6, bool))
    xyz = layout.copy()
    xyz[1] += (offset_mm, 0.0, 0.0)  # Midfoot, placed again
    slot = labeller.names.index("Midfoot")
    back = np.zeros(len(labeller.names), bool)
    back[slot] = True
    valid = np.ones(len(labeller.names), bool)
    assert (slot in labeller._misplaced(xyz, valid, back)) is dropped


def _shank_labeller():
    """A labeller that learned a shank (Upper, Front, Rear: the same triangle with
    upper and rear swapped) with a knee and an ankle marker, from 20 frame sets."""
    layout = np.array(
        [(0.0, 0.0, 300.0), (87.0, 24.0, 300.0), (0.0, 48.0, 300.0), (0, 0, 420), (0, 20, 0)]
    )
    return _taught(["Upper", "Front", "Rear", "Knee", "Ankle"], layout, 0.3, seed=2), layout


@pytest.mark.parametrize(("anchors", "told"), [(("Knee", "Ankle"), True), ((), False)])
def test_two_markers_of_a_named_group_are_placed_by_their_distances(anchors, told) -> None:
    """Two of a group unnamed (a shank's upper and rear after a stall) fit each
    other's points alike: the two placements are told apart by the distances to
    the named markers, and with nothing that tells, neither is taken."""
    labeller, layout = _shank_labeller()
    names = labeller.names
    slots = np.array([names.index("Upper"), names.index("Rear")])
    named = ["Front", *anchors]
    assignment = {names.index(n): k for k, n in enumerate(named)}
    points = np.vstack([layout[[names.index(n) for n in named]], layout[[2, 0]]])  # Rear, Upper
    found = labeller._match_segment(labeller.bounds(), slots, points, assignment)
    if told:
        k = len(named)
        assert found == {names.index("Rear"): k, names.index("Upper"): k + 1}
    else:
        assert found == {}


@pytest.mark.parametrize(("free_at", "moved"), [("Upper", True), ("nowhere near", False)])
def test_a_return_that_fits_doubtfully_moves_to_a_point_that_fits_clearly_better(
    free_at, moved
) -> None:
    """A marker placed again on its neighbour's point (Upper on Rear's, 48 mm off:
    the neighbour unnamed) is moved to a free point where it fits what the clicks
    taught clearly better; with no such point it stays (its misfit alone is not
    enough to drop it)."""
    from openmocap_studio.pipeline.labelling.anonymous import AnonymousPoints

    labeller, layout = _shank_labeller()
    names = labeller.names
    upper = names.index("Upper")
    xyz = layout.copy()
    xyz[upper] = layout[names.index("Rear")]
    valid = np.ones(len(names), bool)
    valid[names.index("Rear")] = False
    xyz[~valid] = np.nan
    misfit = labeller._misfits(xyz, valid, np.array([upper]))[0]
    assert 2.0 < misfit <= 4.0  # doubtful: not off enough to be dropped
    where = layout[upper] if free_at == "Upper" else layout[upper] + (0.0, 0.0, 400.0)
    points = AnonymousPoints(where[None], np.zeros(1), np.zeros((1, 4), np.int64), -np.ones(1, int))
    got = labeller._moved_to_better({upper: misfit}, {}, points, np.ones(1, bool), xyz, valid)
    assert got == ({upper: 0} if moved else {})
    assert labeller._misfits(np.where(valid[:, None], layout, np.nan), valid, [upper])[0] < 2.0


def test_the_forward_pass_starts_from_what_the_backward_pass_learned() -> None:
    """Labels at a middle frame: the forward pass's labeller takes over the pair
    distances the backward pass learned from the clicks (they hold both ways in
    time), so a marker placed again early in it can be judged."""
    from openmocap_studio.pipeline.labelling.labeller import MarkerSetLabeller

    backward = MarkerSetLabeller(_rig(4), ["A", "B", "C"])
    forward = MarkerSetLabeller(_rig(4), ["C", "A", "B", "D"])
    layout = np.array([(0.0, 0.0, 0.0), (100.0, 0.0, 0.0), (0.0, 50.0, 0.0)])
    for _ in range(12):
        backward._stats.add(layout, np.ones(3, bool))
    forward.continue_from(backward)
    mean, _ = forward._moments()
    a, c, d = (forward.names.index(n) for n in "ACD")
    assert mean[a, c] == pytest.approx(50.0)
    assert np.isnan(mean[a, d])  # D was not in the backward pass


def test_a_blob_well_over_its_cameras_median_area_is_merged() -> None:
    from openmocap_studio.pipeline.labelling.labeller import merged_blobs

    area = np.array([30.0, 34.0, 28.0, 31.0, 60.0, 45.0])
    assert merged_blobs(area).tolist() == [False, False, False, False, True, False]
    assert merged_blobs(np.array([30.0, 90.0])).tolist() == [False, False]  # too few to tell


@pytest.mark.parametrize("missing", [("cam0", "cam1"), ("cam0", "cam3")])
def test_after_a_stall_two_views_alone_name_nothing_until_a_third_is_back(missing) -> None:
    """The demo walker, no clicks: every camera stalls 20 frames, and the first
    frame set after it comes from two of the four cameras only (the others a frame
    late, as live). Labelled afresh from those two views, it was named wrong,
    for good (75 marker-frames off by > 30 mm); now that frame set names nothing,
    and with every camera back everyone is named right within three frame sets."""
    from openmocap_studio.cameras.scenes import WalkingScene
    from openmocap_studio.pipeline.runner import MocapPipeline

    fps, stall_at = 100.0, 60
    scene = WalkingScene(rate_hz=fps)
    rig = SyntheticRig.around(scene, 4)
    cams = rig.cameras(realtime=False, fps=fps, loop=True)
    pipeline = MocapPipeline(rig.calibration, [], None, learn_marker_set(scene.trajectories(300)))
    labeller = pipeline.engine.labeller
    labeller.watched = labeller.realtime = True  # live: a display, the live cadence
    placed = {}
    for cam in cams:
        cam.open()
    for f in [*range(stall_at), *range(stall_at + 20, stall_at + 27)]:
        images = {}
        for cam in cams:
            cam.seek(f)
            images[cam.camera_id] = cam.read().image
        if f == stall_at + 20:
            images.update(dict.fromkeys(missing))
        rec = pipeline.process(images, f, f / fps).reconstruction
        err = np.linalg.norm(
            rec.xyz[[rec.names.index(n) for n in scene.names]] - scene.positions(f), axis=1
        )
        ok = np.isfinite(err)
        assert np.all(err[ok] < 30.0), (f, err)  # never a wrong name
        placed[f] = ok.mean()
    assert placed[stall_at - 1] == 1.0 and placed[stall_at + 20] == 0.0
    assert all(placed[f] >= 0.95 for f in range(stall_at + 23, stall_at + 27))

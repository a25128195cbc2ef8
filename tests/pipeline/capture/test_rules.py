"""The capture stage's rules on tiny arrays (2 cameras x 3 markers, px)."""

from __future__ import annotations

import numpy as np
import pytest

from openmocap_studio.errors import InputError
from openmocap_studio.model.reconstruction import Reconstruction
from openmocap_studio.pipeline.capture import rules
from openmocap_studio.pipeline.capture.params import CaptureParams

NAN = np.nan


def test_lost_markers_have_no_prediction_in_any_camera() -> None:
    predicted = np.array(
        [[[1.0, 1.0], [NAN, NAN], [NAN, NAN]], [[NAN, NAN], [2.0, 2.0], [NAN, NAN]]]
    )
    assert rules.lost_markers(predicted).tolist() == [False, False, True]


def test_trust_lasts_trust_frames_or_longer_for_a_fresh_click() -> None:
    unconfirmed = np.array([[0, 3, 4, 9], [11, rules.NEVER, 2, 10]])
    ever = np.array([True, True, True, False])
    got = rules.trusted_views(unconfirmed, ever, trust_frames=3, trust_new_frames=10)
    assert got.tolist() == [[True, True, False, True], [False, False, True, True]]


def _isolated_after(
    before: np.ndarray, xy: list[list[float]], areas: list[float], label_at: int = 0
) -> bool:
    """One camera, one marker held (not afresh) at POI ``label_at`` of ``xy``."""
    held = np.ones((1, 1), bool)
    points = np.array(xy, np.float64)[label_at].reshape(1, 1, 2)
    area = np.array([[areas[label_at]]], np.float64)
    out = rules.update_isolated(
        before, held, held, held, points, area,
        [np.array(xy, np.float64)], [np.array(areas, np.float64)], 1.3, np.ones(1, bool),
    )  # fmt: skip
    return bool(out[0, 0])


def test_a_click_stays_isolated_while_its_blob_is_alone_and_normal_sized() -> None:
    yes = np.ones((1, 1), bool)
    alone = [[100.0, 100.0], [200.0, 100.0], [100.0, 300.0]]
    assert _isolated_after(yes, alone, [40.0, 40.0, 40.0])
    # A blob 1.5 times the camera's usual size holds two markers: no longer.
    assert not _isolated_after(yes, alone, [60.0, 40.0, 40.0])
    # Another POI within two diameters (radius 3.6 px: 14 px) could take the label.
    near = [[100.0, 100.0], [110.0, 100.0], [100.0, 300.0]]
    assert not _isolated_after(yes, near, [40.0, 40.0, 40.0])
    # Once lost, it stays lost, however alone the blob is now.
    assert not _isolated_after(np.zeros((1, 1), bool), alone, [40.0, 40.0, 40.0])


def test_isolation_starts_at_a_fresh_label_and_ends_when_it_coasts() -> None:
    held = np.array([[True, True]])
    before = np.array([[False, True]])  # marker 0 just taken up, marker 1 held before
    measured = np.array([[True, False]])  # marker 1 coasts
    points = np.array([[[50.0, 50.0], [np.nan, np.nan]]])
    xy = np.array([[50.0, 50.0], [300.0, 200.0]])
    out = rules.update_isolated(
        np.array([[False, True]]), held, before, measured, points,
        np.array([[30.0, np.nan]]), [xy], [np.array([30.0, 30.0])], 1.3, np.ones(2, bool),
    )  # fmt: skip
    assert out.tolist() == [[True, False]]
    # A marker not watched (placed already) is never isolated: nothing to compute.
    out = rules.update_isolated(
        np.array([[False, True]]), held, before, measured, points,
        np.array([[30.0, np.nan]]), [xy], [np.array([30.0, 30.0])], 1.3, np.zeros(2, bool),
    )  # fmt: skip
    assert out.tolist() == [[False, False]]


def test_an_isolated_click_of_a_never_placed_marker_stays_trusted() -> None:
    unconfirmed = np.array([[50, 50]])  # long past trust_new_frames
    isolated = np.array([[True, True]])
    ever_valid = np.array([False, True])
    trusted = rules.trusted_views(unconfirmed, ever_valid, 3, 10, isolated)
    # Only for a marker never placed: a placed one has the 3D result to confirm it.
    assert trusted.tolist() == [[True, False]]
    assert rules.trusted_views(unconfirmed, ever_valid, 3, 10).tolist() == [[False, False]]


def test_unconfirmed_counts_restart_on_a_new_label_and_never_after_a_coast() -> None:
    before = np.array([[5, 2, 7]])
    held_before = np.array([[True, False, True]])
    held = np.array([[True, True, True]])
    measured = np.array([[True, True, False]])
    got = rules.update_unconfirmed(before, held, held_before, measured)
    assert got.tolist() == [[6, 0, rules.NEVER]]


def test_a_label_off_its_prediction_has_jumped_wider_gate_when_velocity_unknown() -> None:
    predicted = np.zeros((1, 2, 2))
    points = np.array([[[7.0, 0.0], [7.0, 0.0]]])  # both 7 px off
    got = rules.jumped_views(points, predicted, np.array([True, False]), 6.0, 12.0)
    assert got.tolist() == [[True, False]]


def test_clean_views_need_three_untrusted_views_for_a_lost_marker() -> None:
    points = np.zeros((3, 2, 2))
    none = np.zeros((3, 2), bool)
    trusted = np.array([[True, False], [False, False], [False, False]])
    lost = np.array([True, True])
    ever = np.array([False, False])
    clean = rules.clean_views(points, none, none, trusted, lost, ever)
    # marker 0: one trusted view stays; the two untrusted ones (< 3) go.
    # marker 1: three untrusted views agree: all kept.
    assert clean.tolist() == [[True, True], [False, True], [False, True]]
    # Seen before and lost: three views needed, whatever their trust.
    clean = rules.clean_views(points[:2], none[:2], none[:2], trusted[:2], lost, ~ever)
    assert not clean.any()


def test_leaning_on_split_views_is_limited_in_frames() -> None:
    clean = np.array([[True], [False]])
    fill = np.array([[False], [True]])
    leaning = np.array([0])
    for expected_fill in (True, True, True, False):
        used, leaning = rules.limit_leaning(clean, fill, leaning, max_leaning_frames=3)
        assert bool(used[1, 0]) is expected_fill
    used, leaning = rules.limit_leaning(clean, np.zeros_like(fill), leaning, 3)
    assert leaning.tolist() == [0]


def _rec(xyz: np.ndarray, used: np.ndarray) -> Reconstruction:
    n = len(xyz)
    return Reconstruction(
        0, 0.0, tuple("abc"[:n]), xyz, np.zeros(n), ("c0", "c1", "c2"), used, np.zeros_like(used)
    )


def test_a_lost_marker_back_from_two_views_is_dropped() -> None:
    xyz = np.ones((2, 3))
    used = np.array([[True, True, False], [True, True, True]])
    rec = _rec(xyz, used)
    out = rules.require_views_when_lost(rec, np.array([True, True]), np.array([True, True]))
    assert out.valid.tolist() == [False, True] and not out.used[0].any()
    same = rules.require_views_when_lost(rec, np.array([False, True]), np.array([True, True]))
    assert same is rec


def test_the_duplicate_farther_from_its_prediction_loses() -> None:
    projected = np.zeros((2, 2, 2))
    predicted = np.array([[[0.0, 1.0], [0.0, 4.0]], [[0.0, 1.0], [NAN, NAN]]])
    used = np.array([[True, True], [True, True]])
    assert rules.duplicate_loser(0, 1, projected, predicted, used) == 1
    # No prediction at all loses; a tie goes against the marker seen by fewer views.
    predicted[:, 1] = NAN
    assert rules.duplicate_loser(0, 1, projected, predicted, used) == 1
    tie = np.zeros((2, 2, 2))
    assert rules.duplicate_loser(0, 1, projected, tie, np.array([[True, False], [True, True]])) == 0


def test_expected_area_scales_with_focal_over_depth_squared() -> None:
    depth = np.array([[1000.0, 2000.0]])
    got = rules.expected_area(5.0, np.array([800.0]), depth)
    assert got == pytest.approx(np.array([[16.0, 4.0]]))
    assert np.isnan(rules.expected_area(np.nan, np.array([800.0]), depth)).all()
    size = rules.measured_marker_size(got, depth, np.array([800.0]), np.ones((1, 2), bool))
    assert size == pytest.approx(5.0)


def test_depths_along_each_camera_axis() -> None:
    poses = np.zeros((1, 3, 4))
    poses[0, :, :3] = np.eye(3)
    poses[0, 2, 3] = 100.0
    xyz = np.array([[0.0, 0.0, 50.0], [NAN, NAN, NAN]])
    got = rules.depths(poses, xyz)
    assert got[0, 0] == 150.0 and np.isnan(got[0, 1])


@pytest.mark.parametrize(
    "bad",
    [
        {"trust_frames": -1},
        {"jump_gate_px": 0.0},
        {"merge_area_ratio": 1.0},
        {"area_learning_rate": 0.0},
        {"max_gap_frames": 2.5},
    ],
)
def test_capture_params_reject_bad_values(bad: dict) -> None:
    with pytest.raises(InputError, match=next(iter(bad))):
        CaptureParams(**bad)


def test_the_jump_gate_widens_with_the_frames_a_prediction_reaches_over() -> None:
    predicted = np.zeros((1, 3, 2))
    points = np.array([[[20.0, 0.0], [20.0, 0.0], [60.0, 0.0]]])  # px off the prediction
    known = np.ones(3, bool)
    ahead = np.array([1, 2, 8])  # 6 px, 24 px, and capped at 3 frames: 54 px
    got = rules.jumped_views(points, predicted, known, 6.0, 12.0, ahead)
    assert got.tolist() == [[True, False, True]]
    same = rules.jumped_views(points, predicted, known, 6.0, 12.0, np.ones(3, int))
    assert same.tolist() == rules.jumped_views(points, predicted, known, 6.0, 12.0).tolist()


def _ring(n: int = 4):
    """``n`` 1280x1024 cameras on a 3 m ring looking at (0, 0, 1 m), and their arrays."""
    from openmocap_studio.model.calibration import Calibration
    from openmocap_studio.model.camera_model import CameraModel
    from openmocap_studio.pipeline.reconstruction.triangulation import CameraArrays

    cams = []
    for c in range(n):
        a = 2.0 * np.pi * c / n + 0.3
        eye = np.array([3000.0 * np.cos(a), 3000.0 * np.sin(a), 2000.0])
        target = np.array([0.0, 0.0, 1000.0])
        cams.append(
            CameraModel.look_at(f"cam{c}", eye, target, focal_px=600.0, width=1280, height=1024)
        )
    cal = Calibration(tuple(cams))
    return cal, CameraArrays(cal.cameras)


def test_a_pair_leaning_on_a_split_blob_stands_only_where_the_others_bear_it_out() -> None:
    from openmocap_studio.pipeline.reconstruction.view_evidence import Blobs

    cal, arrays = _ring()
    xyz = np.array([[100.0, -50.0, 1100.0], [-200.0, 80.0, 900.0]])  # two markers, mm
    px = arrays.project(xyz)  # (4, 2, 2)
    used = np.array([[True, True, False, False], [True, True, True, False]])
    rec = Reconstruction(
        0, 0.0, ("A", "B"), xyz.copy(), np.array([0.3, 0.3]), cal.ids, used, np.zeros_like(used)
    )
    leaned = np.zeros((4, 2), bool)
    leaned[1, :] = True  # cam1's views of both are split blobs

    def blobs(offset_cam3: float) -> list[Blobs]:
        out = []
        for c in range(4):
            xy = px[c].copy()
            if c == 3:
                xy[0, 0] += offset_cam3
            out.append(Blobs(xy, np.full(2, 40.0)))  # radius 3.6 px
        return out

    # A blob where A lands in cam2 and cam3: it stands.
    kept = rules.drop_unborne_pairs(rec, leaned, arrays, blobs(2.0), 1.0)
    assert kept.valid.tolist() == [True, True]
    # Nothing within reach in cam3 (20 px off): A was a ghost; B has three views.
    out = rules.drop_unborne_pairs(rec, leaned, arrays, blobs(20.0), 1.0)
    assert out.valid.tolist() == [False, True]
    assert not out.used[0].any() and np.isnan(out.residual_px[0])
    # No split view: the pair is the reconstructor's to judge.
    same = rules.drop_unborne_pairs(rec, np.zeros((4, 2), bool), arrays, blobs(20.0), 1.0)
    assert same is rec
    # A camera that cannot see the point says nothing: a two-camera rig keeps it.
    cal2, arrays2 = _ring(2)
    pair = Reconstruction(
        0, 0.0, ("A",), xyz[:1].copy(), np.array([0.3]), cal2.ids, np.ones((1, 2), bool),
        np.zeros((1, 2), bool),
    )  # fmt: skip
    two = [Blobs(arrays2.project(xyz[:1])[c], np.full(1, 40.0)) for c in range(2)]
    assert rules.drop_unborne_pairs(pair, np.ones((2, 1), bool), arrays2, two, 1.0) is pair

"""SampleStore (pipeline/calibration/sample_store.py): the calibration dialog's samples,
turned into each calibrator's observations and counted."""

from __future__ import annotations

import numpy as np
from calib_synth import SPACING

from openmocap_studio.pipeline.calibration.sample_store import SampleStore
from openmocap_studio.pipeline.calibration.wand_detection import find_wand

#: The wand (0, 150, 500 mm) along a line in one view, px.
WAND = np.array([[100.0, 100.0], [130.0, 115.0], [200.0, 150.0]])


def _store(cameras: int = 3) -> SampleStore:
    return SampleStore([f"cam{c}" for c in range(cameras)], [(640, 480)] * cameras)


def test_wand_points_counts_and_samples() -> None:
    store = _store()
    store.add(0, 0, WAND[::-1])  # any blob order
    store.add(0, 1, WAND + 50.0)
    store.add(1, 0, WAND)
    store.add(1, 2, WAND[:2])  # not the wand: two blobs
    points = store.wand_points(SPACING)
    assert points.shape == (3, 2, 3, 2)
    assert np.allclose(points[0, 0], WAND) and np.allclose(points[1, 0], WAND + 50.0)
    assert np.isnan(points[2]).all() and np.isnan(points[1, 1]).all()
    assert store.wand_counts(SPACING) == (1, [2, 1, 0])  # frame 0 in two cameras
    samples = store.wand_samples(SPACING)
    assert samples.camera_ids == ("cam0", "cam1", "cam2") and samples.sizes[0] == (640, 480)
    assert np.array_equal(samples.points, points, equal_nan=True)


def test_a_replaced_view_and_a_new_spacing_are_searched_again() -> None:
    store = _store(1)
    store.add("f", 0, WAND)
    assert np.isfinite(store.wand_points(SPACING)).all()
    store.add("f", 0, WAND[:2])  # the same frame key, other blobs
    assert np.isnan(store.wand_points(SPACING)).all()
    store.add("f", 0, WAND[[0, 2]])
    two = np.array([0.0, 500.0])
    assert np.allclose(store.wand_points(two)[0, 0], find_wand(WAND[[0, 2]], two))


def test_a_take_is_added_frame_by_frame() -> None:
    store = _store(2)
    pois = [[WAND, None, WAND], [WAND + 10.0, WAND + 10.0, None]]  # per camera, per frame
    store.add_take("take-a", pois)
    assert sorted(store.frames) == [("take-a", 0), ("take-a", 1), ("take-a", 2)]
    assert set(store.frames[("take-a", 1)]) == {1} and set(store.frames[("take-a", 2)]) == {0}
    assert store.wand_counts(SPACING) == (1, [2, 2])


def test_de_points_single_blobs_then_labelled_columns() -> None:
    store = _store(3)
    for f in range(4):
        for c in range(3):
            store.add(f, c, np.array([[10.0 * f + c, 20.0]]))
    store.add(9, 0, np.array([[1.0, 1.0]]))  # one camera only: no correspondence
    store.add(8, 0, WAND)  # three blobs: which one? none
    store.add(8, 1, np.array([[5.0, 5.0]]))
    labelled = np.full((3, 2, 2), 7.0)
    store.add_correspondences(labelled)
    points = store.de_points()
    assert points.shape == (3, 4 + 2, 2)
    assert np.allclose(points[:, 0], [[0.0, 20.0], [1.0, 20.0], [2.0, 20.0]])
    assert np.array_equal(points[:, 4:], labelled)
    obs = store.correspondence_set()
    assert obs.camera_ids == ("cam0", "cam1", "cam2") and obs.points.shape == (3, 6, 2)


def test_floor_views_need_two_cameras() -> None:
    store = _store(3)
    assert store.lframe_seen == 0 and store.floor_views() is None
    store.lframe = [WAND, None, None]
    assert store.lframe_seen == 1 and store.floor_views() is None  # no floor, not an error
    store.lframe = [WAND, None, WAND]
    views = store.floor_views()
    assert views is not None and views[1] is None and np.array_equal(views[2], WAND)


def test_clear_keeps_the_cameras_and_the_lframe() -> None:
    store = _store(2)
    store.add(0, 0, WAND)
    store.boards[0] = [np.zeros((4, 4), np.uint8)]
    store.add_correspondences(np.zeros((2, 3, 2)))
    store.lframe = [WAND, WAND]
    store.clear()
    assert store.frames == {} and store.boards == {} and store.de_points().shape == (2, 0, 2)
    assert store.lframe_seen == 2 and store.camera_ids == ["cam0", "cam1"]


def _board(inner: tuple[int, int], square_px: int = 24) -> np.ndarray:
    """A chessboard image with ``inner`` inner corners and a white margin."""
    cols, rows = inner[0] + 1, inner[1] + 1
    cells = (np.add.outer(np.arange(rows), np.arange(cols)) % 2).astype(np.uint8) * 255
    board = np.kron(cells, np.ones((square_px, square_px), np.uint8))
    return np.pad(board, 2 * square_px, constant_values=255)


def test_board_corners_per_camera() -> None:
    store = _store(2)
    store.boards[1] = [_board((7, 5)), np.full((200, 200), 128, np.uint8)]  # the 2nd: no board
    corners = store.board_corners(1, (7, 5))
    assert corners.shape == (35, 2)
    assert store.board_corners(0, (7, 5)).shape == (0, 2)
